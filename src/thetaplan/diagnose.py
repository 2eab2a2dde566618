"""Cheap checks before optimising: can this scenario be planned at all, and is anything doubtful?

A finding is ``certain`` when no plan can pass the certificate (or respect the band anywhere), so ``plan`` refuses;
``doubtful`` when planning can succeed but the cost cannot reach its ideal (J2 or J3 stays above zero), so ``plan``
warns and goes on. The checks and their soundness are listed in docs/errors.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Literal

import numpy as np
import shapely

from thetaplan.arrays import sorted_unique
from thetaplan.errors import InputError
from thetaplan.kernels.table import paper_safe_distance, safe_margin
from thetaplan.planner import PlannerSettings, parse_planner_options
from thetaplan.site.checks import centroid_box
from thetaplan.site.validity import obstacles_containing
from thetaplan.site.load import load_scenario
from thetaplan.site.schema import Scenario

Severity = Literal["certain", "doubtful"]
GRID_CELLS = 600  # cells along the longer horizontal side of the space in the wall check


@dataclass(frozen=True)
class Finding:
    """One thing the checks found: how sure, which field of the scenario it is about, and what."""

    severity: Severity
    field: str
    problem: str


def diagnose(scenario: Scenario, settings: PlannerSettings | None = None) -> list[Finding]:
    """All findings for ``scenario`` planned with ``settings`` (default: the scenario's own), certain ones first."""
    settings = settings or PlannerSettings.resolve(scenario)
    findings = [
        *_endpoint_findings(scenario, settings.violation),
        *_wall_findings(scenario),
        *_band_findings(scenario),
        *_weight_findings(settings),
    ]
    return sorted(findings, key=lambda f: f.severity != "certain")


def certain(findings: list[Finding]) -> list[Finding]:
    return [f for f in findings if f.severity == "certain"]


def _safe_radius_hits(scenario: Scenario, p: np.ndarray, violation: str) -> np.ndarray:
    """Obstacles whose safe radius (violation model, margin r_Q + r_F) contains the centroid position ``p``; the
    union model's zone is the paper's and the exact one together."""
    margin = safe_margin(scenario)
    if violation != "paper":  # r + r_Q + r_F horizontally, from base − margin to top + margin
        exact = obstacles_containing(scenario, p, margin)
        if violation == "exact":
            return exact
        return sorted_unique(np.concatenate([exact, _safe_radius_hits(scenario, p, "paper")]))
    r_safe = paper_safe_distance(scenario, p[2])
    hits = scenario.cylinder_ids[np.linalg.norm(p - scenario.centers, axis=1) < r_safe]  # d_l,k (eq. (15))
    return np.sort(np.concatenate([hits, scenario.prism_ids[_paper_prism_hits(scenario, p, margin)]]))


def _paper_prism_hits(scenario: Scenario, p: np.ndarray, margin: float) -> np.ndarray:
    """Mask ``(K_p,)``: ``p`` inside the paper model's zone of each prism (docs/model.md: d < m + |z_c|)."""
    if not scenario.prisms:
        return np.zeros(0, dtype=bool)
    base = np.array([o.base for o in scenario.prisms])
    top = np.array([o.top for o in scenario.prisms])
    delta = shapely.distance(shapely.Point(p[:2]), scenario.prism_polygons)
    return np.hypot(delta, p[2] - base) < margin + np.abs(np.minimum(p[2], top) - base)


def _endpoint_findings(scenario: Scenario, violation: str) -> list[Finding]:
    """A UAV that starts or ends in collision or outside the bounds (certain); the centroid at an endpoint inside
    an obstacle's safe radius (doubtful: J2 > 0 is unavoidable there)."""
    out: list[Finding] = []
    r_q = scenario.formation.uav_radius
    lower, upper = scenario.bounds.lower, scenario.bounds.upper
    for key in ("start", "target"):
        p = getattr(scenario, f"{key}_point")
        for n, uav in enumerate(_endpoint_uavs(scenario, p, key)):
            if uav is None:
                continue
            if np.any(uav < lower) or np.any(uav > upper) or uav[2] <= scenario.ground_height(uav[:2]):
                out.append(Finding("certain", f"formation.offsets[{n}]", f"UAV {n + 1} would be at {_xyz(uav)} at "
                                   f"the {key}, outside the bounds or at/below ground"))
            for k in obstacles_containing(scenario, uav, r_q):
                out.append(Finding("certain", key, f"UAV {n + 1} would be at {_xyz(uav)} at the {key}, within "
                                   f"uav_radius {r_q:g} m of obstacles[{k}]: no plan can pass the certificate"))
        for k in _safe_radius_hits(scenario, p, violation):
            out.append(Finding("doubtful", key, f"{_xyz(p)} lies inside the safe radius of obstacles[{k}] under the "
                               f"{violation} violation model: J2 > 0 near the {key} cannot be avoided"))
    return out


def _endpoint_uavs(scenario: Scenario, p: np.ndarray, key: str) -> list[np.ndarray | None]:
    """UAV positions at an endpoint where they are known: always at the start; at the target only for a fixed
    orientation (a heading formation turns with the unknown last leg)."""
    known = key == "start" or scenario.formation.orientation == "fixed"
    return [p + off if known else None for off in scenario.offsets]


def _xyz(p: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:g}" for v in np.round(p, 3)) + "]"


