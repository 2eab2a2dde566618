"""The exact collision certificate of a plan: every UAV segment against every cylinder, no sampling."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from thetaplan.geometry import axis_distance
from thetaplan.scenario import Scenario


@dataclass(frozen=True)
class Conflict:
    """One UAV segment that comes closer to an obstacle than ``uav_radius``."""

    uav: int
    segment: int  # from node `segment` to node `segment + 1`
    obstacle: int
    clearance: float  # horizontal distance to the cylinder's surface, m (negative: inside)


@dataclass(frozen=True)
class Certificate:
    """Result of :func:`certify`. ``clearance`` is the smallest surface clearance over all pairs (``inf`` if none)."""

    feasible: bool
    clearance: float
    conflicts: list[Conflict] = field(default_factory=list)
    out_of_bounds: list[tuple[int, int]] = field(default_factory=list)  # (uav, node)

    def describe(self, names: list[str]) -> str:
        """A plain sentence naming the obstacles and segments that make the plan unsafe."""
        parts = [f"{names[c.uav]} segment {c.segment}->{c.segment + 1} {_how_close(c.clearance)} obstacles[{c.obstacle}]"
                 for c in self.conflicts[:5]]
        parts += [f"{names[u]} node {i} lies outside the bounds or at/below ground" for u, i in self.out_of_bounds[:5]]
        more = len(self.conflicts) + len(self.out_of_bounds) - len(parts)
        return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


def _how_close(clearance: float) -> str:
    if clearance < 0:
        return f"cuts {-clearance:.2f} m into"
    return f"passes only {clearance:.2f} m from the surface of"


def segment_clearances(p0: np.ndarray, p1: np.ndarray, scenario: Scenario, inflate: float | None = None) -> np.ndarray:
    """Certify segments against the site's obstacles: surface clearance of each segment ``p0 → p1`` (``(..., 3)``
    each) to each cylinder, ``(..., K)``.

    The horizontal distance from the cylinder's axis to the part of the segment between ``base − inflate`` and
    ``height + inflate`` (``inflate`` defaults to uav_radius), minus the radius; ``inf`` where the segment passes
    wholly above or below. Every check of a path or a mission leg against the obstacles goes through here.
    """
    r = scenario.formation.uav_radius if inflate is None else inflate
    rho = axis_distance(p0, p1, scenario.centers, scenario.centers[:, 2] - r, scenario.tops + r)
    return rho - scenario.radii


def clearances(paths: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Surface clearance of each UAV segment to each cylinder: ``(N, L, 3)`` → ``(N, L − 1, K)``
    (:func:`segment_clearances` of consecutive nodes)."""
    return segment_clearances(paths[:, :-1, :], paths[:, 1:, :], scenario)


def outside_site(points: np.ndarray, scenario: Scenario, on_ground: bool = False) -> np.ndarray:
    """Points ``(..., 3)`` outside the bounds, or at/below the ground (below it only, with ``on_ground``): ``(...)``.

    The bounds are a box, so a segment is inside them exactly when both its ends are.
    """
    tol = 1e-9  # metres: rounding of centroid + offset at a bound is not a violation
    lower, upper = scenario.bounds.lower, scenario.bounds.upper
    z = points[..., 2]
    below = z < -tol if on_ground else z <= 0
    return np.any((points < lower - tol) | (points > upper + tol), axis=-1) | below


def certify(paths: np.ndarray, scenario: Scenario) -> Certificate:
    """Certify UAV paths ``(N, L, 3)``: clearance ≥ uav_radius everywhere, nodes inside the bounds, above ground."""
    r = scenario.formation.uav_radius
    c = clearances(paths, scenario)
    bad = np.argwhere(c < r)
    conflicts = [Conflict(int(n), int(s), int(k), float(c[n, s, k])) for n, s, k in bad]
    out = [(int(n), int(i)) for n, i in np.argwhere(outside_site(paths, scenario))]
    conflicts.sort(key=lambda x: x.clearance)
    return Certificate(feasible=not conflicts and not out, clearance=float(c.min()), conflicts=conflicts, out_of_bounds=out)
