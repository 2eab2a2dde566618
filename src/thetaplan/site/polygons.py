"""Polygon prisms for the cost kernels: the prism table and segment-to-footprint geometry, vectorised.

A prism's footprint is stored as a flat edge table (every ring's edges, exterior and holes, ``(E, 4)`` rows
x0, y0, x1, y1) with per-prism offsets, so that the compiled kernel can loop over it; the numpy kernel uses the same
edges padded to a rectangle ``(K_p, E_max, 4)`` with zero-length edges at a vertex, which change neither a
distance nor an inside test. The certificate does not use this module: it asks shapely (:mod:`thetaplan.certificate`),
so the two are independent and the tests compare them.

The distance of a segment to a footprint is 0 when the segment touches or enters it, else the smallest distance
to an edge; the even–odd rule over all rings decides inside. Where several candidates tie, the first in the order
(edge, then crossing, start, end, edge start, edge end) wins, in both kernels alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.site.schema import Scenario

# Columns of the prism table (K_p, 5). PX, PY are the centre of a disc holding the footprint (radius PR): the same
# columns as the cylinder table's CX, CY, so the legs' distance to them is computed by the same function.
PX, PY, PR, PBASE, PTOP = range(5)


@dataclass(frozen=True, eq=False)
class PrismTable:
    """The scenario's prisms for the kernels: ``table`` ``(K_p, 5)``, ``edges`` ``(E, 4)`` with prism j's edges at
    ``offsets[j]:offsets[j + 1]`` (``(K_p + 1,)`` int64), and the same edges ``padded`` ``(K_p, E_max, 4)``."""

    table: np.ndarray
    edges: np.ndarray
    offsets: np.ndarray
    padded: np.ndarray

    def __len__(self) -> int:
        return len(self.table)


def _ring_edges(ring: np.ndarray) -> np.ndarray:
    """Edges ``(M, 4)`` of a ring ``(M, 2)`` or its closed form ``(M + 1, 2)``."""
    closed = ring if np.array_equal(ring[0], ring[-1]) else np.vstack([ring, ring[:1]])
    return np.hstack([closed[:-1], closed[1:]])


def prism_table(scenario: Scenario) -> PrismTable:
    """The :class:`PrismTable` of ``scenario``'s prisms (empty arrays when it has none)."""
    per_prism = [np.vstack([_ring_edges(np.asarray(r, dtype=float)) for r in (p.polygon, *p.holes)])
                 for p in scenario.prisms]
    table = np.empty((len(per_prism), 5))
    for j, (p, e) in enumerate(zip(scenario.prisms, per_prism)):
        lo, hi = e[:, :2].min(axis=0), e[:, :2].max(axis=0)
        centre = 0.5 * (lo + hi)
        table[j] = [*centre, np.sqrt(np.max(np.sum((e[:, :2] - centre) ** 2, axis=1))), p.base, p.top]
    counts = np.array([len(e) for e in per_prism], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    padded = np.empty((len(per_prism), int(counts.max(initial=1)), 4))
    for j, e in enumerate(per_prism):
        padded[j, : len(e)] = e
        padded[j, len(e):] = np.tile(e[0, :2], 2)  # zero-length edges at the first vertex
    edges = np.vstack(per_prism) if per_prism else np.empty((0, 4))
    return PrismTable(table=table, edges=edges, offsets=offsets, padded=padded)


def point_segment2(px, py, x0, y0, x1, y1):
    """Squared distance from points p to segments (x0, y0) → (x1, y1), and the segments' parameter of the nearest
    point (0 for a zero-length segment); all broadcast together."""
    wx, wy = x1 - x0, y1 - y0
    ww = wx * wx + wy * wy
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ww > 0, np.clip(((px - x0) * wx + (py - y0) * wy) / ww, 0.0, 1.0), 0.0)
    dx, dy = x0 + t * wx - px, y0 + t * wy - py
    return dx * dx + dy * dy, t


def inside(q: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Whether points ``q`` ``(..., 2)`` lie inside footprints ``edges`` ``(..., E, 4)`` (even–odd rule): ``(...)``."""
    qx, qy = q[..., None, 0], q[..., None, 1]
    x0, y0, x1, y1 = (edges[..., c] for c in range(4))
    spans = (y0 > qy) != (y1 > qy)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x0 + (qy - y0) * (x1 - x0) / (y1 - y0)
    return (np.count_nonzero(spans & (qx < x_cross), axis=-1) % 2) == 1


def depth(q: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Distance of points ``q`` ``(..., 2)`` inside a footprint to its boundary, 0 outside: ``(...)``."""
    d2, _ = point_segment2(q[..., None, 0], q[..., None, 1], *(edges[..., c] for c in range(4)))
    return np.where(inside(q, edges), np.sqrt(d2.min(axis=-1)), 0.0)


def segment_footprint(a: np.ndarray, b: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal distance δ from segments ``a → b`` ``(..., 2)`` to footprints ``edges`` ``(..., E, 4)`` (0 if the
    segment touches or enters it) and the parameter t ∈ [0, 1] of the segment's nearest point (0 when ``a`` is
    inside): two arrays ``(...)``."""
    ax, ay, bx, by = (v[..., None] for v in (a[..., 0], a[..., 1], b[..., 0], b[..., 1]))
    x0, y0, x1, y1 = (edges[..., c] for c in range(4))
    oa = (x1 - x0) * (ay - y0) - (y1 - y0) * (ax - x0)
    ob = (x1 - x0) * (by - y0) - (y1 - y0) * (bx - x0)
    oc = (bx - ax) * (y0 - ay) - (by - ay) * (x0 - ax)
    od = (bx - ax) * (y1 - ay) - (by - ay) * (x1 - ax)
    cross = (oa * ob < 0.0) & (oc * od < 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_cross = np.where(cross, oa / (oa - ob), 0.0)
    d_a, _ = point_segment2(ax, ay, x0, y0, x1, y1)
    d_b, _ = point_segment2(bx, by, x0, y0, x1, y1)
    d_0, t_0 = point_segment2(x0, y0, ax, ay, bx, by)
    d_1, t_1 = point_segment2(x1, y1, ax, ay, bx, by)
    d2 = np.stack(np.broadcast_arrays(np.where(cross, 0.0, np.inf), d_a, d_b, d_0, d_1), axis=-1)
    t = np.stack(np.broadcast_arrays(t_cross, np.zeros_like(d_a), np.ones_like(d_a), t_0, t_1), axis=-1)
    flat = (*d2.shape[:-2], d2.shape[-2] * d2.shape[-1])  # (..., E·5) in (edge, candidate) order
    d2, t = d2.reshape(flat), t.reshape(flat)
    best = np.argmin(d2, axis=-1)[..., None]
    delta = np.sqrt(np.take_along_axis(d2, best, axis=-1)[..., 0])
    t_best = np.take_along_axis(t, best, axis=-1)[..., 0]
    a_in = inside(a, edges)
    return np.where(a_in, 0.0, delta), np.where(a_in, 0.0, t_best)
