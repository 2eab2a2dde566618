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

import pytest

from thetaplan.names import ALGORITHMS, CRUISE_SPEED

SRC = Path(__file__).resolve().parents[1] / "src"
HEAVY = ("numpy", "numba", "scipy", "pydantic", "rasterio", "matplotlib", "shapely", "pyproj", "yaml", "rich.progress",
         "thetaplan.optimizers", "thetaplan.site.schema", "thetaplan.planner", "thetaplan.cost")


def loaded_after(code: str) -> set[str]:
    """The modules of :data:`HEAVY` a fresh interpreter holds after running ``code``."""
    probe = (f"import sys, atexit, json\n"  # a command ends without returning (thetaplan.runtime.exit_command)
             f"atexit.register(lambda: print(json.dumps(sorted(set(sys.modules) & set({list(HEAVY)!r})))))\n{code}")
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


def test_the_script_answers_version_before_the_command_lines_libraries_load():
    """The ``thetaplan`` script (thetaplan.entry) prints the version without typer or rich (~70 ms of imports)."""
    probe = ("import sys\nsys.argv = ['thetaplan', '-V']\nfrom thetaplan.entry import main\ntry:\n    main()\n"
             "except SystemExit as exit:\n    print(exit.code, sorted({m.split('.')[0] for m in sys.modules} & "
             "{'typer', 'rich', 'thetaplan'}))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, check=True)
    from thetaplan import __version__

    assert done.stdout.splitlines() == [f"thetaplan {__version__}", "0 ['thetaplan']"]


def test_a_short_plan_loads_neither_numba_nor_scipys_packages(tmp_path):
    """``thetaplan plan`` on the bridge (estimated 0.19 s: NumPy finishes before numba would have loaded) imports no
    numba, and of scipy only the polish's LAPACK module (not scipy.linalg, .sparse or .ndimage: 0.1-0.2 s each in a
    fresh process), and with ``--quiet`` no rich (it shows nothing), nor numpy.ma; what it writes is a plan."""
    out = tmp_path / "plan.json"
    probe = ("import sys, json, atexit\nsys.argv = ['thetaplan', 'plan', '-q', '-o', %r]\n"
             "atexit.register(lambda: print(json.dumps(sorted(m for m in sys.modules\n"
             "                                                if m.split('.')[0] in ('numba', 'scipy', 'rich')\n"
             "                                                or m == 'numpy.ma'))))\n"
             "from thetaplan.cli import main\nmain()") % str(out)
    env = {k: v for k, v in os.environ.items() if k != "THETAPLAN_KERNEL"}
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, check=True)
    loaded = set(json.loads(done.stdout.strip().splitlines()[-1]))
    assert not {m for m in loaded if m.split(".")[0] == "numba"}
    assert not loaded & {"scipy.linalg", "scipy.sparse", "scipy.ndimage"}
    assert not {m for m in loaded if m.split(".")[0] == "rich"}, "--quiet shows nothing: rich is not loaded"
    assert "numpy.ma" not in loaded, "np.unique imports numpy.ma (~7 ms): thetaplan.arrays.sorted_unique does not"
    assert json.loads(out.read_text())["feasible"] is True


def test_a_one_shot_plan_keeps_numpy_only_when_short(monkeypatch, tmp_path):
    from thetaplan.kernels import aot, policy

    monkeypatch.delenv(policy.KERNEL_ENV, raising=False)
    monkeypatch.setenv(aot.AOT_DIR_ENV, str(tmp_path))  # nothing built ahead of time here
    policy.choose_for_one_run(policy.ONE_SHOT_NUMPY_BELOW_S * 2)  # long: numba (when installed) pays
    assert policy.KERNEL_ENV not in os.environ
    policy.choose_for_one_run(policy.ONE_SHOT_NUMPY_BELOW_S / 2)
    assert os.environ[policy.KERNEL_ENV] == "numpy" and policy.resolve_kernel() == "numpy"
    monkeypatch.setenv(policy.KERNEL_ENV, "numba")  # a user's choice stands
    policy.choose_for_one_run(0.0)
    assert os.environ[policy.KERNEL_ENV] == "numba"
    monkeypatch.delenv(policy.KERNEL_ENV)
    policy.choose_for_one_run(0.0, heavy_graph_stage=True)  # short, but a graph stage of seconds in NumPy
    assert policy.KERNEL_ENV not in os.environ


