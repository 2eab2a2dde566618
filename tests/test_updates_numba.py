"""The optimisers' compiled updates equal their NumPy twins bit for bit, so numba changes speed, never results."""

import math

import numpy as np
import pytest

from thetaplan.kernels import policy
from thetaplan.kernels.policy import KERNEL_ENV, numba_available, twin
from thetaplan.cost import PathCost
from thetaplan.encoding import decode, decode_sine
from thetaplan.optimizers import get_algorithm
from thetaplan.optimizers.polish import (covariance_rows, move_mean, pair_ranks, polish_batch, polish_steps,
                                         standard_normals)
from thetaplan.optimizers.swarm import swarm_step
from thetaplan.problem import PathProblem

pytestmark = pytest.mark.skipif(not numba_available(), reason="no numba")


def swarm_inputs(rng, n=40, dims=7, per_dimension=True, ring=False):
    """A swarm near ±π/2 with large velocities, so that many components hit the bounds and the velocity clamp."""
    low, high = np.full(dims, -math.pi / 2), np.full(dims, math.pi / 2)
    position = rng.uniform(low, high, (n, dims))
    velocity = rng.normal(0, 2, (n, dims))
    personal_best = rng.uniform(low, high, (n, dims))
    social = rng.uniform(low, high, (n if ring else 1, dims))
    r1, r2 = rng.random((2, n, dims if per_dimension else 1))
    return position, velocity, personal_best, social, r1, r2, 0.83, 2.0, 1.7, np.full(dims, 1.2), low, high


@pytest.mark.parametrize("per_dimension", [True, False])
@pytest.mark.parametrize("ring", [True, False])
def test_swarm_step_twins_agree_bit_for_bit(per_dimension, ring):
    from thetaplan.kernels import updates_numba

    args = swarm_inputs(np.random.default_rng(7), per_dimension=per_dimension, ring=ring)
    position, velocity = swarm_step(*args)
    fused_position, fused_velocity = updates_numba.swarm_step(*args)
    assert np.mean(np.abs(position) == math.pi / 2) > 0.05, "the case should exercise the bounds"
    np.testing.assert_array_equal(fused_position, position)
    np.testing.assert_array_equal(fused_velocity, velocity)
    assert np.array_equal(args[0], swarm_inputs(np.random.default_rng(7))[0]), "inputs must not be modified"


