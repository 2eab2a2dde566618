"""Mission Planner / QGroundControl ``QGC WPL 110`` text missions, one file per UAV.

Every line has 12 TAB-separated fields: index, current, frame, command, param1..param7, autocontinue.
Line 0 is home in the absolute frame (Mission Planner's convention; the autopilot replaces it with its own home).
"""

from __future__ import annotations

from thetaplan.export.base import ExportOptions, file_stem, register
from thetaplan.export.mission import FRAME_GLOBAL, MissionItem, plan_missions
from thetaplan.mission import CMD_NAV_WAYPOINT
from thetaplan.plans import Plan
from thetaplan.site.geodesy import LocalFrame

HEADER = "QGC WPL 110"


def _number(value: float, decimals: int) -> str:
    text = f"{value:.{decimals}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def item_line(index: int, item: MissionItem, current: bool = False) -> str:
    """One WPL line; lat/lon with 8 decimals (1 mm), other params with 6."""
    params = [_number(p, 6) for p in item.params[:4]]
    params += [f"{item.params[4]:.8f}", f"{item.params[5]:.8f}", _number(item.params[6], 6)]
    fields = [str(index), str(int(current)), str(item.frame), str(item.command), *params, str(int(item.autocontinue))]
    return "\t".join(fields)


@register("waypoints", "Mission Planner / QGroundControl QGC WPL 110 mission per UAV (.waypoints)")
def render(plan: Plan, frame: LocalFrame, options: ExportOptions) -> dict[str, str]:
    files = {}
    for name, mission in plan_missions(plan, frame, options):
        home = MissionItem(CMD_NAV_WAYPOINT, FRAME_GLOBAL, (0, 0, 0, 0, *mission.home))
        lines = [HEADER, item_line(0, home, current=True)]
        lines += [item_line(i, item) for i, item in enumerate(mission.items, start=1)]
        files[f"{file_stem(plan)}-{name}.waypoints"] = "\n".join(lines) + "\n"
    return files