def test_a_one_shot_plan_with_numba_compiles_no_threaded_kernel(monkeypatch):
    """numba takes ~2.6 s more to compile the threaded kernel than the serial one: a one-shot plan runs on one thread
    unless it is compiled already (or THETAPLAN_THREADS says otherwise); with NumPy there is nothing to choose."""
    from thetaplan.kernels import policy

    if not policy.numba_available():
        pytest.skip("no numba")
    from thetaplan.kernels import cost_numba

    monkeypatch.setenv(policy.KERNEL_ENV, "numba")
    monkeypatch.delenv(policy.THREADS_ENV, raising=False)
    monkeypatch.setattr(policy, "_cached", lambda dispatcher: False)
    policy.choose_for_one_run(10.0)
    assert os.environ[policy.THREADS_ENV] == "1"
    monkeypatch.delenv(policy.THREADS_ENV)
    monkeypatch.setattr(policy, "_cached", lambda dispatcher: dispatcher is cost_numba.path_terms_threads)
    policy.choose_for_one_run(10.0)
    assert policy.THREADS_ENV not in os.environ
    policy.choose_for_one_run(10.0, spso_cost=True)  # the SPSO benchmark's cost has a threaded kernel of its own
    assert os.environ[policy.THREADS_ENV] == "1"
    monkeypatch.delenv(policy.THREADS_ENV)
    monkeypatch.setattr(policy, "_cached", lambda dispatcher: dispatcher is cost_numba.spso_terms_threads)
    policy.choose_for_one_run(10.0, spso_cost=True)
    assert policy.THREADS_ENV not in os.environ
    monkeypatch.setenv(policy.KERNEL_ENV, "numpy")
    monkeypatch.setattr(policy, "_cached", lambda dispatcher: False)
    policy.choose_for_one_run(10.0)
    assert policy.THREADS_ENV not in os.environ


def test_the_graph_stage_is_heavy_over_terrain_and_with_prisms(bridge):
    from thetaplan.kernels.policy import heavy_graph_stage
    from thetaplan.site.load import load_scenario

    street = load_scenario(Path(__file__).parent / "data" / "street.yaml")  # three polygon prisms
    assert not heavy_graph_stage(bridge) and heavy_graph_stage(street)
    from thetaplan.site.load import embedded_scenario_path
    assert heavy_graph_stage(load_scenario(embedded_scenario_path("christmas-island-spso")))  # SPSO's DEM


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
    """Stands in for a numba dispatcher: compiled in memory (``overloads``) and what its on-disk cache index holds
    (``reads``: how often the index was read)."""

    def __init__(self, in_memory: dict, on_disk: dict | None):
        self.overloads, self.reads = in_memory, 0
        if on_disk is not None:
            index = type("Index", (), {"_load_index": lambda _: self._read(on_disk)})()
            self._cache = type("Cache", (), {"_cache_file": index})()

    def _read(self, on_disk: dict) -> dict:
        self.reads += 1
        return on_disk


def test_a_cached_kernel_s_index_is_read_once_per_process():
    """Found cached, a dispatcher is not looked up again (the read takes ~0.3 ms a plan); one not cached yet is,
    until numba has compiled it."""
    from thetaplan.kernels import policy

    cached, uncached = _Dispatcher({}, {"sig": 1}), _Dispatcher({}, {})
    assert [policy._cached(cached) for _ in range(3)] == [True] * 3 and cached.reads == 1
    assert [policy._cached(uncached) for _ in range(2)] == [False] * 2 and uncached.reads == 2
    uncached.overloads["sig"] = 1  # compiled now
    assert policy._cached(uncached) and policy._cached(uncached) and uncached.reads == 2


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
