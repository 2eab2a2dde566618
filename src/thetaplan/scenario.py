"""Scenario files: the site geometry (bounds, obstacles, altitude band), the formation and planner settings.

A scenario is read from YAML, TOML or JSON with the keys of ``bridge.yaml``. Every field is validated with
pydantic; cross-field rules (bounds ordered, start inside the bounds, ...) are checked afterwards so that every
message carries the path of the field it is about.
"""

from __future__ import annotations

import json
import tomllib
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from thetaplan.errors import InputError

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Interval = Annotated[list[float], Field(min_length=2, max_length=2)]
PositiveFloat = Annotated[float, Field(gt=0)]
NonNegativeFloat = Annotated[float, Field(ge=0)]


class Origin(BaseModel):
    """Geodetic position of the local frame's origin (WGS84 degrees, metres above mean sea level)."""

    model_config = _STRICT
    lat: Annotated[float, Field(ge=-90, le=90)]
    lon: Annotated[float, Field(ge=-180, le=180)]
    alt: float = 0.0


class Bounds(BaseModel):
    """The operation space: ``[min, max]`` along each local axis, metres."""

    model_config = _STRICT
    x: Interval
    y: Interval
    z: Interval

    @property
    def lower(self) -> np.ndarray:
        return np.array([self.x[0], self.y[0], self.z[0]])

    @property
    def upper(self) -> np.ndarray:
        return np.array([self.x[1], self.y[1], self.z[1]])


class AltitudeBand(BaseModel):
    """The safe altitude band z_min..z_max of the paper's J3."""

    model_config = _STRICT
    min: float
    max: float


class Obstacle(BaseModel):
    """A vertical cylinder: ``center`` is the centre of its base C_k, ``height`` its absolute top z_max,k."""

    model_config = _STRICT
    center: Vec3
    radius: PositiveFloat
    height: float


class Formation(BaseModel):
    """The formation as a rigid body: offsets ΔT_n of each UAV from the centroid, in metres."""

    model_config = _STRICT
    offsets: Annotated[list[Vec3], Field(min_length=2)]
    uav_radius: PositiveFloat = 0.5  # r_Q
    orientation: Literal["fixed", "heading"] = "fixed"


class Weights(BaseModel):
    """Weights β1, β2, β3 of the cost terms (paper eq. 8)."""

    model_config = _STRICT
    length: NonNegativeFloat = 1.0
    violation: NonNegativeFloat = 1.0e6
    altitude: NonNegativeFloat = 1.0


class PlannerSection(BaseModel):
    """Optional planner settings stored with the scenario; the command line overrides them."""

    model_config = _STRICT
    algorithm: str | None = None
    particles: Annotated[int, Field(ge=1)] | None = None
    waypoints: Annotated[int, Field(ge=1)] | None = None
    iterations: Annotated[int, Field(ge=1)] | None = None
    subdivisions: Annotated[int, Field(ge=1)] | None = None
    weights: Weights | None = None
    violation: Literal["paper", "exact"] | None = None
    constraint: Literal["penalty", "feasibility-first"] | None = None
    init: Literal["line", "uniform"] | None = None
    seed: Annotated[int, Field(ge=0)] | None = None
    params: dict[str, float | int | bool] | None = None


