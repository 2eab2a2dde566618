"""Other optimisers as registered algorithms, for the quality benchmark (``benchmarks/peers.py``).

``cma-es`` (pycma) and ``pyswarms`` need the optional extra ``pip install thetaplan[bench]``; ``de`` (scipy's
``differential_evolution``) needs nothing more. Each gets the same box and, where its API allows, the same initial
population as θ-PSO, and one batch of ``len(population)`` evaluations per iteration, so a run of ``iterations``
iterations spends the same evaluations as the swarms:

- ``cma-es``: mean = the initial population's mean, σ0 = its mean standard deviation (box-normalised), λ = the
  population size; bounds by pycma's BoundTransform; normal deviates from the run's Generator.
- ``de``: ``init`` = the initial population itself, ``vectorized=True``, ``updating="deferred"``, no final polish,
  no early stop (tol = 0); scipy's default strategy best1bin, mutation (0.5, 1), recombination 0.7; ``rng`` = the
  run's Generator.
- ``pyswarms``: GlobalBestPSO with ``init_pos`` = the initial population and Clerc's constriction values
  (w = 0.7298, c1 = c2 = 1.49618). pyswarms draws from the global ``np.random`` (it takes no Generator), which this
  adapter seeds from the run's Generator: runs in one process are reproducible but must not interleave. pyswarms
  also reconfigures the root logger and writes ``./report.log`` on import and whenever a swarm is built;
  :func:`import_pyswarms` switches that off (an empty ``LOG_CFG`` logging config during the import, then
  ``Reporter._setup_logger`` replaced by a no-op).

scipy and pyswarms drive the objective themselves (callback style); :class:`CallbackBridge` turns such a solver
into ask/tell by running it in a helper thread that hands each batch over and waits for its fitness.
"""

from __future__ import annotations

import importlib
import os
import queue
import sys
import tempfile
import threading
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from thetaplan.errors import InputError
from thetaplan.optimizers.base import Optimizer

Solve = Callable[[Callable[[np.ndarray], np.ndarray]], Any]  # solve(objective (n, dims) -> (n,))


def require(module: str, algorithm: str) -> Any:
    """Import ``module`` or raise :class:`InputError` with the install hint."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(None, "algorithm", f"{algorithm} needs the package {module!r}: "
                         "pip install 'thetaplan[bench]'") from None


class _Stop(Exception):
    """Ends a solver's thread when its optimiser is discarded."""


@dataclass(frozen=True)
class _Failed:
    """What the solver's thread hands over instead of a batch when the solver raised: the caller re-raises it."""

    error: BaseException


def _serve(solve: Solve, requests: queue.Queue, replies: queue.Queue) -> None:
    """Thread body: run ``solve`` again and again, passing each batch out and each fitness back in."""

    def objective(x: np.ndarray) -> np.ndarray:
        requests.put(np.array(x, dtype=float))
        fitness = replies.get()
        if fitness is None:
            raise _Stop
        return fitness

    try:
        while True:
            solve(objective)
    except _Stop:
        pass
    except BaseException as exc:  # noqa: BLE001 (the waiting caller must not wait forever: it re-raises this)
        requests.put(_Failed(exc))


class CallbackBridge:
    """ask/tell over a callback-style solver ``solve(objective)`` that calls ``objective`` with batches ``(n, dims)``.

    The solver runs in a daemon thread, and only while the caller waits: :meth:`tell` returns once the solver has
    produced its next batch, so the two threads never compute at once and results are deterministic. If the solver
    returns, it is started again. The thread ends when the bridge is garbage-collected.
    """

    def __init__(self, solve: Solve):
        self._requests: queue.Queue = queue.Queue(maxsize=1)
        self._replies: queue.Queue = queue.Queue(maxsize=1)
        self._thread = threading.Thread(target=_serve, args=(solve, self._requests, self._replies), daemon=True)
        self._thread.start()
        weakref.finalize(self, self._replies.put, None)
        self._next = self._receive()

    def _receive(self) -> np.ndarray:
        """The solver's next batch; its exception, re-raised here, if it failed instead."""
        item = self._requests.get()
        if isinstance(item, _Failed):
            raise item.error
        return item

    def ask(self) -> np.ndarray:
        return self._next

    def tell(self, fitness: np.ndarray) -> None:
        self._replies.put(np.asarray(fitness, dtype=float))
        self._next = self._receive()


