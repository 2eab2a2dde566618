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
from dataclasses import replace
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
import shapely
import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError

from thetaplan.errors import InputError
from thetaplan.parsers import DuplicateKey, duplicate_key_error, json_load
from thetaplan.geodesy import LocalFrame
from thetaplan.mapfiles import WGS84, MapObstacle, footprint, map_obstacles, outside_bounds, polygon_problem
from thetaplan.terrain import UNKNOWN_HEIGHT, ground_span, scale_problem

AltitudeNodes = Literal["split", "waypoints"]  # J3 over the m + 1 nodes of the split path, or over the path's own
ViolationModel = Literal["union", "paper", "exact"]  # J2: paper + exact zones (default), eqs. (12)-(18) alone, or exact
Constraint = Literal["penalty", "feasibility-first"]
Initialisation = Literal["line", "uniform"]
Orientation = Literal["fixed", "heading"]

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
MAX_ALTITUDE_MSL = 1.0e5  # |origin.alt|, m: 100 km, far above any flight and below any overflow
MAX_NAME_BYTES = 200  # the scenario name in UTF-8: exported file names (name + suffix) stay under 255 bytes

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


def _name(value: str) -> str:
    size = len(value.encode("utf-8", "surrogatepass"))
    if size > MAX_NAME_BYTES:
        raise ValueError(f"is {size} bytes long in UTF-8, at most {MAX_NAME_BYTES} (file names are made from it)")
    return value


Name = Annotated[str, Field(min_length=1), AfterValidator(_name)]


