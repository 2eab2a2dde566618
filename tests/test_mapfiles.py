"""Obstacles from map files (GeoJSON, KML, a QGroundControl geofence) and in lat/lon, with files the tests write:
projected to the local frame, planned, certified, exported and shown; bad files exit 2 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from pyproj import Geod
from typer.testing import CliRunner

from thetaplan.cli import app
from thetaplan.diagnose import diagnose
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.load import load_scenario
from thetaplan.site.kinds import Cylinder, Prism
from thetaplan.site.schema import Origin

runner = CliRunner()
ORIGIN = {"lat": -33.87601, "lon": 151.191182, "alt": 0.0}
FRAME = LocalFrame(Origin(**ORIGIN), "NEU")


def lonlat(points) -> list[list[float]]:
    """Local x (north), y (east) metres → [lon, lat] positions."""
    geo = FRAME.to_geodetic(np.c_[np.asarray(points, float), np.zeros(len(points))])
    return geo[:, [1, 0]].tolist()


def block(x0, y0, x1, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]


def feature(ring, **props):
    return {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [lonlat(ring)]}, "properties": props}


BUILDINGS = [  # across the direct line from (20, 20) to (180, 180); heights from "height" or 3 m storeys
    feature(block(60, 40, 90, 75), height=45, name="tower"),
    feature(block(110, 100, 140, 150), height=60),  # reaches the top of the space: a no-fly zone
    feature(block(30, 120, 60, 160), **{"building:levels": 3}),  # 9 m, below the band
]


def site(folder: Path, imports: list[dict], obstacles: list[dict] | None = None, **changes) -> Path:
    data = {
        "name": "city", "origin": ORIGIN, "axes": "NEU",
        "bounds": {"x": [0, 200], "y": [0, 200], "z": [0, 60]},
        "start": [20, 20, 30], "target": [180, 180, 30], "altitude": {"min": 25, "max": 35},
        "formation": {"offsets": [[0, 0, 1], [2, 0, -0.5], [-2, 0, -0.5]], "uav_radius": 0.5},
        "obstacles": obstacles or [], "obstacles_from": imports,
    }
    data.update(changes)
    path = folder / "city.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def geojson(folder: Path, features: list[dict], name: str = "buildings.geojson", **extra) -> Path:
    path = folder / name
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features, **extra}))
    return path


HEIGHTS = {"file": "buildings.geojson", "height": "height", "levels_property": "building:levels", "storey_height": 3.0}


def test_geojson_buildings_become_prisms_in_local_metres(tmp_path):
    geojson(tmp_path, BUILDINGS)
    s = load_scenario(site(tmp_path, [HEIGHTS]))
    assert [type(o) for o in s.obstacles] == [Prism] * 3 and not s.obstacles_from
    assert [o.top for o in s.obstacles] == [45.0, 60.0, 9.0]
    assert s.obstacles[0].name == "buildings.geojson features[0].geometry"
    np.testing.assert_allclose(s.obstacles[0].polygon, block(60, 40, 90, 75), atol=1e-6)  # the round trip
    assert [f.area for f in s.footprints()] == pytest.approx([30 * 35, 30 * 50, 30 * 40], rel=1e-6)
    grown = s.footprints(inflate=2.0)[0]
    assert grown.area == pytest.approx(30 * 35 + 2 * 2 * (30 + 35) + np.pi * 4, rel=1e-3)


def test_geojson_buildings_plan_certify_export_and_show(tmp_path):
    geojson(tmp_path, BUILDINGS)
    scenario = site(tmp_path, [HEIGHTS])
    out = tmp_path / "plan.json"
    result = runner.invoke(app, ["plan", str(scenario), "-o", str(out), "--particles", "40", "--iterations", "60",
                                 "--seed", "0"])
    assert result.exit_code == 0, result.stderr
    plan = json.loads(out.read_text())
    assert plan["feasible"] is True and plan["clearance"] >= 0.5
    assert [o.get("top") for o in plan["site"]["obstacles"]] == [45.0, 60.0, 9.0]  # resolved: no map file needed
    assert runner.invoke(app, ["validate", str(scenario), "--plan", str(out)]).exit_code == 0
    exported = runner.invoke(app, ["export", str(out), "--format", "all", "--out", str(tmp_path / "e")])
    assert exported.exit_code == 0, exported.stderr
    doc = json.loads((tmp_path / "e" / "city.geojson").read_text())
    prisms = [f for f in doc["features"] if f["properties"]["kind"] == "obstacle"]
    assert [f["properties"]["height_m"] for f in prisms] == [45.0, 60.0, 9.0]
    np.testing.assert_allclose(prisms[0]["geometry"]["coordinates"][0][0], BUILDINGS[0]["geometry"]["coordinates"][0][0],
                               atol=1e-8)
    fence = json.loads(next((tmp_path / "e").glob("*.plan")).read_text())["geoFence"]
    assert [p["inclusion"] for p in fence["polygons"]] == [True, False, False, False]  # the site, each building
    assert (tmp_path / "e" / "city.kml").read_text().count("<Polygon>") == 4  # bounds and three buildings
    shown = runner.invoke(app, ["show", str(out), "--out", str(tmp_path / "f"), "--html", str(tmp_path / "v.html")])
    assert shown.exit_code == 0, shown.stderr
    assert len(list((tmp_path / "f").glob("*.png"))) == 4 and "prisms" in (tmp_path / "v.html").read_text()


def test_qgc_geofence_exclusion_circles_and_polygons_import(tmp_path):
    geod = Geod(ellps="WGS84")
    lon, lat, _ = geod.fwd(ORIGIN["lon"], ORIGIN["lat"], 45.0, 100.0 * np.sqrt(2))  # 100 m north, 100 m east
    fence = {"fileType": "Plan", "version": 1, "geoFence": {"version": 2, "circles": [
        {"circle": {"center": [lat, lon], "radius": 12}, "inclusion": False, "version": 1},
        {"circle": {"center": [lat, lon], "radius": 500}, "inclusion": True, "version": 1},  # where one may fly
    ], "polygons": [{"polygon": [p[::-1] for p in lonlat(block(140, 40, 160, 60))[:-1]], "inclusion": False,
                     "version": 1}]}}
    (tmp_path / "fence.plan").write_text(json.dumps(fence))
    s = load_scenario(site(tmp_path, [{"file": "fence.plan"}]))
    circle, polygon = s.obstacles
    assert isinstance(circle, Cylinder) and circle.radius == 12 and circle.height == 60  # the space's top
    np.testing.assert_allclose(circle.center, [100, 100, 0], atol=1e-6)  # aeqd keeps distance and bearing
    assert isinstance(polygon, Prism) and s.footprints()[1].area == pytest.approx(400, rel=1e-6)
    capped = load_scenario(site(tmp_path, [{"file": "fence.plan", "top": 20}]))
    assert [o.top for o in capped.obstacles] == [20, 20]


def test_kml_placemark_polygons_and_points(tmp_path):
    ring = " ".join(f"{x},{y},0" for x, y in lonlat(block(60, 40, 90, 75)))
    (px, py), = lonlat([[150, 50]])
    (tmp_path / "site.kml").write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2"><Document>
 <Placemark><name>hall</name><ExtendedData><Data name="height"><value>18.5</value></Data></ExtendedData>
  <Polygon><outerBoundaryIs><LinearRing><coordinates>{ring}</coordinates></LinearRing></outerBoundaryIs></Polygon>
 </Placemark>
 <Placemark><name>mast</name><Point><coordinates>{px},{py},0</coordinates></Point></Placemark>
</Document></kml>""")
    s = load_scenario(site(tmp_path, [{"file": "site.kml", "height": "height", "top": 30, "radius": 3}]))
    hall, mast = s.obstacles
    assert hall.top == 18.5 and mast.top == 30 and mast.radius == 3  # no property: the fixed top
    np.testing.assert_allclose(mast.center, [150, 50, 0], atol=1e-6)


