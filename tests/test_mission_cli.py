"""The mission certificate on the command line: plan, export and validate report it; unsafe ends are refused."""

import json

import numpy as np
import pytest
from shapely.geometry import LineString, Point
from typer.testing import CliRunner

from thetaplan.cli import app
from thetaplan.planner import PlannerSettings, read_plan
from thetaplan.plans import make_plan
from thetaplan.site.geodesy import LocalFrame

DETOUR = np.array([[40, 8, 30], [40, 30, 30], [36, 60, 30], [45, 100, 32], [64, 108, 34]], dtype=float)


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def plan_file(bridge, tmp_path_factory):
    made = make_plan(bridge, PlannerSettings.resolve(bridge), DETOUR, np.array([1.0]), 1, 0.0, "max_iterations")
    return made.write(tmp_path_factory.mktemp("plan") / "plan.json")


def test_export_refuses_the_bridge_rtl_naming_the_leg_the_obstacle_and_the_safe_ends(plan_file, tmp_path):
    result = run("export", plan_file, "--end", "rtl", "--out", tmp_path / "m")
    assert result.exit_code == 3
    line = " ".join(result.output.split())
    assert "--end rtl --rtl-alt 15: the mission is NOT collision-free" in line
    assert "leg 'RTL (item 9): return' cuts" in line  # item 4 is the gathering NAV_DELAY and "obstacles[0]" in line
    assert "certified alternatives: --end reverse, --end land (pass --force" in line
    assert not (tmp_path / "m").exists()
    forced = run("export", plan_file, "--end", "rtl", "--force", "--format", "waypoints", "--out", tmp_path / "f")
    assert forced.exit_code == 0 and "warning:" in forced.output and "(--force)" in forced.output
    last = (tmp_path / "f" / "bridge-uav1.waypoints").read_text().splitlines()[-1].split("\t")
    assert last[3] == "20"


def test_export_defaults_to_a_certified_end_and_says_so(plan_file, tmp_path):
    result = run("export", plan_file, "--format", "waypoints", "--out", tmp_path / "m")
    assert result.exit_code == 0, result.output
    assert "mission: end reverse (ardupilot), certified" in result.stderr
    rows = [line.split("\t") for line in (tmp_path / "m" / "bridge-uav2.waypoints").read_text().splitlines()[1:]]
    assert [r[3] for r in rows][-1] == "21" and all(r[11] == "1" for r in rows)  # LAND at home, autocontinue 1


def test_plan_with_an_unsafe_end_writes_the_plan_marked_and_exits_3(tmp_path):
    out = tmp_path / "plan.json"
    result = run("plan", "--particles", "40", "--iterations", "60", "--end", "rtl", "--out", out)
    assert result.exit_code == 3
    assert "--end rtl --rtl-alt 15: the mission is NOT collision-free (written to" in " ".join(result.output.split())
    doc = json.loads(out.read_text())
    assert doc["feasible"] is True and doc["mission"]["certified"] is False and doc["mission"]["end"] == "rtl"
    assert read_plan(out).mission_certificate.spec.end == "rtl"
    ok = run("plan", "--particles", "40", "--iterations", "60", "--out", tmp_path / "ok.json")
    assert ok.exit_code == 0, ok.output
    mission = json.loads((tmp_path / "ok.json").read_text())["mission"]
    assert mission["certified"] and mission["end"] == "reverse"
    assert mission["min_separation"] >= mission["required_separation"] == 2.0
    assert "separation" in ok.output and "mission" in ok.output
    checked = run("validate", "--plan", tmp_path / "ok.json")
    assert checked.exit_code == 0 and "certified" in checked.output
    refused = run("validate", "--plan", out)
    assert refused.exit_code == 3 and "NOT collision-free" in refused.output


def test_qgc_geofence_holds_the_bounds_and_the_obstacles_not_flown_over(plan_file, bridge, tmp_path):
    assert run("export", plan_file, "--format", "plan", "--out", tmp_path).exit_code == 0
    frame = LocalFrame.of(bridge)
    for n in (1, 2, 3):
        doc = json.loads((tmp_path / f"bridge-uav{n}.plan").read_text())
        fence = doc["geoFence"]
        assert fence["version"] == 2 and len(fence["polygons"]) == 1 and fence["polygons"][0]["inclusion"] is True
        corners = frame.to_local(np.array([[*p, 0.0] for p in fence["polygons"][0]["polygon"]]))[:, :2]
        assert {tuple(np.round(c, 3)) for c in corners} == {(0, 0), (101, 0), (101, 141), (0, 141)}
        items = doc["mission"]["items"]
        route = frame.to_local(np.array([it["params"][4:] for it in items if it["frame"] == 3]))[:, :2]
        line = LineString(route)
        fenced = []
        for c in fence["circles"]:
            assert c["inclusion"] is False and c["version"] == 1
            x, y, _ = frame.to_local(np.array([*c["circle"]["center"], 0.0]))
            k = int(np.argmin(np.hypot(bridge.centers[:, 0] - x, bridge.centers[:, 1] - y)))
            assert c["circle"]["radius"] == pytest.approx(bridge.radii[k] + bridge.formation.uav_radius)
            assert line.distance(Point(x, y)) >= c["circle"]["radius"] - 1e-6  # never entered, at any altitude
            fenced.append(k)
        missing = set(range(len(bridge.obstacles))) - set(fenced)
        for k in missing:  # only the obstacles whose inflated circle the route enters (flown over) are left out
            assert line.distance(Point(*bridge.centers[k, :2])) < bridge.radii[k] + bridge.formation.uav_radius
        assert doc["thetaplan"]["parameters"]["RTL_ALT"] == 1500 and doc["thetaplan"]["end"] == "reverse"


def test_json_summaries_carry_the_mission_certificate(tmp_path):
    planned = run("plan", "--particles", "40", "--iterations", "60", "--out", tmp_path / "p.json", "--json")
    assert planned.exit_code == 0, planned.output
    mission = json.loads(planned.stdout)["mission"]
    assert mission["end"] == "reverse" and mission["certified"] and mission["min_separation_pair"] == ["uav1", "uav2"]
    checked = run("validate", "--plan", tmp_path / "p.json", "--json")
    assert checked.exit_code == 0 and json.loads(checked.stdout)["mission"]["certified"]
