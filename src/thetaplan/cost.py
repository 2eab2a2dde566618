"""The paper's cost J = β1·J1 + β2·J2 + β3·J3 (eqs. 8-16), vectorised over a swarm of paths.

Every function takes path nodes of shape ``(n, L, 3)`` (start and target included) and returns ``(n,)``.
The path is split into m = (L − 1)·subdivisions segments before J2 and J3 are evaluated, because the paper's
check at leg midpoints alone lets a path with J2 = 0 cut through a cylinder.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from thetaplan.formation import formation_radius
from thetaplan.geometry import axis_distance
from thetaplan.scenario import Scenario

ViolationModel = Literal["paper", "exact"]
_CHUNK_ELEMENTS = 4_000_000  # particles × segments × obstacles evaluated at once: bounds memory


@dataclass(frozen=True)
class Weights:
    """Weights of the cost terms (eq. 8). β2 = 1e6 makes the bridge optimum collision-free (see docs/model.md)."""

    length: float = 1.0  # β1
    violation: float = 1.0e6  # β2
    altitude: float = 1.0  # β3


@dataclass(frozen=True)
class CostTerms:
    """The cost terms of n paths, each of shape ``(n,)``."""

    length: np.ndarray  # J1
    violation: np.ndarray  # J2
    altitude: np.ndarray  # J3
    total: np.ndarray  # J


def subdivide(nodes: np.ndarray, subdivisions: int) -> np.ndarray:
    """Split every leg into ``subdivisions`` equal segments: ``(n, L, 3)`` → ``(n, (L − 1)·s + 1, 3)``."""
    n, L, _ = nodes.shape
    frac = np.arange(subdivisions) / subdivisions
    legs = np.diff(nodes, axis=1)
    points = nodes[:, :-1, None, :] + frac[None, None, :, None] * legs[:, :, None, :]
    return np.concatenate([points.reshape(n, (L - 1) * subdivisions, 3), nodes[:, -1:, :]], axis=1)


def path_length(nodes: np.ndarray) -> np.ndarray:
    """J1: the sum of leg lengths (eqs. 9-10). ``(n, L, 3)`` → ``(n,)``."""
    return np.linalg.norm(np.diff(nodes, axis=1), axis=2).sum(axis=1)


def altitude_excess(points: np.ndarray, z_min: float, z_max: float) -> np.ndarray:
    """J3: summed distance outside the band [z_min, z_max] over the path's nodes, ∞ at or below ground (eq. 16).

    ``points``: ``(n, m + 1, 3)`` → ``(n,)``.
    """
    z = points[..., 2]
    dz = np.maximum(z - z_max, 0.0) + np.maximum(z_min - z, 0.0)
    dz = np.where(z <= 0.0, np.inf, dz)
    return dz.sum(axis=1)


class PathCost:
    """The cost of centroid paths in one scenario. Knows the paper's equations, nothing of optimisers."""

    def __init__(
        self,
        scenario: Scenario,
        weights: Weights = Weights(),
        violation: ViolationModel = "paper",
        subdivisions: int = 8,
    ):
        self.weights = weights
        self.violation_model = violation
        self.subdivisions = subdivisions
        self.z_min, self.z_max = scenario.altitude.min, scenario.altitude.max
        self.centers = scenario.centers
        self.radii = scenario.radii
        self.tops = scenario.tops
        self.margin = scenario.formation.uav_radius + formation_radius(scenario.offsets)  # r_Q + r_F

    def violation(self, points: np.ndarray) -> np.ndarray:
        """J2: mean over segments and obstacles of max(1 − d/r_s, 0) (eqs. 11-15). ``(n, m + 1, 3)`` → ``(n,)``."""
        n, m1, _ = points.shape
        step = max(1, _CHUNK_ELEMENTS // max(1, (m1 - 1) * len(self.radii)))
        kernel = self._paper_violation if self.violation_model == "paper" else self._exact_violation
        return np.concatenate([kernel(points[i : i + step]) for i in range(0, n, step)])

    def _paper_violation(self, points: np.ndarray) -> np.ndarray:
        mid = 0.5 * (points[:, :-1, :] + points[:, 1:, :])[:, :, None, :]  # (n, m, 1, 3)
        d = np.linalg.norm(mid - self.centers, axis=3)  # d_l,k (eq. 14)
        zc = np.minimum(mid[..., 2], self.tops) - self.centers[:, 2]
        r_safe = self.margin + np.sqrt(self.radii**2 + zc**2)  # r_s,k = r_Q + r_F + d_s,k (eqs. 11-12)
        return np.maximum(1.0 - d / r_safe, 0.0).mean(axis=(1, 2))

    def _exact_violation(self, points: np.ndarray) -> np.ndarray:
        rho = axis_distance(
            points[:, :-1, :], points[:, 1:, :], self.centers,
            self.centers[:, 2] - self.margin, self.tops + self.margin,
        )
        r_safe = self.radii + self.margin
        return np.maximum(1.0 - rho / r_safe, 0.0).mean(axis=(1, 2))

    def terms(self, nodes: np.ndarray) -> CostTerms:
        """All cost terms of paths ``(n, L, 3)``."""
        points = subdivide(nodes, self.subdivisions)
        j1 = path_length(nodes)
        j2 = self.violation(points)
        j3 = altitude_excess(points, self.z_min, self.z_max)
        w = self.weights
        with np.errstate(invalid="ignore"):
            total = w.length * j1 + w.violation * j2 + w.altitude * j3
        return CostTerms(length=j1, violation=j2, altitude=j3, total=total)

    def __call__(self, nodes: np.ndarray) -> np.ndarray:
        """J of paths ``(n, L, 3)`` → ``(n,)``."""
        return self.terms(nodes).total
