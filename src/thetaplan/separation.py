"""Separation in time: the closest approach of two piecewise-linear trajectories, in closed form (docs/model.md).

A trajectory is its breakpoints, times ``(K,)`` increasing and positions ``(K, 3)``, straight at constant velocity
between them and at rest before the first and after the last. Over the union of both breakpoint sets each of the
two moves linearly, so their difference does too, and its smallest norm on each interval is that of a point to a
segment: no sampling.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from thetaplan.arrays import sorted_unique


@dataclass(frozen=True)
class Approach:
    """The closest approach of UAVs ``pair`` (indices): ``distance`` m at time ``time`` s from the common start."""

    distance: float
    time: float
    pair: tuple[int, int]


def positions_at(times: np.ndarray, points: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Position of the trajectory ``(times (K,), points (K, 3))`` at times ``t (T,)``: ``(T, 3)``."""
    return np.stack([np.interp(t, times, points[:, i]) for i in range(points.shape[1])], axis=1)


def closest_approach(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> tuple[float, float]:
    """Smallest distance between trajectories ``a`` and ``b`` (each ``(times, points)``) and when: ``(m, s)``."""
    t = sorted_unique(np.concatenate([a[0], b[0]]))
    rel = positions_at(*a, t) - positions_at(*b, t)  # (T, 3): the difference at every breakpoint
    if len(t) == 1:
        return float(np.linalg.norm(rel[0])), float(t[0])
    r0, d = rel[:-1], np.diff(rel, axis=0)
    dd = np.einsum("ij,ij->i", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(dd > 0, np.clip(-np.einsum("ij,ij->i", r0, d) / dd, 0.0, 1.0), 0.0)
    dist = np.linalg.norm(r0 + s[:, None] * d, axis=1)
    k = int(np.argmin(dist))
    return float(dist[k]), float(t[k] + s[k] * (t[k + 1] - t[k]))


def min_separation(trajectories: list[tuple[np.ndarray, np.ndarray]]) -> Approach:
    """The closest approach over every pair of trajectories (``inf`` with fewer than two)."""
    best = Approach(float("inf"), 0.0, (0, 0))
    for i, j in itertools.combinations(range(len(trajectories)), 2):
        distance, time = closest_approach(trajectories[i], trajectories[j])
        if distance < best.distance:
            best = Approach(distance, time, (i, j))
    return best