class Origin(BaseModel):
    """Geodetic position of the local frame's origin (WGS84 degrees, metres above mean sea level)."""

    model_config = _STRICT
    lat: Annotated[float, Field(ge=-90, le=90)]
    lon: Annotated[float, Field(ge=-180, le=180)]
    alt: Annotated[float, Field(ge=-MAX_ALTITUDE_MSL, le=MAX_ALTITUDE_MSL)] = 0.0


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
    certificate accepts. ``height_unit``: what the heights are in, when the DEM's CRS does not say (a CRS in feet).
    """

    model_config = _STRICT
    dem: Annotated[str, Field(min_length=1)]
    frame: Literal["crs", "pixels"] = "crs"
    sampling: Literal["bilinear", "nearest"] = "bilinear"
    floor: Metres | None = None
    clearance: Annotated[float, Field(ge=0, le=MAX_METRES)] = 0.0
    height_unit: Literal["metre", "foot", "us-survey-foot"] | None = None  # of the DEM's heights (docs/sites.md)


class Obstacle(BaseModel):
    """A vertical cylinder: ``center`` is the centre of its base C_k, ``height`` its absolute top z_max,k."""

    model_config = _STRICT
    center: Vec3
    radius: PositiveFloat
    height: Metres
    name: str | None = None

    @property
    def base(self) -> float:
        """The base's altitude z_k (as a prism's ``base``)."""
        return self.center[2]

    @property
    def top(self) -> float:
        """The absolute top z_max,k (as a prism's ``top``)."""
        return self.height


Vec2 = Annotated[list[Metres], Field(min_length=2, max_length=2)]
LatLon = Annotated[list[float], Field(min_length=2, max_length=2)]
Ring = Annotated[list[Vec2], Field(min_length=3)]


class Prism(BaseModel):
    """A vertical polygon prism (a building): footprint ``polygon`` ``[[x, y], ...]`` in local metres (the ring
    closes itself; ``holes`` are inner rings), from altitude ``base`` up to the absolute ``top``."""

    model_config = _STRICT
    polygon: Ring
    holes: list[Ring] = []
    base: Metres = 0.0
    top: Metres
    name: str | None = None


class GeoCircle(BaseModel):
    """A cylinder given in WGS84 degrees: centre ``lat``, ``lon``, ``radius`` metres, from ``base`` to ``top``
    (local z, metres above the origin). Becomes an :class:`Obstacle` when the scenario is loaded."""

    model_config = _STRICT
    lat: Annotated[float, Field(ge=-90, le=90)]
    lon: Annotated[float, Field(ge=-180, le=180)]
    radius: PositiveFloat
    base: Metres = 0.0
    top: Metres
    name: str | None = None


class GeoPrism(BaseModel):
    """A :class:`Prism` whose footprint ``latlon`` is ``[[lat, lon], ...]`` (WGS84 degrees)."""

    model_config = _STRICT
    latlon: Annotated[list[LatLon], Field(min_length=3)]
    base: Metres = 0.0
    top: Metres
    name: str | None = None


class ObstacleImport(BaseModel):
    """Obstacles read from a map file (docs/sites.md): GeoJSON, KML or a QGroundControl ``.plan`` geofence.

    Each feature's top is ``base`` + its property ``height`` (metres), else ``base`` + ``storey_height`` × its
    property ``levels_property``, else the fixed ``top``; a feature with none of them is an error.
    """

    model_config = _STRICT
    file: Annotated[str, Field(min_length=1)]
    format: Literal["geojson", "kml", "qgc"] | None = None  # None: by the file's extension
    height: str | None = None  # the property holding the height above the base, metres
    levels_property: str | None = None  # the property holding the number of storeys
    storey_height: PositiveFloat = 3.0
    top: Metres | None = None
    base: Metres | Literal["ground"] = 0.0  # ground: each footprint stands on the DEM (heights above the ground)
    radius: PositiveFloat | None = None  # of point features (KML/GeoJSON Point), metres
    crs: str | None = None  # overrides the file's CRS (GeoJSON: its "crs" member, else WGS84 lon/lat)
    outside: Literal["error", "drop"] = "error"  # a feature wholly outside the bounds


_OBSTACLE_KINDS = {"center": "cylinder", "polygon": "prism", "lat": "circle", "latlon": "geoprism"}


def _obstacle_kind(value: Any) -> str | None:
    """The kind of an obstacle entry, by its distinguishing key (pydantic's discriminator)."""
    if isinstance(value, BaseModel):
        return _OBSTACLE_KINDS[next(k for k in _OBSTACLE_KINDS if k in type(value).model_fields)]
    if isinstance(value, dict):
        return next((kind for key, kind in _OBSTACLE_KINDS.items() if key in value), None)
    return None


ObstacleEntry = Annotated[
    Annotated[Obstacle, Tag("cylinder")] | Annotated[Prism, Tag("prism")] | Annotated[GeoCircle, Tag("circle")]
    | Annotated[GeoPrism, Tag("geoprism")],
    Discriminator(_obstacle_kind),
]


class Formation(BaseModel):
    """The formation as a rigid body: offsets ΔT_n of each UAV from the centroid, in metres."""

    model_config = _STRICT
    offsets: Annotated[list[Vec3], Field(min_length=1)]
    uav_radius: PositiveFloat = 0.5  # r_Q
    orientation: Orientation = "fixed"


class Weights(BaseModel):
    """Weights of the cost terms (eq. (9)). β2 = 1e6 makes the bridge optimum collision-free (see docs/model.md)."""

    model_config = _STRICT
    length: NonNegativeFloat = 1.0  # β1
    violation: NonNegativeFloat = 1.0e6  # β2
    altitude: NonNegativeFloat = 1.0  # β3


class PlannerSection(BaseModel):
    """Optional planner settings stored with the scenario; the command line overrides them."""

    model_config = _STRICT
    algorithm: str | None = None
    particles: Annotated[int, Field(ge=1, le=MAX_PARTICLES)] | None = None
    waypoints: Annotated[int, Field(ge=1, le=MAX_WAYPOINTS)] | None = None
    iterations: Annotated[int, Field(ge=1, le=MAX_ITERATIONS)] | None = None
    subdivisions: Annotated[int, Field(ge=1, le=MAX_SUBDIVISIONS)] | None = None
    weights: Weights | None = None
    violation: ViolationModel | None = None
    cost: Literal["paper", "spso"] | None = None
    altitude_nodes: AltitudeNodes | None = None
    constraint: Constraint | None = None
    init: Initialisation | None = None
    seed: Annotated[int, Field(ge=0)] | None = None
    restarts: Annotated[int, Field(ge=1, le=MAX_RESTARTS)] | None = None
    params: dict[str, ParamValue] | None = None


class Scenario(BaseModel):
    """A validated planning scenario. Coordinates are local metres in the file's ``axes`` convention."""

    model_config = _STRICT
    name: Name
    origin: Origin | None = None
    axes: Literal["NEU", "ENU"] = "NEU"
    bounds: Bounds
    start: Vec3
    target: Vec3
    altitude: AltitudeBand
    obstacles: list[ObstacleEntry] = []  # once loaded: cylinders (Obstacle) and prisms (Prism) in local metres
    obstacles_from: list[ObstacleImport] = []  # once loaded: empty, its obstacles appended to ``obstacles``
    formation: Formation
    terrain: TerrainSection | None = None
    planner: PlannerSection = PlannerSection()

    # Arrays used by the numerics, computed once (the model is frozen). ``centers``, ``radii`` and ``tops`` are
    # the cylinders' (K_c of them, ``cylinder_ids`` their places in ``obstacles``); prisms are apart.
    @cached_property
    def cylinder_ids(self) -> np.ndarray:
        """Indices into ``obstacles`` of the cylinders, ``(K_c,)``."""
        return np.array([k for k, o in enumerate(self.obstacles) if isinstance(o, Obstacle)], dtype=int)

    @cached_property
    def prism_ids(self) -> np.ndarray:
        """Indices into ``obstacles`` of the prisms, ``(K_p,)``."""
        return np.array([k for k, o in enumerate(self.obstacles) if isinstance(o, Prism)], dtype=int)

    @cached_property
    def centers(self) -> np.ndarray:
        """Cylinder base centres C_k, shape ``(K_c, 3)``."""
        return np.array([self.obstacles[k].center for k in self.cylinder_ids], dtype=float).reshape(-1, 3)

    @cached_property
    def radii(self) -> np.ndarray:
        """Cylinder radii r_k, shape ``(K_c,)``."""
        return np.array([self.obstacles[k].radius for k in self.cylinder_ids], dtype=float)

    @cached_property
    def tops(self) -> np.ndarray:
        """Cylinder top altitudes z_max,k, shape ``(K_c,)``."""
        return np.array([self.obstacles[k].height for k in self.cylinder_ids], dtype=float)

    @cached_property
    def prisms(self) -> list[Prism]:
        """The prisms, in the order of ``prism_ids``."""
        return [self.obstacles[k] for k in self.prism_ids]

    @cached_property
    def prism_polygons(self) -> list[shapely.Polygon]:
        """The prisms' footprints as shapely polygons (exterior counter-clockwise in local x, y)."""
        return [footprint(_rings(p)) for p in self.prisms]

    def footprints(self, inflate: float = 0.0, quad_segs: int = 16) -> list[shapely.Polygon]:
        """Every obstacle's footprint in local x, y, in the order of ``obstacles``, grown by ``inflate`` metres
        (shapely's buffer, round joins). A cylinder's disc is shapely's inscribed polygon of 4·``quad_segs`` sides,
        so it lies inside the true disc (by at most r·(1 − cos(π/(4·quad_segs))))."""
        out: list[shapely.Polygon] = []
        polygons = iter(self.prism_polygons)
        for o in self.obstacles:
            if isinstance(o, Obstacle):
                out.append(shapely.Point(o.center[:2]).buffer(o.radius + inflate, quad_segs=quad_segs))
            else:
                polygon = next(polygons)
                out.append(polygon.buffer(inflate, quad_segs=quad_segs) if inflate else polygon)
        return out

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
                        t.sampling, t.floor, height_unit=t.height_unit)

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


