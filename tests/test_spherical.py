"""SPSO's spherical-vector encoding: the published conversion by hand, clipping, round trips, the planner's use."""

import math

import numpy as np
import pytest

from thetaplan.planner import PlannerSettings, build_problem, plan
from thetaplan.problem import SphericalProblem, centroid_box
from thetaplan.spherical import SphericalFrame, clipped_walk

START, TARGET = np.array([0.0, 0.0, 10.0]), np.array([30.0, 40.0, 10.0])


def frame(paper_angles=True, ground=None, nodes=2, band=(5.0, 20.0)):
    kwargs = {} if ground is None else {"ground": ground}
    return SphericalFrame(START, TARGET, np.array([-100.0, -100.0]), np.array([100.0, 100.0]), band, nodes,
                          paper_angles=paper_angles, **kwargs)


def test_bounds_are_the_published_ones():
    lower, upper = frame().bounds()
    phi0 = math.atan2(40, 30)
    # r ≤ 2·|target − start| / n = 2·50/2 = 50; ψ ∈ ±π/4; φ ∈ φ0 ± π/4 (layout r, r, ψ, ψ, φ, φ)
    np.testing.assert_allclose(lower, [0, 0, -math.pi / 4, -math.pi / 4, phi0 - math.pi / 4, phi0 - math.pi / 4])
    np.testing.assert_allclose(upper, [50, 50, math.pi / 4, math.pi / 4, phi0 + math.pi / 4, phi0 + math.pi / 4])


def test_published_conversion_by_hand():
    """Node 1: r = 2, ψ = π/6, φ = π/3 → x = r cos ψ sin φ = 1.5, y = r cos ψ cos φ = √3/2, z = 10 + r sin ψ = 11;
    node 2 from node 1: r = 4, ψ = 0, φ = 0 → (1.5, √3/2 + 4, 11). The consistent variant swaps sin φ and cos φ."""
    particle = np.array([[2.0, 4.0, math.pi / 6, 0.0, math.pi / 3, 0.0]])
    paper = frame().to_nodes(particle)[0]
    s3 = math.sqrt(3)
    np.testing.assert_allclose(paper, [START, [1.5, s3 / 2, 11.0], [1.5, s3 / 2 + 4, 11.0], TARGET], atol=1e-12)
    consistent = frame(paper_angles=False).to_nodes(particle)[0]
    np.testing.assert_allclose(consistent[1:3], [[s3 / 2, 1.5, 11.0], [s3 / 2 + 4, 1.5, 11.0]], atol=1e-12)


def test_each_node_is_clipped_and_the_next_starts_from_the_clipped_one():
    """ψ = π/4 with r = 20 climbs 14.14 m: clipped to the band's top 20 (above ground 0.5·x), then ψ = −π/4 with
    r = 2√2 descends 2 m from 20, not from 24.14."""
    f = frame(ground=lambda xy: 0.5 * xy[..., 0])
    particle = np.array([[20.0, 2 * math.sqrt(2), math.pi / 4, -math.pi / 4, math.pi / 2, math.pi / 2]])
    nodes = f.to_nodes(particle)[0]
    x1 = 20 * math.cos(math.pi / 4)
    np.testing.assert_allclose(nodes[1], [x1, 0.0, 20.0 + 0.5 * x1], atol=1e-12)
    np.testing.assert_allclose(nodes[2], [x1 + 2.0, 0.0, 18.0 + 0.5 * (x1 + 2.0)], atol=1e-12)


def test_clipped_walk_equals_the_step_by_step_loop():
    rng = np.random.default_rng(1)
    origin, steps = rng.uniform(-1, 1, (40, 3)), rng.normal(0, 0.6, (40, 7, 3))
    low, high = np.array([-1.0, -2.0, -1.0]), np.array([1.0, 2.0, 1.0])
    expected = np.empty_like(steps)
    for i in range(40):
        p = origin[i]
        for j in range(7):
            p = np.clip(p + steps[i, j], low, high)
            expected[i, j] = p
    np.testing.assert_array_equal(clipped_walk(origin, steps, low, high), expected)


