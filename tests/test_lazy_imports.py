"""The command line loads what a command uses when it runs (issue 25): importing ``thetaplan.cli`` to parse the
arguments, or printing ``--version``, loads none of the heavy libraries. Invariants, not timings: each check runs in
a fresh interpreter, since this test process has imported everything already."""

from __future__ import annotations

import json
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
    from thetaplan.optimizers import REGISTRY

    assert ALGORITHMS == tuple(REGISTRY), "update thetaplan/names.py with the registry"
    assert CRUISE_SPEED == library_speed == 5.0
