import dataclasses
import math

import numpy as np
import pytest
import shapely

from conftest import tiny_site
from thetaplan.certificate import certify
import thetaplan.corridors as corridors_module
from thetaplan.corridors import (
    CIRCLE_SIDES, MAX_GRAPH_NODES, MAX_REFINE_PASSES, REFINE_PASSES, REFINE_ROUNDS, ROUTE_VIEWS, VIOLATION_ALLOWANCE,
    VisibilityGraph, find_corridors, footprint_radii, homotopy_key, refine_path, unpark, visibility_graph, zone_radius,
)
from thetaplan.cost import PathCost, path_length
from thetaplan.cost_spso import SpsoCost
from thetaplan.plans import make_plan
from thetaplan.encoding import nodes_to_particles
from thetaplan.experiments import RunRecord, verify_record
from thetaplan.formation import uav_paths
from thetaplan.pipelines import CorridorSeeds, get_pipeline
from thetaplan.planner import PlannerSettings, build_problem, fallback_to_corridor, plan
from thetaplan.site.load import parse_scenario

TALL = [{"center": [50, 50, 0], "radius": 4, "height": 50}]  # through the whole band: never flown over


def problem_of(scenario, **settings):
    return build_problem(scenario, PlannerSettings.resolve(scenario, **settings))


def around_circle(a: float, radius: float) -> float:
    """Shortest route between two points at distance ``a`` on opposite sides of a circle's centre: two tangents and
    the arc between their touching points."""
    return 2 * math.sqrt(a * a - radius * radius) + radius * (math.pi - 2 * math.acos(radius / a))


def test_nothing_in_the_way_gives_the_straight_line():
    # the cylinder at (50, 80) is 21 m from the diagonal; its exact-model footprint is 4 + 1.5 = 5.5 m
    site = tiny_site(target=[90, 90, 25], obstacles=[{"center": [50, 80, 0], "radius": 4, "height": 50}])
    bound = find_corridors(problem_of(site, violation="exact")).bound
    assert bound.horizontal == pytest.approx(80 * math.sqrt(2), rel=1e-12)
    assert bound.length == pytest.approx(math.sqrt(2 * 80**2 + 5**2), rel=1e-12)


def test_a_single_cylinder_gives_the_tangent_route():
    # the diagonal from (10, 10) to (90, 90) passes the axis; footprint radius r + r_Q + r_F = 5.5 (less the
    # violation allowance); the inscribed 16-gon holds the disc of radius 5.5·cos(π/16), so the bound lies between
    bound = find_corridors(problem_of(tiny_site(obstacles=TALL), violation="exact")).bound
    a = 40 * math.sqrt(2)
    inner = 5.5 * (1 - VIOLATION_ALLOWANCE) * math.cos(math.pi / CIRCLE_SIDES)
    assert around_circle(a, inner) <= bound.length <= around_circle(a, 5.5)
    assert bound.length == pytest.approx(around_circle(a, 5.5), rel=2e-3)


def test_a_polygon_footprint_square():
    # square [4, 6] × [-1, 1] across the line (0, 0) → (10, 0): over its corners (4, ±1), (6, ±1)
    graph = visibility_graph(np.array([0.0, 0.0]), np.array([10.0, 0.0]), [shapely.box(4, -1, 6, 1)],
                             (np.array([-20.0, -20.0]), np.array([30.0, 20.0])))
    length, nodes = graph.shortest()
    assert length == pytest.approx(2 * math.sqrt(17) + 2, rel=1e-12)
    assert len(nodes) == 4


@pytest.mark.parametrize("z", [15.0, 25.0, 35.0])
def test_zone_radius_is_where_the_paper_model_starts_counting(z):
    # a horizontal leg at altitude z, passing at h from the axis of tiny's cylinder (top 20): V = 0 just outside
    # the zone radius, V > 0 just inside (z = 35 is above the paper zone: no zone, V = 0 at the axis)
    site = tiny_site()
    cost = PathCost(site, violation="paper", subdivisions=4)
    h = float(zone_radius(cost, np.array([z]))[0])

    def violation(distance):
        leg = np.array([[[0.0, 50 + distance, z], [100.0, 50 + distance, z]]])
        return cost.terms(leg).violation[0]

    if h == 0:
        assert z > 20 and violation(0.0) == 0
        return
    assert violation(h * (1 + 1e-9)) == 0 and violation(h * (1 - 1e-6)) > 0


