"""Scenario files: the site geometry (bounds, obstacles, altitude band), the formation and planner settings.

A scenario is read from YAML, TOML or JSON with the keys of ``bridge.yaml``. Every field is validated with
pydantic; cross-field rules (bounds ordered, start inside the bounds, ...) are checked afterwards so that every
message carries the path of the field it is about.
"""

from __future__ import annotations

import json
import math
import re
import stat
import tomllib
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError

from thetaplan.errors import InputError

if TYPE_CHECKING:
    from thetaplan.terrain import TerrainGrid

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

# Input limits (docs/errors.md): larger files, values or settings are refused as absurd, not run into overflow.
MAX_METRES = 1.0e7  # |coordinate|, radius, height: 10,000 km of local metres
MAX_WEIGHT = 1.0e12
MAX_FILE_BYTES = 64 * 2**20
MAX_VALUES = 2_000_000  # values (numbers, strings, lists, mappings) in one parsed file; stops YAML alias bombs
MAX_PARTICLES = 100_000
MAX_WAYPOINTS = 1_000
MAX_ITERATIONS = 10_000_000
MAX_RESTARTS = 1000
MAX_SUBDIVISIONS = 1_000

Metres = Annotated[float, Field(ge=-MAX_METRES, le=MAX_METRES)]
Vec3 = Annotated[list[Metres], Field(min_length=3, max_length=3)]
Interval = Annotated[list[Metres], Field(min_length=2, max_length=2)]
PositiveFloat = Annotated[float, Field(gt=0, le=MAX_METRES)]
NonNegativeFloat = Annotated[float, Field(ge=0, le=MAX_WEIGHT)]


def _param_value(value: Any) -> Any:
    if isinstance(value, bool) or (isinstance(value, (int, float)) and math.isfinite(value)):
        return value
    raise ValueError(f"expected a finite number or true/false (got {value!r:.60})")


ParamValue = Annotated[Any, AfterValidator(_param_value)]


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
    """The safe altitude band z_min..z_max of the paper's J3.

    ``reference``: ``datum`` (z itself) or ``ground`` (z above the terrain under the UAV; then the z of ``start`` and
    ``target`` is above the ground too). ``applies_to``: ``each`` UAV's path (the paper's words) or the ``centroid``'s
    alone (the paper's code and its published numbers; docs/model.md).
    """

    model_config = _STRICT
    min: Metres
    max: Metres
    reference: Literal["datum", "ground"] = "datum"
    applies_to: Literal["each", "centroid"] = "each"


class TerrainSection(BaseModel):
    """A DEM under the site (docs/sites.md): ``dem`` a GeoTIFF, its path relative to the scenario file.

    ``frame``: ``crs`` (local metres are the DEM's projected CRS, from ``origin``) or ``pixels`` (x = column,
    y = row, 1-based: the SPSO code's units). ``sampling``: the ground surface between samples. ``floor``: heights
    below it are raised to it (SPSO sets negative cells to 0). ``clearance``: the least height above ground that the
    certificate accepts.
    """

    model_config = _STRICT
    dem: Annotated[str, Field(min_length=1)]
    frame: Literal["crs", "pixels"] = "crs"
    sampling: Literal["bilinear", "nearest"] = "bilinear"
    floor: Metres | None = None
    clearance: Annotated[float, Field(ge=0, le=MAX_METRES)] = 0.0


class Obstacle(BaseModel):
    """A vertical cylinder: ``center`` is the centre of its base C_k, ``height`` its absolute top z_max,k."""

    model_config = _STRICT
    center: Vec3
    radius: PositiveFloat
    height: Metres


