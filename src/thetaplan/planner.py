"""Plan a formation: settings, the run of an optimiser on a scenario, and the plan it produces.

``plan(scenario)`` is the library's main entry point; :class:`Plan` is the one result type for every algorithm
and writes (and reads back) the plan JSON that the other commands consume.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Callable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from thetaplan.atomic import write_text_atomic
from thetaplan.certificate import Certificate, certify
from thetaplan.corridors import Corridors, find_corridors
from thetaplan.cost import DEFAULT_SUBDIVISIONS, PathCost
from thetaplan.encoding import nodes_to_particles
from thetaplan.errors import InputError
from thetaplan.formation import uav_paths
from thetaplan.mission import End, FirmwareName, MissionCertificate, MissionSpec, certify_plan
from thetaplan.optimizers import DEFAULT_PIPELINE, get_algorithm, iterations_to_converge
from thetaplan.problem import PathProblem, SphericalProblem
from thetaplan.scenario import (
    AltitudeNodes, Constraint, Initialisation, PlannerSection, Scenario, Vec3, ViolationModel, Weights, parse_scenario,
    read_mapping, validation_problem,
)

PLAN_FORMAT = "thetaplan-plan/1"
GRAPH_STAGE = "graph+"  # an algorithm named graph+<optimiser> starts from a swarm seeded with corridors
SEED_SHARE = 0.2  # share of the swarm seeded with corridor paths by the graph stage
SEED_JITTER = 0.002  # σ of the Gaussian jitter of a seeded particle, share of the box's range per coordinate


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
        algorithm = get_algorithm(settings.algorithm)
        if not isinstance(settings.params, type(algorithm.params)):
            settings = dataclasses.replace(settings, params=algorithm.make_params(raw_params))
        given = "particles" if overrides.get("particles") is not None else "planner.particles"
        algorithm.check_population(settings.particles, settings.params, field=given)
        return settings


def _check_section(planner: PlannerSection) -> None:
    """A scenario's ``planner`` section names a registered algorithm, only parameters it has, and a population
    it can run with."""
    try:
        algorithm = get_algorithm(PlannerSettings.algorithm if planner.algorithm is None else planner.algorithm)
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
            get_algorithm(section.algorithm)
        except InputError as exc:
            raise InputError.for_argument("algorithm", exc.problem) from None
    return section


@dataclass(frozen=True)
class UavPlan:
    name: str
    offset: np.ndarray  # ΔT_n, (3,)
    path: np.ndarray  # T_n, (L, 3)


@dataclass(frozen=True)
class Plan:
    """A planned formation flight: the centroid path, every UAV's path, its cost and its certificate."""

    scenario: Scenario
    settings: PlannerSettings
    centroid: np.ndarray  # T*_F, (L, 3), start and target included
    uavs: list[UavPlan]
    cost: dict[str, float]  # total, length, violation, altitude
    certificate: Certificate
    history: np.ndarray  # best fitness per iteration
    evaluations: int
    elapsed_s: float
    status: str
    extra: dict[str, Any] = field(default_factory=dict)
    mission: MissionCertificate | None = None  # the certificate of the missions flown, once an end is chosen

    @property
    def feasible(self) -> bool:
        return self.certificate.feasible

    @property
    def names(self) -> list[str]:
        return [u.name for u in self.uavs]

    @property
    def paths(self) -> np.ndarray:
        """Every UAV's path, ``(N, L, 3)``."""
        return np.stack([u.path for u in self.uavs])

    def with_mission(self, spec: MissionSpec) -> "Plan":
        """This plan with the certificate of the missions that ``spec`` writes for it (docs/model.md, "Missions")."""
        return dataclasses.replace(self, mission=certify_plan(self.names, self.paths, self.scenario, spec))

    @property
    def iterations_to_converge(self) -> int:
        return iterations_to_converge(self.history) if len(self.history) else 0

    def to_dict(self) -> dict[str, Any]:
        """The plan file's content (see docs/plan-format.md)."""
        clearance = self.certificate.clearance
        return {
            "format": PLAN_FORMAT,
            "scenario": self.scenario.name,
            "algorithm": self.settings.algorithm,
            "seed": self.settings.seed,
            "centroid": self.centroid.tolist(),
            "uavs": [{"name": u.name, "offset": u.offset.tolist(), "path": u.path.tolist()} for u in self.uavs],
            "cost": {k: _finite_or_none(v) for k, v in self.cost.items()},
            "feasible": self.feasible,
            "clearance": _finite_or_none(clearance),
            "conflicts": [dataclasses.asdict(c) for c in self.certificate.conflicts],
            "ground_conflicts": [dataclasses.asdict(g) for g in self.certificate.ground],
            "band_excursions": [dataclasses.asdict(b) for b in self.certificate.band],
            "history": [_finite_or_none(h) for h in self.history.tolist()],
            "iterations": len(self.history),
            "iterations_to_converge": self.iterations_to_converge,
            "evaluations": self.evaluations,
            "elapsed_s": self.elapsed_s,
            "status": self.status,
            "settings": self.settings.to_dict(),
            "site": self.scenario.model_dump(mode="json", exclude={"planner"}),
            "site_sha256": site_digest(self.scenario),
            **({"mission": self.mission.to_dict(self.names)} if self.mission is not None else {}),
            **self.extra,
        }

    def write(self, path: str | Path) -> Path:
        """Write the plan JSON atomically."""
        return write_text_atomic(path, json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")


def site_digest(scenario: Scenario) -> str:
    """SHA-256 of the site a plan is made for (the scenario without its ``planner`` section, as canonical JSON):
    a plan file carries it, so an edit of its embedded site is detected and a site can be named by it."""
    site = scenario.model_dump(mode="json", exclude={"planner"})
    return hashlib.sha256(json.dumps(site, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _finite_or_none(value: float) -> float | None:
    """JSON has no NaN or infinity: a plan file stores ``null`` instead (a best cost of +inf: no finite path yet)."""
    return value if math.isfinite(value) else None


def build_problem(scenario: Scenario, settings: PlannerSettings) -> PathProblem:
    """The optimiser's view of ``scenario`` under ``settings``, in the encoding its algorithm needs."""
    if settings.cost == "spso":
        from thetaplan.cost_spso import SpsoCost

        cost = SpsoCost(scenario)
    else:
        cost = PathCost(scenario, settings.weights, settings.violation, settings.subdivisions,
                        altitude_nodes=settings.altitude_nodes)
    encoding = get_algorithm(settings.algorithm).encoding
    common = dict(init=settings.init, constraint=settings.constraint)
    if encoding == "box":
        return PathProblem(scenario, cost, settings.waypoints, **common)
    return SphericalProblem(scenario, cost, settings.waypoints, paper_angles=encoding == "spherical-paper", **common)


def make_plan(
    scenario: Scenario, settings: PlannerSettings, centroid: np.ndarray, history: np.ndarray,
    evaluations: int, elapsed_s: float, status: str,
) -> Plan:
    """Derive UAV paths, cost terms and certificate of a centroid path ``(L, 3)``."""
    problem = build_problem(scenario, settings)
    terms = problem.cost.terms(centroid[None])
    paths = uav_paths(centroid, scenario.offsets, scenario.formation.orientation)
    uavs = [UavPlan(f"uav{n + 1}", scenario.offsets[n], paths[n]) for n in range(len(paths))]
    cost = {k: float(getattr(terms, k)[0]) for k in ("total", "length", "violation", "altitude", "smoothness")
            if getattr(terms, k) is not None}
    return Plan(scenario, settings, centroid, uavs, cost, certify(paths, scenario), history, evaluations,
                elapsed_s, status)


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
    progress: Callable[[int, float], None] | None = None,
    **overrides: Any,
) -> Plan:
    """Plan ``scenario``: ``plan(load_scenario("site.yaml"), algorithm="pso", seed=3)``.

    Keyword ``overrides`` are :class:`PlannerSettings` fields; ``progress(iteration, best)`` is called per iteration
    (counted over all runs). With ``restarts`` > 1 the plan is the best of independent runs: collision-free by the
    certificate first, then the lowest cost; ``evaluations`` and ``elapsed_s`` add up all runs, ``history`` is the
    kept run's, ``extra["runs"]`` lists every run's seed, cost and certificate verdict and ``extra["kept_run"]`` its index.
    """
    settings = settings or PlannerSettings.resolve(scenario, **overrides)
    problem = build_problem(scenario, settings)
    algorithm = get_algorithm(settings.algorithm)
    corridors = find_corridors(problem)
    seeded = settings.algorithm.startswith(GRAPH_STAGE)
    runs = []
    for r, seed in enumerate(run_seeds(settings)):
        rng = np.random.default_rng(seed)
        population = problem.initial_population(rng, settings.particles)
        if seeded:
            seed_population(population, corridors, problem, rng)
        optimizer = algorithm.create(problem.lower, problem.upper, population, rng, settings.params)
        done = r * settings.iterations
        result = optimizer.run(problem, settings.iterations,
                               callback=progress and (lambda k, best, done=done: progress(done + k, best)))
        runs.append((seed, result, make_plan(scenario, settings, problem.nodes(result.x[None])[0], result.history,
                                             result.evaluations, result.elapsed_s, result.status.value)))
    kept = min(range(len(runs)), key=lambda i: (not runs[i][2].feasible, runs[i][1].fun))
    chosen = runs[kept][2]
    if len(runs) > 1:
        chosen = dataclasses.replace(
            chosen, evaluations=sum(r.evaluations for _, r, _ in runs),
            elapsed_s=sum(r.elapsed_s for _, r, _ in runs),
            extra={"kept_run": kept, "runs": [{"seed": seed, "cost": _finite_or_none(r.fun), "feasible": p.feasible}
                                              for seed, r, p in runs]},
        )
    if seeded and not chosen.feasible:
        chosen = fallback_to_corridor(chosen, corridors)
    return with_bound(chosen, corridors)


def seed_population(population: np.ndarray, corridors: Corridors, problem: PathProblem,
                    rng: np.random.Generator) -> None:
    """The graph stage: overwrite the first ``SEED_SHARE`` of ``population`` ``(n, 3v)`` (in place) with the corridors'
    seed paths, cycled; every copy but the first of each path gets Gaussian jitter of σ = ``SEED_JITTER`` × the
    box's range (docs/bound.md)."""
    count = min(len(population), round(SEED_SHARE * len(population))) if corridors.seeds else 0
    if count == 0:
        return
    seeds = nodes_to_particles(np.array(corridors.seeds))
    chosen = seeds[np.arange(count) % len(seeds)]
    jitter = SEED_JITTER * (problem.upper - problem.lower) * rng.normal(size=chosen.shape)
    jitter[: len(seeds)] = 0.0
    population[:count] = np.clip(chosen + jitter, problem.lower, problem.upper)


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


_PLAN_CONFIG = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False, strict=True)  # commands add keys


class _UavEntry(BaseModel):
    model_config = _PLAN_CONFIG
    name: str
    offset: Vec3
    path: list[Vec3]


class _MissionEntry(BaseModel):
    """The mission settings a plan file records (its certificate is always recomputed)."""

    model_config = _PLAN_CONFIG
    end: End
    firmware: FirmwareName
    rtl_alt: Annotated[float, Field(ge=0, le=10_000)]
    speed: Annotated[float, Field(gt=0, le=100)]
    margin: Annotated[float, Field(ge=0, le=1000)] = 0.0
    separation_margin: Annotated[float, Field(ge=0, le=1000)] = MissionSpec.separation_margin


class _PlanFile(BaseModel):
    """The keys of a plan file that :func:`read_plan` uses (docs/plan-format.md); other keys are kept by others."""

    model_config = _PLAN_CONFIG
    format: str  # checked against PLAN_FORMAT before validation
    scenario: str
    centroid: Annotated[list[Vec3], Field(min_length=2)]
    uavs: list[_UavEntry] | None = None
    history: list[float | None]  # null: no finite best cost yet
    evaluations: Annotated[int, Field(ge=0)]
    elapsed_s: Annotated[float, Field(ge=0)]
    status: str
    settings: PlannerSection
    site: dict[str, Any]
    site_sha256: Annotated[str, Field(pattern="^[0-9a-f]{64}$")] | None = None  # None: a plan file from before it
    mission: _MissionEntry | None = None


PLAN_TOLERANCE = 1e-6  # metres: a plan's nodes may differ this much from the site's start, target and offsets


def _check_plan_geometry(path: Path, entry: _PlanFile, scenario: Scenario, centroid: np.ndarray) -> None:
    """The plan belongs to its embedded site: same name, ends at start and target, UAVs at centroid + offsets."""
    if entry.scenario != scenario.name:
        raise InputError(path, "scenario", f"names scenario {entry.scenario!r} but its site is {scenario.name!r}: "
                         "the plan was made for another scenario")
    for index, key in ((0, "start"), (-1, "target")):
        if np.max(np.abs(centroid[index] - getattr(scenario, f"{key}_point"))) > PLAN_TOLERANCE:
            raise InputError(path, f"centroid[{index % len(centroid)}]", f"{centroid[index].tolist()} is not the "
                             f"site's {key} {getattr(scenario, key)}: the plan was made for another scenario")
    lower, upper = scenario.bounds.lower - PLAN_TOLERANCE, scenario.bounds.upper + PLAN_TOLERANCE
    outside = np.flatnonzero(np.any((centroid < lower) | (centroid > upper), axis=1))
    if len(outside):
        raise InputError(path, f"centroid[{outside[0]}]", f"{centroid[outside[0]].tolist()} lies outside the site's bounds")
    if entry.uavs is None:
        return
    if len(entry.uavs) != len(scenario.offsets):
        raise InputError(path, "uavs", f"lists {len(entry.uavs)} UAVs but the site's formation has {len(scenario.offsets)}")
    expected = uav_paths(centroid, scenario.offsets, scenario.formation.orientation)
    for n, uav in enumerate(entry.uavs):
        if np.max(np.abs(np.array(uav.offset) - scenario.offsets[n])) > PLAN_TOLERANCE:
            raise InputError(path, f"uavs[{n}].offset", f"{uav.offset} is not the formation's offset "
                             f"{scenario.formation.offsets[n]}")
        given = np.array(uav.path)
        if given.shape != expected[n].shape or np.max(np.abs(given - expected[n])) > PLAN_TOLERANCE:
            raise InputError(path, f"uavs[{n}].path", "does not match the centroid path plus the UAV's offset")


def read_plan(path: str | Path) -> Plan:
    """Read a plan file written by :meth:`Plan.write`; :class:`InputError` if it is not one, or not consistent."""
    path = Path(path)
    if path.suffix.lower() != ".json":
        raise InputError(path, None, "a plan file must be JSON (.json)")
    data = read_mapping(path)
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        raise InputError(path, "format", f"not a thetaplan plan file (expected format {PLAN_FORMAT!r})")
    try:
        entry = _PlanFile.model_validate(data)
    except ValidationError as exc:
        raise InputError(path, *validation_problem(exc)) from None
    try:
        scenario = parse_scenario(entry.site, source=path)
    except InputError as exc:
        raise InputError(path, f"site.{exc.field}" if exc.field else "site", exc.problem) from None
    try:
        settings = PlannerSettings.from_section(entry.settings)
    except InputError as exc:
        field = (exc.field or "").removeprefix("planner.")
        raise InputError(path, f"settings.{field}" if field else "settings", exc.problem) from None
    if entry.site_sha256 is not None and entry.site_sha256 != site_digest(scenario):
        raise InputError(path, "site_sha256", "does not match the plan's site: the site was edited after planning")
    centroid = np.array(entry.centroid, dtype=float)
    _check_plan_geometry(path, entry, scenario, centroid)
    history = np.array([np.inf if h is None else h for h in entry.history], dtype=float)
    made = make_plan(scenario, settings, centroid, history, entry.evaluations, entry.elapsed_s, entry.status)
    if entry.mission is None:
        return made
    m = entry.mission
    return made.with_mission(MissionSpec(m.end, m.firmware, m.rtl_alt, m.speed, m.margin, m.separation_margin))


def check_plan_matches(plan: Plan, scenario: Scenario, source: str | Path | None = None) -> None:
    """:class:`InputError` (naming ``source``, the plan file) unless ``plan`` was made for ``scenario``'s site.

    Call it when a user passes both a plan and a scenario. Everything but the ``planner`` section must agree.
    """
    mine = plan.scenario.model_dump(exclude={"planner"})
    theirs = scenario.model_dump(exclude={"planner"})
    for key, value in theirs.items():
        if mine.get(key) != value:
            raise InputError(source, f"site.{key}", f"differs from the {key} of scenario {scenario.name!r}: the plan "
                             "was made for another scenario")