def _band_findings(scenario: Scenario) -> list[Finding]:
    """The band against the formation's vertical offsets and the bounds (the bounds for a band above the datum)."""
    band_lo, band_hi = scenario.altitude.min, scenario.altitude.max
    box_lo, box_hi = centroid_box(scenario)
    dz = scenario.offsets[:, 2]
    above_datum = scenario.altitude.reference == "datum"  # a band above the ground moves with it: not checked here
    if above_datum and (band_hi < box_lo[2] or band_lo > box_hi[2]):
        return [Finding("certain", "altitude", f"no centroid altitude in the band [{band_lo:g}, {band_hi:g}] keeps "
                        f"every UAV inside bounds.z (the centroid can fly from {box_lo[2]:g} to {box_hi[2]:g} m)")]
    if np.ptp(dz) > band_hi - band_lo:
        return [Finding("doubtful", "formation.offsets", f"the formation is {np.ptp(dz):g} m tall, more than the "
                        f"band's {band_hi - band_lo:g} m: some UAVs always fly outside the band")]
    return []


def _weight_findings(settings: PlannerSettings) -> list[Finding]:
    if settings.weights.violation == 0:
        return [Finding("doubtful", "planner.weights.violation", "is 0: collisions are not penalised, the plan will "
                        "likely fail the certificate")]
    return []


LISTED = 20  # obstacle indices a finding names before it counts the rest


def listed(indices: list[int]) -> str:
    """Obstacle indices for a one-line message: all of them up to :data:`LISTED`, then how many more."""
    shown = ", ".join(map(str, indices[:LISTED]))
    return f"[{shown}]" if len(indices) <= LISTED else f"[{shown}, … and {len(indices) - LISTED} more]"


def _wall_findings(scenario: Scenario) -> list[Finding]:
    """Obstacles that join into a wall across the space between start and target (horizontal connectivity of the
    union of discs and prism footprints): at every altitude the centroid can fly (certain), or across the band
    (doubtful)."""
    box_lo, box_hi = centroid_box(scenario)
    full = _full_height_radii(scenario, box_lo[2], box_hi[2])
    wall = _barrier(scenario, full, box_lo, box_hi, True, _full_height_prisms(scenario, box_lo[2], box_hi[2]))
    if wall:
        return [Finding("certain", "obstacles", f"obstacles {listed(wall)} form a wall from one side of the space to the "
                        "other, too tall to fly over at any altitude the bounds allow: start and target are cut off")]
    band = _band_radii(scenario)
    wall = _barrier(scenario, band, box_lo, box_hi, False, _band_prisms(scenario))
    if wall:
        return [Finding("doubtful", "obstacles", f"obstacles {listed(wall)} block the altitude band "
                        f"[{scenario.altitude.min:g}, {scenario.altitude.max:g}] from one side of the space to the "
                        "other: the plan must leave the band or pass inside their safe radius")]
    return []


def _full_height_radii(scenario: Scenario, z_lo: float, z_hi: float) -> np.ndarray:
    """Per obstacle, the radius of a disc about its axis that the centroid can never enter at any altitude in
    [z_lo, z_hi] (0: none). UAV n collides if the centroid is within r_k + r_Q − |h_n| (h_n: its horizontal
    offset) while the UAV's altitude z + dz_n stays in [base − r_Q, top + r_Q]."""
    r_q = scenario.formation.uav_radius
    h = np.linalg.norm(scenario.offsets[:, :2], axis=1)  # (N,)
    dz = scenario.offsets[:, 2]
    base, top = scenario.centers[:, 2], scenario.tops
    covers = (base[:, None] - r_q <= z_lo + dz[None, :]) & (top[:, None] + r_q >= z_hi + dz[None, :])  # (K, N)
    radius = np.where(covers, scenario.radii[:, None] + r_q - h[None, :], 0.0)
    return np.maximum(radius.max(axis=1), 0.0)


