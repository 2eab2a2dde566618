"""A fleet of ArduCopter SITL processes: one per vehicle, each in its own temporary folder, at a given home.

SITL (``../shared/sitl/arducopter`` beside the repository, or ``$THETAPLAN_SITL``) is ArduPilot's flight code built
for Linux; it talks MAVLink over loopback TCP on port ``5760 + 10 * I`` for instance ``-I I``. :class:`SitlFleet` picks
instance numbers whose ports are free (and holds a lock file per instance, so parallel pytest workers and other
users of this launcher never pick the same one), starts the processes with SIGPIPE ignored (a client closing its
socket killed SITL otherwise) and stops them always: on leaving the ``with`` block, on an exception, on Ctrl-C or
SIGTERM (the signal raises KeyboardInterrupt in the main thread, see :mod:`thetaplan.interrupts`), at interpreter
exit, and if this process dies (Linux ``PR_SET_PDEATHSIG``). See docs/simulation.md, "ArduCopter SITL".
"""

from __future__ import annotations

import atexit
import ctypes
import fcntl
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

ENV_BINARY = "THETAPLAN_SITL"  # path of the arducopter binary, overriding ../shared/sitl/arducopter
REPO_ROOT = Path(__file__).resolve().parents[3]
DEFAULT_BINARY = REPO_ROOT.parent / "shared" / "sitl" / "arducopter"
BASE_PORT = 5760  # SERIAL0 of instance I is BASE_PORT + 10 * I; SERIAL1/2 are + 2 and + 3
FIRST_INSTANCE = 20  # instances 10..19 are left for manual experiments
LAST_INSTANCE = 199
LOCK_DIR = Path(tempfile.gettempdir()) / "thetaplan-sitl-locks"
_PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class Home:
    """Where a vehicle boots: latitude and longitude (degrees), altitude above mean sea level (m), heading (degrees)."""

    lat: float
    lon: float
    alt: float
    heading: float = 0.0

    def arg(self) -> str:
        """The ``--home`` argument of SITL."""
        return f"{self.lat:.8f},{self.lon:.8f},{self.alt:.3f},{self.heading:.1f}"


def sitl_binary() -> Path:
    """The arducopter binary: ``$THETAPLAN_SITL`` if set, else ``../shared/sitl/arducopter`` from the repo root."""
    env = os.environ.get(ENV_BINARY)
    return Path(env).expanduser() if env else DEFAULT_BINARY


def sitl_unavailable(binary: Path | None = None) -> str | None:
    """Why SITL cannot run here (a sentence naming the path), or None when it can."""
    binary = binary or sitl_binary()
    if not binary.is_file():
        return f"ArduCopter SITL not found at {binary} (set {ENV_BINARY} to the arducopter binary)"
    if not os.access(binary, os.X_OK):
        return f"ArduCopter SITL at {binary} is not executable"
    if not (binary.parent / "copter.parm").is_file():
        return f"copter.parm (SITL defaults) not found beside {binary}"
    return None


