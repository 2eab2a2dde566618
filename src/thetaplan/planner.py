"""Plan a formation: settings and the run of an optimiser on a scenario.

``plan(scenario)`` is the library's main entry point; its result is a :class:`thetaplan.plans.Plan`, the one result
type for every algorithm, which writes (and :func:`read_plan` reads back) the plan JSON that the other commands consume.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from pydantic import ValidationError

from thetaplan import plans
from thetaplan.corridors import Corridors, find_corridors
from thetaplan.cost import DEFAULT_SUBDIVISIONS
from thetaplan.errors import InputError
from thetaplan.pipelines import get_pipeline
from thetaplan.mission import MissionSpec
from thetaplan.plans import Plan, finite_or_none, make_plan, with_certified_missions
from thetaplan.problem import PathProblem, SphericalProblem, make_cost
from thetaplan.site.checks import validation_problem
from thetaplan.site.schema import AltitudeNodes, Constraint, Initialisation, PlannerSection, Scenario, ViolationModel, Weights



@dataclass(frozen=True)
class PlannerSettings:
    """How to plan. Defaults are the paper's budget (100 particles, 10 waypoints, 300 iterations)."""

    algorithm: str = "graph+theta-pso+cma-polish"  # the graph stage (corridor seeds), a θ-PSO swarm, then a CMA-ES polish
    particles: int = 100  # N
    waypoints: int = 10  # v
    iterations: int = 300
    subdivisions: int = DEFAULT_SUBDIVISIONS  # segments per leg for J2 and J3
    weights: Weights = Weights()  # β1, β2, β3
    violation: ViolationModel = "union"  # paper (eqs. (12)-(18)) + exact zones; "paper" alone; "exact" alone
    cost: str = "paper"  # "paper" (eq. (9)) or "spso" (thetaplan.cost_spso: the SPSO benchmark's J)
    altitude_nodes: AltitudeNodes = "split"  # J3 over the split path's nodes or over the v + 2 nodes (docs/model.md)
    constraint: Constraint = "penalty"
    init: Initialisation = "line"
    seed: int = 0
    restarts: int = 1  # independent runs; the plan keeps the best (see :func:`run_seeds`)
    params: Any = None  # the algorithm's Params dataclass; None: its defaults

    def to_dict(self) -> dict[str, Any]:
        """Every setting as plain JSON data, the algorithm's hyper-parameters included (the plan file's ``settings``)."""
        out = dataclasses.asdict(self)
        out["weights"] = self.weights.model_dump()
        out["params"] = dataclasses.asdict(self.params) if self.params is not None else None
        return out

    @classmethod
    def resolve(cls, scenario: Scenario, **overrides: Any) -> "PlannerSettings":
        """Defaults, then the scenario's ``planner`` section, then ``overrides`` that are not None."""
        return cls.from_section(scenario.planner, **overrides)

    @classmethod
    def from_section(cls, planner: PlannerSection, **overrides: Any) -> "PlannerSettings":
        """Defaults, then a validated ``planner`` section, then ``overrides`` (checked by the same rules)."""
        _check_section(planner)
        checked = set(PlannerSection.model_fields) - {"weights", "params"}  # those two come as dataclasses
        parse_planner_options({k: v for k, v in overrides.items() if k in checked})
        section = {name: getattr(planner, name) for name in planner.model_fields_set if getattr(planner, name) is not None}
        raw_params = section.pop("params", None)
        values = {**section, **{k: v for k, v in overrides.items() if v is not None}}
        settings = dataclasses.replace(cls(), **values)
        algorithm = get_pipeline(settings.algorithm).algorithm
        if not isinstance(settings.params, type(algorithm.params)):
            settings = dataclasses.replace(settings, params=algorithm.make_params(raw_params))
        given = "particles" if overrides.get("particles") is not None else "planner.particles"
        algorithm.check_population(settings.particles, settings.params, field=given)
        return settings


