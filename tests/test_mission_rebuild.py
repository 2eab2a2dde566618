"""Exported missions rebuilt from the files alone and checked by this test's own reader, flight model and geometry,
independent of the code that wrote them (thetaplan.mission, thetaplan.export, thetaplan.certificate).

Cases: the bridge's 10 seeds and every scenario under benchmarks/scenarios/ (recorded centroid paths of the default
planner, tests/data/recorded_plans.json; refresh with ``PYTHONPATH=src python tests/record_plans.py``), each with
every ``--end``. Whatever thetaplan certifies must be collision-free here (obstacles, bounds, and the separation of
every pair over time ≥ 2·uav_radius); what it refuses (RTL through the bridge's tower) must be unsafe here too.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer

from thetaplan.export import render
from thetaplan.export import ExportOptions
from thetaplan.planner import PlannerSettings
from thetaplan.plans import make_plan
from thetaplan.site.load import load_scenario, parse_scenario

HERE = Path(__file__).parent
RECORDED = json.loads((HERE / "data" / "recorded_plans.json").read_text())
BRIDGE = load_scenario()
# ArduPilot Copter 4.x defaults, from its parameter list (the test's own copy).
WPNAV_SPEED, WPNAV_SPEED_UP, WPNAV_SPEED_DN, LAND_SPEED, LAND_ALT_LOW = 10.0, 2.5, 1.5, 0.5, 10.0
RTL_CONE_SLOPE, RTL_LOIT_TIME = 3.0, 5.0
STEP = 0.05  # m between the geometry's samples along a leg
DT = 0.02  # s between the separation's samples


def site(name: str):
    """The scenario, placed at the bridge's origin when it has none (the benchmark sites are local only)."""
    if name == "bridge":
        return BRIDGE
    data = load_scenario(HERE.parent / "benchmarks" / "scenarios" / f"{name}.yaml").model_dump(mode="json")
    data["origin"] = BRIDGE.origin.model_dump()
    return parse_scenario(data)


# --- the test's own reader ------------------------------------------------------------------------------------------