def _rings(prism: Prism) -> list[np.ndarray]:
    """A prism's rings ``(M, 2)``: the exterior, then the holes."""
    return [np.array(prism.polygon, dtype=float), *(np.array(h, dtype=float) for h in prism.holes)]


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if part in _OBSTACLE_KINDS.values():  # the discriminator's tag of an obstacle entry
            continue
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


_HINTS = {  # clearer wording for the commonest mistakes, by (field, pydantic error type)
    ("formation.offsets", "too_short"): "a formation needs at least 1 UAV (offset [0, 0, 0] flies one alone)",
    ("obstacles", "too_short"): "the obstacle list is empty: at least one obstacle is required",
}
_OBSTACLE_FORMS = ("expected a cylinder {center, radius, height}, a circle {lat, lon, radius, top}, a prism "
                   "{polygon: [[x, y], ...], top} or {latlon: [[lat, lon], ...], top}")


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
    if kind in ("union_tag_not_found", "union_tag_invalid"):
        return field, _OBSTACLE_FORMS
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
    """Indices into ``obstacles`` of the obstacles (cylinders and prisms) that contain ``p`` once widened by
    ``margin`` horizontally and vertically."""
    horizontal = np.hypot(p[0] - s.centers[:, 0], p[1] - s.centers[:, 1])
    inside = (horizontal < s.radii + margin) & (p[2] >= s.centers[:, 2] - margin) & (p[2] <= s.tops + margin)
    return np.sort(np.concatenate([s.cylinder_ids[inside], s.prism_ids[_inside_prisms(s, p, margin)]]))