def _check_section(planner: PlannerSection) -> None:
    """A scenario's ``planner`` section names a registered algorithm, only parameters it has, and a population
    it can run with."""
    try:
        algorithm = get_pipeline(PlannerSettings.algorithm if planner.algorithm is None else planner.algorithm).algorithm
        params = algorithm.make_params(planner.params)
        if planner.particles is not None:
            algorithm.check_population(planner.particles, params, field="planner.particles")
    except InputError as exc:
        field = f"planner.{exc.field}" if exc.field == "algorithm" else exc.field or "planner"
        raise InputError(None, field, exc.problem) from None


def parse_planner_options(values: dict[str, Any]) -> PlannerSection:
    """Validate planner settings given outside a file (keyword arguments, or ``--particles`` on the command line)
    by the file's rules. ``None`` values are ignored; a bad value raises :class:`InputError` for that argument."""
    try:
        section = PlannerSection.model_validate({k: v for k, v in values.items() if v is not None})
    except ValidationError as exc:
        field, problem = validation_problem(exc)
        raise InputError.for_argument(field, problem) from None
    if section.algorithm is not None:
        try:
            get_pipeline(section.algorithm)
        except InputError as exc:
            raise InputError.for_argument("algorithm", exc.problem) from None
    return section


def build_problem(scenario: Scenario, settings: PlannerSettings) -> PathProblem:
    """The optimiser's view of ``scenario`` under ``settings``, in the encoding its algorithm needs."""
    cost = make_cost(scenario, settings)
    encoding = get_pipeline(settings.algorithm).algorithm.encoding
    common = dict(init=settings.init, constraint=settings.constraint)
    if encoding == "box":
        return PathProblem(scenario, cost, settings.waypoints, **common)
    return SphericalProblem(scenario, cost, settings.waypoints, paper_angles=encoding == "spherical-paper", **common)


def run_seed(sequence: np.random.SeedSequence) -> int:
    """The integer seed a spawned run gives to ``plan`` (and a user to ``thetaplan plan --seed``): the sequence's
    first 32-bit word. The one seed derivation of ``--restarts`` and ``compare``."""
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def run_seeds(settings: PlannerSettings) -> list[int]:
    """The seed of each run: ``seed`` itself for one run; for ``restarts`` = R > 1, the :func:`run_seed` of each of
    ``SeedSequence(seed).spawn(R)``, each replayable alone."""
    if settings.restarts == 1:
        return [settings.seed]
    return [run_seed(s) for s in np.random.SeedSequence(settings.seed).spawn(settings.restarts)]


def plan(
    scenario: Scenario,
    settings: PlannerSettings | None = None,
    *,
    mission: MissionSpec | None = MissionSpec(),
    choose_end: bool = True,
    progress: Callable[[int, float], None] | None = None,
    **overrides: Any,
) -> Plan:
    """Plan ``scenario``: ``plan(load_scenario("site.yaml"), algorithm="pso", seed=3)``; the same plan, file for file,
    as ``thetaplan plan --seed 3 --algorithm pso site.yaml``.

    Keyword ``overrides`` are :class:`PlannerSettings` fields; ``progress(iteration, best)`` is called per iteration
    (counted over all runs). Each run is the registered pipeline of ``settings.algorithm``
    (:func:`thetaplan.pipelines.get_pipeline`). The plan carries the certificate of the missions ``mission`` writes
    (None: none), the end chosen as :func:`thetaplan.plans.with_certified_missions` does unless ``choose_end`` is
    False. With ``restarts`` > 1 the plan is the best of independent runs: collision-free by the certificate first,
    then the lowest cost; ``evaluations`` and ``elapsed_s`` add up all runs, ``history`` is the
    kept run's, ``extra["runs"]`` lists every run's seed, cost and certificate verdict and ``extra["kept_run"]`` its index.
    """
    settings = settings or PlannerSettings.resolve(scenario, **overrides)
    problem = build_problem(scenario, settings)
    pipeline = get_pipeline(settings.algorithm)
    corridors = graph_stage(scenario, settings, problem, seeds=pipeline.seeds is not None)
    runs = []
    for r, seed in enumerate(run_seeds(settings)):
        done = r * settings.iterations
        result = pipeline.run(problem, settings, seed, corridors,
                              callback=progress and (lambda k, best, done=done: progress(done + k, best)))
        runs.append((seed, result, make_plan(scenario, settings, problem.nodes(result.x[None])[0], result.history,
                                             result.nfev, result.elapsed_s, result.status.value)))
    kept = min(range(len(runs)), key=lambda i: (not runs[i][2].feasible, runs[i][1].fun))
    chosen = runs[kept][2]
    if len(runs) > 1:
        chosen = dataclasses.replace(
            chosen, evaluations=sum(r.nfev for _, r, _ in runs),
            elapsed_s=sum(r.elapsed_s for _, r, _ in runs),
            extra={"kept_run": kept, "runs": [{"seed": seed, "cost": finite_or_none(r.fun), "feasible": p.feasible}
                                              for seed, r, p in runs]},
        )
    if pipeline.fallback and not chosen.feasible:
        chosen = fallback_to_corridor(chosen, corridors)
    chosen = with_bound(chosen, corridors)
    return chosen if mission is None else with_certified_missions(chosen, mission, choose_end)


