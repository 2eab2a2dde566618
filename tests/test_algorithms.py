"""The field's algorithms (SPSO, QPSO, GA, ABC): registry names and aliases, convergence on a sphere, and the
faithful variants' first iteration worked out from the published equations with the same random draws."""

import logging

import numpy as np
import pytest

from thetaplan.optimizers import ALIASES, DEFAULT_PIPELINE, REGISTRY, get_algorithm, register
from thetaplan.optimizers import _noted as noted_aliases
from thetaplan.optimizers.bees import ArtificialBeeColony, fitness_value
from thetaplan.optimizers.qpso import QPSO, QPSOParams
from thetaplan.optimizers.spso import PAPER_SPSO, SPSO
from thetaplan.optimizers.base import sanitize
from thetaplan.optimizers.swarm import ThetaPSO, swarm_step
from thetaplan.planner import PlannerSettings, build_problem
from thetaplan.site.load import embedded_scenario_path, load_scenario

LOWER, UPPER = np.array([-1.0, 0.0, 2.0, -3.0]), np.array([1.0, 5.0, 3.0, 3.0])
OPTIMUM = np.array([0.3, 1.0, 2.5, -2.0])


def sphere(x):
    return np.sum((x - OPTIMUM) ** 2, axis=1)


@pytest.mark.parametrize("name", ["spso-paper", "spso", "qpso", "ga", "abc"])
def test_converges_on_a_sphere(name):
    algorithm = get_algorithm(name)
    rng = np.random.default_rng(3)
    opt = algorithm.create(LOWER, UPPER, rng.uniform(LOWER, UPPER, (20, 4)), rng)
    result = opt.run(sphere, 150)
    assert result.nfev == 3000 and len(result.history) == 150
    assert result.fun < 1e-3, f"{name} ends at {result.fun} on a 4-D sphere"
    assert np.all(np.diff(result.history) <= 0)


def test_names_say_what_runs_and_the_old_name_is_an_alias(caplog):
    assert DEFAULT_PIPELINE == "theta-pso+cma-polish" and REGISTRY[DEFAULT_PIPELINE].params.polish_share == 0.7
    assert get_algorithm("theta-pso-paper").params.polish_share == 0
    assert "theta-pso" in ALIASES and "theta-pso" not in REGISTRY
    noted_aliases.discard("theta-pso")
    with caplog.at_level(logging.WARNING):
        assert get_algorithm("theta-pso") is REGISTRY[DEFAULT_PIPELINE]
        get_algorithm("theta-pso")
    notes = [r.getMessage() for r in caplog.records]
    assert len(notes) == 1 and "now called 'theta-pso+cma-polish'" in notes[0], "the note is shown once"
    with pytest.raises(ValueError, match="already registered"):
        register("pso", ThetaPSO, None, "again")
    with pytest.raises(ValueError, match="already registered"):
        register("theta-pso", ThetaPSO, None, "the alias's name")
    assert {REGISTRY[n].encoding for n in ("spso-paper", "spso", "qpso")} == {"spherical-paper", "spherical", "box"}


def test_spso_first_iteration_by_hand():
    """Two particles in [0, 1]², costs 3 and 1, so gbest = particle 1 = (0.6, 0.9). Iteration 1 (w = 1, c1 = c2 =
    1.5, |v| ≤ 0.5): particle 0 draws r1, r2 per dimension, v = 1.5·r2·(g − x) (its pbest is x) → x' = x + v; it is
    told cost 0.5, so the global best is x' at once, and particle 1 moves towards that new best: its speculative
    move towards the old best (asked together with particle 0's) is dropped and asked again."""
    x0 = np.array([[0.2, 0.4], [0.6, 0.9]])
    opt = SPSO(np.zeros(2), np.ones(2), x0, np.random.default_rng(5), PAPER_SPSO)
    draws = np.random.default_rng(5).random((2, 2, 2))  # particle 0's r1, r2, then particle 1's
    assert opt.ask().shape == (2, 2)
    opt.tell(x0, np.array([3.0, 1.0]))
    g = x0[1]
    v0 = np.clip(1.0 * 0 + 1.5 * draws[0, 0] * (x0[0] - x0[0]) + 1.5 * draws[0, 1] * (g - x0[0]), -0.5, 0.5)
    moved = opt.ask()
    assert moved.shape == (2, 2), "the rest of the sweep, towards the best as it is now"
    np.testing.assert_allclose(moved[0], x0[0] + v0, rtol=1e-15)
    assert opt.tell(moved, np.array([0.5, 0.1])) == 1, "particle 0 improved the global best: particle 1 is dropped"
    g = x0[0] + v0  # asynchronous: particle 1 already sees it
    v1 = np.clip(1.5 * draws[1, 0] * (x0[1] - x0[1]) + 1.5 * draws[1, 1] * (g - x0[1]), -0.5, 0.5)
    x1 = x0[1] + v1
    mirrored = (x1 < 0) | (x1 > 1)
    np.testing.assert_allclose(opt.ask(), [np.clip(x1, 0, 1)], rtol=1e-15)
    assert opt.tell(np.clip(x1, 0, 1)[None], np.array([2.0])) == 1
    np.testing.assert_allclose(opt.velocity[1], np.where(mirrored, -v1, v1), rtol=1e-15)
    assert opt.iteration == 2 and opt.inertia == pytest.approx(0.98)
    np.testing.assert_allclose(opt.best_x, x0[0] + v0)