def test_lat_lon_circles_and_rings_inline(tmp_path):
    lat, lon = FRAME.to_geodetic(np.array([80.0, 120.0, 0.0]))[:2]
    ring = [p[::-1] for p in lonlat(block(140, 40, 160, 60))]
    s = load_scenario(site(tmp_path, [], obstacles=[{"lat": float(lat), "lon": float(lon), "radius": 6, "top": 40},
                                                    {"latlon": ring, "base": 2, "top": 30}]))
    np.testing.assert_allclose(s.obstacles[0].center, [80, 120, 0], atol=1e-6)
    assert s.obstacles[1].base == 2 and s.footprints()[1].area == pytest.approx(400, rel=1e-6)


def bowtie(folder):
    return geojson(folder, [feature([[60, 40], [90, 75], [90, 40], [60, 75], [60, 40]], height=20)])


BAD = [  # (what, writes the files and returns the scenario's changes, text the message must hold)
    ("self-intersecting", lambda f: (bowtie(f), {})[1], "self-intersection"),
    ("unclosed", lambda f: (geojson(f, [{**feature(block(60, 40, 90, 75), height=9), "geometry": {
        "type": "Polygon", "coordinates": [lonlat(block(60, 40, 90, 75))[:-1]]}}]), {})[1], "not closed"),
    ("unknown-crs", lambda f: (geojson(f, BUILDINGS, crs={"type": "name", "properties": {"name": "EPSG:99999"}}),
                               {})[1], "cannot be projected"),
    ("geocentric-crs", lambda f: (geojson(f, BUILDINGS, crs={"type": "name", "properties": {"name": "EPSG:4978"}}),
                                  {})[1], "cannot be projected"),
    ("missing-height", lambda f: (geojson(f, [feature(block(60, 40, 90, 75), name="x")]), {})[1],
     "has no property 'height'"),
    ("outside-bounds", lambda f: (geojson(f, [feature(block(600, 40, 690, 75), height=9)]), {})[1], "outside"),
    ("no-origin", lambda f: (geojson(f, BUILDINGS), {"origin": None})[1], "origin"),
    ("not-a-map", lambda f: ((f / "buildings.geojson").write_text("{not json"), {})[1], "invalid JSON"),
]


