"""Ask/tell optimisers over a box, with one ``run()`` loop for all (pycma's OOOptimizer, evosax).

An optimiser knows nothing about UAVs: it proposes points in ``[lower, upper]`` (``ask``), is told their
fitness (``tell``) and keeps the best point seen. :meth:`Optimizer.run` owns the loop and the history, and stops
when :meth:`Optimizer.stop` names a reason (pycma's ``OOOptimizer.stop()``).
"""

from __future__ import annotations

import contextlib
import functools
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import Enum
from typing import Any, Callable, ClassVar

import numpy as np

from thetaplan.interrupts import deferred
from thetaplan.runtime import blas_pinned

Objective = Callable[[np.ndarray], np.ndarray]  # (n, dims) -> (n,)


class Status(str, Enum):
    """Why a run stopped."""

    MAX_ITERATIONS = "max_iterations"
    MAX_EVALUATIONS = "max_evaluations"


@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """What every optimiser returns, with scipy's ``OptimizeResult`` names: best point, its fitness, the counts,
    whether and why it stopped, and the run's record."""

    x: np.ndarray  # best point, (dims,)
    fun: float  # its fitness
    nit: int  # iterations: swarm evaluations (the initial one included)
    nfev: int  # objective evaluations
    success: bool  # the run ended on a stop criterion (the budget), not on an error
    message: str  # the stop criteria met, in words
    status: Status  # the first of them
    history: np.ndarray  # best fitness after each iteration, (nit,)
    elapsed_s: float


def sanitize(fitness: np.ndarray) -> np.ndarray:
    """NaN fitness is the worst value there is: +inf (``fmin`` ignores a NaN; every other value is its own)."""
    return np.fmin(np.asarray(fitness, dtype=float), np.inf)


def _one_blas_thread():
    """A context in which BLAS runs on one thread: threadpoolctl's limit, or nothing to do in a process whose BLAS
    started on one (:func:`thetaplan.runtime.blas_pinned`: a ``thetaplan`` command)."""
    return contextlib.nullcontext() if blas_pinned() else _blas_threads().limit(limits=1, user_api="blas")


@functools.cache
def _blas_threads():
    """The BLAS thread pools loaded by the first run (numpy's), looked up once per process: the lookup takes about
    1 ms, 2 % of a paper-sized run."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


class Optimizer(ABC):
    """Base of all optimisers. Subclasses set ``Params`` (a frozen dataclass) and fill in ask/tell."""

    Params: ClassVar[type]
    speculative: ClassVar[bool] = False  # ask may return more points than tell takes (tell returns how many it took)
    starts_from_population: ClassVar[bool] = True  # the initial points are its first ones (False: only their spread)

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
        self.nfev = 0  # objective evaluations so far in :meth:`run`
        self._limits: tuple[int, int | None] = (0, None)  # the run's iterations and max_evaluations
        self._refused = False  # the last ask would have gone past max_evaluations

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
    def tell(self, x: np.ndarray, fitness: np.ndarray) -> int | None:
        """Fitness ``(n,)`` of the points ``x`` returned by the last :meth:`ask` (or of its first n, when
        ``speculative``); a speculative optimiser returns how many of them, from the first, it took."""

    def stop(self) -> dict[str, Any]:
        """The stop criteria met so far, by name with their limit (pycma's ``OOOptimizer.stop()``): empty while the
        run goes on. ``max_iterations``: ``iterations`` swarm evaluations made; ``max_evaluations``: the next ask
        would go past ``max_evaluations``. A subclass may add criteria of its own (and call this)."""
        iterations, max_evaluations = self._limits
        reasons: dict[str, Any] = {}
        if self.nfev >= iterations * len(self.population):
            reasons[Status.MAX_ITERATIONS.value] = iterations
        if self._refused:
            reasons[Status.MAX_EVALUATIONS.value] = max_evaluations
        return reasons

    def _record_best(self, x: np.ndarray, fitness: np.ndarray) -> None:
        i = int(fitness.argmin())  # the method: without np.argmin's dispatch (~1 µs a generation)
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
        self.nfev, self._limits, self._refused = 0, (iterations, max_evaluations), False
        # The optimisers' linear algebra is small (3v × 3v matrices in the polish): BLAS threads only add hand-over
        # latency (20× on a 30 × 30 eigendecomposition here), so a run keeps BLAS to one thread.
        with _one_blas_thread():
            n = len(self.population)
            self.set_budget(iterations if max_evaluations is None else min(iterations, max_evaluations // n))
            while not (reasons := self.stop()):
                with deferred():  # Ctrl-C waits for the end of the batch: never inside compiled code
                    x = self.ask()
                    if max_evaluations is not None and self.nfev + len(x) > max_evaluations:
                        if not self.speculative or self.nfev >= max_evaluations:
                            self._refused = True
                            continue
                        x = x[: max_evaluations - self.nfev]
                    fitness = sanitize(objective(x))
                    taken = self.tell(x, fitness)
                    self.nfev += len(x) if taken is None else taken
                while self.nfev >= (len(history) + 1) * n:
                    history.append(self.best_f)
                    if callback is not None:
                        callback(len(history), self.best_f)
        return OptimizeResult(
            x=self.best_x.copy(),
            fun=self.best_f,
            nit=len(history),
            nfev=self.nfev,
            success=True,
            message="; ".join(f"{name} ({limit})" for name, limit in reasons.items()),
            status=Status(next(iter(reasons))),
            history=np.array(history),
            elapsed_s=time.perf_counter() - t0,
        )