class _Bridged(Optimizer):
    """An optimiser whose steps come from a callback-style solver (subclasses give ``_solver``)."""

    def __init__(self, lower, upper, population, rng, params=None):
        super().__init__(lower, upper, population, rng, params)
        self.bridge = CallbackBridge(self._solver())

    def _solver(self) -> Solve:
        raise NotImplementedError

    def ask(self) -> np.ndarray:
        return np.clip(self.bridge.ask(), self.lower, self.upper)

    def tell(self, x: np.ndarray, fitness: np.ndarray) -> None:
        self._record_best(x, fitness)
        self.bridge.tell(np.minimum(fitness, np.finfo(float).max))


@dataclass(frozen=True)
class DEParams:
    """scipy ``differential_evolution`` settings (its defaults)."""

    mutation_low: float = 0.5  # F dithered in [low, high]
    mutation_high: float = 1.0
    recombination: float = 0.7  # CR


class DifferentialEvolution(_Bridged):
    """scipy's differential evolution, vectorised, deferred updating, from the given population."""

    Params = DEParams

    @classmethod
    def min_population(cls, params) -> int:
        return 5  # scipy: the strategy best1bin draws 4 distinct others besides the target

    def _solver(self) -> Solve:
        from scipy.optimize import differential_evolution  # scipy.optimize costs 0.4 s to import: only when used

        p, lower, upper, init, rng = self.params, self.lower, self.upper, self.population, self.rng

        def solve(objective):
            differential_evolution(
                lambda x: objective(x.T), list(zip(lower, upper)), init=init, rng=rng, vectorized=True,
                updating="deferred", polish=False, tol=0.0, atol=0.0, maxiter=10**9,
                mutation=(p.mutation_low, p.mutation_high), recombination=p.recombination,
            )

        return solve


def _no_logging_setup(reporter: Any, config_path: Any = None) -> None:
    """Stands in for pyswarms' ``Reporter._setup_logger`` (which takes over the root logger and writes a file)."""


def import_pyswarms() -> Any:
    """pyswarms, imported without touching the root logger or writing ``./report.log``."""
    if "pyswarms" not in sys.modules:
        with tempfile.TemporaryDirectory() as tmp:
            config = Path(tmp) / "logging.yaml"
            config.write_text("version: 1\ndisable_existing_loggers: false\n")
            old = os.environ.get("LOG_CFG")
            os.environ["LOG_CFG"] = str(config)
            try:
                require("pyswarms", "pyswarms")
            finally:
                if old is None:
                    del os.environ["LOG_CFG"]
                else:
                    os.environ["LOG_CFG"] = old
    module = require("pyswarms", "pyswarms")
    importlib.import_module("pyswarms.utils.reporter.reporter").Reporter._setup_logger = _no_logging_setup
    return module


@dataclass(frozen=True)
class PySwarmsParams:
    """pyswarms GlobalBestPSO options (Clerc's constriction values)."""

    inertia: float = 0.7298  # w
    cognitive: float = 1.49618  # c1
    social: float = 1.49618  # c2


class PySwarmsPSO(_Bridged):
    """pyswarms' GlobalBestPSO from the given population."""

    Params = PySwarmsParams

    def __init__(self, lower, upper, population, rng, params=None):
        self._ps = import_pyswarms()
        super().__init__(lower, upper, population, rng, params)

    def _solver(self) -> Solve:
        p, lower, upper, init = self.params, self.lower, self.upper, self.population
        seed = int(self.rng.integers(2**32))
        options = {"w": p.inertia, "c1": p.cognitive, "c2": p.social}
        ps = self._ps

        def solve(objective):
            np.random.seed(seed)  # pyswarms has no Generator argument (see the module docstring)
            swarm = ps.single.GlobalBestPSO(len(init), init.shape[1], options, bounds=(lower, upper),
                                            init_pos=init.copy())
            swarm.optimize(objective, iters=10**9, verbose=False)

        return solve


