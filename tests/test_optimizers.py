"""The optimisers: ask/tell contract, registry, the paper's update by hand, polish, determinism, peers, regression."""

import dataclasses
import importlib.util
import math
import warnings

import numpy as np
import pytest

from thetaplan.errors import InputError
from thetaplan.optimizers import REGISTRY, get_algorithm
from thetaplan.optimizers.polish import LocalSearch, PolishParams, pair_ranks, polish_steps
from thetaplan.optimizers.swarm import PAPER_THETA_PSO, ThetaPSO, ThetaPSOParams

LOWER, UPPER = np.array([-1.0, 0.0, 2.0, -3.0]), np.array([1.0, 5.0, 3.0, 3.0])
PEER_PACKAGES = {"cma-es": "cma", "pyswarms": "pyswarms"}


def shifted_sphere(x: np.ndarray) -> np.ndarray:
    """(n, 4) -> (n,), minimum 0 at (0.3, 1, 2.5, -2) inside the box."""
    return np.sum((x - np.array([0.3, 1.0, 2.5, -2.0])) ** 2, axis=1)


def make(name: str, seed: int = 0, n: int = 12, params=None):
    algorithm = get_algorithm(name)
    if name in PEER_PACKAGES and importlib.util.find_spec(PEER_PACKAGES[name]) is None:  # no import: pyswarms
        pytest.skip(f"{name} needs the bench extra")  # writes ./report.log when imported plainly
    rng = np.random.default_rng(seed)
    population = rng.uniform(LOWER, UPPER, size=(n, len(LOWER)))
    return algorithm.create(LOWER, UPPER, population, rng, params)


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_ask_tell_contract(name):
    opt = make(name)
    opt.set_budget(15)
    seen = []
    for _ in range(15):
        x = opt.ask()
        assert x.shape[1] == 4 and 1 <= len(x) <= 12, "at most the population (asynchronous: fewer)"
        assert np.all(x >= LOWER) and np.all(x <= UPPER), "a point left the box"
        f = shifted_sphere(x)
        opt.tell(x, f)
        seen.append(f.min())
        assert opt.best_f == pytest.approx(min(seen))
    result = make(name).run(shifted_sphere, 15)
    assert result.nfev == 15 * 12 and result.nit == 15
    assert np.all(np.diff(result.history) <= 0), "best-so-far history must never increase"
    assert result.fun == pytest.approx(shifted_sphere(result.x[None])[0])


def test_stop_names_the_criteria_met_and_the_result_says_them():
    opt = make("theta-pso")
    assert opt.stop() == {"max_iterations": 0}, "before a run: no iterations allowed"
    full = opt.run(shifted_sphere, 5)
    assert opt.stop() == {"max_iterations": 5}
    assert (full.nit, full.nfev, full.success, full.status.value) == (5, 60, True, "max_iterations")
    assert full.message == "max_iterations (5)"
    cut = make("theta-pso").run(shifted_sphere, 5, max_evaluations=30)  # 12 a batch: the third would pass 30
    assert (cut.nit, cut.nfev, cut.status.value, cut.message) == (2, 24, "max_evaluations", "max_evaluations (30)")


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_same_seed_same_result(name):
    a, b = make(name, seed=5).run(shifted_sphere, 10), make(name, seed=5).run(shifted_sphere, 10)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history, b.history)


def test_registry_round_trip_and_params_validation():
    for name, algorithm in REGISTRY.items():
        assert get_algorithm(name) is algorithm and algorithm.name == name
        assert isinstance(algorithm.params, algorithm.optimizer.Params)
    theta = get_algorithm("theta-pso")
    assert theta.make_params({"cognitive": 1.7}).cognitive == 1.7
    assert theta.make_params(None) is theta.params
    with pytest.raises(InputError, match="unknown parameter"):
        theta.make_params({"colour": 1})
    with pytest.raises(InputError, match="expected bool"):
        theta.make_params({"per_dimension_random": 1})
    with pytest.raises(InputError, match="unknown algorithm"):
        get_algorithm("simulated-annealing")
    assert get_algorithm("theta-pso-paper").params == PAPER_THETA_PSO
    assert not PAPER_THETA_PSO.per_dimension_random and PAPER_THETA_PSO.polish_share == 0
    assert (PAPER_THETA_PSO.cognitive, PAPER_THETA_PSO.social, PAPER_THETA_PSO.inertia_decay) == (2.0, 2.0, 0.98)


