"""The SPSO benchmark's cost (Phung & Ha 2021, the published code's ``MyCost``): J = 5·J1 + J2 + 10·J3 + J4.

As the site's README states it (docs/sites.md), on the path's nodes alone (no subdivision), for one vehicle of size
``formation.uav_radius``:

- J1 the 3-D polyline's length;
- J2 per threat and segment, d the horizontal distance from the threat's axis to the segment, R its radius:
  0 if d > R + size + danger, ∞ if d < R + size, else R + size + danger − d;
- J3 per free node: ∞ below the ground, else |h − (z_min + z_max)/2|, h its height (above the ground with
  ``altitude.reference: ground``);
- J4 for each pair of consecutive segments projected on the horizontal plane (a zero-length projection is replaced by
  the nearest non-zero one before, resp. after it), the turning angle in degrees when it exceeds 45°, and the change
  of climb angle in degrees when it exceeds 45°.

Infinities are kept (the published code's ``J_inf = inf``), so costs compare one to one with its numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.cost import FLAT_GROUND, CostTerms, leg_axis_distance2, path_length
from thetaplan.kernels.policy import Kernel, call_kernel, compiled_cost_kernels, note_compilation, resolve_kernel
from thetaplan.kernels.table import CX, CY, R2, obstacle_table
from thetaplan.site.schema import Scenario


@dataclass(frozen=True)
class SpsoWeights:
    """The published code's weights and limits."""

    length: float = 5.0  # b1
    threat: float = 1.0  # b2
    altitude: float = 10.0  # b3
    smoothness: float = 1.0  # b4
    danger: float = 10.0  # danger_dist, in drone sizes
    turning_max: float = 45.0  # degrees
    climb_max: float = 45.0  # degrees


class SpsoCost:
    """The SPSO cost of centroid paths in one scenario: ``(n, L, 3)`` nodes (absolute z) → ``(n,)``.

    ``kernel``: ``"numpy"`` (the methods below), ``"numba"`` (``thetaplan.kernels.cost_numba.spso_terms``, one loop)
    or ``"aot"`` (the same, compiled ahead of time); None picks one by :func:`thetaplan.cost.resolve_kernel`. All give
    the same costs.
    """

    def __init__(self, scenario: Scenario, weights: SpsoWeights = SpsoWeights(), kernel: Kernel | None = None):
        self.scenario = scenario
        self.weights = weights
        self.z_min, self.z_max = scenario.altitude.min, scenario.altitude.max
        self.size = scenario.formation.uav_radius  # drone_size
        self.table = obstacle_table(scenario, 0.0)
        self.kernel = resolve_kernel(kernel)
        if self.kernel != "numpy":  # the kernel's constant arguments, built once
            k = compiled_cost_kernels(self.kernel)
            self._spso_terms = k.spso_terms
            self._threaded_terms = getattr(k, "spso_terms_threads", None)  # numba's (not in the ahead-of-time build)
            if self.kernel == "numba":
                note_compilation(self._spso_terms, self._threaded_terms)
            t, grid = self.table, scenario.terrain_grid or FLAT_GROUND
            self._threats = np.ascontiguousarray(np.column_stack([t[:, CX], t[:, CY], np.sqrt(t[:, R2])]))
            self._ground = (scenario.terrain_grid is not None, grid.sampling == "nearest",
                            np.ascontiguousarray(grid.heights, dtype=np.float64), grid.padded, grid.table)

    def threat_cost(self, nodes: np.ndarray) -> np.ndarray:
        """J2: ``(n, L, 3)`` → ``(n,)``."""
        p0 = nodes[:, :-1, :]
        d = np.sqrt(leg_axis_distance2(p0, nodes[:, 1:, :] - p0, self.table))  # (n, L − 1, K)
        r = np.sqrt(self.table[:, R2])
        edge = r + self.size + self.weights.danger * self.size
        per_pair = np.where(d > edge, 0.0, np.where(d < r + self.size, np.inf, edge - d))
        return per_pair.sum(axis=(1, 2))

    def altitude_cost(self, nodes: np.ndarray) -> np.ndarray:
        """J3 over the free nodes: ``(n, L, 3)`` → ``(n,)``."""
        inner = nodes[:, 1:-1, :]
        above = inner[..., 2] - self.scenario.ground_height(inner[..., :2])
        h = above if self.scenario.altitude.reference == "ground" else inner[..., 2]
        return np.where(above < 0.0, np.inf, np.abs(h - 0.5 * (self.z_min + self.z_max))).sum(axis=1)

    def smoothness_cost(self, nodes: np.ndarray) -> np.ndarray:
        """J4: ``(n, L, 3)`` → ``(n,)``."""
        seg = np.diff(nodes, axis=1)  # (n, L − 1, 3)
        flat = seg[..., :2]
        nonzero = np.any(flat != 0.0, axis=2)  # (n, L − 1)
        count = seg.shape[1]
        index = np.broadcast_to(np.arange(count), nonzero.shape)
        # the nearest non-zero projection at or before k (else segment 0), at or after k (else the last)
        before = np.maximum.accumulate(np.where(nonzero, index, 0), axis=1)
        after = np.minimum.accumulate(np.where(nonzero, index, count - 1)[:, ::-1], axis=1)[:, ::-1]
        rows = np.arange(len(nodes))[:, None]
        s1 = flat[rows, before[:, :-1]]  # (n, L − 2, 2), for pairs (k, k + 1)
        s2 = flat[rows, after[:, 1:]]
        cross = np.abs(s1[..., 0] * s2[..., 1] - s1[..., 1] * s2[..., 0])
        dot = s1[..., 0] * s2[..., 0] + s1[..., 1] * s2[..., 1]
        turning = np.degrees(np.arctan2(cross, dot))
        climb1 = np.degrees(np.arctan2(seg[:, :-1, 2], np.hypot(s1[..., 0], s1[..., 1])))
        climb2 = np.degrees(np.arctan2(seg[:, 1:, 2], np.hypot(s2[..., 0], s2[..., 1])))
        change = np.abs(climb2 - climb1)
        w = self.weights
        return (np.where(turning > w.turning_max, turning, 0.0) + np.where(change > w.climb_max, change, 0.0)).sum(1)

    def _numba_terms(self, nodes: np.ndarray) -> tuple[np.ndarray, ...]:
        """The compiled kernel's four terms (:func:`~thetaplan.kernels.policy.call_kernel`: on numba's threads)."""
        w = self.weights
        args = (np.ascontiguousarray(nodes, dtype=np.float64), self._threats, self.size, w.danger * self.size,
                0.5 * (self.z_min + self.z_max), self.scenario.altitude.reference == "ground", w.turning_max,
                w.climb_max, *self._ground)
        return call_kernel(self.kernel, self._spso_terms, self._threaded_terms, *args)

    def terms(self, nodes: np.ndarray) -> CostTerms:
        """All terms of paths ``(n, L, 3)``; ``smoothness`` is J4."""
        if self.kernel != "numpy":
            j1, j2, j3, j4 = self._numba_terms(nodes)
        else:
            j1, j2 = path_length(nodes), self.threat_cost(nodes)
            j3, j4 = self.altitude_cost(nodes), self.smoothness_cost(nodes)
        w = self.weights
        total = w.length * j1 + w.threat * j2 + w.altitude * j3 + w.smoothness * j4
        return CostTerms(length=j1, violation=j2, altitude=j3, total=total, smoothness=j4)

    def __call__(self, nodes: np.ndarray) -> np.ndarray:
        """J of paths ``(n, L, 3)`` → ``(n,)``."""
        return self.terms(nodes).total
