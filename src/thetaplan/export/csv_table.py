"""CSV per UAV: ``seq, time_s, x_m, y_m, z_m, lat_deg, lon_deg, alt_amsl_m``.

``time_s`` is when the UAV passes the node flying its mission at the exported speed (``--speed`` on the longest path,
the others scaled to arrive together), counted from the path's first node; x, y, z are local metres, lat and lon
WGS84 degrees, alt = origin.alt + z (above mean sea level). Without an ``origin`` the three geographic columns are
left out.
"""

from __future__ import annotations

import csv
import io

import numpy as np

from thetaplan.export.base import ExportOptions, file_stem, register
from thetaplan.export.mission import uav_speeds
from thetaplan.geodesy import LocalFrame
from thetaplan.planner import Plan

LOCAL_HEADER = ["seq", "time_s", "x_m", "y_m", "z_m"]
GEO_HEADER = ["lat_deg", "lon_deg", "alt_amsl_m"]


def node_times(path: np.ndarray, speed: float) -> np.ndarray:
    """Time at each node of ``path`` ``(L, 3)`` flown at ``speed`` m/s from its first node, ``(L,)`` s."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]) / speed


def table(path: np.ndarray, frame: LocalFrame | None, speed: float) -> str:
    """The CSV text of one path ``(L, 3)`` flown at ``speed`` m/s."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    geo = frame.to_geodetic(path, amsl=True) if frame is not None else None
    writer.writerow(LOCAL_HEADER + (GEO_HEADER if geo is not None else []))
    for i, (t, p) in enumerate(zip(node_times(path, speed), path)):
        row = [str(i), f"{t:.3f}"] + [f"{v:.4f}" for v in p]
        if geo is not None:
            row += [f"{geo[i, 0]:.8f}", f"{geo[i, 1]:.8f}", f"{geo[i, 2]:.4f}"]
        writer.writerow(row)
    return buf.getvalue()


@register("csv", "CSV table per UAV: seq, time, x, y, z, lat, lon, alt (with units)", geographic=False)
def render(plan: Plan, frame: LocalFrame | None, options: ExportOptions) -> dict[str, str]:
    speeds = uav_speeds(np.stack([u.path for u in plan.uavs]), options.speed)
    return {f"{file_stem(plan)}-{u.name}.csv": table(u.path, frame, v) for u, v in zip(plan.uavs, speeds)}
