"""The cheap pre-planning checks, and what `plan` and `validate` do with them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from badfiles import bridge_data, write
from thetaplan.certificate import certify
from thetaplan.cli import app
from thetaplan.cost import PathCost
from thetaplan.diagnose import FreeRuns, _dilated, certain, connected_region, diagnose
from thetaplan.formation import uav_paths
from thetaplan.planner import PlannerSettings
from thetaplan.site.load import load_scenario, parse_scenario

runner = CliRunner()


def site(**changes) -> dict:
    data = bridge_data()
    data.update(changes)
    return data


def wall(radius: float, spacing: float, height: float = 40) -> list[dict]:
    """A row of cylinders across the whole width of the bridge site (x from 0 to 101) at y = 70."""
    return [{"center": [float(x), 70.0, 0.0], "radius": radius, "height": height} for x in range(0, 102, int(spacing))]


def findings(data: dict, **settings):
    scenario = parse_scenario(data, "test")
    return diagnose(scenario, PlannerSettings.resolve(scenario, **settings))


def test_the_bridge_has_no_findings(bridge):
    assert diagnose(bridge) == []


def test_a_full_height_wall_is_certain():
    (f,) = findings(site(obstacles=wall(5, 10)))
    assert (f.severity, f.field) == ("certain", "obstacles")
    assert "[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]" in f.problem


def test_a_wall_with_a_gap_is_no_wall():
    obstacles = [o for o in wall(5, 10) if o["center"][0] != 50]  # a 10 m gap at x = 50: room for the formation
    assert findings(site(obstacles=obstacles)) == []


def test_a_wall_the_formation_can_fly_over_is_doubtful():
    # tops at 35 m: above the band (28-32 m), but the bounds (40 m) leave room to fly over
    (f,) = findings(site(obstacles=wall(5, 10, height=35)))
    assert (f.severity, f.field) == ("doubtful", "obstacles")
    assert "altitude band" in f.problem


def test_a_comb_the_centroid_but_not_the_formation_passes_is_only_doubtful():
    # 4 m gaps: a single UAV fits (needs 1 m), the 6 m wide formation does not; the cheap check cannot be sure
    assert [f.severity for f in findings(site(obstacles=wall(4, 12)))] == ["doubtful"]


def test_a_uav_starting_within_uav_radius_of_an_obstacle_is_certain():
    fs = findings(site(start=[44, 35, 30]))  # UAV 2 at [47, 35, 29]: 5.10 m from the axis of the 5 m tower
    assert [(f.severity, f.field) for f in fs] == [("certain", "start"), ("doubtful", "start")]
    assert "UAV 2" in fs[0].problem and "obstacles[0]" in fs[0].problem


@pytest.mark.parametrize("violation", ["paper", "exact"])
def test_the_centroid_inside_a_safe_radius_is_doubtful(violation):
    # 8 m south of the 5 m tower's axis: every UAV keeps > 8.5 m, but the centroid is inside r + r_Q + r_F = 8.66 m
    fs = findings(site(start=[48, 32, 30]), violation=violation)
    assert [(f.severity, f.field) for f in fs] == [("doubtful", "start")]
    assert violation in fs[0].problem


def test_the_paper_safe_radius_is_wider_than_the_exact_one_high_up():
    # 10 m from the axis at 30 m: r_s = 3.66 + sqrt(25 + 900) ≈ 34 m (paper) but 5 + 3.66 = 8.66 m (exact)
    assert [f.field for f in findings(site(start=[38, 40, 30]), violation="paper")] == ["start"]
    assert findings(site(start=[38, 40, 30]), violation="exact") == []


def test_a_uav_starting_outside_the_bounds_is_certain():
    (f,) = certain(findings(site(start=[40, 8, 39.5])))  # UAV 1 (dz = +2) at 41.5 m, above bounds.z
    assert f.field == "formation.offsets[0]"


def test_a_formation_taller_than_the_band_is_doubtful():
    data = site(altitude={"min": 29, "max": 31})  # 2 m band, the formation spans 3 m (dz from -1 to 2)
    assert [(f.severity, f.field) for f in findings(data)] == [("doubtful", "formation.offsets")]


def test_a_band_the_formation_cannot_reach_is_certain():
    (f,) = findings(site(altitude={"min": 38.5, "max": 40}))  # centroid at most 38 m: UAV 1 sits 2 m higher
    assert (f.severity, f.field) == ("certain", "altitude")


def test_a_zero_violation_weight_is_doubtful():
    data = site(planner={"weights": {"violation": 0}})
    assert [f.field for f in findings(data)] == ["planner.weights.violation"]


def test_certain_findings_come_first():
    fs = findings(site(start=[44, 35, 30], altitude={"min": 29, "max": 31}))
    assert [f.severity for f in fs] == ["certain", "doubtful", "doubtful"]


# --- the command line ---

def test_validate_lists_the_findings_and_exits_2_on_a_certain_one(tmp_path: Path):
    result = runner.invoke(app, ["validate", str(write(tmp_path / "s.yaml", site(start=[44, 35, 30])))])
    assert result.exit_code == 2
    assert "certain" in result.stdout and "doubtful" in result.stdout
    assert result.stderr.count("\n") == 1


def test_validate_exits_0_on_doubtful_findings_only(tmp_path: Path):
    result = runner.invoke(app, ["validate", str(write(tmp_path / "s.yaml", site(obstacles=wall(4, 12))))])
    assert result.exit_code == 0, result.stderr
    assert "doubtful" in result.stdout


def test_plan_warns_on_doubtful_findings_and_plans(tmp_path: Path):
    scenario = write(tmp_path / "s.yaml", site(altitude={"min": 29, "max": 31}))
    out = tmp_path / "p.json"
    result = runner.invoke(app, ["plan", str(scenario), "-o", str(out), "--particles", "6", "--iterations", "2"])
    assert result.exit_code in (0, 3)
    assert result.stderr.startswith(f"warning: {scenario}: formation.offsets:")
    assert out.exists()


def test_an_unavoidable_collision_is_written_infeasible_and_exits_3(tmp_path: Path):
    """The comb (4 m gaps for a 6 m wide formation, full height) passes the cheap checks as merely doubtful, but no
    plan can pass: the plan is written with feasible: false and the message names obstacles and segments."""
    scenario = write(tmp_path / "comb.yaml", site(obstacles=wall(4, 12)))
    out = tmp_path / "p.json"
    result = runner.invoke(app, ["plan", str(scenario), "-o", str(out), "--particles", "20", "--iterations", "20"])
    assert result.exit_code == 3
    error = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(error) == 1
    assert "NOT collision-free" in error[0] and "obstacles[" in error[0] and "segment" in error[0]
    assert json.loads(out.read_text())["feasible"] is False
    assert "NO" in result.stdout
    again = runner.invoke(app, ["validate", "--plan", str(out)])
    assert again.exit_code == 3 and "obstacles[" in again.stderr


# --- soundness: a "certain" wall never stands where a path gets through ---

def widest_opening(obstacles: list[dict], lo: float = 0.0, hi: float = 101.0) -> tuple[float, float]:
    """The widest stretch of x in [lo, hi] that no disc of the row covers."""
    best, reach = (lo, lo), lo
    for o in sorted(obstacles, key=lambda o: o["center"][0] - o["radius"]):
        left = o["center"][0] - o["radius"]
        if left - reach > best[1] - best[0]:
            best = (reach, left)
        reach = max(reach, o["center"][0] + o["radius"])
    return best if hi - reach <= best[1] - best[0] else (reach, hi)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(3, 7), st.floats(-3, 0.5)), min_size=20, max_size=20), st.integers(0, 19),
       st.floats(0, 12))
def test_no_certain_wall_where_a_path_gets_through(row, where, opening):
    """A row of full-height cylinders across the site, overlapping but for one opening of 0-12 m (the first one at
    the west edge); a path is flown through the widest opening. Whenever that path passes the certificate, the
    diagnosis must not call the row a certain wall; with no opening wider than one UAV, it must."""
    obstacles, surface = [], -2.0
    for i, (radius, gap) in enumerate(row):
        x = surface + (opening if i == where else gap) + radius
        obstacles.append({"center": [x, 70.0, 0.0], "radius": radius, "height": 40.0})
        surface = x + radius
        if surface > 103:
            break
    lo, hi = widest_opening(obstacles)
    scenario = parse_scenario(site(obstacles=obstacles), "row")
    centroid = np.array([scenario.start, [(lo + hi) / 2, 60, 30], [(lo + hi) / 2, 80, 30], scenario.target], float)
    walled = bool(certain(diagnose(scenario)))
    if certify(uav_paths(centroid, scenario.offsets), scenario).feasible:
        assert not walled
    if hi - lo < 0.5:  # narrower than one UAV (2·r_Q = 1 m) minus the grid's slack
        assert walled


BENCHMARK_SCENARIOS = sorted((Path(__file__).parents[1] / "benchmarks" / "scenarios").glob("*.yaml"))


@pytest.mark.parametrize("path", BENCHMARK_SCENARIOS, ids=lambda p: p.stem)
def test_benchmark_scenarios_are_valid_and_block_the_direct_line(path):
    """Every scenario of benchmarks/peers.py loads, has no certain finding, and is a real test: the straight
    start–target path violates the paper model's zones (J2 > 0), so an optimiser must find a way round. (On the
    wall the line passes a real 14 m gap between pillars: only the paper's wider zones close it, docs/performance.md.)"""
    site = load_scenario(path)
    assert certain(diagnose(site)) == []
    line = np.linspace(site.start_point, site.target_point, 12)
    assert PathCost(site).terms(line[None]).violation[0] > 0
    real = certify(uav_paths(line, site.offsets, site.formation.orientation), site).feasible
    assert real == (path.stem == "wall")


