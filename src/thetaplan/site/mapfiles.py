"""Obstacles from map files: GeoJSON, KML and QGroundControl ``.plan`` geofences, projected to the local frame.

A file is parsed into features (a polygon with its rings, or a point/circle) in the file's CRS, each with its
properties; :func:`map_obstacles` turns them into local obstacles with heights from the properties named in the
scenario's ``obstacles_from`` entry. Geometry is shapely's (validity, orientation), projection pyproj's. Every
problem raises :class:`InputError` naming the map file, the feature and what is wrong (docs/sites.md).
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from thetaplan.errors import InputError
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.readers import parse_json

if TYPE_CHECKING:
    from pyproj import CRS

    from thetaplan.site.schema import ObstacleImport



@functools.cache
def wgs84() -> CRS:
    """WGS84 lon/lat, made on first use (pyproj takes long to import, and most sites need no map file)."""
    from pyproj import CRS

    return CRS.from_epsg(4326)


MAX_FEATURES = 100_000  # obstacles in one map file (docs/errors.md, "Large inputs"): beyond, refused as absurd
FORMATS = {".geojson": "geojson", ".json": "geojson", ".kml": "kml", ".plan": "qgc"}


@dataclass(frozen=True, eq=False)
class Feature:
    """One obstacle as the file gives it: polygon ``rings`` (shell first, then holes, each ``(M, 2)`` in the
    file's CRS, x = lon/easting) or a ``point`` with an optional ``radius``."""

    label: str  # where in the file, e.g. "features[3]"
    rings: list[np.ndarray] = field(default_factory=list)
    line: np.ndarray | None = None  # a line's vertices (M, 2): a power line or cable
    point: tuple[float, float] | None = None
    radius: float | None = None
    properties: dict[str, Any] = field(default_factory=dict)
    inclusion: bool = False  # a QGC inclusion fence: where the vehicle must stay, not an obstacle


@dataclass(frozen=True, eq=False)
class MapObstacle:
    """A feature in local metres: a prism (``rings``) or a cylinder (``center``, ``radius``), ``base`` to ``top``."""

    label: str
    base: float
    top: float
    rings: list[np.ndarray] = field(default_factory=list)
    center: tuple[float, float] | None = None
    radius: float | None = None
    on_ground: bool = False  # base and top are above the ground under the footprint (``base: ground``)


def file_format(path: Path, given: str | None) -> str:
    """``given``, else the format of ``path``'s extension; :class:`InputError` for one that is not known."""
    if given is not None:
        return given
    kind = FORMATS.get(path.suffix.lower())
    if kind is None:
        hint = " (a .kmz is zipped: unzip it and name the .kml inside)" if path.suffix.lower() == ".kmz" else ""
        raise InputError(path, None, f"unknown map file type {path.suffix!r}: expected .geojson, .json, .kml or "
                         f".plan, or give format: geojson|kml|qgc{hint}")
    return kind


def polygon_problem(rings: list[np.ndarray]) -> str | None:
    """What is wrong with the polygon of ``rings`` (shell, holes; closed or not) as shapely sees it, or None."""
    if any(len(r) < 3 for r in rings):
        return "a ring needs at least 3 vertices"
    try:
        polygon = Polygon(rings[0], rings[1:])
    except (ValueError, shapely.errors.GEOSException) as exc:  # e.g. a ring of 3 positions, closed: 2 vertices
        return f"the polygon is invalid: {exc}"
    if polygon.is_valid:
        return None
    return f"the polygon is invalid: {shapely.is_valid_reason(polygon)}"


def footprint(rings: list[np.ndarray]) -> Polygon:
    """The shapely polygon of ``rings``, exterior counter-clockwise (holes clockwise) in local x, y."""
    return orient(Polygon(rings[0], rings[1:]), sign=1.0)


def map_obstacles(text: str, path: Path, spec: ObstacleImport, frame: LocalFrame | None, bounds: tuple[np.ndarray,
                  np.ndarray], default_top: float) -> list[MapObstacle]:
    """The obstacles of map file ``path`` (its ``text``) per ``spec``, projected by ``frame``; those wholly outside
    the horizontal ``bounds`` (lower, upper) are an error or dropped (``spec.outside``). ``default_top``: a QGC
    geofence's top when the spec gives no height (a no-fly zone covers every altitude of the site)."""
    kind = file_format(path, spec.format)
    features, crs = _READERS[kind](text, path)
    if len(features) > MAX_FEATURES:
        raise InputError(path, None, f"holds {len(features):,} obstacles, more than {MAX_FEATURES:,}: give the part "
                         "of the map that covers the site")
    crs = _crs(spec.crs, path) if spec.crs is not None else crs
    if frame is None:
        raise InputError(path, None, "a map file needs the scenario's origin {lat, lon, alt} to place it in the "
                         "local frame")
    if not (spec.height or spec.levels_property or spec.top is not None or kind == "qgc"):
        raise InputError(path, None, "the scenario's obstacles_from entry gives no height: name the property "
                         "with height: or levels_property:, or give a fixed top:")
    out = []
    for f in features:
        if f.inclusion:
            _check_inside(f, path, frame, crs, bounds)
            continue
        ob = _local(f, path, spec, frame, crs, default_top if kind == "qgc" else None)
        if outside_bounds(ob, bounds):
            if spec.outside == "drop":
                continue
            raise InputError(path, f.label, "lies wholly outside the scenario's bounds (wrong origin or CRS? "
                             "outside: drop ignores such features)")
        out.append(ob)
    if not out:
        raise InputError(path, None, "holds no obstacle inside the scenario's bounds")
    return out


FENCE_TOLERANCE = 0.01  # metres: an inclusion fence may cut this far into the bounds (lat/lon rounding of a file)


def _check_inside(f: Feature, path: Path, frame: LocalFrame, crs: CRS, bounds: tuple[np.ndarray, np.ndarray]) -> None:
    """An inclusion fence the autopilot enforces (it breaches outside, and flies its fence action, which the
    certificate does not model): the scenario's horizontal bounds must lie inside it, else :class:`InputError`."""
    if f.point is not None:
        centre = _projected(np.array([f.point]), f, path, frame, crs)[0]
        zone = shapely.Point(centre).buffer(f.radius, quad_segs=64)  # inscribed: a little inside the circle
    else:
        zone = Polygon(_projected(f.rings[0], f, path, frame, crs))
    (x0, y0), (x1, y1) = bounds[0][:2], bounds[1][:2]
    if not zone.buffer(FENCE_TOLERANCE).covers(shapely.box(x0, y0, x1, y1)):
        raise InputError(path, f.label, "is an inclusion fence that the scenario's bounds reach outside: the "
                         "autopilot would breach it and fly its fence action, which is not certified; make the "
                         "bounds lie inside the fence, or remove the fence")


def _crs(name: Any, path: Path) -> CRS:
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_user_input(name)
    except (CRSError, TypeError, ValueError) as exc:
        raise InputError(path, "crs", f"{str(name)[:60]!r} cannot be projected: not a CRS pyproj knows ({exc})"
                         .split("\n")[0]) from None
    if crs.is_geocentric or not (crs.is_geographic or crs.is_projected):
        raise InputError(path, "crs", f"{crs.name!r} cannot be projected to the site: it is not a geographic or "
                         "projected horizontal CRS")
    return crs


def _local(f: Feature, path: Path, spec: ObstacleImport, frame: LocalFrame, crs: CRS,
           default_top: float | None) -> MapObstacle:
    base = 0.0 if spec.base == "ground" else spec.base  # on the ground: from 0 here, raised onto the DEM when loaded
    fixed = default_top is not None and not _has_height(f, spec)
    top = default_top if fixed else base + _height(f, path, spec, base)
    if not top > base:
        raise InputError(path, f.label, f"top {top:g} must be above the base {base:g}")
    on_ground = spec.base == "ground" and not fixed
    if f.point is not None:
        radius = f.radius if f.radius is not None else spec.radius
        if radius is None:
            raise InputError(path, f.label, "a point needs a radius: give radius: in the obstacles_from entry")
        xy = _projected(np.array([f.point]), f, path, frame, crs)[0]
        return MapObstacle(f.label, base, top, center=(float(xy[0]), float(xy[1])), radius=float(radius),
                           on_ground=on_ground)
    rings = [_projected(r, f, path, frame, crs) for r in f.rings] if f.line is None else \
        _curtain(_projected(f.line, f, path, frame, crs), f, path, spec)
    problem = polygon_problem(rings)
    if problem:
        raise InputError(path, f.label, problem)
    return MapObstacle(f.label, base, top, rings=rings, on_ground=on_ground)


LINE_QUAD_SEGS = 16  # a curtain's round ends and bends: 4·16 sides per full turn


def _curtain(line: np.ndarray, f: Feature, path: Path, spec: ObstacleImport) -> list[np.ndarray]:
    """A line's footprint in local metres: every point within ``spec.line_radius`` of it, as a polygon that holds
    that region (shapely's buffer puts its vertices on the arcs; the radius is grown by 1/cos(π/(4·16)) so that its
    edges lie outside them). With the feature's base and top it is a curtain down to the base, a prism."""
    if spec.line_radius is None:
        raise InputError(path, f.label, f"is refused: {_LINE}")
    if len(line) < 2 or not np.any(line != line[0]):
        raise InputError(path, f.label, "a line needs at least two distinct positions")
    grown = spec.line_radius / np.cos(np.pi / (4 * LINE_QUAD_SEGS))
    zone = shapely.LineString(line).buffer(grown, quad_segs=LINE_QUAD_SEGS)
    return [np.array(zone.exterior.coords)] + [np.array(r.coords) for r in zone.interiors]


def _projected(xy: np.ndarray, f: Feature, path: Path, frame: LocalFrame, crs: CRS) -> np.ndarray:
    local = frame.project(xy, crs)
    if not np.all(np.isfinite(local)):
        raise InputError(path, f.label, f"coordinates cannot be projected from {crs.name} to the site's frame "
                         "(outside the CRS's area, or lat/lon swapped?)")
    return local


def _has_height(f: Feature, spec: ObstacleImport) -> bool:
    return any(p and f.properties.get(p) is not None for p in (spec.height, spec.levels_property)) or (
        spec.top is not None)


def _height(f: Feature, path: Path, spec: ObstacleImport, base: float) -> float:
    """The feature's height above the base: property ``height``, else storeys × ``storey_height``, else fixed."""
    for name, scale in ((spec.height, 1.0), (spec.levels_property, spec.storey_height)):
        if name and f.properties.get(name) is not None:
            value = _number(f.properties[name])
            if value is None or not value > 0:
                raise InputError(path, f"{f.label}.properties.{name}", f"must be a positive number (got "
                                 f"{str(f.properties[name])[:40]!r})")
            return value * scale
    if spec.top is not None:
        return spec.top - base
    names = " or ".join(repr(n) for n in (spec.height, spec.levels_property) if n)
    raise InputError(path, f.label, f"has no property {names} to take its height from (give top: for a default)")


def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def outside_bounds(ob: MapObstacle, bounds: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether ``ob`` lies wholly outside the horizontal ``bounds`` (lower, upper corners)."""
    lo, hi = bounds
    if ob.center is not None:
        (x, y), r = ob.center, ob.radius or 0.0
        return x + r < lo[0] or x - r > hi[0] or y + r < lo[1] or y - r > hi[1]
    shell = ob.rings[0]
    return bool(np.any(shell.max(axis=0) < lo[:2]) or np.any(shell.min(axis=0) > hi[:2]))


# ---------------------------------------------------------------------------------------------------- readers


def _positions(value: Any, path: Path, label: str, closed: bool, lat_first: bool = False) -> np.ndarray:
    """A ring's positions ``(M, 2)`` (x, y) from ``[[x, y, ...], ...]``; ``closed``: first must equal last."""
    if not isinstance(value, list) or not all(
        isinstance(p, list) and len(p) >= 2 and all(_number(c) is not None for c in p[:2]) for p in value
    ):
        raise InputError(path, label, "expected a list of [x, y] number positions")
    xy = np.array([[float(p[0]), float(p[1])] for p in value]).reshape(-1, 2)
    if lat_first:
        xy = xy[:, ::-1]
    if closed:
        if len(xy) < 4:
            raise InputError(path, label, f"a ring needs at least 4 positions, the last repeating the first (got "
                             f"{len(xy)})")
        if not np.array_equal(xy[0], xy[-1]):
            raise InputError(path, label, "the ring is not closed: its last position must repeat the first")
    return xy


def _geojson(text: str, path: Path) -> tuple[list[Feature], CRS]:
    doc = _json(text, path)
    crs = wgs84()
    if isinstance(doc, dict) and isinstance(doc.get("crs"), dict):  # the 2008 GeoJSON "crs" member
        crs = _crs((doc["crs"].get("properties") or {}).get("name"), path)
    kind = doc.get("type") if isinstance(doc, dict) else None
    if kind == "FeatureCollection" and isinstance(doc.get("features"), list):
        items = [(f"features[{i}]", f) for i, f in enumerate(doc["features"])]
    elif kind == "Feature":
        items = [("feature", doc)]
    elif kind in _GEOMETRIES:
        items = [("geometry", {"type": "Feature", "geometry": doc, "properties": {}})]
    else:
        raise InputError(path, "type", "expected a GeoJSON FeatureCollection, Feature or geometry")
    out = []
    for label, item in items:
        if not isinstance(item, dict) or not isinstance(item.get("geometry"), dict):
            raise InputError(path, label, "expected a Feature with a geometry")
        props = item.get("properties") if isinstance(item.get("properties"), dict) else {}
        out.extend(_geojson_geometry(item["geometry"], props, path, f"{label}.geometry"))
    return out, crs


_GEOMETRIES = ("Polygon", "MultiPolygon", "Point", "LineString", "MultiLineString")
_LINE = ("a line (a power line, a cable) has no width to be an obstacle: give line_radius: in the obstacles_from "
         "entry (half its corridor's width, covering the wire's sag and sway) to import every line as a curtain "
         "down to the base, or remove it if it is not an obstacle")
_UNKNOWN = "not an obstacle kind thetaplan models; give its footprint as a Polygon with its height, or remove it"
_UNSUPPORTED = {  # why a geometry is refused and what to do (KML and GeoJSON names)
    "LinearRing": "a bare ring is not a footprint; put it in a Polygon's outerBoundaryIs",
    "Model": "a 3-D model (COLLADA) is not read; give its footprint as a Polygon with its height",
    "Track": "a track is a path, not an obstacle; remove it", "MultiTrack": "a track is a path, not an obstacle; "
    "remove it",
    "MultiPoint": "give each point as its own Point feature", "GeometryCollection": "give each geometry as its own "
    "feature",
}


def _geojson_geometry(geometry: dict, props: dict, path: Path, label: str) -> list[Feature]:
    kind, coords = geometry.get("type"), geometry.get("coordinates")
    if kind == "Point":
        xy = _positions([coords], path, f"{label}.coordinates", closed=False)[0]
        return [Feature(label, point=(xy[0], xy[1]), properties=props)]
    if kind in ("LineString", "MultiLineString") and isinstance(coords, list):
        lines = [(label, coords)] if kind == "LineString" else [(f"{label}.coordinates[{j}]", c)
                                                                for j, c in enumerate(coords)]
        return [Feature(where, line=_positions(c, path, where, closed=False), properties=props) for where, c in lines]
    if kind == "Polygon":
        polygons = [(label, coords)]
    elif kind == "MultiPolygon" and isinstance(coords, list):
        polygons = [(f"{label}.coordinates[{j}]", c) for j, c in enumerate(coords)]
    else:
        raise InputError(path, f"{label}.type", f"unsupported geometry {str(kind)[:40]!r}: "
                         f"{_UNSUPPORTED.get(str(kind), _UNKNOWN)} (thetaplan reads {', '.join(_GEOMETRIES)})")
    out = []
    for where, rings in polygons:
        if not isinstance(rings, list) or not rings:
            raise InputError(path, where, "a polygon needs at least its exterior ring")
        out.append(Feature(where, rings=[_positions(r, path, f"{where}[{i}]", closed=True)
                                         for i, r in enumerate(rings)], properties=props))
    return out


def _json(text: str, path: Path) -> Any:
    return parse_json(text, path)  # duplicate keys refused, as in scenario files


def _local_name(element: ET.Element) -> str:
    return element.tag.rsplit("}", 1)[-1]


def _children(element: ET.Element, name: str) -> list[ET.Element]:
    return [e for e in element.iter() if _local_name(e) == name]


def _kml_coordinates(element: ET.Element, path: Path, label: str, closed: bool) -> np.ndarray:
    found = _children(element, "coordinates")
    text = found[0].text or "" if found else ""
    positions = [[_number(v) for v in tuple_.split(",")] for tuple_ in text.split()]
    if not positions or any(len(p) < 2 or None in p[:2] for p in positions):
        raise InputError(path, label, "expected coordinates as 'lon,lat[,alt]' tuples")
    return _positions([p[:2] for p in positions], path, label, closed)


_KML_REFUSED = {  # features other than Placemarks, and why they cannot be read as obstacles
    "NetworkLink": "links to another KML that is not read; download it and name that file instead",
    "GroundOverlay": "an image overlay is not an obstacle; remove it",
    "PhotoOverlay": "an image overlay is not an obstacle; remove it",
    "ScreenOverlay": "an image overlay is not an obstacle; remove it",
    "Tour": "a tour is not an obstacle; remove it",
}
_PLACEMARK_DATA = {  # a Placemark's children that are not geometry (KML 2.2, gx and atom extensions)
    "name", "visibility", "open", "author", "link", "address", "AddressDetails", "phoneNumber", "Snippet",
    "snippet", "description", "AbstractView", "LookAt", "Camera", "TimeStamp", "TimeSpan", "styleUrl", "Style",
    "StyleMap", "StyleSelector", "Region", "Metadata", "ExtendedData", "balloonVisibility",
}


def _kml_geometries(placemark: ET.Element, path: Path, label: str) -> list[ET.Element]:
    """The Polygons and Points of ``placemark`` (in a MultiGeometry too), in document order; any other child or
    geometry (a LineString, a Model, a track, an unknown element, or none at all) is refused, so that no feature
    disappears unseen."""
    out, stack = [], [e for e in placemark if _local_name(e) not in _PLACEMARK_DATA]
    if not stack:
        raise InputError(path, label, "has no geometry: give it a Polygon or Point, or remove it")
    while stack:
        e = stack.pop(0)
        kind = _local_name(e)
        if kind == "MultiGeometry":
            stack[:0] = list(e)
        elif kind in ("Polygon", "Point", "LineString"):
            out.append(e)
        else:
            raise InputError(path, f"{label}.{kind}", f"is refused: {_UNSUPPORTED.get(kind, _UNKNOWN)} (thetaplan "
                             "reads a Placemark's Polygon, Point and LineString, also in a MultiGeometry)")
    return out


def _kml(text: str, path: Path) -> tuple[list[Feature], CRS]:
    try:
        root = ET.fromstring(text.encode("utf-8"))
    except ET.ParseError as exc:
        raise InputError(path, f"line {exc.position[0]}", f"invalid KML (XML): {exc.msg}") from None
    for kind, why in _KML_REFUSED.items():
        if _children(root, kind):
            raise InputError(path, f"{kind}[0]", f"is refused: {why}")
    out = []
    for i, placemark in enumerate(_children(root, "Placemark")):
        label = f"Placemark[{i}]"
        props = {d.get("name"): _text(d, "value") for d in _children(placemark, "Data")}
        props |= {d.get("name"): (d.text or "").strip() for d in _children(placemark, "SimpleData")}
        props = {k: v for k, v in props.items() if k and v not in (None, "")}
        geometries = _kml_geometries(placemark, path, label)
        for j, poly in enumerate(g for g in geometries if _local_name(g) == "Polygon"):
            where = f"{label}.Polygon[{j}]"
            rings = [_kml_coordinates(b, path, f"{where}.{_local_name(b)}", closed=True)
                     for b in poly if _local_name(b) in ("outerBoundaryIs", "innerBoundaryIs")]
            if not rings:
                raise InputError(path, where, "a polygon needs its outerBoundaryIs ring")
            out.append(Feature(where, rings=rings, properties=props))
        for j, line in enumerate(g for g in geometries if _local_name(g) == "LineString"):
            where = f"{label}.LineString[{j}]"
            out.append(Feature(where, line=_kml_coordinates(line, path, where, closed=False), properties=props))
        for j, point in enumerate(g for g in geometries if _local_name(g) == "Point"):
            xy = _kml_coordinates(point, path, f"{label}.Point[{j}]", closed=False)[0]
            out.append(Feature(f"{label}.Point[{j}]", point=(xy[0], xy[1]), properties=props))
    return out, wgs84()


def _text(element: ET.Element, name: str) -> str | None:
    found = [e for e in element if _local_name(e) == name]
    return (found[0].text or "").strip() if found else None


def _qgc(text: str, path: Path) -> tuple[list[Feature], CRS]:
    doc = _json(text, path)
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise InputError(path, "fileType", "expected a QGroundControl plan (fileType: Plan)")
    fence = doc.get("geoFence", {})
    if not isinstance(fence, dict):
        raise InputError(path, "geoFence", "expected {circles: [...], polygons: [...]}")
    out = []
    for i, item in enumerate(_fence_list(fence, "circles", path)):
        label = f"geoFence.circles[{i}]"
        circle = item.get("circle") if isinstance(item, dict) else None
        if not isinstance(circle, dict):
            raise InputError(path, label, "expected {circle: {center: [lat, lon], radius}, inclusion}")
        radius = _number(circle.get("radius"))
        if radius is None or not radius > 0:
            raise InputError(path, f"{label}.circle.radius", "must be a positive number of metres")
        xy = _positions([circle.get("center")], path, f"{label}.circle.center", closed=False, lat_first=True)[0]
        out.append(Feature(label, point=(xy[0], xy[1]), radius=radius, inclusion=_inclusion(item, label, path)))
    for i, item in enumerate(_fence_list(fence, "polygons", path)):
        label = f"geoFence.polygons[{i}]"
        if not isinstance(item, dict):
            raise InputError(path, label, "expected {polygon: [[lat, lon], ...], inclusion}")
        ring = _positions(item.get("polygon"), path, f"{label}.polygon", closed=False, lat_first=True)
        # QGC lists the vertices without repeating the first
        out.append(Feature(label, rings=[ring], inclusion=_inclusion(item, label, path)))
    return out, wgs84()


def _fence_list(fence: dict, key: str, path: Path) -> list:
    value = fence.get(key, [])
    if not isinstance(value, list):
        raise InputError(path, f"geoFence.{key}", f"must be a list (got {type(value).__name__})")
    return value


def _inclusion(item: dict, label: str, path: Path) -> bool:
    """A fence item's ``inclusion`` (QGC writes it always); anything but true or false is refused."""
    value = item.get("inclusion")
    if not isinstance(value, bool):
        raise InputError(path, f"{label}.inclusion", f"must be true or false (got {str(value)[:20]!r})")
    return value


_READERS = {"geojson": _geojson, "kml": _kml, "qgc": _qgc}
