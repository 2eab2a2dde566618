"""What ``fly`` needs of a vehicle: the methods of :class:`thetaplan.autopilot.link.Vehicle` it calls, as a Protocol
(the tests' fake vehicle implements the same), and the conversions between the plan's local frame and MAVLink's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from thetaplan.site.geodesy import LocalFrame


@dataclass(frozen=True)
class State:
    """One vehicle state as the ground station received it: ``time_s`` the vehicle's own clock (boot time, simulated
    in SITL), ``received_s`` the ground station's monotonic clock; position lat/lon (deg), ``rel_alt`` (m above its
    home), velocity north/east/down (m/s)."""

    time_s: float
    received_s: float
    lat: float
    lon: float
    rel_alt: float
    velocity_ned: tuple[float, float, float]
    armed: bool = False
    mode: str = ""


class FlightVehicle(Protocol):
    """The vehicle link ``fly`` drives (one MAVLink connection per vehicle)."""

    url: str

    def describe(self) -> dict: ...  # {"autopilot", "type", "version"} from HEARTBEAT and AUTOPILOT_VERSION

    def navigation_ready(self, timeout: float) -> tuple[bool, str]: ...  # 3-D fix and a ready EKF, or what is missing

    def state(self) -> State | None: ...  # the newest state received (None before the first)

    def get_param(self, name: str) -> float | None: ...

    def set_param(self, name: str, value: float) -> bool: ...  # set, then read back equal

    def upload(self, mission: Sequence, fence: Sequence) -> None: ...  # both verified by read-back, or raises

    def set_mode(self, mode: str) -> bool: ...

    def arm(self) -> bool: ...

    def takeoff(self, altitude: float) -> bool: ...

    def guided_target(self, lat: float, lon: float, rel_alt: float, velocity_ned: Sequence[float],
                      acceleration_ned: Sequence[float]) -> None: ...

    def command_long(self, command: int, *params: float) -> bool: ...  # COMMAND_LONG, True when accepted

    def start_mission_at(self, seq: int) -> bool: ...  # AUTO from item ``seq``, acknowledged

    def heartbeat(self) -> None: ...  # the ground station's HEARTBEAT (what FS_GCS_ENABLE watches)

    def ping(self) -> None: ...  # a TIMESYNC request: its answer measures the link's round trip

    def link_stats(self) -> dict: ...  # {"received", "lost", "round_trip_s"}: MAVLink sequence numbers, TIMESYNC


def ned_from_local(vectors: np.ndarray, axes: str) -> np.ndarray:
    """Local vectors ``(..., 3)`` (``NEU`` or ``ENU``, z up) → north, east, down."""
    v = np.asarray(vectors, dtype=float)
    north, east = (v[..., 0], v[..., 1]) if axes == "NEU" else (v[..., 1], v[..., 0])
    return np.stack([north, east, -v[..., 2]], axis=-1)


def local_from_ned(vectors: np.ndarray, axes: str) -> np.ndarray:
    """Inverse of :func:`ned_from_local`."""
    v = np.asarray(vectors, dtype=float)
    x, y = (v[..., 0], v[..., 1]) if axes == "NEU" else (v[..., 1], v[..., 0])
    return np.stack([x, y, -v[..., 2]], axis=-1)


def local_position(state: State, frame: LocalFrame, home_z: float) -> np.ndarray:
    """A state's position in the plan's local metres: its altitude is above its home, at local height ``home_z``."""
    return frame.to_local(np.array([state.lat, state.lon, state.rel_alt + home_z]))
