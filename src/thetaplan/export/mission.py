"""The MAVLink missions of a plan in the ground stations' terms (geodetic positions and frames), shared by the
``waypoints`` and ``plan`` formats.

The items and what they fly are :mod:`thetaplan.mission`'s: home (absolute frame, not a mission item in ``.plan``),
NAV_TAKEOFF to the UAV's first altitude, DO_CHANGE_SPEED, the UAV's path as NAV_WAYPOINTs in the relative-altitude
frame (a hold at the first one so that all UAVs leave together), then the end chosen (``--end``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.export.base import ExportOptions
from thetaplan.geodesy import LocalFrame
from thetaplan.mission import CMD_DO_CHANGE_SPEED, Item, UavMission, plan_missions as model_missions, uav_speeds
from thetaplan.planner import Plan

__all__ = ["Mission", "MissionItem", "mavlink_item", "plan_missions", "uav_speeds"]  # uav_speeds: the model's

# MAV_FRAME
FRAME_GLOBAL = 0  # altitude above mean sea level
FRAME_MISSION = 2  # no position (DO_ commands, RTL)
FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude above home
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
    """A UAV's mission: ``home`` (lat, lon, alt AMSL), the items after home, the cruise speed (m/s) and the legs
    the model flies for it."""

    home: tuple[float, float, float]
    items: list[MissionItem]
    speed: float
    flown: UavMission


def mavlink_item(item: Item, frame: LocalFrame) -> MissionItem:
    """An :class:`~thetaplan.mission.Item` in local metres as a MAVLink item (altitude relative to home, z)."""
    if item.position is None:
        return MissionItem(item.command, FRAME_MISSION, (*item.params, 0.0, 0.0, 0.0))
    lat, lon, alt = (float(v) for v in frame.to_geodetic(np.array(item.position, dtype=float)))
    return MissionItem(item.command, FRAME_GLOBAL_RELATIVE_ALT, (*item.params, lat, lon, alt))


def plan_missions(plan: Plan, frame: LocalFrame, options: ExportOptions) -> list[tuple[str, Mission]]:
    """``(uav name, mission)`` for every UAV of ``plan``."""
    paths = np.stack([u.path for u in plan.uavs])
    out = []
    for flown in model_missions([u.name for u in plan.uavs], paths, options):
        home = frame.to_geodetic(flown.home, amsl=True)
        speed = next(it.params[1] for it in flown.items if it.command == CMD_DO_CHANGE_SPEED)
        out.append((flown.name, Mission((float(home[0]), float(home[1]), float(home[2])),
                                        [mavlink_item(it, frame) for it in flown.items], float(speed), flown)))
    return out
