"""SIGINT, SIGTERM and SIGKILL sent to a real ``python -m thetaplan`` child: one line, exit 130, nothing left behind.

Issue 17 items 11 and 15, issue 12 item 7: Ctrl-C inside a long plan crashed numba (``SystemError ... returned a
result with an exception set``, or a segmentation fault), and the workers of ``compare`` outlived their parent.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="signals and /proc as on Linux")

SRC = str(Path(__file__).resolve().parents[1] / "src")
# A plan whose every cost evaluation is one long compiled call (1,000 waypoints × 1,000 subdivisions): a signal
# almost surely lands inside numba.
LONG_PLAN = ["plan", "--waypoints", "1000", "--subdivisions", "1000", "--iterations", "50"]
LONG_COMPARE = ["compare", "--algorithms", "pso", "--runs", "40", "--particles", "50", "--iterations", "300"]


def start(args: list[str], cwd: Path, stderr=subprocess.PIPE) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen(  # SIGINT back to its default: a shell may start the test runner with it ignored
        [sys.executable, "-m", "thetaplan", *args], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=stderr,
        text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def alive(pids: set[int]) -> set[int]:
    out = set()
    for pid in pids:
        try:
            state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.add(pid)
    return out


def wait_for(text: str, proc: subprocess.Popen, path: Path, timeout: float = 60) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        time.sleep(0.1)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_inside_a_long_plan_is_one_line_and_exit_130(tmp_path, sig):
    log = tmp_path.parent / f"{tmp_path.name}.stderr"
    with open(log, "w") as stderr:
        proc = start([*LONG_PLAN, "--out", "plan.json"], tmp_path, stderr)
        wait_for("estimate: ", proc, log)  # printed just before the optimiser starts
        time.sleep(random.uniform(0.5, 2.0))  # a compiled evaluation running
        proc.send_signal(sig)
        proc.communicate(timeout=120)
    err = log.read_text()
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()  # the time estimate, then the one line about the interruption
    assert lines[-1] == "error: interrupted: kept every file as it was, nothing half-written", err
    assert all(line.startswith("estimate: ") for line in lines[:-1]), err
    assert os.listdir(tmp_path) == []


def _loading_numpy(pid: int) -> bool:
    """Whether the process has begun to load numpy's compiled core, which only ``thetaplan.cli`` imports: it is then
    inside the import that ``python -m thetaplan`` guards (a signal during the interpreter's own start-up, before any
    code of ours runs, ends it as it would any program)."""
    try:
        return "_multiarray_umath" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def test_a_signal_while_the_libraries_load_is_one_line_too(tmp_path):
    proc = start(["plan", "--out", "plan.json"], tmp_path)
    deadline = time.monotonic() + 30
    while not _loading_numpy(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.002)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and len(err.strip().splitlines()) == 1 and "interrupted" in err, err


def test_sigint_during_compare_in_one_process_keeps_the_runs(tmp_path):
    proc = start([*LONG_COMPARE, "--workers", "1", "--out", "c"], tmp_path)
    runs = tmp_path / "c" / "runs"
    end = time.monotonic() + 60
    while time.monotonic() < end and not (runs.is_dir() and any(runs.glob("*.json"))):
        time.sleep(0.1)
    time.sleep(random.uniform(0.0, 0.5))
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    (line,) = err.strip().splitlines()
    assert line.startswith("error: interrupted: ") and line.endswith("continue with --resume"), line


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_compare_workers_die_with_their_parent(tmp_path, sig):
    proc = start([*LONG_COMPARE, "--workers", "2", "--out", "c"], tmp_path)
    end = time.monotonic() + 60
    while time.monotonic() < end and len(descendants(proc.pid)) < 3:  # forkserver and two workers
        time.sleep(0.2)
    time.sleep(1.0)
    below = descendants(proc.pid)
    assert len(below) >= 3
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    if sig == signal.SIGTERM:
        assert proc.returncode == 130 and "continue with --resume" in err, err
    end = time.monotonic() + 10
    while time.monotonic() < end and alive(below):
        time.sleep(0.2)
    assert not alive(below), f"still running after the parent's {sig.name}: {sorted(alive(below))}"
