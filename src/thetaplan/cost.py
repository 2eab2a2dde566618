"""The paper's cost J = β1·J1 + β2·J2 + β3·J3 (eqs. (9)-(19)), vectorised over a swarm of paths.

Every function takes path nodes of shape ``(n, L, 3)`` (start and target included) and returns ``(n,)``.
The path is split into m = (L − 1)·subdivisions segments before J2 and J3 are evaluated, and the paper model's V of a
segment is taken at its point nearest the obstacle's axis rather than at its midpoint: midpoints alone let a path with
J2 ≈ 0 cut through a cylinder's safe zone between two of them (docs/model.md).

J2 is the hot path. Both kernels first test every leg against every obstacle with a cheap bound that is exact: a
leg whose horizontal distance to the axis exceeds the obstacle's reach (``_prune_*``) has V = 0 at every one of its
segments, so only the remaining leg–obstacle pairs are subdivided and evaluated. The ``numba`` kernel
(``thetaplan[fast]``, :mod:`thetaplan.kernels.cost_numba`) fuses all of it into one loop; the ``numpy`` kernel does the
same in arrays and gives the same numbers (docs/performance.md).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np

from thetaplan.formation import uav_paths
from thetaplan.interrupts import deferred
from thetaplan.kernels.policy import Kernel, call_kernel, compiled_cost_kernels, note_compilation, resolve_kernel
from thetaplan.site.geometry import fill_where, segment_axis_distance, z_slab
from thetaplan.kernels.table import (
    CX, CY, CZ, FOUR_M2, R2, REACH2, SAFE, TOP, Z_HIGH, Z_LOW, obstacle_table, safe_margin,
)
from thetaplan.site.polygons import PBASE, PR, PTOP, PX, PY, PrismTable, depth, prism_table, segment_footprint
from thetaplan.site.schema import AltitudeNodes, Scenario, ViolationModel, Weights
from thetaplan.site.terrain import TerrainGrid

DEFAULT_SUBDIVISIONS = 8  # segments per leg for J2 and J3 (m = 8 (L − 1)); the planner's default too
_CHUNK_ELEMENTS = 250_000  # numpy kernel: particles × segments × obstacles at once; bounds memory, fits cache
PRUNE_SLACK = 1e-6  # relative: a pruned pair lies this far beyond the reach, so rounding cannot make its V > 0


@dataclass(frozen=True, eq=False)
class CostTerms:
    """The cost terms of n paths, each of shape ``(n,)``."""

    length: np.ndarray  # J1
    violation: np.ndarray  # J2
    altitude: np.ndarray  # J3
    total: np.ndarray  # J
    smoothness: np.ndarray | None = None  # J4 of the SPSO cost (thetaplan.cost_spso); None in the paper's


def subdivide(nodes: np.ndarray, subdivisions: int) -> np.ndarray:
    """Split every leg into ``subdivisions`` equal segments: ``(n, L, d)`` → ``(n, (L − 1)·s + 1, d)``.

    Point j of a leg a → b is a + (j/s)·(b − a), computed one fraction at a time over all legs: numpy's arithmetic
    broadcasting the fractions against a trailing axis of d (1 for heights alone) copies through buffers."""
    n, L, d = nodes.shape
    start, legs = nodes[:, :-1], nodes[:, 1:] - nodes[:, :-1]
    points = np.empty((n, L - 1, subdivisions, d))
    for j, f in enumerate(np.arange(subdivisions) / subdivisions):
        points[:, :, j] = start + f * legs
    out = np.empty((n, (L - 1) * subdivisions + 1, d))
    out[:, :-1] = points.reshape(n, (L - 1) * subdivisions, d)
    out[:, -1] = nodes[:, -1]
    return out


def path_length(nodes: np.ndarray) -> np.ndarray:
    """J1: the sum of leg lengths (eqs. (10)-(11)). ``(n, L, d)`` → ``(n,)``."""
    legs = nodes[:, 1:] - nodes[:, :-1]  # np.diff's numbers
    legs *= legs
    squares = legs[..., 0].copy()
    for k in range(1, legs.shape[-1]):  # (x² + y²) + z², left to right as np.linalg.norm's reduce over so few adds,
        squares += legs[..., k]  # without the reduce's strided loop (12 against 24 µs for 100 paths of 11 legs)
    return np.sqrt(squares).sum(axis=1)


def altitude_excess(points: np.ndarray, z_min: float, z_max: float) -> np.ndarray:
    """J3: summed distance outside the band [z_min, z_max] over the path's nodes, ∞ at or below ground (eq. (19)).

    ``points``: ``(n, m + 1, 3)``, or their heights alone ``(n, m + 1, 1)`` → ``(n,)``.
    """
    z = points[..., -1]
    return fill_where(band_distance(z, z_min, z_max), z <= 0.0, np.inf).sum(axis=1)


@dataclass(frozen=True, eq=False)
class Band:
    """J3's band (eq. (19)) as the scenario applies it (``altitude``, ``terrain``): to every UAV's path or to the
    centroid's, above the datum or above the ground; ∞ where a point is within ``clearance`` of the ground."""

    z_min: float
    z_max: float
    offsets: np.ndarray  # (N, 3): each UAV's ΔT_n, or one zero offset (the centroid)
    rotate: bool  # the offsets turn with the heading (formation.orientation: heading)
    above_ground: bool  # altitude.reference: ground
    clearance: float  # terrain.clearance; 0 on flat ground (the paper: ∞ at or below z = 0)
    grid: TerrainGrid | None

    @classmethod
    def of(cls, scenario: Scenario, guarded: bool = False) -> "Band":
        """``guarded``: the terrain is J2's (:class:`TerrainGuard`), so J3 has no ∞ near the ground."""
        each = scenario.altitude.applies_to == "each"
        clearance = -np.inf if guarded else scenario.terrain.clearance if scenario.terrain else 0.0
        return cls(
            scenario.altitude.min, scenario.altitude.max, scenario.offsets if each else np.zeros((1, 3)),
            each and scenario.formation.orientation == "heading", scenario.altitude.reference == "ground",
            clearance, scenario.terrain_grid,
        )

    @functools.cached_property
    def heights(self) -> tuple[np.ndarray, np.ndarray]:
        """The offsets' distinct heights ``(D,)``, in order of first appearance, and each UAV's index into them
        ``(N,)``: over flat ground UAVs at one height have one J3 (two of the bridge's three, all of a level
        formation's)."""
        distinct: list[float] = []
        for dz in self.offsets[:, 2].tolist():
            if dz not in distinct:
                distinct.append(dz)
        return np.array(distinct), np.array([distinct.index(dz) for dz in self.offsets[:, 2].tolist()])

    def inner(self, slack: float) -> tuple[float, float]:
        """Heights strictly between which a point adds exactly 0 to J3 over flat ground, less a relative ``slack``
        for the rounding of a split leg's points (the numba kernel's ``_legs`` computes the same two numbers)."""
        floor = max(self.z_min, self.clearance)
        return floor + slack * (1.0 + abs(floor)), self.z_max - slack * (1.0 + abs(self.z_max))

    def closed_inside(self, z: np.ndarray) -> np.ndarray:
        """Whether each height of ``z`` is one of a leg's ends whose every split point adds exactly 0 to J3 when the
        other end is one too (flat ground). If the band's lowest height and its top are within a factor 2 (0 <
        floor, z_max ≤ 2·floor), two such ends' difference is exact (Sterbenz) and a + f·(b − a), f ∈ [0, 1), lies
        between them after rounding: the closed band [floor, z_max] (above the clearance) is exact. Otherwise the
        ends must lie inside it by more than rounding (:meth:`inner`)."""
        floor = max(self.z_min, self.clearance)
        if 0.0 < floor and self.z_max <= 2.0 * floor:
            inside = z >= self.z_min
            inside &= z <= self.z_max
            inside &= z > self.clearance
            return inside
        z_low, z_high = self.inner(PRUNE_SLACK)
        inside = z > z_low
        inside &= z < z_high
        return inside

    @property
    def paper(self) -> bool:
        """The paper's code: the centroid alone over flat ground (the kernels' fused J3, :func:`altitude_excess`)."""
        return self.grid is None and not np.any(self.offsets) and not self.above_ground and self.clearance == 0.0


