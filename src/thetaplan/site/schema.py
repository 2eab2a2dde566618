"""The scenario schema: the site geometry (bounds, obstacles, altitude band), the formation and planner settings.

A scenario is read from YAML, TOML or JSON with the keys of ``bridge.yaml`` (:mod:`thetaplan.site.load`). Every
field is validated with pydantic here; cross-field rules (bounds ordered, start inside the bounds, ...) are checked
afterwards (:mod:`thetaplan.site.checks`) so that every message carries the path of the field it is about.
"""

from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
import shapely
from pydantic import AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Tag

from thetaplan.site.mapfiles import footprint

AltitudeNodes = Literal["split", "waypoints"]  # J3 over the m + 1 nodes of the split path, or over the path's own
ViolationModel = Literal["union", "paper", "exact"]  # J2: paper + exact zones (default), eqs. (12)-(18) alone, or exact
Constraint = Literal["penalty", "feasibility-first"]
Initialisation = Literal["line", "uniform"]
Orientation = Literal["fixed", "heading"]

if TYPE_CHECKING:
    from thetaplan.site.terrain import TerrainGrid

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

# Input limits (docs/errors.md): larger files, values or settings are refused as absurd, not run into overflow.
MAX_METRES = 1.0e7  # |coordinate|, radius, height: 10,000 km of local metres
MAX_WEIGHT = 1.0e12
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
        """The DEM read once (:mod:`thetaplan.site.terrain`); None on the paper's flat ground."""
        if self.terrain is None:
            return None
        from thetaplan.site.terrain import read_dem

        t, origin = self.terrain, self.origin
        return read_dem(Path(t.dem), t.frame, None if origin is None else (origin.lat, origin.lon), self.axes,
                        t.sampling, t.floor, height_unit=t.height_unit)

    def ground_height(self, xy: np.ndarray) -> np.ndarray:
        """Height of the ground under local points ``xy`` ``(..., 2)`` → ``(...)``: 0 on flat ground, else the
        DEM's surface (``terrain.sampling``). The one place terrain is queried; unknown ground (nodata, off the
        raster) is :data:`thetaplan.site.terrain.UNKNOWN_HEIGHT`."""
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
