"""Local polish of one point: a small-step CMA-ES, one swarm-sized batch per iteration.

Used as the last phase of the project's θ-PSO (see :mod:`thetaplan.optimizers.swarm`), and usable alone: it is an
ordinary ask/tell :class:`~thetaplan.optimizers.base.Optimizer` that starts from the first point of its population.
It works in box-normalised coordinates u = (x − lower)/(upper − lower) ∈ [0, 1]; samples outside are clipped and
the clipped points enter the update (repair by projection).

Why a covariance-adapting strategy: near the optimum the paths hug the inflated obstacle boundaries, a ridge on
which isotropic (1+λ)-ES steps almost never improve and the step size collapses (measured in docs/tuning.md).
Why not pycma: the core package must not depend on the benchmark extra, and pycma's per-generation Python overhead
(bound handling per solution) costs more than the whole vectorised swarm evaluation. The update is the standard
(μ/μ_w, λ)-CMA-ES with cumulative step-size adaptation (Hansen, "The CMA Evolution Strategy: A Tutorial",
arXiv:1604.00772, Table 1 defaults) in its Cholesky form (Krause, Arbonès, Igel, "CMA-ES with Optimal Covariance
Update and Storage Complexity", NeurIPS 2016): C = A Aᵀ with A lower triangular and offspring y = A z,
and A⁻¹ wherever the tutorial uses C^(-1/2) (eqs. 43 and 46); both whiten a step alike, ‖A⁻¹ y‖ = ‖C^(-1/2) y‖.
A step that was not clipped is whitened by its own draw, A⁻¹(±A z) = ±z, so no inverse is formed; a batch with a
point on the box's boundary solves A w = y for its steps. A is refactorised from C each generation: for 30
dimensions a Cholesky factor costs a fraction of the eigendecomposition that C^(-1/2) needs.

Mirrored sampling with pairwise selection (Auger, Brockhoff, Hansen, "Mirrored sampling in evolution strategies
with weighted recombination", GECCO 2011), on by default: a batch of λ points is m ± σ·A·z_i for p = ⌈λ/2⌉ draws
z_i, and only the better point of each pair enters the update, as a (μ/μ_w, p)-CMA-ES with μ = p/2. Selection within
a pair keeps the selected steps N(0, C)-distributed under random fitness, so step-size adaptation stays unbiased;
the batch costs half the normal draws (the polish's largest expense: 11 ns each here), and on the benchmark
scenarios its results equal the unmirrored strategy's (docs/tuning.md, "Mirrored polish").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.linalg import _umath_linalg  # np.linalg.cholesky's gufunc (see LocalSearch._factorise)

from thetaplan.kernels.policy import twin
from thetaplan.optimizers.base import Optimizer


@dataclass(frozen=True)
class PolishParams:
    """Polish hyper-parameters; λ is the population size given at construction, the rest are Hansen's defaults."""

    step: float = 0.005  # σ0, share of the box's range along each dimension
    active: bool = True  # active CMA: the worse half of each batch shrinks C along its directions
    mirrored: bool = True  # mirrored sampling, m ± σ·A·z, with pairwise selection: only the better of a pair counts


def polish_batch(step: np.ndarray, mean: np.ndarray, span: np.ndarray, lower: np.ndarray, u: np.ndarray):
    """λ points from the steps σ·A·z ``(p, n)``: u = m + step for the p rows, then m − step for the first λ − p
    (mirrored), clipped to [0, 1], into ``u`` ``(λ, n)``; returns x = lower + u·span ``(λ, n)``.
    :func:`thetaplan.kernels.updates_numba.polish_batch` does the same operations, fused."""
    p = len(step)
    np.add(step, mean, out=u[:p])
    np.subtract(mean, step[: len(u) - p], out=u[p:])  # m − s, which is (−s) + m exactly
    np.minimum(np.maximum(u, 0.0, out=u), 1.0, out=u)
    x = u * span
    x += lower
    return x


def pair_ranks(fitness: np.ndarray, p: int) -> np.ndarray:
    """The better row of each mirrored pair (i, p + i) of a batch's fitness ``(λ,)`` (no NaN: ``run`` sanitises
    it), best first ``(p,)``: pairwise selection; for odd λ the last draw has no mirror.
    :func:`thetaplan.kernels.updates_numba.pair_ranks` does the same operations, fused."""
    plus, minus = fitness[:p], fitness[p:]  # f(m ± σAz_i); minus is one short when λ is odd
    if len(minus) < p:
        minus = np.append(minus, np.inf)
    better = np.arange(p) + p * (minus < plus)
    return better[np.argsort(np.minimum(plus, minus), kind="stable")]


