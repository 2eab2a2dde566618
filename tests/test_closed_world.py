"""Issue #20, mission side: the certificate's closed world. Each false certificate of the issue (home altitude,
terrain frame, the turn at a waypoint, vertical legs over terrain) and a sibling of each is refused or modelled,
never certified while it collides; each collision is recomputed here with the test's own geometry (numpy by hand,
not thetaplan's functions). The strict parser's cases exit 2 with one line."""

import json

import numpy as np
import pytest
import rasterio
import yaml
from rasterio.transform import Affine
from typer.testing import CliRunner

from thetaplan.cli import app
from thetaplan.errors import NotCertifiable
from thetaplan.site.geodesy import LocalFrame
from thetaplan.mission import (
    ARDUPILOT, CMD_DO_CHANGE_SPEED, CMD_NAV_LAND, CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, PX4, Item, MissionSpec,
    certify_missions, fly,
)
from thetaplan.site.load import load_scenario, parse_scenario

TAB = "\t"
ORIGIN = {"lat": -33.87601, "lon": 151.191182, "alt": 0.0}
FAR = {"center": [90, 10, 0], "radius": 2, "height": 10}  # away from every mission here
WALL = {"polygon": [[0, 70], [101, 70], [101, 72], [0, 72]], "top": 20}  # the 20 m wall across the site


def site_file(tmp_path, obstacles, **changes):
    data = {"name": "cw", "origin": ORIGIN, "axes": "NEU", "bounds": {"x": [0, 101], "y": [0, 141], "z": [0, 60]},
            "start": [40, 8, 30], "target": [64, 108, 34], "altitude": {"min": 20, "max": 40},
            "formation": {"offsets": [[0, 0, 0]], "uav_radius": 0.5}, "obstacles": obstacles, **changes}
    path = tmp_path / "site.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def waypoints_text(frame, home, rows):
    """A QGC WPL 110 file: ``home`` local (x, y, z AMSL-over-origin), rows of (command, frame, params1-4, local
    position or None)."""
    lines = ["QGC WPL 110"]
    lat, lon, alt = frame.to_geodetic(np.array(home, dtype=float))
    lines.append(TAB.join(["0", "1", "0", "16", "0", "0", "0", "0", f"{lat:.8f}", f"{lon:.8f}", f"{alt:.3f}", "1"]))
    for i, (command, mav_frame, params, position) in enumerate(rows, start=1):
        la, lo, al = (0.0, 0.0, 0.0) if position is None else frame.to_geodetic(np.array(position, dtype=float))
        if position is not None and mav_frame == 3:
            al = position[2]
        fields = [str(i), "0", str(mav_frame), str(command), *(f"{p:g}" for p in params), f"{la:.8f}", f"{lo:.8f}",
                  f"{al:.3f}", "1"]
        lines.append(TAB.join(fields))
    return "\n".join(lines) + "\n"


def validate(*args):
    return CliRunner().invoke(app, ["validate", *map(str, args)])


def one_line(result):
    return " ".join(result.output.split())


def crossing_rows(z):
    """Take-off at (40, 8) to ``z`` above home, then north-east across the wall line y = 71 at ``z``."""
    return [(CMD_NAV_TAKEOFF, 3, (0, 0, 0, 0), (40, 8, z)), (CMD_DO_CHANGE_SPEED, 2, (1, 5, -1, 0), None),
            (CMD_NAV_WAYPOINT, 3, (0, 0, 0, 0), (40, 8, z)), (CMD_NAV_WAYPOINT, 3, (0, 0, 0, 0), (40, 130, z)),
            (CMD_NAV_LAND, 3, (0, 0, 0, 0), (40, 130, 0))]


