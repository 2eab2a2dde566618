"""Segment-versus-vertical-cylinder geometry shared by the exact violation model and the certificate."""

from __future__ import annotations

import numpy as np

FLAT_DZ = 1e-12  # metres: a segment rising less than this is treated as horizontal


def fill_where(values: np.ndarray, mask: np.ndarray, fill: float) -> np.ndarray:
    """``np.where(mask, fill, values)`` in place in ``values`` (an array of the result's shape that the caller owns),
    ``mask`` broadcasting to it. numpy's ``where`` with a scalar operand copies all three operands through its
    buffers (~half of the cost kernel's instructions, measured); the masked positions are rare here (vertical legs,
    the ground), so this writes only those, and nothing when there are none."""
    if not (mask.any() if isinstance(mask, np.ndarray) else np.any(mask)):  # the method: no fromnumeric wrapper
        return values
    if np.ndim(values) == 0:  # a scalar result: nothing to write into
        return np.where(mask, fill, values)
    values[np.broadcast_to(mask, values.shape)] = fill
    return values


def z_slab(p0: np.ndarray, p1: np.ndarray, z_low, z_high) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The part of segments ``p0 → p1`` ``(..., 3)`` with z in [z_low, z_high]: its ends' parameters t0, t1 along the
    segment and whether it is not empty, each ``(...)`` (a segment rising less than :data:`FLAT_DZ` counts as level)."""
    z0, dz = p0[..., 2], p1[..., 2] - p0[..., 2]
    flat = np.abs(dz) < FLAT_DZ
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = fill_where((z_low - z0) / dz, flat, -np.inf)
        tb = fill_where((z_high - z0) / dz, flat, np.inf)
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
        t_star = fill_where(-(ax * bx + ay * by) / bb, ~(bb > 0), 0.0)
    t = np.clip(t_star, t0, np.maximum(t0, t1))
    return fill_where(np.hypot(ax + t * bx, ay + t * by), ~inside, np.inf)


def axis_distance(
    p0: np.ndarray, p1: np.ndarray, centers: np.ndarray, z_low: np.ndarray, z_high: np.ndarray
) -> np.ndarray:
    """:func:`segment_axis_distance` from every segment to every cylinder's axis.

    ``p0``, ``p1``: segment ends, shape ``(..., 3)``. ``centers``: axis points ``(K, 3)`` (only x, y used);
    ``z_low``, ``z_high``: ``(K,)``. Returns ``(..., K)``; ``inf`` where the segment never enters the z range.
    """
    return segment_axis_distance(p0[..., None, :], p1[..., None, :], centers[:, :2], z_low, z_high)