def test_the_wall_checks_region_joins_cells_by_sides_and_corners():
    """A hand-drawn grid: the seed's region crosses the diagonal gap (corner contact) but not the full column."""
    free = np.array([[1, 1, 0, 1],
                     [0, 0, 1, 1],
                     [1, 0, 0, 0],
                     [1, 1, 0, 1]], dtype=bool)
    expected = np.array([[1, 1, 0, 1],
                         [0, 0, 1, 1],
                         [0, 0, 0, 0],
                         [0, 0, 0, 0]], dtype=bool)
    assert np.array_equal(connected_region(free, (0, 0)), expected)
    assert np.array_equal(connected_region(free, (3, 0)), np.array([[0] * 4, [0] * 4, [1, 0, 0, 0], [1, 1, 0, 0]], bool))
    assert not connected_region(free, (2, 2)).any()  # a blocked seed has no region
    one = np.zeros((4, 4), dtype=bool)
    one[1, 1] = True
    assert np.array_equal(_dilated(one), np.pad(np.ones((3, 3), bool), ((0, 1), (0, 1))))  # 3 × 3 about it


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 30), st.integers(1, 30), st.floats(0.2, 0.9), st.integers(0, 2**31))
def test_the_wall_checks_region_is_scipys_8_connected_label(rows, cols, share, seed):
    """The same regions as scipy.ndimage.label with a 3 × 3 structure (which the check used before), and its dilation
    as binary_dilation's."""
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    free = rng.random((rows, cols)) < share
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
    want = labels == labels[start] if labels[start] else np.zeros_like(free)
    region = connected_region(free, start)
    assert np.array_equal(region, want)
    goal = (int(rng.integers(rows)), int(rng.integers(cols)))  # the wall check's early stop at the target
    runs = FreeRuns(free)
    assert (runs.run_of(goal) >= 0 and runs.reached(start, goal=goal)[runs.run_of(goal)]) == bool(want[goal])
    assert np.array_equal(_dilated(region), ndimage.binary_dilation(want, structure=np.ones((3, 3))))