# --- case 1: home altitude ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("raised", [20.0, -5.0])  # the home raised 20 m; a sibling: home below the ground
def test_a_home_off_the_ground_is_not_certifiable(tmp_path, raised):
    site = site_file(tmp_path, [WALL])
    frame = LocalFrame.of(load_scenario(site))
    # The file's relative altitudes (10 m) read from its raised home would be 30 m: above the 20 m wall.
    path = tmp_path / "raised.waypoints"
    path.write_text(waypoints_text(frame, (40, 8, raised), crossing_rows(10)))
    # Flown from the real home (the ground, z = 0), the leg crosses the wall's line y = 71 at 10 m, below its
    # 20 m top + uav_radius, and x = 40 lies inside the wall's 0..101 m span: a collision.
    z_flown, top, x = 0.0 + 10, 20 + 0.5, 40
    assert z_flown < top and 0 <= x <= 101
    result = validate(site, "--mission", path)
    assert result.exit_code == 3, result.output
    assert "line 2 (home): home altitude" in one_line(result) and "off the ground" in one_line(result)


def test_relative_altitudes_are_flown_from_the_ground_home(tmp_path):
    site = site_file(tmp_path, [WALL])
    frame = LocalFrame.of(load_scenario(site))
    low, high = tmp_path / "low.waypoints", tmp_path / "high.waypoints"
    low.write_text(waypoints_text(frame, (40, 8, 0), crossing_rows(10)))
    high.write_text(waypoints_text(frame, (40, 8, 0), crossing_rows(25)))  # 25 > 20.5: over the wall
    result = validate(site, "--mission", low)
    assert result.exit_code == 3 and "passes 0.00 m from the surface (need ≥ 0.5 m) of obstacles[0]" in one_line(result)
    assert validate(site, "--mission", high).exit_code == 0


# --- the strict parser: exit 2, one line ----------------------------------------------------------------------------


@pytest.fixture
def plan_doc(tmp_path):
    site = site_file(tmp_path, [FAR])
    frame = LocalFrame.of(load_scenario(site))
    lat, lon, _ = frame.to_geodetic(np.array([40.0, 8.0, 0.0]))
    far = frame.to_geodetic(np.array([40.0, 130.0, 0.0]))
    items = [{"type": "SimpleItem", "command": 22, "frame": 3, "params": [0, 0, 0, None, lat, lon, 30],
              "autoContinue": True},
             {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, None, far[0], far[1], 30],
              "autoContinue": True},
             {"type": "SimpleItem", "command": 21, "frame": 3, "params": [0, 0, 0, None, far[0], far[1], 0],
              "autoContinue": True}]
    doc = {"fileType": "Plan", "version": 1, "mission": {"firmwareType": 3, "items": items,
                                                          "plannedHomePosition": [lat, lon, 0.0]},
           "geoFence": {"circles": [], "polygons": [], "version": 2}, "rallyPoints": {"points": [], "version": 2}}
    return site, doc


def run_plan(tmp_path, site, doc, text=None):
    path = tmp_path / "m.plan"
    path.write_text(text if text is not None else json.dumps(doc))
    return validate(site, "--mission", path)


def test_the_hand_made_plan_is_certified(tmp_path, plan_doc):
    result = run_plan(tmp_path, *plan_doc)
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("edit, problem", [
    (lambda d: d["mission"]["items"][1].__setitem__("command", None), "mission.items[1].command: expected an integer"),
    (lambda d: d["mission"]["items"][1].__setitem__("frame", None), "mission.items[1].frame: expected an integer"),
    (lambda d: d["mission"]["items"][1].__setitem__("frame", 3.9), "mission.items[1].frame: expected an integer"),
    (lambda d: d["mission"]["items"][1].__setitem__("command", 22.7), "mission.items[1].command: expected an integer"),
    (lambda d: d["mission"].__setitem__("firmwareType", [12]), "mission.firmwareType: expected an integer"),
    (lambda d: d["geoFence"].__setitem__("circles", 5), "geoFence.circles: expected a list"),
    (lambda d: d["geoFence"].__setitem__("polygons", 7), "geoFence.polygons: expected a list"),
    (lambda d: d["mission"].__setitem__("items", []), "mission.items: is empty"),
    (lambda d: d["mission"]["items"][1]["params"].__setitem__(6, None), "is not a latitude, longitude and altitude"),
    (lambda d: d["mission"]["plannedHomePosition"].__setitem__(2, None), "mission.plannedHomePosition: expected a "
                                                                         "number"),
])
def test_malformed_plan_files_exit_2_with_one_line(tmp_path, plan_doc, edit, problem):
    site, doc = plan_doc
    edit(doc)
    result = run_plan(tmp_path, site, doc)
    assert result.exit_code == 2 and problem in one_line(result), result.output
    assert "Traceback" not in result.output and result.output.count("error:") == 1