def band_excess(nodes: np.ndarray, band: Band, subdivisions: int) -> np.ndarray:
    """J3 over every UAV's path (:class:`Band`), each leg split into ``subdivisions``: ``(n, L, 3)`` → ``(n,)``.

    Per point: the distance outside [z_min, z_max] of z (or of z − ground), ∞ if z − ground ≤ clearance (eq. (19)).
    """
    n, L, _ = nodes.shape
    if band.grid is None:  # flat ground: only heights matter, and turning the offsets leaves their z alone
        heights, uav = band.heights
        z = nodes[:, None, :, 2] + heights[:, None]  # (n, D, L), the same z as uav_paths'
        per_height = _flat_band_excess(z.reshape(-1, L), band, subdivisions).reshape(n, len(heights))
        return per_height[:, uav].sum(axis=1)  # (n, N) summed over the UAVs in their order
    paths = uav_paths(nodes, band.offsets, "heading" if band.rotate else "fixed")  # (n, N, L, 3)
    points = subdivide(paths.reshape(-1, L, 3), subdivisions)  # (n·N, M, 3)
    z = points[..., 2]
    above = z - band.grid.ground(points[..., :2])
    h = above if band.above_ground else z
    excess = fill_where(band_distance(h, band.z_min, band.z_max), above <= band.clearance, np.inf)
    return excess.sum(axis=1).reshape(n, len(band.offsets)).sum(axis=1)


def _flat_band_excess(z: np.ndarray, band: Band, subdivisions: int) -> np.ndarray:
    """J3 over flat ground of paths of heights ``z`` ``(R, L)``, every leg split into ``subdivisions``: ``(R,)``,
    summed leg by leg (each leg's s points, then the legs in order, then the last node).

    A leg whose two ends lie inside the band (:meth:`Band.closed_inside`) adds exactly 0 and is skipped (three
    quarters of the legs late in a bridge run), as in the numba kernel (``_legs``)."""
    R, L = z.shape
    inside = band.closed_inside(z)
    split = inside[:, :-1] & inside[:, 1:]
    np.logical_not(split, out=split)  # the legs with an end on, outside or near the band's edges
    leg = split.reshape(-1).nonzero()[0]  # flat (row, leg) of the legs to split
    row = leg // (L - 1)
    first = leg + row  # their first node in z's flat order
    flat = z.reshape(-1)
    a = flat.take(first)
    step = flat.take(first + 1)
    step -= a
    points = np.multiply.outer(step, np.arange(subdivisions) / subdivisions)  # (M, s): as subdivide, a + f·(b − a)
    points += a[:, None]  # (not _split_legs: its ends, unused here, cost J3 a tenth more)
    per_leg = _flat_excess(points, band).sum(axis=1)
    return np.bincount(row, weights=per_leg, minlength=R) + _flat_excess(z[:, -1], band)


def _flat_excess(h: np.ndarray, band: Band) -> np.ndarray:
    """Eq. (19)'s term of heights ``h`` over flat ground: the distance outside the band, ∞ at or below clearance."""
    return fill_where(band_distance(h, band.z_min, band.z_max), h <= band.clearance, np.inf)