def move_mean(mean: np.ndarray, sigma: float, y_w: np.ndarray, path_sigma: np.ndarray, decay: float, gain: float,
              white_w: np.ndarray) -> None:
    """m ← m + σ·⟨y⟩_w (eq. 41) and p_σ ← decay·p_σ + gain·A⁻¹⟨y⟩_w (eq. 43), in place, vectors ``(n,)``.
    :func:`thetaplan.kernels.updates_numba.move_mean` does the same operations, fused."""
    mean += sigma * y_w
    path_sigma *= decay
    path_sigma += gain * white_w


def covariance_rows(y: np.ndarray, path_c: np.ndarray, decay: float, gain: float, y_w: np.ndarray,
                    norms2: np.ndarray, update_weights: np.ndarray, mu: int, rows: np.ndarray,
                    weighted: np.ndarray, cov: np.ndarray, cov_decay: float) -> None:
    """p_c ← decay·p_c + gain·⟨y⟩_w (eq. 45) in place, then the rows of C's update into ``rows`` = [y; p_c]
    ``(p + 1, n)``, and ``rows.T·w`` into ``weighted`` ``(n, p + 1)`` (the transpose of a C-ordered array: the
    layout of NumPy's ``rows.T * w``, so that the product after them is one BLAS call): w the update's weights
    ``(p + 1,)`` (c_μ w_i, then c_1), those of the negative ones scaled by n/‖A⁻¹ y_i‖² (eq. 46; ``norms2``
    ``(p − μ,)``); and C ← ``cov_decay``·C in place, the first term of eq. 47 (``cov`` ``(n, n)``).
    :func:`thetaplan.kernels.updates_numba.covariance_rows` does the same operations, fused."""
    path_c *= decay
    path_c += gain * y_w
    rows[:-1] = y
    rows[-1] = path_c
    w = update_weights.copy()
    w[mu:-1] *= y.shape[1] / np.maximum(norms2, 1e-300)
    np.multiply(rows.T, w, out=weighted)
    cov *= cov_decay


def standard_normals(rng: np.random.Generator, rows: int, n: int) -> np.ndarray:
    """``rows × n`` standard normal draws of ``rng`` ``(rows, n)``, in the generator's order (so a block of many
    generations' draws holds the numbers of one draw per generation).
    :func:`thetaplan.kernels.updates_numba.standard_normals` draws the same numbers: numba runs numpy's ziggurat on
    the same bit generator, in a third of the time per number (but ~7 µs a call to take the generator in)."""
    return rng.standard_normal((rows, n))


def polish_steps(u: np.ndarray, rows: np.ndarray, mean: np.ndarray, sigma: float, z: np.ndarray):
    """The steps y = (u − m)/σ of the batch rows ``rows`` ``(p,)`` of ``u`` ``(λ, n)``, their draws ±z (row i < p
    is m + σ·A·z_i, row p + i its mirror m − σ·A·z_i; ``z`` ``(p, n)``), both ``(p, n)``, and whether every point of
    the batch lies strictly inside the box (else a clipped step is not ±A·z).
    :func:`thetaplan.kernels.updates_numba.polish_steps` does the same operations, fused."""
    p = len(z)
    y = u[rows]
    y -= mean
    y /= sigma
    white = z[rows % p]
    np.negative(white, out=white, where=(rows >= p)[:, None])
    return y, white, bool(u.min() > 0.0 and u.max() < 1.0)