@pytest.mark.parametrize("literal", ["1e999", "-1e999", "NaN", "Infinity"])
def test_non_finite_numbers_in_a_plan_exit_2(tmp_path, plan_doc, literal):
    site, doc = plan_doc
    text = json.dumps(doc).replace('"params": [0, 0, 0, null', f'"params": [{literal}, 0, 0, null', 1)
    result = run_plan(tmp_path, site, doc, text)
    assert result.exit_code == 2 and "is not a finite number" in one_line(result), result.output


@pytest.fixture
def wpl(tmp_path):
    site = site_file(tmp_path, [FAR])
    frame = LocalFrame.of(load_scenario(site))
    return site, waypoints_text(frame, (40, 8, 0), crossing_rows(30))


@pytest.mark.parametrize("field, value, problem", [
    (2, "3.9", "frame must be an integer"),
    (3, "22.7", "command must be an integer"),
    (10, "٣٠", "param7 must be a decimal number in ASCII digits"),  # Arabic-Indic digits, which float() reads
    (4, "1e999", "param1 1e999 is not a finite number"),
    (4, "nan", "param1 must be a decimal number"),
    (4, "inf", "param1 must be a decimal number"),
    (11, "2", "current and autocontinue must be 0 or 1"),
    (2, "99", "frame 99 is not a MAV_FRAME"),
])
def test_malformed_waypoints_exit_2_with_one_line(tmp_path, wpl, field, value, problem):
    site, text = wpl
    lines = text.splitlines()
    fields = lines[2].split(TAB)  # item 1, the take-off
    fields[field] = value
    lines[2] = TAB.join(fields)
    path = tmp_path / "m.waypoints"
    path.write_text("\n".join(lines) + "\n")
    result = validate(site, "--mission", path)
    assert result.exit_code == 2 and f"line 3: {problem}" in one_line(result), result.output


def test_a_home_line_in_the_relative_frame_and_a_file_without_items_exit_2(tmp_path, wpl):
    site, text = wpl
    lines = text.splitlines()
    home = lines[1].split(TAB)
    home[2] = "3"
    path = tmp_path / "m.waypoints"
    path.write_text("\n".join([lines[0], TAB.join(home), *lines[2:]]) + "\n")
    result = validate(site, "--mission", path)
    assert result.exit_code == 2 and "line 2 (home): home must be in frame 0" in one_line(result), result.output
    path.write_text("\n".join(lines[:2]) + "\n")
    result = validate(site, "--mission", path)
    assert result.exit_code == 2 and "holds no mission items" in one_line(result), result.output


@pytest.mark.parametrize("edit, problem", [
    (lambda d: d["mission"]["items"][1].__setitem__("command", 82), "m.plan: item 2: command 82 "
                                                                    "(NAV_SPLINE_WAYPOINT) is not certifiable"),
    (lambda d: d["mission"]["items"][1].__setitem__("frame", 1), "NAV_WAYPOINT in frame 1 is not certifiable"),
    (lambda d: d["mission"].__setitem__("firmwareType", 8), "MAV_AUTOPILOT 8 is neither ArduPilot"),
    (lambda d: d["rallyPoints"].__setitem__("points", [[-33.8755, 151.1915, 20]]), "rally points change where RTL"),
    (lambda d: d["mission"]["items"][2]["params"].__setitem__(1, 2), "NAV_LAND param2: 2 is not modelled"),
    (lambda d: d["mission"]["items"][1]["params"].__setitem__(0, -1), "NAV_WAYPOINT param1: hold -1 s"),
])
def test_well_formed_but_unmodelled_missions_exit_3_naming_the_item(tmp_path, plan_doc, edit, problem):
    site, doc = plan_doc
    edit(doc)
    result = run_plan(tmp_path, site, doc)
    assert result.exit_code == 3 and problem in one_line(result) and "m.plan" in result.output, result.output


