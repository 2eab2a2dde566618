"""Property-based tests (hypothesis) of the numerics: encoding, cost, certificate, rotations, NaN handling."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from badfiles import bridge_data
from thetaplan.certificate import certify
from thetaplan.site.validity import clearances
from thetaplan.cost import PathCost
from thetaplan.encoding import HALF_PI, decode, encode, nodes_to_particles, particles_to_nodes
from thetaplan.formation import rotation_matrix
from thetaplan.optimizers import PSO, ThetaPSO
from thetaplan.planner import plan, read_plan
from thetaplan.site.schema import Scenario

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@st.composite
def boxes(draw, dims=st.integers(1, 12)):
    """A box ``lower < upper`` of ``dims`` dimensions, widths from 1 mm to 10 km."""
    n = draw(dims)
    lower = draw(hnp.arrays(float, n, elements=finite))
    width = draw(hnp.arrays(float, n, elements=st.floats(1e-3, 1e4)))
    return lower, lower + width


# --- encoding (eq. (5)) ---

@FAST
@given(boxes(), st.data())
def test_decode_never_leaves_the_box(box, data):
    lower, upper = box
    extremes = st.sampled_from([HALF_PI, -HALF_PI, np.nextafter(HALF_PI, 2), np.nextafter(-HALF_PI, -2)])
    theta = data.draw(hnp.arrays(float, lower.shape, elements=extremes | st.floats(-10, 10)))
    x = decode(theta, lower, upper)
    assert np.all(x >= lower) and np.all(x <= upper)


@FAST
@given(boxes(), st.data())
def test_encode_then_decode_is_the_identity(box, data):
    lower, upper = box
    u = data.draw(hnp.arrays(float, lower.shape, elements=st.floats(0, 1)))
    x = lower + u * (upper - lower)
    theta = encode(x, lower, upper)
    assert np.all(np.abs(theta) <= HALF_PI)
    np.testing.assert_allclose(decode(theta, lower, upper), x, rtol=0, atol=1e-9 * np.max(np.abs(upper) + 1))


@FAST
@given(st.integers(1, 6), st.integers(1, 8), st.data())
def test_particles_and_nodes_round_trip(n, v, data):
    x = data.draw(hnp.arrays(float, (n, 3 * v), elements=finite))
    start, target = np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0])
    nodes = particles_to_nodes(x, start, target)
    assert nodes.shape == (n, v + 2, 3)
    assert np.all(nodes[:, 0] == start) and np.all(nodes[:, -1] == target)
    assert np.array_equal(nodes_to_particles(nodes), x)


# --- cost (eqs. (9)-(19)) ---

def scenario_with(obstacles: list[dict], **changes) -> Scenario:
    """A scenario from the bridge's data with other obstacles (pydantic validation only, any geometry)."""
    return Scenario.model_validate({**bridge_data(), "obstacles": obstacles, **changes})


obstacle = st.fixed_dictionaries({
    "center": st.tuples(st.floats(0, 101), st.floats(0, 141), st.floats(0, 10)).map(list),
    "radius": st.floats(0.5, 10),
    "height": st.floats(12, 60),
})


def paths(n: int, L: int, low=(0.0, 0.0, 0.01), high=(101.0, 141.0, 40.0)):
    """``n`` paths of ``L`` nodes inside the box ``low``-``high``, above ground."""
    return hnp.arrays(float, (n, L, 3), elements=st.floats(0, 1)).map(
        lambda u: np.asarray(low) + u * (np.asarray(high) - np.asarray(low)))


@FAST
@given(st.lists(obstacle, min_size=1, max_size=6), paths(4, 5, low=(0.0, 0.0, 1.01)), st.sampled_from(["paper", "exact"]))
def test_cost_terms_are_finite_and_non_negative_above_ground(obstacles, nodes, violation):
    terms = PathCost(scenario_with(obstacles), violation=violation, subdivisions=3).terms(nodes)
    for term in (terms.length, terms.violation, terms.altitude, terms.total):
        assert np.all(np.isfinite(term)) and np.all(term >= 0)


@FAST
@given(st.lists(obstacle, min_size=2, max_size=6), paths(3, 4), st.sampled_from(["paper", "exact"]), st.randoms())
def test_cost_is_invariant_to_obstacle_order(obstacles, nodes, violation, random):
    shuffled = obstacles[:]
    random.shuffle(shuffled)
    a = PathCost(scenario_with(obstacles), violation=violation, subdivisions=3).terms(nodes).total
    b = PathCost(scenario_with(shuffled), violation=violation, subdivisions=3).terms(nodes).total
    np.testing.assert_allclose(a, b, rtol=1e-12)


far_obstacle = st.fixed_dictionaries({
    "center": st.tuples(st.floats(150, 300), st.floats(-100, 240), st.floats(0, 10)).map(list),
    "radius": st.floats(0.5, 10),
    "height": st.floats(12, 60),
})


@FAST
@given(st.lists(far_obstacle, min_size=1, max_size=6), paths(4, 5, high=(50.0, 141.0, 40.0)),
       st.sampled_from(["paper", "exact"]))
