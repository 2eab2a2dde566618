"""Particle swarms: the paper's θ-PSO (eq. (5)) and conventional PSO (eqs. (3)-(4)).

Both run the same update in their own search space: θ-PSO moves phase angles θ ∈ [-π/2, π/2] with increments Δθ
and evaluates x = f(θ) (eq. (5)); PSO moves the positions x themselves. Components that leave the space are
clamped to it and their velocity is mirrored.

Beyond the paper (all off in :data:`PAPER_THETA_PSO`, the paper-exact variant): random numbers r1, r2 drawn per
dimension instead of per particle, the rank-weighted mean of all personal bests as the social term's target (or a
ring (lbest) neighbourhood), a floor under the decaying inertia, and a final polish phase — the last
``polish_share`` of the run's iterations go to a CMA-ES started at the best point found (:mod:`.polish`), λ the swarm
size, so the evaluation budget is unchanged. The study behind the defaults is in docs/tuning.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.kernels.policy import twin
from thetaplan.encoding import HALF_PI, decode_sine, encode
from thetaplan.optimizers.base import Optimizer
from thetaplan.optimizers.polish import MIN_POPULATION as POLISH_MIN_POPULATION, LocalSearch, PolishParams


@dataclass(frozen=True, eq=False)
class SwarmState:
    """The changing state of a swarm, in its own search space."""

    position: np.ndarray  # θ_i (θ-PSO) or x_i (PSO), (n, dims)
    velocity: np.ndarray  # Δθ_i or v_i, (n, dims)
    personal_best: np.ndarray  # Λ_i or p_i, (n, dims)
    personal_best_f: np.ndarray  # (n,)
    iteration: int  # k: the swarm's iterations (the polish's generations, which leave the swarm as it is, not counted)


@dataclass(frozen=True)
class ThetaPSOParams:
    """θ-PSO hyper-parameters (the paper gives none; defaults and their study in docs/tuning.md)."""

    inertia: float = 1.0  # w at k = 0
    inertia_decay: float = 0.99  # w_k = max(w · decay^k, inertia_min)
    inertia_min: float = 0.0  # floor of w_k
    cognitive: float = 2.5  # c1
    social: float = 1.5  # c2
    neighbours: int = 0  # the social term's best: 0 = global best (the paper); k = best of a ring of 2k + 1
    social_mean: bool = True  # g ← the rank-weighted mean of all personal bests (neighbours = 0 only)
    increment_clamp: float = HALF_PI  # |Δθ| ≤ clamp (the paper: π/2)
    per_dimension_random: bool = True  # r1, r2: one per dimension (True) or one scalar per particle (the paper)
    polish_share: float = 0.7  # share of the run's iterations given to the final CMA-ES polish of the best
    polish_step: float = 0.05  # the polish's σ0 (CMA-ES), share of the box's range
    polish_mirrored: bool = True  # the polish samples mirrored pairs, m ± σ·A·z, and selects within each pair


PAPER_THETA_PSO = ThetaPSOParams(  # eq. (5) exactly, w_k = 0.98^k, c1 = c2 = 2
    inertia_decay=0.98, cognitive=2.0, social=2.0, per_dimension_random=False, social_mean=False, polish_share=0.0,
)


@dataclass(frozen=True)
class PSOParams:
    """Conventional PSO hyper-parameters."""

    inertia: float = 1.0  # w at k = 0
    inertia_decay: float = 0.98  # w_k = max(w · decay^k, inertia_min)
    inertia_min: float = 0.0  # floor of w_k
    cognitive: float = 1.5  # c1
    social: float = 1.5  # c2
    neighbours: int = 0  # the social term's best: 0 = global best (the paper); k = best of a ring of 2k + 1
    social_mean: bool = False  # g ← the rank-weighted mean of all personal bests (neighbours = 0 only)
    velocity_clamp: float = 0.2  # |v_j| ≤ clamp · (x_max,j − x_min,j)
    per_dimension_random: bool = False  # r1, r2: one scalar per particle (the paper) or one per dimension
    polish_share: float = 0.0  # share of the run's iterations given to the final CMA-ES polish of the best
    polish_step: float = 0.005  # the polish's σ0 (CMA-ES), share of the box's range
    polish_mirrored: bool = True  # the polish samples mirrored pairs, m ± σ·A·z, and selects within each pair


def _clamp(a: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``a`` clipped to ``[low, high]`` in place (np.clip's result without its Python wrapper)."""
    return np.minimum(np.maximum(a, low, out=a), high, out=a)


def swarm_step(position, velocity, personal_best, social, r1, r2, inertia, cognitive, social_weight,
               max_velocity, low, high):
    """The update of eqs. (3)-(4) (eq. (5) in angle space): v ← w·v + c1·r1·(p − x) + c2·r2·(g − x), clamped to
    ±``max_velocity``; x ← x + v, clamped to [``low``, ``high``], and v mirrored where x hit a bound.

    ``position``, ``velocity``, ``personal_best`` ``(n, dims)``; ``social`` g ``(1, dims)`` or ``(n, dims)``;
    ``r1``, ``r2`` ``(n, 1)`` (one per particle, the paper) or ``(n, dims)``; bounds ``(dims,)``. Returns fresh
    position and velocity arrays. The floating-point operations and their order are those of the equations as
    written; :func:`thetaplan.kernels.updates_numba.swarm_step` does the same ones, fused.
    """
    velocity = inertia * velocity
    velocity += cognitive * r1 * (personal_best - position)
    velocity += social_weight * r2 * (social - position)
    _clamp(velocity, -max_velocity, max_velocity)
    position = position + velocity
    mirrored = (position < low) | (position > high)
    _clamp(position, low, high)
    np.negative(velocity, out=velocity, where=mirrored)
    return position, velocity