def test_footprint_radii_are_the_extremes_over_the_altitudes():
    site = tiny_site(obstacles=[{"center": [50, 50, 0], "radius": 4, "height": 20},
                                {"center": [20, 70, 12], "radius": 3, "height": 40}])
    for model in ("paper", "exact"):
        cost = PathCost(site, violation=model)
        dense = zone_radius(cost, np.linspace(9.0, 31.0, 20001)[:, None])
        assert np.allclose(footprint_radii(cost, 9.0, 31.0, np.min), dense.min(axis=0), atol=1e-9)
        assert np.allclose(footprint_radii(cost, 9.0, 31.0, np.max), dense.max(axis=0), atol=1e-3)


def test_homotopy_keys_tell_the_sides_of_an_obstacle_apart():
    anchors = np.array([[5.0, 0.0]])
    left, right = np.array([[0, 0], [5, 2], [10, 0]]), np.array([[0, 0], [5, -2], [10, 0]])
    wide_left = np.array([[0, 0], [3, 4], [7, 4], [10, 0]])
    assert homotopy_key(left, anchors) != homotopy_key(right, anchors)
    assert homotopy_key(left, anchors) == homotopy_key(wide_left, anchors)


def test_bridge_seeds_are_distinct_corridors_and_the_first_is_collision_free(bridge):
    problem = problem_of(bridge)
    corridors = find_corridors(problem)
    keys = {homotopy_key(seed[:, :2], bridge.centers[:, :2]) for seed in corridors.seeds}
    assert len(corridors.seeds) >= 3 and len(keys) == len(corridors.seeds)
    first = corridors.seeds[0]
    assert certify(uav_paths(first, bridge.offsets), bridge).feasible
    assert problem.cost.terms(first[None]).length[0] >= corridors.bound.length


def test_a_colliding_plan_falls_back_to_a_corridor_path(bridge):
    # no weight on violations: theta-pso finds the straight line through the tower, which the certificate refuses;
    # the graph stage's fallback replaces it by the cheapest corridor path that passes
    data = bridge.model_dump(mode="json")
    data["planner"] = {"weights": {"violation": 0.0}}
    site = parse_scenario(data)
    colliding = plan(site, algorithm="theta-pso", particles=20, iterations=25)
    assert not colliding.feasible
    corridors = find_corridors(problem_of(site))
    repaired = fallback_to_corridor(colliding, corridors)
    assert repaired.feasible and repaired.status == "corridor-fallback" and "fallback" in repaired.extra
    assert any(np.array_equal(repaired.centroid, seed) for seed in corridors.seeds)


def test_the_plan_reports_its_gap(bridge):
    result = plan(bridge)  # the default: 110.29 m against the bound 109.33 m
    entry = result.extra["bound"]
    assert entry["covers_plan"] and entry["gap"] == pytest.approx(result.cost["length"] / entry["length"] - 1)
    assert 0 <= entry["gap"] < 0.05 and "of the lower bound" in entry["summary"]


def test_recorded_bridge_bound(bridge):
    # recorded (docs/bound.md); refresh if the footprints, CIRCLE_SIDES or the allowances change on purpose
    bound = find_corridors(problem_of(bridge)).bound
    assert bound.length == pytest.approx(109.3265, abs=1e-4) and bound.z_range == (27.5, 34.5)


def test_without_seeds_the_graph_stage_gives_the_same_bound_and_spends_nothing(bridge):
    """An unseeded algorithm's plan reports the bound without paying for the seeds' refinement."""
    problem = problem_of(bridge)
    full, bare = find_corridors(problem), find_corridors(problem, seeds=False)
    assert (bare.bound.length, bare.bound.z_range) == (full.bound.length, full.bound.z_range)
    np.testing.assert_array_equal(bare.bound.route, full.bound.route)
    assert bare.bound.length == pytest.approx(109.3265, abs=1e-4)
    assert bare.seeds == [] and bare.evaluations == 0 < full.evaluations and len(full.seeds) >= 1


