"""The exact collision certificate of a plan: every UAV segment against every cylinder and over the terrain's
every cell, no sampling; and where each UAV leaves the altitude band (reported, not a collision)."""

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
class GroundConflict:
    """One UAV segment that comes closer to the terrain than ``terrain.clearance`` somewhere along it."""

    uav: int
    segment: int
    height: float  # a lower bound of the segment's least height above the ground, m (negative: below it)


@dataclass(frozen=True)
class BandExcursion:
    """A UAV node outside the altitude band, or (over terrain) a segment that may dip below its floor."""

    uav: int
    where: str  # "node i" or "segment i->i+1"
    excess: float  # metres outside the band (a bound for a segment)


@dataclass(frozen=True)
class Certificate:
    """Result of :func:`certify`. ``clearance`` is the smallest surface clearance over all pairs (``inf`` if none).
    ``band`` lists where UAVs leave the altitude band: a fact about the plan, not a collision."""

    feasible: bool
    clearance: float
    conflicts: list[Conflict] = field(default_factory=list)
    out_of_bounds: list[tuple[int, int]] = field(default_factory=list)  # (uav, node)
    ground: list[GroundConflict] = field(default_factory=list)
    band: list[BandExcursion] = field(default_factory=list)

    def describe(self, names: list[str]) -> str:
        """A plain sentence naming the obstacles and segments that make the plan unsafe."""
        parts = [f"{names[c.uav]} segment {c.segment}->{c.segment + 1} {_how_close(c.clearance)} obstacles[{c.obstacle}]"
                 for c in self.conflicts[:5]]
        parts += [f"{names[g.uav]} segment {g.segment}->{g.segment + 1} comes within {g.height:.2f} m of the terrain"
                  for g in self.ground[:5]]
        parts += [f"{names[u]} node {i} lies outside the bounds or at/below ground" for u, i in self.out_of_bounds[:5]]
        more = len(self.conflicts) + len(self.ground) + len(self.out_of_bounds) - len(parts)
        return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


def _how_close(clearance: float) -> str:
    if clearance < 0:
        return f"cuts {-clearance:.2f} m into"
    return f"passes only {clearance:.2f} m from the surface of"


def clearances(paths: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Surface clearance of each UAV segment to each cylinder: ``(N, L, 3)`` → ``(N, L − 1, K)``.

    The horizontal distance from the cylinder's axis to the part of the segment between ``base − uav_radius`` and
    ``height + uav_radius``, minus the radius; ``inf`` where the segment passes wholly above or below.
    """
    r = scenario.formation.uav_radius
    rho = axis_distance(
        paths[:, :-1, :], paths[:, 1:, :], scenario.centers, scenario.centers[:, 2] - r, scenario.tops + r
    )
    return rho - scenario.radii


def certify(paths: np.ndarray, scenario: Scenario) -> Certificate:
    """Certify UAV paths ``(N, L, 3)``: clearance ≥ uav_radius everywhere, nodes inside the bounds, above ground."""
    r = scenario.formation.uav_radius
    c = clearances(paths, scenario)
    bad = np.argwhere(c < r)
    conflicts = [Conflict(int(n), int(s), int(k), float(c[n, s, k])) for n, s, k in bad]
    lower, upper = scenario.bounds.lower, scenario.bounds.upper
    tol = 1e-9  # metres: rounding of centroid + offset at a bound is not a violation
    outside = np.any((paths < lower - tol) | (paths > upper + tol), axis=2) | (paths[..., 2] <= 0)
    out = [(int(n), int(i)) for n, i in np.argwhere(outside)]
    conflicts.sort(key=lambda x: x.clearance)
    ground = ground_conflicts(paths, scenario)
    return Certificate(feasible=not conflicts and not out and not ground, clearance=float(c.min()),
                       conflicts=conflicts, out_of_bounds=out, ground=ground, band=band_excursions(paths, scenario))


def ground_conflicts(paths: np.ndarray, scenario: Scenario) -> list[GroundConflict]:
    """UAV segments of paths ``(N, L, 3)`` that come within ``terrain.clearance`` of the DEM's surface anywhere
    (:meth:`thetaplan.terrain.TerrainGrid.segment_clearance`: every cell crossed); none on flat ground, where the
    nodes' z > 0 suffices (segments are straight)."""
    grid = scenario.terrain_grid
    if grid is None:
        return []
    floor = scenario.terrain.clearance
    heights = [(n, s, grid.segment_clearance(paths[n, s], paths[n, s + 1]))
               for n in range(paths.shape[0]) for s in range(paths.shape[1] - 1)]
    return sorted((GroundConflict(n, s, h) for n, s, h in heights if h <= floor), key=lambda g: g.height)


BAND_TOLERANCE = 1e-9  # metres: rounding of centroid + offset at the band's edge is not an excursion


def band_excursions(paths: np.ndarray, scenario: Scenario) -> list[BandExcursion]:
    """Where each UAV's path ``(N, L, 3)`` leaves the altitude band: nodes (straight segments on flat ground stay
    between their ends), and over terrain with a band above the ground the segments whose lowest height above the
    cells they cross may fall below its floor."""
    band = scenario.altitude
    z = paths[..., 2]
    h = z - scenario.ground_height(paths[..., :2]) if band.reference == "ground" else z
    excess = np.maximum(h - band.max, 0.0) + np.maximum(band.min - h, 0.0)
    out = [BandExcursion(int(n), f"node {i}", float(excess[n, i])) for n, i in np.argwhere(excess > BAND_TOLERANCE)]
    grid = scenario.terrain_grid
    if grid is not None and band.reference == "ground":
        for n in range(paths.shape[0]):
            for s in range(paths.shape[1] - 1):
                low = band.min - grid.segment_clearance(paths[n, s], paths[n, s + 1])
                if low > BAND_TOLERANCE and max(excess[n, s], excess[n, s + 1]) <= BAND_TOLERANCE:
                    out.append(BandExcursion(n, f"segment {s}->{s + 1}", float(low)))
    return out
