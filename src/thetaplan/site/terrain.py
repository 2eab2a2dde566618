"""Terrain from a digital elevation model (GeoTIFF, read with rasterio): ground heights in the local frame.

A :class:`TerrainGrid` holds the DEM's heights ``(R, C)`` and the affine map from local metres (x, y) to fractional
sample indices (u = column, v = row, 0-based, sample centres at integers). Two surfaces are defined on it
(docs/sites.md):

- ``bilinear``: the bilinear interpolation of the four samples around (u, v); beyond the outermost sample centres
  the edge samples extend as constants (the half-pixel border of the raster).
- ``nearest``: the sample (round(v), round(u)), halves rounded up; the SPSO benchmark's rule.

Nodata cells and the space beyond the raster are *unknown*: they are given the height :data:`UNKNOWN_HEIGHT`, a wall
that no path clears, so a plan over them is infinitely costly and never certified. :func:`ground` samples either
surface in numpy (``thetaplan.kernels.cost_numba._ground`` does the same in numba); :func:`segment_ground_clearance` bounds
the clearance of straight segments over the surface from below, exactly: it visits every cell a segment crosses.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Literal

import numpy as np

from thetaplan.arrays import sorted_unique
from thetaplan.errors import InputError

Sampling = Literal["bilinear", "nearest"]
MAX_DEM_CELLS = 25_000_000  # 200 MB of float64 heights: a 5,000 × 5,000 raster; bounds the work of loading a DEM
UNKNOWN_HEIGHT = 1.0e7  # metres: nodata and off-raster ground; scenario.MAX_METRES, above any bound
GUARD_LEVELS = 6  # TerrainGrid.window_max: windows of half-width 2, 4, .. 64 cells; longer segments: the DEM's max
SCALE_TOLERANCE = 1e-3  # the projection's point scale over the site may depart from 1 by this much (UTM: ≤ 4e-4
# on its central meridian, ≤ 1e-3 at 3° from it); beyond, local lengths (radii, offsets) would be off by more
UNITS = {"metre": 1.0, "foot": 0.3048, "us-survey-foot": 1200 / 3937}  # terrain.height_unit: metres per unit


@dataclass(frozen=True, eq=False)
class TerrainGrid:
    """Heights ``(R, C)`` (metres above the datum) and ``to_index`` ``(2, 3)``: (u, v) = to_index @ (x, y, 1)."""

    heights: np.ndarray
    to_index: np.ndarray
    sampling: Sampling = "bilinear"
    crs: str | None = None  # WKT of the projected CRS whose grid, minus ``anchor``, in metres, is the local frame
    anchor: tuple[float, float] = (0.0, 0.0)  # easting, northing of the local origin in ``crs`` (its units)
    unit: float = 1.0  # metres per unit of ``crs``'s axes (0.3048006 for US survey feet)
    to_crs: np.ndarray | None = None  # (2, 3): (E, N) in ``crs`` = to_crs @ (x, y, 1); None for ``frame: pixels``

    @cached_property
    def table(self) -> np.ndarray:
        """The map's six coefficients ``(6,)`` (row-major), as the numba kernel reads them."""
        return np.ascontiguousarray(self.to_index.reshape(6), dtype=np.float64)

    @cached_property
    def padded(self) -> np.ndarray:
        """Heights with a one-sample edge ring ``(R + 2, C + 2)``: the bilinear surface with constant extension."""
        return np.ascontiguousarray(np.pad(self.heights, 1, mode="edge"), dtype=np.float64)

    @cached_property
    def cell_max(self) -> np.ndarray:
        """The surface's maximum on each cell: bilinear, cell (i, j) spans u ∈ [j − 1, j], v ∈ [i − 1, i] and its
        maximum is that of its 4 corner samples, ``(R + 1, C + 1)``; nearest, cell (i, j) is sample (i, j)'s pixel."""
        if self.sampling == "nearest":
            return self.heights
        p = self.padded
        return np.maximum(np.maximum(p[:-1, :-1], p[:-1, 1:]), np.maximum(p[1:, :-1], p[1:, 1:]))

    @cached_property
    def _windows(self) -> dict[int, np.ndarray]:
        return {}

    def window_max(self, k: int) -> np.ndarray:
        """:attr:`cell_max` dilated over square windows of half-width 2^k cells, edges extended as the cell indices
        are clipped; made when first asked for (most segments need k = 1 or 2)."""
        if k not in self._windows:
            from scipy.ndimage import maximum_filter

            self._windows[k] = maximum_filter(self.cell_max, size=2 * 2**k + 1, mode="nearest")
        return self._windows[k]

    def segment_top(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """An upper bound of the ground under every segment ``a → b`` ``(..., 3)``, ``(...)``: the largest
        :attr:`cell_max` in a window about the midpoint's cell wide enough to hold every cell the segment crosses
        (the cells :meth:`segment_clearance` visits: index floor(u + shift), clipped), the DEM's maximum for a
        segment longer than the widest window. So z − ground > h on the whole segment if min(z_a, z_b) −
        segment_top > h (docs/model.md, "The default violation model")."""
        (u0, v0), (u1, v1) = self.index(a[..., :2]), self.index(b[..., :2])
        s, m = self.cell_shift, self.cell_max
        j = np.clip(np.floor(0.5 * (u0 + u1) + s), 0, m.shape[1] - 1).astype(np.intp)
        i = np.clip(np.floor(0.5 * (v0 + v1) + s), 0, m.shape[0] - 1).astype(np.intp)
        half = 0.5 * np.maximum(np.abs(u1 - u0), np.abs(v1 - v0)) + 2.0  # cells each side, with floor's rounding
        k = np.ceil(np.log2(half)).astype(np.intp)  # half ≥ 2: k ≥ 1; window half-width 2^k ≥ half
        top = np.full(np.shape(k), float(m.max()))
        for level in sorted_unique(k[k <= GUARD_LEVELS]):
            at = k == level
            top[at] = self.window_max(int(level))[i[at], j[at]]
        return top

    @property
    def cell_shift(self) -> float:
        """Cell index = floor(u + shift): 1 for bilinear cells (padded grid), ½ for nearest pixels."""
        return 0.5 if self.sampling == "nearest" else 1.0

    def index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fractional sample indices (u, v) of local points ``(..., 2)``, each ``(...)``."""
        a = self.to_index
        x, y = xy[..., 0], xy[..., 1]
        return a[0, 0] * x + a[0, 1] * y + a[0, 2], a[1, 0] * x + a[1, 1] * y + a[1, 2]

    def ground(self, xy: np.ndarray) -> np.ndarray:
        """Ground height under local points ``(..., 2)`` → ``(...)``, by the grid's sampling."""
        u, v = self.index(np.asarray(xy, dtype=float))
        rows, cols = self.heights.shape
        if self.sampling == "nearest":
            c = np.clip(np.floor(u + 0.5), 0, cols - 1).astype(np.intp)
            r = np.clip(np.floor(v + 0.5), 0, rows - 1).astype(np.intp)
            return self.heights[r, c]
        p = self.padded  # sample (r, c) is p[r + 1, c + 1]; u ∈ [−1, C] covers the ring
        uu, vv = np.clip(u + 1.0, 0.0, cols + 1.0), np.clip(v + 1.0, 0.0, rows + 1.0)
        c0 = np.minimum(np.floor(uu), cols).astype(np.intp)
        r0 = np.minimum(np.floor(vv), rows).astype(np.intp)
        fu, fv = uu - c0, vv - r0
        top = p[r0, c0] + fu * (p[r0, c0 + 1] - p[r0, c0])
        bottom = p[r0 + 1, c0] + fu * (p[r0 + 1, c0 + 1] - p[r0 + 1, c0])
        return top + fv * (bottom - top)

    def segment_clearance(self, p0: np.ndarray, p1: np.ndarray) -> float:
        """A lower bound, exact to the DEM's cells, of min over the segment p0 → p1 ``(3,)`` of z − ground(x, y).

        The segment is cut where it crosses the cell boundaries (integer u + shift or v + shift); on each piece,
        which lies in one cell, its lowest z (at an end: z is linear) is compared with the cell's maximum
        (:attr:`cell_max`); each cut point is also checked against the sampled ground there (the nearest surface
        jumps at boundaries).
        """
        (u0, v0), (u1, v1) = (self.index(np.asarray(p[:2], dtype=float)) for p in (p0, p1))
        s = self.cell_shift
        cuts = [np.array([0.0, 1.0])]
        for a, b in ((u0, u1), (v0, v1)):
            if b != a:
                lines = np.arange(np.ceil(min(a, b) + s), np.floor(max(a, b) + s) + 1) - s
                cuts.append((lines - a) / (b - a))
        t = sorted_unique(np.clip(np.concatenate(cuts), 0.0, 1.0))
        z = p0[2] + t * (p1[2] - p0[2])
        mid = 0.5 * (t[:-1] + t[1:]) if len(t) > 1 else t
        m = self.cell_max
        j = np.clip(np.floor(u0 + mid * (u1 - u0) + s), 0, m.shape[1] - 1).astype(np.intp)
        i = np.clip(np.floor(v0 + mid * (v1 - v0) + s), 0, m.shape[0] - 1).astype(np.intp)
        lowest = np.minimum(z[:-1], z[1:]) if len(t) > 1 else z
        xy = p0[:2] + t[:, None] * (p1[:2] - p0[:2])
        return float(min(np.min(lowest - m[i, j]), np.min(z - self.ground(xy))))


def ground_span(grid: TerrainGrid, lower: np.ndarray, upper: np.ndarray) -> tuple[float, float]:
    """Bounds (lowest, highest) of the ground over the local rectangle ``lower`` .. ``upper`` (x, y): the extremes
    of every sample whose cell or pixel meets it (either surface lies between its cell's corner samples)."""
    corners = np.array([[x, y] for x in (lower[0], upper[0]) for y in (lower[1], upper[1])], dtype=float)
    u, v = grid.index(corners)
    rows, cols = grid.heights.shape
    c0, c1 = (int(np.clip(f(u), 0, cols - 1)) for f in (lambda a: np.floor(a.min()), lambda a: np.ceil(a.max())))
    r0, r1 = (int(np.clip(f(v), 0, rows - 1)) for f in (lambda a: np.floor(a.min()), lambda a: np.ceil(a.max())))
    patch = grid.heights[r0 : r1 + 1, c0 : c1 + 1]
    return float(patch.min()), float(patch.max())


def read_dem(path: Path, frame: str, origin: tuple[float, float] | None, axes: str, sampling: Sampling,
             floor: float | None, source: str | Path | None = None, height_unit: str | None = None) -> TerrainGrid:
    """Read band 1 of a GeoTIFF into a :class:`TerrainGrid`.

    ``frame``: ``pixels`` (x = column, y = row, 1-based, as the SPSO code; the CRS is not used) or ``crs`` (local
    metres = the DEM's projected CRS minus the easting and northing of ``origin`` (lat, lon), projected with pyproj;
    no origin: the raster's lower-left corner).
    ``axes``: ``ENU`` (x east) or ``NEU`` (x north). ``floor``: heights below it (metres) are raised to it.
    The CRS's axis unit converts the grid to metres (:func:`_horizontal_unit`), ``height_unit`` or the
    CRS's vertical unit the heights (:func:`_height_unit`); a regular file, opened with the GeoTIFF driver only.
    """
    import rasterio
    from pyproj import CRS
    from rasterio.errors import NotGeoreferencedWarning, RasterioIOError

    field = "terrain.dem"
    if not path.exists():
        raise InputError(source, field, f"DEM file {str(path)!r} not found")
    if not path.is_file():  # a folder, FIFO or device: rasterio could block on it or read forever
        raise InputError(source, field, f"DEM file {str(path)!r} is not a regular file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)  # a missing CRS is our own one-line error below
            with rasterio.open(path, driver="GTiff") as dem:  # no VRT (or other driver) behind a .tif name
                if dem.width * dem.height > MAX_DEM_CELLS:
                    raise InputError(source, field, f"{path.name} has {dem.width:,} × {dem.height:,} cells, at most "
                                     f"{MAX_DEM_CELLS:,}: crop or resample it to the site")
                heights = dem.read(1, masked=True).astype(np.float64)
                transform, rows = dem.transform, dem.height
                crs = CRS.from_wkt(dem.crs.to_wkt()) if dem.crs is not None else None  # pyproj's: axes and units
    except (RasterioIOError, ValueError) as exc:
        raise InputError(source, field, f"{path.name} is not a readable raster (only GeoTIFF is read; convert a "
                         f"VRT or other raster with gdal_translate -of GTiff): {str(exc)[:80]}") from None
    if frame == "pixels":
        values = _heights(heights, UNITS[height_unit or "metre"], floor)
        return TerrainGrid(values, np.array([[1.0, 0.0, -1.0], [0.0, 1.0, -1.0]]), sampling)
    if crs is None:
        raise InputError(source, field, f"{path.name} has no CRS: use terrain.frame: pixels, or give it one")
    if not crs.is_projected:
        raise InputError(source, field, f"{path.name} is in a geographic CRS ({crs.to_string()}), not in metres: "
                         "reproject it to a projected CRS first (e.g. gdalwarp -t_srs EPSG:326xx)")
    unit = _horizontal_unit(crs, path, source)
    values = _heights(heights, _height_unit(crs, unit, height_unit, path, source), floor)
    east0, north0 = transform @ (0, rows) if origin is None else _project(origin, crs, path, source)
    inverse = ~transform  # CRS (E, N) → (col, row) of the pixel's corner; centres at + ½
    a = np.array([[inverse.a, inverse.b, inverse.c - 0.5], [inverse.d, inverse.e, inverse.f - 0.5]])
    shift = np.array([[1.0 / unit, 0.0, east0], [0.0, 1.0 / unit, north0], [0.0, 0.0, 1.0]])  # local (E, N, 1) → CRS
    if axes == "NEU":
        shift = shift[:, [1, 0, 2]]
    return TerrainGrid(values, a @ shift, sampling, crs.to_wkt(), (float(east0), float(north0)), unit, shift[:2])


def _heights(heights: np.ma.MaskedArray, unit: float, floor: float | None) -> np.ndarray:
    """Band 1 in metres (× ``unit``), raised to ``floor`` (metres), nodata and non-finite cells unknown."""
    values = heights.filled(np.nan) * unit
    if floor is not None:
        values = np.where(values < floor, floor, values)
    return np.where(np.isfinite(values), values, UNKNOWN_HEIGHT)


def _reprojection(path: Path) -> str:
    return f"gdalwarp -t_srs EPSG:326xx (the UTM zone of the site, in metres) {path.name} {path.stem}-utm.tif"


def _horizontal_unit(crs, path: Path, source: str | Path | None) -> float:
    """Metres per unit of ``crs``'s easting and northing; :class:`InputError` if its axes are not east and north in
    one linear unit (a westing or southing would mirror the site)."""
    axes = crs.axis_info[:2]
    if sorted(a.direction.lower() for a in axes) != ["east", "north"]:
        raise InputError(source, "terrain.dem", f"the CRS of {path.name} ({crs.name}) has axes "
                         f"{', '.join(a.direction for a in axes)}, not east and north: reproject it, e.g. "
                         f"{_reprojection(path)}")
    factors = {a.unit_conversion_factor for a in axes}
    if len(factors) != 1 or not all(a.unit_conversion_factor > 0 for a in axes):
        raise InputError(source, "terrain.dem", f"the CRS of {path.name} ({crs.name}) has no single linear unit: "
                         f"reproject it, e.g. {_reprojection(path)}")
    return factors.pop()


def _height_unit(crs, unit: float, given: str | None, path: Path, source: str | Path | None) -> float:
    """Metres per unit of the DEM's heights: ``terrain.height_unit`` if given, else the vertical CRS's (a compound
    CRS), else metres when the horizontal unit is the metre; a DEM in feet without either is refused (its heights
    could be feet or metres)."""
    vertical = crs.axis_info[2:]
    if given is not None:
        return UNITS[given]
    if vertical:
        return vertical[0].unit_conversion_factor
    if unit != 1.0:
        raise InputError(source, "terrain.height_unit", f"{path.name} is in {crs.name} ({crs.axis_info[0].unit_name}) "
                         "and names no vertical unit: say what its heights are in (terrain.height_unit: metre, foot "
                         "or us-survey-foot)")
    return 1.0


def projection_scale(grid: TerrainGrid, xy: np.ndarray) -> float:
    """The largest departure from 1 of the DEM projection's point scale (meridional and parallel) at local points
    ``xy`` ``(..., 2)``, by pyproj's factors; 0 for a grid in pixels."""
    if grid.to_crs is None:
        return 0.0
    from pyproj import CRS, Proj, Transformer

    crs = CRS.from_wkt(grid.crs)
    east, north = (grid.to_crs @ np.c_[np.reshape(xy, (-1, 2)), np.ones(np.size(xy) // 2)].T)
    lon, lat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(east, north)
    factors = Proj(crs).get_factors(lon, lat, errcheck=False)
    k = np.concatenate([np.atleast_1d(factors.meridional_scale), np.atleast_1d(factors.parallel_scale)])
    return float(np.max(np.abs(k - 1.0))) if np.all(np.isfinite(k)) else np.inf


def scale_problem(grid: TerrainGrid, lower: np.ndarray, upper: np.ndarray, path: Path) -> str | None:
    """Why the DEM's projection cannot serve as the local metres over the rectangle ``lower`` .. ``upper`` (x, y):
    its point scale departs from 1 by more than :data:`SCALE_TOLERANCE` at a corner or the centre; else None."""
    corners = np.array([[x, y] for x in (lower[0], 0.5 * (lower[0] + upper[0]), upper[0])
                        for y in (lower[1], 0.5 * (lower[1] + upper[1]), upper[1])])
    departure = projection_scale(grid, corners)
    if departure <= SCALE_TOLERANCE:
        return None
    from pyproj import CRS

    return (f"the projection of {path.name} ({CRS.from_wkt(grid.crs).name}) has a scale of {1 + departure:.4g} over "
            f"the site, beyond 1 ± {SCALE_TOLERANCE:g}: its grid is not metres on the ground; reproject the DEM, "
            f"e.g. {_reprojection(path)}")


def _project(origin: tuple[float, float], crs, path: Path, source: str | Path | None) -> tuple[float, float]:
    """Easting and northing in ``crs`` of ``origin`` (lat, lon), WGS84."""
    from pyproj import Transformer
    from pyproj.exceptions import ProjError

    try:
        east, north = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(origin[1], origin[0])
    except ProjError as exc:
        raise InputError(source, "terrain.dem", f"the CRS of {path.name} cannot be projected from WGS84: "
                         f"{str(exc)[:80]}") from None
    if not (np.isfinite(east) and np.isfinite(north)):
        raise InputError(source, "origin", f"cannot be projected into the CRS of {path.name} (outside its area)")
    return east, north