@dataclass(frozen=True, eq=False)
class _Constants:
    """The strategy's derived constants for n dimensions and λ offspring (tutorial, Table 1 and eq. 53)."""

    weights: np.ndarray  # w_i, (λ,): μ = λ/2 positive ones summing to 1, then the (active) negative ones
    weights_sum: float  # Σ w_i
    update_weights: np.ndarray  # (λ + 1,): c_μ w_i, then c_1 for p_c (the one product of _update_covariance)
    mu: int  # μ
    mu_eff: float  # μ_eff
    c_sigma: float  # c_σ
    d_sigma: float  # d_σ
    c_c: float  # c_c
    c_1: float  # c_1
    c_mu: float  # c_μ
    chi_n: float  # E‖N(0, I)‖
    sigma_gain: float  # √(c_σ (2 − c_σ) μ_eff), eq. 43
    c_gain: float  # √(c_c (2 − c_c) μ_eff), eq. 45
    h_threshold: float  # (1.4 + 2/(n + 1)) E‖N(0, I)‖, h_σ's bound on ‖p_σ‖ / √(1 − (1 − c_σ)^(2g))

    @classmethod
    def of(cls, n: int, lam: int, active: bool) -> "_Constants":
        mu = lam // 2
        raw = np.log((lam + 1) / 2) - np.log(np.arange(1, lam + 1))  # w'_i
        positive, negative = raw[:mu], raw[mu:]
        mu_eff = positive.sum() ** 2 / np.sum(positive**2)
        mu_eff_neg = negative.sum() ** 2 / np.sum(negative**2)
        c_sigma = (mu_eff + 2) / (n + mu_eff + 5)
        c_1 = 2 / ((n + 1.3) ** 2 + mu_eff)
        c_mu = min(1 - c_1, 2 * (mu_eff - 2 + 1 / mu_eff) / ((n + 2) ** 2 + mu_eff))
        scale_neg = 1 + 2 * mu_eff_neg / (mu_eff + 2)  # α_μeff⁻; α_μ⁻ and α_posdef⁻ are infinite when c_μ = 0 (μ = 1)
        if c_mu > 0:
            scale_neg = min(scale_neg, 1 + c_1 / c_mu, (1 - c_1 - c_mu) / (n * c_mu))
        weights = np.concatenate([
            positive / positive.sum(),
            negative * scale_neg / np.abs(negative).sum() if active else np.zeros(lam - mu),
        ])
        c_c = (4 + mu_eff / n) / (n + 4 + 2 * mu_eff / n)
        chi_n = np.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n**2))
        return cls(
            weights=weights, weights_sum=weights.sum(), update_weights=np.append(c_mu * weights, c_1), mu=mu,
            mu_eff=mu_eff, c_sigma=c_sigma,
            d_sigma=1 + 2 * max(0.0, np.sqrt((mu_eff - 1) / (n + 1)) - 1) + c_sigma,
            c_c=c_c, c_1=c_1, c_mu=c_mu, chi_n=chi_n,
            sigma_gain=np.sqrt(c_sigma * (2 - c_sigma) * mu_eff), c_gain=np.sqrt(c_c * (2 - c_c) * mu_eff),
            h_threshold=(1.4 + 2 / (n + 1)) * chi_n,
        )


MIN_POPULATION = 4  # the polish's λ: mirrored pairs and a rank-μ update need a few samples
DRAW_BLOCK = 32  # generations whose draws z are made at once, when the budget leaves that many