def _inside_prisms(s: Scenario, p: np.ndarray, margin: float) -> np.ndarray:
    """Mask ``(K_p,)`` of the prisms within ``margin`` of ``p`` (horizontally from the footprint, vertically)."""
    if not s.prisms:
        return np.zeros(0, dtype=bool)
    base = np.array([o.base for o in s.prisms])
    top = np.array([o.top for o in s.prisms])
    near = shapely.distance(shapely.Point(p[:2]), s.prism_polygons) < margin if margin > 0 else shapely.intersects(
        shapely.Point(p[:2]), s.prism_polygons)
    return near & (p[2] >= base - margin) & (p[2] <= top + margin)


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
            problems.append((key, f"{p.tolist()} lies inside obstacles[{hit[0]}]{_named(s, hit[0])} (the obstacle "
                             "itself)"))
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


def _named(s: Scenario, k: int) -> str:
    name = s.obstacles[k].name
    return f" ({name})" if name else ""


def _obstacle_problems(s: Scenario) -> list[tuple[str, str]]:
    """At least one obstacle; each stands upright and is no larger than the site ("huge": radius above the bounds'
    diagonal); a prism's footprint is a valid polygon. (Obstacles in map coordinates must also touch the bounds:
    :func:`_resolved`.)"""
    if not s.obstacles:
        return [("obstacles", "the obstacle list is empty: at least one obstacle is required (in obstacles or "
                 "obstacles_from)")]
    problems: list[tuple[str, str]] = []
    diagonal = float(np.hypot(*(s.bounds.upper - s.bounds.lower)[:2]))
    for k, o in enumerate(s.obstacles):
        if isinstance(o, Prism):
            bad = polygon_problem(_rings(o))
            if bad or o.top <= o.base:
                problems.append((f"obstacles[{k}]{'.polygon' if bad else '.top'}",
                                 bad or f"top {o.top} must be above the base {o.base}"))
                continue
        elif o.height <= o.center[2]:
            problems.append((f"obstacles[{k}].height", f"top {o.height} must be above the base z {o.center[2]}"))
            continue
        elif o.radius > diagonal:
            problems.append((f"obstacles[{k}].radius", f"radius {o.radius} m is huge: larger than the whole site "
                             f"(the bounds' horizontal diagonal is {diagonal:.1f} m)"))
    return problems


