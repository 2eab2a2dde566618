"""QGroundControl ``.plan`` JSON missions, one file per UAV (docs.qgroundcontrol.com, "Plan File Format").

The firmware chosen (ArduPilot or PX4), multirotor vehicle, relative altitudes. The geofence holds the operation
space as an inclusion polygon and every obstacle the UAV does not fly over as an exclusion circle, inflated by
uav_radius + margin (docs/export.md, "Geofence"). No NaN anywhere (QGC writes NaN for "unchanged" params; JSON has
no NaN, so 0 is used). The key ``thetaplan`` (ignored by QGC) notes the end chosen and the firmware parameters the
certificate assumed.
"""

from __future__ import annotations

import json

import numpy as np

from thetaplan.export.base import ExportOptions, file_stem, register
from thetaplan.export.mission import Mission, plan_missions
from thetaplan.export.site import bounds_ring
from thetaplan.geodesy import LocalFrame
from thetaplan.geometry import axis_distance
from thetaplan.mission import UavMission
from thetaplan.planner import Plan

VEHICLE_MULTIROTOR = 2  # MAV_TYPE_QUADROTOR
ALTITUDE_MODE_RELATIVE = 1  # QGC's AltitudeMode: relative to home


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
            "AltitudeMode": ALTITUDE_MODE_RELATIVE,
        }
        for jump_id, item in enumerate(mission.items, start=1)
    ]


def fenced_obstacles(plan: Plan, flown: UavMission, inflate: float) -> list[int]:
    """The obstacles whose circle, inflated by ``inflate``, no leg of ``flown`` enters horizontally: a QGC/ArduPilot/PX4
    exclusion circle has no height, so an obstacle the UAV flies over (or takes off beside) cannot be fenced."""
    s = plan.scenario
    if not flown.legs:
        return list(range(len(s.obstacles)))
    p0 = np.array([leg.start for leg in flown.legs])
    p1 = np.array([leg.end for leg in flown.legs])
    everywhere = np.full(len(s.obstacles), np.inf)
    rho = axis_distance(p0, p1, s.centers, -everywhere, everywhere).min(axis=0)  # (K,)
    return [int(k) for k in np.flatnonzero(rho - s.radii >= inflate)]


def geofence(plan: Plan, frame: LocalFrame, flown: UavMission, inflate: float) -> dict:
    """The ``geoFence`` object: the bounds as an inclusion polygon, obstacles as exclusion circles."""
    s = plan.scenario
    circles = [{"circle": {"center": [float(v) for v in frame.to_geodetic(s.centers[k])[:2]],
                           "radius": float(s.radii[k] + inflate)}, "inclusion": False, "version": 1}
               for k in fenced_obstacles(plan, flown, inflate)]
    ring = frame.to_geodetic(bounds_ring(s)[:-1])[:, :2].tolist()
    return {"version": 2, "circles": circles, "polygons": [{"inclusion": True, "polygon": ring, "version": 1}]}


def firmware_note(options: ExportOptions) -> dict:
    """What the certificate assumed of the vehicle: the end and the parameters to set before flight."""
    fw = options.autopilot
    if fw.name == "ardupilot":
        params = {"RTL_ALT": round(options.return_alt * 100), "RTL_CLIMB_MIN": round(fw.rtl_climb_min * 100),
                  "RTL_CONE_SLOPE": fw.rtl_cone_slope, "RTL_SPEED": 0, "WPNAV_SPEED_UP": round(fw.climb_speed * 100),
                  "WPNAV_SPEED_DN": round(fw.descent_speed * 100), "LAND_SPEED": round(fw.land_speed * 100)}
    else:
        params = {"RTL_RETURN_ALT": options.return_alt, "RTL_DESCEND_ALT": fw.rtl_descend_alt, "RTL_CONE_ANG": 0,
                  "RTL_TYPE": 0, "MPC_TKO_SPEED": fw.climb_speed, "MPC_Z_V_AUTO_DN": fw.descent_speed,
                  "MPC_LAND_SPEED": fw.land_speed}
    return {"end": options.end, "firmware": fw.name, "parameters": params,
            "note": "the mission certificate assumed these vehicle parameters (units as the firmware's); check them "
                    "before flight"}


def plan_document(plan: Plan, frame: LocalFrame, mission: Mission, options: ExportOptions = ExportOptions()) -> dict:
    """The ``.plan`` JSON object of one UAV's mission."""
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "thetaplan",
        "mission": {
            "version": 2,
            "firmwareType": options.autopilot.autopilot,
            "vehicleType": VEHICLE_MULTIROTOR,
            "cruiseSpeed": mission.speed,
            "hoverSpeed": mission.speed,
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "items": _items(mission),
            "plannedHomePosition": list(mission.home),
        },
        "geoFence": geofence(plan, frame, mission.flown, plan.scenario.formation.uav_radius + options.margin),
        "rallyPoints": {"version": 2, "points": []},
        "thetaplan": firmware_note(options),
    }


@register("plan", "QGroundControl .plan JSON mission per UAV, with the site as a geofence")
def render(plan: Plan, frame: LocalFrame, options: ExportOptions) -> dict[str, str]:
    return {
        f"{file_stem(plan)}-{name}.plan": json.dumps(plan_document(plan, frame, mission, options), indent=2,
                                                     allow_nan=False) + "\n"
        for name, mission in plan_missions(plan, frame, options)
    }