def test_paper_update_hand_worked():
    """One particle in [0, 1]²: θ = (−π/6, 0), pbest (0, π/6), gbest (π/6, π/6), Δθ = (0.1, −0.2), k = 1.

    default_rng(0) gives r1 = 0.63696169 then r2 = 0.26978671 (one scalar each per particle, the paper's eq. (5)):
    Δθ = 0.98·Δθ + 2·r1·(pbest − θ) + 2·r2·(gbest − θ) = (1.33006469, 0.75354470); θ' = θ + Δθ.
    """
    opt = ThetaPSO(np.zeros(2), np.ones(2), np.array([[0.25, 0.5]]), np.random.default_rng(0), PAPER_THETA_PSO)
    x0 = opt.ask()
    np.testing.assert_allclose(x0, [[0.25, 0.5]])
    opt.tell(x0, np.array([1.0]))
    pi6 = math.pi / 6
    opt.state = dataclasses.replace(opt.state, velocity=np.array([[0.1, -0.2]]),
                                    personal_best=np.array([[0.0, pi6]]))
    opt._global_best = np.array([pi6, pi6])
    x1 = opt.ask()
    np.testing.assert_allclose(opt.state.velocity, [[1.3300646860888197, 0.7535447040314329]], rtol=1e-7)
    np.testing.assert_allclose(opt.state.position, [[0.8064659104905209, 0.7535447040314329]], rtol=1e-7)
    np.testing.assert_allclose(x1, [[0.8609229535858474, 0.8421140463545568]], rtol=1e-7)


def test_paper_update_mirrors_at_the_bound():
    """An increment that would carry θ past π/2 is clamped there and its sign reversed."""
    opt = ThetaPSO(np.zeros(1), np.ones(1), np.array([[0.9]]), np.random.default_rng(0), PAPER_THETA_PSO)
    opt.tell(opt.ask(), np.array([1.0]))
    opt.state = dataclasses.replace(opt.state, velocity=np.array([[1.5]]))
    opt.ask()
    assert opt.state.position[0, 0] == pytest.approx(math.pi / 2)
    assert opt.state.velocity[0, 0] < 0


@pytest.mark.parametrize("mirrored", [True, False])
def test_polish_never_worsens_the_best(mirrored):
    rng = np.random.default_rng(3)
    start = np.array([0.9, 4.0, 2.1, 2.5])
    f0 = shifted_sphere(start[None])[0]
    opt = LocalSearch(LOWER, UPPER, np.repeat(start[None], 10, axis=0), rng,
                      PolishParams(step=0.05, mirrored=mirrored), centre_fitness=f0)
    result = opt.run(shifted_sphere, 60)
    assert result.history[0] <= f0 and np.all(np.diff(result.history) <= 0)
    assert result.fun < 1e-6 * f0, "CMA-ES polish should converge on a sphere"


@pytest.mark.parametrize("lam", [8, 7])
def test_mirrored_polish_samples_pairs_and_selects_within_them(lam):
    """Rows i and p + i of a batch are m ± σ·A·z_i (p = ⌈λ/2⌉; odd λ: the last z has no mirror), and only the
    better point of each pair is ranked, by its own fitness."""
    centre = (LOWER + UPPER) / 2
    opt = LocalSearch(LOWER, UPPER, np.repeat(centre[None], lam, axis=0), np.random.default_rng(4),
                      PolishParams(step=0.01))
    p = (lam + 1) // 2
    assert opt.directions == p and opt.k.mu == p // 2
    opt.ask()
    pair_sums = opt._u[: lam - p] + opt._u[p:]
    np.testing.assert_allclose(pair_sums, np.broadcast_to(2 * opt.mean, pair_sums.shape), rtol=0, atol=1e-14)
    fitness = np.array([5.0, 1.0, 7.0, 2.0, 6.0, 3.0, 0.5, 4.0][:lam])  # pairs (0, p), (1, p + 1), ...
    ranked = pair_ranks(fitness, p)
    better = [i if i + p >= lam or fitness[i] <= fitness[i + p] else i + p for i in range(p)]
    assert sorted(ranked.tolist()) == sorted(better)
    assert np.all(np.diff(fitness[ranked]) >= 0)


def _assert_whitened_by_the_draws(opt: LocalSearch) -> None:
    """A batch inside the box: each ranked step y = ±A·z is whitened by its own ±z (A·(±z) = y: checked forwards,
    since A⁻¹ of a factor with a floored eigenvalue amplifies rounding)."""
    x = opt.ask()
    assert np.all(np.isfinite(x)) and np.all(x >= LOWER) and np.all(x <= UPPER)
    y, white, inside = polish_steps(opt._u, pair_ranks(shifted_sphere(x), opt.directions), opt.mean, opt.sigma,
                                    opt._z)
    assert inside
    np.testing.assert_allclose(white @ opt._factor.T, y, rtol=0, atol=1e-12)


