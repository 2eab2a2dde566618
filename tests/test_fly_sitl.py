"""``thetaplan fly`` on three ArduCopter SITL vehicles (skipped with the reason when SITL is missing): the bridge
from take-off to landing with the done criteria, a street of buildings (polygon prisms) with its clearance checked
from the flown tracks, and the faults — a plan for another site, a wrong parameter and a vehicle 50 m from its home
refused before anything is armed, a lossy link, Ctrl-C, a vehicle killed mid-flight.

The tests share one fleet at speed-up 3 (the street's homes are the bridge's). Each vehicle is flown on its own
simulated clock and the formation measured at equal formation time (docs/fly.md, "Clocks"), so a loaded machine,
whose SITL clocks drift apart by tenths of a second, does not change what is measured: the done criteria are
asserted as they are. They run in file order on one xdist worker (``xdist_group``, ``--dist loadgroup`` in
pyproject.toml); the killed vehicle is the last test. About 5 minutes.
"""

import os
import random
import signal
import socket
import threading

import numpy as np
import pytest
from typer.testing import CliRunner

from sitl_support import needs_sitl
from thetaplan.cli import app
from thetaplan.fly import PreflightOptions, fly, mission_options, preflight, upload
from thetaplan.fly.linked import LinkedVehicle
from thetaplan.fly.preflight import refusals
from thetaplan.fly.session import FlyOptions, end_item
from thetaplan.fly.upload import uploads
from thetaplan.mission import MissionSpec
from thetaplan.planner import PlannerSettings
from thetaplan.plans import make_plan
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.load import load_scenario

pytestmark = [needs_sitl, pytest.mark.xdist_group("fly-sitl")]

SPEEDUP = 3
DETOUR = np.array([[40, 8, 30], [40, 30, 30], [36, 60, 30], [45, 100, 32], [64, 108, 34]], dtype=float)
BRIDGE = os.path.join(os.path.dirname(__file__), "..", "src", "thetaplan", "data", "bridge.yaml")
STREET = os.path.join(os.path.dirname(__file__), "data", "street.yaml")
STREET_NODES = np.array([[40, 8, 15], [37, 30, 15], [60, 60, 15]], dtype=float)  # start at the bridge's homes


@pytest.fixture(scope="module")
def plan(bridge):
    made = make_plan(bridge, PlannerSettings.resolve(bridge), DETOUR, np.array([10.0]), 2, 0.0, "max_iterations")
    return made.with_mission(MissionSpec())


@pytest.fixture(scope="module")
def plan_file(plan, tmp_path_factory):
    return plan.write(tmp_path_factory.mktemp("plan") / "detour.json")


def _homes(plan, shift=None):
    from thetaplan.autopilot.sitl import Home

    frame = LocalFrame.of(plan.scenario)
    homes = []
    for i, u in enumerate(uploads(plan, frame, mission_options(plan))):
        lat, lon, _ = frame.to_geodetic(u.planned.flown.home + (shift if shift is not None and i == 1 else 0.0))
        homes.append(Home(float(lat), float(lon), plan.scenario.origin.alt))
    return homes


@pytest.fixture(scope="module")
def fleet(plan):
    from thetaplan.autopilot.sitl import SitlFleet

    with SitlFleet(_homes(plan), speedup=SPEEDUP) as running:
        yield running


def _connect(urls, names, out=None):
    return [LinkedVehicle.connect(url, name, 120, None if out is None else out / f"{name}.tlog")
            for url, name in zip(urls, names)]


def _close(vehicles):
    for v in vehicles:
        v.close()


def _armed(urls):
    vehicles = _connect(urls, ["a", "b", "c"][:len(urls)])
    try:
        return [v.vehicle.armed for v in vehicles]
    finally:
        _close(vehicles)


def _cli(plan_file, urls, *more):
    args = ["fly", str(plan_file), "--scenario", BRIDGE, *[a for u in urls for a in ("--connect", u)], *more]
    return CliRunner().invoke(app, args)


def _fly(plan, fleet, tmp_path, show=None, urls=None):
    vehicles = _connect(urls or [v.url for v in fleet], plan.names, tmp_path)
    try:
        rows = preflight(plan, vehicles, plan.scenario, PreflightOptions(set_params=True, ready_timeout=120))
        assert not refusals(rows), refusals(rows)
        assert all(r.ok for r in upload(plan, vehicles)), upload(plan, vehicles)
        return fly(plan, vehicles, FlyOptions(), show)[:2]
    finally:
        _close(vehicles)


