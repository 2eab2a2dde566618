"""Plan files read back whole, and the checks that tie a plan to its scenario."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from badfiles import bridge_data
from thetaplan.errors import InputError
from thetaplan.corridors import find_corridors
from thetaplan.planner import PlannerSettings, build_problem, plan, read_plan
from thetaplan.plans import check_plan_matches
from thetaplan.site.load import parse_scenario

SMALL = dict(particles=20, iterations=25)


def paper_cost_by_loops(centroid, site, subdivisions, beta):
    """An independent, loop-by-loop reading of the paper's eqs. (9)-(19) (with the path split into m segments, each
    evaluated at its point nearest the obstacle's axis)."""
    pts = []
    for a, b in zip(centroid[:-1], centroid[1:]):
        pts += [a + (b - a) * k / subdivisions for k in range(subdivisions)]
    pts.append(centroid[-1])
    length = sum(math.dist(a, b) for a, b in zip(centroid[:-1], centroid[1:]))
    r_f = max(math.hypot(*o) for o in site.formation.offsets)
    viol = 0.0
    for a, b in zip(pts[:-1], pts[1:]):
        for o in site.obstacles:
            xk, yk, zk = o.center
            # the segment's point nearest the axis: t minimises the horizontal distance, within [0, 1]
            dx, dy = b[0] - a[0], b[1] - a[1]
            t = min(max(((xk - a[0]) * dx + (yk - a[1]) * dy) / (dx * dx + dy * dy), 0), 1) if dx or dy else 0.5
            mx, my, mz = a + t * (b - a)
            d = math.sqrt((mx - xk) ** 2 + (my - yk) ** 2 + (mz - zk) ** 2)
            ds = math.sqrt(o.radius**2 + (min(mz, o.height) - zk) ** 2)
            viol += max(1 - d / (site.formation.uav_radius + r_f + ds), 0) / len(site.obstacles)
    viol /= len(pts) - 1
    alt = sum(max(p[2] + dz - site.altitude.max, 0) + max(site.altitude.min - p[2] - dz, 0)
              for p in pts for _, _, dz in site.formation.offsets)  # every UAV's path (altitude.applies_to: each)
    return length, viol, alt, beta[0] * length + beta[1] * viol + beta[2] * alt


def test_plan_file_agrees_with_an_independent_recomputation(bridge, tmp_path):
    result = plan(bridge, seed=3, **SMALL)
    data = json.loads(result.write(tmp_path / "plan.json").read_text())
    centroid = np.array(data["centroid"])
    assert np.allclose(centroid[0], bridge.start) and np.allclose(centroid[-1], bridge.target)
    assert len(centroid) == 12
    length, viol, alt, total = paper_cost_by_loops(centroid, bridge, 8, (1.0, 1e6, 1.0))
    c = data["cost"]
    assert c["length"] == pytest.approx(length, rel=1e-9)
    assert c["violation"] == pytest.approx(viol, rel=1e-9, abs=1e-15)
    assert c["altitude"] == pytest.approx(alt, rel=1e-9, abs=1e-12)
    assert c["total"] == pytest.approx(total, rel=1e-9)
    assert data["history"][-1] == pytest.approx(c["total"], rel=1e-12)
    # the swarm's 20 × 25 and the graph stage's (the bridge's 3 corridors at 3 cruise altitudes, then refined)
    graph = find_corridors(build_problem(bridge, PlannerSettings.resolve(bridge, seed=3, **SMALL))).evaluations
    assert graph > 9 and data["evaluations"] == 20 * 25 + graph and len(data["history"]) == 25
    assert np.all(np.diff(data["history"]) <= 0)
    for uav, offset in zip(data["uavs"], bridge.offsets):
        assert np.allclose(np.array(uav["path"]) - centroid, offset)  # the shape is kept at every node
    assert data["feasible"] == (data["conflicts"] == [] and data["clearance"] >= bridge.formation.uav_radius)


def test_same_seed_same_plan_and_other_seed_other_plan(bridge):
    # theta-pso: at this small budget the default returns its best corridor seed, whatever the seed
    small = {**SMALL, "algorithm": "theta-pso"}
    a, b, c = plan(bridge, seed=5, **small), plan(bridge, seed=5, **small), plan(bridge, seed=6, **small)
    assert np.array_equal(a.centroid, b.centroid) and np.array_equal(a.history, b.history)
    assert not np.array_equal(a.centroid, c.centroid)


