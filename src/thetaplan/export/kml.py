"""KML for Google Earth: the site outline, obstacles as extruded cylinders (polygons at their top height), the
centroid path and every UAV path, altitudes relative to the ground (flat ground at the origin assumed) or, over a
DEM, absolute (above sea level: z + origin.alt), since Google Earth's ground is not the DEM's."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile

import numpy as np

from thetaplan.export.base import ExportOptions, file_stem, register
from thetaplan.export.site import bounds_ring, obstacle_rings
from thetaplan.plans import Plan
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.kinds import kind_of

KML_NS = "http://www.opengis.net/kml/2.2"
# KML colours are aabbggrr.
STYLES = {"bounds": ("ff00ffff", "00000000"), "obstacle": ("ff2a2aa0", "992a2aa0"), "centroid": ("ff000000", None)}
UAV_COLOURS = ["ffb4771f", "ff0e7fff", "ff2ca02c", "ff2827d6", "ffbd6794", "ff4b568c"]


def _coordinates(frame: LocalFrame, points: np.ndarray, absolute: bool = False) -> str:
    geo = frame.to_geodetic(points, amsl=absolute)  # else altitude above the origin = above flat ground
    return " ".join(f"{lon:.8f},{lat:.8f},{alt:.3f}" for lat, lon, alt in geo)


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    el = ET.SubElement(parent, tag, attrib)
    if text is not None:
        el.text = text
    return el


def _style(doc: ET.Element, style_id: str, line: str, fill: str | None) -> None:
    style = _sub(doc, "Style", id=style_id)
    line_style = _sub(style, "LineStyle")
    _sub(line_style, "color", line)
    _sub(line_style, "width", "3" if fill is None else "1.5")
    if fill is not None:
        _sub(_sub(style, "PolyStyle"), "color", fill)


def _placemark(folder: ET.Element, name: str, style: str, description: str = "") -> ET.Element:
    pm = _sub(folder, "Placemark")
    _sub(pm, "name", name)
    if description:
        _sub(pm, "description", description)
    _sub(pm, "styleUrl", f"#{style}")
    return pm


def _polygon(pm: ET.Element, coordinates: str, extrude: bool, holes: tuple[str, ...] = (),
             mode: str = "relativeToGround") -> None:
    poly = _sub(pm, "Polygon")
    _sub(poly, "extrude", "1" if extrude else "0")
    _sub(poly, "altitudeMode", mode if extrude else "clampToGround")
    _sub(_sub(_sub(poly, "outerBoundaryIs"), "LinearRing"), "coordinates", coordinates)
    for hole in holes:
        _sub(_sub(_sub(poly, "innerBoundaryIs"), "LinearRing"), "coordinates", hole)


def _line(pm: ET.Element, coordinates: str, mode: str = "relativeToGround") -> None:
    line = _sub(pm, "LineString")
    _sub(line, "altitudeMode", mode)
    _sub(line, "coordinates", coordinates)


def document(plan: Plan, frame: LocalFrame) -> ET.Element:
    """The KML tree: Folders site (bounds + K obstacles) and paths (centroid + N UAVs)."""
    s = plan.scenario
    root = ET.Element("kml", xmlns=KML_NS)
    doc = _sub(root, "Document")
    _sub(doc, "name", f"thetaplan — {s.name}")
    for style_id, (line, fill) in STYLES.items():
        _style(doc, style_id, line, fill)
    for n, colour in enumerate(UAV_COLOURS):
        _style(doc, f"uav{n + 1}", colour, None)
    absolute = s.terrain is not None  # over a DEM z is above its datum, not above Google Earth's ground
    mode = "absolute" if absolute else "relativeToGround"
    site = _sub(doc, "Folder")
    _sub(site, "name", "site")
    _polygon(_placemark(site, "operation space", "bounds"), _coordinates(frame, bounds_ring(s)), extrude=False)
    for k, ob in enumerate(s.obstacles):
        shape = kind_of(ob).describe(ob)
        pm = _placemark(site, f"obstacle {k}", "obstacle", f"{shape}, top {ob.top} m above ground")
        top = min(ob.top, s.bounds.z[1])  # cut at the ceiling: the SPSO threats are of unlimited height
        outer, *holes = (_coordinates(frame, r, absolute) for r in obstacle_rings(s, k, top))
        _polygon(pm, outer, extrude=True, holes=tuple(holes), mode=mode)
    paths = _sub(doc, "Folder")
    _sub(paths, "name", "paths")
    _line(_placemark(paths, "centroid", "centroid"), _coordinates(frame, plan.centroid, absolute), mode)
    for n, u in enumerate(plan.uavs):
        _line(_placemark(paths, u.name, f"uav{n % len(UAV_COLOURS) + 1}"), _coordinates(frame, u.path, absolute), mode)
    return root


def kml_text(plan: Plan, frame: LocalFrame) -> str:
    tree = ET.ElementTree(document(plan, frame))
    ET.indent(tree)
    text = ET.tostring(tree.getroot(), encoding="unicode", xml_declaration=False)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n"


@register("kml", "KML for Google Earth: site, extruded obstacles, centroid and UAV paths")
def render(plan: Plan, frame: LocalFrame, options: ExportOptions) -> dict[str, str]:
    return {f"{file_stem(plan)}.kml": kml_text(plan, frame)}


KMZ_TIMESTAMP = (1980, 1, 1, 0, 0, 0)  # a fixed date in the zip: the same plan gives the same bytes


@register("kmz", "KMZ: the same KML zipped (doc.kml inside), one file to send or open in Google Earth")
def render_kmz(plan: Plan, frame: LocalFrame, options: ExportOptions) -> dict[str, bytes]:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr(zipfile.ZipInfo("doc.kml", KMZ_TIMESTAMP), kml_text(plan, frame), zipfile.ZIP_DEFLATED)
    return {f"{file_stem(plan)}.kmz": buffer.getvalue()}