def rows_of_waypoints(text: str) -> list[list[float]]:
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [line.split("\t") for line in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    return [[float(v) for v in r] for r in rows]


def rows_of_plan(text: str) -> list[list[float]]:
    mission = json.loads(text)["mission"]
    home = [0, 1, 0, 16, 0, 0, 0, 0, *mission["plannedHomePosition"], 1]
    return [home] + [[i, 0, it["frame"], it["command"], *it["params"], int(it["autoContinue"])]
                     for i, it in enumerate(mission["items"], start=1)]


class Local:
    """lat, lon → north, east metres of the scenario's frame (azimuthal equidistant at the origin)."""

    def __init__(self, scenario):
        o = scenario.origin
        self.alt = o.alt
        self.t = Transformer.from_crs("EPSG:4326", f"+proj=aeqd +lat_0={o.lat} +lon_0={o.lon} +datum=WGS84 +units=m",
                                      always_xy=True)

    def xy(self, lat: float, lon: float) -> np.ndarray:
        east, north = self.t.transform(lon, lat)
        return np.array([north, east])


# --- the test's own flight model: breakpoints (time, position) of a copter flying the rows ---------------------------


def flown(rows: list[list[float]], local: Local, rtl_alt: float) -> tuple[np.ndarray, np.ndarray]:
    home = np.array([*local.xy(rows[0][8], rows[0][9]), rows[0][10] - local.alt])
    times, points, speed = [0.0], [home], WPNAV_SPEED

    def go(p, v=None):
        a, p = points[-1], np.asarray(p, dtype=float)
        up, down = max(p[2] - a[2], 0), max(a[2] - p[2], 0)
        times.append(times[-1] + max(math.dist(a[:2], p[:2]) / (v or speed), up / WPNAV_SPEED_UP, down / WPNAV_SPEED_DN))
        points.append(p)

    def land():
        here = points[-1]
        if here[2] > LAND_ALT_LOW:
            go([*here[:2], LAND_ALT_LOW])
        low = points[-1]
        times.append(times[-1] + low[2] / LAND_SPEED)
        points.append(np.array([*low[:2], 0.0]))

    for r in rows[1:]:
        assert r[11] == 1, "autocontinue"
        command, frame, p1, p2, lat, lon, alt = int(r[3]), int(r[2]), r[4], r[5], r[8], r[9], r[10]
        if frame == 3:
            where = np.array([*local.xy(lat, lon), home[2] + alt])
        here = points[-1]
        if command == 22:
            go([*here[:2], alt])
        elif command == 178:
            speed = p2
        elif command == 16:
            go(where)
            if p1 > 0:
                times.append(times[-1] + p1)
                points.append(points[-1])
        elif command == 93:  # NAV_DELAY: wait there
            times.append(times[-1] + p1)
            points.append(points[-1])
        elif command == 21:
            go([*where[:2], here[2]])
            land()
        elif command == 20:
            distance = math.dist(here[:2], home[:2])
            target = max(here[2], min(max(rtl_alt, here[2]), max(distance * RTL_CONE_SLOPE, here[2] + 2.5)))
            go([*here[:2], target])
            go([*home[:2], target], v=WPNAV_SPEED)
            times.append(times[-1] + RTL_LOIT_TIME)
            points.append(points[-1])
            land()
        else:
            raise AssertionError(f"unexpected command {command}")
    return np.array(times), np.array(points)


# --- the test's own geometry: dense samples with a bound on what lies between them ------------------------------------


def obstacle_clearance(points: np.ndarray, scenario) -> float:
    """Smallest surface clearance of the polyline to any cylinder (inflated vertically by uav_radius), a lower
    bound: samples STEP apart, so no point is more than STEP / 2 from one (and the z test is widened by STEP)."""
    r = scenario.formation.uav_radius
    centers = np.array([o.center for o in scenario.obstacles])
    radii = np.array([o.radius for o in scenario.obstacles])
    tops = np.array([o.height for o in scenario.obstacles])
    worst = math.inf
    for a, b in zip(points[:-1], points[1:]):
        n = max(2, math.ceil(math.dist(a, b) / STEP) + 1)
        s = a + np.linspace(0, 1, n)[:, None] * (b - a)  # (n, 3)
        near = (s[:, None, 2] >= centers[None, :, 2] - r - STEP) & (s[:, None, 2] <= tops[None, :] + r + STEP)
        d = np.hypot(s[:, None, 0] - centers[None, :, 0], s[:, None, 1] - centers[None, :, 1]) - radii[None, :]
        if near.any():
            worst = min(worst, float(d[near].min()) - STEP / 2)
    return worst


def inside(points: np.ndarray, scenario) -> bool:
    b = scenario.bounds
    lo, hi = np.array([b.x[0], b.y[0], b.z[0]]) - 1e-6, np.array([b.x[1], b.y[1], b.z[1]]) + 1e-6
    return bool(np.all((points >= lo) & (points <= hi)))


def separation(trajectories) -> float:
    """Smallest distance of any two UAVs over time, a lower bound: samples DT apart, relative speed ≤ 2·WPNAV_SPEED."""
    end = max(t[-1] for t, _ in trajectories)
    grid = np.arange(0.0, end + DT, DT)
    at = [np.stack([np.interp(grid, t, p[:, i]) for i in range(3)], axis=1) for t, p in trajectories]
    gaps = [np.linalg.norm(at[i] - at[j], axis=1).min() for i in range(len(at)) for j in range(i + 1, len(at))]
    return min(gaps) - 2 * WPNAV_SPEED * DT / 2


def ends(scenario) -> list[tuple[str, float | None]]:
    """Every --end; RTL at its default 15 m and just above the tallest obstacle (when that fits the bounds)."""
    over = max(o.height for o in scenario.obstacles) + scenario.formation.uav_radius + 1.0
    return [("reverse", None), ("land", None), ("rtl", None)] + ([("rtl", over)] if over <= scenario.bounds.z[1] else [])


@pytest.mark.parametrize("record", RECORDED, ids=lambda r: f"{r['scenario']}-seed{r['seed']}")
def test_exported_missions_rebuilt_from_the_files_are_safe(record):
    scenario = site(record["scenario"])
    plan = make_plan(scenario, PlannerSettings.resolve(scenario), np.array(record["centroid"]), np.array([1.0]), 1, 0.0,
                     "max_iterations")
    assert plan.feasible
    local, r = Local(scenario), scenario.formation.uav_radius
    certified = []
    for end, rtl_alt in ends(scenario):
        spec = ExportOptions(end=end, rtl_alt=rtl_alt)
        verdict = plan.with_mission(spec).mission_certificate.feasible
        files = render(plan, ["waypoints", "plan"], spec)
        waypoints = [rows_of_waypoints(t) for name, t in sorted(files.items()) if name.endswith(".waypoints")]
        plans = [rows_of_plan(t) for name, t in sorted(files.items()) if name.endswith(".plan")]
        for w, p in zip(waypoints, plans):  # both formats carry the same mission
            np.testing.assert_allclose(np.array(w)[:, 2:], np.array(p)[:, 2:], atol=1e-6)
        flights = [flown(w, local, spec.return_alt) for w in waypoints]
        clear = min(obstacle_clearance(p, scenario) for _, p in flights)
        safe = clear >= r and all(inside(p, scenario) for _, p in flights) and separation(flights) >= 2 * r
        if verdict:
            assert safe, (end, rtl_alt, clear, separation(flights))
            certified.append(end)
        else:
            assert not safe, f"thetaplan refuses --end {end} at {rtl_alt} but the rebuilt missions are safe"
    assert certified, "the default end must be certified"
    if record["scenario"] == "bridge":
        assert certified == ["reverse", "land"]  # RTL at 15 m hits the tower and the pylon; above 40 m leaves the box
