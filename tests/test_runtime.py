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
