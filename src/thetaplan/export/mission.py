"""The MAVLink mission of one UAV, shared by the ``waypoints`` and ``plan`` formats.

Home (absolute frame, not a mission item in ``.plan``), NAV_TAKEOFF to the UAV's first altitude, DO_CHANGE_SPEED,
the UAV's path as NAV_WAYPOINTs in the relative-altitude frame, then RTL or LAND at the target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.cost import path_length
from thetaplan.export.base import ExportOptions
from thetaplan.geodesy import LocalFrame
from thetaplan.planner import Plan

# MAV_FRAME
FRAME_GLOBAL = 0  # altitude above mean sea level
FRAME_MISSION = 2  # no position (DO_ commands, RTL)
FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude above home
# MAV_CMD
CMD_NAV_WAYPOINT = 16
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_CHANGE_SPEED = 178
SPEED_TYPE_GROUND = 1  # DO_CHANGE_SPEED param1
THROTTLE_NO_CHANGE = -1  # DO_CHANGE_SPEED param3


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink mission item: ``params`` are param1..param7 (param5..7 = lat, lon, alt for positions)."""

    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]
    autocontinue: bool = True


@dataclass(frozen=True)
class Mission:
    """A UAV's mission: ``home`` (lat, lon, alt AMSL), the items after home and the cruise speed, m/s."""

    home: tuple[float, float, float]
    items: list[MissionItem]
    speed: float


def uav_speeds(paths: np.ndarray, speed: float) -> np.ndarray:
    """Cruise speed per UAV so that all arrive together: ``speed`` on the longest path, the others scaled by their
    length ratio. Paths ``(N, L, 3)`` → ``(N,)`` m/s."""
    lengths = path_length(paths)
    longest = lengths.max()
    return speed * lengths / longest if longest > 0 else np.full(len(paths), speed)


def _at(command: int, lat_lon_alt: np.ndarray, head: tuple[float, float, float, float] = (0, 0, 0, 0)) -> MissionItem:
    lat, lon, alt = (float(v) for v in lat_lon_alt)
    return MissionItem(command, FRAME_GLOBAL_RELATIVE_ALT, (*head, lat, lon, alt))


def build_mission(path: np.ndarray, frame: LocalFrame, speed: float, options: ExportOptions) -> Mission:
    """The mission flying ``path`` ``(L, 3)`` (local metres) at ``speed`` m/s.

    Home is the point on the ground below the path's start, at the origin's altitude AMSL.
    """
    geo = frame.to_geodetic(path)  # lat, lon, altitude above the origin
    home = frame.to_geodetic(np.array([path[0, 0], path[0, 1], 0.0]), amsl=True)
    items = [
        _at(CMD_NAV_TAKEOFF, geo[0]),
        MissionItem(CMD_DO_CHANGE_SPEED, FRAME_MISSION, (SPEED_TYPE_GROUND, float(speed), THROTTLE_NO_CHANGE, 0, 0, 0, 0)),
        *(_at(CMD_NAV_WAYPOINT, g) for g in geo),
    ]
    if options.end == "land":
        items.append(_at(CMD_NAV_LAND, np.array([geo[-1, 0], geo[-1, 1], 0.0])))
    else:
        items.append(MissionItem(CMD_NAV_RETURN_TO_LAUNCH, FRAME_MISSION, (0, 0, 0, 0, 0, 0, 0)))
    return Mission((float(home[0]), float(home[1]), float(home[2])), items, float(speed))


def plan_missions(plan: Plan, frame: LocalFrame, options: ExportOptions) -> list[tuple[str, Mission]]:
    """``(uav name, mission)`` for every UAV of ``plan``."""
    paths = np.stack([u.path for u in plan.uavs])
    speeds = uav_speeds(paths, options.speed)
    return [(u.name, build_mission(u.path, frame, v, options)) for u, v in zip(plan.uavs, speeds)]
