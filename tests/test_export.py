import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pymavlink import mavwp
from typer.testing import CliRunner

from thetaplan.cli import app
from thetaplan.cost import path_length
from thetaplan.errors import InputError
from thetaplan.export import FORMATS, ExportOptions, export, parse_formats, render
from thetaplan.mission import uav_missions, uav_speeds
from thetaplan.planner import PlannerSettings
from thetaplan.plans import make_plan
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.load import parse_scenario

# A hand-made centroid path around the bridge's obstacles (checked feasible in the fixture).
DETOUR = np.array([[40, 8, 30], [40, 30, 30], [36, 60, 30], [45, 100, 32], [64, 108, 34]], dtype=float)
STRAIGHT = np.array([[40, 8, 30], [64, 108, 34]], dtype=float)  # through the tower and the pylon


def make(scenario, centroid):
    settings = PlannerSettings.resolve(scenario)
    return make_plan(scenario, settings, centroid, np.array([10.0, 5.0]), 2, 0.0, "max_iterations")


@pytest.fixture(scope="module")
def detour(bridge):
    p = make(bridge, DETOUR)
    assert p.feasible, p.certificate.describe([u.name for u in p.uavs])
    return p


@pytest.fixture(scope="module")
def written(detour, tmp_path_factory):
    out = tmp_path_factory.mktemp("mission")
    return out, export(detour, list(FORMATS), out)


def _files(written, suffix):
    out, paths = written
    return sorted(p for p in paths if p.suffix == suffix)


def test_all_formats_write_the_expected_files(written, detour):
    out, paths = written
    names = sorted(p.name for p in paths)
    uavs = [u.name for u in detour.uavs]
    expected = [f"bridge-{u}.{ext}" for u in uavs for ext in ("csv", "parm", "plan", "waypoints")]
    assert names == sorted(expected + ["bridge.geojson", "bridge.kml", "bridge.kmz"])
    assert not list(out.glob(".*.tmp"))


def test_waypoints_load_in_pymavlink_and_match_the_paths(written, detour, bridge):
    frame = LocalFrame.of(bridge)
    speeds = uav_speeds(np.stack([u.path for u in detour.uavs]), ExportOptions().speed)
    for path, uav, speed in zip(_files(written, ".waypoints"), detour.uavs, speeds):
        loader = mavwp.MAVWPLoader()
        L = len(uav.path)
        # home, take-off, speed, the first node and a NAV_DELAY there, the rest, back (the default end), land
        assert loader.load(str(path)) == 1 + 1 + 1 + 1 + L + (L - 1) + 1
        items = loader.wpoints
        assert [w.seq for w in items] == list(range(len(items)))
        assert [w.command for w in items] == [16, 22, 178, 16, 93] + [16] * (2 * L - 2) + [21]
        assert [w.frame for w in items] == [0, 3, 2, 3, 2] + [3] * (2 * L - 2) + [3]
        assert all(w.autocontinue == 1 for w in items)
        assert [w.current for w in items] == [1] + [0] * (len(items) - 1)
        home, takeoff, change_speed = items[:3]
        np.testing.assert_allclose(frame.to_local([home.x, home.y, home.z], amsl=True), [*uav.path[0, :2], 0], atol=0.01)
        assert takeoff.z == pytest.approx(uav.path[0, 2], abs=1e-6)
        assert (change_speed.param1, change_speed.param2, change_speed.param3) == (1, pytest.approx(speed, abs=1e-6), -1)
        geo = np.array([[w.x, w.y, w.z] for w in items[3:4] + items[5 : 4 + L]])
        np.testing.assert_allclose(frame.to_local(geo), uav.path, atol=0.01)
        np.testing.assert_allclose(geo[:, 2], uav.path[:, 2], atol=1e-6)
        back = np.array([[w.x, w.y, w.z] for w in items[4 + L:]])
        np.testing.assert_allclose(frame.to_local(back), [*uav.path[-2::-1], [*uav.path[0, :2], 0]], atol=0.01)


def test_waypoints_read_like_qgroundcontrol(written):
    for path in _files(written, ".waypoints"):
        raw = path.read_bytes()
        lines = raw.decode().split("\n")
        assert lines[0] == "QGC WPL 110" and lines[-1] == ""
        assert "\r" not in raw.decode() and " " not in "".join(lines[1:])
        for index, line in enumerate(lines[1:-1]):
            fields = line.split("\t")
            assert len(fields) == 12, line
            assert int(fields[0]) == index
            assert all(f == f.strip() and f for f in fields)
            [float(f) for f in fields]  # every field is a number
            assert all(len(f.split(".")[1]) == 8 for f in fields[8:10]), "lat/lon need 8 decimals"


