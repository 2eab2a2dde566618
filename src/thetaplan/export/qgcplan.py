"""QGroundControl ``.plan`` JSON missions, one file per UAV (docs.qgroundcontrol.com, "Plan File Format").

ArduPilot firmware, multirotor vehicle, relative altitudes (or those of ``--alt-frame``); the operation space is an
inclusion geofence polygon, and the obstacles that reach the space's top (``export.site.no_fly``) are exclusion
circles and polygons.
No NaN anywhere (QGC writes NaN for "unchanged" params; JSON has no NaN, so 0 is used).
"""

from __future__ import annotations

import json

import numpy as np

from thetaplan.export.base import ExportOptions, file_stem, register
from thetaplan.export.mission import FRAME_GLOBAL, FRAME_GLOBAL_TERRAIN_ALT, Mission, plan_missions
from thetaplan.export.site import bounds_ring, no_fly, obstacle_rings
from thetaplan.geodesy import LocalFrame
from thetaplan.planner import Plan
from thetaplan.scenario import Obstacle

FIRMWARE_ARDUPILOT = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
VEHICLE_MULTIROTOR = 2  # MAV_TYPE_QUADROTOR
ALTITUDE_MODE_RELATIVE = 1  # QGC's AltitudeMode: relative to home
ALTITUDE_MODES = {FRAME_GLOBAL: 2, FRAME_GLOBAL_TERRAIN_ALT: 4}  # QGC's Absolute, TerrainFrame; else Relative


def _mode(mission: Mission) -> int:
    """QGC's AltitudeMode of the mission's positions (the first item is the take-off)."""
    return ALTITUDE_MODES.get(mission.items[0].frame, ALTITUDE_MODE_RELATIVE)


def _items(mission: Mission) -> list[dict]:
    return [
        {
            "type": "SimpleItem",
            "command": item.command,
            "frame": item.frame,
            "params": list(item.params),
            "autoContinue": item.autocontinue,
            "doJumpId": jump_id,
            "AMSLAltAboveTerrain": None,
            "Altitude": item.params[6],
            "AltitudeMode": _mode(mission),
        }
        for jump_id, item in enumerate(mission.items, start=1)
    ]


def plan_document(plan: Plan, frame: LocalFrame, mission: Mission) -> dict:
    """The ``.plan`` JSON object of one UAV's mission."""
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "thetaplan",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_ARDUPILOT,
            "vehicleType": VEHICLE_MULTIROTOR,
            "cruiseSpeed": mission.speed,
            "hoverSpeed": mission.speed,
            "globalPlanAltitudeMode": _mode(mission),
            "items": _items(mission),
            "plannedHomePosition": list(mission.home),
        },
        "geoFence": geofence(plan, frame),
        "rallyPoints": {"version": 2, "points": []},
    }


def geofence(plan: Plan, frame: LocalFrame) -> dict:
    """The operation space (inclusion polygon), then the no-fly obstacles: cylinders as exclusion circles, prisms
    as exclusion polygons of their exterior ring (vertices not repeated, as QGC writes them)."""
    s = plan.scenario

    def latlon(ring):
        return frame.to_geodetic(ring[:-1])[:, :2].tolist()

    polygons = [{"inclusion": True, "polygon": latlon(bounds_ring(s)), "version": 1}]
    circles = []
    for k in no_fly(s):
        ob = s.obstacles[k]
        if isinstance(ob, Obstacle):
            center = frame.to_geodetic(np.array(ob.center))[:2].tolist()
            circles.append({"circle": {"center": center, "radius": ob.radius}, "inclusion": False, "version": 1})
        else:
            polygons.append({"inclusion": False, "polygon": latlon(obstacle_rings(s, k, 0.0)[0]), "version": 1})
    return {"version": 2, "circles": circles, "polygons": polygons}


@register("plan", "QGroundControl .plan JSON mission per UAV")
def render(plan: Plan, frame: LocalFrame, options: ExportOptions) -> dict[str, str]:
    return {
        f"{file_stem(plan)}-{name}.plan": json.dumps(plan_document(plan, frame, mission), indent=2, allow_nan=False) + "\n"
        for name, mission in plan_missions(plan, frame, options)
    }
