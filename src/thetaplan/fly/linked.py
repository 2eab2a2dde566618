""":class:`thetaplan.autopilot.link.Vehicle` as the :class:`~thetaplan.fly.vehicle.FlightVehicle` that ``fly``
drives: its failures become ``False`` or a sentence (the flight decides what to do), positions become
:class:`~thetaplan.fly.vehicle.State`."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Sequence

from thetaplan.autopilot.link import FENCE, MISSION, Vehicle, VehicleError, mavlink
from thetaplan.fly.vehicle import State

TELEMETRY_HZ = 20.0  # GLOBAL_POSITION_INT per second of the vehicle's clock
HEARTBEAT_PERIOD_S = 0.2  # GCS HEARTBEAT between blocking commands: FS_GCS_TIMEOUT (5 s) holds for SITL up to 25×


class LinkedVehicle:
    """One vehicle over its MAVLink link; ``tlog``: the file its received messages are logged to (pymavlink)."""

    def __init__(self, vehicle: Vehicle, url: str, tlog: Path | None = None):
        self.vehicle, self.url = vehicle, url
        self._round_trips: list[float] = []
        if tlog is not None:
            vehicle.conn.setup_logfile(str(tlog), mode="wb")
        vehicle.add_listener(self._timesync)
        vehicle.stream_position(TELEMETRY_HZ)

    @classmethod
    def connect(cls, url: str, name: str, timeout: float, tlog: Path | None = None) -> "LinkedVehicle":
        vehicle = Vehicle.connect(url, timeout=timeout, name=name, heartbeat_period=HEARTBEAT_PERIOD_S)
        try:
            return cls(vehicle, url, tlog)
        except BaseException:
            vehicle.close()
            raise

    def close(self) -> None:
        self.vehicle.close()

    def describe(self) -> dict:
        info = self.vehicle.autopilot_info()
        return {"autopilot": info.autopilot, "type": info.vehicle_type, "version": info.describe()}

    def navigation_ready(self, timeout: float) -> tuple[bool, str]:
        try:
            self.vehicle.wait_ready(timeout)
        except VehicleError as exc:
            return False, str(exc)
        gps = self.vehicle.latest.get("GPS_RAW_INT")
        return True, f"3-D fix ({getattr(gps, 'satellites_visible', '?')} satellites), EKF ready, pre-arm checks pass"

    def state(self) -> State | None:
        msg = self.vehicle.latest.get("GLOBAL_POSITION_INT")
        if msg is None:
            return None
        received = time.monotonic() - (time.time() - msg._timestamp)  # pymavlink's wall stamp on the monotonic clock
        return State(msg.time_boot_ms / 1000.0, received, msg.lat * 1e-7, msg.lon * 1e-7, msg.relative_alt * 1e-3,
                     (msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01), self.vehicle.armed, self.vehicle.mode)

    def get_param(self, name: str) -> float | None:
        try:
            return self.vehicle.get_param(name)
        except VehicleError:
            return None

    def set_param(self, name: str, value: float) -> bool:
        try:
            self.vehicle.set_param(name, value)
        except VehicleError:
            return False
        return True

    def upload(self, mission: Sequence, fence: Sequence) -> None:
        """Fence first (FENCE_ENABLE needs it), then the mission, each read back and compared (VehicleError)."""
        self.vehicle.upload_mission(list(fence), FENCE)
        self.vehicle.upload_mission(list(mission), MISSION)

    def set_mode(self, mode: str) -> bool:
        return self._ok(self.vehicle.set_mode, mode)

    def arm(self) -> bool:
        return self._ok(self.vehicle.arm)

    def takeoff(self, altitude: float) -> bool:
        return self._ok(self.vehicle.takeoff, altitude)

    def guided_target(self, lat, lon, rel_alt, velocity_ned, acceleration_ned) -> None:
        try:
            self.vehicle.goto_global(lat, lon, rel_alt, tuple(map(float, velocity_ned)),
                                     acceleration=tuple(map(float, acceleration_ned)))
        except VehicleError:
            pass  # a lost link shows as the state's age

    def command_long(self, command: int, *params: float) -> bool:
        return self._ok(self.vehicle.command, command, *params)

    def start_mission_at(self, seq: int) -> bool:
        """The mission's current item set to ``seq`` (MAV_CMD_DO_SET_MISSION_CURRENT), then AUTO: it resumes there."""
        return self._ok(self.vehicle.command, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, seq) and self.set_mode("AUTO")

    def _timesync(self, msg) -> None:
        if msg.get_type() == "TIMESYNC" and msg.tc1 != 0 and msg.ts1 > 0:
            self._round_trips.append(time.monotonic_ns() * 1e-9 - msg.ts1 * 1e-9)

    def heartbeat(self) -> None:
        """A GCS HEARTBEAT now: sent by the control loop on the vehicles' clock, so a ground station whose loop stops
        (or a SITL sped up beyond the link's once-a-second heartbeat) is seen as lost by FS_GCS_ENABLE."""
        try:
            self.vehicle.send("heartbeat_send", mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        except VehicleError:
            pass

    def ping(self) -> None:
        """A TIMESYNC request stamped with the ground station's monotonic clock; the answer gives the round trip."""
        try:
            self.vehicle.send("timesync_send", 0, time.monotonic_ns())
        except VehicleError:
            pass

    def link_stats(self) -> dict:
        conn = self.vehicle.conn
        trips = sorted(self._round_trips)
        return {"received": int(conn.mav_count), "lost": int(conn.mav_loss),
                "loss_rate": conn.mav_loss / max(1, conn.mav_count + conn.mav_loss),
                "round_trip_median_s": trips[len(trips) // 2] if trips else None,
                "round_trip_max_s": trips[-1] if trips else None, "pings_answered": len(trips)}

    @staticmethod
    def _ok(call, *args) -> bool:
        try:
            call(*args)
        except VehicleError:
            return False
        return True