@dataclass(frozen=True)
class CMAESParams:
    """pycma settings; σ0 ≤ 0 means: the initial population's mean standard deviation (box-normalised)."""

    sigma0: float = 0.0  # σ0, share of the box's range


class CMAES(Optimizer):
    """pycma's CMA-ES in box-normalised coordinates, λ = the population size, native ask/tell."""

    Params = CMAESParams
    starts_from_population = False  # its mean and σ0 only: seeded rows would just move the mean

    @classmethod
    def min_population(cls, params) -> int:
        return 2  # pycma: at least two recombination weights

    def __init__(self, lower, upper, population, rng, params=None):
        cma = require("cma", "cma-es")
        super().__init__(lower, upper, population, rng, params)
        self.span = self.upper - self.lower
        unit = (self.population - self.lower) / self.span
        sigma0 = self.params.sigma0 if self.params.sigma0 > 0 else float(np.mean(unit.std(axis=0)))
        self.es = cma.CMAEvolutionStrategy(unit.mean(axis=0), sigma0, {
            "bounds": [0.0, 1.0], "popsize": len(unit), "verbose": -9, "verb_log": 0,
            "tolfun": 0, "tolfunhist": 0, "tolflatfitness": 10**9, "tolx": 0, "tolstagnation": 10**9,
            "randn": lambda lam, n: self.rng.standard_normal((lam, n)),
        })
        self._asked: list[np.ndarray] = []

    def ask(self) -> np.ndarray:
        self._asked = self.es.ask()
        return np.clip(self.lower + np.array(self._asked) * self.span, self.lower, self.upper)

    def tell(self, x: np.ndarray, fitness: np.ndarray) -> None:
        self._record_best(x, fitness)
        self.es.tell(self._asked, list(np.minimum(fitness, np.finfo(float).max)))


@dataclass(frozen=True)
class GAParams:
    """pymoo GA settings (pymoo's defaults): tournament selection, SBX crossover, polynomial mutation, elitist
    (μ + λ) survival with λ = μ = the population size."""

    crossover_prob: float = 0.9  # p_c, SBX per pair
    crossover_eta: float = 15.0  # η_c, SBX distribution index
    mutation_eta: float = 20.0  # η_m, polynomial mutation distribution index (per-variable rate 1/D)


class GeneticAlgorithm(Optimizer):
    """pymoo's real-coded GA through its native ask/tell, from the given population, drawing from the run's
    Generator (pymoo's ``seed`` accepts it: ``default_rng(generator)`` is the generator itself).

    Duplicates are not eliminated (pymoo's default does): every generation is exactly λ evaluations.
    """

    Params = GAParams

    @classmethod
    def min_population(cls, params) -> int:
        return 2  # a mating pair

    def __init__(self, lower, upper, population, rng, params=None):
        require("pymoo", "ga")
        from pymoo.algorithms.soo.nonconvex.ga import GA
        from pymoo.core.problem import Problem
        from pymoo.operators.crossover.sbx import SBX
        from pymoo.operators.mutation.pm import PM

        super().__init__(lower, upper, population, rng, params)
        p = self.params
        self.problem = Problem(n_var=len(self.lower), n_obj=1, xl=self.lower, xu=self.upper)
        self.ga = GA(pop_size=len(self.population), sampling=self.population.copy(), eliminate_duplicates=False,
                     crossover=SBX(prob=p.crossover_prob, eta=p.crossover_eta), mutation=PM(eta=p.mutation_eta),
                     seed=rng)
        self.ga.setup(self.problem, termination=("n_gen", 10**9))
        self._asked: Any = None

    def ask(self) -> np.ndarray:
        self._asked = self.ga.ask()
        return np.clip(self._asked.get("X"), self.lower, self.upper)

    def tell(self, x: np.ndarray, fitness: np.ndarray) -> None:
        from pymoo.core.evaluator import Evaluator
        from pymoo.problems.static import StaticProblem

        self._record_best(x, fitness)
        finite = np.minimum(fitness, np.finfo(float).max)[:, None]
        Evaluator().eval(StaticProblem(self.problem, F=finite), self._asked)  # pymoo's documented ask/tell
        self.ga.tell(infills=self._asked)