def test_speeds_make_paths_of_different_length_arrive_together(bridge):
    data = bridge.model_dump(mode="json")
    data["formation"]["orientation"] = "heading"
    turning = make(parse_scenario(data), DETOUR)
    paths = np.stack([u.path for u in turning.uavs])
    lengths = np.linalg.norm(np.diff(paths[..., :2], axis=1), axis=2).sum(axis=1)  # horizontal, as WPNAV_SPEED
    assert np.ptp(lengths) > 0.5  # the case this is about
    speeds = uav_speeds(paths, 4.0)
    assert speeds.max() == pytest.approx(4.0)
    np.testing.assert_allclose(lengths / speeds, lengths.max() / 4.0)


def test_end_land_lands_at_the_target(detour, bridge):
    files = render(detour, ["waypoints"], ExportOptions(end="land"))
    frame = LocalFrame.of(bridge)
    for text, uav in zip(files.values(), detour.uavs):
        last = text.splitlines()[-1].split("\t")
        assert (last[2], last[3], last[-1]) == ("3", "21", "1")
        np.testing.assert_allclose(frame.to_local([float(last[8]), float(last[9]), float(last[10])]),
                                   [*uav.path[-1, :2], 0.0], atol=0.01)


def _strict_json(path):
    def no_constant(name):
        raise AssertionError(f"{path.name}: {name} is not JSON")

    return json.loads(path.read_text(), parse_constant=no_constant)


def test_qgc_plan_json(written, detour, bridge):
    frame = LocalFrame.of(bridge)
    for path, uav in zip(_files(written, ".plan"), detour.uavs):
        doc = _strict_json(path)
        assert (doc["fileType"], doc["version"]) == ("Plan", 1)
        assert set(doc) == {"fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints", "thetaplan"}
        mission = doc["mission"]
        assert (mission["version"], mission["firmwareType"], mission["vehicleType"]) == (2, 3, 2)
        assert mission["cruiseSpeed"] > 0 and mission["hoverSpeed"] > 0
        assert len(mission["plannedHomePosition"]) == 3
        items = mission["items"]
        L = len(uav.path)
        assert [i["command"] for i in items] == [22, 178, 16, 93] + [16] * (2 * L - 2) + [21]
        assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
        for item in items:
            assert item["type"] == "SimpleItem" and item["autoContinue"] is True
            assert len(item["params"]) == 7 and all(isinstance(p, (int, float)) for p in item["params"])
            assert item["AMSLAltAboveTerrain"] is None and item["AltitudeMode"] == 1
            assert item["Altitude"] == item["params"][6]
        geo = np.array([i["params"][4:] for i in items[2:3] + items[4:3 + L]])
        np.testing.assert_allclose(frame.to_local(geo), uav.path, atol=0.01)
        assert len(doc["geoFence"]["polygons"][0]["polygon"]) == 4


def test_geojson_features(written, detour, bridge):
    doc = _strict_json(_files(written, ".geojson")[0])
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    K, N = len(bridge.obstacles), len(detour.uavs)
    assert kinds == ["bounds"] + ["obstacle"] * K + ["centroid"] + ["uav"] * N
    frame = LocalFrame.of(bridge)
    for feature, path in zip(doc["features"][K + 1 :], [detour.centroid] + [u.path for u in detour.uavs]):
        lon_lat_alt = np.array(feature["geometry"]["coordinates"])
        assert feature["geometry"]["type"] == "LineString" and lon_lat_alt.shape == (len(path), 3)
        np.testing.assert_allclose(frame.to_local(lon_lat_alt[:, [1, 0, 2]], amsl=True), path, atol=0.01)
    tower = doc["features"][1]
    assert tower["properties"]["radius_m"] == 5 and tower["properties"]["height_m"] == 40
    ring = np.array(tower["geometry"]["coordinates"][0])
    assert np.array_equal(ring[0], ring[-1])
    centre = frame.to_local(np.array([[lat, lon, 0] for lon, lat in ring]))[:, :2] - [48, 40]
    np.testing.assert_allclose(np.hypot(*centre.T), 5, atol=0.01)


def test_kml_parses_with_site_and_paths(written, detour, bridge):
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.parse(_files(written, ".kml")[0]).getroot()
    placemarks = root.findall(".//k:Placemark", ns)
    assert len(placemarks) == 1 + len(bridge.obstacles) + 1 + len(detour.uavs)
    lines = root.findall(".//k:LineString", ns)
    assert len(lines) == 1 + len(detour.uavs)
    assert all(line.find("k:altitudeMode", ns).text == "relativeToGround" for line in lines)
    extruded = [p for p in root.findall(".//k:Polygon", ns) if p.find("k:extrude", ns).text == "1"]
    assert len(extruded) == len(bridge.obstacles)
    first = lines[1].find("k:coordinates", ns).text.split()[0].split(",")
    assert float(first[2]) == pytest.approx(detour.uavs[0].path[0, 2])


