"""The files of ``thetaplan simulate``: flight.csv, metrics.json and the figures, each written atomically."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from thetaplan.atomic import all_or_nothing, write_atomic, write_text_atomic
from thetaplan.simulate.metrics import logged
from thetaplan.simulate.run import Flight
from thetaplan.site.schema import Scenario

COLUMNS = ("ref_x_m", "ref_y_m", "ref_z_m", "ref_vx_mps", "ref_vy_mps", "ref_vz_mps",
           "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps")  # per UAV; m and m/s


def flight_table(flight: Flight, names: list[str]) -> tuple[list[str], np.ndarray]:
    """Header and rows ``(T, 2 + 12 N)`` of flight.csv at the log rate: time, phase, then per UAV the columns."""
    header = ["t_s", "phase"] + [f"{name}_{c}" for name in names for c in COLUMNS]
    per_uav = np.concatenate(
        [logged(flight, a) for a in (flight.planned_p, flight.planned_v, flight.flown_p, flight.flown_v)], axis=2
    )  # (T, N, 12)
    rows = np.column_stack(
        [logged(flight, flight.times), logged(flight, flight.phase), per_uav.reshape(len(per_uav), -1)]
    )
    return header, rows


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


OUTPUTS = ("flight.csv", "metrics.json", "trajectories.png", "altitude.png", "error.png")  # what write_outputs writes


def output_paths(out: Path) -> list[Path]:
    """The files :func:`write_outputs` writes into ``out`` (checked before a simulation starts)."""
    return [out / name for name in OUTPUTS]


def write_outputs(
    flight: Flight, metrics: dict[str, Any], scenario: Scenario, names: list[str], out: Path
) -> list[Path]:
    """Write flight.csv, metrics.json and the three figures into ``out`` (all or nothing); returns the paths."""
    from thetaplan.simulate.figures import write_figures

    header, rows = flight_table(flight, names)
    fmt = ["%.3f", "%d"] + ["%.4f"] * (rows.shape[1] - 2)
    with all_or_nothing():
        written = [
            write_atomic(out / "flight.csv",
                         lambda tmp: np.savetxt(tmp, rows, fmt=fmt, delimiter=",", header=",".join(header), comments="")),
            write_text_atomic(out / "metrics.json", json.dumps(_json_safe(metrics), indent=1, allow_nan=False) + "\n"),
        ]
        return written + write_figures(flight, scenario, names, out)
