"""CSV per UAV: ``seq, time_s, x_m, y_m, z_m, lat_deg, lon_deg, alt_amsl_m``.

``time_s`` is when the UAV passes the node flying its mission at the exported speed (``--speed`` on the longest path,
the others scaled to arrive together), counted from the path's first node, as the firmware model times it
(:mod:`thetaplan.firmware.timing`: ArduCopter's S-curves and corners; PX4 at constant speed); x, y, z are local metres, lat and lon
WGS84 degrees, alt = origin.alt + z (above mean sea level). Without an ``origin`` the three geographic columns are
left out.
"""

from __future__ import annotations

import csv
import io

import numpy as np

from thetaplan.export.base import ExportOptions, file_stem, register
from thetaplan.mission import UavMission, uav_missions
from thetaplan.plans import Plan
from thetaplan.site.geodesy import LocalFrame

LOCAL_HEADER = ["seq", "time_s", "x_m", "y_m", "z_m"]
GEO_HEADER = ["lat_deg", "lon_deg", "alt_amsl_m"]


def node_times(mission: UavMission, nodes: int) -> np.ndarray:
    """Time at each of the path's ``nodes`` nodes as ``mission`` flies them, from its first node, ``(nodes,)`` s."""
    legs = [leg for leg in mission.legs if leg.kind == "path"][: nodes - 1]
    return np.concatenate([[0.0], np.cumsum([leg.duration for leg in legs])])


def table(path: np.ndarray, frame: LocalFrame | None, times: np.ndarray) -> str:
    """The CSV text of one path ``(L, 3)`` passed at ``times`` ``(L,)``."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    geo = frame.to_geodetic(path, amsl=True) if frame is not None else None
    writer.writerow(LOCAL_HEADER + (GEO_HEADER if geo is not None else []))
    for i, (t, p) in enumerate(zip(times, path)):
        row = [str(i), f"{t:.3f}"] + [f"{v:.4f}" for v in p]
        if geo is not None:
            row += [f"{geo[i, 0]:.8f}", f"{geo[i, 1]:.8f}", f"{geo[i, 2]:.4f}"]
        writer.writerow(row)
    return buf.getvalue()


@register("csv", "CSV table per UAV: seq, time, x, y, z, lat, lon, alt (with units)", geographic=False)
def render(plan: Plan, frame: LocalFrame | None, options: ExportOptions) -> dict[str, str]:
    missions = uav_missions(plan.names, plan.paths, options, plan.scenario.ground_height)
    return {f"{file_stem(plan)}-{u.name}.csv": table(u.path, frame, node_times(m, len(u.path)))
            for u, m in zip(plan.uavs, missions)}
