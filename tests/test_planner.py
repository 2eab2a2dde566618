"""Plan files read back whole, and the checks that tie a plan to its scenario."""

from __future__ import annotations

import pytest

from badfiles import bridge_data
from thetaplan.errors import InputError
from thetaplan.planner import check_plan_matches, plan, read_plan
from thetaplan.scenario import parse_scenario


@pytest.fixture(scope="module")
def small_plan(bridge):
    return plan(bridge, particles=6, iterations=3, seed=2)


def test_a_written_plan_reads_back_equal(small_plan, tmp_path):
    again = read_plan(small_plan.write(tmp_path / "p.json"))
    assert (again.centroid == small_plan.centroid).all()
    assert again.settings == small_plan.settings
    assert again.feasible == small_plan.feasible


def test_keyword_settings_are_checked_like_the_file(bridge):
    with pytest.raises(InputError, match="particles: input should be greater than or equal to 1"):
        plan(bridge, particles=0)
    with pytest.raises(InputError, match="algorithm: unknown algorithm 'simplex'"):
        plan(bridge, algorithm="simplex")


def test_check_plan_matches_its_own_scenario_but_not_another(small_plan, bridge):
    check_plan_matches(small_plan, bridge, "p.json")
    other = bridge_data()
    other["planner"] = {"particles": 50}  # planner settings may differ
    check_plan_matches(small_plan, parse_scenario(other), "p.json")
    other["obstacles"][2]["height"] = 30
    with pytest.raises(InputError, match=r"p.json: site.obstacles: differs .* another scenario"):
        check_plan_matches(small_plan, parse_scenario(other), "p.json")
