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
from pydantic import AfterValidator, BaseModel, Field

from thetaplan.site.fields import (
    MAX_ALTITUDE_MSL, MAX_ITERATIONS, MAX_METRES, MAX_NAME_BYTES, MAX_PARTICLES, MAX_RESTARTS, MAX_SUBDIVISIONS,
    MAX_WAYPOINTS, STRICT, Interval, Latitude, Longitude, Metres, NonNegativeFloat, PositiveFloat, Vec3,
)
from thetaplan.site.kinds import Cylinder, ObstacleBatch, Prism, kind_of, obstacle_entry, on_register, rings
from thetaplan.site.mapfiles import footprint

AltitudeNodes = Literal["split", "waypoints"]  # J3 over the m + 1 nodes of the split path, or over the path's own
ViolationModel = Literal["union", "paper", "exact"]  # J2: paper + exact zones (default), eqs. (12)-(18) alone, or exact
Constraint = Literal["penalty", "feasibility-first"]
Initialisation = Literal["line", "uniform"]
Orientation = Literal["fixed", "heading"]

if TYPE_CHECKING:
    from thetaplan.site.terrain import TerrainGrid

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

    model_config = STRICT
    lat: Latitude
    lon: Longitude
    alt: Annotated[float, Field(ge=-MAX_ALTITUDE_MSL, le=MAX_ALTITUDE_MSL)] = 0.0


class Bounds(BaseModel):
    """The operation space: ``[min, max]`` along each local axis, metres."""

    model_config = STRICT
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

    model_config = STRICT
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

    model_config = STRICT
    dem: Annotated[str, Field(min_length=1)]
    frame: Literal["crs", "pixels"] = "crs"
    sampling: Literal["bilinear", "nearest"] = "bilinear"
    floor: Metres | None = None
    clearance: Annotated[float, Field(ge=0, le=MAX_METRES)] = 0.0
    height_unit: Literal["metre", "foot", "us-survey-foot"] | None = None  # of the DEM's heights (docs/sites.md)


class ObstacleImport(BaseModel):
    """Obstacles read from a map file (docs/sites.md): GeoJSON, KML or a QGroundControl ``.plan`` geofence.

    Each feature's top is ``base`` + its property ``height`` (metres), else ``base`` + ``storey_height`` × its
    property ``levels_property``, else the fixed ``top``; a feature with none of them is an error.
    """

    model_config = STRICT
    file: Annotated[str, Field(min_length=1)]
    format: Literal["geojson", "kml", "qgc"] | None = None  # None: by the file's extension
    height: str | None = None  # the property holding the height above the base, metres
    levels_property: str | None = None  # the property holding the number of storeys
    storey_height: PositiveFloat = 3.0
    top: Metres | None = None
    base: Metres | Literal["ground"] = 0.0  # ground: each footprint stands on the DEM (heights above the ground)
    radius: PositiveFloat | None = None  # of point features (KML/GeoJSON Point), metres
    line_radius: PositiveFloat | None = None  # lines (power lines): a curtain this far either side, to the ground
    crs: str | None = None  # overrides the file's CRS (GeoJSON: its "crs" member, else WGS84 lon/lat)
    outside: Literal["error", "drop"] = "error"  # a feature wholly outside the bounds


ObstacleEntry = obstacle_entry()


class Formation(BaseModel):
    """The formation as a rigid body: offsets ΔT_n of each UAV from the centroid, in metres."""

    model_config = STRICT
    offsets: Annotated[list[Vec3], Field(min_length=1)]
    uav_radius: PositiveFloat = 0.5  # r_Q
    orientation: Orientation = "fixed"


class Weights(BaseModel):
    """Weights of the cost terms (eq. (9)). β2 = 1e6 makes the bridge optimum collision-free (see docs/model.md)."""

    model_config = STRICT
    length: NonNegativeFloat = 1.0  # β1
    violation: NonNegativeFloat = 1.0e6  # β2
    altitude: NonNegativeFloat = 1.0  # β3