def test_polish_samples_with_the_cholesky_factor_of_c():
    """After some generations C = A Aᵀ with A lower triangular, and the draws whiten the steps; an indefinite C
    (rounding) falls back to A = B·D with the eigenvalues floored, so sampling and whitening still work."""
    opt = LocalSearch(LOWER, UPPER, np.repeat(((LOWER + UPPER) / 2)[None], 8, axis=0), np.random.default_rng(2),
                      PolishParams(step=0.1))
    opt.run(shifted_sphere, 20)
    np.testing.assert_array_equal(opt._factor, np.tril(opt._factor))
    np.testing.assert_array_equal(opt._factor, np.linalg.cholesky(opt.cov))  # its gufunc, called directly
    np.testing.assert_allclose(opt._factor @ opt._factor.T, opt.cov, rtol=1e-12, atol=1e-15)
    _assert_whitened_by_the_draws(opt)
    opt.cov = np.diag([1.0, 2.0, 3.0, -1e-17])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the refused factorisation is caught, not warned about
        opt._factorise()
    np.testing.assert_allclose(opt._factor @ opt._factor.T, np.diag([1.0, 2.0, 3.0, 1e-20]), atol=1e-15)
    _assert_whitened_by_the_draws(opt)


@pytest.mark.parametrize("block", [1, 3])
def test_the_polish_draws_ahead_the_numbers_it_would_draw_each_generation(block, monkeypatch):
    """Draws made DRAW_BLOCK generations at a time (as many as the budget leaves) are the generator's numbers in
    its order: the run is the same with one generation's draws at a time, and a run to its budget leaves the
    generator where one draw per generation would."""
    from thetaplan.optimizers import polish

    def run():
        rng = np.random.default_rng(9)
        opt = LocalSearch(LOWER, UPPER, np.repeat(((LOWER + UPPER) / 2)[None], 9, axis=0), rng, PolishParams(0.05))
        return opt.run(shifted_sphere, 40), rng.random()

    (default, after) = run()
    monkeypatch.setattr(polish, "DRAW_BLOCK", block)
    (blocked, after_blocked) = run()
    np.testing.assert_array_equal(default.x, blocked.x)
    np.testing.assert_array_equal(default.history, blocked.history)
    assert after == after_blocked


def test_a_batch_clipped_to_the_box_is_whitened_by_solving_for_its_steps():
    """From the box's corner half the points are clipped, so a step is not ±A·z: p_σ is updated with A⁻¹ y of the
    clipped steps (eq. 43), solved, as an unclipped batch would have it by its draws."""
    opt = LocalSearch(LOWER, UPPER, np.repeat(LOWER[None], 8, axis=0), np.random.default_rng(5),
                      PolishParams(step=0.1))
    x = opt.ask()
    fitness = shifted_sphere(x)
    y, _, inside = polish_steps(opt._u, pair_ranks(fitness, opt.directions), opt.mean, opt.sigma, opt._z)
    assert not inside
    k, path_sigma = opt.k, opt.path_sigma.copy()
    expected = (1 - k.c_sigma) * path_sigma + k.sigma_gain * (k.weights[: k.mu] @ np.linalg.solve(opt._factor, y.T).T[: k.mu])
    opt.tell(x, fitness)
    np.testing.assert_allclose(opt.path_sigma, expected, rtol=1e-12)


def test_theta_pso_switches_to_polish_for_the_last_share():
    params = dataclasses.replace(ThetaPSOParams(), polish_share=0.25)
    opt = make("theta-pso", params=params)
    result = opt.run(shifted_sphere, 40)
    assert opt.polisher is not None
    assert len(result.history) == 40 and np.all(np.diff(result.history) <= 0)
    pure = make("theta-pso", params=dataclasses.replace(params, polish_share=0.0))
    pure.run(shifted_sphere, 40)
    assert pure.polisher is None


def test_missing_peer_package_is_an_input_error(monkeypatch):
    real = importlib.import_module

    def no_cma(name, *args):
        if name == "cma":
            raise ImportError(name)
        return real(name, *args)

    monkeypatch.setattr(importlib, "import_module", no_cma)
    population = np.repeat(((LOWER + UPPER) / 2)[None], 4, axis=0)
    with pytest.raises(InputError, match=r"thetaplan\[bench\]"):
        get_algorithm("cma-es").optimizer(LOWER, UPPER, population, np.random.default_rng(0))


