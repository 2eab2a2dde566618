import os

import numpy as np
import pytest

from thetaplan.kernels.policy import THREADS_ENV

# The cost kernel on one thread in the tests and the commands they start: two xdist workers already fill the two
# cores, and kernel threads waiting on a busy core would slow the SITL flights' timing (tests/test_cost_kernel.py
# runs the threaded kernel on purpose).
os.environ.setdefault(THREADS_ENV, "1")

from thetaplan.site.load import load_scenario, parse_scenario


@pytest.fixture(scope="session", autouse=True)
def _no_compilation_note():
    """numba's "compiling the kernels, once" line goes to stderr in whichever test first meets an empty cache (a
    fresh CI clone): counted as said, so that the commands' one-line stderr checks do not depend on the cache
    (tests/test_lazy_imports.py checks the note itself)."""
    from thetaplan.kernels import policy

    policy._said.append(True)


@pytest.fixture
def flying_alone():
    """The machine's one SITL flight lock, held for the test: two fleets flying at once (the fly tests' and the
    oracle's, on the two xdist workers) starve each other's SITL loops on two cores, and a flight whose criterion is
    the formation under a lossy link then aborts on its 0.8 m limit (seen at 0.80 m). A lock file beside the SITL
    instance locks, so that it holds across the workers."""
    import fcntl

    from thetaplan.autopilot.sitl import LOCK_DIR

    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    with open(LOCK_DIR / "flight.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


@pytest.fixture(scope="session")
def bridge():
    return load_scenario()


def tiny_site(**changes):
    """One cylinder (centre (50, 50), radius 4, top 20) in a 100 × 100 × 50 box; band 10..30; two UAVs 1 m from
    the centroid (r_F = 1, r_Q = 0.5, so r_Q + r_F = 1.5)."""
    data = {
        "name": "tiny",
        "bounds": {"x": [0, 100], "y": [0, 100], "z": [0, 50]},
        "start": [10, 10, 20],
        "target": [90, 90, 20],
        "altitude": {"min": 10, "max": 30},
        "obstacles": [{"center": [50, 50, 0], "radius": 4, "height": 20}],
        "formation": {"offsets": [[1, 0, 0], [-1, 0, 0]], "uav_radius": 0.5},
    }
    data.update(changes)
    return parse_scenario(data, source="tiny.yaml")


@pytest.fixture
def tiny():
    return tiny_site()


def segment(p0, p1):
    """A one-leg path as nodes of shape (1, 2, 3)."""
    return np.array([[p0, p1]], dtype=float)