def test_restarts_keep_the_best_run_and_each_run_replays_alone(bridge, tmp_path):
    best = plan(bridge, seed=7, restarts=3, **SMALL)
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(7).spawn(3)]
    singles = [plan(bridge, seed=s, **SMALL) for s in seeds]
    assert [r["seed"] for r in best.extra["runs"]] == seeds
    assert [r["cost"] for r in best.extra["runs"]] == [p.cost["total"] for p in singles]
    order = sorted(range(3), key=lambda i: (not singles[i].feasible, singles[i].cost["total"]))
    kept = singles[best.extra["kept_run"]]
    assert best.extra["kept_run"] == order[0]
    assert np.array_equal(best.centroid, kept.centroid) and np.array_equal(best.history, kept.history)
    graph = find_corridors(build_problem(bridge, PlannerSettings.resolve(bridge, seed=7, **SMALL))).evaluations
    assert best.evaluations == 3 * (20 * 25 + graph), "each run counts the graph stage's evaluations"
    data = json.loads(best.write(tmp_path / "p.json").read_text())
    assert data["settings"]["restarts"] == 3 and data["kept_run"] == order[0] and len(data["runs"]) == 3
    assert read_plan(tmp_path / "p.json").settings == best.settings
    with pytest.raises(InputError, match="restarts: input should be greater than or equal to 1"):
        plan(bridge, restarts=0)


def test_plan_file_round_trips(bridge, tmp_path):
    result = plan(bridge, algorithm="pso", seed=2, **SMALL)
    back = read_plan(result.write(tmp_path / "p.json"))
    assert back.settings == result.settings
    assert np.array_equal(back.centroid, result.centroid)
    assert back.cost == result.cost and back.feasible == result.feasible


def test_settings_resolve_file_then_command_line(tiny):
    site = tiny.model_copy(update={"planner": tiny.planner.model_copy(update={"particles": 7, "seed": 4})})
    s = PlannerSettings.resolve(site, seed=9)
    assert (s.particles, s.seed, s.iterations) == (7, 9, 300)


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


@pytest.mark.parametrize("algorithm", ["theta-pso", "pso"])
def test_both_algorithms_reach_feasible_bridge_plan(bridge, algorithm):
    """At the paper's budget (the defaults) both swarms find a plan the exact certificate accepts."""
    p = plan(bridge, algorithm=algorithm, seed=1)
    assert p.evaluations == 100 * 300
    assert p.feasible, f"{algorithm}: clearance {p.certificate.clearance:.2f} m, conflicts {p.certificate.conflicts}"


def test_python_and_the_cli_write_the_same_plan_file(bridge, tmp_path):
    """The library decides what ``thetaplan plan`` decides (the certified end included): same seed, same file."""
    from typer.testing import CliRunner

    from thetaplan.cli import app

    out = tmp_path / "cli.json"
    r = CliRunner().invoke(app, ["plan", "--particles", "20", "--iterations", "20", "--seed", "4", "--out", str(out)])
    assert r.exit_code in (0, 3), r.output
    cli = json.loads(out.read_text())
    python = json.loads(json.dumps(plan(bridge, particles=20, iterations=20, seed=4).to_dict()))
    for made in (cli, python):
        made.pop("elapsed_s")
    assert python == cli and "mission" in cli
    if cli["feasible"]:
        assert cli["mission"]["certified"], "a collision-free plan gets a certified end"


def test_the_graph_stage_is_made_once_per_scenario_and_problem(bridge, monkeypatch):
    # plan() of one scenario object with seeds 0 and 1 runs find_corridors once (it draws no random numbers); other
    # waypoints, or another scenario object of the same file, run it again; each plan is the one a cold cache gives
    import thetaplan.planner as planner_module

    calls, original = [], planner_module.find_corridors
    monkeypatch.setattr(planner_module, "find_corridors", lambda problem, seeds: calls.append(seeds) or
                        original(problem, seeds=seeds))
    monkeypatch.setattr(planner_module, "_graph_stages", {})
    small = dict(particles=20, iterations=10, mission=None)
    first, second = plan(bridge, seed=0, **small), plan(bridge, seed=1, **small)
    assert len(calls) == 1 and first.evaluations == second.evaluations
    (_, shared), = planner_module._graph_stages.values()
    assert shared.seeds and not any(path.flags.writeable for path in shared.seeds)  # shared, so read-only
    plan(bridge, seed=0, waypoints=6, **small)
    other = parse_scenario(bridge.model_dump(mode="json"))
    plan(other, seed=1, **small)
    assert len(calls) == 3
    monkeypatch.setattr(planner_module, "_graph_stages", {})
    cold = plan(bridge, seed=1, **small)
    assert np.array_equal(cold.centroid, second.centroid) and cold.cost == second.cost
