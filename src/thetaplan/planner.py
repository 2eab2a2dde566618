"""Plan a formation: settings, the run of an optimiser on a scenario, and the plan it produces.

``plan(scenario)`` is the library's main entry point; :class:`Plan` is the one result type for every algorithm
and writes (and reads back) the plan JSON that the other commands consume.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from thetaplan.atomic import write_text_atomic
from thetaplan.certificate import Certificate, certify
from thetaplan.cost import PathCost, Weights
from thetaplan.errors import InputError
from thetaplan.formation import uav_paths
from thetaplan.optimizers import get_algorithm, iterations_to_converge
from thetaplan.problem import Constraint, Initialisation, PathProblem
from thetaplan.scenario import Scenario, parse_scenario, read_mapping

PLAN_FORMAT = "thetaplan-plan/1"


@dataclass(frozen=True)
class PlannerSettings:
    """How to plan. Defaults are the paper's budget (100 particles, 10 waypoints, 300 iterations)."""

    algorithm: str = "theta-pso"
    particles: int = 100  # N
    waypoints: int = 10  # v
    iterations: int = 300
    subdivisions: int = 8  # segments per leg for J2 and J3
    weights: Weights = Weights()  # β1, β2, β3
    violation: str = "paper"  # "paper" (eqs. 11-15) or "exact"
    constraint: Constraint = "penalty"
    init: Initialisation = "line"
    seed: int = 0
    params: Any = None  # the algorithm's Params dataclass; None: its defaults

    @classmethod
    def resolve(cls, scenario: Scenario, **overrides: Any) -> "PlannerSettings":
        """Defaults, then the scenario's ``planner`` section, then ``overrides`` that are not None."""
        section = scenario.planner.model_dump(exclude_none=True)
        if "weights" in section:
            section["weights"] = Weights(**section["weights"])
        raw_params = section.pop("params", None)
        values = {**section, **{k: v for k, v in overrides.items() if v is not None}}
        settings = dataclasses.replace(cls(), **values)
        algorithm = get_algorithm(settings.algorithm)
        if not isinstance(settings.params, type(algorithm.params)):
            settings = dataclasses.replace(settings, params=algorithm.make_params(raw_params))
        return settings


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

    @property
    def feasible(self) -> bool:
        return self.certificate.feasible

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
            "cost": self.cost,
            "feasible": self.feasible,
            "clearance": clearance if math.isfinite(clearance) else None,
            "conflicts": [dataclasses.asdict(c) for c in self.certificate.conflicts],
            "history": self.history.tolist(),
            "iterations": len(self.history),
            "iterations_to_converge": self.iterations_to_converge,
            "evaluations": self.evaluations,
            "elapsed_s": self.elapsed_s,
            "status": self.status,
            "settings": _settings_dict(self.settings),
            "site": self.scenario.model_dump(mode="json", exclude={"planner"}),
            **self.extra,
        }

    def write(self, path: str | Path) -> Path:
        """Write the plan JSON atomically."""
        return write_text_atomic(path, json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")


def _settings_dict(settings: PlannerSettings) -> dict[str, Any]:
    out = dataclasses.asdict(settings)
    out["params"] = dataclasses.asdict(settings.params) if settings.params is not None else None
    return out


def build_problem(scenario: Scenario, settings: PlannerSettings) -> PathProblem:
    """The optimiser's view of ``scenario`` under ``settings``."""
    cost = PathCost(scenario, settings.weights, settings.violation, settings.subdivisions)  # type: ignore[arg-type]
    return PathProblem(scenario, cost, settings.waypoints, settings.init, settings.constraint)


def make_plan(
    scenario: Scenario, settings: PlannerSettings, centroid: np.ndarray, history: np.ndarray,
    evaluations: int, elapsed_s: float, status: str,
) -> Plan:
    """Derive UAV paths, cost terms and certificate of a centroid path ``(L, 3)``."""
    problem = build_problem(scenario, settings)
    terms = problem.cost.terms(centroid[None])
    paths = uav_paths(centroid, scenario.offsets, scenario.formation.orientation)
    uavs = [UavPlan(f"uav{n + 1}", scenario.offsets[n], paths[n]) for n in range(len(paths))]
    cost = {k: float(getattr(terms, k)[0]) for k in ("total", "length", "violation", "altitude")}
    return Plan(scenario, settings, centroid, uavs, cost, certify(paths, scenario), history, evaluations,
                elapsed_s, status)


def plan(
    scenario: Scenario,
    settings: PlannerSettings | None = None,
    *,
    progress: Callable[[int, float], None] | None = None,
    **overrides: Any,
) -> Plan:
    """Plan ``scenario``: ``plan(load_scenario("site.yaml"), algorithm="pso", seed=3)``.

    Keyword ``overrides`` are :class:`PlannerSettings` fields; ``progress(iteration, best)`` is called per iteration.
    """
    settings = settings or PlannerSettings.resolve(scenario, **overrides)
    problem = build_problem(scenario, settings)
    rng = np.random.default_rng(settings.seed)
    algorithm = get_algorithm(settings.algorithm)
    optimizer = algorithm.optimizer(
        problem.lower, problem.upper, problem.initial_population(rng, settings.particles), rng, settings.params
    )
    result = optimizer.run(problem, settings.iterations, callback=progress)
    centroid = problem.nodes(result.x[None])[0]
    return make_plan(scenario, settings, centroid, result.history, result.evaluations, result.elapsed_s,
                     result.status.value)


def read_plan(path: str | Path) -> Plan:
    """Read a plan file written by :meth:`Plan.write`; :class:`InputError` if it is not one."""
    path = Path(path)
    data = read_mapping(path) if path.suffix.lower() == ".json" else None
    if data is None:
        raise InputError(path, None, "a plan file must be JSON (.json)")
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        raise InputError(path, "format", f"not a thetaplan plan file (expected format {PLAN_FORMAT!r})")
    for key in ("site", "centroid", "settings", "history", "evaluations", "elapsed_s", "status"):
        if key not in data:
            raise InputError(path, key, "missing required key")
    scenario = parse_scenario(data["site"], source=f"{path}: site")
    try:
        centroid = np.array(data["centroid"], dtype=float)
        history = np.array(data["history"], dtype=float)
    except (TypeError, ValueError):
        raise InputError(path, "centroid", "expected a list of [x, y, z] numbers") from None
    if centroid.ndim != 2 or centroid.shape[1] != 3 or len(centroid) < 2 or not np.all(np.isfinite(centroid)):
        raise InputError(path, "centroid", "expected at least two finite [x, y, z] nodes")
    s = dict(data["settings"])
    try:
        algorithm = get_algorithm(s["algorithm"])
        s["weights"] = Weights(**s["weights"])
        s["params"] = dataclasses.replace(algorithm.params, **(s.get("params") or {}))
        settings = PlannerSettings(**s)
    except (InputError, KeyError, TypeError) as exc:
        raise InputError(path, "settings", f"not valid planner settings ({exc})") from None
    return make_plan(scenario, settings, centroid, history, int(data["evaluations"]), float(data["elapsed_s"]),
                     str(data["status"]))