class Scenario(BaseModel):
    """A validated planning scenario. Coordinates are local metres in the file's ``axes`` convention."""

    model_config = _STRICT
    name: Annotated[str, Field(min_length=1)]
    origin: Origin | None = None
    axes: Literal["NEU", "ENU"] = "NEU"
    bounds: Bounds
    start: Vec3
    target: Vec3
    altitude: AltitudeBand
    obstacles: Annotated[list[Obstacle], Field(min_length=1)]
    formation: Formation
    planner: PlannerSection = PlannerSection()

    # Arrays used by the numerics, computed once (the model is frozen).
    @cached_property
    def centers(self) -> np.ndarray:
        """Obstacle base centres C_k, shape ``(K, 3)``."""
        return np.array([o.center for o in self.obstacles], dtype=float)

    @cached_property
    def radii(self) -> np.ndarray:
        """Obstacle radii r_k, shape ``(K,)``."""
        return np.array([o.radius for o in self.obstacles], dtype=float)

    @cached_property
    def tops(self) -> np.ndarray:
        """Obstacle top altitudes z_max,k, shape ``(K,)``."""
        return np.array([o.height for o in self.obstacles], dtype=float)

    @cached_property
    def offsets(self) -> np.ndarray:
        """Formation offsets ΔT_n, shape ``(N, 3)``."""
        return np.array(self.formation.offsets, dtype=float)

    @property
    def start_point(self) -> np.ndarray:
        return np.array(self.start, dtype=float)

    @property
    def target_point(self) -> np.ndarray:
        return np.array(self.target, dtype=float)


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _pydantic_problem(err: dict[str, Any]) -> tuple[str, str]:
    field = _format_loc(err["loc"]) or "(top level)"
    if err["type"] == "extra_forbidden":
        return field, "unknown key"
    if err["type"] == "missing":
        return field, "missing required key"
    got = err.get("input")
    shown = f" (got {got!r})" if not isinstance(got, (dict, list)) or len(repr(got)) < 60 else ""
    return field, f"{err['msg'][0].lower()}{err['msg'][1:]}{shown}"


def _geometry_problems(s: Scenario) -> list[tuple[str, str]]:
    """Cross-field rules that a single field cannot check."""
    problems: list[tuple[str, str]] = []
    for axis in ("x", "y", "z"):
        lo, hi = getattr(s.bounds, axis)
        if not lo < hi:
            problems.append((f"bounds.{axis}", f"min must be less than max (got [{lo}, {hi}])"))
    if s.bounds.z[0] < 0:
        problems.append(("bounds.z", f"must not go below the ground z = 0 (got min {s.bounds.z[0]})"))
    if problems:
        return problems
    lower, upper = s.bounds.lower, s.bounds.upper
    for key in ("start", "target"):
        p = np.array(getattr(s, key))
        if np.any(p < lower) or np.any(p > upper):
            problems.append((key, f"{list(p)} lies outside the bounds"))
        elif p[2] <= 0:
            problems.append((key, f"altitude {p[2]} is at or below the ground"))
    if not s.altitude.min < s.altitude.max:
        problems.append(("altitude", f"min must be less than max (got {s.altitude.min}, {s.altitude.max})"))
    for k, o in enumerate(s.obstacles):
        if o.height <= o.center[2]:
            problems.append((f"obstacles[{k}].height", f"top {o.height} must be above the base z {o.center[2]}"))
    offsets = [tuple(o) for o in s.formation.offsets]
    for n, off in enumerate(offsets):
        if off in offsets[:n]:
            problems.append((f"formation.offsets[{n}]", f"duplicates offset {offsets.index(off)} ({list(off)})"))
    return problems


def parse_scenario(data: Any, source: str | Path | None = None) -> Scenario:
    """Validate already-parsed scenario data; raise :class:`InputError` naming the first bad field."""
    if not isinstance(data, dict):
        raise InputError(source, None, "expected a mapping of scenario keys at the top level")
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        field, problem = _pydantic_problem(exc.errors()[0])
        raise InputError(source, field, problem) from None
    problems = _geometry_problems(scenario)
    if problems:
        raise InputError(source, *problems[0])
    return scenario


def read_mapping(path: Path) -> Any:
    """Parse a YAML, TOML or JSON file by its extension (YAML for anything else)."""
    if path.is_dir():
        raise InputError(path, None, "is a directory, expected a file")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, None, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, None, f"cannot be read ({exc.__class__.__name__}: {exc})") from None
    if not text.strip():
        raise InputError(path, None, "file is empty")
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            return json.loads(text)
        if suffix == ".toml":
            return tomllib.loads(text)
        return yaml.safe_load(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"line {exc.lineno}", f"invalid JSON: {exc.msg}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, None, f"invalid TOML: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError(path, where, f"invalid YAML: {problem}") from None


def embedded_scenario_path(name: str = "bridge") -> Path:
    """Path of a scenario shipped inside the package (``bridge`` is the paper's site)."""
    return Path(str(resources.files("thetaplan") / "data" / f"{name}.yaml"))


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario file; ``None`` loads the embedded bridge scenario."""
    path = Path(path) if path is not None else embedded_scenario_path()
    return parse_scenario(read_mapping(path), source=path.name if path.parent == Path() else path)