def test_too_many_obstacles_for_the_graph_is_said_not_hidden():
    obstacles = [{"center": [5.0 + 7 * (k % 13), 5.0 + 7 * (k // 13), 0], "radius": 1, "height": 50}
                 for k in range(MAX_GRAPH_NODES // CIRCLE_SIDES + 1)]
    site = tiny_site(obstacles=obstacles, start=[1, 1, 20], target=[99, 99, 20])
    result = plan(site, particles=10, iterations=2)
    assert result.extra["bound"]["length"] is None and "more than the graph takes" in result.extra["bound"]["summary"]


def test_the_graph_stage_seeds_a_fifth_of_the_swarm_and_the_paper_variant_stays_pure(bridge):
    problem = problem_of(bridge)
    corridors = find_corridors(problem)
    population = problem.initial_population(np.random.default_rng(0), 100)
    line = population.copy()
    CorridorSeeds().apply(population, corridors, problem, np.random.default_rng(1))
    seeds = nodes_to_particles(np.array(corridors.seeds))
    assert np.array_equal(population[: len(seeds)], np.clip(seeds, problem.lower, problem.upper))  # exact copies
    assert not np.array_equal(population[len(seeds):20], line[len(seeds):20])  # jittered copies
    assert np.array_equal(population[20:], line[20:])  # share 0.2: the rest is the line initialisation
    assert get_pipeline("graph+theta-pso+cma-polish").seeds == CorridorSeeds()
    assert get_pipeline("theta-pso").seeds is None and not get_pipeline("pso").fallback
    for name in ("theta-pso-paper", "theta-pso", "pso"):  # unseeded: the first iteration's best is the line's
        result = plan(bridge, algorithm=name, particles=100, iterations=1, seed=4)
        first = problem(problem.initial_population(np.random.default_rng(4), 100)).min()
        assert result.history[0] == pytest.approx(first, rel=1e-12)
    seeded = plan(bridge, particles=100, iterations=1, seed=4)
    assert seeded.history[0] <= problem(seeds).min()


def test_a_prism_is_passed_around_its_grown_footprint():
    # square prism [45, 55]² (top 50) across the line y = 50, exact model: the footprint grown by r_Q + r_F = 1.5
    # (rounded corners). The route: tangent from the start to the corner arc about (45, 55), along y = 56.5, and
    # back down symmetrically. shapely's buffer chords lie inside the arcs, so the bound is at most the analytic route
    site = tiny_site(start=[10, 50, 20], target=[90, 50, 20],
                     obstacles=[{"polygon": [[45, 45], [55, 45], [55, 55], [45, 55]], "top": 50}])
    corridors = find_corridors(problem_of(site, violation="exact"))
    d = math.hypot(35, 5)
    turn = math.atan2(5, 35) + math.asin(1.5 / d)
    analytic = 2 * (math.sqrt(d * d - 1.5**2) + 1.5 * turn) + 10
    assert analytic - 0.01 <= corridors.bound.length <= analytic
    result = plan(site, violation="exact", particles=30, iterations=40)
    assert result.feasible and result.extra["bound"]["covers_plan"] and result.extra["bound"]["gap"] >= 0


def test_the_graphs_shortest_route_is_dijkstras():
    """A hand-made graph: 0 → 2 → 3 → 1 (1 + 1 + 1) beats the direct 0 → 1 (4) and 0 → 3 → 1 (2.5 + 1); with the
    edge 2-3 made long, 0 → 3 → 1; with no edge into 1, no route."""
    points = np.zeros((4, 2))
    edges = np.array([[0, 1], [0, 2], [0, 3], [1, 3], [2, 3]])
    graph = VisibilityGraph(points, edges, np.array([4.0, 1.0, 2.5, 1.0, 1.0]), np.zeros((0, 2)))
    assert graph.shortest() == (3.0, [0, 2, 3, 1])
    assert graph.shortest(np.array([4.0, 1.0, 2.5, 1.0, 9.0])) == (3.5, [0, 3, 1])
    cut = VisibilityGraph(points, edges[[1, 2, 4]], np.ones(3), np.zeros((0, 2)))
    assert cut.shortest() == (np.inf, [])


# --- over terrain and for the SPSO cost (find_terrain_corridors) ---------------------------------------------------


def write_pixels_dem(path, heights):
    """A GeoTIFF of ``heights`` (rows = y − 1, columns = x − 1 in ``frame: pixels``), no georeference."""
    import warnings

    import rasterio
    from rasterio.errors import NotGeoreferencedWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        with rasterio.open(path, "w", driver="GTiff", width=heights.shape[1], height=heights.shape[0], count=1,
                           dtype="float64") as dem:
            dem.write(heights, 1)
    return path


def plateau_site(tmp_path, **changes):
    """SPSO's conventions on a 101 × 101 px plateau 40 m high: one threat of radius 10 centred 5 px south of the
    line from (10, 50) to (90, 50), both ends 150 m above the ground, the SPSO cost."""
    data = {"name": "plateau", "bounds": {"x": [1, 101], "y": [1, 101], "z": [0, 400]},
            "start": [10, 50, 150], "target": [90, 50, 150],
            "altitude": {"min": 100, "max": 200, "reference": "ground", "applies_to": "centroid"},
            "terrain": {"dem": str(write_pixels_dem(tmp_path / "plateau.tif", np.full((101, 101), 40.0))),
                        "frame": "pixels", "sampling": "nearest"},
            "formation": {"offsets": [[0, 0, 0]], "uav_radius": 1},
            "obstacles": [{"center": [50, 45, 0], "radius": 10, "height": 100000}],
            "planner": {"cost": "spso", "waypoints": 6}}
    data.update(changes)
    return parse_scenario(data)


def around_offset_circle(half: float, offset: float, radius: float) -> float:
    """Shortest route between (−half, 0) and (half, 0) around a circle of ``radius`` centred ``offset`` below the
    midpoint, on the far side from the centre: two tangents of length √(d² − r²), d = √(half² + offset²), and
    the arc between their touching points, π − 2·atan(offset/half) − 2·acos(r/d)."""
    d = math.hypot(half, offset)
    arc = math.pi - 2 * math.atan(offset / half) - 2 * math.acos(radius / d)
    return 2 * math.sqrt(d * d - radius**2) + radius * arc


def test_the_terrain_stage_finds_the_shorter_corridor_and_bounds_the_spso_cost(tmp_path):
    # Every finite SPSO cost keeps its legs ≥ R + size = 11 px from the threat's axis, so the bound's route wraps the
    # 16-gon inscribed in that circle: between the hand-worked routes around radius 11·cos(π/16) and 11. The cheaper
    # corridor passes north of the threat (its centre is 5 px south of the line), and every J is at least 5·B.
    site = plateau_site(tmp_path)
    problem = problem_of(site)
    corridors = find_corridors(problem)
    bound = corridors.bound
    assert around_offset_circle(40, 5, 11 * math.cos(math.pi / CIRCLE_SIDES)) <= bound.horizontal
    assert bound.horizontal <= around_offset_circle(40, 5, 11) and bound.length == bound.horizontal  # level ends
    costs = problem.cost(np.array(corridors.seeds))
    keys = [homotopy_key(s[:, :2], site.centers[:, :2]) for s in corridors.seeds]
    assert len(corridors.seeds) == 2 and len(set(keys)) == 2  # north and south: the only corridors
    first = corridors.seeds[0]
    assert costs[0] < costs[1] and first[np.argmin(np.abs(first[:, 0] - 50)), 1] > 45  # north is cheaper
    assert np.all(costs >= 5 * bound.length) and np.all(np.isfinite(costs))
    assert all(certify(uav_paths(s, site.offsets), site).feasible for s in corridors.seeds)
    assert costs[0] <= 5 * around_offset_circle(40, 5, 11 + 10) + 1e-9  # no worse than wrapping the danger ring
    result = plan(site, particles=30, iterations=20)  # the default: seeded, counted, bounded
    assert result.evaluations == 30 * 20 + corridors.evaluations
    assert result.feasible and result.cost["total"] <= costs[0] + 1e-9
    assert result.extra["bound"]["covers_plan"] and result.extra["bound"]["gap"] >= 0


def test_the_chain_terms_add_up_to_the_cost_module(tmp_path):
    # the lattice and resampling searches add leg and node terms along a path: for the SPSO cost they are the cost
    # itself (J4 = 0 on a path that turns by less than 45°); for the paper's cost too while the path stays in the band
    site = plateau_site(tmp_path)
    problem = problem_of(site)
    view = ROUTE_VIEWS[SpsoCost](problem, (0.0, 400.0), (140.0, 240.0))
    path = np.array([[10, 50, 190], [30, 58, 185], [50, 62, 192], [70, 57, 188], [80, 54, 190], [85, 52, 191],
                     [88, 51, 190], [90, 50, 190]], dtype=float)
    legs = np.stack([path[:-1], path[1:]], axis=1)
    chain = view.leg_cost(problem, legs).sum() + view.node_cost(problem, path[1:-1]).sum()
    terms = problem.cost.terms(path[None])
    assert terms.violation[0] > 0 and terms.altitude[0] > 0 and terms.smoothness[0] == 0  # every term but J4 counts
    assert chain == pytest.approx(problem.cost(path[None])[0], rel=1e-12, abs=0)
    paper = problem_of(plateau_site(tmp_path, planner={"waypoints": 6}))
    view = ROUTE_VIEWS[PathCost](paper, (0.0, 400.0), (140.0, 240.0))
    chain = view.leg_cost(paper, legs).sum() + view.node_cost(paper, path[1:-1]).sum()
    assert paper.cost.terms(path[None]).violation[0] > 0 and paper.cost.terms(path[None]).altitude[0] == 0
    assert chain == pytest.approx(paper.cost(path[None])[0], rel=1e-12, abs=0)


@pytest.mark.parametrize("improving, passes", [(0, REFINE_PASSES), (2, 3), (4, 5), (100, MAX_REFINE_PASSES)])
def test_the_refinement_passes_until_a_pass_improves_nothing(tmp_path, monkeypatch, improving, passes):
    # REFINE_PASSES passes at least, then one more while the last improved, MAX_REFINE_PASSES at most; each pass
    # counts REFINE_ROUNDS + 1 paths beside its legs (none here), plus 1 for the path itself
    problem = problem_of(plateau_site(tmp_path))
    view = ROUTE_VIEWS[SpsoCost](problem, (0.0, 400.0), (140.0, 240.0))
    seed, calls = find_corridors(problem).seeds[0], []

    def one_pass(problem, best, best_f, view):
        calls.append(best_f)
        return best, (best_f[0], best_f[1] - 1.0) if len(calls) <= improving else best_f, 0

    monkeypatch.setattr(corridors_module, "_refine_pass", one_pass)
    _, evaluations = refine_path(problem, seed, view)
    assert len(calls) == passes and evaluations == 1 + passes * (REFINE_ROUNDS + 1)


def test_the_terrain_stage_threads_a_gap_in_a_ridge_with_the_default_cost(tmp_path):
    # A ridge 500 m high (above the box) across x = 49..53 with a gap at y = 70..80: no obstacle in the way of the
    # zone graph, so only the grid search over the DEM sees it. The shortest route bends at the gap's near pixel
    # corners (48.5, 69.5) and (53.5, 69.5): √(38.5² + 19.5²) + 5 + √(36.5² + 19.5²) = 89.54 px; the seed passes the
    # gap and clears the ground as the certificate asks, and the plan with the default cost is collision-free.
    heights = np.zeros((101, 101))
    heights[:, 48:53] = 500.0
    heights[69:80, 48:53] = 0.0  # rows y = 70..80
    data = {"name": "gap", "bounds": {"x": [1, 101], "y": [1, 101], "z": [0, 100]},
            "start": [10, 50, 30], "target": [90, 50, 30], "altitude": {"min": 20, "max": 40},
            "terrain": {"dem": str(write_pixels_dem(tmp_path / "gap.tif", heights)), "frame": "pixels",
                        "sampling": "nearest", "clearance": 1.0},
            "formation": {"offsets": [[0, 0, 0]], "uav_radius": 0.5},
            "obstacles": [{"center": [90, 10, 0], "radius": 1, "height": 5}]}  # out of the way
    site = parse_scenario(data)
    corridors = find_corridors(problem_of(site))
    first = corridors.seeds[0]
    crossing = np.interp(50.0, first[:, 0], first[:, 1])
    assert 70 <= crossing <= 80
    length = np.linalg.norm(np.diff(first[:, :2], axis=0), axis=1).sum()
    shortest = math.hypot(38.5, 19.5) + 5 + math.hypot(36.5, 19.5)
    assert shortest - 1e-9 <= length <= 1.1 * shortest
    assert certify(uav_paths(first, site.offsets), site).feasible
    result = plan(site, particles=30, iterations=30, waypoints=6)
    assert result.feasible and shortest - 1e-9 <= result.cost["length"] <= 1.1 * shortest, result.cost


def test_a_colliding_plan_over_terrain_falls_back_to_a_corridor_path(tmp_path):
    # the straight line through the threat has an infinite SPSO cost and fails the certificate; the fallback gives
    # the cheapest corridor seed that passes it
    site = plateau_site(tmp_path)
    settings = PlannerSettings.resolve(site)
    line = np.linspace(site.start_point, site.target_point, settings.waypoints + 2)
    colliding = make_plan(site, settings, line, np.zeros(1), 1, 0.0, "max-iterations")
    assert not colliding.feasible
    corridors = find_corridors(problem_of(site))
    repaired = fallback_to_corridor(colliding, corridors)
    assert repaired.feasible and repaired.status == "corridor-fallback"
    assert np.array_equal(repaired.centroid, corridors.seeds[0])
    # a stored fallback run verifies (its cost is the corridor path's, not the history's last: --resume keeps it);
    # an edited cost still does not
    terms = {k: repaired.cost[k] for k in ("length", "violation", "altitude")}
    record = RunRecord("graph+theta-pso+cma-polish", 0, 0, repaired.cost["total"], **terms, feasible=True,
                       clearance=None, iterations_to_converge=repaired.iterations_to_converge, evaluations=1,
                       status=repaired.status, elapsed_s=0.0, history=repaired.history, centroid=repaired.centroid)
    assert repaired.history[-1] != repaired.cost["total"] and verify_record(site, settings, record) is None
    edited = dataclasses.replace(record, cost=record.cost - 1.0)
    assert "is not its path's" in verify_record(site, settings, edited)


def test_the_terrain_stage_is_said_not_hidden_for_an_unknown_cost(tmp_path):
    problem = problem_of(plateau_site(tmp_path))
    problem.cost = object()
    corridors = find_corridors(problem)
    assert corridors.bound is None and not corridors.seeds and "no corridors are known" in corridors.note


def test_nodes_resting_on_one_point_are_spread_along_the_next_leg():
    # nodes 0-2 on the start, node 4 on the target: 0.1 % of the next (previous) leg in equal steps, nothing else moves
    path = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [30, 0, 0], [60, 40, 0], [60, 40, 0]], dtype=float)
    out = unpark(path)
    assert np.allclose(out[1:3], [[0.01, 0, 0], [0.02, 0, 0]], rtol=0, atol=1e-12)  # 30 m · 0.1 % / 3 steps
    assert np.allclose(out[4], [60 - 0.015, 40 - 0.02, 0], rtol=0, atol=1e-12)  # 0.1 % of 50 m back to node 3, / 2
    assert np.array_equal(out[[0, 3, 5]], path[[0, 3, 5]])
    assert path_length(out[None])[0] == pytest.approx(path_length(path[None])[0], rel=1e-12)


def test_seeds_around_a_prism_are_clear_of_its_zone():
    # a tall prism [45, 55] × [40, 60] across the line y = 50, the default (union) model: the seeds' vertices move out
    # onto the zone at their cruise altitude, as a cylinder's do, so neither seed pays J2 (before: J 4442, J2 0.004)
    # and the two sides, mirror images, are equally long (to the refinement's 0.1 %)
    site = tiny_site(start=[10, 50, 20], target=[90, 50, 20],
                     obstacles=[{"polygon": [[45, 40], [55, 40], [55, 60], [45, 60]], "top": 50}])
    problem = problem_of(site)
    corridors = find_corridors(problem)
    terms = problem.cost.terms(np.array(corridors.seeds))
    assert len(corridors.seeds) == 2 and np.all(terms.violation <= 1e-15) and np.all(terms.altitude == 0)
    assert terms.length[0] == pytest.approx(terms.length[1], rel=1e-3)
    assert corridors.bound.length < terms.length[0] < 1.03 * corridors.bound.length


def crossing(path: np.ndarray, y: float) -> np.ndarray:
    """Where the polyline ``path`` ``(L, 3)`` first crosses the line y = ``y``: (x, z)."""
    k = int(np.flatnonzero((path[:-1, 1] - y) * (path[1:, 1] - y) <= 0)[0])
    s = (y - path[k, 1]) / (path[k + 1, 1] - path[k, 1])
    return (path[k] + s * (path[k + 1] - path[k]))[[0, 2]]


def test_a_gap_narrower_than_the_zones_is_seeded_by_the_least_penalty_corridor():
    # a wall along y = 50 with a gap x ∈ [70, 80], off the start–target line; the paper's zone of a prism is
    # √(m² + 2·m·z) wide (m = r_Q + r_F = 1.5): 5.7 m at the band's floor z = 10, so the gap is shut at every altitude
    # of the band and the graph finds no route (no bound); below z = 7.58 two zones fit in 10 m. The least-penalty
    # seed crosses in the gap, diving below the band there (J3, no J2), and the plan from it is collision-free
    wall = [{"polygon": [[0, 48], [70, 48], [70, 52], [0, 52]], "top": 50},
            {"polygon": [[80, 48], [100, 48], [100, 52], [80, 52]], "top": 50}]
    site = tiny_site(start=[20, 10, 20], target=[30, 90, 20], obstacles=wall)
    problem = problem_of(site)
    corridors = find_corridors(problem)
    assert corridors.bound.length == np.inf and corridors.seeds and corridors.evaluations > 0
    seed = corridors.seeds[0]
    x, z = crossing(seed, 50.0)
    assert 70 < x < 80 and z < 7.58
    terms = problem.cost.terms(seed[None])
    assert terms.violation[0] == 0 and terms.altitude[0] > 0
    result = plan(site, particles=30, iterations=40)
    assert result.feasible and 70 < crossing(result.centroid, 50.0)[0] < 80


def test_a_seed_whose_refinement_clears_the_zones_is_not_dived(monkeypatch):
    # On the bridge the third route's seed pays J2 (β2·J2 ≈ 9.5 of J ≈ 150) and its refinement clears it (J2 = 0),
    # so dive_path is not tried: the seeds are those that trying it gave (its chain was not cheaper), for 4,236
    # evaluations instead of 7,357 (3 routes × 3 altitudes + 3 refinements of 1,409; the dive cost 3,121).
    from thetaplan.site.load import load_scenario
    problem = problem_of(load_scenario(None))
    dived, original = [], corridors_module.dive_path

    def counting(problem, path, view):
        dived.append(path)
        return original(problem, path, view)

    monkeypatch.setattr(corridors_module, "dive_path", counting)
    corridors = find_corridors(problem)
    assert dived == [] and corridors.evaluations == 9 + 3 * 1409
    monkeypatch.setattr(corridors_module, "DIVE_SHARE", -1.0)  # every seed pays "too much": each is dived
    forced = find_corridors(problem)
    assert len(dived) == 3 and forced.evaluations > corridors.evaluations
    assert all(np.array_equal(a, b) for a, b in zip(forced.seeds, corridors.seeds))


THIN_WALL = [{"polygon": [[0, 48], [45, 48], [45, 52], [0, 52]], "top": 80},
             {"polygon": [[53, 48], [100, 48], [100, 52], [53, 52]], "top": 80}]  # a gap x ∈ [45, 53], never overflown


def thin_wall_problem(**site):
    # the box's floor is the band's (10): no dive under the zones; 4 segments a leg
    site = tiny_site(**{"bounds": {"x": [0, 100], "y": [0, 100], "z": [10, 50]}, "start": [51.4, 20, 10],
                        "target": [51.4, 80, 10], "obstacles": THIN_WALL, **site})
    return site, problem_of(site, subdivisions=4)


def test_a_stretched_leg_pays_for_a_thin_zone_once():
    # one leg (51.4, 20) → (51.4, 80) at z = 10, 1.6 m from the gap's right corner (outside the exact zone, m = 1.5;
    # 6.4 m from the left one, outside its paper zone √(m² + 2·m·z) = 5.68 m): its 4 segments end at y = 35, 50, 65,
    # so the two either side of y = 50 both come within the right prism's zone, each V = 1 − √(1.6² + 10²)/11.5.
    # A segment clears the zone with both ends 5.45 m beyond the wall's faces (y ≤ 42.55, ≥ 57.45): 15 m of
    # stretch at one end (25 % of the leg, the least of the tried ones that works) leaves one segment paying
    _, problem = thin_wall_problem()
    start, target = problem.start, problem.target
    path = np.array([start + [0, 1e-3 * k, 0] for k in range(10)] + [target - [0, 1e-3, 0], target])
    v = 1 - math.sqrt(1.6**2 + 10**2) / 11.5
    pairs = (problem.waypoints + 1) * 4 * 2  # segments × prisms
    assert problem.cost.terms(path[None]).violation[0] * pairs == pytest.approx(2 * v, rel=1e-9)
    out, evaluations = corridors_module.stretched(problem, path)
    terms = problem.cost.terms(out[None])
    assert terms.violation[0] * pairs == pytest.approx(v, rel=1e-9) and terms.altitude[0] == 0
    assert terms.length[0] == pytest.approx(60 + 2 * 15, abs=0.01)  # 15 m out along the leg and back
    assert np.allclose(out[:, 0], 51.4) and evaluations == 1 + 11 * 9 * 9  # 11 legs of nonzero length
    assert corridors_module.stretched(problem, out)[0] is out  # nothing cheaper: kept as it is


def test_least_penalty_seeds_stretch_a_leg_across_a_thin_wall(monkeypatch):
    # the gap (8 m) is shut at every altitude of the box by the paper's zones (5.68 m at z = 10); without the stretch
    # the cheapest seed climbs the band to the box's ceiling (J 1506.5, J3 240); with it, one long leg from behind the
    # start (y < 20) through the gap pays the zone once (J 1124.8, J3 0), and the plan from it is collision-free
    site, problem = thin_wall_problem()
    corridors = find_corridors(problem)
    seed = corridors.seeds[0]
    assert corridors.bound.length == np.inf
    k = int(np.argmax(np.linalg.norm(np.diff(seed[:, :2], axis=0), axis=1)))
    assert seed[k, 1] < 20 and seed[k + 1, 1] > 57.45 and 45 < crossing(seed, 50.0)[0] < 53
    cost = float(problem.cost(seed[None])[0])
    monkeypatch.setattr(corridors_module, "stretched", lambda problem, path: (path, 0))
    unstretched = float(problem.cost(find_corridors(problem).seeds[0][None])[0])
    assert cost == pytest.approx(1124.80, abs=0.01) and unstretched == pytest.approx(1506.55, abs=0.01)
    monkeypatch.undo()
    result = plan(site, particles=30, iterations=40, subdivisions=4)
    assert result.feasible and 45 < crossing(result.centroid, 50.0)[0] < 53 and result.cost["total"] <= cost