@pytest.mark.parametrize("paper_angles", [True, False])
def test_round_trip_nodes_to_spherical_to_nodes(paper_angles):
    f = frame(paper_angles, ground=lambda xy: 0.1 * xy[..., 1], nodes=4)
    lower, upper = f.bounds()
    rng = np.random.default_rng(2)
    particles = rng.uniform(lower, upper, (50, 12))
    particles[:, :4] *= 0.2  # short steps: no node reaches the band's limits or the map's, so nothing is clipped
    particles[:, 4:8] *= 0.2
    nodes = f.to_nodes(particles)
    np.testing.assert_allclose(f.to_particles(nodes), particles, atol=1e-12)
    np.testing.assert_allclose(f.to_nodes(f.to_particles(nodes)), nodes, atol=1e-12)


def test_spherical_problem_on_the_bridge(bridge):
    settings = PlannerSettings(algorithm="spso-paper", particles=8, iterations=4, init="uniform")
    problem = build_problem(bridge, settings)
    assert isinstance(problem, SphericalProblem) and problem.frame.paper_angles
    assert not build_problem(bridge, PlannerSettings(algorithm="spso")).frame.paper_angles
    x = problem.initial_population(np.random.default_rng(0), 8)
    assert np.all((x >= problem.lower) & (x <= problem.upper))
    low, high = centroid_box(bridge)
    nodes = problem.nodes(x)
    assert np.all(nodes[:, 1:-1] >= np.array([*low[:2], bridge.altitude.min]) - 1e-9)
    assert np.all(nodes[:, 1:-1] <= np.array([*high[:2], bridge.altitude.max]) + 1e-9)
    np.testing.assert_allclose(problem(x), problem.cost.terms(nodes).total)
    line = build_problem(bridge, PlannerSettings(algorithm="spso")).initial_population(np.random.default_rng(0), 8)
    assert line.shape == (8, 30)
    result = plan(bridge, settings)
    assert result.evaluations == 32 and len(result.history) == 4
    np.testing.assert_allclose(result.centroid[[0, -1]], [bridge.start_point, bridge.target_point])


def test_spherical_problem_over_terrain_keeps_nodes_in_the_band_above_the_ground():
    """SPSO's own site: heights above the DEM, band 100..200 above the ground, map = the DEM's pixels."""
    from thetaplan.site.load import embedded_scenario_path, load_scenario

    site = load_scenario(embedded_scenario_path("christmas-island-spso"))
    problem = build_problem(site, PlannerSettings.resolve(site, algorithm="spso-paper", init="uniform"))
    nodes = problem.nodes(problem.initial_population(np.random.default_rng(0), 40))[:, 1:-1]
    above = nodes[..., 2] - site.ground_height(nodes[..., :2])
    assert np.all((above >= 100 - 1e-9) & (above <= 200 + 1e-9))
    assert np.all((nodes[..., :2] >= [1, 1]) & (nodes[..., :2] <= [1045, 879]))
    paths = problem.nodes(problem.initial_population(np.random.default_rng(1), 5))
    np.testing.assert_allclose(problem.nodes(problem.frame.to_particles(paths)), paths, atol=1e-9,
                               err_msg="decoded (clipped) paths are a fixed point of encode → decode")


def test_r_max_on_terrain_is_spsos_from_the_heights_above_ground():
    """SPSO's code: r_max = 2‖target − start‖ / v with both ends 150 m above the ground on Christmas Island, so
    Δz = 0: 2·hypot(600, 700) / 10 = 184.3909 (absolute altitudes, 366.9 m at the start, would give 184.67)."""
    from thetaplan.site.load import embedded_scenario_path, load_scenario

    site = load_scenario(embedded_scenario_path("christmas-island-spso"))
    problem = build_problem(site, PlannerSettings.resolve(site, algorithm="spso-paper"))
    assert problem.upper[0] == pytest.approx(2 * math.hypot(600, 700) / 10, rel=1e-12)