class PlannerSection(BaseModel):
    """Optional planner settings stored with the scenario; the command line overrides them."""

    model_config = STRICT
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

    model_config = STRICT
    name: Name
    origin: Origin | None = None
    axes: Literal["NEU", "ENU"] = "NEU"
    bounds: Bounds
    start: Vec3
    target: Vec3
    altitude: AltitudeBand
    obstacles: list[ObstacleEntry] = []  # once loaded: local kinds only (no lat/lon)
    obstacles_from: list[ObstacleImport] = []  # once loaded: empty, its obstacles appended to ``obstacles``
    formation: Formation
    terrain: TerrainSection | None = None
    planner: PlannerSection = PlannerSection()

    # Arrays used by the numerics, computed once (the model is frozen). Each obstacle's kind gives the cylinder or
    # the prism the cost kernels evaluate for it (its ``kernel_shape``); ``centers``, ``radii`` and ``tops`` are the
    # kernel cylinders' (K_c of them, ``cylinder_ids`` their places in ``obstacles``); kernel prisms are apart.
    @cached_property
    def kernel_shapes(self) -> list[Cylinder | Prism]:
        """Each obstacle's shape for the cost kernels, in the order of ``obstacles``."""
        return [kind_of(o).kernel_shape(o) for o in self.obstacles]

    @cached_property
    def cylinder_ids(self) -> np.ndarray:
        """Indices into ``obstacles`` of the kernel cylinders, ``(K_c,)``."""
        return np.array([k for k, o in enumerate(self.kernel_shapes) if isinstance(o, Cylinder)], dtype=int)

    @cached_property
    def prism_ids(self) -> np.ndarray:
        """Indices into ``obstacles`` of the kernel prisms, ``(K_p,)``."""
        return np.array([k for k, o in enumerate(self.kernel_shapes) if isinstance(o, Prism)], dtype=int)

    @cached_property
    def centers(self) -> np.ndarray:
        """Cylinder base centres C_k, shape ``(K_c, 3)``."""
        return np.array([self.kernel_shapes[k].center for k in self.cylinder_ids], dtype=float).reshape(-1, 3)

    @cached_property
    def radii(self) -> np.ndarray:
        """Cylinder radii r_k, shape ``(K_c,)``."""
        return np.array([self.kernel_shapes[k].radius for k in self.cylinder_ids], dtype=float)

    @cached_property
    def tops(self) -> np.ndarray:
        """Cylinder top altitudes z_max,k, shape ``(K_c,)``."""
        return np.array([self.kernel_shapes[k].height for k in self.cylinder_ids], dtype=float)

    @cached_property
    def prisms(self) -> list[Prism]:
        """The kernel prisms, in the order of ``prism_ids``."""
        return [self.kernel_shapes[k] for k in self.prism_ids]

    @cached_property
    def prism_polygons(self) -> list[shapely.Polygon]:
        """The kernel prisms' footprints as shapely polygons (exterior counter-clockwise in local x, y)."""
        return [footprint(rings(p)) for p in self.prisms]

    @cached_property
    def obstacle_batches(self) -> list[tuple[np.ndarray, ObstacleBatch]]:
        """The obstacles grouped by kind: their indices into ``obstacles`` ``(K_b,)`` and the kind's batch of them
        (:class:`~thetaplan.site.kinds.base.ObstacleBatch`: exact clearances, containment, footprints)."""
        groups: dict[Any, list[int]] = {}
        for k, o in enumerate(self.obstacles):
            groups.setdefault(kind_of(o), []).append(k)
        return [(np.array(ids, dtype=int), kind.batch([self.obstacles[k] for k in ids])) for kind, ids in groups.items()]

    def footprints(self, inflate: float = 0.0, quad_segs: int = 16) -> list[shapely.Polygon]:
        """Every obstacle's footprint in local x, y, in the order of ``obstacles``, grown by ``inflate`` metres
        (shapely's buffer, round joins). A disc is shapely's inscribed polygon of 4·``quad_segs`` sides, so it lies
        inside the true disc (by at most r·(1 − cos(π/(4·quad_segs))))."""
        out: list[Any] = [None] * len(self.obstacles)
        for ids, batch in self.obstacle_batches:
            for k, polygon in zip(ids, batch.footprints(inflate, quad_segs)):
                out[k] = polygon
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



def _rebuild_obstacles() -> None:
    """Accept the registered obstacle kinds in ``obstacles`` (called when a kind is registered)."""
    global ObstacleEntry
    ObstacleEntry = obstacle_entry()
    Scenario.model_fields["obstacles"].annotation = list[ObstacleEntry]
    Scenario.model_rebuild(force=True)


on_register(_rebuild_obstacles)