# --- cases 4 and 8: terrain ----------------------------------------------------------------------------------------

PIT = (slice(8, 12), slice(0, 20))  # rows 8..11: local y 80..120 m (north-up raster of 10 m pixels)


def dem_site(tmp_path, obstacles, clearance=0.0):
    """200 × 200 m at 20 m, a 20 m deep pit (ground 0) across it for 80 m < y < 120 m (ENU, 10 m pixels); start
    and target 40 m above the ground (z = 60), also written as site.yaml beside the DEM."""
    from pyproj import Transformer

    heights = np.full((20, 20), 20.0, dtype=np.float32)
    heights[PIT] = 0.0
    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", height=20, width=20, count=1, dtype="float32",
                       crs="EPSG:32633", transform=Affine.translation(500_000, 4_000_200) @ Affine.scale(10, -10)) as d:
        d.write(heights, 1)
    lon, lat = Transformer.from_crs("EPSG:32633", "EPSG:4326", always_xy=True).transform(500_000, 4_000_000)
    data = {"name": "pit", "origin": {"lat": lat, "lon": lon, "alt": 0.0}, "axes": "ENU",
            "bounds": {"x": [0, 200], "y": [0, 200], "z": [0, 120]}, "start": [100, 10, 40], "target": [100, 190, 40],
            "altitude": {"min": 20, "max": 60, "reference": "ground"}, "obstacles": obstacles,
            "formation": {"offsets": [[0, 0, 0]], "uav_radius": 0.5},
            "terrain": {"dem": "dem.tif", "clearance": clearance}}
    (tmp_path / "site.yaml").write_text(yaml.safe_dump(data))
    return parse_scenario(data, source=tmp_path / "site.yaml")


def mission(items, firmware=ARDUPILOT, site=None, home=(100.0, 10.0, 20.0)):
    ground = site.ground_height if site is not None else None
    return fly("u", home, [Item(c, p, q, i, None, t) for i, (c, p, q, t) in enumerate(items, 1)], firmware,
               ground=ground)


def over_the_pit(terrain, z=60.0):
    """Take-off to 40 m, then north over the pit at 40 m above the ground (z 60 on the rims) and land."""
    return [(CMD_NAV_TAKEOFF, (0,) * 4, (100, 10, 60), False), (CMD_DO_CHANGE_SPEED, (1, 5, -1, 0), None, False),
            (CMD_NAV_WAYPOINT, (0,) * 4, (100, 10, z), terrain), (CMD_NAV_WAYPOINT, (0,) * 4, (100, 190, z), terrain),
            (CMD_NAV_LAND, (0,) * 4, (100, 190, 20), False)]


def test_terrain_following_legs_are_checked_as_flown_over_the_pit(tmp_path):
    tower = {"center": [100, 100, 0], "radius": 3, "height": 45}  # stands in the pit, 45 m: 15 m below the chord
    site = dem_site(tmp_path, [tower])
    spec = MissionSpec(end="land")
    straight = certify_missions([mission(over_the_pit(False), site=site)], site, spec)
    assert straight.feasible  # at z = 60 the straight leg passes 15 m above the tower
    flown = certify_missions([mission(over_the_pit(True), site=site)], site, spec)
    assert not flown.feasible and any("following the terrain" in c.label for c in flown.conflicts)
    # By hand: 40 m above the pit floor (0 m) is z = 40 at the tower (x = 100, y = 100), below its 45 m top: the
    # terrain-following vehicle flies through its axis.
    y = np.linspace(10, 190, 1801)
    ground = np.where((y > 85) & (y < 115), 0.0, 20.0)  # the pit's floor away from the bilinear rims
    z = ground + 40
    inside = (np.abs(y - 100) < 3 + 0.5) & (z < 45 + 0.5)
    assert inside.any()


