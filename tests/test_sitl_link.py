"""The MAVLink layer (thetaplan.autopilot.link/sitl): without SITL on fakes and hand-worked cases, with SITL
(tests/sitl_support.py skips otherwise) on one real ArduCopter."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from thetaplan.autopilot import sitl
from thetaplan.autopilot.link import (FENCE, CommandRejected, Recorder, Vehicle, VehicleTimeout, _item_of, fence_items,
                                      mavlink, mission_differences, read_waypoints)
from thetaplan.export.mission import MissionItem
from sitl_support import needs_sitl, one_worker

WAYPOINTS = ("QGC WPL 110\n"
             "0\t1\t0\t16\t0\t0\t0\t0\t-33.87564938\t151.19126847\t20\t1\n"
             "1\t0\t3\t22\t0\t0\t0\t0\t-33.87564938\t151.19126847\t12\t1\n"
             "2\t0\t2\t178\t1\t5\t-1\t0\t0.00000000\t0.00000000\t0\t1\n"
             "3\t0\t3\t16\t2\t0\t0\t0\t-33.87560000\t151.19130000\t12\t1\n"
             "4\t0\t3\t21\t0\t0\t0\t0\t-33.87560000\t151.19130000\t0\t1\n")


def test_home_argument_is_lat_lon_alt_heading():
    assert sitl.Home(-33.5, 151.25, 20, 90).arg() == "-33.50000000,151.25000000,20.000,90.0"


def test_binary_from_environment_and_reason_when_missing(monkeypatch, tmp_path):
    missing = tmp_path / "arducopter"
    monkeypatch.setenv(sitl.ENV_BINARY, str(missing))
    assert sitl.sitl_binary() == missing
    assert sitl.sitl_unavailable() == (f"ArduCopter SITL not found at {missing} "
                                       "(set THETAPLAN_SITL to the arducopter binary)")
    monkeypatch.delenv(sitl.ENV_BINARY)
    assert sitl.sitl_binary() == sitl.REPO_ROOT.parent / "shared" / "sitl" / "arducopter"


def test_instances_are_locked_and_skip_busy_ports(monkeypatch, tmp_path):
    monkeypatch.setattr(sitl, "LOCK_DIR", tmp_path)
    start = 150
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", sitl.instance_ports(start)[0]))
        busy.listen()
        first, fd1 = sitl._claim_instance(start)
        second, fd2 = sitl._claim_instance(start)
    assert first > start and second > first  # start's port is taken; first's lock is held
    assert sitl.instance_ports(first) == (5760 + 10 * first, 5762 + 10 * first, 5763 + 10 * first)


def test_waypoints_text_reads_as_items():
    items = read_waypoints(WAYPOINTS)
    assert [it.command for it in items] == [16, 22, 178, 16, 21]
    assert items[2] == MissionItem(178, 2, (1, 5, -1, 0, 0, 0, 0), True)
    assert items[3].params[4:] == (-33.8756, 151.1913, 12.0)


def test_mission_item_int_round_trip():
    vehicle = Vehicle(None)
    mav = mavlink.MAVLink(None, srcSystem=1)
    for item in read_waypoints(WAYPOINTS):
        decoded = mav.decode(bytearray(vehicle._item_msg(3, item, 0).pack(mav)))
        assert decoded.seq == 3
        assert mission_differences([item, item], [item, _item_of(decoded)]) == []


def test_mission_differences_name_what_changed():
    sent = read_waypoints(WAYPOINTS)
    kept = list(sent)
    kept[2] = MissionItem(178, 0, (1, 5, -1, 0, 0, 0, 0), True)  # frame of a DO_ item: not compared
    kept[3] = MissionItem(16, 3, (2.4, 0, 0, 0, -33.8756, 151.1913, 12.004), True)  # hold in whole seconds, 4 mm
    kept[4] = MissionItem(21, 3, (0, 0, 0, 1, -33.8756, 151.1913, 0), True)  # param4 sent 0: the firmware's default
    assert mission_differences(sent, kept) == []
    kept[3] = MissionItem(16, 3, (2, 0, 0, 0, -33.8756003, 151.1913, 12.5), True)
    assert mission_differences(sent, kept) == ["item 3: param5 -33.8756003, sent -33.8756",
                                                "item 3: param7 12.5, sent 12"]
    assert mission_differences(sent, kept[:3]) == ["3 items kept, 5 sent"]


def test_fence_items_from_a_plan_geofence():
    fence = {"polygons": [{"polygon": [[1, 2], [3, 4], [5, 6]], "inclusion": True}],
             "circles": [{"circle": {"center": [7, 8], "radius": 9.5}, "inclusion": False}]}
    items = fence_items(fence)
    assert [it.command for it in items] == [5001, 5001, 5001, 5004]
    assert items[0].params == (3, 0, 0, 0, 1, 2, 0) and items[3].params == (9.5, 0, 0, 0, 7, 8, 0)


class _FakeMav:
    """Answers every COMMAND_LONG with the next of ``results`` (None: no answer)."""

    def __init__(self, vehicle, results):
        self.vehicle, self.results, self.sent = vehicle, list(results), []

    def command_long_send(self, target_system, target_component, command, confirmation, *params):
        self.sent.append((command, confirmation))
        result = self.results.pop(0)
        if result is not None:
            self.vehicle._dispatch(mavlink.MAVLink_command_ack_message(command, result))


def _fake(results):
    vehicle = Vehicle(None)
    vehicle.conn = type("Conn", (), {})()
    vehicle.conn.mav = _FakeMav(vehicle, results)
    return vehicle


def test_command_retries_without_ack_and_waits_while_in_progress():
    vehicle = _fake([None, mavlink.MAV_RESULT_IN_PROGRESS])
    vehicle.conn.mav.results.append(None)
    with pytest.raises(VehicleTimeout):
        vehicle.command(400, 1, timeout=0.2, retries=1)  # no ACK, then only IN_PROGRESS
    assert vehicle.conn.mav.sent == [(400, 0), (400, 1)]
    vehicle = _fake([None, mavlink.MAV_RESULT_ACCEPTED])
    vehicle.time_boot_ms = 4200  # the vehicle's clock in its last stamped message
    ack = vehicle.command(400, 1, timeout=0.4, retries=1)
    assert (ack.result, ack.vehicle_time_ms) == (mavlink.MAV_RESULT_ACCEPTED, 4200)
    assert vehicle.conn.mav.sent == [(400, 0), (400, 1)]


def test_command_rejected_names_command_and_result():
    vehicle = _fake([mavlink.MAV_RESULT_DENIED])
    with pytest.raises(CommandRejected, match="MAV_CMD_COMPONENT_ARM_DISARM rejected .MAV_RESULT_DENIED"):
        vehicle.command(400, 1, timeout=0.2)


def test_recorder_logs_on_the_vehicle_clock():
    vehicle = Vehicle(None)
    with Recorder(vehicle) as rec:
        vehicle._dispatch(mavlink.MAVLink_global_position_int_message(1500, -338756494, 1511912685, 52000, 32000,
                                                                      100, -200, 50, 0))
        vehicle._dispatch(mavlink.MAVLink_mission_item_reached_message(4))
        vehicle._dispatch(mavlink.MAVLink_local_position_ned_message(1550, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3))
    vehicle._dispatch(mavlink.MAVLink_mission_item_reached_message(5))  # after the block: not logged
    assert rec.global_rows == [pytest.approx((1500, -33.8756494, 151.1912685, 52.0, 32.0, 1.0, -2.0, 0.5))]
    assert rec.local_rows == [pytest.approx((1550, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3))]
    assert rec.events == [(1500, "reached", 4)] and rec.event_time("reached", 4) == 1500
    assert vehicle.time_boot_ms == 1550


@needs_sitl
@one_worker
def test_one_arducopter_end_to_end(tmp_path):
    """Version, readiness, parameters, mission and fence round trips, GUIDED take-off to 5 m, LAND, disarm."""
    speedup = 5
    home = sitl.Home(-33.87564938, 151.19126847, 20, 0)
    with sitl.SitlFleet([home], speedup=speedup) as fleet, \
            Vehicle.connect(fleet[0].url, alive=fleet[0].alive, name="uav1") as v:
        assert (v.target_system, v.target_component) == (1, 1)
        info = v.autopilot_info()
        assert info.is_ardupilot and info.version[0] == 4 and info.vehicle_type == mavlink.MAV_TYPE_QUADROTOR
        v.wait_ready(120)
        assert v.get_param("WPNAV_SPEED") == 1000  # ArduCopter's default, cm/s
        assert v.set_param("WPNAV_RADIUS", 150) == 150
        items = read_waypoints(WAYPOINTS)
        v.upload_mission(items)  # verified by reading it back
        assert [it.command for it in v.download_mission()] == [16, 22, 178, 16, 21]
        fence = fence_items({"circles": [{"circle": {"center": [-33.8756, 151.1915], "radius": 5}}]})
        v.upload_mission(fence, FENCE)
        assert v.download_mission(FENCE)[0].params[0] == 5
        v.stream_position(20)
        with Recorder(v) as rec:
            v.arm(60)
            v.takeoff(5)
            v.wait_for("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 4700, 60 / speedup + 30, "5 m up")
            v.land()
            v.wait_disarmed(120 / speedup + 60)
        t = [row[0] for row in rec.global_rows]
        assert len(t) / ((t[-1] - t[0]) / 1000) >= 10  # >= 10 Hz of simulated time
        assert max(row[4] for row in rec.global_rows) == pytest.approx(5, abs=0.5)
        assert abs(rec.global_rows[-1][4]) < 0.3  # landed at home


FLEET_SCRIPT = """
import sys, time
from thetaplan.autopilot.sitl import Home, SitlFleet
with SitlFleet([Home(-33.8756, 151.1912, 20)]) as fleet:
    print(fleet[0].process.pid, fleet.folder, flush=True)
    time.sleep(120)
"""


def _gone(pid: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


@needs_sitl
@one_worker
@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=lambda s: s.name)
def test_sitl_is_stopped_when_its_owner_is_terminated_interrupted_or_killed(how):
    """SIGTERM and Ctrl-C leave the ``with`` block (SITL stopped, its folder removed); SIGKILL of the owner takes
    SITL down with it (PR_SET_PDEATHSIG)."""
    owner = subprocess.Popen([sys.executable, "-c", FLEET_SCRIPT], stdout=subprocess.PIPE, text=True,
                             env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    try:
        pid, folder = owner.stdout.readline().split()
        owner.send_signal(how)
        owner.wait(30)
        assert _gone(int(pid)), f"SITL (pid {pid}) survived {how.name} of its owner"
        if how != signal.SIGKILL:
            assert not Path(folder).exists()
    finally:
        owner.kill()
        owner.wait()
