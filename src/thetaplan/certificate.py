"""The exact collision certificate of a plan: every UAV segment against every obstacle and over the terrain's every
cell, no sampling; and where each UAV leaves the altitude band (reported, not a collision).

The clearances are the validity checker's (:mod:`thetaplan.site.validity`: each obstacle kind's exact geometry;
prisms by shapely's segment-to-polygon distance, sharing no code with the cost kernels' :mod:`thetaplan.site.polygons`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from thetaplan.site.schema import Scenario
from thetaplan.site.terrain import UNKNOWN_HEIGHT
from thetaplan.site.validity import clearances, outside_site


@dataclass(frozen=True)
class Conflict:
    """One UAV segment that comes closer to an obstacle than ``uav_radius``."""

    uav: int
    segment: int  # from node `segment` to node `segment + 1`
    obstacle: int
    clearance: float  # horizontal distance to the obstacle's surface, m (negative: inside a cylinder; 0: enters)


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
    obstacle_names: dict[int, str] = field(default_factory=dict)  # of the conflicts' obstacles that have a name

    def describe(self, names: list[str]) -> str:
        """A plain sentence naming the obstacles and segments that make the plan unsafe."""
        parts = [f"{names[c.uav]} segment {c.segment}->{c.segment + 1} {_how_close(c.clearance)} obstacles[{c.obstacle}]"
                 + (f" ({self.obstacle_names[c.obstacle]})" if c.obstacle in self.obstacle_names else "")
                 for c in self.conflicts[:5]]
        parts += [f"{names[g.uav]} segment {g.segment}->{g.segment + 1} {near_terrain(g.height)}" for g in self.ground[:5]]
        parts += [f"{names[u]} node {i} lies outside the bounds or at/below ground" for u, i in self.out_of_bounds[:5]]
        more = len(self.conflicts) + len(self.ground) + len(self.out_of_bounds) - len(parts)
        return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


def near_terrain(height: float) -> str:
    """A segment's height bound over the DEM in words; the cells of unknown height (nodata, off the raster, given
    :data:`~thetaplan.terrain.UNKNOWN_HEIGHT`) by name rather than as a height of about −10⁷ m."""
    if height <= -0.5 * UNKNOWN_HEIGHT:
        return "crosses DEM cells of unknown height (nodata or beyond the raster)"
    return f"comes within {height:.2f} m of the terrain"


def _how_close(clearance: float) -> str:
    if clearance < 0:
        return f"cuts {-clearance:.2f} m into"
    if clearance == 0:
        return "enters"
    return f"passes only {clearance:.2f} m from the surface of"


def certify(paths: np.ndarray, scenario: Scenario) -> Certificate:
    """Certify UAV paths ``(N, L, 3)``: clearance ≥ uav_radius everywhere, nodes inside the bounds, above ground;
    over terrain every segment more than ``terrain.clearance`` above every DEM cell it crosses. Band excursions are
    listed, not counted as collisions."""
    r = scenario.formation.uav_radius
    c = clearances(paths, scenario)
    bad = np.argwhere(c < r)
    conflicts = [Conflict(int(n), int(s), int(k), float(c[n, s, k])) for n, s, k in bad]
    out = [(int(n), int(i)) for n, i in np.argwhere(outside_site(paths, scenario))]
    conflicts.sort(key=lambda x: x.clearance)
    heights = segment_heights(paths, scenario)
    ground = ground_conflicts(heights, scenario)
    named = {c.obstacle: scenario.obstacles[c.obstacle].name for c in conflicts if scenario.obstacles[c.obstacle].name}
    return Certificate(feasible=not conflicts and not out and not ground, clearance=float(c.min()),
                       conflicts=conflicts, out_of_bounds=out, ground=ground,
                       band=band_excursions(paths, heights, scenario), obstacle_names=named)


def segment_heights(paths: np.ndarray, scenario: Scenario) -> np.ndarray | None:
    """A lower bound of each UAV segment's height above the DEM's surface, exact to its cells
    (:meth:`thetaplan.site.terrain.TerrainGrid.segment_clearance`: every cell crossed): ``(N, L, 3)`` → ``(N, L − 1)``;
    None on flat ground, where the nodes' z > 0 suffices (segments are straight)."""
    grid = scenario.terrain_grid
    if grid is None:
        return None
    return np.array([[grid.segment_clearance(p[s], p[s + 1]) for s in range(len(p) - 1)] for p in paths])


def ground_conflicts(heights: np.ndarray | None, scenario: Scenario) -> list[GroundConflict]:
    """The segments whose height bound ``(N, L − 1)`` is within ``terrain.clearance`` of the ground, lowest first."""
    if heights is None:
        return []
    low = np.argwhere(heights <= scenario.terrain.clearance)
    return sorted((GroundConflict(int(n), int(s), float(heights[n, s])) for n, s in low), key=lambda g: g.height)


BAND_TOLERANCE = 1e-9  # metres: rounding of centroid + offset at the band's edge is not an excursion


def band_excursions(paths: np.ndarray, heights: np.ndarray | None, scenario: Scenario) -> list[BandExcursion]:
    """Where each UAV's path ``(N, L, 3)`` leaves the altitude band: nodes (straight segments on flat ground stay
    between their ends), and over terrain with a band above the ground the segments whose height bound ``heights``
    (:func:`segment_heights`) may fall below its floor."""
    band = scenario.altitude
    z = paths[..., 2]
    h = z - scenario.ground_height(paths[..., :2]) if band.reference == "ground" else z
    excess = np.maximum(h - band.max, 0.0) + np.maximum(band.min - h, 0.0)
    out = [BandExcursion(int(n), f"node {i}", float(excess[n, i])) for n, i in np.argwhere(excess > BAND_TOLERANCE)]
    if heights is not None and band.reference == "ground":
        below = band.min - heights  # (N, L − 1)
        ends_inside = np.maximum(excess[:, :-1], excess[:, 1:]) <= BAND_TOLERANCE
        out += [BandExcursion(int(n), f"segment {s}->{s + 1}", float(below[n, s]))
                for n, s in np.argwhere((below > BAND_TOLERANCE) & ends_inside)]
    return out