@pytest.mark.parametrize("what, make, word", BAD, ids=[b[0] for b in BAD])
def test_bad_map_files_exit_2_with_one_line_naming_the_file(tmp_path, what, make, word):
    changes = make(tmp_path)
    scenario = site(tmp_path, [HEIGHTS], **{k: v for k, v in changes.items() if v is not None})
    if changes.get("origin", ...) is None:
        data = yaml.safe_load(scenario.read_text())
        del data["origin"]
        scenario.write_text(yaml.safe_dump(data))
    before = sorted(tmp_path.iterdir())
    result = runner.invoke(app, ["plan", str(scenario), "-o", str(tmp_path / "p.json")])
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1, result.stderr
    assert "buildings.geojson" in lines[0] and word.lower() in lines[0].lower(), lines[0]
    assert sorted(tmp_path.iterdir()) == before


def test_dropping_features_outside_the_bounds(tmp_path):
    geojson(tmp_path, BUILDINGS + [feature(block(600, 40, 690, 75), height=9)])
    s = load_scenario(site(tmp_path, [{**HEIGHTS, "outside": "drop"}]))
    assert len(s.obstacles) == 3


def test_inline_prism_validity_is_checked(tmp_path):
    bad = site(tmp_path, [], obstacles=[{"polygon": [[60, 40], [90, 75], [90, 40], [60, 75]], "top": 20}])
    result = runner.invoke(app, ["validate", str(bad)])
    assert result.exit_code == 2 and "obstacles[0].polygon" in result.stderr and "Self-intersection" in result.stderr
    unknown = site(tmp_path, [], obstacles=[{"corner": [1, 2], "top": 20}])
    result = runner.invoke(app, ["validate", str(unknown)])
    assert result.exit_code == 2 and "obstacles[0]: expected a cylinder" in result.stderr


def test_endpoints_in_or_beside_a_prism(tmp_path):
    inside = site(tmp_path, [], obstacles=[{"polygon": block(10, 10, 30, 30), "top": 40}])
    result = runner.invoke(app, ["validate", str(inside)])
    assert result.exit_code == 2 and "start" in result.stderr and "inside obstacles[0]" in result.stderr
    # UAV 2 starts at (22, 20, 29.5): 0.3 m from the footprint's face x = 22.3, within uav_radius 0.5
    beside = site(tmp_path, [], obstacles=[{"polygon": block(22.3, 15, 40, 25), "top": 40}])
    findings = diagnose(load_scenario(beside))
    assert [(f.severity, f.field) for f in findings] == [("certain", "start"), ("doubtful", "start")]
    assert "UAV 2" in findings[0].problem and "within uav_radius 0.5 m of obstacles[0]" in findings[0].problem


# --- buildings over a DEM: each footprint stands on the ground (base: ground) ---

