"""thetaplan.runtime: a command's process keeps the collector's and malloc's thresholds it sets."""

import platform
import subprocess
import sys

import pytest

from thetaplan.runtime import GC_THRESHOLDS


def _python(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return done.stdout.strip()


def test_importing_the_command_line_sets_the_collector_thresholds():
    assert _python("import gc, thetaplan.cli; print(*gc.get_threshold())") == " ".join(map(str, GC_THRESHOLDS))


def test_a_command_loads_no_pydantic_plugin_unless_told_to(monkeypatch):
    monkeypatch.delenv("PYDANTIC_DISABLE_PLUGINS", raising=False)
    assert _python("import os, thetaplan.cli; print(os.environ['PYDANTIC_DISABLE_PLUGINS'])") == "__all__"
    monkeypatch.setenv("PYDANTIC_DISABLE_PLUGINS", "some_plugin")  # a user's setting stands
    assert _python("import os, thetaplan.cli; print(os.environ['PYDANTIC_DISABLE_PLUGINS'])") == "some_plugin"


# 200 rounds of three arrays of 200-240 KB, made and freed: glibc gives each back to the kernel (munmap or a trimmed
# heap), so the next is fresh memory, faulted in page by page (~130 pages a round); tuned, the blocks are reused.
_ROUNDS = """
import resource, numpy as np
{tune}
warm = [np.ones(30000) for _ in range(4)]; del warm
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(200):
    a = np.ones(30000); b = np.ones(26000); c = a[:26000] + b; del a, b, c
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc's malloc only")
def test_tuned_malloc_reuses_freed_arrays_instead_of_faulting_in_new_pages():
    tuned = int(_python(_ROUNDS.format(tune="from thetaplan.runtime import tune_process; tune_process()")))
    default = int(_python(_ROUNDS.format(tune="")))
    assert tuned <= 50, f"{tuned} page faults with the thresholds set (measured: 2)"
    assert default >= 5000, f"{default} page faults with glibc's defaults (measured: 25,822): the test shows nothing"


_BLAS = """
import thetaplan.cli, numpy, threadpoolctl
from thetaplan.runtime import blas_pinned
print(blas_pinned(), *sorted({p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"}))
"""


def test_a_command_starts_blas_on_one_thread_unless_told_otherwise(monkeypatch):
    for name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    assert _python(_BLAS) == "True 1"  # so Optimizer.run need not limit it
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")  # a user's setting stands, and a run limits BLAS itself
    assert _python(_BLAS).split()[0] == "False"


def test_the_library_alone_leaves_blas_as_it_is_and_a_run_limits_it():
    code = ("import numpy as np, threadpoolctl\nfrom thetaplan.runtime import blas_pinned\n"
            "from thetaplan.optimizers.base import _one_blas_thread\n"
            "with _one_blas_thread():\n"
            "    inside = {p['num_threads'] for p in threadpoolctl.threadpool_info() if p['user_api'] == 'blas'}\n"
            "print(blas_pinned(), *inside)")
    assert _python(code) == "False 1"


_EXIT = """import gc, sys, threading, time, atexit
sys.argv = ['thetaplan', 'validate', *{args!r}]
atexit.register(lambda: print('handler', gc.get_freeze_count() > 10000, file=sys.stderr))
class Noisy:
    def __del__(self):
        print('finalised', file=sys.stderr)
kept = Noisy()  # the interpreter's teardown would finalise it
def after_the_command(line):  # the main thread ends when the exit begins
    while threading.main_thread().is_alive():
        time.sleep(0.005)
    time.sleep(0.2)
    print(line, file=sys.stderr)
threading.Thread(target=after_the_command, args=('joined',)).start()
import concurrent.futures
pool = concurrent.futures.ThreadPoolExecutor(1)  # left open: its worker waits for work until threading's exit hook
pool.submit(print, 'pool', file=sys.stderr)      # ends it (joined without the hook, the exit would hang)
from thetaplan.cli import main
main()"""


@pytest.mark.parametrize(("args", "status"), [((), 0), (("no-such-site.yaml",), 2)])
def test_a_command_ends_as_the_exit_would_without_the_teardown(args, status):
    """exit_command: an open pool ended by threading's exit hook, a thread still running joined, atexit's handlers
    run (over frozen objects), the status kept, and no teardown: an object still alive is not finalised."""
    done = subprocess.run([sys.executable, "-c", _EXIT.format(args=args)], capture_output=True, text=True, timeout=120)
    lines = done.stderr.splitlines()
    assert done.returncode == status, done.stderr
    assert "pool" in lines and lines[-2:] == ["joined", "handler True"], done.stderr
    assert "finalised" not in lines, "the interpreter's teardown ran"
