"""Start-up (issue 25). The command line loads what a command uses when it runs: importing ``thetaplan.cli`` to parse
the arguments, or printing ``--version``, loads none of the heavy libraries (invariants, not timings: each check runs
in a fresh interpreter, since this test process has imported everything already). numba's first compilation is
announced once."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

from thetaplan.names import ALGORITHMS, CRUISE_SPEED

SRC = Path(__file__).resolve().parents[1] / "src"
HEAVY = ("numpy", "numba", "scipy", "pydantic", "rasterio", "matplotlib", "shapely", "pyproj", "yaml", "rich.progress",
         "thetaplan.optimizers", "thetaplan.site.schema", "thetaplan.planner", "thetaplan.cost")


def loaded_after(code: str) -> set[str]:
    """The modules of :data:`HEAVY` a fresh interpreter holds after running ``code``."""
    probe = f"import sys\n{code}\nimport json; print(json.dumps(sorted(set(sys.modules) & set({list(HEAVY)!r}))))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, check=True)
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


def test_importing_the_command_line_loads_no_heavy_library():
    assert loaded_after("import thetaplan.cli") == set()


def test_version_and_help_load_no_heavy_library():
    run = ("from thetaplan.cli import main\nsys.argv = ['thetaplan', '{}']\ntry:\n    main()\n"
           "except SystemExit:\n    pass")
    assert loaded_after(run.format("--version")) == set()
    assert loaded_after(run.format("--help")) == set()


def test_a_planning_command_does_load_what_it_uses():
    """The probe sees imports: the same check on a command that plans finds the planner (so the tests above are not
    vacuous)."""
    loaded = loaded_after("import thetaplan.planner")
    assert {"numpy", "thetaplan.optimizers", "thetaplan.cost"} <= loaded


def test_the_names_the_command_line_shows_are_the_librarys():
    from thetaplan.formation import CRUISE_SPEED as library_speed
    from thetaplan.pipelines import pipeline_names

    assert ALGORITHMS == tuple(pipeline_names()), "update thetaplan/names.py with the registries"
    assert CRUISE_SPEED == library_speed == 5.0


class _Dispatcher:
    """Stands in for a numba dispatcher: compiled in memory (``overloads``) and what its on-disk cache index holds."""

    def __init__(self, in_memory: dict, on_disk: dict | None):
        self.overloads = in_memory
        if on_disk is not None:
            index = type("Index", (), {"_load_index": lambda self: on_disk})()
            self._cache = type("Cache", (), {"_cache_file": index})()


def test_numba_compilation_is_announced_once_and_only_when_nothing_is_cached(caplog, monkeypatch):
    from thetaplan.kernels import policy

    monkeypatch.setattr(policy, "_said", [])
    with caplog.at_level(logging.WARNING, logger="thetaplan.kernels.policy"):
        policy.note_compilation(_Dispatcher({"sig": 1}, {}), _Dispatcher({}, {"sig": 1}))  # compiled; cached
        policy.note_compilation(_Dispatcher({}, None))  # no cache to read (NUMBA_DISABLE_JIT, no cache): say nothing
        assert caplog.messages == []
        policy.note_compilation(_Dispatcher({}, {"sig": 1}), _Dispatcher({}, {}))  # the second will compile
        policy.note_compilation(_Dispatcher({}, {}))  # and again: said once per process
    assert caplog.messages == [f"compiling the kernels, once: ~{policy.FIRST_COMPILE_S} s"]