def one_at_a_time(objective, lower, upper, population, rng, iterations, max_evaluations=None):
    """SPSO's published loop, literally: one particle moved, evaluated and compared with the bests at a time.
    Returns the best point, its cost, the best after each iteration and the evaluations made."""
    p, n = PAPER_SPSO, len(population)
    x, v = population.copy(), np.zeros_like(population)
    pbest, pbest_f = x.copy(), objective(x)
    g_f, g = float(pbest_f.min()), x[np.argmin(pbest_f)].copy()
    history, evaluations = [g_f], n
    vmax = p.velocity_clamp * (upper - lower)
    for k in range(1, iterations):
        for i in range(n):
            if max_evaluations is not None and evaluations >= max_evaluations:
                return g, g_f, history, evaluations
            r1, r2 = rng.random((2, 1, x.shape[1]))
            moved, velocity = swarm_step(x[i : i + 1], v[i : i + 1], pbest[i : i + 1], g[None], r1, r2,
                                         p.inertia * p.inertia_decay ** (k - 1), p.cognitive, p.social, vmax,
                                         lower, upper)
            x[i], v[i] = moved[0], velocity[0]
            f = sanitize(objective(moved))[0]
            evaluations += 1
            if f < pbest_f[i]:
                pbest[i], pbest_f[i] = x[i], f
                if f < g_f:
                    g_f, g = float(f), x[i].copy()
        history.append(g_f)
    return g, g_f, history, evaluations


@pytest.mark.parametrize("encoding", ["spso-paper", "spso"])
def test_spso_speculative_batches_are_the_published_loop_bit_for_bit(encoding):
    """SPSO's own site (DEM, SPSO cost): the batched run and the one-particle loop give the same best point, cost
    and history, exactly; and with a budget that ends mid-sweep, the same evaluations."""
    site = load_scenario(embedded_scenario_path("christmas-island-spso"))
    problem = build_problem(site, PlannerSettings.resolve(site, algorithm=encoding, particles=100, iterations=8))
    population = problem.initial_population(np.random.default_rng(1), 100)
    for budget in (None, 567):
        calls = []
        opt = SPSO(problem.lower, problem.upper, population, np.random.default_rng(2), PAPER_SPSO)
        result = opt.run(lambda x: calls.append(len(x)) or problem(x), 8, max_evaluations=budget)
        g, g_f, history, evaluations = one_at_a_time(problem, problem.lower, problem.upper, population,
                                                     np.random.default_rng(2), 8, budget)
        assert result.nfev == evaluations == (800 if budget is None else budget)
        assert len(calls) < evaluations / 10 < sum(calls), "batches, some of them partly dropped"
        assert np.array_equal(result.x, g) and result.fun == g_f
        assert np.array_equal(result.history, history[: len(result.history)])


def test_qpso_first_iteration_by_hand():
    """Two particles in [−5, 5]², budget T = 10: β_1 = 1 − 0.5·1/10 = 0.95; mbest = mean of the pbests; per
    dimension p = φ·P_i + (1 − φ)·P_g and x = p − β|mbest − x|ln(1/u) when the sign draw is > 0.5, else +."""
    x0 = np.array([[1.0, -2.0], [3.0, 0.5]])
    opt = QPSO(np.full(2, -5.0), np.full(2, 5.0), x0, np.random.default_rng(7), QPSOParams())
    opt.set_budget(10)
    opt.tell(opt.ask(), np.array([4.0, 2.0]))
    phi, u, sign = np.random.default_rng(7).random((3, 2, 2))
    mbest = x0.mean(axis=0)
    attractor = phi * x0 + (1 - phi) * x0[1]
    step = 0.95 * np.abs(mbest - x0) * np.log(1 / u)
    expected = np.clip(np.where(sign > 0.5, attractor - step, attractor + step), -5, 5)
    assert opt.beta == pytest.approx(0.95)
    np.testing.assert_allclose(opt.ask(), expected, rtol=1e-15)


def test_abc_first_employed_bee_by_hand():
    """Colony of 4 → SN = 2 sources; bee 0 changes one dimension j towards/away from source k = 1:
    v_j = x_0j + φ(x_0j − x_1j), φ ~ U(−1, 1); greedy: a worse candidate leaves the source and adds a trial."""
    x0 = np.array([[0.2, 0.4], [0.6, 0.9], [0.1, 0.1], [0.3, 0.3]])
    opt = ArtificialBeeColony(np.zeros(2), np.ones(2), x0, np.random.default_rng(9))
    first = opt.ask()
    np.testing.assert_array_equal(first, x0[:2])
    opt.tell(first, np.array([1.0, 2.0]))
    rng = np.random.default_rng(9)
    j, k, phi = int(rng.integers(2)), int(rng.integers(1)), rng.uniform(-1, 1)
    k += k >= 0
    expected = x0[0].copy()
    expected[j] = np.clip(x0[0, j] + phi * (x0[0, j] - x0[k, j]), 0, 1)
    np.testing.assert_allclose(opt.ask(), [expected], rtol=1e-15)
    opt.tell(expected[None], np.array([5.0]))
    assert opt.limit == 4 and fitness_value(np.array([1.0, -1.0])).tolist() == [0.5, 2.0]
