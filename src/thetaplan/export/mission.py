"""The MAVLink missions of a plan in the ground stations' terms (geodetic positions and frames), shared by the
``waypoints`` and ``plan`` formats.

The items and what they fly are :mod:`thetaplan.mission`'s: home (absolute frame, not a mission item in ``.plan``)
on the ground under the path's start, NAV_TAKEOFF to the UAV's first altitude, DO_CHANGE_SPEED, the UAV's path as
NAV_WAYPOINTs (a NAV_DELAY after the first one so that all UAVs leave together), then the end chosen (``--end``).
Altitudes are relative to home, or by ``ExportOptions.alt_frame`` above the terrain or above sea level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.export.base import ExportOptions
from thetaplan.mission import CMD_DO_CHANGE_SPEED, Item, UavMission, uav_missions, uav_speeds
from thetaplan.plans import Plan
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.schema import Scenario

__all__ = ["Mission", "MissionItem", "mavlink_item", "plan_missions", "uav_speeds"]  # uav_speeds: the model's

# MAV_FRAME
FRAME_GLOBAL = 0  # altitude above mean sea level
FRAME_MISSION = 2  # no position (DO_ commands, RTL)
FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude above home
FRAME_GLOBAL_TERRAIN_ALT = 10  # altitude above the terrain, by the autopilot's own terrain data
ALTITUDE_FRAMES = {"relative": FRAME_GLOBAL_RELATIVE_ALT, "terrain": FRAME_GLOBAL_TERRAIN_ALT, "amsl": FRAME_GLOBAL}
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


def mission_altitude(z: float, ground: float, home_ground: float, origin_alt: float, alt_frame: str) -> float:
    """A local height ``z`` over ground ``ground`` as an altitude in ``alt_frame``: above home (the ground under the
    path's start, ``home_ground``), above the terrain below the point, or above sea level."""
    if alt_frame == "terrain":
        return z - ground
    if alt_frame == "amsl":
        return z + origin_alt
    return z - home_ground


def mavlink_item(item: Item, frame: LocalFrame, scenario: Scenario, home_ground: float,
                 alt_frame: str = "relative") -> MissionItem:
    """An :class:`~thetaplan.mission.Item` in local metres as a MAVLink item in ``alt_frame``."""
    if item.position is None:
        return MissionItem(item.command, FRAME_MISSION, (*item.params, 0.0, 0.0, 0.0))
    position = np.array(item.position, dtype=float)
    lat, lon, _ = (float(v) for v in frame.to_geodetic(position))
    ground = float(scenario.ground_height(position[:2]))
    alt = mission_altitude(float(position[2]), ground, home_ground, frame.origin.alt, alt_frame)
    return MissionItem(item.command, ALTITUDE_FRAMES[alt_frame], (*item.params, lat, lon, alt))


def plan_missions(plan: Plan, frame: LocalFrame, options: ExportOptions) -> list[tuple[str, Mission]]:
    """``(uav name, mission)`` for every UAV of ``plan``."""
    out = []
    for flown in uav_missions(plan.names, plan.paths, options, plan.scenario.ground_height):
        home = frame.to_geodetic(flown.home, amsl=True)
        speed = next(it.params[1] for it in flown.items if it.command == CMD_DO_CHANGE_SPEED)
        items = [mavlink_item(it, frame, plan.scenario, float(flown.home[2]), options.alt_frame) for it in flown.items]
        out.append((flown.name, Mission((float(home[0]), float(home[1]), float(home[2])), items, float(speed), flown)))
    return out
