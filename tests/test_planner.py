"""The planner end to end on the bridge."""

import pytest

from thetaplan import plan


@pytest.mark.parametrize("algorithm", ["theta-pso", "pso"])
def test_both_algorithms_reach_feasible_bridge_plan(bridge, algorithm):
    """At the paper's budget (the defaults) both swarms find a plan the exact certificate accepts."""
    p = plan(bridge, algorithm=algorithm, seed=1)
    assert p.evaluations == 100 * 300
    assert p.feasible, f"{algorithm}: clearance {p.certificate.clearance:.2f} m, conflicts {p.certificate.conflicts}"
