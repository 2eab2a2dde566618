"""What is uploaded to each vehicle: its certified mission (the exported ``.plan``'s items, home first) and its
geofence (the ``.plan``'s fence as MAVLink fence items) — the same objects export writes (docs/export.md)."""

from __future__ import annotations

from dataclasses import dataclass

from thetaplan.export.base import ExportOptions
from thetaplan.export.mission import FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, Mission, MissionItem, plan_missions
from thetaplan.export.qgcplan import geofence
from thetaplan.geodesy import LocalFrame

CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001  # param1: the polygon's vertex count
CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004  # param1: radius, m
CMD_NAV_HOME = 16  # item 0 of a mission is home, a NAV_WAYPOINT the autopilot replaces with its own


@dataclass(frozen=True)
class Upload:
    """One vehicle's mission (item 0 its planned home) and fence items, and the mission as modelled."""

    name: str
    mission: list[MissionItem]
    fence: list[MissionItem]
    planned: Mission


def fence_items(fence: dict) -> list[MissionItem]:
    """A ``.plan`` ``geoFence`` object as MAVLink fence items (MAV_MISSION_TYPE_FENCE, frame GLOBAL)."""
    items = []
    for polygon in fence["polygons"]:
        command = CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if polygon["inclusion"] else CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        count = float(len(polygon["polygon"]))
        items += [MissionItem(command, FRAME_GLOBAL, (count, 0.0, 0.0, 0.0, lat, lon, 0.0)) for lat, lon in polygon["polygon"]]
    for circle in fence["circles"]:
        (lat, lon), radius = circle["circle"]["center"], circle["circle"]["radius"]
        items.append(MissionItem(CMD_NAV_FENCE_CIRCLE_EXCLUSION, FRAME_GLOBAL, (float(radius), 0.0, 0.0, 0.0, lat, lon, 0.0)))
    return items


def uploads(plan, frame: LocalFrame, options: ExportOptions) -> list[Upload]:
    """Every UAV's mission and fence, as ``thetaplan export --format plan`` writes them."""
    inflate = plan.scenario.formation.uav_radius + options.margin
    out = []
    for name, mission in plan_missions(plan, frame, options):
        lat, lon, alt = mission.home
        home = MissionItem(CMD_NAV_HOME, FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0, lat, lon, alt))
        out.append(Upload(name, [home, *mission.items], fence_items(geofence(plan, frame, mission.flown, inflate)), mission))
    return out


__all__ = ["FRAME_GLOBAL_RELATIVE_ALT", "Upload", "fence_items", "uploads"]