def test_terrain_following_legs_clear_of_the_tower_are_certified(tmp_path):
    """A sibling: the same legs 10 m east of the tower (6.5 m clear) are certified, and the heights kept above the
    ground are the 40 m flown."""
    site = dem_site(tmp_path, [{"center": [110, 100, 0], "radius": 3, "height": 45}])
    cert = certify_missions([mission(over_the_pit(True), site=site, home=(100.0, 10.0, 20.0))], site,
                            MissionSpec(end="land"))
    assert cert.feasible, cert.describe(["u"])
    assert 110 - 100 - 3 >= 0.5 + 6  # by hand: the horizontal clearance


def test_px4_refuses_altitudes_above_the_terrain(tmp_path):
    site = dem_site(tmp_path, [FAR])
    with pytest.raises(NotCertifiable, match="item 3: an altitude above the terrain .* PX4 refuses the frame"):
        mission(over_the_pit(True), PX4, site)


def test_export_alt_frame_terrain_certifies_what_it_writes(tmp_path):
    from thetaplan.planner import PlannerSettings, make_plan

    site = dem_site(tmp_path, [{"center": [100, 100, 0], "radius": 3, "height": 45}])
    centroid = np.array([[100, 10, 60], [100, 60, 60], [100, 140, 60], [100, 190, 60]], dtype=float)
    plan = make_plan(site, PlannerSettings.resolve(site), centroid, np.zeros(0), 0, 0.0, "test")
    relative = plan.with_mission(MissionSpec(end="land"))
    terrain = plan.with_mission(MissionSpec(end="land", alt_frame="terrain"))
    assert relative.mission_certificate.feasible  # straight legs at z = 60 pass 15 m above the 45 m tower
    assert not terrain.mission_certificate.feasible  # followed 40 m above the pit floor, they fly into it
    with pytest.raises(NotCertifiable, match="PX4 refuses"):
        plan.with_mission(MissionSpec(end="land", firmware="px4", alt_frame="terrain"))


def vertical_dip(bottom, hold=0.0):
    """A mid-mission vertical descent to ``bottom`` above the 20 m ground and back up, away from the pit."""
    return [(CMD_NAV_TAKEOFF, (0,) * 4, (100, 10, 60), False), (CMD_NAV_WAYPOINT, (0,) * 4, (100, 40, 60), False),
            (CMD_NAV_WAYPOINT, (hold, 0, 0, 0), (100, 40, 20 + bottom), False),
            (CMD_NAV_WAYPOINT, (0,) * 4, (100, 40, 60), False), (CMD_NAV_WAYPOINT, (0,) * 4, (100, 70, 60), False),
            (CMD_NAV_LAND, (0,) * 4, (100, 70, 20), False)]


@pytest.mark.parametrize("hold", [0.0, 10.0])  # the descent; a sibling that also hovers down there
def test_vertical_legs_get_the_terrain_clearance(tmp_path, hold):
    site = dem_site(tmp_path, [FAR], clearance=5.0)
    cert = certify_missions([mission(vertical_dip(0.3, hold), site=site)], site, MissionSpec(end="land"))
    assert not cert.feasible
    assert any(h == pytest.approx(0.3, abs=1e-6) for _, _, h in cert.ground), cert.ground
    # By hand: the bottom of the descent is 0.3 m above the flat 20 m ground there, under the 5 m clearance.
    assert (20 + 0.3) - 20 < 5
    safe = certify_missions([mission(vertical_dip(6.0, hold), site=site)], site, MissionSpec(end="land"))
    assert safe.feasible, safe.describe(["u"])


# --- case 5: the turn at a waypoint ------------------------------------------------------------------------------