def band_distance(h: np.ndarray, z_min: float, z_max: float) -> np.ndarray:
    """max(h − z_max, 0) + max(z_min − h, 0), elementwise (eq. (19)'s distance outside the band). For a band
    (z_min ≤ z_max) at most one term is positive, so it is max(h − z_max, z_min − h, 0), the same numbers in three
    passes instead of five (numpy's maximum with a scalar takes ~3× the instructions of one between arrays)."""
    if z_min > z_max:
        return np.maximum(h - z_max, 0.0) + np.maximum(z_min - h, 0.0)
    out = np.maximum(h - z_max, z_min - h)
    return np.maximum(out, 0.0, out=out)


@dataclass(frozen=True, eq=False)
class TerrainGuard:
    """The default (union) model's terrain term of J2, bounding what the certificate checks: every UAV's split
    segment, its height above the ground bounded below by min(z_a, z_b) −
    :meth:`~thetaplan.site.terrain.TerrainGrid.segment_top`, has V = max(clearance + UNION_SLACK − low, 0) / r_Q
    (its intrusion in UAV radii), 0 exactly when the segment stays more than ``clearance`` above every cell."""

    grid: TerrainGrid
    offsets: np.ndarray  # (N, 3): every UAV's ΔT_n (the certificate checks all, whatever the band's applies_to)
    orientation: str
    clearance: float
    uav_radius: float

    def violation_sum(self, nodes: np.ndarray, subdivisions: int) -> np.ndarray:
        """Σ over every UAV's split segments of V, paths ``(n, L, 3)`` → ``(n,)``."""
        n, L, _ = nodes.shape
        paths = uav_paths(nodes, self.offsets, self.orientation).reshape(-1, L, 3)
        points = subdivide(paths, subdivisions)  # (n·N, M, 3)
        a, b = points[:, :-1], points[:, 1:]
        low = np.minimum(a[..., 2], b[..., 2]) - self.grid.segment_top(a, b)
        v = np.maximum(self.clearance + UNION_SLACK - low, 0.0) / self.uav_radius
        return v.reshape(n, -1).sum(axis=1)


def leg_axis_distance2(p0: np.ndarray, legs: np.ndarray, table: np.ndarray, axes=None) -> np.ndarray:
    """Squared horizontal distance from every leg ``p0 + t·leg`` (t ∈ [0, 1]) to every axis: ``(..., K)``.
    (``table`` may carry leading axes that broadcast with the legs'; ``axes``: its CX and CY columns already spread
    to the result's shape, :meth:`PruneBounds.spread`.)

    The legs' Δx, Δy are spread over the obstacles once (:func:`_full`), so that the arithmetic runs on arrays of
    one shape: a numpy operation that broadcasts one operand copies it through buffers, ~5× the work of the
    operation itself (measured: 8 of this function's 15 operations did, 90 % of its instructions)."""
    cx, cy = axes if axes is not None else (table[..., CX], table[..., CY])
    ax = cx - p0[..., 0:1]
    ay = cy - p0[..., 1:2]
    return _axis_distance2(ax, ay, _full(legs[..., 0:1], ax.shape), _full(legs[..., 1:2], ax.shape))


