import os
import signal
import sys


def _terminate(signum, frame):
    raise KeyboardInterrupt


for _name in ("SIGTERM", "SIGHUP"):  # as early as possible: SIGTERM while the libraries load is a Ctrl-C too
    if hasattr(signal, _name):
        signal.signal(getattr(signal, _name), _terminate)

try:
    from thetaplan.cli import main
except KeyboardInterrupt:  # Ctrl-C while the libraries load: the same one line as during a command
    sys.stderr.write("error: interrupted: nothing written\n")
    sys.stderr.flush()
    os._exit(130)

main()
