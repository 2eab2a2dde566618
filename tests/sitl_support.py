"""Shared by the SITL tests: skip with the reason when ArduCopter SITL is not at hand."""

import pytest

from thetaplan.autopilot.sitl import sitl_unavailable

REASON = sitl_unavailable()
needs_sitl = pytest.mark.skipif(REASON is not None, reason=REASON or "")
one_worker = pytest.mark.xdist_group("sitl-oracle")  # under --dist loadgroup: these fleets one after another
