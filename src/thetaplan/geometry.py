"""Segment-versus-vertical-cylinder geometry shared by the exact violation model and the certificate."""

from __future__ import annotations

import numpy as np


def axis_distance(
    p0: np.ndarray, p1: np.ndarray, centers: np.ndarray, z_low: np.ndarray, z_high: np.ndarray
) -> np.ndarray:
    """Smallest horizontal distance from each cylinder's axis to the part of each segment with z in [z_low, z_high].

    ``p0``, ``p1``: segment ends, shape ``(..., 3)``. ``centers``: axis points ``(K, 3)`` (only x, y used);
    ``z_low``, ``z_high``: ``(K,)``. Returns ``(..., K)``; ``inf`` where the segment never enters the z range.
    """
    p0 = p0[..., None, :]
    d = (p1 - p0[..., 0, :])[..., None, :]
    dz = d[..., 2]
    z0 = p0[..., 2]
    flat = np.abs(dz) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = np.where(flat, -np.inf, (z_low - z0) / dz)
        tb = np.where(flat, np.inf, (z_high - z0) / dz)
    t0 = np.maximum(np.minimum(ta, tb), 0.0)
    t1 = np.minimum(np.maximum(ta, tb), 1.0)
    inside = np.where(flat, (z0 >= z_low) & (z0 <= z_high), t0 <= t1)
    ax = p0[..., 0] - centers[:, 0]
    ay = p0[..., 1] - centers[:, 1]
    bx, by = d[..., 0], d[..., 1]
    bb = bx * bx + by * by
    with np.errstate(divide="ignore", invalid="ignore"):
        t_star = np.where(bb > 0, -(ax * bx + ay * by) / bb, 0.0)
    t = np.clip(t_star, t0, np.maximum(t0, t1))
    dist = np.hypot(ax + t * bx, ay + t * by)
    return np.where(inside, dist, np.inf)
