"""Issue 20 item 7: no feature of a map file disappears unseen. A KML or GeoJSON line (a power line) is refused, or
imported as a curtain to the ground when the entry gives ``line_radius``; a Model, a track, a bare ring, an unknown
element, a Placemark with no geometry, a NetworkLink or overlay, a GeoJSON collection or multipoint, a QGC fence that
is not a list or whose inclusion is not a boolean: each is refused with one line naming the file, the feature and
what to do. An inclusion fence is checked against the bounds, not skipped."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from test_mapfiles import block, lonlat, site
from thetaplan.cli import app
from thetaplan.errors import InputError
from thetaplan.site.kinds import Cylinder, Prism
from thetaplan.site.load import load_scenario

runner = CliRunner()
HALL = " ".join(f"{x},{y},0" for x, y in lonlat(block(60, 40, 90, 75)))
LINE = " ".join(f"{x},{y},39" for x, y in lonlat([[-20, 100], [220, 100]]))  # a power line across the site, 39 m
(PX, PY), = lonlat([[150, 50]])
POLYGON = (f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{HALL}</coordinates></LinearRing>"
           "</outerBoundaryIs></Polygon>")
POINT = f"<Point><coordinates>{PX},{PY},0</coordinates></Point>"


def kml(*placemarks: str, extra: str = "") -> str:
    marks = "".join(f"<Placemark><name>p{i}</name><ExtendedData><Data name='h'><value>20</value></Data></ExtendedData>"
                    f"{body}</Placemark>" for i, body in enumerate(placemarks))
    return (f'<?xml version="1.0" encoding="UTF-8"?><kml xmlns="http://www.opengis.net/kml/2.2" '
            f'xmlns:gx="http://www.google.com/kml/ext/2.2"><Document>{marks}{extra}</Document></kml>')


def load_kml(tmp_path, text: str, **entry):
    (tmp_path / "map.kml").write_text(text)
    return load_scenario(site(tmp_path, [{"file": "map.kml", "height": "h", "radius": 2, **entry}]))


def one_line(tmp_path, text: str, name: str) -> str:
    (tmp_path / name).write_text(text)
    result = runner.invoke(app, ["validate", str(site(tmp_path, [{"file": name, "height": "h", "radius": 2}]))])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in result.output
    return lines[0]


def test_a_kml_power_line_is_refused_not_dropped(tmp_path):
    # before: the LineString was skipped and the plan flew under the 39 m line at 28-31 m
    line = one_line(tmp_path, kml(POLYGON, f"<LineString><coordinates>{LINE}</coordinates></LineString>"), "map.kml")
    assert "map.kml" in line and "Placemark[1].LineString[0]" in line and "power line" in line
    assert "line_radius" in line and "curtain" in line


@pytest.mark.parametrize("body, where, why", [
    ("<Model><Location><longitude>151.19</longitude><latitude>-33.87</latitude></Location></Model>",
     "Placemark[1].Model", "3-D model"),
    ("<gx:Track><when>2020-01-01T00:00:00Z</when></gx:Track>", "Placemark[1].Track", "a track"),
    (f"<LinearRing><coordinates>{HALL}</coordinates></LinearRing>", "Placemark[1].LinearRing", "bare ring"),
    ("<Cylinder><radius>4</radius></Cylinder>", "Placemark[1].Cylinder", "not an obstacle kind"),
    ("", "Placemark[1]", "has no geometry"),
    (f"<MultiGeometry>{POLYGON}<LineString><coordinates>{LINE}</coordinates></LineString></MultiGeometry>",
     "Placemark[1].LineString[0]", "power line"),
])
def test_every_kml_geometry_but_polygon_and_point_is_refused(tmp_path, body, where, why):
    with pytest.raises(InputError, match=why) as err:
        load_kml(tmp_path, kml(POLYGON, body))
    assert err.value.field == where and str(err.value.source).endswith("map.kml")


@pytest.mark.parametrize("element", ["NetworkLink", "GroundOverlay", "ScreenOverlay", "PhotoOverlay"])
def test_kml_features_other_than_placemarks_are_refused(tmp_path, element):
    with pytest.raises(InputError, match="is refused") as err:
        load_kml(tmp_path, kml(POLYGON, extra=f"<{element}><name>x</name></{element}>"))
    assert err.value.field == f"{element}[0]"


def test_kml_multigeometry_polygon_and_point_both_import(tmp_path):
    s = load_kml(tmp_path, kml(f"<MultiGeometry>{POLYGON}{POINT}</MultiGeometry>"))
    kinds = sorted(type(o).__name__ for o in s.obstacles)
    assert kinds == ["Cylinder", "Prism"]
    prism = next(o for o in s.obstacles if isinstance(o, Prism))
    circle = next(o for o in s.obstacles if isinstance(o, Cylinder))
    assert prism.top == 20 and circle.radius == 2 and circle.height == 20


@pytest.mark.parametrize("geometry, where, why", [
    ({"type": "LineString", "coordinates": lonlat([[10, 100], [190, 100]])}, "features[0].geometry", "line_radius"),
    ({"type": "MultiLineString", "coordinates": [lonlat([[10, 100], [190, 100]])]},
     "features[0].geometry.coordinates[0]", "power line"),
    ({"type": "GeometryCollection", "geometries": []}, "features[0].geometry.type", "its own feature"),
    ({"type": "MultiPoint", "coordinates": [[151.19, -33.876]]}, "features[0].geometry.type", "its own Point"),
    ({"type": "Cone", "coordinates": []}, "features[0].geometry.type", "not an obstacle kind"),
])
def test_geojson_geometries_thetaplan_cannot_import_are_refused(tmp_path, geometry, where, why):
    doc = {"type": "FeatureCollection",
           "features": [{"type": "Feature", "properties": {"h": 10}, "geometry": geometry}]}
    line = one_line(tmp_path, json.dumps(doc), "map.geojson")
    assert "map.geojson" in line and f"{where}:" in line and why in line


def qgc(circles, polygons) -> str:
    return json.dumps({"fileType": "Plan", "version": 1, "geoFence": {"version": 2, "circles": circles,
                                                                      "polygons": polygons}})


def circle(x, y, radius, inclusion):
    (lon, lat), = lonlat([[x, y]])
    return {"circle": {"center": [lat, lon], "radius": radius}, "inclusion": inclusion, "version": 1}


@pytest.mark.parametrize("fence, where", [
    ({"circles": 5, "polygons": []}, "geoFence.circles"),
    ({"circles": [], "polygons": 7}, "geoFence.polygons"),
    ({"circles": [], "polygons": ["x"]}, "geoFence.polygons[0]"),
])
def test_a_qgc_fence_that_is_not_a_list_is_refused(tmp_path, fence, where):
    text = json.dumps({"fileType": "Plan", "version": 1, "geoFence": {"version": 2, **fence}})
    assert where in one_line(tmp_path, text, "fence.plan")


def test_a_qgc_fence_inclusion_must_be_a_boolean(tmp_path):
    line = one_line(tmp_path, qgc([circle(100, 100, 12, "false")], []), "fence.plan")
    assert "geoFence.circles[0].inclusion" in line and "true or false" in line


def test_an_inclusion_fence_is_checked_against_the_bounds(tmp_path):
    # the bounds are 200 × 200 m: a 150 m circle about their centre leaves their corners (141 m away) inside, a
    # 120 m one does not: the autopilot would breach it, so it is refused rather than skipped
    ok = qgc([circle(100, 100, 12, False), circle(100, 100, 150, True)], [])
    (tmp_path / "fence.plan").write_text(ok)
    s = load_scenario(site(tmp_path, [{"file": "fence.plan"}]))
    assert len(s.obstacles) == 1 and s.obstacles[0].radius == 12
    line = one_line(tmp_path, qgc([circle(100, 100, 12, False), circle(100, 100, 120, True)], []), "fence.plan")
    assert "geoFence.circles[1]" in line and "inclusion fence" in line and "bounds" in line
    inside = [p[::-1] for p in lonlat(block(10, 10, 190, 190))[:-1]]
    line = one_line(tmp_path, qgc([circle(100, 100, 12, False)], [{"polygon": inside, "inclusion": True,
                                                                   "version": 1}]), "fence.plan")
    assert "geoFence.polygons[0]" in line and "inclusion fence" in line


def test_a_power_line_with_line_radius_is_a_curtain_the_plan_flies_over(tmp_path):
    # The power line, 39 m high across the whole site (band 25-35 m): imported as a curtain (a prism of the
    # line grown by line_radius = 3 m, down to the ground), the default plan crosses it above 39 m + r_Q, which is
    # checked independently: every point of every UAV leg (sampled every 0.05 m) within 3 + r_Q m of the line
    # horizontally is at least 39 + r_Q high.
    import numpy as np
    import shapely

    from thetaplan.formation import uav_paths
    from thetaplan.planner import plan

    s = load_kml(tmp_path, kml(f"<LineString><coordinates>{LINE}</coordinates></LineString>"), line_radius=3)
    (curtain,) = s.obstacles
    assert isinstance(curtain, Prism) and curtain.base == 0 and curtain.top == 20  # property h = 20 m
    s = load_kml(tmp_path, kml(f"<LineString><coordinates>{LINE}</coordinates></LineString>").replace(
        "<value>20</value>", "<value>39</value>"), line_radius=3)
    footprint = s.footprints()[0]
    wire = shapely.LineString([[-20, 100], [220, 100]])
    assert footprint.buffer(1e-6).contains(wire.buffer(3.0, quad_segs=256))  # holds the corridor (1 µm: projection)
    made = plan(s, seed=0, particles=30, iterations=60)
    assert made.feasible
    r_q = s.formation.uav_radius
    for path in uav_paths(made.centroid, s.offsets, s.formation.orientation):
        for a, b in zip(path[:-1], path[1:]):
            t = np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(b - a) / 0.05) + 1))[:, None]
            points = a + t * (b - a)
            near = shapely.distance(shapely.points(points[:, :2]), wire) < 3.0 + r_q
            assert np.all(points[near, 2] >= 39.0 + r_q - 1e-9)