def corner_site(tower):
    return parse_scenario({"name": "corner", "bounds": {"x": [-50, 100], "y": [-50, 100], "z": [0, 60]},
                           "start": [0, 0, 30], "target": [40, 40, 30], "altitude": {"min": 20, "max": 40},
                           "formation": {"offsets": [[0, 0, 0]], "uav_radius": 0.5}, "obstacles": [tower]})


def corner(acceptance=0.0, speed=5.0):
    """(0, 0) → (40, 0) → (40, 40) at 30 m: a 90° corner at (40, 0), 40 m legs."""
    return [(CMD_NAV_TAKEOFF, (0,) * 4, (0, 0, 30), False), (CMD_DO_CHANGE_SPEED, (1, speed, -1, 0), None, False),
            (CMD_NAV_WAYPOINT, (0,) * 4, (0, 0, 30), False),
            (CMD_NAV_WAYPOINT, (0, acceptance, 0, 0), (40, 0, 30), False),
            (CMD_NAV_WAYPOINT, (0,) * 4, (40, 40, 30), False), (CMD_NAV_LAND, (0,) * 4, (40, 40, 0), False)]


def segment_point_distance(a, b, p):
    a, b, p = (np.asarray(v, dtype=float) for v in (a, b, p))
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
    return float(np.linalg.norm(a + t * (b - a) - p))


def blend_distance(switch, corner, rejoin, point):
    """Closest approach to ``point`` of a path PX4 may fly after switching early: the quadratic blend from the switch
    point past the corner to where it rejoins the next leg (sampled finely; the test's own geometry)."""
    t = np.linspace(0, 1, 2001)[:, None]
    q = (1 - t) ** 2 * np.array(switch) + 2 * t * (1 - t) * np.array(corner) + t ** 2 * np.array(rejoin)
    return float(np.min(np.linalg.norm(q - np.array(point), axis=1)))


def test_px4_acceptance_radius_is_a_swept_turn():
    site = corner_site({"center": [37, 5, 0], "radius": 2, "height": 40})
    spec = MissionSpec(end="land", firmware="px4")
    # The straight legs keep 1 m from the tower's surface (3 m from the second leg's line x = 40, minus radius 2).
    assert segment_point_distance((40, 0), (40, 40), (37, 5)) - 2 == pytest.approx(1)
    assert certify_missions([mission(corner(acceptance=0.1), PX4, home=(0, 0, 0))], site, spec).feasible
    # param2 = 15 m: switching at (25, 0) and blending back onto x = 40 by (40, 15) passes 0.26 m from the axis.
    assert blend_distance((25, 0), (40, 0), (40, 15), (37, 5)) < 2 + 0.5
    cert = certify_missions([mission(corner(acceptance=15.0), PX4, home=(0, 0, 0))], site, spec)
    assert not cert.feasible and any(c.label.startswith("turn after") for c in cert.conflicts)
    # param2 = 0 is NAV_ACC_RAD, 10 m: from (30, 0) back by (40, 10) it passes 1.93 m from the axis, inside.
    assert blend_distance((30, 0), (40, 0), (40, 10), (37, 5)) < 2 + 0.5
    assert not certify_missions([mission(corner(), PX4, home=(0, 0, 0))], site, spec).feasible


def test_ardupilot_s_curve_corner_is_a_swept_turn():
    """The measured 1.6 m cut of a 90° corner at 5 m/s reaches 1.6 m along the bisector inside the corner."""
    inside = np.array([-1.0, 1.0]) / np.sqrt(2)
    center = np.array([40.0, 0.0]) + 2.5 * inside  # radius 1: its surface 1.5 m from the corner
    site = corner_site({"center": [*center, 0], "radius": 1, "height": 40})
    legs_clear = min(segment_point_distance((0, 0), (40, 0), center), segment_point_distance((40, 0), (40, 40), center))
    assert legs_clear - 1 >= 0.5  # the straight legs alone would be certified
    cut_point = np.array([40.0, 0.0]) + 1.6 * inside
    assert np.linalg.norm(cut_point - center) < 1 + 0.5  # the measured corner flies within uav_radius of it
    cert = certify_missions([mission(corner(), home=(0, 0, 0))], site, MissionSpec(end="land"))
    assert not cert.feasible and any(c.label.startswith("turn after 'item 3->4'") for c in cert.conflicts)
    far = corner_site({"center": [*(np.array([40.0, 0.0]) + 9 * inside), 0], "radius": 1, "height": 40})
    assert certify_missions([mission(corner(), home=(0, 0, 0))], far, MissionSpec(end="land")).feasible