def test_no_violation_far_from_every_obstacle(obstacles, nodes, violation):
    """Paths with x ≤ 50 m, obstacles beyond x = 150 m: 100 m exceeds every safe radius here (paper's r_s ≤ 25 m)."""
    terms = PathCost(scenario_with(obstacles), violation=violation, subdivisions=3).terms(nodes)
    assert np.all(terms.violation == 0)


# --- certificate: exact segment-versus-cylinder against dense sampling ---

SAMPLES = 4001


@settings(max_examples=150, deadline=None)
@given(
    st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(0, 10)),  # cylinder base centre
    st.floats(0.5, 10), st.floats(1, 30), st.floats(0.1, 1.0),  # radius, height above base, uav radius
    st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.floats(0.1, 50)),
    st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.floats(0.1, 50)),
    st.booleans(),  # a level segment
)
def test_certificate_agrees_with_dense_sampling(base, radius, tall, r_q, p0, p1, level):
    p0, p1 = np.array(p0), np.array(p1)
    if level:
        p1[2] = p0[2]
    top = base[2] + tall
    scenario = scenario_with([{"center": list(base), "radius": radius, "height": top}],
                             bounds={"x": [-30, 30], "y": [-30, 30], "z": [0, 50]},
                             formation={"offsets": [[0, 0, 0], [1, 1, 1]], "uav_radius": r_q})
    exact = clearances(np.stack([p0, p1])[None], scenario)[0, 0, 0]
    t = np.linspace(0, 1, SAMPLES)[:, None]
    points = p0 + t * (p1 - p0)
    in_range = (points[:, 2] >= base[2] - r_q) & (points[:, 2] <= top + r_q)
    step = np.linalg.norm(p1 - p0) / (SAMPLES - 1)
    if not in_range.any():  # wholly above or below, or grazing the z range between two samples
        assert exact == np.inf or np.min(np.abs(points[:, 2] - np.clip(points[:, 2], base[2] - r_q, top + r_q))) <= step
        return
    sampled = np.min(np.hypot(points[in_range, 0] - base[0], points[in_range, 1] - base[1])) - radius
    assert exact <= sampled + 1e-9  # the exact minimum is over the whole in-range part
    assert sampled - exact <= step + 1e-9  # and a sample lies within one step of its minimiser
    verdict = certify(np.stack([p0, p1])[None], scenario).feasible
    if abs(sampled - r_q) > step:
        assert verdict == (sampled >= r_q)


# --- rotation matrices (eq. (2)) ---

angles = hnp.arrays(float, st.integers(1, 20), elements=st.floats(-2 * np.pi, 2 * np.pi))


@FAST
@given(angles, st.data())
def test_rotation_matrices_are_proper_and_invert_by_transpose(roll, data):
    pitch = data.draw(hnp.arrays(float, roll.shape, elements=st.floats(-2 * np.pi, 2 * np.pi)))
    yaw = data.draw(hnp.arrays(float, roll.shape, elements=st.floats(-2 * np.pi, 2 * np.pi)))
    r_of = rotation_matrix(roll, pitch, yaw)
    assert r_of.shape == (len(roll), 3, 3)
    r_fo = np.swapaxes(r_of, -1, -2)  # R_FO = R_OFᵀ
    eye = np.broadcast_to(np.eye(3), r_of.shape)
    np.testing.assert_allclose(r_of @ r_fo, eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r_of), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.inv(r_of), r_fo, atol=1e-12)


# --- no NaN reaches a plan ---

@pytest.mark.parametrize("algorithm", [ThetaPSO, PSO])
def test_nan_fitness_counts_as_the_worst(algorithm):
    rng = np.random.default_rng(3)
    lower, upper = np.zeros(4), np.ones(4)

    def objective(x):  # NaN for every particle whose first coordinate exceeds 0.3
        f = np.sum((x - 0.5) ** 2, axis=1)
        return np.where(x[:, 0] > 0.3, np.nan, f)

    seen = []
    result = algorithm(lower, upper, rng.uniform(size=(12, 4)), rng).run(
        lambda x: seen.append(objective(x)) or seen[-1], 15)
    values = np.concatenate(seen)
    assert np.isfinite(result.fun) and not np.isnan(result.history).any()
    assert result.fun == np.nanmin(values)
    assert result.x[0] <= 0.3


def test_an_objective_that_is_always_nan_yields_inf_not_nan():
    rng = np.random.default_rng(0)
    result = ThetaPSO(np.zeros(2), np.ones(2), rng.uniform(size=(5, 2)), rng).run(
        lambda x: np.full(len(x), np.nan), 4)
    assert result.fun == np.inf and np.all(result.history == np.inf)
    assert np.all(np.isfinite(result.x))


def test_a_plan_with_non_finite_numbers_writes_null_and_reads_back(bridge, tmp_path, monkeypatch):
    from thetaplan.problem import PathProblem

    monkeypatch.setattr(PathProblem, "__call__", lambda self, x: np.full(len(x), np.nan))
    p = plan(bridge, particles=4, iterations=3, seed=0)
    assert np.all(p.history == np.inf)
    p = dataclasses.replace(p, cost={**p.cost, "total": float("nan"), "altitude": float("inf")})
    path = p.write(tmp_path / "plan.json")
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    data = json.loads(text)
    assert data["history"] == [None] * 3 and data["cost"]["total"] is None and data["cost"]["altitude"] is None
    assert np.all(read_plan(path).history == np.inf)