def dem_site(folder: Path, heights, nodata=None) -> Path:
    """A 100 m square over a 10 × 10 DEM of 10 m pixels (local (0, 0) its lower-left corner, ENU), band 10..30 m
    above the ground, and one building of 60 m standing on the ground over x 40..60, y 35..65."""
    from pyproj import Transformer
    from test_terrain import NORTH, WEST, write_dem

    write_dem(folder / "slope.tif", heights, nodata=nodata)
    to_lonlat = Transformer.from_crs("EPSG:32633", "EPSG:4326", always_xy=True)
    south = NORTH - 100.0
    lon0, lat0 = to_lonlat.transform(WEST, south)
    ring = [list(to_lonlat.transform(WEST + x, south + y)) for x, y in block(40, 35, 60, 65)]
    geojson(folder, [{"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
                      "properties": {"height": 60}}])
    data = {
        "name": "hill", "origin": {"lat": lat0, "lon": lon0, "alt": 0.0}, "axes": "ENU",
        "bounds": {"x": [0, 100], "y": [0, 100], "z": [0, 200]}, "start": [10, 10, 20], "target": [88, 88, 20],
        "altitude": {"min": 10, "max": 30, "reference": "ground"}, "terrain": {"dem": "slope.tif"},
        "formation": {"offsets": [[2, 0, 1], [-2, 0, -1]], "uav_radius": 0.5},
        "obstacles_from": [{"file": "buildings.geojson", "height": "height", "base": "ground"}],
    }
    path = folder / "hill.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_geojson_buildings_on_a_dem_plan_certify_export_and_show(tmp_path):
    from test_terrain import slope_heights

    scenario = dem_site(tmp_path, slope_heights())  # h = 3·column + 2·row
    (hall,) = load_scenario(scenario).obstacles
    # sample (column c, row r from the top) stands at x = 10c + 5, y = 95 − 10r: x 40..60 m, y 35..65 m lie within
    # columns 3..6 and rows 3..6, ground 3·3 + 2·3 = 15 to 3·6 + 2·6 = 30 (the surface itself: 16.5 to 28.5);
    # the prism runs from the lowest to 60 m above the highest
    assert (hall.base, hall.top) == pytest.approx((15.0, 90.0))
    out = tmp_path / "plan.json"
    result = runner.invoke(app, ["plan", str(scenario), "-o", str(out), "--particles", "30", "--iterations", "40"])
    assert result.exit_code == 0, result.stderr
    assert json.loads(out.read_text())["feasible"] is True
    assert runner.invoke(app, ["export", str(out), "--format", "geojson", "--out", str(tmp_path / "e")]).exit_code == 0
    assert runner.invoke(app, ["show", str(out), "--html", str(tmp_path / "v.html")]).exit_code == 0


def test_a_building_on_unknown_ground_is_refused(tmp_path):
    from test_terrain import slope_heights

    heights = slope_heights()
    heights[5, 4] = -9999.0  # under the building
    scenario = dem_site(tmp_path, heights, nodata=-9999.0)
    result = runner.invoke(app, ["validate", str(scenario)])
    assert result.exit_code == 2 and "buildings.geojson" in result.stderr and "unknown ground" in result.stderr


def test_a_map_file_with_too_many_features_is_refused(tmp_path, monkeypatch):
    import thetaplan.site.mapfiles as mapfiles

    monkeypatch.setattr(mapfiles, "MAX_FEATURES", 2)
    geojson(tmp_path, BUILDINGS)
    result = runner.invoke(app, ["validate", str(site(tmp_path, [HEIGHTS]))])
    assert result.exit_code == 2 and "buildings.geojson: holds 3 obstacles, more than 2" in result.stderr


def test_multipolygons_points_and_holes(tmp_path):
    courtyard = {"type": "Feature", "properties": {"height": 12}, "geometry": {"type": "Polygon", "coordinates": [
        lonlat(block(60, 40, 90, 75)), lonlat(block(70, 50, 80, 60))[::-1]]}}
    pair = {"type": "Feature", "properties": {"height": 20}, "geometry": {"type": "MultiPolygon", "coordinates": [
        [lonlat(block(110, 100, 120, 110))], [lonlat(block(130, 100, 140, 110))]]}}
    mast = {"type": "Feature", "properties": {"height": 35}, "geometry": {"type": "Point",
                                                                          "coordinates": lonlat([[150, 50]])[0]}}
    geojson(tmp_path, [courtyard, pair, mast])
    s = load_scenario(site(tmp_path, [{"file": "buildings.geojson", "height": "height", "radius": 2.5}]))
    assert [type(o).__name__ for o in s.obstacles] == ["Prism", "Prism", "Prism", "Cylinder"]
    assert s.footprints()[0].area == pytest.approx(30 * 35 - 10 * 10, rel=1e-6)  # the courtyard is open
    assert s.obstacles[2].name == "buildings.geojson features[1].geometry.coordinates[1]"
    assert s.obstacles[3].radius == 2.5 and s.obstacles[3].height == 35


def test_a_wall_of_buildings_is_found_before_planning(tmp_path):
    wall = [{"polygon": block(90, 0, 110, 100)[:-1], "top": 60}, {"polygon": block(90, 100, 110, 200)[:-1], "top": 60}]
    findings = diagnose(load_scenario(site(tmp_path, [], obstacles=wall)))
    assert [(f.severity, f.field) for f in findings] == [("certain", "obstacles")]
    assert "obstacles [0, 1] form a wall" in findings[0].problem
    gap = [{"polygon": block(90, 0, 110, 95)[:-1], "top": 60}, {"polygon": block(90, 105, 110, 200)[:-1], "top": 60}]
    assert diagnose(load_scenario(site(tmp_path, [], obstacles=gap))) == []  # 10 m open, the formation is 4 m wide
    narrow = [{"polygon": block(90, 0, 110, 99)[:-1], "top": 60}, {"polygon": block(90, 101, 110, 200)[:-1], "top": 60}]
    assert [f.severity for f in diagnose(load_scenario(site(tmp_path, [], obstacles=narrow)))] == ["doubtful"]
