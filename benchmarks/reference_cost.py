"""The direct NumPy translation of the paper's cost (eqs. 8-16): the yardstick of ``benchmarks/speed.py``.

Not part of the package. It broadcasts over particles × segments × obstacles with full temporaries (the paper
model's V at each segment's point nearest the axis, docs/model.md), as the package's first ``thetaplan.cost`` did (copied from it, geometry included, so that later changes to the package
cannot move the yardstick). ``tests/test_cost_kernel.py`` checks that the package's kernels agree with it.
"""

from __future__ import annotations

import numpy as np

from thetaplan.cost import CostTerms
from thetaplan.formation import formation_radius
from thetaplan.site.schema import Weights
from thetaplan.site.schema import Scenario


def subdivide(nodes: np.ndarray, subdivisions: int) -> np.ndarray:
    """``(n, L, 3)`` → ``(n, (L − 1)·s + 1, 3)``: every leg split into ``subdivisions`` equal segments."""
    n, L, _ = nodes.shape
    frac = np.arange(subdivisions) / subdivisions
    legs = np.diff(nodes, axis=1)
    points = nodes[:, :-1, None, :] + frac[None, None, :, None] * legs[:, :, None, :]
    return np.concatenate([points.reshape(n, (L - 1) * subdivisions, 3), nodes[:, -1:, :]], axis=1)


def axis_distance(p0, p1, centers, z_low, z_high):
    """Horizontal distance from each cylinder axis to the part of each segment with z in [z_low, z_high]."""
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


class ReferenceCost:
    """Drop-in for :class:`thetaplan.cost.PathCost` (``terms``, ``__call__``), one broadcast per term."""

    def __init__(self, scenario: Scenario, weights: Weights = Weights(), violation: str = "paper",
                 subdivisions: int = 8):
        self.weights = weights
        self.violation_model = violation
        self.subdivisions = subdivisions
        self.z_min, self.z_max = scenario.altitude.min, scenario.altitude.max
        self.centers = scenario.centers
        self.radii = scenario.radii
        self.tops = scenario.tops
        self.margin = scenario.formation.uav_radius + formation_radius(scenario.offsets)  # r_Q + r_F

    def violation(self, points: np.ndarray) -> np.ndarray:
        """J2 (eqs. 11-15), ``(n, m + 1, 3)`` → ``(n,)``."""
        if self.violation_model == "paper":
            a, b = points[:, :-1, None, :], points[:, 1:, None, :]  # (n, m, 1, 3)
            seg = b - a
            to_axis = self.centers[:, :2] - a[..., :2]  # (n, m, K, 2)
            dd = np.sum(seg[..., :2] ** 2, axis=3)  # (n, m, 1)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(dd > 0, np.clip(np.sum(to_axis * seg[..., :2], axis=3) / dd, 0, 1), 0.5)  # (n, m, K)
            near = a + t[..., None] * seg  # the segment's point nearest the axis, (n, m, K, 3)
            d = np.linalg.norm(near - self.centers, axis=3)  # d_l,k (eq. 14)
            zc = np.minimum(near[..., 2], self.tops) - self.centers[:, 2]
            r_safe = self.margin + np.sqrt(self.radii**2 + zc**2)  # r_s,k = r_Q + r_F + d_s,k (eqs. 11-12)
        else:
            d = axis_distance(points[:, :-1, :], points[:, 1:, :], self.centers,
                              self.centers[:, 2] - self.margin, self.tops + self.margin)
            r_safe = self.radii + self.margin
        return np.maximum(1.0 - d / r_safe, 0.0).mean(axis=(1, 2))

    def terms(self, nodes: np.ndarray) -> CostTerms:
        points = subdivide(nodes, self.subdivisions)
        j1 = np.linalg.norm(np.diff(nodes, axis=1), axis=2).sum(axis=1)  # eqs. 9-10
        j2 = self.violation(points)
        z = points[..., 2]
        dz = np.maximum(z - self.z_max, 0.0) + np.maximum(self.z_min - z, 0.0)
        j3 = np.where(z <= 0.0, np.inf, dz).sum(axis=1)  # eq. 16
        w = self.weights
        with np.errstate(invalid="ignore"):
            total = w.length * j1 + w.violation * j2 + w.altitude * j3
        return CostTerms(length=j1, violation=j2, altitude=j3, total=total)

    def __call__(self, nodes: np.ndarray) -> np.ndarray:
        return self.terms(nodes).total