class Formation(BaseModel):
    """The formation as a rigid body: offsets ΔT_n of each UAV from the centroid, in metres."""

    model_config = _STRICT
    offsets: Annotated[list[Vec3], Field(min_length=1)]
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
    particles: Annotated[int, Field(ge=1, le=MAX_PARTICLES)] | None = None
    waypoints: Annotated[int, Field(ge=1, le=MAX_WAYPOINTS)] | None = None
    iterations: Annotated[int, Field(ge=1, le=MAX_ITERATIONS)] | None = None
    subdivisions: Annotated[int, Field(ge=1, le=MAX_SUBDIVISIONS)] | None = None
    weights: Weights | None = None
    violation: Literal["paper", "exact"] | None = None
    cost: Literal["paper", "spso"] | None = None
    constraint: Literal["penalty", "feasibility-first"] | None = None
    init: Literal["line", "uniform"] | None = None
    seed: Annotated[int, Field(ge=0)] | None = None
    restarts: Annotated[int, Field(ge=1, le=MAX_RESTARTS)] | None = None
    params: dict[str, ParamValue] | None = None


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
    terrain: TerrainSection | None = None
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

    @cached_property
    def terrain_grid(self) -> "TerrainGrid | None":
        """The DEM read once (:mod:`thetaplan.terrain`); None on the paper's flat ground."""
        if self.terrain is None:
            return None
        from thetaplan.terrain import read_dem

        t, origin = self.terrain, self.origin
        return read_dem(Path(t.dem), t.frame, None if origin is None else (origin.lat, origin.lon), self.axes,
                        t.sampling, t.floor)

    def ground_height(self, xy: np.ndarray) -> np.ndarray:
        """Height of the ground under local points ``xy`` ``(..., 2)`` → ``(...)``: 0 on flat ground, else the
        DEM's surface (``terrain.sampling``). The one place terrain is queried; unknown ground (nodata, off the
        raster) is :data:`thetaplan.terrain.UNKNOWN_HEIGHT`."""
        xy = np.asarray(xy, dtype=float)
        grid = self.terrain_grid
        return np.zeros(xy.shape[:-1]) if grid is None else grid.ground(xy)

    def _point(self, p: list[float]) -> np.ndarray:
        point = np.array(p, dtype=float)
        if self.altitude.reference == "ground":
            point[2] += self.ground_height(point[:2])
        return point

    @property
    def start_point(self) -> np.ndarray:
        """The start (z above the datum; ``start``'s z is above the ground with ``altitude.reference: ground``)."""
        return self._point(self.start)

    @property
    def target_point(self) -> np.ndarray:
        """The target, as :attr:`start_point`."""
        return self._point(self.target)


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


_HINTS = {  # clearer wording for the commonest mistakes, by (field, pydantic error type)
    ("formation.offsets", "too_short"): "a formation needs at least 1 UAV (offset [0, 0, 0] flies one alone)",
    ("obstacles", "too_short"): "the obstacle list is empty: at least one obstacle is required",
}


def _shown(value: Any) -> str:
    """`` (got value)`` for scalars, shortened; nothing for containers (they can be huge or nested deeply)."""
    if isinstance(value, (dict, list, tuple, set)):
        return ""
    text = repr(value)
    return f" (got {text[:60]}{'...' if len(text) > 60 else ''})"


def validation_problem(exc: ValidationError) -> tuple[str, str]:
    """The field and the problem of a pydantic error, worded for a user (the first error only)."""
    return _pydantic_problem(exc.errors()[0])


def _pydantic_problem(err: dict[str, Any]) -> tuple[str, str]:
    field = _format_loc(err["loc"]) or "(top level)"
    kind = err["type"]
    if kind == "extra_forbidden":
        return field, "unknown key"
    if kind == "missing":
        return field, "missing required key"
    if kind == "value_error":
        return field, str(err["ctx"]["error"])
    hint = _HINTS.get((field, kind))
    if hint is None and kind in ("too_short", "too_long"):
        ctx = err["ctx"]
        most = f"at least {ctx['min_length']}" if kind == "too_short" else f"at most {ctx['max_length']}"
        hint = f"needs {most} items (got {ctx.get('actual_length', 'more')})"
    message = hint or f"{err['msg'][0].lower()}{err['msg'][1:]}"
    return field, message + _shown(err.get("input")) + _quoted_number_hint(kind, err.get("input"))


