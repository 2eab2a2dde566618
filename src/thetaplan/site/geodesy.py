"""Local plan metres ↔ WGS84 latitude, longitude and altitude, with pyproj.

The local frame is an azimuthal-equidistant projection (``+proj=aeqd``) centred at the scenario's ``origin``:
horizontal distances and bearings from the origin are exact, and the vertical is kept apart from the horizontal,
so ``z`` maps one-to-one to the altitude above the origin that a relative-altitude mission flies
(see docs/export.md for why not a topocentric frame). ``axes`` says how x and y lie: ``NEU`` x north, y east;
``ENU`` x east, y north. z is up in both.

Over a DEM in a projected CRS (``terrain.frame: crs``) the local frame is instead that CRS's grid minus the origin's
easting and northing, converted to metres by the CRS's axis unit, so that the DEM's cells are the frame's
(docs/sites.md).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from thetaplan.errors import InputError

if TYPE_CHECKING:  # the scenario module imports this one (map files in lat/lon are projected when loaded)
    from pyproj import CRS, Transformer

    from thetaplan.site.schema import Origin, Scenario


@functools.lru_cache(maxsize=32)
def _transformer(source: CRS, target: CRS) -> Transformer:
    """pyproj's transformer between two CRSs, made once (making one takes milliseconds; a map file needs many)."""
    from pyproj import Transformer

    return Transformer.from_crs(source, target, always_xy=True)


@dataclass(frozen=True)
class LocalFrame:
    """The scenario's local frame anchored at ``origin`` (WGS84 degrees, metres AMSL)."""

    origin: Origin
    axes: str = "NEU"
    grid_crs: str | None = None  # a projected CRS (WKT) whose grid metres minus ``anchor`` are the frame; None: aeqd
    anchor: tuple[float, float] = (0.0, 0.0)  # the origin's easting, northing in ``grid_crs``
    unit: float = 1.0  # metres per unit of ``grid_crs`` (local x, y are metres: (grid − anchor) × unit)

    @classmethod
    def of(cls, scenario: Scenario, source: str | None = None) -> "LocalFrame":
        """The frame of ``scenario``; :class:`InputError` naming ``origin`` if the scenario has none."""
        if scenario.origin is None:
            raise InputError(source, "origin", "the scenario has no origin {lat, lon, alt}: cannot place it on Earth")
        grid = scenario.terrain_grid
        if grid is not None and scenario.terrain.frame == "pixels":
            raise InputError(source, "terrain.frame", "a site in DEM pixels cannot be placed on Earth: use its "
                             "georeferenced variant (terrain.frame: crs)")
        if grid is not None:
            return cls(scenario.origin, scenario.axes, grid.crs, grid.anchor, grid.unit)
        return cls(scenario.origin, scenario.axes)

    @cached_property
    def crs(self) -> CRS:
        """The local frame's horizontal CRS, (east, north) metres: the DEM's projected CRS when the site is in its grid
        metres (``grid_crs``, less ``anchor``), else azimuthal equidistant about the origin."""
        from pyproj import CRS  # on first use: pyproj takes long to import, and most sites need no geodesy

        if self.grid_crs is not None:
            return CRS.from_user_input(self.grid_crs)
        return CRS.from_proj4(
            f"+proj=aeqd +lat_0={self.origin.lat!r} +lon_0={self.origin.lon!r} +datum=WGS84 +units=m +no_defs"
        )

    @cached_property
    def _forward(self) -> Transformer:
        """(lon, lat) → (east, north) metres of :attr:`crs`, before the anchor is subtracted."""
        from pyproj import Transformer

        return Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)

    def _east_north(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, y = xy[..., 0] / self.unit, xy[..., 1] / self.unit
        east, north = (y, x) if self.axes == "NEU" else (x, y)
        return east + self.anchor[0], north + self.anchor[1]

    def to_geodetic(self, points: np.ndarray, amsl: bool = False) -> np.ndarray:
        """Local ``(..., 3)`` → ``(..., 3)`` of latitude, longitude (degrees) and altitude (m).

        The altitude is ``z`` (above the origin, as relative-altitude missions fly) or, with ``amsl``,
        ``origin.alt + z``.
        """
        points = np.asarray(points, dtype=float)
        east, north = self._east_north(points)
        lon, lat = self._forward.transform(east, north, direction="INVERSE")
        alt = points[..., 2] + (self.origin.alt if amsl else 0.0)
        return np.stack(np.broadcast_arrays(lat, lon, alt), axis=-1)

    def project(self, xy: np.ndarray, crs: CRS) -> np.ndarray:
        """Horizontal positions ``(..., 2)`` in ``crs`` (x, y in pyproj's ``always_xy`` order: lon, lat for
        geographic CRSs) → local ``(..., 2)`` x, y metres; non-finite where pyproj cannot project a position."""
        xy = np.asarray(xy, dtype=float)
        east, north = _transformer(crs, self.crs).transform(xy[..., 0], xy[..., 1], errcheck=False)
        east = (np.asarray(east, dtype=float) - self.anchor[0]) * self.unit
        north = (np.asarray(north, dtype=float) - self.anchor[1]) * self.unit
        return np.stack((north, east) if self.axes == "NEU" else (east, north), axis=-1)

    def to_local(self, geodetic: np.ndarray, amsl: bool = False) -> np.ndarray:
        """Inverse of :meth:`to_geodetic`: ``(..., 3)`` latitude, longitude, altitude → local metres."""
        geodetic = np.asarray(geodetic, dtype=float)
        east, north = self._forward.transform(geodetic[..., 1], geodetic[..., 0])
        east, north = (east - self.anchor[0]) * self.unit, (north - self.anchor[1]) * self.unit
        z = geodetic[..., 2] - (self.origin.alt if amsl else 0.0)
        x, y = (north, east) if self.axes == "NEU" else (east, north)
        return np.stack(np.broadcast_arrays(x, y, z), axis=-1)