def centroid_box(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner ``(3,)`` of the region where the centroid keeps every UAV inside the bounds."""
    offsets = scenario.offsets
    if scenario.formation.orientation == "heading":
        horizontal = float(np.max(np.linalg.norm(offsets[:, :2], axis=1)))
        low_off = np.array([-horizontal, -horizontal, offsets[:, 2].min()])
        high_off = np.array([horizontal, horizontal, offsets[:, 2].max()])
    else:
        low_off, high_off = offsets.min(axis=0), offsets.max(axis=0)
    lower = scenario.bounds.lower - low_off
    upper = scenario.bounds.upper - high_off
    for axis, name in enumerate("xyz"):
        if not lower[axis] < upper[axis]:
            raise InputError(
                None, "formation.offsets", f"the formation ({high_off[axis] - low_off[axis]:g} m along {name}) "
                f"does not fit inside bounds.{name}",
            )
    return lower, upper


def _resolved(s: Scenario, source: str | Path | None, folder: Path) -> Scenario:
    """``s`` with every obstacle in local metres: lat/lon circles and rings projected, ``obstacles_from`` read
    (paths relative to ``folder``, the scenario file's) and appended in order."""
    if not s.obstacles_from and all(isinstance(o, (Obstacle, Prism)) for o in s.obstacles):
        return s
    frame = LocalFrame.of(s, source) if s.origin is not None else None  # a DEM's grid metres, else aeqd
    out: list[Obstacle | Prism] = []
    for k, o in enumerate(s.obstacles):
        if isinstance(o, (Obstacle, Prism)):
            out.append(o)
            continue
        if frame is None:
            raise InputError(source, f"obstacles[{k}]", "an obstacle in lat/lon needs the scenario's origin "
                             "{lat, lon, alt}")
        if isinstance(o, GeoCircle):
            x, y = frame.project(np.array([o.lon, o.lat]), WGS84)
            ob = MapObstacle(o.name or "", o.base, o.top, center=(x, y), radius=o.radius)
        else:
            ob = MapObstacle(o.name or "", o.base, o.top, rings=[frame.project(np.array(o.latlon)[:, ::-1], WGS84)])
        if outside_bounds(ob, (s.bounds.lower, s.bounds.upper)):
            raise InputError(source, f"obstacles[{k}]", "lies wholly outside the bounds (wrong origin, or lat and "
                             "lon swapped?)")
        out.append(_built(source, f"obstacles[{k}]", ob))
    for i, spec in enumerate(s.obstacles_from):
        path = folder / spec.file
        default_top = s.bounds.z[1]
        for ob in map_obstacles(_read_text(path), path, spec, frame, (s.bounds.lower, s.bounds.upper), default_top):
            if ob.on_ground:
                ob = _on_ground(s, ob, path)
            out.append(_built(path, ob.label, replace(ob, label=f"{path.name} {ob.label}")))
    return s.model_copy(update={"obstacles": out, "obstacles_from": []})


def _on_ground(s: Scenario, ob: MapObstacle, path: Path) -> MapObstacle:
    """``ob`` (base 0, top its height) stood on the ground: from the lowest ground under its footprint's bounding
    box to its height above the highest (conservative on a slope; flat ground: unchanged)."""
    grid = s.terrain_grid
    if grid is None:
        return ob
    if ob.center is not None:
        lower, upper = np.subtract(ob.center, ob.radius), np.add(ob.center, ob.radius)
    else:
        lower, upper = ob.rings[0].min(axis=0), ob.rings[0].max(axis=0)
    low, high = ground_span(grid, lower, upper)
    if high >= UNKNOWN_HEIGHT:
        raise InputError(path, ob.label, "stands on unknown ground (the DEM's nodata, or beyond the DEM)")
    return replace(ob, base=low, top=high + ob.top)


def _built(source: str | Path | None, field: str, ob: MapObstacle) -> Obstacle | Prism:
    """The scenario model of a projected obstacle; :class:`InputError` if it breaks the limits of a field."""
    name = ob.label or None
    try:
        if ob.center is not None:
            return Obstacle(center=[float(ob.center[0]), float(ob.center[1]), ob.base], radius=float(ob.radius),
                            height=ob.top, name=name)
        shell, *holes = [np.asarray(r, dtype=float).tolist() for r in ob.rings]
        return Prism(polygon=shell, holes=holes, base=ob.base, top=ob.top, name=name)
    except ValidationError as exc:
        where, problem = validation_problem(exc)
        raise InputError(source, f"{field} ({where})", problem) from None


def _formation_problems(s: Scenario) -> list[tuple[str, str]]:
    """UAVs at least 2·r_Q apart (a rigid formation keeps these distances), and the formation fits the bounds."""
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
    scale = scale_problem(grid, s.bounds.lower, s.bounds.upper, Path(s.terrain.dem))
    if scale:
        return [("terrain.dem", scale)]
    if s.terrain.frame == "crs" and s.origin is not None and s.origin.alt != 0:
        return [("origin.alt", f"must be 0 with a DEM: z is measured from the DEM's datum (got {s.origin.alt})")]
    return []


def _geometry_problems(s: Scenario) -> list[tuple[str, str]]:
    """Cross-field rules that a single field cannot check, in the order they are reported (docs/errors.md)."""
    problems = _bounds_problems(s) or _terrain_problems(s)
    if problems:
        return problems
    return [*_obstacle_problems(s), *_point_problems(s), *_band_problems(s), *_formation_problems(s)]


def _resolve_dem(data: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``terrain.dem`` made absolute, relative to ``folder`` (the scenario file's; a plan file then stores it so)."""
    terrain = data.get("terrain")
    if not (isinstance(terrain, dict) and isinstance(terrain.get("dem"), str) and terrain["dem"]):
        return data
    return {**data, "terrain": {**terrain, "dem": str((folder / terrain["dem"]).resolve())}}


def parse_scenario(data: Any, source: str | Path | None = None, folder: str | Path | None = None) -> Scenario:
    """Validate already-parsed scenario data; raise :class:`InputError` naming the first bad field.

    Map files named in ``obstacles_from`` and the DEM are read relative to ``folder`` (default: ``source``'s folder).
    """
    folder = Path(folder) if folder is not None else (Path(source).parent if source is not None else Path())
    if not isinstance(data, dict):
        raise InputError(source, "(top level)", "expected a mapping of scenario keys at the top level")
    data = _resolve_dem(data, folder)
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        field, problem = validation_problem(exc)
        raise InputError(source, field, problem) from None
    problems = _bounds_problems(scenario) or _terrain_problems(scenario)  # map files may stand on the DEM
    if problems:
        raise InputError(source, *problems[0])
    scenario = _resolved(scenario, source, folder)
    problems = _geometry_problems(scenario)
    if problems:
        raise InputError(source, *problems[0])
    return scenario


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
            why = " (repeated or self-referring aliases?)" if _kind(path) == "YAML" else ""
            raise InputError(path, None, f"holds more than {MAX_VALUES:,} values{why}")
        if isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)


_YAML_MERGE = "tag:yaml.org,2002:merge"


class _YamlLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """yaml's safe loader (libyaml's when present) refusing a key given twice in one mapping (PyYAML keeps the last).
    ``<<`` merge keys may still be overridden, as YAML intends."""

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            lines: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _YAML_MERGE:
                    continue
                key, line = self.construct_object(key_node, deep=True), key_node.start_mark.line + 1
                try:
                    if key in lines:
                        raise DuplicateKey(key, lines[key], line)
                    lines[key] = line
                except TypeError:  # an unhashable key: the constructor reports it
                    continue
        return super().construct_mapping(node, deep=deep)


def _yaml_load(text: str, path: Path) -> Any:
    """YAML, bounded like JSON: the events are counted (libyaml, fast) before anything is built, so a file holding
    millions of values is refused in seconds instead of being composed into gigabytes."""
    for count, _ in enumerate(yaml.parse(text, Loader=_YamlLoader), start=1):
        if count > 2 * MAX_VALUES:  # a scalar is one event, a collection two
            raise InputError(path, None, f"holds more than {MAX_VALUES:,} values")
    return yaml.load(text, Loader=_YamlLoader)  # noqa: S506 (a SafeLoader subclass)


def _kind(path: Path) -> str:
    return {".json": "JSON", ".toml": "TOML"}.get(path.suffix.lower(), "YAML")


def _parse_text(text: str, path: Path) -> Any:
    kind = _kind(path)
    try:
        if kind == "JSON":
            return json_load(text)
        if kind == "TOML":
            return tomllib.loads(text)
        return _yaml_load(text, path)
    except DuplicateKey as exc:
        raise duplicate_key_error(exc, path) from None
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
    return parse_scenario(read_mapping(path), source=path.name if path.parent == Path() else path, folder=path.parent)