def _port_free(port: int) -> bool:
    """True when nobody listens on 127.0.0.1:``port`` and it can be bound now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def instance_ports(instance: int) -> tuple[int, int, int]:
    """The TCP ports SITL instance ``instance`` listens on: SERIAL0, SERIAL1, SERIAL2."""
    base = BASE_PORT + 10 * instance
    return base, base + 2, base + 3


def _claim_instance(start: int = FIRST_INSTANCE) -> tuple[int, int]:
    """An instance number whose lock this process now holds and whose ports are free: ``(instance, lock fd)``."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    for instance in range(start, LAST_INSTANCE + 1):
        fd = os.open(LOCK_DIR / f"instance-{instance}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        if all(_port_free(p) for p in instance_ports(instance)):
            return instance, fd
        os.close(fd)  # releases the lock
    raise RuntimeError(f"no free SITL instance in {start}..{LAST_INSTANCE} (ports {BASE_PORT + 10 * start}...)")


def _child_setup() -> None:
    """In the child before exec: SIGPIPE ignored, and SIGTERM when the parent dies (Linux)."""
    signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass  # not Linux: the other stops still apply


@dataclass
class SitlProcess:
    """One running SITL: its instance number, home, folder (eeprom.bin, logs, ``sitl.log``) and process."""

    instance: int
    home: Home
    folder: Path
    process: subprocess.Popen
    sysid: int
    _lock_fd: int = field(repr=False, default=-1)

    @property
    def port(self) -> int:
        return instance_ports(self.instance)[0]

    @property
    def url(self) -> str:
        """The pymavlink connection string of SERIAL0."""
        return f"tcp:127.0.0.1:{self.port}"

    @property
    def spare_url(self) -> str:
        """SERIAL1: a second client (an independent logger) can connect here."""
        return f"tcp:127.0.0.1:{instance_ports(self.instance)[1]}"

    def alive(self) -> bool:
        return self.process.poll() is None

    def log_tail(self, lines: int = 20) -> str:
        """The last lines SITL printed (for error messages)."""
        try:
            return "\n".join((self.folder / "sitl.log").read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def stop(self, grace: float = 5.0) -> None:
        """Terminate (then kill) the process and release the instance."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(grace)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(grace)
        if self._lock_fd >= 0:
            os.close(self._lock_fd)
            self._lock_fd = -1


def start_sitl(home: Home, folder: Path, speedup: float, binary: Path | None = None, sysid: int = 1,
               model: str = "quad", defaults: Path | None = None) -> SitlProcess:
    """Start one SITL at ``home`` in ``folder`` on a free instance. The caller stops it (:meth:`SitlProcess.stop`)."""
    binary = binary or sitl_binary()
    reason = sitl_unavailable(binary)
    if reason:
        raise RuntimeError(reason)
    defaults = defaults or binary.parent / "copter.parm"
    instance, fd = _claim_instance()
    command = [str(binary), "--model", model, "--speedup", f"{speedup:g}", "--defaults", str(defaults),
               "-I", str(instance), "--home", home.arg(), "--sysid", str(sysid)]
    folder.mkdir(parents=True, exist_ok=True)
    try:
        with open(folder / "sitl.log", "wb") as log:
            process = subprocess.Popen(command, cwd=folder, stdin=subprocess.DEVNULL, stdout=log,
                                       stderr=subprocess.STDOUT, restore_signals=False, preexec_fn=_child_setup)
    except BaseException:
        os.close(fd)
        raise
    return SitlProcess(instance, home, folder, process, sysid, fd)


_live: set[SitlFleet] = set()  # fleets to stop at interpreter exit


def _stop_all() -> None:
    for fleet in list(_live):
        fleet.stop()


atexit.register(_stop_all)


class SitlFleet:
    """N SITL vehicles (a context manager): ``with SitlFleet(homes, speedup=5) as fleet: fleet[i].url``.

    Vehicle ``i`` gets MAVLink system id ``i + 1``. ``keep`` keeps the temporary folders (logs) after the stop.
    """

    def __init__(self, homes: list[Home], speedup: float = 5.0, binary: Path | None = None, keep: bool = False,
                 model: str = "quad"):
        self.homes = list(homes)
        self.speedup = speedup
        self.binary = binary
        self.keep = keep
        self.model = model
        self.vehicles: list[SitlProcess] = []
        self.folder: Path | None = None

    def start(self) -> SitlFleet:
        _install_sigterm()
        self.folder = Path(tempfile.mkdtemp(prefix="thetaplan-sitl-"))
        _live.add(self)
        try:
            for i, home in enumerate(self.homes):
                self.vehicles.append(start_sitl(home, self.folder / f"vehicle{i + 1}", self.speedup, self.binary,
                                                sysid=i + 1, model=self.model))
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Stop every process (idempotent) and remove the folder unless ``keep``."""
        for vehicle in self.vehicles:
            vehicle.stop()
        _live.discard(self)
        if self.folder is not None and not self.keep:
            shutil.rmtree(self.folder, ignore_errors=True)

    def check_alive(self) -> None:
        """Raise RuntimeError naming a vehicle whose SITL has exited, with the end of its output."""
        for i, vehicle in enumerate(self.vehicles):
            if not vehicle.alive():
                raise RuntimeError(f"SITL of vehicle {i + 1} (instance {vehicle.instance}) exited with status "
                                   f"{vehicle.process.returncode}:\n{vehicle.log_tail()}")

    def __enter__(self) -> SitlFleet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __len__(self) -> int:
        return len(self.vehicles)

    def __getitem__(self, i: int) -> SitlProcess:
        return self.vehicles[i]

    def __iter__(self):
        return iter(self.vehicles)


def _install_sigterm() -> None:
    """SIGTERM raises KeyboardInterrupt (so ``with`` blocks stop SITL) when nobody else handles it (main thread)."""
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        from thetaplan import interrupts

        interrupts.install(("SIGTERM",))