def _full_height_prisms(scenario: Scenario, z_lo: float, z_hi: float) -> dict[int, shapely.Geometry]:
    """Per prism that some UAV cannot fly over or under in [z_lo, z_hi], by obstacle index: the region the centroid
    can never enter, its footprint grown by r_Q − |h_n| (shrunk where |h_n| > r_Q; for every direction of the
    offset h_n, so that a turning formation is covered too), the largest over such UAVs."""
    r_q = scenario.formation.uav_radius
    h = np.linalg.norm(scenario.offsets[:, :2], axis=1)
    dz = scenario.offsets[:, 2]
    out = {}
    for k, prism, polygon in zip(scenario.prism_ids, scenario.prisms, scenario.prism_polygons):
        covers = (prism.base - r_q <= z_lo + dz) & (prism.top + r_q >= z_hi + dz)
        if covers.any():
            out[int(k)] = polygon.buffer(float(np.max(r_q - h[covers])))
    return out


def _band_prisms(scenario: Scenario) -> dict[int, shapely.Geometry]:
    """Per prism that spans the whole band (with the margin r_Q + r_F), its exact safe zone."""
    margin = safe_margin(scenario)
    a = scenario.altitude
    return {int(k): polygon.buffer(margin) for k, prism, polygon in
            zip(scenario.prism_ids, scenario.prisms, scenario.prism_polygons)
            if prism.base - margin <= a.min and prism.top + margin >= a.max}


def _band_radii(scenario: Scenario) -> np.ndarray:
    """Per obstacle, its safe radius r_k + r_Q + r_F if it spans the whole band (with that margin), else 0."""
    margin = safe_margin(scenario)
    base, top = scenario.centers[:, 2], scenario.tops
    spans = (base - margin <= scenario.altitude.min) & (top + margin >= scenario.altitude.max)
    return np.where(spans, scenario.radii + margin, 0.0)


def _barrier(
    scenario: Scenario, radii: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray, conservative: bool,
    shapes: dict[int, shapely.Geometry],
) -> list[int]:
    """Obstacles whose discs (``radii`` (K_c,) of the cylinders, 0: absent) and prism ``shapes`` (by obstacle index)
    cut the start off from the target within the centroid's horizontal box, or ``[]``. ``conservative`` marks a grid
    cell blocked only if one disc or shape covers all of it (so a wall found is certainly there); otherwise if its
    centre lies in one."""
    if not np.any(radii > 0) and not shapes:
        return []
    cell = float(np.max(box_hi[:2] - box_lo[:2])) / GRID_CELLS
    shape = np.maximum(np.ceil((box_hi[:2] - box_lo[:2]) / cell).astype(int), 1)
    xs = box_lo[0] + (np.arange(shape[0]) + 0.5) * cell
    ys = box_lo[1] + (np.arange(shape[1]) + 0.5) * cell
    slack = cell / np.sqrt(2) if conservative else 0.0  # half the cell's diagonal
    discs = {}
    for k in np.flatnonzero(radii > 0):
        c, r = scenario.centers[k, :2], radii[k] - slack
        if r <= 0:
            continue
        ix = slice(*np.searchsorted(xs, [c[0] - r, c[0] + r]))
        iy = slice(*np.searchsorted(ys, [c[1] - r, c[1] + r]))
        inside = np.hypot(xs[ix, None] - c[0], ys[None, iy] - c[1]) <= r
        if inside.any():
            discs[int(scenario.cylinder_ids[k])] = (ix, iy, inside)
    for k, region in shapes.items():
        region = region.buffer(-slack) if slack else region
        if region.is_empty:
            continue
        x0, y0, x1, y1 = region.bounds
        ix, iy = slice(*np.searchsorted(xs, [x0, x1])), slice(*np.searchsorted(ys, [y0, y1]))
        inside = shapely.contains_xy(region, *np.meshgrid(xs[ix], ys[iy], indexing="ij"))
        if inside.any():
            discs[k] = (ix, iy, inside)
    blocked = np.zeros(shape, dtype=bool)
    for ix, iy, inside in discs.values():
        blocked[ix, iy] |= inside
    a, b = (_cell(getattr(scenario, f"{key}_point"), box_lo, cell, shape) for key in ("start", "target"))
    if blocked[a] or blocked[b]:
        return []  # an endpoint inside a disc is the endpoint check's finding
    runs = FreeRuns(~blocked)
    seen = runs.reached(a, goal=b)
    if seen[runs.run_of(b)]:
        return []  # the target is reached: no wall (the search stopped there)
    edge = _dilated(runs.mask(seen)) & blocked  # (not reached: the search went through every run it could)
    return sorted(k for k, (ix, iy, inside) in discs.items() if np.any(edge[ix, iy] & inside))