def _axis_distance2(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    """Squared horizontal distance from legs of step (``bx``, ``by``) to axes at (``ax``, ``ay``) from their start,
    all of one shape: element by element, so that any selection of pairs gets the same bits."""
    bb = bx * bx + by * by
    with np.errstate(divide="ignore", invalid="ignore"):
        t = fill_where(((ax * bx + ay * by) / bb).clip(0.0, 1.0), ~(bb > 0), 0.0)
    hx, hy = ax - t * bx, ay - t * by
    return hx * hx + hy * hy


def nonzero(mask: np.ndarray) -> tuple[np.ndarray, ...]:
    """``np.nonzero(mask)``, the same indices in the same order, by the flat indices: ~4× faster on a legs × obstacles
    mask (7 against 27 µs for 100 × 11 × 10), 600 calls in a default run."""
    return np.unravel_index(np.flatnonzero(mask), mask.shape)


def _full(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to ``shape`` as a contiguous array of its own (``a`` itself if it has that shape)."""
    if a.shape == shape:
        return a
    full = np.empty(shape)
    np.copyto(full, a)
    return full


def _split_legs(p0: np.ndarray, legs: np.ndarray, p1: np.ndarray, subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """The segments of legs ``p0 → p1`` ``(S, 3)`` (``legs`` = p1 − p0) split as :func:`subdivide` splits them: their
    starts and ends ``(S, s, 3)``, stored coordinate by coordinate (views of ``(3, S, s)`` arrays), so that the
    pair functions' ``[..., 0]`` … ``[..., 2]`` are contiguous arrays (the same numbers, ~2× faster to work on)."""
    frac = np.arange(subdivisions) / subdivisions
    starts = p0.T[:, :, None] + frac * legs.T[:, :, None]  # (3, S, s)
    ends = np.empty_like(starts)
    ends[:, :, :-1] = starts[:, :, 1:]
    ends[:, :, -1] = p1.T
    return starts.transpose(1, 2, 0), ends.transpose(1, 2, 0)


def _prune_paper(h2, z_a, z_b, c: "PruneBounds"):
    """Paper model: V = 0 on the whole leg.

    With h the horizontal and d the 3D distance of a point of the leg, d² ≥ h² + z_c² (z_c = min(z, top) − z_k), so
    d < r_s = m + √(r² + z_c²) needs h² < r² + m² + 2m·√(r² + z_c²), and |z_c| is largest at one of the leg's ends.
    """
    zc_a = np.minimum(z_a, c.top) - c.cz
    zc_b = np.minimum(z_b, c.top) - c.cz
    q = h2 - c.reach2
    reach = c.four_m2 * (c.r2 + np.maximum(zc_a * zc_a, zc_b * zc_b))
    return (q > c.slack_reach2) & (q * q > (1.0 + PRUNE_SLACK) * reach)


def _prune_exact(h2, z_a, z_b, c: "PruneBounds"):
    """Exact model: V = 0 on the whole leg if it passes farther than r + m from the axis or wholly above/below."""
    far = h2 > c.safe2
    if far.all():  # the usual case late in a run, the swarm clear of the exact zones: no height test needed
        return far
    below = np.maximum(z_a, z_b) < c.z_low
    above = np.minimum(z_a, z_b) > c.z_high
    return far | below | above


def _prune(zone: "Zone"):
    return _prune_exact if zone.exact else _prune_paper


SWARM_PRUNE_PATHS = 16  # the numpy kernel tries swarm_candidates on chunks of at least this many paths
SWARM_PRUNE_SHARE = 0.5  # and uses them when at most this share of the legs × obstacles pairs are left
SWARM_PRUNE_MARGIN = 1e-6  # relative and in m²: a pair pruned for the swarm is this far beyond every path's test


def swarm_candidates(nodes: np.ndarray, zones: list["Zone"]) -> tuple[np.ndarray, np.ndarray, list[bool]] | None:
    """The pairs (leg l, obstacle k) that some path of ``nodes`` ``(n, L, 3)`` may keep in some zone, as index arrays
    ``(C,)`` in (l, k) order, and for each zone whether it may keep any; None when the pairs are more than
    :data:`SWARM_PRUNE_SHARE` of all.

    Every path's leg l lies in the box of all paths' nodes l and l + 1, so its horizontal distance to an axis is at
    least the box's, and its heights lie in the box's; a pair whose box passes :func:`_prune_paper`'s or
    :func:`_prune_exact`'s test at the largest |z_c| (or height) of the box, by :data:`SWARM_PRUNE_MARGIN` more than
    rounding could take back, is pruned for every path. A NaN or infinite coordinate prunes nothing here. A swarm
    late in a run (a polish batch about one point) leaves ~12 % of the bridge's pairs."""
    low_node, high_node = nodes.min(axis=0), nodes.max(axis=0)  # (L, 3)
    low, high = np.minimum(low_node[:-1], low_node[1:]), np.maximum(high_node[:-1], high_node[1:])  # (L − 1, 3)
    c = zones[0].constants  # the zones' tables share the axes
    dx = np.maximum(np.maximum(low[:, 0:1] - c.cx, c.cx - high[:, 0:1]), 0.0)  # (L − 1, K)
    dy = np.maximum(np.maximum(low[:, 1:2] - c.cy, c.cy - high[:, 1:2]), 0.0)
    d2 = dx * dx
    d2 += dy * dy
    low_z, high_z = low[:, 2:3], high[:, 2:3]
    near, any_near = None, []
    for zone in zones:
        c, (first, second) = zone.constants, zone.swarm_bounds
        if zone.exact:
            pruned = (d2 > first) | (high_z < c.z_low) | (low_z > c.z_high)
        else:  # h² above reach2 + max(slack·reach2, √((1 + slack)·4m²(r² + z_c²))) passes both of the paper's tests
            zc_low, zc_high = np.minimum(low_z, c.top) - c.cz, np.minimum(high_z, c.top) - c.cz
            reach = np.maximum(zc_low * zc_low, zc_high * zc_high)
            reach += c.r2
            reach *= first
            pruned = d2 > np.maximum(c.slack_reach2, np.sqrt(reach), out=reach) * (1.0 + SWARM_PRUNE_MARGIN) + second
        any_near.append(not pruned.all())
        near = ~pruned if near is None else near | ~pruned
    if near.sum() > SWARM_PRUNE_SHARE * near.size:
        return None
    return (*np.nonzero(near), any_near)


@dataclass(frozen=True, eq=False)
class PruneBounds:
    """A zone's constants of :func:`_prune_paper` and :func:`_prune_exact` (and its axes), each ``(K,)``, or spread
    over an array of legs × obstacles (:meth:`spread`)."""

    cx: np.ndarray
    cy: np.ndarray
    top: np.ndarray
    cz: np.ndarray
    reach2: np.ndarray  # r² + m²
    slack_reach2: np.ndarray  # PRUNE_SLACK·(r² + m²)
    r2: np.ndarray
    four_m2: np.ndarray
    safe2: np.ndarray  # (1 + PRUNE_SLACK)·(r + m)²
    z_low: np.ndarray  # the exact zone's floor, less the rounding slack
    z_high: np.ndarray  # and its top, plus it

    @classmethod
    def of(cls, table: np.ndarray) -> "PruneBounds":
        z_slack = PRUNE_SLACK * (1.0 + np.abs(table[:, Z_LOW]) + np.abs(table[:, Z_HIGH]))
        return cls(table[:, CX], table[:, CY], table[:, TOP], table[:, CZ], table[:, REACH2],
                   PRUNE_SLACK * table[:, REACH2], table[:, R2], table[:, FOUR_M2],
                   (1.0 + PRUNE_SLACK) * table[:, SAFE] ** 2, table[:, Z_LOW] - z_slack, table[:, Z_HIGH] + z_slack)

    def take(self, k: np.ndarray, names: tuple[str, ...]) -> "PruneBounds":
        """The constants ``names`` of obstacles ``k`` ``(C,)``, one per pair (the others as they are)."""
        return dataclasses.replace(self, **{n: getattr(self, n)[k] for n in names})

    def spread(self, shape: tuple[int, ...], names: tuple[str, ...]) -> "PruneBounds":
        """The constants ``names`` as contiguous arrays of ``shape`` ``(n, L − 1, K)``, the same numbers: numpy copies
        a broadcast ``(K,)`` operand through buffers, ~5× the instructions of an operation on arrays of one shape
        (the paper zone's prune: 1.46 → 0.73 M instructions per bridge evaluation). Only those a model uses on every
        evaluation: each spread array is one more in the cache."""
        return dataclasses.replace(self, **{n: np.ascontiguousarray(np.broadcast_to(getattr(self, n), shape))
                                            for n in names})


PAIR_CONSTANTS = {  # by the zone's ``exact``: what its prune reads (PruneBounds.take)
    False: ("top", "cz", "reach2", "slack_reach2", "r2", "four_m2"),
    True: ("safe2", "z_low", "z_high"),
}
SPREAD_CONSTANTS = {  # by the zone's ``exact``: what its prune uses on every evaluation
    False: ("cx", "cy", "top", "cz", "reach2", "slack_reach2", "r2", "four_m2"),
    True: ("cx", "cy", "safe2"),  # (its height tests are rare: late in a run the swarm is clear of the zone)
}


def _paper_pairs(a, step, rows, margin, subdivisions):
    """V of the ``subdivisions`` segments of legs ``a → a + step`` ``(S, 3)``, split as :func:`subdivide` splits
    them, against one obstacle each (table rows ``(S, 10)``) (eqs. (12)-(16)): ``(S, s)``, evaluated at each
    segment's point nearest the axis (the paper: its midpoint; see docs/model.md). The segments lie on their leg's
    line, so that point is the leg's nearest point (parameter T along the leg) clipped into the segment's share
    [j/s, (j + 1)/s] of it, a vertical leg's segments their midpoints; positions are taken from the axis's base
    (a segment-by-segment projection gives the same points to rounding, with a division per segment instead of
    per leg). ``thetaplan.kernels.cost_numba._paper_leg`` does the same operations."""
    s = subdivisions
    ox, oy, oz = a[:, 0] - rows[:, CX], a[:, 1] - rows[:, CY], a[:, 2] - rows[:, CZ]  # the leg's start, from the base
    dx, dy, dz = step[:, 0], step[:, 1], step[:, 2]
    dd = dx * dx + dy * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        scaled = fill_where(-(ox * dx + oy * dy) * s / dd, ~(dd > 0), np.nan)  # s·T
    piece = np.arange(s, dtype=float)
    u = np.subtract.outer(scaled, piece)  # (S, s): T in each segment's own parameter, s·T − j
    u = np.clip(u, 0.0, 1.0, out=u)
    u = fill_where(u, np.isnan(u), 0.5)  # a vertical leg
    u += piece
    u *= 1.0 / s  # the leg's parameter of each segment's nearest point, (j + t_j)/s
    px, py, pz = u * dx[:, None], u * dy[:, None], u * dz[:, None]
    px += ox[:, None]
    py += oy[:, None]
    pz += oz[:, None]  # the point's height above the base
    d = np.sqrt(px * px + py * py + pz * pz)  # d_l,k (eq. (15))
    zc = np.minimum(pz, (rows[:, TOP] - rows[:, CZ])[:, None])
    r_safe = margin + np.sqrt(rows[:, R2, None] + zc * zc)  # r_s,k = r_Q + r_F + d_s,k (eqs. (12)-(13))
    return np.maximum(1.0 - d / r_safe, 0.0)


def _exact_pairs(a, b, rows, margin):
    """V of segments ``a → b`` ``(S, s, 3)`` against one obstacle each (table rows ``(S, 10)``), by the horizontal
    axis distance."""
    obstacle = rows[:, None, :]
    rho = segment_axis_distance(a, b, obstacle[..., CX:CY + 1], obstacle[..., Z_LOW], obstacle[..., Z_HIGH])
    return np.maximum(1.0 - rho / obstacle[..., SAFE], 0.0)


# ------------------------------------------------------------------------------- polygon prisms (docs/model.md)


def _prune_prisms(h2, z_a, z_b, table, margin, exact):
    """V = 0 on the whole leg against a prism. g = √h² − PR (h: the leg's distance to the centre of the disc that
    holds the footprint) bounds the horizontal distance δ of every point of the leg to the footprint from below.
    Exact model: V > 0 needs δ < m and z within [base − m, top + m]. Paper model: V > 0 needs
    δ² < m² + 2m·|z_c| (as for a cylinder of radius 0; |z_c| is largest at one of the leg's ends)."""
    g = np.sqrt(h2) - table[..., PR]
    if exact:
        z_slack = PRUNE_SLACK * (1.0 + np.abs(table[..., PBASE] - margin) + np.abs(table[..., PTOP] + margin))
        below = np.maximum(z_a, z_b) < table[..., PBASE] - margin - z_slack
        above = np.minimum(z_a, z_b) > table[..., PTOP] + margin + z_slack
        return (g > (1.0 + PRUNE_SLACK) * margin) | below | above
    zc_a = np.abs(np.minimum(z_a, table[..., PTOP]) - table[..., PBASE])
    zc_b = np.abs(np.minimum(z_b, table[..., PTOP]) - table[..., PBASE])
    reach2 = margin * margin + 2.0 * margin * np.maximum(zc_a, zc_b)
    return (g > 0.0) & (g * g > (1.0 + PRUNE_SLACK) * reach2)


def _prism_pairs(a, b, prism, edges, margin, exact):
    """V of segments ``a → b`` ``(S, s, 3)`` against one prism each (table rows ``(S, 1, 5)``, edges
    ``(S, 1, E, 4)``). Exact: σ = δ of the part within [base − m, top + m], or minus the larger depth of that
    part's ends inside the footprint when δ = 0; V = max(1 − σ/m, 0). Paper (eqs. (12)-(16) with r = 0 about the
    footprint): at the segment's point P nearest the footprint, d = √(δ² + (z_P − base)²), d_s = |z_c|,
    V = max(1 − d/(m + d_s), 0)."""
    base, top = prism[..., PBASE], prism[..., PTOP]
    if exact:
        t0, t1, hit = z_slab(a, b, base - margin, top + margin)
        d = b - a
        a2 = a[..., :2] + t0[..., None] * d[..., :2]
        b2 = a[..., :2] + t1[..., None] * d[..., :2]
        delta, _ = segment_footprint(a2, b2, edges)
        sigma = np.where(delta > 0.0, delta, -np.maximum(depth(a2, edges), depth(b2, edges)))
        return np.where(hit, np.maximum(1.0 - sigma / margin, 0.0), 0.0)
    delta, t = segment_footprint(a[..., :2], b[..., :2], edges)
    z = a[..., 2] + t * (b[..., 2] - a[..., 2])
    d_s = np.abs(np.minimum(z, top) - base)
    d = np.sqrt(delta * delta + (z - base) * (z - base))
    return np.maximum(1.0 - d / (margin + d_s), 0.0)


def prism_violation_sum(nodes, subdivisions, prisms: PrismTable, margin, exact):
    """Σ over segments and prisms of V (numpy kernel): ``(n, L, 3)`` → ``(n,)``, in chunks of leg–prism pairs; the
    segments of a kept leg are pruned again by the same bound (as the numba kernel does)."""
    p0, p1 = nodes[:, :-1, :], nodes[:, 1:, :]
    legs = p1 - p0
    h2 = leg_axis_distance2(p0, legs, prisms.table)  # PX, PY are the columns CX, CY: (n, L − 1, K_p)
    i, leg, j = nonzero(~_prune_prisms(h2, p0[..., 2:3], p1[..., 2:3], prisms.table, margin, exact))
    frac = np.arange(subdivisions) / subdivisions
    total = np.zeros(len(nodes))
    step = max(1, _CHUNK_ELEMENTS // (subdivisions * prisms.padded.shape[1]))
    for c in range(0, len(i), step):
        ic, lc, jc = i[c : c + step], leg[c : c + step], j[c : c + step]
        points = p0[ic, lc][:, None, :] + frac[None, :, None] * legs[ic, lc][:, None, :]  # as subdivide()
        ends = np.concatenate([points[:, 1:], p1[ic, lc][:, None, :]], axis=1)
        rows = prisms.table[jc][:, None, None, :]  # (S, 1, 1, 5): the same bound for each segment of a kept leg
        h2 = leg_axis_distance2(points, ends - points, rows)[..., 0]  # (S, s)
        pair, seg = nonzero(~_prune_prisms(h2, points[..., 2], ends[..., 2], rows[..., 0, :], margin, exact))
        v = _prism_pairs(points[pair, seg][:, None], ends[pair, seg][:, None], rows[pair, 0],
                         prisms.padded[jc[pair]][:, None], margin, exact)  # (M, 1)
        total += np.bincount(ic[pair], weights=v[:, 0], minlength=len(nodes))
    return total


UNION_SLACK = 1e-6  # metres: the union model's exact zone is this much wider, so rounding cannot certify-fail J2 = 0


def zone_models(violation: ViolationModel) -> tuple[str, ...]:
    """The zones whose V J2 sums: ``union`` (the default) both the paper's and the exact one, so that J2 = 0 implies
    the exact model's J2 = 0 and hence the certificate's clearance (docs/model.md, "The default violation model");
    else the one named."""
    return ("paper", "exact") if violation == "union" else (violation,)


@dataclass(frozen=True, eq=False)
class Zone:
    """One violation model as the kernels run it: ``exact`` or the paper's, its margin and its obstacle table."""

    exact: bool
    margin: float  # r_Q + r_F (+ UNION_SLACK for the union's exact zone)
    table: np.ndarray  # (K, 10): obstacle_table(scenario, margin)
    _spread_by_shape: dict = field(default_factory=dict, repr=False)  # PruneBounds.spread, or None if seen once

    @classmethod
    def of(cls, scenario: Scenario, model: str, margin: float) -> "Zone":
        return cls(model == "exact", margin, obstacle_table(scenario, margin))

    @functools.cached_property
    def constants(self) -> PruneBounds:
        """The prune's constants, each ``(K,)``."""
        return PruneBounds.of(self.table)

    @functools.cached_property
    def swarm_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """:func:`swarm_candidates`' constants of this zone, each ``(K,)``: the exact zone's d² limit (and zeros);
        the paper zone's factor (1 + slack)·4m² of r² + z_c² and its offset reach2·(1 + margin) + margin."""
        c, m = self.constants, SWARM_PRUNE_MARGIN
        if self.exact:
            return c.safe2 * (1.0 + m) + m, np.zeros_like(c.safe2)
        return (1.0 + PRUNE_SLACK) * c.four_m2, c.reach2 * (1.0 + m) + m

    def bounds(self, shape: tuple[int, ...]) -> PruneBounds:
        """The prune's constants for an array of legs × obstacles of ``shape`` ``(n, L − 1, K)``: spread to it from
        the second evaluation of that shape on (a run evaluates swarms of one size; a one-off shape, as the graph
        stage's, would pay more for spreading than it saves), else :attr:`constants`. The same numbers either way."""
        kept = self._spread_by_shape
        bounds = kept.get(shape, _UNSEEN)
        if bounds is _UNSEEN:
            while len(kept) >= SPREAD_KEPT:
                kept.pop(next(iter(kept), None), None)
            kept[shape] = None
            return self.constants
        if bounds is None:
            bounds = kept[shape] = self.constants.spread(shape, SPREAD_CONSTANTS[self.exact])
        return bounds


_UNSEEN = object()
SPREAD_KEPT = 4  # Zone.bounds: the shapes remembered (their spread constants: ≤ 8 arrays of a chunk's size each)


FLAT_GROUND = TerrainGrid(np.zeros((1, 1)), np.zeros((2, 3)))  # the numba kernel's placeholder for flat ground


class PathCost:
    """The cost of centroid paths in one scenario. Knows the paper's equations, nothing of optimisers.

    ``kernel``: ``"numpy"``, ``"numba"`` or ``"aot"``; None picks one by :func:`resolve_kernel`. All give the same
    costs.
    """

    def __init__(
        self,
        scenario: Scenario,
        weights: Weights = Weights(),
        violation: ViolationModel = "paper",
        subdivisions: int = DEFAULT_SUBDIVISIONS,
        kernel: Kernel | None = None,
        altitude_nodes: AltitudeNodes = "split",
    ):
        self.weights = weights
        self.altitude_nodes = altitude_nodes
        self.violation_model = violation
        self.models = zone_models(violation)
        self.subdivisions = subdivisions
        self.z_min, self.z_max = scenario.altitude.min, scenario.altitude.max
        grid = scenario.terrain_grid
        self.guard = TerrainGuard(grid, scenario.offsets, scenario.formation.orientation, scenario.terrain.clearance,
                                  scenario.formation.uav_radius) if violation == "union" and grid is not None else None
        self.band = Band.of(scenario, guarded=self.guard is not None)
        self.margin = safe_margin(scenario)  # r_Q + r_F
        self.table = obstacle_table(scenario, self.margin)
        slack = UNION_SLACK if violation == "union" else 0.0  # widens the union's exact zone only
        self.zones = [Zone.of(scenario, m, self.margin + (slack if m == "exact" else 0.0)) for m in self.models]
        self._zone_tables = np.ascontiguousarray([z.table for z in self.zones], dtype=np.float64)  # (Z, K, 10)
        self._zone_exact = np.array([z.exact for z in self.zones])
        self._zone_margins = np.array([z.margin for z in self.zones], dtype=np.float64)
        self.prisms = prism_table(scenario)
        self.kernel = resolve_kernel(kernel)
        # J3 in the numba kernel's pass over the legs (flat ground, the split nodes): the heights' offsets, else none
        fused = self.band.grid is None and altitude_nodes == "split"
        self._no_dz = np.zeros(0)
        self._fused_dz = np.ascontiguousarray(self.band.offsets[:, 2]) if fused else self._no_dz
        if self.kernel != "numpy":
            k = compiled_cost_kernels(self.kernel)
            self._numba_terms, self._numba_prisms, self._numba_band = k.path_terms, k.prism_violation_sum, k.band_sum
            self._numba_weighted = k.weighted_terms
            self._threaded_terms = getattr(k, "path_terms_threads", None)  # numba's (not in the ahead-of-time build)
            if self.kernel == "numba":
                note_compilation(k.path_terms, k.path_terms_threads, k.weighted_terms, *[k.band_sum] * (not fused),
                                 *[k.prism_violation_sum] * bool(len(self.prisms)))

    def violation_sum(self, nodes: np.ndarray) -> np.ndarray:
        """Σ over segments and obstacles of V_l,k (eq. (16)) by the numpy kernel, in chunks of particles, summed over
        the :attr:`models` (``union``: paper + exact). ``(n, L, 3)`` → ``(n,)``."""
        n, L, _ = nodes.shape
        step = max(1, _CHUNK_ELEMENTS // max(1, (L - 1) * self.subdivisions * len(self.table)))
        chunks = [self._chunk_sum(nodes[i : i + step]) for i in range(0, n, step)]
        return np.concatenate([np.zeros(0)] + chunks)

    def _chunk_sum(self, nodes: np.ndarray) -> np.ndarray:
        """Σ V of one chunk of paths over the zones; the legs' axis distances, the same for every zone (their
        tables share the axes), computed once: for the pairs of legs and obstacles that :func:`swarm_candidates`
        leaves, when it leaves few, else for all."""
        p0, legs = nodes[:, :-1, :], nodes[:, 1:, :] - nodes[:, :-1, :]  # np.diff's numbers, without its wrapper
        candidates = swarm_candidates(nodes, self.zones) if len(nodes) >= SWARM_PRUNE_PATHS else None
        if candidates is not None:
            return self._candidate_sum(nodes, p0, legs, candidates)
        z_a, z_b = nodes[:, :-1, 2:3], nodes[:, 1:, 2:3]
        shape = (*legs.shape[:2], len(self.table))
        first = self.zones[0].bounds(shape)
        h2 = leg_axis_distance2(p0, legs, self.table, axes=(first.cx, first.cy))  # (n, L − 1, K)
        return sum(self._pair_sum(nodes, z, *nonzero(~_prune(z)(h2, z_a, z_b, z.bounds(shape)))) for z in self.zones)

    def _candidate_sum(self, nodes: np.ndarray, p0: np.ndarray, legs: np.ndarray, candidates) -> np.ndarray:
        """:meth:`_chunk_sum` with every path's pair pruned but for the candidates (leg, obstacle) ``(C,)`` each of
        :func:`swarm_candidates`: their axis distances and prune tests ``(n, C)`` are those of the full arrays,
        element by element, and the pairs kept are read in the full (n, L − 1, K) order (the candidates are in
        (leg, obstacle) order, so row by row the (n, C) mask is), so the sum is the same bits. A zone that keeps no
        candidate adds zeros."""
        leg, k, any_near = candidates
        ax = self.table[k, CX] - p0[:, leg, 0]
        ay = self.table[k, CY] - p0[:, leg, 1]
        h2 = _axis_distance2(ax, ay, legs[:, leg, 0], legs[:, leg, 1])  # (n, C)
        z_a, z_b = nodes[:, leg, 2], nodes[:, leg + 1, 2]
        total = np.zeros(len(nodes))
        for zone, near in zip(self.zones, any_near):
            if near:
                i, c = nonzero(~_prune(zone)(h2, z_a, z_b, zone.constants.take(k, PAIR_CONSTANTS[zone.exact])))
                total = total + self._pair_sum(nodes, zone, i, leg[c], k[c])  # (i, c) order is (i, leg, k) order
        return total

    def _pair_sum(self, nodes: np.ndarray, zone: Zone, i: np.ndarray, leg: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Σ V of ``zone`` over the pairs (path i, leg, obstacle k) ``(S,)`` each, by path, in the order given (the
        kept pairs of a full (n, L − 1, K) mask are its ``nonzero``, in (leg, obstacle) order for each path)."""
        if not len(i):  # no pair within reach: Σ V = 0 (the same zeros, without the passes over empty arrays)
            return np.zeros(len(nodes))
        flat, first = nodes.reshape(-1, 3), i * nodes.shape[1] + leg  # each kept leg's first node, by one index
        a, b = flat.take(first, axis=0), flat.take(first + 1, axis=0)  # (2.4× faster than nodes[i, leg])
        if zone.exact:
            v = _exact_pairs(*_split_legs(a, b - a, b, self.subdivisions), zone.table[k], zone.margin)  # (S, s)
        else:
            v = _paper_pairs(a, b - a, zone.table[k], zone.margin, self.subdivisions)
        return np.bincount(i, weights=v.sum(axis=1), minlength=len(nodes))

    def band_sum(self, nodes: np.ndarray) -> np.ndarray:
        """J3 by :func:`band_excess` (every UAV, terrain) in the chosen kernel: ``(n, L, 3)`` → ``(n,)``."""
        b = self.band
        if self.kernel == "numpy":
            return band_excess(nodes, b, self._altitude_subdivisions)
        grid = b.grid or FLAT_GROUND
        return self._numba_band(
            np.ascontiguousarray(nodes, dtype=np.float64), self._altitude_subdivisions, np.ascontiguousarray(b.offsets),
            b.rotate, b.z_min, b.z_max, b.above_ground, b.clearance, b.grid is not None,
            grid.sampling == "nearest", np.ascontiguousarray(grid.heights, dtype=np.float64), grid.padded, grid.table,
        )

    def altitude_points(self, nodes: np.ndarray) -> np.ndarray:
        """The altitudes J3 sums over (eq. (19)): of the split path's (L − 1)·s + 1 nodes (``split``), or of the
        path's own L = v + 2 nodes (``waypoints``). ``(n, L, 3)`` → ``(n, L', 1)``."""
        z = nodes[..., 2:]
        return subdivide(z, self._altitude_subdivisions)

    @property
    def _altitude_subdivisions(self) -> int:
        """Segments per leg of J3's node set: ``subdivisions`` (split) or 1 (the path's own nodes)."""
        return 1 if self.altitude_nodes == "waypoints" else self.subdivisions

    def terms(self, nodes: np.ndarray) -> CostTerms:
        """All cost terms of paths ``(n, L, 3)``."""
        n, L, _ = nodes.shape
        if self.kernel != "numpy":
            nodes = np.ascontiguousarray(nodes, dtype=np.float64)
            args = (nodes, self.subdivisions, self._zone_tables, self._zone_exact, self._zone_margins, self._fused_dz,
                    self.z_min, self.z_max, self.band.clearance, PRUNE_SLACK)
            # union: the paper zone's Σ V, then the exact zone's added; on several threads, the same bits
            j1, v_sum, j3 = call_kernel(self.kernel, self._numba_terms, self._threaded_terms, *args)
            if not len(self._fused_dz):
                j3 = None
        else:
            j1 = path_length(nodes)
            v_sum = self.violation_sum(nodes)
            j3 = None
        if len(self.prisms):
            v_sum = v_sum + self._prism_sum(nodes)
        obstacles = len(self.table) + len(self.prisms)
        if self.guard is not None:  # union over terrain: the ground is one more obstacle of J2
            v_sum = v_sum + self.guard.violation_sum(nodes, self.subdivisions)
            obstacles += 1
        if j3 is None:  # not summed by the numba kernel's pass (numpy, terrain, J3 over the path's own nodes)
            j3 = self.band_sum(nodes) if not self.band.paper else altitude_excess(
                self.altitude_points(nodes), self.z_min, self.z_max)
        w, share = self.weights, (L - 1) * self.subdivisions * obstacles  # J2: the mean over segments and obstacles
        if self.kernel != "numpy":  # the same operations, one compiled loop
            j2, total = self._numba_weighted(j1, v_sum, j3, share, w.length, w.violation, w.altitude)
        else:
            j2 = v_sum / share  # eqs. (17)-(18)
            with np.errstate(invalid="ignore"):
                total = w.length * j1 + w.violation * j2 + w.altitude * j3  # eq. (9)
        return CostTerms(length=j1, violation=j2, altitude=j3, total=total)

    def _prism_sum(self, nodes: np.ndarray) -> np.ndarray:
        """Σ over segments and prisms of V, by the chosen kernel, summed over the :attr:`models`:
        ``(n, L, 3)`` → ``(n,)``."""
        return sum(self._prism_zone_sum(nodes, z) for z in self.zones)

    def _prism_zone_sum(self, nodes: np.ndarray, zone: Zone) -> np.ndarray:
        if self.kernel != "numpy":
            p = self.prisms
            with deferred():  # Ctrl-C held, as call_kernel holds it for the cylinders' kernel
                return self._numba_prisms(np.ascontiguousarray(nodes, dtype=np.float64), self.subdivisions, p.table,
                                          p.edges, p.offsets, zone.exact, zone.margin, PRUNE_SLACK)
        return prism_violation_sum(nodes, self.subdivisions, self.prisms, zone.margin, zone.exact)

    def __call__(self, nodes: np.ndarray) -> np.ndarray:
        """J of paths ``(n, L, 3)`` → ``(n,)``."""
        return self.terms(nodes).total