def test_a_hold_at_the_corner_stops_the_turn():
    """A sibling: with a hold of 1 s at the corner the vehicle stops there (no blend), and the same tower is clear;
    ArduPilot keeps whole seconds only, so a 0.5 s hold is no hold."""
    inside = np.array([-1.0, 1.0]) / np.sqrt(2)
    site = corner_site({"center": [*(np.array([40.0, 0.0]) + 2.5 * inside), 0], "radius": 1, "height": 40})
    for hold, certified in ((1.0, True), (0.5, False)):
        items = corner()
        items[3] = (CMD_NAV_WAYPOINT, (hold, 0, 0, 0), (40, 0, 30), False)
        assert certify_missions([mission(items, home=(0, 0, 0))], site, MissionSpec(end="land")).feasible == certified


def test_ardupilot_overshoot_outside_the_corner_is_in_the_envelope():
    """A sibling on the other side: ArduCopter SITL swung 0.43 m outside the legs of a 90° corner at 5 m/s; a tower
    0.8 m outside the corner (straight legs certified: 0.8 ≥ uav_radius) is refused, one 2 m outside is not."""
    outside = np.array([1.0, -1.0]) / np.sqrt(2)
    for gap, certified in ((0.8, False), (2.0, True)):
        center = np.array([40.0, 0.0]) + (1 + gap) * outside  # its surface `gap` from the corner W
        site = corner_site({"center": [*center, 0], "radius": 1, "height": 40})
        assert np.linalg.norm(center - [40, 0]) - 1 == pytest.approx(gap)
        if not certified:
            assert gap - 0.43 < 0.5  # the measured swing brings the vehicle within uav_radius of it
        cert = certify_missions([mission(corner(), home=(0, 0, 0))], site, MissionSpec(end="land"))
        assert cert.feasible == certified, cert.describe(["u"])


def test_px4_may_skip_a_waypoint_within_its_acceptance_radius():
    """A sibling of case 5: with param2 = 15 m PX4 switches at (25, 0) for the corner (40, 0), where the next
    waypoint (35, 3) is already within 15 m: it may head straight for (35, 40). That line passes 0.49 m from the axis
    of a tower at (28.5, 12) (radius 1), which the straight legs pass 5.5 m or more from its surface."""
    site = corner_site({"center": [28.5, 12, 0], "radius": 1, "height": 40})
    assert np.hypot(35 - 25, 3 - 0) < 15
    assert segment_point_distance((25, 0), (35, 40), (28.5, 12)) < 1 + 0.5
    assert min(segment_point_distance(a, b, (28.5, 12)) for a, b in
               (((0, 0), (40, 0)), ((40, 0), (35, 3)), ((35, 3), (35, 40)))) - 1 == pytest.approx(5.5)
    items = [(CMD_NAV_TAKEOFF, (0,) * 4, (0, 0, 30), False), (CMD_NAV_WAYPOINT, (0,) * 4, (0, 0, 30), False)]
    items += [(CMD_NAV_WAYPOINT, (0, 15, 0, 0), p, False) for p in ((40, 0, 30), (35, 3, 30))]
    items += [(CMD_NAV_WAYPOINT, (0,) * 4, (35, 40, 30), False), (CMD_NAV_LAND, (0,) * 4, (35, 40, 0), False)]
    cert = certify_missions([mission(items, PX4, home=(0, 0, 0))], site, MissionSpec(end="land", firmware="px4"))
    assert not cert.feasible and [c.label for c in cert.conflicts] == ["turn after 'item 2->3'"]


