"""The validity checker: the one place that says whether points and segments are clear of the site (OMPL's
``StateValidityChecker`` and ``MotionValidator``, with this project's exact clearances).

The certificate, the missions' certificate, diagnose, the simulator's metrics and the start/target checks all ask
here; each obstacle kind answers for its own obstacles (:class:`~thetaplan.site.kinds.base.ObstacleBatch`).
"""

from __future__ import annotations

import numpy as np

from thetaplan.site.schema import Scenario

GROUND_TOLERANCE = 0.01  # m: a home or landing read back from a file (1 mm lat/lon, 1 µm alt) over a sloped DEM


def segment_clearances(a: np.ndarray, b: np.ndarray, scenario: Scenario, inflate: float | None = None) -> np.ndarray:
    """Surface clearance of each segment ``a → b`` (``(..., 3)`` each) to each obstacle, ``(..., K)``, obstacles in
    the order of ``scenario.obstacles``; below ``inflate`` (default uav_radius) is a collision. Every check of a path
    or of a mission leg against the obstacles goes through here.

    With ``r`` = ``inflate``: cylinders, the horizontal distance from the axis to the part of the segment between
    ``base − r`` and ``height + r``, minus the radius; prisms, the horizontal distance from the footprint to the part
    of the segment between ``base − r`` and ``top + r`` (0 if it enters); other kinds, their own. ``inf`` where the
    segment passes wholly above or below.
    """
    r = scenario.formation.uav_radius if inflate is None else inflate
    out = np.empty((*a.shape[:-1], len(scenario.obstacles)))
    for ids, batch in scenario.obstacle_batches:
        out[..., ids] = batch.clearances(a, b, r)
    return out


def clearances(paths: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Surface clearance of each UAV segment to each obstacle: ``(N, L, 3)`` → ``(N, L − 1, K)``
    (:func:`segment_clearances` of consecutive nodes)."""
    return segment_clearances(paths[:, :-1, :], paths[:, 1:, :], scenario)


def obstacles_containing(scenario: Scenario, p: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Indices into ``obstacles`` (sorted) of the obstacles that contain the point ``p`` ``(3,)`` once widened by
    ``margin`` horizontally and vertically."""
    hits = [ids[batch.contains(p, margin)] for ids, batch in scenario.obstacle_batches]
    return np.sort(np.concatenate([np.zeros(0, dtype=int), *hits]))


def outside_site(points: np.ndarray, scenario: Scenario, on_ground: bool = False) -> np.ndarray:
    """Points ``(..., 3)`` outside the bounds, or at/below z = 0 (with ``on_ground``: below the ground's surface,
    where take-offs and landings touch it): ``(...)``. The bounds are a box, so a segment is inside them exactly when
    both its ends are (over terrain, the certificate's ground check covers what lies between).
    """
    tol = 1e-9  # metres: rounding of centroid + offset at a bound is not a violation
    lower, upper = scenario.bounds.lower, scenario.bounds.upper
    z = points[..., 2]
    below = z < scenario.ground_height(points[..., :2]) - GROUND_TOLERANCE if on_ground else z <= 0
    return np.any((points < lower - tol) | (points > upper + tol), axis=-1) | below