def _quoted_number_hint(kind: str, value: Any) -> str:
    """YAML 1.1 reads ``1e5`` (no dot) as text: say so when a number was expected and text that is one was found."""
    if kind not in ("float_type", "int_type") or not isinstance(value, str):
        return ""
    try:
        float(value)
    except ValueError:
        return ""
    return ": write it without quotes, and in YAML with a dot before the exponent (1.0e5, not 1e5)"


def _bounds_problems(s: Scenario) -> list[tuple[str, str]]:
    problems = [
        (f"bounds.{axis}", f"min must be less than max (got [{lo}, {hi}]): the space is reversed or has zero size")
        for axis in ("x", "y", "z")
        for lo, hi in [getattr(s.bounds, axis)]
        if not lo < hi
    ]
    if s.bounds.z[0] < 0:
        problems.append(("bounds.z", f"must not go below the ground z = 0 (got min {s.bounds.z[0]})"))
    return problems


def inside_cylinders(s: Scenario, p: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Indices of the obstacles whose cylinder, widened by ``margin`` horizontally and vertically, contains ``p``."""
    horizontal = np.hypot(p[0] - s.centers[:, 0], p[1] - s.centers[:, 1])
    inside = (horizontal < s.radii + margin) & (p[2] >= s.centers[:, 2] - margin) & (p[2] <= s.tops + margin)
    return np.flatnonzero(inside)


def _point_problems(s: Scenario) -> list[tuple[str, str]]:
    problems: list[tuple[str, str]] = []
    lower, upper = s.bounds.lower, s.bounds.upper
    for key in ("start", "target"):
        p = getattr(s, f"{key}_point")
        hit = inside_cylinders(s, p)
        ground = float(s.ground_height(p[:2]))
        if np.any(p < lower) or np.any(p > upper):
            problems.append((key, f"{p.tolist()} lies outside the bounds"))
        elif p[2] <= ground:
            problems.append((key, f"altitude {p[2]:g} is at or below the ground ({ground:g})"))
        elif len(hit):
            problems.append((key, f"{p.tolist()} lies inside obstacles[{hit[0]}] (the cylinder itself)"))
    return problems


def _band_problems(s: Scenario) -> list[tuple[str, str]]:
    a, (z_lo, z_hi) = s.altitude, s.bounds.z
    if not a.min < a.max:
        return [("altitude", f"min must be less than max (got {a.min}, {a.max}): the band is inverted or empty")]
    if a.reference == "ground":
        return [] if a.min >= 0 else [("altitude.min", f"a band above the ground starts at 0 or higher (got {a.min})")]
    if a.min < z_lo or a.max > z_hi:
        return [("altitude", f"the band [{a.min}, {a.max}] must lie within bounds.z [{z_lo}, {z_hi}]")]
    return []


def _obstacle_problems(s: Scenario) -> list[tuple[str, str]]:
    """Each cylinder stands upright and is no larger than the site ("huge": radius above the bounds' diagonal)."""
    problems: list[tuple[str, str]] = []
    diagonal = float(np.hypot(*(s.bounds.upper - s.bounds.lower)[:2]))
    for k, o in enumerate(s.obstacles):
        if o.height <= o.center[2]:
            problems.append((f"obstacles[{k}].height", f"top {o.height} must be above the base z {o.center[2]}"))
        elif o.radius > diagonal:
            problems.append((f"obstacles[{k}].radius", f"radius {o.radius} m is huge: larger than the whole site "
                             f"(the bounds' horizontal diagonal is {diagonal:.1f} m)"))
    return problems


def _formation_problems(s: Scenario) -> list[tuple[str, str]]:
    """UAVs at least 2·r_Q apart (a rigid formation keeps these distances), and the formation fits the bounds."""
    from thetaplan.problem import centroid_box  # local: the problem module imports this one

    offsets, gap = s.offsets, 2 * s.formation.uav_radius
    distance = np.linalg.norm(offsets[:, None, :] - offsets[None, :, :], axis=2)
    close = np.argwhere(np.tril(distance < gap, k=-1))  # pairs (n, m) with m < n, in order
    if len(close):
        n, m = close[0]
        what = "duplicates" if distance[n, m] == 0 else f"is {distance[n, m]:.3g} m from"
        return [(f"formation.offsets[{n}]", f"{what} offset {m} ({offsets[m].tolist()}), closer than "
                 f"2·uav_radius = {gap:g} m: the UAVs would collide")]
    try:
        centroid_box(s)
    except InputError as exc:
        return [(exc.field or "formation.offsets", exc.problem)]
    return []


def _planner_problems(s: Scenario) -> list[tuple[str, str]]:
    """The ``planner`` section names a registered algorithm and only parameters it has."""
    from thetaplan.optimizers import get_algorithm
    from thetaplan.planner import PlannerSettings  # local: the planner imports this module

    try:
        get_algorithm(s.planner.algorithm or PlannerSettings.algorithm).make_params(s.planner.params)
    except InputError as exc:
        return [(f"planner.{exc.field}" if exc.field == "algorithm" else exc.field or "planner", exc.problem)]
    return []


def _terrain_problems(s: Scenario) -> list[tuple[str, str]]:
    """The DEM reads, covers the bounds, and its heights share the datum of z (``origin.alt`` 0)."""
    if s.terrain is None:
        return []
    try:
        grid = s.terrain_grid
    except InputError as exc:
        return [(exc.field or "terrain.dem", exc.problem)]
    rows, cols = grid.heights.shape
    corners = np.array([[x, y] for x in s.bounds.x for y in s.bounds.y])
    u, v = grid.index(corners)
    if np.any((u < -0.5) | (u > cols - 0.5) | (v < -0.5) | (v > rows - 0.5)):
        return [("bounds", f"the bounds reach beyond the DEM {Path(s.terrain.dem).name} ({cols} × {rows} cells): "
                 "the ground there is unknown")]
    if s.terrain.frame == "crs" and s.origin is not None and s.origin.alt != 0:
        return [("origin.alt", f"must be 0 with a DEM: z is measured from the DEM's datum (got {s.origin.alt})")]
    return []


def _geometry_problems(s: Scenario) -> list[tuple[str, str]]:
    """Cross-field rules that a single field cannot check, in the order they are reported (docs/errors.md)."""
    problems = _bounds_problems(s) or _terrain_problems(s)
    if problems:
        return problems
    return [*_obstacle_problems(s), *_point_problems(s), *_band_problems(s), *_formation_problems(s),
            *_planner_problems(s)]


def _resolve_dem(data: dict[str, Any], source: str | Path | None) -> dict[str, Any]:
    """``terrain.dem`` made absolute, relative to the scenario file's folder (a plan file then stores it so)."""
    terrain = data.get("terrain")
    if not (isinstance(terrain, dict) and isinstance(terrain.get("dem"), str) and terrain["dem"]):
        return data
    folder = Path(source).parent if source is not None else Path()
    return {**data, "terrain": {**terrain, "dem": str((folder / terrain["dem"]).resolve())}}


def parse_scenario(data: Any, source: str | Path | None = None) -> Scenario:
    """Validate already-parsed scenario data; raise :class:`InputError` naming the first bad field."""
    if not isinstance(data, dict):
        raise InputError(source, "(top level)", "expected a mapping of scenario keys at the top level")
    data = _resolve_dem(data, source)
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        field, problem = validation_problem(exc)
        raise InputError(source, field, problem) from None
    problems = _geometry_problems(scenario)
    if problems:
        raise InputError(source, *problems[0])
    return scenario


def parse_planner_options(values: dict[str, Any], prefix: str = "--") -> PlannerSection:
    """Validate planner settings given outside a file (``--particles`` or a keyword) by the file's rules.

    ``None`` values are ignored; a bad value raises :class:`InputError` with field ``prefix + name``.
    """
    from thetaplan.optimizers import get_algorithm

    try:
        section = PlannerSection.model_validate({k: v for k, v in values.items() if v is not None})
    except ValidationError as exc:
        field, problem = validation_problem(exc)
        raise InputError(None, prefix + field, problem) from None
    if section.algorithm is not None:
        try:
            get_algorithm(section.algorithm)
        except InputError as exc:
            raise InputError(None, prefix + "algorithm", exc.problem) from None
    return section


def _read_text(path: Path) -> str:
    """The file's text; :class:`InputError` for a missing, special, huge, unreadable, non-UTF-8 or empty file."""
    try:
        info = path.stat()
    except FileNotFoundError:
        raise InputError(path, None, "file not found") from None
    except OSError as exc:
        raise InputError(path, None, f"cannot be read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise InputError(path, None, "is a directory, expected a file")
    if not stat.S_ISREG(info.st_mode):
        raise InputError(path, None, "is not a regular file (a FIFO, device or socket), expected a file")
    if info.st_size > MAX_FILE_BYTES:
        raise InputError(path, None, f"file is too large ({info.st_size:,} bytes, at most {MAX_FILE_BYTES:,})")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, None, f"cannot be read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(path, f"byte {exc.start}", "file is not valid UTF-8 text") from None
    if not text.strip():
        raise InputError(path, None, "file is empty")
    return text


def _check_size(data: Any, path: Path) -> None:
    """Refuse parsed data with more than :data:`MAX_VALUES` values (YAML aliases can make a tiny file huge)."""
    stack, count = [data], 0
    while stack:
        item = stack.pop()
        count += 1
        if count > MAX_VALUES:
            raise InputError(path, None, f"holds more than {MAX_VALUES:,} values (repeated or self-referring aliases?)")
        if isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)


def _parse_text(text: str, path: Path) -> Any:
    suffix = path.suffix.lower()
    kind = {".json": "JSON", ".toml": "TOML"}.get(suffix, "YAML")
    try:
        if kind == "JSON":
            return json.loads(text)
        if kind == "TOML":
            return tomllib.loads(text)
        return yaml.safe_load(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"line {exc.lineno}", f"invalid JSON: {exc.msg}") from None
    except tomllib.TOMLDecodeError as exc:
        where = re.search(r"\(at line (\d+), column \d+\)", str(exc))
        problem = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", str(exc))
        raise InputError(path, f"line {where.group(1)}" if where else None, f"invalid TOML: {problem}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError(path, where, f"invalid YAML: {problem}") from None
    except RecursionError:
        raise InputError(path, None, f"invalid {kind}: nested too deeply") from None
    except (ValueError, TypeError, OverflowError) as exc:  # e.g. a YAML date such as 2024-13-45
        raise InputError(path, None, f"invalid {kind}: {exc}") from None


def read_mapping(path: Path) -> Any:
    """Parse a YAML, TOML or JSON file by its extension (YAML for anything else)."""
    data = _parse_text(_read_text(path), path)
    _check_size(data, path)
    return data


def embedded_scenario_path(name: str = "bridge") -> Path:
    """Path of a scenario shipped inside the package (``bridge`` is the paper's site)."""
    return Path(str(resources.files("thetaplan") / "data" / f"{name}.yaml"))


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario file; ``None`` loads the embedded bridge scenario."""
    path = Path(path) if path is not None else embedded_scenario_path()
    return parse_scenario(read_mapping(path), source=path.name if path.parent == Path() else path)
