"""CSV per UAV: ``seq, x, y, z, lat, lon, alt`` (local metres; WGS84 degrees; alt = origin.alt + z, AMSL).

Without an ``origin`` in the scenario only ``seq, x, y, z`` are written.
"""

from __future__ import annotations

import csv
import io

from thetaplan.export.base import ExportOptions, file_stem, register
from thetaplan.geodesy import LocalFrame
from thetaplan.planner import Plan


def table(path, frame: LocalFrame | None) -> str:
    """The CSV text of one path ``(L, 3)``."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    geo = frame.to_geodetic(path, amsl=True) if frame is not None else None
    writer.writerow(["seq", "x", "y", "z"] + (["lat", "lon", "alt"] if geo is not None else []))
    for i, p in enumerate(path):
        row = [str(i)] + [f"{v:.4f}" for v in p]
        if geo is not None:
            row += [f"{geo[i, 0]:.8f}", f"{geo[i, 1]:.8f}", f"{geo[i, 2]:.4f}"]
        writer.writerow(row)
    return buf.getvalue()


@register("csv", "CSV table per UAV: seq, x, y, z, lat, lon, alt", geographic=False)
def render(plan: Plan, frame: LocalFrame | None, options: ExportOptions) -> dict[str, str]:
    return {f"{file_stem(plan)}-{u.name}.csv": table(u.path, frame) for u in plan.uavs}
