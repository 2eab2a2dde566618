"""Segment-versus-vertical-cylinder geometry shared by the exact violation model and the certificate."""

from __future__ import annotations

import numpy as np

FLAT_DZ = 1e-12  # metres: a segment rising less than this is treated as horizontal


def z_slab(p0: np.ndarray, p1: np.ndarray, z_low, z_high) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The part of segments ``p0 → p1`` ``(..., 3)`` with z in [z_low, z_high]: its ends' parameters t0, t1 along the
    segment and whether it is not empty, each ``(...)`` (a segment rising less than :data:`FLAT_DZ` counts as level)."""
    z0, dz = p0[..., 2], p1[..., 2] - p0[..., 2]
    flat = np.abs(dz) < FLAT_DZ
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = np.where(flat, -np.inf, (z_low - z0) / dz)
        tb = np.where(flat, np.inf, (z_high - z0) / dz)
    t0 = np.maximum(np.minimum(ta, tb), 0.0)
    t1 = np.minimum(np.maximum(ta, tb), 1.0)
    return t0, t1, np.where(flat, (z0 >= z_low) & (z0 <= z_high), t0 <= t1)


def segment_axis_distance(
    p0: np.ndarray, p1: np.ndarray, axis_xy: np.ndarray, z_low: np.ndarray, z_high: np.ndarray
) -> np.ndarray:
    """Elementwise smallest horizontal distance from a vertical axis to the part of a segment with z in
    [z_low, z_high]; ``inf`` where the segment never enters that range.

    ``p0``, ``p1``: segment ends ``(..., 3)``; ``axis_xy``: the axis ``(..., 2)``; ``z_low``, ``z_high``: ``(...)``;
    all broadcast together to the result's shape ``(...)``.
    """
    d = p1 - p0
    t0, t1, inside = z_slab(p0, p1, z_low, z_high)
    ax = p0[..., 0] - axis_xy[..., 0]
    ay = p0[..., 1] - axis_xy[..., 1]
    bx, by = d[..., 0], d[..., 1]
    bb = bx * bx + by * by
    with np.errstate(divide="ignore", invalid="ignore"):
        t_star = np.where(bb > 0, -(ax * bx + ay * by) / bb, 0.0)
    t = np.clip(t_star, t0, np.maximum(t0, t1))
    dist = np.hypot(ax + t * bx, ay + t * by)
    return np.where(inside, dist, np.inf)


def axis_distance(
    p0: np.ndarray, p1: np.ndarray, centers: np.ndarray, z_low: np.ndarray, z_high: np.ndarray
) -> np.ndarray:
    """:func:`segment_axis_distance` from every segment to every cylinder's axis.

    ``p0``, ``p1``: segment ends, shape ``(..., 3)``. ``centers``: axis points ``(K, 3)`` (only x, y used);
    ``z_low``, ``z_high``: ``(K,)``. Returns ``(..., K)``; ``inf`` where the segment never enters the z range.
    """
    return segment_axis_distance(p0[..., None, :], p1[..., None, :], centers[:, :2], z_low, z_high)
