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
from thetaplan.site.kinds import kind_of
from thetaplan.site.schema import Scenario
from thetaplan.site.terrain import TerrainGrid, ground_span

MAX_SKIPPED = 8  # PX4: a turn whose acceptance radius spans more waypoints than this is refused


@dataclass(frozen=True, eq=False)
class Sweep:
    """The region ``hull(points[:, :2]) grown by grow × [z_lo, z_hi]`` that leg ``label`` of a UAV may sweep."""

    label: str
    points: np.ndarray  # (P, 3)
    z_lo: float
    z_hi: float
    grow: float = 0.0  # m, horizontally around the hull

    @property
    def footprint(self) -> shapely.Geometry:
        return shapely.convex_hull(shapely.multipoints(self.points[:, :2]))


@dataclass(frozen=True, eq=False)
class _Move:
    """A leg as the vehicle flies it between two items: a terrain-following leg's pieces joined."""

    label: str
    start: np.ndarray
    end: np.ndarray
    turn: float
    overshoot: float
    terrain: bool


def _moves(legs: list) -> list[_Move]:
    out: list[_Move] = []
    for leg in legs:
        if out and leg.terrain and out[-1].terrain and out[-1].label == leg.label:
            out[-1] = _Move(leg.label, out[-1].start, leg.end, leg.turn, leg.overshoot, True)
        else:
            out.append(_Move(leg.label, leg.start, leg.end, leg.turn, leg.overshoot, leg.terrain))
    return out


def _along(leg_start: np.ndarray, leg_end: np.ndarray, distance: float) -> np.ndarray:
    """The point ``distance`` (clipped to the leg) from ``leg_end`` back towards ``leg_start``."""
    length = float(np.linalg.norm(leg_end - leg_start))
    return leg_start.copy() if length <= distance else leg_end + (leg_start - leg_end) * (distance / length)


def _moving(move: _Move) -> bool:
    return bool(np.any(move.end != move.start))


def turn_sweeps(legs: list, firmware: str, grid: TerrainGrid | None, ground, where: str = "") -> list[Sweep]:
    """The envelope of every turn of a UAV: at the end of each leg with ``turn`` d > 0 followed by a moving leg.

    ArduPilot (S-curve blend of the two legs): positions W − a·u1 + b·u2 with a, b in [0, d] clipped to the legs —
    the parallelogram on W, the point d before it, the point d after it, grown by the leg's ``overshoot``. PX4
    (acceptance radius d): the vehicle may switch to the next waypoint at the point A d before W and then flies
    towards the next leg's line: the hull of A, W and the next waypoint, and of every further waypoint already
    within d of A (reached, and skipped, at once). Next to a terrain-following leg the envelope's altitudes are its
    heights above the ground over the ground under it."""
    moves = _moves(legs)
    out = []
    for i, (move, after) in enumerate(zip(moves[:-1], moves[1:])):
        if move.turn <= 0 or not (_moving(move) and _moving(after)):
            continue
        w, before = move.end, _along(move.start, move.end, move.turn)
        if firmware == "px4":
            points = [before, w, *_skipped(moves[i + 1:], before, move.turn, where)]
        else:
            beyond = _along(after.end, after.start, move.turn)
            points = [before, w, beyond, before + beyond - w]
        p = np.array(points)
        z_lo, z_hi = float(p[:, 2].min()), float(p[:, 2].max())
        if grid is not None and (move.terrain or after.terrain):
            h = [float(q[2] - ground(q[:2])) for q in p]
            lo, hi = ground_span(grid, p[:, :2].min(axis=0) - move.overshoot, p[:, :2].max(axis=0) + move.overshoot)
            z_lo, z_hi = min(h) + lo, max(h) + hi
        out.append(Sweep(f"turn after '{move.label}'", p, z_lo, z_hi, move.overshoot))
    return out


def _skipped(moves: list[_Move], switch: np.ndarray, radius: float, where: str) -> list[np.ndarray]:
    """The waypoints PX4 may head for after switching at ``switch``: the next one, and each further one while the
    one before it already lies within the acceptance radius of the switch point (horizontally)."""
    ends = []
    for move in moves[:MAX_SKIPPED]:
        ends.append(move.end)
        if move.turn <= 0 or np.hypot(*(move.end[:2] - switch[:2])) > radius:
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
    envelope's: a kind whose footprint is a disc (a cylinder), distance to the centre minus the radius; others
    (prisms), distance to the footprint (0 if they meet); ``inf`` where it passes wholly above or below: ``(S, K)``.
    One shapely call per envelope over the obstacles it meets."""
    out = np.full((len(sweeps), len(scenario.obstacles)), np.inf)
    circles = [kind_of(ob).circle(ob) for ob in scenario.obstacles]
    shapes = scenario.footprints(0.0) if any(c is None for c in circles) else []
    targets = np.array([shapely.Point(c[0]) if c is not None else shapes[k] for k, c in enumerate(circles)],
                       dtype=object)  # a disc's centre (exact for a circle), or the footprint
    radius = np.array([c[1] if c is not None else 0.0 for c in circles], dtype=float)
    top = np.array([ob.top for ob in scenario.obstacles], dtype=float) + inflate
    base = np.array([ob.base for ob in scenario.obstacles], dtype=float) - inflate
    for s, sweep in enumerate(sweeps):
        meets = np.flatnonzero(~((sweep.z_lo > top) | (sweep.z_hi < base)))
        if len(meets):
            out[s, meets] = shapely.distance(sweep.footprint, targets[meets]) - radius[meets] - sweep.grow
    return out


def sweep_heights(sweeps: list[Sweep], grid: TerrainGrid) -> np.ndarray:
    """A lower bound of each envelope's height above the ground: its lowest altitude minus the highest ground under
    its bounding box: ``(S,)``."""
    return np.array([s.z_lo - ground_span(grid, s.points[:, :2].min(axis=0) - s.grow,
                                          s.points[:, :2].max(axis=0) + s.grow)[1] for s in sweeps])


def sweeps_outside(sweeps: list[Sweep], scenario: Scenario) -> list[str]:
    """The envelopes that leave the bounds (a box: the hull is inside when its points are, between z_lo and z_hi)."""
    tol = 1e-9
    lower, upper = scenario.bounds.lower, scenario.bounds.upper
    return [s.label for s in sweeps if np.any(s.points[:, :2] - s.grow < lower[:2] - tol)
            or np.any(s.points[:, :2] + s.grow > upper[:2] + tol) or s.z_hi > upper[2] + tol]