# Recorded with the pinned settings below (seed 1, paper budget), the band applied to every UAV (altitude.applies_to:
# each, the default since issue 12). If θ-PSO's update or the cost model changes on purpose, refresh by running this
# test with -s and setting each bound to ~1 % above the printed value.
PINNED = ThetaPSOParams(inertia=1.0, inertia_decay=0.99, inertia_min=0.0, cognitive=2.5, social=1.5,
                        social_mean=True, increment_clamp=math.pi / 2, per_dimension_random=True, polish_share=0.7,
                        polish_step=0.05, polish_mirrored=True)
REGRESSION_LENGTH_BOUND = 111.5  # recorded 110.319 m; 110.291 m with the band on every UAV
REGRESSION_ALTITUDE_BOUND = 17.8  # J3, recorded 17.616 (every UAV; the target node alone costs 4 + 1 + 1)


def test_theta_pso_regression_on_bridge(bridge):
    from thetaplan import plan

    p = plan(bridge, algorithm="theta-pso", seed=1, params=PINNED)
    print(f"bridge, theta-pso, seed 1: length {p.cost['length']:.3f} m, J3 {p.cost['altitude']:.3f}, "
          f"feasible {p.feasible}")
    assert p.evaluations == 30_000
    assert p.feasible
    assert p.cost["length"] < REGRESSION_LENGTH_BOUND, (
        f"length {p.cost['length']:.3f} m ≥ recorded bound {REGRESSION_LENGTH_BOUND} m; if intended, refresh "
        "REGRESSION_LENGTH_BOUND in tests/test_optimizers.py (run with -s, bound = printed length + 1 %)"
    )
    assert 6.0 < p.cost["altitude"] < REGRESSION_ALTITUDE_BOUND, (
        f"J3 {p.cost['altitude']:.3f} outside (6, {REGRESSION_ALTITUDE_BOUND}); if intended, refresh "
        "REGRESSION_ALTITUDE_BOUND in tests/test_optimizers.py (run with -s, bound = printed J3 + 1 %)"
    )


def test_ring_neighbourhood_best():
    """neighbours = 1: each particle's social best is the best personal best among itself and its two ring
    neighbours (indices mod n); neighbours = 0 is the global best."""
    params = dataclasses.replace(ThetaPSOParams(), neighbours=1)
    opt = ThetaPSO(np.zeros(1), np.ones(1), np.linspace(0.1, 0.9, 5)[:, None], np.random.default_rng(0), params)
    opt.tell(opt.ask(), np.array([5.0, 1.0, 4.0, 3.0, 2.0]))
    theta = opt.state.personal_best[:, 0]
    np.testing.assert_allclose(opt._social_best()[:, 0], theta[[1, 1, 1, 4, 4]])
    opt.params = ThetaPSOParams(social_mean=False)
    np.testing.assert_allclose(opt._social_best(), theta[[1]])


def test_social_mean_weights_personal_bests_by_rank():
    """social_mean: g = Σ_i w_i Λ_(i), Λ_(i) the i-th best personal best, w_i ∝ ln(n + ½) − ln i (n = 5)."""
    opt = ThetaPSO(np.zeros(1), np.ones(1), np.linspace(0.1, 0.9, 5)[:, None], np.random.default_rng(0))
    assert opt.params.social_mean
    opt.tell(opt.ask(), np.array([5.0, 1.0, 4.0, 3.0, 2.0]))
    theta = opt.state.personal_best[:, 0]
    w = np.array([math.log(5.5) - math.log(i) for i in range(1, 6)])
    expected = (w / w.sum()) @ theta[[1, 4, 3, 2, 0]]
    np.testing.assert_allclose(opt._social_best(), [expected], rtol=1e-12)
    assert np.all(np.diff(opt._rank_weights) < 0) and opt._rank_weights[-1] > 0  # all positive, best first


def test_create_uses_the_registered_hyper_parameters():
    """theta-pso-paper is a ThetaPSO whose class defaults are the project's: create() must not fall back to them."""
    from thetaplan.optimizers.swarm import PAPER_THETA_PSO

    assert make("theta-pso-paper").params == PAPER_THETA_PSO
    assert make("theta-pso").params == ThetaPSOParams()
    assert make("theta-pso", params=PAPER_THETA_PSO).params == PAPER_THETA_PSO


def test_sanitize_makes_nan_the_worst_fitness_and_keeps_every_other_value():
    from thetaplan.optimizers.base import sanitize

    f = np.array([np.nan, -np.inf, -0.0, 0.0, 2.5, np.inf, -np.nan])
    got = sanitize(f)
    np.testing.assert_array_equal(got, [np.inf, -np.inf, 0.0, 0.0, 2.5, np.inf, np.inf])
    assert np.signbit(got[2]) and not np.signbit(got[3]) and np.isnan(f[0]), "-0.0 kept, the input left as it is"
    assert sanitize([1, 2]).dtype == float