class _Swarm(Optimizer):
    """The update of eqs. (3)-(4) in a search space given by the subclass (``_space``, ``_to_box``, ``_from_box``)."""

    def __init__(self, lower, upper, population, rng, params=None):
        super().__init__(lower, upper, population, rng, params)
        self.space_low, self.space_high, self.max_velocity = self._space()
        n, dims = self.population.shape
        self.state = SwarmState(
            position=self._from_box(self.population),
            velocity=np.zeros((n, dims)),
            personal_best=self._from_box(self.population),
            personal_best_f=np.full(n, np.inf),
            iteration=0,
        )
        self._global_best = self.state.position[0].copy()
        ranks = np.log(n + 0.5) - np.log(np.arange(1, n + 1))
        self._rank_weights = ranks / ranks.sum()  # for social_mean, (n,)
        self.polisher: LocalSearch | None = None
        self._step = twin(swarm_step)

    @classmethod
    def min_population(cls, params) -> int:
        """The final polish needs :data:`~.polish.MIN_POPULATION` samples; a swarm alone runs with one particle."""
        return POLISH_MIN_POPULATION if (params or cls.Params()).polish_share > 0 else 1

    def _space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _to_box(self, position: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _from_box(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _polish_due(self) -> bool:
        """Whether iteration k belongs to the final polish phase (needs a known budget)."""
        if self.budget is None or self.params.polish_share <= 0.0:
            return False
        return self.state.iteration >= max(1, self.budget - round(self.params.polish_share * self.budget))

    def _social_best(self) -> np.ndarray:
        """The social term's target: the global best ``(dims,)``; with ``social_mean`` the mean of the personal
        bests weighted by rank, w_i ∝ ln(n + ½) − ln i for the i-th best (CMA-ES's recombination weights, all n
        positive) ``(dims,)``; or (``neighbours = k``) each particle's best ring neighbour ``(n, dims)``."""
        k = self.params.neighbours
        s = self.state
        if k <= 0:
            if not self.params.social_mean:
                return self._global_best
            return self._rank_weights @ s.personal_best[np.argsort(s.personal_best_f, kind="stable")]
        n = len(s.position)
        ring = (np.arange(n)[:, None] + np.arange(-k, k + 1)[None, :]) % n  # (n, 2k + 1)
        best = ring[np.arange(n), np.argmin(s.personal_best_f[ring], axis=1)]
        return s.personal_best[best]

    def ask(self) -> np.ndarray:
        s = self.state
        if self.polisher is None and self._polish_due():
            centre = np.repeat(self.best_x[None], len(s.position), axis=0)
            params = PolishParams(step=self.params.polish_step, mirrored=self.params.polish_mirrored)
            self.polisher = LocalSearch(self.lower, self.upper, centre, self.rng, params, centre_fitness=self.best_f)
            self.polisher.set_budget(self.budget - s.iteration)  # its generations: the rest of the run's iterations
        if self.polisher is not None:
            return self.polisher.ask()
        if s.iteration == 0:
            return self._to_box(s.position)
        position, velocity = self._move()
        self.state = SwarmState(position, velocity, s.personal_best, s.personal_best_f, s.iteration)
        return self._to_box(position)

    def _move(self) -> tuple[np.ndarray, np.ndarray]:
        """New positions and velocities ``(n, dims)`` by :func:`swarm_step` (or its compiled twin)."""
        s, p = self.state, self.params
        n, dims = s.position.shape
        w = max(p.inertia * p.inertia_decay**s.iteration, p.inertia_min)
        r1, r2 = self.rng.random((2, n, dims if p.per_dimension_random else 1))  # as two draws, one call
        social = np.atleast_2d(self._social_best())
        return self._step(s.position, s.velocity, s.personal_best, social, r1, r2, w, p.cognitive, p.social,
                          self.max_velocity, self.space_low, self.space_high)

    def tell(self, x: np.ndarray, fitness: np.ndarray) -> None:
        s = self.state
        if self.polisher is not None:
            self.polisher.tell(x, fitness)
            self.best_x, self.best_f = self.polisher.best_x, self.polisher.best_f  # it started from this run's best
            return
        better = fitness < s.personal_best_f
        personal_best = np.where(better[:, None], s.position, s.personal_best)
        personal_best_f = np.where(better, fitness, s.personal_best_f)
        self._record_best(x, fitness)
        self._global_best = personal_best[int(personal_best_f.argmin())].copy()
        self.state = SwarmState(s.position, s.velocity, personal_best, personal_best_f, s.iteration + 1)


class ThetaPSO(_Swarm):
    """Angle-encoded PSO (eq. (5)): the swarm flies in phase-angle space, positions are x = f(θ) (eq. (5))."""

    Params = ThetaPSOParams

    def __init__(self, lower, upper, population, rng, params=None):
        self._decode_sine = twin(decode_sine)
        super().__init__(lower, upper, population, rng, params)

    def _space(self):
        dims = self.lower.shape[0]
        clamp = np.full(dims, self.params.increment_clamp)
        return np.full(dims, -HALF_PI), np.full(dims, HALF_PI), clamp

    def _to_box(self, position):
        return self._decode_sine(np.sin(position), self.lower, self.upper)  # decode (eq. (5))

    def _from_box(self, x):
        return encode(x, self.lower, self.upper)


class PSO(_Swarm):
    """Conventional PSO on positions (eqs. (3)-(4))."""

    Params = PSOParams

    def _space(self):
        return self.lower, self.upper, self.params.velocity_clamp * (self.upper - self.lower)

    def _to_box(self, position):
        return position

    def _from_box(self, x):
        return x
