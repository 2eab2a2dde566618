"""Quantum-behaved PSO (Sun, Feng & Xu, "A global search strategy of quantum-behaved particle swarm optimization",
IEEE CIS 2004; the mbest form of "Particle swarm optimization with particles having quantum behavior", CEC 2004).

Each particle has no velocity; per dimension d it is drawn around its local attractor

    mbest = (1/M) Σ_i P_i,   p_id = φ·P_id + (1 − φ)·P_gd,   x_id = p_id ± β·|mbest_d − x_id|·ln(1/u),

with φ, u ~ U(0, 1) and the sign − when a third uniform draw is > 0.5 (the paper's pseudo-code), else +. The
contraction–expansion coefficient β decreases linearly over the run, β_k = β_max − (β_max − β_min)·k/T for the k-th
update of a T-iteration budget (1.0 → 0.5, the paper's schedule); without a known budget it stays at β_max. The
update is synchronous (the whole swarm is evaluated, then P_i, P_g and mbest are updated), as in the paper.
Where the paper is silent: points that leave the box are clipped to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.optimizers.base import Optimizer


@dataclass(frozen=True)
class QPSOParams:
    """QPSO settings (the paper's)."""

    beta_max: float = 1.0  # β at the start of the run
    beta_min: float = 0.5  # β at the end of the run


class QPSO(Optimizer):
    """Quantum-behaved PSO with the mean best position (mbest) and a linearly decreasing β."""

    Params = QPSOParams

    def __init__(self, lower, upper, population, rng, params=None):
        super().__init__(lower, upper, population, rng, params)
        self.position = self.population.copy()  # x_i, (M, D)
        self.personal_best = self.population.copy()  # P_i, (M, D)
        self.personal_best_f = np.full(len(self.position), np.inf)
        self.iteration = 0  # k: updates made so far

    @property
    def beta(self) -> float:
        """β of the next update (the k-th, k ≥ 1)."""
        p = self.params
        if self.budget is None:
            return p.beta_max
        return p.beta_max - (p.beta_max - p.beta_min) * self.iteration / self.budget

    def ask(self) -> np.ndarray:
        if self.iteration == 0:
            return self.position.copy()
        x = self.position
        mbest = self.personal_best.mean(axis=0)  # (D,)
        phi, u, sign = self.rng.random((3, *x.shape))
        attractor = phi * self.personal_best + (1.0 - phi) * self.best_x  # p_id
        step = self.beta * np.abs(mbest - x) * np.log(1.0 / u)
        x = np.where(sign > 0.5, attractor - step, attractor + step)
        self.position = np.clip(x, self.lower, self.upper)
        return self.position.copy()

    def tell(self, x: np.ndarray, fitness: np.ndarray) -> None:
        better = fitness < self.personal_best_f
        self.personal_best[better], self.personal_best_f[better] = x[better], fitness[better]
        self._record_best(x, fitness)  # P_g: the best personal best is the best point seen
        self.iteration += 1