GRAPH_STAGES_KEPT = 8  # graph_stage: the last results kept in this process
_graph_stages: dict[tuple, tuple[Scenario, Corridors]] = {}


def graph_stage(scenario: Scenario, settings: PlannerSettings, problem: PathProblem, seeds: bool) -> Corridors:
    """:func:`~thetaplan.corridors.find_corridors` of ``problem`` (the bound always, the seeds if ``seeds``), once
    per scenario object and the settings that build the problem: the stage draws no random numbers, so the plans
    of many seeds of one site (a study's runs, a test's seeds) share it, its evaluations counted in each. The
    scenario is frozen (its DEM read once), and kept with the result so that its ``id`` is not reused; the seed
    paths are made read-only."""
    key = (id(scenario), settings.waypoints, settings.subdivisions, settings.weights, settings.violation,
           settings.cost, settings.altitude_nodes, settings.constraint, settings.init,
           get_pipeline(settings.algorithm).algorithm.encoding,
           getattr(problem.cost, "kernel", None), seeds)
    if key in _graph_stages:
        return _graph_stages[key][1]
    corridors = find_corridors(problem, seeds=seeds)
    for path in corridors.seeds:  # shared by later plans: nobody may change them in place
        path.setflags(write=False)
    while len(_graph_stages) >= GRAPH_STAGES_KEPT:
        del _graph_stages[next(iter(_graph_stages))]
    _graph_stages[key] = (scenario, corridors)
    return corridors


def fallback_to_corridor(chosen: Plan, corridors: Corridors) -> Plan:
    """The optimised plan failed the certificate: the lowest-cost corridor seed path that passes it, if one does
    (``status`` "corridor-fallback"), else ``chosen`` unchanged."""
    candidates = [make_plan(chosen.scenario, chosen.settings, nodes, chosen.history, chosen.evaluations,
                            chosen.elapsed_s, "corridor-fallback") for nodes in corridors.seeds]
    feasible = [c for c in candidates if c.feasible]
    if not feasible:
        return chosen
    best = min(feasible, key=lambda c: c.cost["total"])
    return dataclasses.replace(best, extra={**chosen.extra, "fallback": "the optimised plan failed the certificate; "
                                            f"this is the graph's corridor path (optimised cost was "
                                            f"{chosen.cost['total']:.3f})"})


def with_bound(chosen: Plan, corridors: Corridors) -> Plan:
    """``chosen`` with ``extra["bound"]``: the lower bound and the plan's optimality gap (docs/bound.md)."""
    bound = corridors.bound
    if bound is None:
        entry = {"length": None, "covers_plan": False, "gap": None, "summary": corridors.note}
        return dataclasses.replace(chosen, extra={**chosen.extra, "bound": entry})
    args = (chosen.cost["length"], chosen.centroid, chosen.cost["violation"])
    entry = {**bound.to_dict(*args), "summary": bound.describe(*args)}
    return dataclasses.replace(chosen, extra={**chosen.extra, "bound": entry})


def read_plan(path: str | Path) -> Plan:
    """Read a plan file written by :meth:`Plan.write` (:func:`thetaplan.plans.read_plan` with the planner's
    settings); :class:`InputError` if it is not one, or not consistent."""
    return plans.read_plan(path, PlannerSettings.from_section)