def test_a_take_off_without_lat_lon_climbs_at_home(tmp_path, wpl):
    """Mission Planner writes NAV_TAKEOFF with latitude and longitude 0: ArduPilot climbs where it is (home)."""
    site, text = wpl
    lines = text.splitlines()
    fields = lines[2].split(TAB)
    fields[8:10] = ["0", "0"]
    lines[2] = TAB.join(fields)
    path = tmp_path / "mp.waypoints"
    path.write_text("\n".join(lines) + "\n")
    result = validate(site, "--mission", path)
    assert result.exit_code == 0, result.output


def test_cli_export_alt_frame_terrain_refuses_the_pit(tmp_path):
    """The command line certifies the frame it writes: relative exports, terrain exits 3 naming the terrain piece
    and the tower, terrain on PX4 exits 3 naming the frame."""
    from thetaplan.planner import PlannerSettings, make_plan

    dem_site(tmp_path, [{"center": [100, 100, 0], "radius": 3, "height": 45}])
    site = load_scenario(tmp_path / "site.yaml")  # the scenario file, as `thetaplan plan` reads it
    centroid = np.array([[100, 10, 60], [100, 60, 60], [100, 140, 60], [100, 190, 60]], dtype=float)
    make_plan(site, PlannerSettings.resolve(site), centroid, np.zeros(0), 0, 0.0, "test").write(tmp_path / "p.json")
    run = lambda *a: CliRunner().invoke(app, ["export", str(tmp_path / "p.json"), "-f", "waypoints", "--end", "land",
                                              "-o", str(tmp_path / "out"), *a])  # noqa: E731
    assert run().exit_code == 0
    terrain = run("--alt-frame", "terrain")
    assert terrain.exit_code == 3 and "following the terrain" in one_line(terrain), terrain.output
    assert "obstacles[0]" in one_line(terrain)
    px4 = run("--alt-frame", "terrain", "--firmware", "px4")
    assert px4.exit_code == 3 and "PX4 refuses the frame on upload" in one_line(px4), px4.output


@pytest.mark.parametrize("firmware, command, frame, params, refused", [
    ("ardupilot", 178, 2, (2, 3, -1, 0), None),  # climb speed: ArduCopter applies it, the timing model too
    ("ardupilot", 178, 2, (1, 3, -1, 1), "DO_CHANGE_SPEED param4: 1 is not modelled"),  # relative speed
    ("ardupilot", 20, 3, (0, 0, 0, 0), None),  # AP_Mission does not read an RTL's frame
    ("px4", 20, 3, (0, 0, 0, 0), "NAV_RETURN_TO_LAUNCH in frame 3 (GLOBAL_RELATIVE_ALT) is not certifiable on px4"),
    ("px4", 16, 10, (0, 0, 0, 0), "NAV_WAYPOINT in frame 10 (GLOBAL_TERRAIN_ALT) is not certifiable on px4"),
    ("px4", 16, 3, (0, 150, 0, 0), "acceptance radius 150 m is outside 0..100 m"),
    ("px4", 183, 2, (0, 0, 0, 0), "command 183 (DO_SET_SERVO) is not certifiable on px4"),  # PX4 rejects it
    ("ardupilot", 183, 2, (0, 0, 0, 0), None),
    ("ardupilot", 16, 3, (70000, 0, 0, 0), "hold 70000 s is outside 0..65535 s"),
    ("ardupilot", 177, 2, (1, 1, 0, 0), "command 177 (DO_JUMP) is not certifiable on ardupilot"),
])
def test_the_closed_world_table(firmware, command, frame, params, refused):
    from thetaplan.closedworld import check_item

    if refused is None:
        check_item(command, frame, params, firmware, "item 1")
    else:
        with pytest.raises(NotCertifiable, match=refused.replace("(", r"\(").replace(")", r"\)")):
            check_item(command, frame, params, firmware, "item 1")
