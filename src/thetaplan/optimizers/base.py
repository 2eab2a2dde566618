"""Ask/tell optimisers over a box, with one ``run()`` loop for all (pycma's OOOptimizer, evosax).

An optimiser knows nothing about UAVs: it proposes points in ``[lower, upper]`` (``ask``), is told their
fitness (``tell``) and keeps the best point seen. :meth:`Optimizer.run` owns the loop, stopping and history.
"""

from __future__ import annotations

import functools
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import Enum
from typing import Any, Callable, ClassVar

import numpy as np
from threadpoolctl import ThreadpoolController

from thetaplan.interrupts import deferred

Objective = Callable[[np.ndarray], np.ndarray]  # (n, dims) -> (n,)


class Status(str, Enum):
    """Why a run stopped."""

    MAX_ITERATIONS = "max_iterations"
    MAX_EVALUATIONS = "max_evaluations"


@dataclass(frozen=True)
class OptimizeResult:
    """What every optimiser returns (scipy's OptimizeResult): best point, its fitness and the run's record."""

    x: np.ndarray  # best point, (dims,)
    fun: float  # its fitness
    iterations: int  # swarm evaluations (the initial one included)
    evaluations: int  # objective evaluations
    status: Status
    history: np.ndarray  # best fitness after each iteration, (iterations,)
    elapsed_s: float


def sanitize(fitness: np.ndarray) -> np.ndarray:
    """NaN fitness is the worst value there is: +inf."""
    f = np.asarray(fitness, dtype=float)
    return np.where(np.isnan(f), np.inf, f)


@functools.cache
def _blas_threads() -> ThreadpoolController:
    """The BLAS thread pools loaded by the first run (numpy's), looked up once per process: the lookup takes about
    1 ms, 2 % of a paper-sized run."""
    return ThreadpoolController()


class Optimizer(ABC):
    """Base of all optimisers. Subclasses set ``Params`` (a frozen dataclass) and fill in ask/tell."""

    Params: ClassVar[type]

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        population: np.ndarray,
        rng: np.random.Generator,
        params: Any = None,
    ):
        """``population``: the initial points ``(n, dims)`` inside the box, which also fixes the swarm size."""
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.population = np.clip(np.asarray(population, dtype=float), self.lower, self.upper)
        self.rng = rng
        self.params = params if params is not None else self.Params()
        self.best_x = self.population[0].copy()
        self.best_f = np.inf
        self.budget: int | None = None  # iterations the run will make, if known (see :meth:`set_budget`)

    @classmethod
    def min_population(cls, params: Any) -> int:
        """The smallest population this optimiser can run with ``params`` (checked before a run starts)."""
        return 1

    def set_budget(self, iterations: int) -> None:
        """Tell the optimiser how many ask/tell iterations it will get (phase schedules use it; optional)."""
        self.budget = int(iterations)

    @abstractmethod
    def ask(self) -> np.ndarray:
        """The next points to evaluate, ``(m, dims)``: the whole population (m = n) or, asynchronous, fewer."""

    @abstractmethod
    def tell(self, x: np.ndarray, fitness: np.ndarray) -> None:
        """Fitness ``(n,)`` of the points ``x`` returned by the last :meth:`ask`."""

    def _record_best(self, x: np.ndarray, fitness: np.ndarray) -> None:
        i = int(np.argmin(fitness))
        if fitness[i] < self.best_f:
            self.best_f = float(fitness[i])
            self.best_x = x[i].copy()

    def run(
        self,
        objective: Objective,
        iterations: int,
        max_evaluations: int | None = None,
        callback: Callable[[int, float], None] | None = None,
    ) -> OptimizeResult:
        """Ask, evaluate, tell for ``iterations`` swarm evaluations (or until ``max_evaluations``).

        An iteration is ``len(population)`` evaluations: most optimisers ask for that many points at once, an
        asynchronous one (SPSO) may ask for fewer at a time; ``history`` and ``callback`` follow whole iterations.
        """
        t0 = time.perf_counter()
        history: list[float] = []
        evaluations = 0
        status = Status.MAX_ITERATIONS
        # The optimisers' linear algebra is small (3v × 3v matrices in the polish): BLAS threads only add hand-over
        # latency (20× on a 30 × 30 eigendecomposition here), so a run keeps BLAS to one thread.
        with _blas_threads().limit(limits=1, user_api="blas"):
            n = len(self.population)
            self.set_budget(iterations if max_evaluations is None else min(iterations, max_evaluations // n))
            while evaluations < iterations * n:
                with deferred():  # Ctrl-C waits for the end of the batch: never inside compiled code
                    x = self.ask()
                    if max_evaluations is not None and evaluations + len(x) > max_evaluations:
                        status = Status.MAX_EVALUATIONS
                        break
                    fitness = sanitize(objective(x))
                    evaluations += len(x)
                    self.tell(x, fitness)
                while evaluations >= (len(history) + 1) * n:
                    history.append(self.best_f)
                    if callback is not None:
                        callback(len(history), self.best_f)
        return OptimizeResult(
            x=self.best_x.copy(),
            fun=self.best_f,
            iterations=len(history),
            evaluations=evaluations,
            status=status,
            history=np.array(history),
            elapsed_s=time.perf_counter() - t0,
        )