def connected_region(free: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
    """The cells of ``free`` ``(X, Y)`` connected to ``seed`` through free cells that touch by a side or a corner
    (8-connectivity), as a mask ``(X, Y)``; all False if ``seed`` is not free (:class:`FreeRuns`)."""
    runs = FreeRuns(free)
    return runs.mask(runs.reached(seed))


class FreeRuns:
    """The runs of free cells of each column of a grid ``(X, Y)``, searched for connection (8-connectivity): a
    search over some thousands of runs on the wall check's grid, where a cell-by-cell search would visit 10⁵ cells
    (and scipy.ndimage, which did this, costs 0.1-0.2 s to import). A run touches the runs of the next column that
    start at or before its end and end at or after its start, a contiguous range of them."""

    def __init__(self, free: np.ndarray):
        self.shape, width = free.shape, free.shape[1] + 2
        padded = np.zeros((free.shape[0], width), dtype=np.int8)
        padded[:, 1:-1] = free
        steps = np.diff(padded, axis=1)
        self.column, self.low = np.nonzero(steps == 1)  # run r covers cells [low, high) of its column, in order
        self.high = np.nonzero(steps == -1)[1]
        self._width = width
        self._starts, self._ends = self.column * width + self.low, self.column * width + self.high  # increasing

    def run_of(self, cell: tuple[int, int]) -> int:
        """The run holding ``cell``, or −1 if the cell is not free."""
        x, y = cell
        r = int(np.searchsorted(self._starts, x * self._width + y, side="right")) - 1
        return r if r >= 0 and self.column[r] == x and self.high[r] > y else -1

    def reached(self, seed: tuple[int, int], goal: tuple[int, int] | None = None) -> np.ndarray:
        """Which runs ``(R,)`` connect to ``seed``'s (none if it is not free); with ``goal``, the search stops as
        soon as the goal's run is among them (some others then remain unmarked)."""
        seen = np.zeros(len(self.column), dtype=bool)
        first, target = self.run_of(seed), -1 if goal is None else self.run_of(goal)
        if first < 0:
            return seen
        touching = self._neighbours
        seen[first] = True
        todo = [first]
        while todo and not (target >= 0 and seen[target]):
            r = todo.pop()
            for lo, hi in touching:
                for j in range(lo[r], hi[r] + 1):
                    if not seen[j]:
                        seen[j] = True
                        todo.append(j)
        return seen

    @cached_property
    def _neighbours(self) -> list[tuple[list[int], list[int]]]:
        """Per run, the first and last run it touches in the column before and in the column after."""
        column, w = self.column, self._width
        return [(np.searchsorted(self._ends, (column + side) * w + self.low).tolist(),
                 (np.searchsorted(self._starts, (column + side) * w + self.high, side="right") - 1).tolist())
                for side in (-1, 1)]

    def mask(self, seen: np.ndarray) -> np.ndarray:
        """The cells of the runs ``seen`` ``(R,)`` as a mask of the grid."""
        marks = np.zeros((self.shape[0], self._width), dtype=np.int32)  # +1 where a run starts, −1 where it ends
        np.add.at(marks, (self.column[seen], self.low[seen]), 1)
        np.add.at(marks, (self.column[seen], self.high[seen]), -1)
        return np.cumsum(marks, axis=1)[:, :-2] > 0


def _dilated(mask: np.ndarray) -> np.ndarray:
    """``mask`` grown by one cell in each of the 8 directions (a 3 × 3 dilation, nothing beyond the edges)."""
    rows = mask.copy()
    rows[1:] |= mask[:-1]
    rows[:-1] |= mask[1:]
    out = rows.copy()
    out[:, 1:] |= rows[:, :-1]
    out[:, :-1] |= rows[:, 1:]
    return out


def _cell(p: np.ndarray, box_lo: np.ndarray, cell: float, shape: np.ndarray) -> tuple[int, int]:
    i = np.clip(((p[:2] - box_lo[:2]) / cell).astype(int), 0, shape - 1)
    return int(i[0]), int(i[1])


def prepare(path: Path | None, **options: object) -> tuple[Scenario, PlannerSettings, list[Finding]]:
    """Load the scenario at ``path`` (None: the embedded bridge), check the planner ``options`` (errors name the
    argument) and diagnose it. Every :class:`InputError` names the file or the argument."""
    parse_planner_options(dict(options))
    scenario = load_scenario(path)
    try:
        settings = PlannerSettings.resolve(scenario, **options)
    except InputError as exc:  # e.g. planner.params of another algorithm than --algorithm
        if exc.field == "particles":  # --particles too small for the algorithm
            raise InputError.for_argument("particles", exc.problem) from None
        raise exc.with_source(path) from None
    return scenario, settings, diagnose(scenario, settings)


def refusal(findings: list[Finding], source: str) -> InputError | None:
    """The error to stop planning with if a finding is certain (the first; the count of the others), else None."""
    sure = certain(findings)
    if not sure:
        return None
    more = f" (and {len(sure) - 1} more: run thetaplan validate)" if len(sure) > 1 else ""
    return InputError(source, sure[0].field, f"planning cannot succeed: {sure[0].problem}{more}")
