"""The ArduPilot Copter parameters a flight relies on: what the mission certificate assumed, the geofence and the
vehicles' own failsafes (docs/fly.md, "Parameters").

Each :class:`Requirement` says how a value read back from a vehicle is judged: equal (to a tolerance), or at least
a value (a speed limit that must not be below the mission's speed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from thetaplan.export.base import ExportOptions
from thetaplan.export.qgcplan import firmware_note
from thetaplan.plans import Plan

# FENCE_TYPE bits: 1 maximum altitude, 2 circle about home, 4 polygons (inclusion and exclusion), 8 minimum altitude.
FENCE_ALT_MAX_BIT, FENCE_POLYGON_BIT = 1, 4
FENCE_ACTION_BRAKE_OR_LAND = 4  # a breach brakes (lands if brake is impossible): no RTL across the obstacles
FS_GCS_SMART_RTL_OR_LAND = 4  # lost ground station: retrace the flown path home (SmartRTL), else land
FS_GCS_TIMEOUT_S = 5.0  # s without a ground-station heartbeat before FS_GCS_ENABLE acts
WPNAV_RADIUS_CM = 200  # the waypoint radius the mission model's corners assume (ArduCopter's default)


@dataclass(frozen=True)
class Requirement:
    """One parameter: ``value`` and how a read-back is judged (``equal`` within ``tolerance``, or ``at_least``)."""

    name: str
    value: float
    why: str
    rule: Literal["equal", "at_least"] = "equal"
    tolerance: float = 1e-3

    def holds(self, got: float | None) -> bool:
        if got is None:
            return False
        if self.rule == "at_least":
            return got >= self.value - self.tolerance
        return abs(got - self.value) <= self.tolerance * max(1.0, abs(self.value))

    def describe(self) -> str:
        return f"{self.name} {'≥' if self.rule == 'at_least' else '='} {self.value:g}"


def required_parameters(plan: Plan, options: ExportOptions) -> list[Requirement]:
    """Every parameter the flight of ``plan``'s missions relies on, ArduPilot Copter units (cm, cm/s, m, s)."""
    note = firmware_note(options)["parameters"]
    reqs = [Requirement(name, float(value), "mission certificate") for name, value in note.items()]
    homes = plan.scenario.ground_height(plan.paths[:, 0, :2])  # the ground under each start: the vehicles' homes
    top = float(plan.scenario.bounds.upper[2] - max(homes))  # FENCE_ALT_MAX is above home
    more = [
        Requirement("WPNAV_SPEED", round(options.speed * 100), "mission speed (limit)", "at_least"),
        Requirement("WPNAV_RADIUS", WPNAV_RADIUS_CM, "mission certificate (corners)"),
        Requirement("FENCE_ENABLE", 1, "geofence"),
        Requirement("FENCE_TYPE", FENCE_ALT_MAX_BIT | FENCE_POLYGON_BIT, "geofence: altitude and polygons"),
        Requirement("FENCE_ACTION", FENCE_ACTION_BRAKE_OR_LAND, "geofence breach: brake or land"),
        Requirement("FENCE_ALT_MAX", top, "geofence: the site's ceiling", tolerance=0.01 / max(top, 1.0)),
        Requirement("FS_GCS_ENABLE", FS_GCS_SMART_RTL_OR_LAND, "ground station lost: SmartRTL or land"),
        Requirement("FS_GCS_TIMEOUT", FS_GCS_TIMEOUT_S, "ground station lost after"),
    ]
    return reqs + [r for r in more if r.name not in note]  # the certificate's own value first