class LocalSearch(Optimizer):
    """CMA-ES from ``centre`` (default ``population[0]``) with σ0 = ``step``; λ = ``len(population)`` points per
    batch, from p = ⌈λ/2⌉ mirrored draws (``mirrored``) or λ."""

    Params = PolishParams

    def __init__(self, lower, upper, population, rng, params=None, centre: np.ndarray | None = None,
                 centre_fitness: float = np.inf):
        """``centre_fitness``: the start point's fitness if known (it then counts as the best so far)."""
        super().__init__(lower, upper, population, rng, params)
        lam, n = self.population.shape
        if lam < MIN_POPULATION:
            raise ValueError(f"the polish needs a population of at least {MIN_POPULATION}")
        if centre is not None:
            self.best_x = np.clip(np.asarray(centre, dtype=float), self.lower, self.upper)
        self.directions = (lam + 1) // 2 if self.params.mirrored else lam  # z's drawn per batch
        self.k = _Constants.of(n, self.directions, self.params.active)
        self.span = self.upper - self.lower
        self.best_f = float(centre_fitness)
        self.mean = (self.best_x - self.lower) / self.span  # m, (n,)
        self.sigma = self.params.step  # σ
        self.cov = np.eye(n)  # C
        self.path_sigma = np.zeros(n)  # p_σ
        self.path_c = np.zeros(n)  # p_c
        self.generation = 0
        self._factor = np.eye(n)  # A, (n, n), with C = A Aᵀ
        self._u = np.empty((lam, n))  # the last batch, box-normalised, (λ, n)
        self._z = np.empty((0, n))  # its draws z, (p, n)
        self._drawn = np.empty((0, self.directions, n))  # draws made ahead, one (p, n) block a generation
        self._drawn_from = 0  # the generation of self._drawn[0]
        self._batch, self._steps, self._normals = twin(polish_batch), twin(polish_steps), twin(standard_normals)
        self._pair_ranks, self._move_mean, self._covariance_rows = (
            twin(pair_ranks), twin(move_mean), twin(covariance_rows))
        self._rows = np.empty((self.directions + 1, n))  # C's update's rows [y; p_c], (p + 1, n)
        self._weighted = np.empty((self.directions + 1, n)).T  # and rows.T·w, (n, p + 1)

    def ask(self) -> np.ndarray:
        """λ points ``(λ, dims)``: m + σ·A·z, clipped to the box; mirrored, m + σ·A·z_i for the first p = ⌈λ/2⌉
        and m − σ·A·z_i for the rest."""
        self._z = self._draws()
        step = self._z @ (self.sigma * self._factor).T  # σ·A·z, (p, n)
        return self._batch(step, self.mean, self.span, self.lower, self._u)

    def _draws(self) -> np.ndarray:
        """This generation's z ``(p, n)``: the generator's next p·n normal draws, made ahead for as many generations
        as the budget leaves, at most :data:`DRAW_BLOCK` (one at a time without a budget). The same numbers as one
        draw per generation; a run stopped before its budget leaves the generator further on."""
        g = self.generation - self._drawn_from
        if g >= len(self._drawn):
            left = 1 if self.budget is None else self.budget - self.generation
            blocks, (p, n) = min(DRAW_BLOCK, max(1, left)), self._drawn.shape[1:]
            self._drawn = self._normals(self.rng, blocks * p, n).reshape(blocks, p, n)
            self._drawn_from, g = self.generation, 0
        return self._drawn[g]

    def tell(self, x: np.ndarray, fitness: np.ndarray) -> None:
        """Move the mean, adapt σ and C (tutorial eqs. 41-47, active update eq. 46); the best never worsens."""
        k = self.k
        self._record_best(x, fitness)
        y, white, inside = self._ranked_steps(fitness)  # best first
        if not inside:  # a point was clipped to the box: its step is not ±A·z
            white = np.linalg.solve(self._factor, y.T).T  # A⁻¹ y
        positive = k.weights[: k.mu]  # the μ positive weights
        y_w = positive @ y[: k.mu]  # ⟨y⟩_w, (n,)
        self._move_mean(self.mean, self.sigma, y_w, self.path_sigma, 1 - k.c_sigma, k.sigma_gain,
                        positive @ white[: k.mu])
        self.generation += 1
        h_sigma = self._adapt_step()
        self._update_covariance(y, y_w, white[k.mu :], h_sigma)
        self._factorise()

    def _ranked_steps(self, fitness: np.ndarray):
        """:func:`polish_steps` of the rows of the last batch that enter the update, best first: all λ, or,
        mirrored, the better point of each pair (pairwise selection, :func:`pair_ranks`)."""
        if self.params.mirrored:
            ranked = self._pair_ranks(fitness, self.directions)
        else:
            ranked = np.argsort(fitness, kind="stable")
        return self._steps(self._u, ranked, self.mean, self.sigma, self._z)

    def _adapt_step(self) -> float:
        """σ from ‖p_σ‖ (eq. 44); returns h_σ, 0 or 1 (p_c stalls while p_σ is long)."""
        k = self.k
        norm = math.sqrt(self.path_sigma @ self.path_sigma)  # ‖p_σ‖; scalar maths without numpy's overhead
        self.sigma *= math.exp(k.c_sigma / k.d_sigma * (norm / k.chi_n - 1))
        return float(norm / math.sqrt(1 - (1 - k.c_sigma) ** (2 * self.generation)) < k.h_threshold)

    def _update_covariance(self, y: np.ndarray, y_w: np.ndarray, white_worse: np.ndarray, h_sigma: float) -> None:
        """p_c from ⟨y⟩_w ``y_w`` (eq. 45), then C from the rank-one (p_c) and the rank-μ update of the steps ``y``
        ``(p, n)``, best first (eqs. 46-47), as one product: C ← decay·C + Σ_i c_μ w_i y_i y_iᵀ + c_1 p_c p_cᵀ;
        ``white_worse``: A⁻¹ y of the steps with negative weights, ``(p − μ, n)``."""
        k = self.k
        norms2 = np.einsum("ij,ij->i", white_worse, white_worse)  # ‖A⁻¹ y‖², the negative weights' steps (eq. 46)
        decay = 1 + k.c_1 * (1 - h_sigma) * k.c_c * (2 - k.c_c) - k.c_1 - k.c_mu * k.weights_sum
        self._covariance_rows(y, self.path_c, 1 - k.c_c, h_sigma * k.c_gain, y_w, norms2, k.update_weights, k.mu,
                              self._rows, self._weighted, self.cov, decay)
        self.cov += self._weighted @ self._rows

    def _factorise(self) -> None:
        """A = cholesky(C), lower (numpy.linalg's LAPACK potrf); should rounding leave C indefinite, A = B·D from
        C = B D² Bᵀ with D floored. Both read C's lower triangle only (potrf with uplo L, eigh's default), so C's
        rounding asymmetry does not matter. The factor is ``np.linalg.cholesky``'s own gufunc, called as it calls it
        (the same loop, the same bits) without its checks and wrapping: 4 against 5.5 µs, once a generation; a
        matrix potrf refuses fills the result with NaN and raises the invalid flag, made an error here as there."""
        try:
            with np.errstate(over="ignore", divide="ignore", under="ignore", invalid="raise"):
                self._factor = _umath_linalg.cholesky_lo(self.cov, signature="d->d")
            return
        except FloatingPointError:  # C is not positive definite
            pass
        eigval, eigvec = np.linalg.eigh(self.cov)
        self._factor = eigvec * np.sqrt(np.maximum(eigval, 1e-20))
