"""The PSO of SPSO (Phung & Ha 2021, "Safety-enhanced UAV path planning with spherical vector-based particle swarm
optimization", Applied Soft Computing 107, 107376), as its public code runs it.

The optimiser is a plain global-best PSO over a box; what makes it *spherical* is the problem it is given
(:mod:`thetaplan.spherical`: the registry marks ``spso`` and ``spso-paper`` with that encoding). As published:
per-dimension r1, r2, w = 1 for the first update and w ← 0.98·w after each iteration, c1 = c2 = 1.5, velocities
clipped to ±0.5 × each variable's range, position clipped to the box with the velocity mirrored where it left it,
zero initial velocity — the update of :func:`thetaplan.optimizers.swarm.swarm_step` — and, unlike θ-PSO and PSO here,
**asynchronous**: the particles move one after another, each evaluated at once, and the global best is replaced as
soon as a particle improves on it, so the next particle already follows the new best.

Asynchronous ask/tell: the first :meth:`~SPSO.ask` returns the whole initial population (its evaluation does not
depend on the order); every later one returns a single particle ``(1, dims)``, the next in the order 1..n. Run
by :meth:`~thetaplan.optimizers.base.Optimizer.run`, an iteration is still n evaluations. The published loop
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


class SPSO(Optimizer):
    """Asynchronous global-best PSO (SPSO's update): one particle per :meth:`ask` after the initial swarm."""

    Params = SPSOParams

    def __init__(self, lower, upper, population, rng, params=None):
        super().__init__(lower, upper, population, rng, params)
        n, dims = self.population.shape
        self.position = self.population.copy()  # (n, dims)
        self.velocity = np.zeros((n, dims))
        self.personal_best = self.population.copy()
        self.personal_best_f = np.full(n, np.inf)
        self.max_velocity = self.params.velocity_clamp * (self.upper - self.lower)  # (dims,)
        self.iteration = 0  # k: 0 while the initial swarm is evaluated, then 1, 2, ...
        self.particle = 0  # i, the particle the last ask moved

    @property
    def inertia(self) -> float:
        """w of the current iteration: w·wdamp^(k − 1) for the k-th update."""
        return self.params.inertia * self.params.inertia_decay ** (self.iteration - 1)

    def ask(self) -> np.ndarray:
        if self.iteration == 0:
            return self.position.copy()
        i, p = self.particle, self.params
        r1, r2 = self.rng.random((2, 1, self.position.shape[1]))
        position, velocity = swarm_step(
            self.position[i : i + 1], self.velocity[i : i + 1], self.personal_best[i : i + 1], self.best_x[None],
            r1, r2, self.inertia, p.cognitive, p.social, self.max_velocity, self.lower, self.upper,
        )
        self.position[i], self.velocity[i] = position[0], velocity[0]
        return position

    def tell(self, x: np.ndarray, fitness: np.ndarray) -> None:
        if self.iteration == 0:
            self.personal_best_f = fitness.copy()
            self._record_best(x, fitness)
            self.iteration = 1
            return
        i = self.particle
        if fitness[0] < self.personal_best_f[i]:
            self.personal_best[i], self.personal_best_f[i] = x[0], fitness[0]
            self._record_best(x, fitness)  # the global best, at once (asynchronous)
        self.particle = (i + 1) % len(self.position)
        if self.particle == 0:
            self.iteration += 1