# --- refused before arming --------------------------------------------------------------------------------------


def test_a_plan_for_another_site_is_refused(plan_file, fleet, tmp_path):
    other = tmp_path / "other.yaml"
    text = open(BRIDGE).read().replace("radius: 3, height: 38", "radius: 4, height: 38")
    other.write_text(text)
    result = CliRunner().invoke(app, ["fly", str(plan_file), "--scenario", str(other), "--check",
                                      *[a for v in fleet for a in ("--connect", v.url)]])
    assert result.exit_code == 2
    assert "the plan was made for another scenario" in result.output
    assert _armed([v.url for v in fleet]) == [False] * 3


def test_a_wrong_parameter_is_refused_or_set(plan_file, fleet):
    result = _cli(plan_file, [v.url for v in fleet], "--check")
    assert result.exit_code == 3, result.output
    assert "refused: uav1: parameters: FENCE_ENABLE is 0, needs FENCE_ENABLE = 1" in result.output
    assert "nothing was armed" in result.output
    result = _cli(plan_file, [v.url for v in fleet], "--check", "--set-params")
    assert result.exit_code == 0, result.output
    assert "thetaplan fly — pre-flight" in result.output and "REFUSED" not in result.output  # the table, all ok
    assert "flight envelope" in result.output and result.output.count("ok") >= 4 + 4 * 3
    v3 = _connect([fleet[2].url], ["uav3"])[0]
    try:
        v3.vehicle.set_param("WPNAV_SPEED_UP", 100)
    finally:
        v3.close()
    result = _cli(plan_file, [v.url for v in fleet], "--check")
    assert result.exit_code == 3
    assert "uav3: parameters: WPNAV_SPEED_UP is 100, needs WPNAV_SPEED_UP = 250" in result.output
    assert _armed([v.url for v in fleet]) == [False] * 3


def test_a_vehicle_50_m_from_its_home_is_refused_before_arming(plan, plan_file, fleet, tmp_path):
    from thetaplan.autopilot.sitl import SitlFleet

    with SitlFleet([_homes(plan, np.array([50.0, 0.0, 0.0]))[1]], speedup=SPEEDUP) as far:
        urls = [fleet[0].url, far[0].url, fleet[2].url]
        result = _cli(plan_file, urls, "--set-params", "--out", str(tmp_path / "flight"))
        assert result.exit_code == 3, result.output
        assert "refused: uav2: home position: 50.0 m from its planned home (allowed 0.5 m)" in result.output
        assert _armed(urls) == [False] * 3


# --- flights ----------------------------------------------------------------------------------------------------


def _summary(report):
    keys = ("outcome", "formation_error_rms", "formation_error_max", "arrival_time_spread", "commanded", "envelope",
            "at_or_above_certified", "collision_free", "clocks")
    return {k: report[k] for k in keys}


def _assert_done_criteria(report, log):
    """The issue's: formation error ≤ 0.3 m RMS and ≤ 0.8 m max on the path, arrivals within 0.5 s, the flown
    clearance and separation at or above the certified ones (the envelope's), landed."""
    why = _summary(report)
    assert report["outcome"] == "completed", report["events"]
    assert report["formation_error_rms"] <= 0.3 and report["formation_error_max"] <= 0.8, why
    assert report["arrival_time_spread"] <= 0.5, why
    envelope, flown = report["envelope"], report["commanded"]
    assert flown["min_obstacle_clearance"] >= envelope["clearance"], why
    assert flown["min_inter_uav_distance"] >= envelope["separation"], why
    assert report["at_or_above_certified"] and report["collision_free"], why
    assert all(s[-1].phase == "landed" for s in log.samples)


def test_the_bridge_flown_as_one_formation_meets_the_done_criteria(plan, fleet, tmp_path):
    log, report = _fly(plan, fleet, tmp_path)
    _assert_done_criteria(report, log)
    assert report["envelope"]["clearance"] == pytest.approx(1.278 - 0.5, abs=1e-3)  # c_δ − δ (docs/fly.md)
    assert report["end"]["min_obstacle_clearance"] >= report["end"]["mission_certificate_clearance"]


