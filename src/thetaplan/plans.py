"""The plan: a planned formation flight (:class:`Plan`, :class:`UavPlan`), its plan file (written by
:meth:`Plan.write`, read by :func:`read_plan`, docs/plan-format.md) and the check that a plan belongs to a site.

Export, plots, the viewer and the simulator take a :class:`Plan`; this module imports no optimiser (the planner's
settings are read by a function it is given).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Callable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from thetaplan.atomic import write_text_atomic
from thetaplan.certificate import Certificate, certify
from thetaplan.errors import InputError
from thetaplan.formation import uav_paths
from thetaplan.mission import End, FirmwareName, MissionCertificate, MissionSpec, certify_plan, first_safe_end
from thetaplan.problem import make_cost
from thetaplan.site.checks import validation_problem
from thetaplan.site.load import parse_scenario
from thetaplan.site.readers import read_mapping
from thetaplan.site.schema import PlannerSection, Scenario, Vec3
from thetaplan.site.units import in_pixels

if TYPE_CHECKING:
    from thetaplan.planner import PlannerSettings

PLAN_FORMAT = "thetaplan-plan/1"


@dataclass(frozen=True, eq=False)
class UavPlan:
    name: str
    offset: np.ndarray  # ΔT_n, (3,)
    path: np.ndarray  # T_n, (L, 3)


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned formation flight: the centroid path, every UAV's path, its cost and its certificate."""

    scenario: Scenario
    settings: "PlannerSettings"
    centroid: np.ndarray  # T*_F, (L, 3), start and target included
    uavs: list[UavPlan]
    cost: dict[str, float]  # total, length, violation, altitude
    certificate: Certificate
    history: np.ndarray  # best fitness per iteration
    evaluations: int
    elapsed_s: float
    status: str
    extra: dict[str, Any] = field(default_factory=dict)
    mission_certificate: MissionCertificate | None = None  # of the missions flown, once an end is chosen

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
        return dataclasses.replace(self, mission_certificate=certify_plan(self.names, self.paths, self.scenario, spec))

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
            "cost": {k: finite_or_none(v) for k, v in self.cost.items()},
            "feasible": self.feasible,
            "clearance": finite_or_none(clearance),
            "conflicts": [dataclasses.asdict(c) for c in self.certificate.conflicts],
            "ground_conflicts": [dataclasses.asdict(g) for g in self.certificate.ground],
            "band_excursions": [dataclasses.asdict(b) for b in self.certificate.band],
            "history": [finite_or_none(h) for h in self.history.tolist()],
            "iterations": len(self.history),
            "iterations_to_converge": self.iterations_to_converge,
            "evaluations": self.evaluations,
            "elapsed_s": self.elapsed_s,
            "status": self.status,
            "settings": self.settings.to_dict(),
            "site": self.scenario.model_dump(mode="json", exclude={"planner"}),
            "site_sha256": site_digest(self.scenario),
            **({"mission": self.mission_certificate.to_dict(self.names)} if self.mission_certificate is not None else {}),
            **self.extra,
        }

    def write(self, path: str | Path) -> Path:
        """Write the plan JSON atomically."""
        return write_text_atomic(path, json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")


def with_certified_missions(plan: Plan, spec: MissionSpec, choose_end: bool) -> Plan:
    """``plan`` with the certificate of the missions ``spec`` writes for it; with ``choose_end`` (no end asked for)
    a collision-free plan gets the first end certified on its site (reverse, land, rtl; ``spec``'s end if none is).
    The one choice of the end: :func:`thetaplan.planner.plan`, ``thetaplan export`` and ``simulate`` make it here.
    A site in DEM pixels gets none: it is not on Earth."""
    if in_pixels(plan.scenario):
        return plan  # not on Earth: no mission is written or flown (export refuses the site)
    if choose_end and plan.feasible:
        cert = first_safe_end(plan.names, plan.paths, plan.scenario, spec)
        if cert is not None:
            return dataclasses.replace(plan, mission_certificate=cert)
    return plan.with_mission(spec)


def reexport_spec(recorded: MissionSpec | None, given: MissionSpec, *, end: bool, rtl_alt: bool, firmware: bool,
                  margin: bool) -> MissionSpec:
    """The missions' settings when a plan is exported again: an option the user gave (its flag True) wins, else the
    plan's recorded one, else ``given``'s default; the recorded RTL altitude is kept unless an end other than rtl
    is given. Speed and altitude frame are always ``given``'s (the plan records no choice of them)."""
    if recorded is None:
        return given
    return dataclasses.replace(
        given, end=given.end if end else recorded.end, firmware=given.firmware if firmware else recorded.firmware,
        rtl_alt=given.rtl_alt if rtl_alt or (end and given.end != "rtl") else recorded.rtl_alt,
        margin=given.margin if margin else recorded.margin)


def site_digest(scenario: Scenario) -> str:
    """SHA-256 of the site a plan is made for (the scenario without its ``planner`` section, as canonical JSON):
    a plan file carries it, so an edit of its embedded site is detected and a site can be named by it."""
    site = scenario.model_dump(mode="json", exclude={"planner"})
    return hashlib.sha256(json.dumps(site, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def finite_or_none(value: float) -> float | None:
    """JSON has no NaN or infinity: a plan file stores ``null`` instead (a best cost of +inf: no finite path yet)."""
    return value if math.isfinite(value) else None


def iterations_to_converge(history: np.ndarray, rel_tol: float = 1e-3) -> int:
    """First iteration (1-based) whose best fitness is within ``rel_tol`` of the run's final best."""
    final = history[-1]
    within = history <= final + rel_tol * abs(final)
    return int(np.argmax(within)) + 1


def make_plan(
    scenario: Scenario, settings: PlannerSettings, centroid: np.ndarray, history: np.ndarray,
    evaluations: int, elapsed_s: float, status: str,
) -> Plan:
    """Derive UAV paths, cost terms and certificate of a centroid path ``(L, 3)``."""
    terms = make_cost(scenario, settings).terms(centroid[None])
    paths = uav_paths(centroid, scenario.offsets, scenario.formation.orientation)
    uavs = [UavPlan(f"uav{n + 1}", scenario.offsets[n], paths[n]) for n in range(len(paths))]
    cost = {k: float(getattr(terms, k)[0]) for k in ("total", "length", "violation", "altitude", "smoothness")
            if getattr(terms, k) is not None}
    return Plan(scenario, settings, centroid, uavs, cost, certify(paths, scenario), history, evaluations,
                elapsed_s, status)


# commands add keys; built when a plan is first read (a command that only writes one builds none: ~1.5 ms each)
_PLAN_CONFIG = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False, strict=True, defer_build=True)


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


def read_plan(path: str | Path, read_settings: Callable[[PlannerSection], "PlannerSettings"]) -> Plan:
    """Read a plan file written by :meth:`Plan.write`; :class:`InputError` if it is not one, or not consistent.

    ``read_settings`` turns its ``settings`` into the planner's (``PlannerSettings.from_section``: the algorithm's
    parameters are the optimiser registry's, which this module does not import)."""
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
        settings = read_settings(entry.settings)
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
