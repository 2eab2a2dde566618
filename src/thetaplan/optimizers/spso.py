"""The PSO of SPSO (Phung & Ha 2021, "Safety-enhanced UAV path planning with spherical vector-based particle swarm
optimization", Applied Soft Computing 107, 107376), as its public code runs it.

The optimiser is a plain global-best PSO over a box; what makes it *spherical* is the problem it is given
(:mod:`thetaplan.spherical`: the registry marks ``spso`` and ``spso-paper`` with that encoding). As published:
per-dimension r1, r2, w = 1 for the first update and w ← 0.98·w after each iteration, c1 = c2 = 1.5, velocities
clipped to ±0.5 × each variable's range, position clipped to the box with the velocity mirrored where it left it,
zero initial velocity — the update of :func:`thetaplan.optimizers.swarm.swarm_step` — and, unlike θ-PSO and PSO here,
**asynchronous**: the particles move one after another, each evaluated at once, and the global best is replaced as
soon as a particle improves on it, so the next particle already follows the new best.

Asynchronous ask/tell, speculatively batched: the first :meth:`~SPSO.ask` returns the whole initial population (its
evaluation does not depend on the order); every later one returns the next particles of the sweep, i, i + 1, ... in the
order 1..n (up to ``SPECULATION`` of them), each moved towards the global best as it is *now*. :meth:`~SPSO.tell` then takes them in order and stops
after the first that improves on the global best: the particles after it were moved towards an old best, so they
are dropped and the next ask moves them again. A particle's move depends only on its own state, its r1, r2 and the
global best, so the result is the one-particle-at-a-time run's bit for bit (``tests/test_algorithms.py``), at a
fraction of the calls (docs/performance.md); the sweep's r1, r2 are drawn at its start, in the same order from the
same stream. Run by :meth:`~thetaplan.optimizers.base.Optimizer.run`, an iteration is still n evaluations (the
dropped ones are not counted). The published loop
evaluates the initial swarm and then makes ``MaxIt`` updates; here the initial evaluation counts as the first of
``iterations`` (as for every optimiser of the project), so 200 iterations are the initial swarm and 199 updates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.optimizers.base import Optimizer
from thetaplan.optimizers.swarm import swarm_step


@dataclass(frozen=True)
class SPSOParams:
    """SPSO's PSO settings; the defaults are the published ones."""

    inertia: float = 1.0  # w at the first update
    inertia_decay: float = 0.98  # w ← w · wdamp after each iteration
    cognitive: float = 1.5  # c1
    social: float = 1.5  # c2
    velocity_clamp: float = 0.5  # |v_j| ≤ clamp · (x_max,j − x_min,j)


PAPER_SPSO = SPSOParams()
SPECULATION = 128  # particles moved per ask at most: fewer calls against fewer dropped moves (docs/performance.md)


class SPSO(Optimizer):
    """Asynchronous global-best PSO (SPSO's update), its sweeps batched speculatively (see the module)."""

    Params = SPSOParams
    speculative = True

    def __init__(self, lower, upper, population, rng, params=None):
        super().__init__(lower, upper, population, rng, params)
        n, dims = self.population.shape
        self.position = self.population.copy()  # (n, dims)
        self.velocity = np.zeros((n, dims))
        self.personal_best = self.population.copy()
        self.personal_best_f = np.full(n, np.inf)
        self.max_velocity = self.params.velocity_clamp * (self.upper - self.lower)  # (dims,)
        self.iteration = 0  # k: 0 while the initial swarm is evaluated, then 1, 2, ...
        self.particle = 0  # i, the first particle the last ask moved
        self._draws = np.empty((n, 2, dims))  # the sweep's r1, r2 per particle
        self._moved = self.velocity  # the velocities of the last ask's particles

    @property
    def inertia(self) -> float:
        """w of the current iteration: w·wdamp^(k − 1) for the k-th update."""
        return self.params.inertia * self.params.inertia_decay ** (self.iteration - 1)

    def ask(self) -> np.ndarray:
        """The initial swarm, then particles i, i + 1, ... (at most ``SPECULATION``, not past the sweep's end) moved
        towards the global best as it is now."""
        if self.iteration == 0:
            return self.position.copy()
        i, p = self.particle, self.params
        if i == 0:  # as n calls of random((2, 1, dims)), one per particle
            self._draws = self.rng.random(self._draws.shape)
        batch = slice(i, i + SPECULATION)
        position, self._moved = swarm_step(
            self.position[batch], self.velocity[batch], self.personal_best[batch], self.best_x[None],
            self._draws[batch, 0], self._draws[batch, 1], self.inertia, p.cognitive, p.social, self.max_velocity,
            self.lower, self.upper,
        )
        return position

    def tell(self, x: np.ndarray, fitness: np.ndarray) -> int:
        """Take the particles of the last ask in order, up to the first that improves on the global best (the
        later ones followed an old best); return how many were taken."""
        if self.iteration == 0:
            self.personal_best_f = fitness.copy()
            self._record_best(x, fitness)
            self.iteration = 1
            return len(x)
        i = self.particle
        better = np.flatnonzero(fitness < self.best_f)  # f < best ≤ its personal best
        used = int(better[0]) + 1 if len(better) else len(x)
        taken = slice(i, i + used)
        self.position[taken], self.velocity[taken] = x[:used], self._moved[:used]
        improved = fitness[:used] < self.personal_best_f[taken]
        self.personal_best[taken][improved] = x[:used][improved]
        self.personal_best_f[taken][improved] = fitness[:used][improved]
        if len(better):  # the global best, at once (asynchronous)
            self.best_f, self.best_x = float(fitness[used - 1]), x[used - 1].copy()
        self.particle = (i + used) % len(self.position)
        if self.particle == 0:
            self.iteration += 1
        return used
