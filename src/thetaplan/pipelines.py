"""Pipelines: how one seeded run turns a problem into a result, as registered objects composed of stages.

A :class:`Pipeline` is an optional graph stage (:class:`CorridorSeeds`: part of the swarm starts on the corridor
graph's paths, docs/bound.md), one registered optimiser (whose ``Params`` hold its own phases: θ-PSO's swarm and
CMA-ES polish and the polish's share of the iterations, ``polish_share``), and the corridor fallback when the
optimised plan fails the certificate. Every registered algorithm is a pipeline of its own name (the optimiser alone);
:func:`register_pipeline` adds composed ones (nevergrad's ``Chaining(...).set_name(..., register=True)``). The
planner and the benchmarks run the registered pipeline itself.

Every registered optimiser X that starts from the points it is given (``starts_from_population``) over the box
encoding the corridor seeds are in has a seeded variant ``graph+X`` (:func:`register_seeded_variants`): the graph
stage, then X with its registered hyper-parameters, so that a study separates the seeding from the optimiser
(docs/benchmark.md). The graph stage's cost evaluations are part of each run's ``nfev``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from thetaplan.corridors import Corridors
from thetaplan.encoding import nodes_to_particles
from thetaplan.errors import InputError
from thetaplan.optimizers import REGISTRY, Algorithm, OptimizeResult, get_algorithm
from thetaplan.problem import PathProblem

if TYPE_CHECKING:
    from thetaplan.planner import PlannerSettings


@dataclass(frozen=True)
class CorridorSeeds:
    """The graph stage: the first ``share`` of the swarm starts on the corridors' seed paths, cycled; every copy
    but the first of each path gets Gaussian jitter of σ = ``jitter`` × the box's range per coordinate."""

    share: float = 0.2  # of the swarm (docs/bound.md)
    jitter: float = 0.002  # σ, share of the box's range

    def apply(self, population: np.ndarray, corridors: Corridors, problem: PathProblem,
              rng: np.random.Generator) -> None:
        """Overwrite the seeded rows of ``population`` ``(n, 3v)`` in place (none without corridor seeds)."""
        count = min(len(population), round(self.share * len(population))) if corridors.seeds else 0
        if count == 0:
            return
        seeds = nodes_to_particles(np.array(corridors.seeds))
        chosen = seeds[np.arange(count) % len(seeds)]
        noise = self.jitter * (problem.upper - problem.lower) * rng.normal(size=chosen.shape)
        noise[: len(seeds)] = 0.0
        population[:count] = np.clip(chosen + noise, problem.lower, problem.upper)


@dataclass(frozen=True)
class Pipeline:
    """A registered run recipe: ``seeds`` (None: no graph stage), then the registered ``optimizer``, then the
    corridor fallback (``fallback``) for a plan the certificate refuses."""

    name: str
    optimizer: str  # a name in the optimiser registry (its Params: the swarm's and the polish's shares)
    seeds: CorridorSeeds | None = None
    fallback: bool = False

    @property
    def algorithm(self) -> Algorithm:
        return get_algorithm(self.optimizer)

    def run(self, problem: PathProblem, settings: "PlannerSettings", seed: int, corridors: Corridors | None,
            callback: Callable[[int, float], None] | None = None) -> OptimizeResult:
        """One run from integer ``seed``: the initial population (the problem's, then the graph stage's seeds)
        and the optimiser's ``settings.iterations`` iterations."""
        rng = np.random.default_rng(seed)
        population = problem.initial_population(rng, settings.particles)
        if self.seeds is not None and corridors is not None:
            self.seeds.apply(population, corridors, problem, rng)
        optimizer = self.algorithm.create(problem.lower, problem.upper, population, rng, settings.params)
        result = optimizer.run(problem, settings.iterations, callback=callback)
        if self.seeds is None or corridors is None:
            return result
        return dataclasses.replace(result, nfev=result.nfev + corridors.evaluations)  # the graph stage's J too


PIPELINES: dict[str, Pipeline] = {}


def register_pipeline(pipeline: Pipeline) -> Pipeline:
    """Make ``pipeline`` available as ``--algorithm pipeline.name`` (its optimiser must be registered)."""
    if pipeline.name in PIPELINES:
        raise ValueError(f"a pipeline named {pipeline.name!r} is already registered")
    if pipeline.optimizer not in REGISTRY:
        raise ValueError(f"no optimiser named {pipeline.optimizer!r} for pipeline {pipeline.name!r}")
    PIPELINES[pipeline.name] = pipeline
    return pipeline


def pipeline_names() -> list[str]:
    """Every name ``--algorithm`` takes: the registered optimisers, then the composed pipelines, in registration
    order."""
    return [*REGISTRY, *(name for name in PIPELINES if name not in REGISTRY)]


def get_pipeline(name: str) -> Pipeline:
    """The pipeline called ``name``: a registered one, else the registered optimiser of that name alone;
    :class:`InputError` naming the known algorithms otherwise."""
    if name in PIPELINES:
        return PIPELINES[name]
    try:
        return Pipeline(name, get_algorithm(name).name)
    except InputError:
        raise InputError(None, "algorithm", f"unknown algorithm {name!r} (known: {', '.join(pipeline_names())})") \
            from None


def seedable(algorithm: Algorithm) -> bool:
    """Whether the graph stage can seed ``algorithm``: its points are the box's (the seeds' encoding) and its
    optimiser starts from the given population."""
    return algorithm.encoding == "box" and algorithm.optimizer.starts_from_population


def register_seeded_variants(seeds: CorridorSeeds = CorridorSeeds()) -> list[Pipeline]:
    """``graph+X`` for every :func:`seedable` registered X that is no pipeline itself and whose variant's name is
    not taken (``graph+theta-pso+cma-polish`` is the default, a finer polish): ``seeds``, then X."""
    taken = {*REGISTRY, *PIPELINES}
    return [register_pipeline(Pipeline(f"graph+{name}", name, seeds=seeds))
            for name, algorithm in list(REGISTRY.items())
            if seedable(algorithm) and name not in PIPELINES and f"graph+{name}" not in taken]


DEFAULT = "graph+theta-pso+cma-polish"
register_pipeline(Pipeline(DEFAULT, DEFAULT, seeds=CorridorSeeds(), fallback=True))
register_seeded_variants()
