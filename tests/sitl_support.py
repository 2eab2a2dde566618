"""Shared by the SITL tests: skip with the reason when ArduCopter SITL is not at hand."""

import pytest

from thetaplan.autopilot.sitl import sitl_unavailable

REASON = sitl_unavailable()
needs_sitl = pytest.mark.skipif(REASON is not None, reason=REASON or "")


def one_worker(test):
    """Under ``--dist loadgroup`` these fleets fly one after another on one worker, and never while the fly tests'
    lossy-link flight flies (the ``flying_alone`` lock of conftest.py)."""
    return pytest.mark.usefixtures("flying_alone")(pytest.mark.xdist_group("sitl-oracle")(test))
