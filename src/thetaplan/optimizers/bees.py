"""Artificial bee colony (Karaboga & Basturk, "A powerful and efficient algorithm for numerical function
optimization: artificial bee colony (ABC) algorithm", J. Global Optimization 39, 459–471, 2007).

SN = n/2 food sources (the first SN points of the population) with SN employed and SN onlooker bees. Per cycle:
each employed bee i tries v_ij = x_ij + φ·(x_ij − x_kj) (one random dimension j, a random other source k,
φ ~ U(−1, 1), clipped to the box) and keeps the better (greedy); each onlooker picks a source with probability
p_i = fit_i / Σ fit (fit = 1/(1 + f) for f ≥ 0, 1 + |f| otherwise) and does the same; then the source with the most
failed trials, if above ``limit`` (default SN·D, the paper's), is abandoned for a uniform random one (the scout).
The search is sequential — a bee sees the sources as the previous bees left them — so :meth:`ask` returns one
candidate at a time, like :mod:`.spso`.

Why not a library: niapy's ``ArtificialBeeColonyAlgorithm`` (2.7.1) checks the abandonment limit of the onlooker
phase on the wrong index (``trials[i]``, the last employed bee, instead of ``trials[s]``), so onlooker failures
abandon the wrong source; it also deep-copies an object per evaluated point, runs its own loop (an ask/tell bridge
would need a thread hand-over per point) and calls ``logging.basicConfig()`` on import. pymoo and nevergrad have no
ABC (docs/benchmark.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generator

import numpy as np

from thetaplan.optimizers.base import Optimizer


@dataclass(frozen=True)
class ABCParams:
    """ABC settings; colony size = the population size, SN = half of it."""

    limit: int = 0  # trials before a source is abandoned; 0: SN·D (Karaboga & Basturk)


def fitness_value(f: np.ndarray) -> np.ndarray:
    """ABC's fit_i of costs f: 1/(1 + f) for f ≥ 0, 1 + |f| below."""
    return np.where(f >= 0, 1.0 / (1.0 + np.maximum(f, 0.0)), 1.0 + np.abs(f))


class ArtificialBeeColony(Optimizer):
    """Karaboga & Basturk's ABC, one bee per ask/tell after the initial sources."""

    Params = ABCParams

    @classmethod
    def min_population(cls, params) -> int:
        return 4  # SN = 2 sources: a bee needs another source to move against

    def __init__(self, lower, upper, population, rng, params=None):
        super().__init__(lower, upper, population, rng, params)
        self.sources = len(self.population) // 2  # SN
        self.limit = self.params.limit or self.sources * len(self.lower)
        self._bees = self._colony()
        self._next = next(self._bees)

    def ask(self) -> np.ndarray:
        return self._next.copy()

    def tell(self, x: np.ndarray, fitness: np.ndarray) -> None:
        self._record_best(x, fitness)
        self._next = self._bees.send(fitness)

    def _colony(self) -> Generator[np.ndarray, np.ndarray, None]:
        """The algorithm as a coroutine: yields points ``(m, D)``, is sent their costs ``(m,)``."""
        rng, sn, dims = self.rng, self.sources, len(self.lower)
        food = self.population[:sn].copy()
        cost = (yield food).copy()
        trials = np.zeros(sn, dtype=int)
        while True:
            for i in range(sn):  # employed bees
                yield from self._search(i, food, cost, trials)
            for _ in range(sn):  # onlookers
                fit = fitness_value(cost)
                p = fit / fit.sum() if fit.sum() > 0 else None
                yield from self._search(int(rng.choice(sn, p=p)), food, cost, trials)
            worst = int(np.argmax(trials))  # scout
            if trials[worst] > self.limit:
                food[worst] = rng.uniform(self.lower, self.upper)
                cost[worst] = (yield food[worst : worst + 1])[0]
                trials[worst] = 0

    def _search(self, i: int, food: np.ndarray, cost: np.ndarray, trials: np.ndarray):
        """One bee at source i: v_ij = x_ij + φ(x_ij − x_kj), greedy selection (sources updated in place)."""
        rng = self.rng
        j = int(rng.integers(len(self.lower)))
        k = int(rng.integers(len(food) - 1))
        k += k >= i  # a source other than i
        candidate = food[i].copy()
        candidate[j] = np.clip(food[i, j] + rng.uniform(-1.0, 1.0) * (food[i, j] - food[k, j]),
                               self.lower[j], self.upper[j])
        f = (yield candidate[None])[0]
        if f < cost[i]:
            food[i], cost[i], trials[i] = candidate, f, 0
        else:
            trials[i] += 1