def test_csv_rows(written, detour):
    for path, uav in zip(_files(written, ".csv"), detour.uavs):
        lines = path.read_text().splitlines()
        assert lines[0] == "seq,time_s,x_m,y_m,z_m,lat_deg,lon_deg,alt_amsl_m"
        values = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
        np.testing.assert_allclose(values[:, 2:5], uav.path, atol=1e-4)
        assert np.array_equal(values[:, 0], np.arange(len(uav.path)))
    # the times are those of the missions (the firmware's S-curves): all arriving together, later than at constant
    # speed (they accelerate from the first node and slow down at its corners), and as the mission model times them
    speeds = uav_speeds(np.stack([u.path for u in detour.uavs]), ExportOptions().speed)
    ends = [float(p.read_text().splitlines()[-1].split(",")[1]) for p in _files(written, ".csv")]
    horizontal = path_length(np.stack([u.path for u in detour.uavs])[..., :2])  # the autopilots' speed is horizontal
    assert np.all(np.array(ends) > horizontal / speeds + 1)
    assert max(speeds) == ExportOptions().speed and ends == pytest.approx([ends[0]] * len(ends), abs=1e-3)
    flown = uav_missions(detour.names, detour.paths, ExportOptions())[0]
    path_legs = [leg.duration for leg in flown.legs if leg.kind == "path"][: len(detour.uavs[0].path) - 1]
    assert ends[0] == pytest.approx(sum(path_legs), abs=1e-3)


def test_kmz_is_the_kml_zipped_as_doc_kml(written):
    import zipfile

    with zipfile.ZipFile(_files(written, ".kmz")[0]) as archive:
        assert archive.namelist() == ["doc.kml"]
        assert archive.read("doc.kml").decode() == _files(written, ".kml")[0].read_text()


def test_no_origin_refuses_geographic_formats_but_csv_gives_xyz(detour):
    local = make(detour.scenario.model_copy(update={"origin": None}), DETOUR)
    with pytest.raises(InputError, match="origin"):
        render(local, ["waypoints"], source="plan.json: site")
    tables = render(local, ["csv"])
    assert len(tables) == 3 and all(t.splitlines()[0] == "seq,time_s,x_m,y_m,z_m" for t in tables.values())


def test_parse_formats():
    assert parse_formats("all") == ["waypoints", "plan", "geojson", "kml", "kmz", "csv", "parm"]
    assert parse_formats("csv, kml") == ["csv", "kml"]
    with pytest.raises(InputError, match="^format: ") as info:
        parse_formats("shapefile")
    # the library names its argument; the command line shows it as its option
    assert info.value.line(as_option=True).startswith("--format: unknown format")


def test_cli_refuses_an_infeasible_plan_unless_forced(bridge, tmp_path):
    plan_file = make(bridge, STRAIGHT).write(tmp_path / "plan.json")
    runner = CliRunner()
    refused = runner.invoke(app, ["export", str(plan_file), "--format", "waypoints", "--out", str(tmp_path / "m")])
    assert refused.exit_code == 3 and "NOT collision-free" in refused.output
    assert not (tmp_path / "m").exists()
    forced = runner.invoke(app, ["export", str(plan_file), "--format", "csv", "--out", str(tmp_path / "m"), "--force"])
    assert forced.exit_code == 0
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == ["bridge-uav1.csv", "bridge-uav2.csv", "bridge-uav3.csv"]


def test_cli_export_prints_the_files(detour, tmp_path):
    plan_file = detour.write(tmp_path / "plan.json")
    result = CliRunner().invoke(app, ["export", str(plan_file), "--format", "waypoints", "--out", str(tmp_path / "m"),
                                      "--end", "land", "--speed", "3"])
    assert result.exit_code == 0, result.output
    assert result.stdout.split() == [str(tmp_path / "m" / f"bridge-uav{n}.waypoints") for n in (1, 2, 3)]
    assert "certified against the site stored in the plan file only" in result.stderr
    bad = CliRunner().invoke(app, ["export", str(plan_file), "--end", "hover", "--out", str(tmp_path / "n")])
    assert bad.exit_code == 2 and "--end" in bad.output and not (tmp_path / "n").exists()


def test_cli_export_without_origin_names_the_field(detour, tmp_path):
    local = make(detour.scenario.model_copy(update={"origin": None}), DETOUR)
    plan_file = local.write(tmp_path / "plan.json")
    runner = CliRunner()
    result = runner.invoke(app, ["export", str(plan_file), "--format", "all", "--out", str(tmp_path / "m")])
    assert result.exit_code == 2 and "site: origin:" in result.output and not (tmp_path / "m").exists()
    ok = runner.invoke(app, ["export", str(plan_file), "--format", "csv", "--out", str(tmp_path / "m")])
    assert ok.exit_code == 0
    (tmp_path / "file").write_text("")
    clash = runner.invoke(app, ["export", str(plan_file), "--format", "csv", "--out", str(tmp_path / "file")])
    assert clash.exit_code == 2 and "--out: is a file" in clash.output