@pytest.mark.parametrize("lam", [9, 10, 1])
def test_polish_batch_twins_agree_bit_for_bit(lam):
    """Odd λ: the last draw has no mirror; λ = 1: one row; steps large enough that the clip to [0, 1] acts."""
    from thetaplan.kernels import updates_numba

    rng = np.random.default_rng(lam)
    step = rng.normal(0, 0.4, ((lam + 1) // 2, 6))
    mean, span, lower = rng.random(6), rng.uniform(1, 50, 6), rng.uniform(-20, 20, 6)
    u, fused_u = np.empty((lam, 6)), np.full((lam, 6), np.nan)
    x = polish_batch(step, mean, span, lower, u)
    fused_x = updates_numba.polish_batch(step, mean, span, lower, fused_u)
    np.testing.assert_array_equal(fused_u, u)
    np.testing.assert_array_equal(fused_x, x)
    assert u.shape == (lam, 6)
    assert np.any(u == 0.0) or np.any(u == 1.0) or lam == 1


@pytest.mark.parametrize("lam, clipped", [(8, False), (7, False), (8, True)])
def test_polish_steps_twins_agree_bit_for_bit(lam, clipped):
    """Ranked rows from both halves of the batch (mirrors included; odd λ: one short), a batch inside the box and
    one with a point on its boundary."""
    from thetaplan.kernels import updates_numba

    rng = np.random.default_rng(lam)
    p = (lam + 1) // 2
    u, z = rng.uniform(0.1, 0.9, (lam, 6)), rng.normal(size=(p, 6))
    if clipped:
        u[lam - 1, 2] = 1.0
    rows = rng.permutation(lam)[:p]
    mean, sigma = rng.random(6), 0.03
    y, white, inside = polish_steps(u, rows, mean, sigma, z)
    fused_y, fused_white, fused_inside = updates_numba.polish_steps(u, rows, mean, sigma, z)
    np.testing.assert_array_equal(fused_y, y)
    np.testing.assert_array_equal(fused_white, white)
    assert fused_inside == inside == (not clipped)
    np.testing.assert_array_equal(white, np.where((rows >= p)[:, None], -z[rows % p], z[rows % p]))


@pytest.mark.parametrize("lam", [10, 9, 4, 1, 2, 33, 200, 513])
def test_pair_ranks_twins_agree_bit_for_bit(lam):
    """Ties (within a pair, between pairs, ±0), infinities and an odd λ (the last draw has no mirror): the same rows
    in the same order, each the better of its pair, best first."""
    from thetaplan.kernels import updates_numba

    p = (lam + 1) // 2
    for seed in range(40):
        rng = np.random.default_rng(seed)
        fitness = rng.choice([0.0, -0.0, 1.0, 2.5, 2.5, np.inf, rng.random()], size=lam)
        ranks = pair_ranks(fitness, p)
        np.testing.assert_array_equal(updates_numba.pair_ranks(fitness, p), ranks)
        assert sorted(ranks % p) == list(range(p))
        best = np.minimum(fitness[:p], np.append(fitness[p:], np.inf)[:p])
        assert np.array_equal(fitness[ranks], np.sort(best)) and ranks.dtype == np.int64


def covariance_rows_into(function, y, path_c, *args):
    """``function`` (a covariance_rows twin) on a copy of p_c and fresh buffers laid out as the polish's: the moved
    p_c, the rows, the weighted rows (the transpose of a C-ordered array) and a C decayed by 0.3."""
    path, rows, weighted = path_c.copy(), np.empty((len(y) + 1, y.shape[1])), np.empty((len(y) + 1, y.shape[1])).T
    cov = np.arange(float(y.shape[1] ** 2)).reshape(y.shape[1], -1)
    function(y, path, *args, rows, weighted, cov, 0.3)
    return path, weighted, rows, cov


def test_covariance_rows_twins_agree_bit_for_bit():
    """p_c moved in place, then the rows and the weighted rows, as NumPy's ``rows.T * w`` computes them, in the
    polish's buffers, and C decayed in place; a zero norm is floored."""
    from thetaplan.kernels import updates_numba

    rng = np.random.default_rng(3)
    y, path_c, y_w, weights = rng.normal(size=(6, 5)), rng.normal(size=5), rng.normal(size=5), rng.normal(size=7)
    norms2 = np.array([2.0, 0.0, 0.3])
    args = (0.9, 0.07, y_w, norms2, weights, 3)
    expected = covariance_rows_into(covariance_rows, y, path_c, *args)
    for fused, want in zip(covariance_rows_into(updates_numba.covariance_rows, y, path_c, *args), expected):
        np.testing.assert_array_equal(fused, want)
    moved_path, weighted, rows, cov = expected
    np.testing.assert_array_equal(cov, np.arange(25.0).reshape(5, 5) * 0.3)  # C's decay, in place
    np.testing.assert_array_equal(rows[:-1], y)
    np.testing.assert_array_equal(rows[-1], moved_path)
    np.testing.assert_array_equal(moved_path, 0.9 * path_c + 0.07 * y_w)
    w = weights.copy()
    w[3:6] *= 5 / np.maximum(norms2, 1e-300)  # the negative weights' steps scaled by n/‖A⁻¹ y‖² (eq. 46)
    np.testing.assert_array_equal(weighted, rows.T * w)
    assert weighted[0, 4] == y[4, 0] * (weights[4] * (5 / 1e-300))  # row 4: the second negative weight, floored


def test_the_move_mean_twins_agree_bit_for_bit():
    """m and p_σ moved in place, each element as m + σ·y_w and decay·p_σ + gain·w."""
    from thetaplan.kernels import updates_numba

    x, y, path, white = np.random.default_rng(8).normal(size=(4, 30))
    moved = {}
    for name, function in (("numpy", move_mean), ("numba", updates_numba.move_mean)):
        mean, path_sigma = x.copy(), path.copy()
        function(mean, 0.3, y, path_sigma, 0.7, 1.3e-3, white)
        moved[name] = mean, path_sigma
    for fused, expected in zip(moved["numba"], moved["numpy"]):
        np.testing.assert_array_equal(fused, expected)
    np.testing.assert_array_equal(moved["numpy"][0], x + 0.3 * y)
    np.testing.assert_array_equal(moved["numpy"][1], 0.7 * path + 1.3e-3 * white)


def test_standard_normals_twins_draw_the_same_numbers():
    """numba's Generator runs numpy's ziggurat on the same bit generator: the same numbers, tails and wedges
    included (4.5 million draws reach |z| > 5), and the generator left in the same state."""
    from thetaplan.kernels import updates_numba

    ours, theirs = np.random.default_rng(12), np.random.default_rng(12)
    for rows in (1, 7, 1500):
        for _ in range(2):
            np.testing.assert_array_equal(updates_numba.standard_normals(ours, rows, 30),
                                          standard_normals(theirs, rows, 30))
    big = updates_numba.standard_normals(ours, 150_000, 30)
    np.testing.assert_array_equal(big, standard_normals(theirs, 150_000, 30))
    assert np.abs(big).max() > 5 and ours.bit_generator.state == theirs.bit_generator.state


def test_decode_sine_twins_agree_bit_for_bit():
    from thetaplan.kernels import updates_numba

    rng = np.random.default_rng(5)
    lower, upper = rng.uniform(-100, 0, 11), rng.uniform(1, 100, 11)
    theta = rng.uniform(-math.pi / 2, math.pi / 2, (30, 11))
    theta[0], theta[1] = math.pi / 2, -math.pi / 2  # the bounds, where the clip acts
    sine = np.sin(theta)
    np.testing.assert_array_equal(updates_numba.decode_sine(sine, lower, upper), decode_sine(sine, lower, upper))
    x = decode(theta, lower, upper)
    assert np.all(x >= lower) and np.all(x <= upper)


def test_twin_follows_the_kernel_switch(monkeypatch):
    monkeypatch.setenv(KERNEL_ENV, "numpy")
    assert twin(swarm_step) is swarm_step
    monkeypatch.delenv(KERNEL_ENV)
    assert twin(swarm_step) is not swarm_step and twin(swarm_step).__name__ == "swarm_step"
    monkeypatch.setattr(policy, "numba_available", lambda: False)
    assert twin(swarm_step) is swarm_step


@pytest.mark.parametrize("name", ["theta-pso", "theta-pso-paper", "pso"])
def test_a_seeded_run_is_the_same_with_and_without_the_compiled_updates(name, monkeypatch, bridge):
    """Same cost kernel, same seed: the whole run (best point and history) is identical whether the optimiser's
    updates run in NumPy or compiled."""
    problem = PathProblem(bridge, PathCost(bridge, kernel="numpy"), 4)
    results = []
    for env in ("numpy", "numba"):
        monkeypatch.setenv(KERNEL_ENV, env)
        rng = np.random.default_rng(11)
        opt = get_algorithm(name).create(problem.lower, problem.upper, problem.initial_population(rng, 20), rng)
        results.append(opt.run(problem, 40))
    np.testing.assert_array_equal(results[0].x, results[1].x)
    np.testing.assert_array_equal(results[0].history, results[1].history)