def test_a_street_of_buildings_is_flown_clear_of_them(fleet, tmp_path):
    from thetaplan.fly.report import tracks
    from thetaplan.site.validity import clearances

    street = load_scenario(STREET)
    made = make_plan(street, PlannerSettings.resolve(street), STREET_NODES, np.array([10.0]), 2, 0.0,
                     "max_iterations").with_mission(MissionSpec())
    assert made.mission_certificate.feasible
    log, report = _fly(made, fleet, tmp_path)
    _assert_done_criteria(report, log)
    _, phases, positions = tracks(log)
    flown = positions[np.isin(phases, ("takeoff", "gathering", "path", "arrived"))].transpose(1, 0, 2)
    per_building = clearances(flown, street).min(axis=(0, 1))  # (3,): blocks A, B, C from the flown polylines
    assert per_building.min() == pytest.approx(report["commanded"]["min_obstacle_clearance"])
    assert np.all(per_building >= report["envelope"]["clearance"]), per_building
    assert report["envelope"]["clearance"] == pytest.approx(2.751 - 0.5, abs=1e-3)  # block A beside the corner


class _LossyProxy:
    """A TCP forwarder to SITL that drops each forwarded chunk (≤ 64 bytes) with probability ``loss`` both ways
    (0 until set: the mission protocol of the link layer has no per-item retry, so the upload is made on a clean
    link, as on the ground at short range)."""

    def __init__(self, port, seed=0):
        self.target, self.loss, self.random = port, 0.0, random.Random(seed)
        self.server = socket.create_server(("127.0.0.1", 0))
        self.url = f"tcp:127.0.0.1:{self.server.getsockname()[1]}"
        self.stop = threading.Event()
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        client, _ = self.server.accept()
        upstream = socket.create_connection(("127.0.0.1", self.target))
        for a, b in ((client, upstream), (upstream, client)):
            threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    def _pump(self, source, sink):
        try:
            while not self.stop.is_set():
                chunk = source.recv(64)
                if not chunk:
                    return
                if self.random.random() >= self.loss:
                    sink.sendall(chunk)
        except OSError:
            return

    def close(self):
        self.stop.set()
        self.server.close()


def test_a_lossy_link_is_measured_and_the_formation_still_kept(plan, fleet, tmp_path, flying_alone):
    proxies = [_LossyProxy(v.port, seed=i) for i, v in enumerate(fleet)]

    def lossy(flight):  # from the take-off on: 3 % of the 64-byte chunks, some 5 % of the MAVLink messages
        for p in proxies:
            p.loss = 0.03

    try:
        log, report = _fly(plan, fleet, tmp_path, lossy, urls=[p.url for p in proxies])
    finally:
        for p in proxies:
            p.close()
    why = _summary(report)
    assert report["outcome"] == "completed", report["events"]
    for u in report["uavs"]:
        assert u["link"]["loss_rate"] > 0.01, u["link"]  # measured from MAVLink sequence gaps
    assert report["collision_free"] and report["at_or_above_certified"], why
    assert report["formation_error_rms"] <= 0.3, why


def _when_on_path(action, tau=5.0):
    """A live-view callback doing ``action(flight)`` once, ``tau`` s into the path."""
    done = []

    def show(flight):
        if not done and flight.phase == "path" and flight.keeper.tau >= tau:
            done.append(True)
            action(flight)

    return show


def test_ctrl_c_brakes_every_vehicle_and_takes_the_certified_way_home(plan, fleet, tmp_path):
    log, report = _fly(plan, fleet, tmp_path, _when_on_path(lambda f: os.kill(os.getpid(), signal.SIGINT)))
    assert report["outcome"] == "aborted: Ctrl-C", report["events"]
    assert any(e["event"] == "abort: AUTO from the certified end" for e in report["events"])
    assert all(s[-1].phase == "landed" for s in log.samples)
    assert report["collision_free"], _summary(report)
    homes = plan.paths[:, 0, :2]
    ends = np.array([s[-1].position[:2] for s in log.samples])
    assert np.linalg.norm(ends - homes, axis=1).max() < 1.0  # the retrace lands at home


def test_a_vehicle_killed_mid_flight_is_reported_and_the_others_brought_home(plan, fleet, tmp_path):
    log, report = _fly(plan, fleet, tmp_path, _when_on_path(lambda f: fleet[1].process.kill()))
    assert report["lost"] == ["uav2"] and report["outcome"] == "aborted: uav2 lost during path"
    assert [s[-1].phase for s in log.samples] == ["landed"] * 3
    for i in (0, 2):
        assert np.linalg.norm(log.samples[i][-1].position[:2] - plan.paths[i, 0, :2]) < 1.0
    assert end_item(5) == 9
