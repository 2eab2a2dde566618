"""The MAVLink mission of one UAV, shared by the ``waypoints`` and ``plan`` formats.

Home (absolute frame, not a mission item in ``.plan``), NAV_TAKEOFF to the UAV's first altitude, DO_CHANGE_SPEED,
the UAV's path as NAV_WAYPOINTs in the relative-altitude frame (or, by ``ExportOptions.alt_frame``, above the
terrain or above sea level), then RTL or LAND at the target. Home is on the ground under the path's start.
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
FRAME_GLOBAL_TERRAIN_ALT = 10  # altitude above the terrain, by the autopilot's own terrain data
ALTITUDE_FRAMES = {"relative": FRAME_GLOBAL_RELATIVE_ALT, "terrain": FRAME_GLOBAL_TERRAIN_ALT, "amsl": FRAME_GLOBAL}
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


def _at(command: int, lat_lon_alt: np.ndarray, frame: int = FRAME_GLOBAL_RELATIVE_ALT,
        head: tuple[float, float, float, float] = (0, 0, 0, 0)) -> MissionItem:
    lat, lon, alt = (float(v) for v in lat_lon_alt)
    return MissionItem(command, frame, (*head, lat, lon, alt))


def mission_altitudes(z: np.ndarray, ground: np.ndarray, origin_alt: float, alt_frame: str) -> np.ndarray:
    """Local heights ``z`` ``(L,)`` over ground heights ``ground`` ``(L,)`` as altitudes in ``alt_frame``: above home
    (the ground under the first point), above the terrain below each point, or above sea level."""
    if alt_frame == "terrain":
        return z - ground
    if alt_frame == "amsl":
        return z + origin_alt
    return z - ground[0]


def build_mission(path: np.ndarray, frame: LocalFrame, speed: float, options: ExportOptions,
                  ground: np.ndarray | None = None) -> Mission:
    """The mission flying ``path`` ``(L, 3)`` (local metres) at ``speed`` m/s; ``ground`` ``(L,)`` the terrain's
    height under its nodes (None: flat ground at z = 0).

    Home is the point on the ground below the path's start, at the origin's altitude AMSL plus the ground's height.
    """
    ground = np.zeros(len(path)) if ground is None else ground
    geo = frame.to_geodetic(path)  # lat, lon, z
    geo[:, 2] = mission_altitudes(path[:, 2], ground, frame.origin.alt, options.alt_frame)
    home = frame.to_geodetic(np.array([path[0, 0], path[0, 1], ground[0]]), amsl=True)
    alt_frame = ALTITUDE_FRAMES[options.alt_frame]
    items = [
        _at(CMD_NAV_TAKEOFF, geo[0], alt_frame),
        MissionItem(CMD_DO_CHANGE_SPEED, FRAME_MISSION, (SPEED_TYPE_GROUND, float(speed), THROTTLE_NO_CHANGE, 0, 0, 0, 0)),
        *(_at(CMD_NAV_WAYPOINT, g, alt_frame) for g in geo),
    ]
    if options.end == "land":
        ends = ground[[0, -1]]  # on the ground at the target, in the same frame
        land = mission_altitudes(ends, ends, frame.origin.alt, options.alt_frame)[-1]
        items.append(_at(CMD_NAV_LAND, np.array([geo[-1, 0], geo[-1, 1], land]), alt_frame))
    else:
        items.append(MissionItem(CMD_NAV_RETURN_TO_LAUNCH, FRAME_MISSION, (0, 0, 0, 0, 0, 0, 0)))
    return Mission((float(home[0]), float(home[1]), float(home[2])), items, float(speed))


def plan_missions(plan: Plan, frame: LocalFrame, options: ExportOptions) -> list[tuple[str, Mission]]:
    """``(uav name, mission)`` for every UAV of ``plan``."""
    paths = np.stack([u.path for u in plan.uavs])
    speeds = uav_speeds(paths, options.speed)
    ground = [plan.scenario.ground_height(u.path[:, :2]) for u in plan.uavs]
    return [(u.name, build_mission(u.path, frame, v, options, g)) for u, v, g in zip(plan.uavs, speeds, ground)]
