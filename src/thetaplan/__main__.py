import sys

try:
    from thetaplan.cli import main
except KeyboardInterrupt:  # Ctrl-C while the libraries load: the same one line as during a command
    sys.stderr.write("error: interrupted: nothing written\n")
    sys.exit(130)

main()
