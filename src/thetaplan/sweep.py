"""Swept envelopes of a mission: regions where the vehicle may be that a straight leg does not cover — the turn at
a waypoint (each firmware's corner, docs/model.md "The turn at a waypoint") and the pieces of a terrain-following leg
(docs/model.md, "Altitudes above the terrain"). An envelope is the horizontal convex hull of a few points between
two altitudes; the certificate checks it against every obstacle (shapely distances), the bounds and the terrain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from thetaplan.errors import NotCertifiable
from thetaplan.site.schema import Obstacle, Scenario
from thetaplan.site.terrain import TerrainGrid, ground_span

MAX_SKIPPED = 8  # PX4: a turn whose acceptance radius spans more waypoints than this is refused


@dataclass(frozen=True)
class Sweep:
    """The region ``hull(points[:, :2]) × [z_lo, z_hi]`` that leg ``label`` of a UAV may sweep."""

    label: str
    points: np.ndarray  # (P, 3)
    z_lo: float
    z_hi: float

    @property
    def footprint(self) -> shapely.Geometry:
        return shapely.convex_hull(shapely.multipoints(self.points[:, :2]))


def _along(leg_start: np.ndarray, leg_end: np.ndarray, distance: float) -> np.ndarray:
    """The point ``distance`` (clipped to the leg) from ``leg_end`` back towards ``leg_start``."""
    length = float(np.linalg.norm(leg_end - leg_start))
    return leg_start.copy() if length <= distance else leg_end + (leg_start - leg_end) * (distance / length)


def _moving(leg) -> bool:
    return bool(np.any(leg.end != leg.start))


def turn_sweeps(legs: list, firmware: str, where: str = "") -> list[Sweep]:
    """The envelope of every turn of a UAV: at the end of each leg with ``turn`` d > 0 followed by a moving leg.

    ArduPilot (S-curve blend of the two legs): positions W − a·u1 + b·u2 with a, b in [0, d] clipped to the legs —
    the parallelogram on W, the point d before it, the point d after it. PX4 (acceptance radius d): the vehicle may
    switch to the next waypoint anywhere within d of W and then flies towards the next leg's line: the hull of the
    point d before W, W and the next waypoint, extended over every further waypoint closer than 2d (it may be
    skipped the same way)."""
    out = []
    for i, (leg, after) in enumerate(zip(legs[:-1], legs[1:])):
        if leg.turn <= 0 or not (_moving(leg) and _moving(after)):
            continue
        w, before = leg.end, _along(leg.start, leg.end, leg.turn)
        if firmware == "px4":
            points = [before, w, *_skipped(legs[i + 1:], leg.turn, where)]
        else:
            beyond = _along(after.end, after.start, leg.turn)
            points = [before, w, beyond, before + beyond - w]
        p = np.array(points)
        out.append(Sweep(f"turn after '{leg.label}'", p, float(p[:, 2].min()), float(p[:, 2].max())))
    return out


def _skipped(legs: list, radius: float, where: str) -> list[np.ndarray]:
    """The waypoints PX4 may fly towards after switching early: each next leg's end while that leg is shorter than
    twice the acceptance radius (within it from anywhere inside the radius of the previous one)."""
    ends = []
    for leg in legs[:MAX_SKIPPED]:
        ends.append(leg.end)
        if np.linalg.norm(leg.end - leg.start) >= 2 * radius or leg.turn <= 0:
            return ends
    raise NotCertifiable(None, where, f"a PX4 acceptance radius of {radius:g} m spans more than {MAX_SKIPPED} "
                         "waypoints: the turn cannot be bounded, not certifiable; lower NAV_WAYPOINT param2 or "
                         "NAV_ACC_RAD")


def terrain_sweeps(legs: list, grid: TerrainGrid | None, ground) -> tuple[list[Sweep], float]:
    """The envelope of each piece of a terrain-following leg over a DEM — its horizontal segment between its lowest
    height above the ground plus the ground's lowest under it and its highest plus the highest — and the largest
    ground relief under a piece (m), the bound of the pieces' vertical error used for separation."""
    if grid is None:
        return [], 0.0
    out, relief = [], 0.0
    for leg in legs:
        if not leg.terrain:
            continue
        h = [float(p[2] - ground(p[:2])) for p in (leg.start, leg.end)]
        xy = np.array([leg.start[:2], leg.end[:2]])
        lo, hi = ground_span(grid, xy.min(axis=0), xy.max(axis=0))
        relief = max(relief, hi - lo)
        out.append(Sweep(f"'{leg.label}' following the terrain", np.array([leg.start, leg.end]), min(h) + lo,
                         max(h) + hi))
    return out, relief


def sweep_clearances(sweeps: list[Sweep], scenario: Scenario, inflate: float) -> np.ndarray:
    """Horizontal clearance of each envelope to each obstacle whose height range grown by ``inflate`` meets the
    envelope's: cylinders, distance to the axis minus the radius; prisms, distance to the footprint (0 if they
    meet); ``inf`` where it passes wholly above or below: ``(S, K)``."""
    out = np.full((len(sweeps), len(scenario.obstacles)), np.inf)
    shapes = scenario.footprints(0.0)
    for s, sweep in enumerate(sweeps):
        shape = sweep.footprint
        for k, ob in enumerate(scenario.obstacles):
            if sweep.z_lo > ob.top + inflate or sweep.z_hi < ob.base - inflate:
                continue
            if isinstance(ob, Obstacle):  # exact for a circle
                out[s, k] = shapely.distance(shape, shapely.Point(ob.center[:2])) - ob.radius
            else:
                out[s, k] = shapely.distance(shape, shapes[k])
    return out


def sweep_heights(sweeps: list[Sweep], grid: TerrainGrid) -> np.ndarray:
    """A lower bound of each envelope's height above the ground: its lowest altitude minus the highest ground under
    its bounding box: ``(S,)``."""
    return np.array([s.z_lo - ground_span(grid, s.points[:, :2].min(axis=0), s.points[:, :2].max(axis=0))[1]
                     for s in sweeps])


def sweeps_outside(sweeps: list[Sweep], scenario: Scenario) -> list[str]:
    """The envelopes that leave the bounds (a box: the hull is inside when its points are, between z_lo and z_hi)."""
    tol = 1e-9
    lower, upper = scenario.bounds.lower, scenario.bounds.upper
    return [s.label for s in sweeps if np.any(s.points[:, :2] < lower[:2] - tol) or np.any(s.points[:, :2] >
            upper[:2] + tol) or s.z_hi > upper[2] + tol]
