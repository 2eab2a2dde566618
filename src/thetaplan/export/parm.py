"""Vehicle parameter files, one per UAV: ``<site>-<uav>.parm`` with the parameters the mission certificate assumed.

The certificate times every leg with the firmware's parameters (:mod:`thetaplan.firmware.params`: speeds,
accelerations, jerk, waypoint radius, landing and RTL settings, at their defaults unless stated) and the RTL
altitude of ``--rtl-alt``. Load the file into the vehicle (MAVProxy ``param load``, Mission Planner "Load from file",
or SITL ``--defaults``) so that it flies as certified. ``NAME VALUE`` per line, in the firmware's own units.
"""

from __future__ import annotations

from thetaplan.export.base import ExportOptions, file_stem, register
from thetaplan.firmware.params import parm_text
from thetaplan.site.geodesy import LocalFrame
from thetaplan.plans import Plan


def parameters(options: ExportOptions) -> dict[str, float]:
    """The firmware's parameters as the certificate assumed them, by their names and in their units."""
    return options.autopilot.params.parm(options.return_alt)


@register("parm", "vehicle parameter file per UAV: the firmware parameters the certificate assumed", geographic=False)
def render(plan: Plan, frame: LocalFrame | None, options: ExportOptions) -> dict[str, str]:
    header = (f"thetaplan: {options.autopilot.name} parameters the mission certificate of {plan.scenario.name} "
              f"assumed (--end {options.end}); load them before flight")
    text = parm_text(parameters(options), header)
    return {f"{file_stem(plan)}-{u.name}.parm": text for u in plan.uavs}
