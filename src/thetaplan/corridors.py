"""Corridors through a site: a proven lower bound on the centroid path length, and candidate routes.

An obstacle's *footprint* is the horizontal region in which the planner's violation model counts the centroid as
colliding (J2 > 0). Over an altitude range Z, the footprint that every altitude in Z shares is the one of smallest
radius; any centroid path that stays in Z and has J2 = 0 keeps its horizontal projection out of those footprints, so
its length is at least the shortest 2-D route around them combined with the climb, √(L² + Δz²) (docs/bound.md has
the proof). The shortest route is found on the visibility graph of the footprints (:func:`visibility_graph`):
footprints are any shapely polygons (a cylinder's is an inscribed polygon of its disc, which keeps the bound a lower
bound), so prisms plug in. The same graph gives topologically distinct routes (:func:`distinct_routes`), which
become paths clear of the zones at a cruise altitude (:func:`seed_paths`), refined in their corridor
(:func:`refined`), that seed part of a swarm (:func:`find_corridors` gives both to the planner). Where the zones
close every route, the seeds are the least-penalty corridors (:func:`least_penalty_seeds`).

Over terrain, and for the SPSO cost, :func:`find_terrain_corridors` does the same with the terrain in the search:
routes around the zones at three radii and on a grid over the DEM, each corridor's path refined by a search in 3-D
along it that adds up the cost's own leg and node terms, and the bound with the terrain left out (for the SPSO cost
a bound on the whole cost, J ≥ 5·B; docs/bound.md, "Over terrain and for the SPSO cost").
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import shapely

from thetaplan.arrays import sorted_unique
from thetaplan.cost import CX, CY, CZ, R2, SAFE, TOP, Z_HIGH, Z_LOW, PathCost
from thetaplan.cost_spso import SpsoCost
from thetaplan.site.polygons import PBASE, PTOP

CIRCLE_SIDES = 16  # vertices of a cylinder's footprint polygon, inscribed in its disc
SHRINK = 1e-6  # metres: edges are tested against footprints shrunk this much, so touching is never blocking
TURN_TOL = 1e-12  # relative cross product below which a footprint vertex counts as straight (no bend there)
VIOLATION_ALLOWANCE = 1e-4  # the bound covers paths whose every segment has V ≤ this (J2 ≤ this / (m·K))
ALTITUDE_ALLOWANCE = 0.5  # metres: the bound's altitudes Z reach this far beyond the safe band (and start, target)
MAX_GRAPH_NODES = 2000  # footprint vertices above which no graph is built (its tangent test is (n, n) in memory)
ROUTE_PENALTY = 1.6  # distinct_routes: weight factor on the edges of every route found
ROUTE_ATTEMPTS = 3  # distinct_routes: shortest-path searches per route asked for, at most


def zone_radius(cost: PathCost, z: np.ndarray, table: np.ndarray | None = None, model: str | None = None) -> np.ndarray:
    """Horizontal radius of each obstacle's zone (V > 0) at centroid altitudes ``z`` ``(..., K)`` → ``(..., K)``.

    Paper model (eqs. 11-14): V > 0 iff d < r_s, d² = h² + (z − z_k)², r_s = r_Q + r_F + √(r² + z_c²), z_c =
    min(z, top) − z_k, so the zone is h < √(r_s² − (z − z_k)²). Exact model: h < r + r_Q + r_F inside the
    obstacle's z range widened by r_Q + r_F, nothing outside it. Union (the default): the larger of the two.
    ``model``: one of the cost's :attr:`~thetaplan.cost.PathCost.models`, default all of them. ``table``: obstacle
    rows in the cost's columns, default the cylinders' (:func:`prism_rows` gives prisms as cylinders of radius 0
    about their footprint).
    """
    t = cost.table if table is None else table
    if model is None:
        return np.max([zone_radius(cost, z, t, m) for m in cost.models], axis=0)
    if model == "exact":
        return np.where((z >= t[:, Z_LOW]) & (z <= t[:, Z_HIGH]), t[:, SAFE], 0.0)
    zc = np.minimum(z, t[:, TOP]) - t[:, CZ]
    r_safe = cost.margin + np.sqrt(t[:, R2] + zc * zc)
    return np.sqrt(np.maximum(r_safe**2 - (z - t[:, CZ]) ** 2, 0.0))


def footprint_radii(cost: PathCost, z_low: float, z_high: float, reduce: Callable = np.min,
                    table: np.ndarray | None = None, model: str | None = None) -> np.ndarray:
    """The smallest (``reduce=np.min``) or largest (``np.max``) zone radius of ``model`` (None: the cost's one
    model; a union cost has two, so name one) over altitudes [z_low, z_high], ``(K,)``.

    Both models' radius is monotone in z between the obstacle's base and top and beyond them, so the extremes over an
    interval lie at its ends or at the base or top clipped into it: four altitudes per obstacle are exact.
    """
    t = cost.table if table is None else table
    if model is None:
        (model,) = cost.models
    return reduce(zone_radius(cost, _critical_altitudes(t, z_low, z_high), t, model), axis=0)


def _critical_altitudes(table: np.ndarray, z_low: float, z_high: float) -> np.ndarray:
    """``(4, K)``: both ends of [z_low, z_high] and each obstacle's base and top clipped into it."""
    k = len(table)
    return np.stack([np.full(k, z_low), np.full(k, z_high),
                     np.clip(table[:, CZ], z_low, z_high), np.clip(table[:, TOP], z_low, z_high)])


def bound_radii(cost: PathCost, z_low: float, z_high: float, table: np.ndarray | None = None) -> np.ndarray:
    """Footprint radii ``(K,)`` that no path within altitudes [z_low, z_high] with every V ≤ S =
    ``VIOLATION_ALLOWANCE`` enters (docs/bound.md): paper model √(H² − 2S·r_s²) with H the smallest zone radius and
    r_s the largest safe distance over the altitudes, exact model (1 − S)·H; union, whose V is the sum of the two
    (so each is ≤ S), the larger of the two radii."""
    return np.max([_bound_radii(cost, z_low, z_high, m, table) for m in cost.models], axis=0)


def _bound_radii(cost: PathCost, z_low: float, z_high: float, model: str, table: np.ndarray | None) -> np.ndarray:
    smallest = footprint_radii(cost, z_low, z_high, np.min, table, model)
    if model == "exact":
        return (1.0 - VIOLATION_ALLOWANCE) * smallest
    t = cost.table if table is None else table
    zc = np.minimum(_critical_altitudes(t, z_low, z_high), t[:, TOP]) - t[:, CZ]  # r_s is monotone in |z_c| too
    r_safe = np.max(cost.margin + np.sqrt(t[:, R2] + zc * zc), axis=0)
    return np.sqrt(np.maximum(smallest**2 - 2.0 * VIOLATION_ALLOWANCE * r_safe**2, 0.0))


def prism_rows(cost: PathCost) -> np.ndarray:
    """The prisms as rows ``(K_p, 10)`` of the cost's obstacle table: radius 0, base and top their own, so that
    :func:`zone_radius` gives the distance to the footprint polygon within which V > 0 (docs/model.md: a prism's V
    is a cylinder's of radius 0 about the footprint, in both models)."""
    prisms = cost.prisms.table
    rows = np.zeros((len(prisms), 10))
    rows[:, CZ], rows[:, TOP] = prisms[:, PBASE], prisms[:, PTOP]
    rows[:, Z_LOW], rows[:, Z_HIGH], rows[:, SAFE] = prisms[:, PBASE] - cost.margin, prisms[:, PTOP] + cost.margin, cost.margin
    return rows


def prism_bound_radii(problem, z_range: tuple[float, float]) -> np.ndarray:
    """Each prism's bound radius ``(K_p,)`` over altitudes ``z_range`` (:func:`bound_radii` of :func:`prism_rows`),
    shrunk by 1e-9 relative; 0 for a prism overflown somewhere in the range."""
    cost = problem.cost
    if not len(cost.prisms):
        return np.zeros(0)
    return bound_radii(cost, *z_range, prism_rows(cost)) * (1.0 - 1e-9)


def prism_footprints(problem, z_range: tuple[float, float]) -> list[shapely.Polygon]:
    """Each prism's footprint polygon grown by its bound radius (:func:`prism_bound_radii`); shapely's buffer puts its
    arcs' vertices on the arcs, so it lies inside the true grown polygon. Overflown prisms (radius 0) are left out."""
    radii = prism_bound_radii(problem, z_range)
    return [shapely.buffer(p, r, quad_segs=2) for p, r in zip(problem.scenario.prism_polygons, radii) if r > 0]


def circle_footprints(centres: np.ndarray, radii: np.ndarray) -> list[shapely.Polygon]:
    """Polygons of ``CIRCLE_SIDES`` vertices on each circle (inscribed: inside the disc); zero radii are left out."""
    angle = 2 * np.pi * np.arange(CIRCLE_SIDES) / CIRCLE_SIDES
    ring = np.stack([np.cos(angle), np.sin(angle)], axis=1)  # (S, 2)
    keep = radii > 0
    coords = centres[keep, None, :2] + radii[keep, None, None] * ring[None]  # (K', S, 2)
    return list(shapely.polygons(coords))


@dataclass(frozen=True, eq=False)
class VisibilityGraph:
    """The reduced visibility graph of footprints: node 0 the start, node 1 the target, then bending vertices."""

    points: np.ndarray  # (n, 2)
    edges: np.ndarray  # (E, 2) node indices, i < j
    lengths: np.ndarray  # (E,) metres
    anchors: np.ndarray  # (K, 2) a point inside each footprint, for the routes' homotopy

    def __post_init__(self):
        neighbours: list[list[tuple[int, int]]] = [[] for _ in range(len(self.points))]  # (node, edge) per node
        for e, (i, j) in enumerate(self.edges.tolist()):
            neighbours[i].append((j, e))
            neighbours[j].append((i, e))
        object.__setattr__(self, "_neighbours", neighbours)

    def shortest(self, weights: np.ndarray | None = None) -> tuple[float, list[int]]:
        """Length (by ``weights`` ``(E,)``, default the edge lengths) and nodes of the shortest start → target route;
        ``(inf, [])`` if the footprints cut the target off. Dijkstra's search with a binary heap (a few hundred
        nodes: scipy's csgraph, which did this, costs ~0.1 s to import in a fresh process)."""
        w = (self.lengths if weights is None else weights).tolist()
        dist, pred, done = {0: 0.0}, {}, set()
        heap = [(0.0, 0)]
        while heap:
            d, u = heapq.heappop(heap)
            if u in done:
                continue
            if u == 1:
                route = [1]
                while route[-1] != 0:
                    route.append(pred[route[-1]])
                return d, route[::-1]
            done.add(u)
            for v, e in self._neighbours[u]:
                if v not in done and d + w[e] < dist.get(v, math.inf):
                    dist[v], pred[v] = d + w[e], u
                    heapq.heappush(heap, (d + w[e], v))
        return np.inf, []


def _rings(region) -> list[np.ndarray]:
    """Every boundary ring of a (multi)polygon, oriented with the region on its left, without the closing vertex."""
    rings = []
    for part in shapely.get_parts(region):
        part = shapely.geometry.polygon.orient(part, 1.0)
        for ring in [part.exterior, *part.interiors]:
            rings.append(np.asarray(ring.coords)[:-1, :2])
    return rings


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _tangent(points: np.ndarray, prev: np.ndarray, nxt: np.ndarray) -> np.ndarray:
    """``(n, n)``: whether the line from node i towards node j leaves i's footprint locally on one side (the
    shortest path's edges do, at both ends); start and target (NaN neighbours) always pass. Differences first: an
    edge along the footprint's boundary must give exactly 0, not a rounding error of either sign."""
    dx = points[None, :, 0] - points[:, None, 0]
    dy = points[None, :, 1] - points[:, None, 1]
    a, b = prev - points, nxt - points  # (n, 2)
    c1 = dx * a[:, None, 1] - dy * a[:, None, 0]
    c2 = dx * b[:, None, 1] - dy * b[:, None, 0]
    return ~(c1 * c2 < 0)  # NaN compares False: passes


def visibility_graph(
    start: np.ndarray, target: np.ndarray, footprints: Sequence[shapely.Polygon], box: tuple[np.ndarray, np.ndarray],
) -> VisibilityGraph:
    """The reduced visibility graph from ``start`` to ``target`` (x, y used) around ``footprints`` inside ``box``.

    Footprints that contain the start or the target are left out (so the bound stays a lower bound: see
    docs/bound.md); the box (lower, upper corners, x and y used), widened to hold start and target, bounds the routes.
    Nodes are the footprints' convex vertices; an edge joins two nodes if the segment between them is tangent to the
    footprint at each end and misses every footprint's interior (shortest paths among polygons use only such edges).
    """
    s, t = np.asarray(start, float)[:2], np.asarray(target, float)[:2]
    anchors = shapely.get_coordinates(shapely.point_on_surface(footprints)).reshape(-1, 2)
    ends = shapely.contains_xy(np.array(footprints, dtype=object)[:, None], *np.array([s, t]).T) if footprints else []
    kept = [p for p, inside in zip(footprints, ends) if not np.any(inside)]
    low = np.minimum(np.minimum(box[0][:2], s), t)
    high = np.maximum(np.maximum(box[1][:2], s), t)
    pad = 1.0 + float(np.max(high - low))
    frame = shapely.box(*(low - pad), *(high + pad)).difference(shapely.box(*low, *high))
    region = shapely.unary_union([frame, *kept])
    rings = _rings(region)
    points, prev, nxt = [np.array([s, t])], [np.full((2, 2), np.nan)], [np.full((2, 2), np.nan)]
    for ring in rings:
        before, after = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
        turn = _cross(ring - before, after - ring)
        scale = np.linalg.norm(ring - before, axis=1) * np.linalg.norm(after - ring, axis=1)
        convex = turn > TURN_TOL * scale
        points.append(ring[convex]), prev.append(before[convex]), nxt.append(after[convex])
    points, prev, nxt = np.concatenate(points), np.concatenate(prev), np.concatenate(nxt)
    tangent = _tangent(points, prev, nxt)
    i, j = np.nonzero(np.triu(tangent & tangent.T, 1))
    blocker = region.buffer(-SHRINK)
    shapely.prepare(blocker)
    lines = shapely.linestrings(np.stack([points[i], points[j]], axis=1))
    free = ~shapely.intersects(blocker, lines)
    i, j = i[free], j[free]
    return VisibilityGraph(points, np.stack([i, j], axis=1), np.linalg.norm(points[j] - points[i], axis=1), anchors)


def winding(route: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Angle swept by a 2-D polyline ``(m, 2)`` around each anchor ``(K, 2)`` → ``(K,)`` radians."""
    angle = np.arctan2(route[:, None, 1] - anchors[:, 1], route[:, None, 0] - anchors[:, 0])  # (m, K)
    step = np.diff(angle, axis=0)
    return (np.mod(step + np.pi, 2 * np.pi) - np.pi).sum(axis=0)


def homotopy_key(route: np.ndarray, anchors: np.ndarray) -> tuple[int, ...]:
    """Turns of the route around each anchor relative to the straight start–target line: equal keys ⇔ the two routes
    pass every footprint on the same side (the homology class, which separates the corridors)."""
    line = route[[0, -1]]
    return tuple(np.rint((winding(route, anchors) - winding(line, anchors)) / (2 * np.pi)).astype(int).tolist())


def distinct_routes(graph: VisibilityGraph, count: int) -> list[list[int]]:
    """Node lists of up to ``count`` routes of distinct homotopy, shortest first: repeated shortest paths, each search
    with the edges of the routes found so far made ``ROUTE_PENALTY`` times longer (a penalty method for k
    alternative routes); a route is kept if it passes the footprints differently from all kept ones. The search
    stops early after ``count`` searches in a row found nothing new (a site with fewer corridors)."""
    weights = graph.lengths.copy()
    repeats = 0
    found: dict[tuple[int, ...], tuple[float, list[int]]] = {}
    n = len(graph.points)
    codes = graph.edges[:, 0] * n + graph.edges[:, 1]  # sorted: the edges come row by row
    for _ in range(ROUTE_ATTEMPTS * count):
        _, nodes = graph.shortest(weights)
        if not nodes:
            break
        key = homotopy_key(graph.points[nodes], graph.anchors)
        a, b = np.array(nodes[:-1]), np.array(nodes[1:])
        used = np.searchsorted(codes, np.minimum(a, b) * n + np.maximum(a, b))
        repeats = 0 if key not in found else repeats + 1
        if key not in found:
            found[key] = (float(graph.lengths[used].sum()), nodes)
        if len(found) == count or repeats == count:
            break
        weights[used] *= ROUTE_PENALTY
    return [nodes for _, nodes in sorted(found.values(), key=lambda x: x[0])]


def _line_meet(p0, d0, p1, d1) -> np.ndarray:
    """Where the line p0 + s·d0 meets the line p1 + t·d1 (they are not parallel)."""
    s = _cross(p1 - p0, d1) / _cross(d0, d1)
    return p0 + s * d0


def apex_polyline(route: np.ndarray, owner: np.ndarray, max_turn: float = np.pi / 2) -> np.ndarray:
    """A route ``(m, 2)`` that wraps footprints as runs of vertices (``owner``: the footprint of each node, -1 for
    start and target) with each run replaced by the meeting points of its supporting lines, at most ``max_turn``
    between two kept lines: fewer vertices, and still outside every convex footprint it wraps."""
    out = [route[0]]
    i = 1
    while i < len(route) - 1:
        j = i
        while j + 1 < len(route) - 1 and owner[j + 1] == owner[i]:
            j += 1
        lines = [(route[k], route[k + 1] - route[k]) for k in range(i - 1, j + 1)]  # in, the run's edges, out
        kept = [lines[0]]
        for k in range(1, len(lines)):
            if k == len(lines) - 1 or _turn(kept[-1][1], lines[k + 1][1]) > max_turn:
                if abs(_cross(kept[-1][1], lines[k][1])) > TURN_TOL * np.dot(kept[-1][1], kept[-1][1]):
                    kept.append(lines[k])
        out += [_line_meet(*a, *b) for a, b in zip(kept[:-1], kept[1:])] or [route[i]]
        i = j + 1
    out.append(route[-1])
    return np.array(out)


def merge_corners(route: np.ndarray, owner: np.ndarray, waypoints: int, max_turn: float = 2.5) -> np.ndarray | None:
    """A route ``(m, 2)`` wrapping convex footprints (``owner`` as for :func:`apex_polyline`) cut to at most
    ``waypoints`` inner vertices, greedily: each step replaces two neighbouring vertices on one footprint by the
    meeting point of the lines before and after them (still outside the footprint), the pair that lengthens the route
    least, turning at most ``max_turn`` radians; None if no pair is left to merge."""
    pts, own = route.copy(), owner.copy()
    while len(pts) - 2 > waypoints:
        i = np.arange(1, len(pts) - 2)
        d0, d1 = pts[i] - pts[i - 1], pts[i + 2] - pts[i + 1]
        cross, dot = _cross(d0, d1), np.einsum("ij,ij->i", d0, d1)
        ok = (own[i] == own[i + 1]) & (own[i] >= 0) & (np.abs(np.arctan2(cross, dot)) < max_turn) & (cross != 0)
        if not ok.any():
            return None
        with np.errstate(divide="ignore", invalid="ignore"):
            meet = pts[i - 1] + (_cross(pts[i + 1] - pts[i - 1], d1) / cross)[:, None] * d0
        norm = lambda a: np.linalg.norm(a, axis=1)  # noqa: E731
        added = (norm(meet - pts[i - 1]) + norm(pts[i + 2] - meet)
                 - norm(d0) - norm(pts[i + 1] - pts[i]) - norm(d1))
        best = int(i[np.argmin(np.where(ok, added, np.inf))])
        pts = np.concatenate([pts[:best], meet[best - 1][None], pts[best + 2:]])
        own = np.concatenate([own[:best], own[best:best + 1], own[best + 2:]])
    return pts


def _turn(d0: np.ndarray, d1: np.ndarray) -> float:
    return float(abs(np.arctan2(_cross(d0, d1), np.dot(d0, d1))))


def to_waypoints(route: np.ndarray, waypoints: int) -> np.ndarray:
    """A 2-D polyline ``(m, 2)`` as ``waypoints + 2`` points ``(waypoints + 2, 2)``: its vertices kept and the longest
    legs split evenly if it has at most ``waypoints`` inner vertices, else equal arc-length steps."""
    legs = np.linalg.norm(np.diff(route, axis=0), axis=1)
    if len(route) - 2 <= waypoints:
        pieces = np.ones(len(legs), dtype=int)
        for _ in range(waypoints + 1 - len(legs)):
            pieces[np.argmax(legs / pieces)] += 1
        leg = np.repeat(np.arange(len(legs)), pieces)
        frac = (np.arange(len(leg)) - np.repeat(np.cumsum(pieces) - pieces, pieces)) / pieces[leg]
        return np.concatenate([route[leg] + frac[:, None] * (route[leg + 1] - route[leg]), route[-1:]])
    return points_along(route, waypoints + 2)


def points_along(path: np.ndarray, count: int) -> np.ndarray:
    """``count`` points ``(count, 2)`` at equal steps of arc length along the horizontal polyline of ``path``
    ``(m, 2 or 3)``, both ends included."""
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1))])
    t = np.linspace(0.0, along[-1], count)
    return np.stack([np.interp(t, along, path[:, 0]), np.interp(t, along, path[:, 1])], axis=1)


@dataclass(frozen=True, eq=False)
class LowerBound:
    """A lower bound on the length of every centroid path that stays in altitudes ``z_range`` with J2 at most
    ``violation_limit`` (which keeps every segment's V ≤ ``VIOLATION_ALLOWANCE``)."""

    length: float  # metres: √(horizontal² + Δz²)
    horizontal: float  # metres: the shortest 2-D route around the footprints
    z_range: tuple[float, float]
    violation_limit: float  # J2
    route: np.ndarray  # (m, 2) the shortest route's nodes

    def covers(self, nodes: np.ndarray, violation: float) -> bool:
        """Whether the bound applies to a path ``(L, 3)`` with model violation J2 ``violation``."""
        z = nodes[:, 2]
        inside = np.all((z >= self.z_range[0]) & (z <= self.z_range[1]))
        return violation <= self.violation_limit and bool(inside)

    def describe(self, length: float, nodes: np.ndarray, violation: float) -> str:
        """The optimality gap of a path in words: "within 0.6 % of the lower bound 109.6 m", or why not."""
        if not np.isfinite(self.length):
            return (f"no lower bound: at z {self.z_range[0]:g}-{self.z_range[1]:g} m the obstacles' zones (each "
                    f"obstacle grown by the violation model's safe distance) join into a wall across the bounds "
                    f"between start and target, so every path there enters a zone (this plan's J2 = "
                    f"{violation:.2g}); a plan can still be collision-free, as the exact certificate decides")
        if not self.covers(nodes, violation):
            why = "has more violation" if violation > self.violation_limit else "leaves the altitudes"
            return (f"lower bound {self.length:.2f} m for paths within z {self.z_range[0]:g}-{self.z_range[1]:g} m "
                    f"with J2 ≤ {self.violation_limit:.1e}; this path {why}, so no gap is claimed")
        return f"within {100 * (length / self.length - 1):.2f} % of the lower bound {self.length:.2f} m"

    def to_dict(self, length: float, nodes: np.ndarray, violation: float) -> dict:
        """The plan file's ``bound`` entry (docs/plan-format.md)."""
        covered = bool(self.covers(nodes, violation) and np.isfinite(self.length))
        finite = lambda x: float(x) if np.isfinite(x) else None  # noqa: E731  (JSON has no infinity)
        return {"length": finite(self.length), "horizontal": finite(self.horizontal),
                "z_range": list(self.z_range), "covers_plan": covered,
                "gap": float(length / self.length - 1) if covered else None}


def bound_altitudes(cost: PathCost, start: np.ndarray, target: np.ndarray, box_z: tuple[float, float]) -> tuple:
    """Z: the safe band widened to hold start and target and by ``ALTITUDE_ALLOWANCE``, within the centroid box's
    altitudes."""
    low = max(min(cost.z_min, start[2], target[2]) - ALTITUDE_ALLOWANCE, box_z[0])
    high = min(max(cost.z_max, start[2], target[2]) + ALTITUDE_ALLOWANCE, box_z[1])
    return float(low), float(high)


CRUISE_ALTITUDES = 3  # cruise altitudes :func:`seed_paths` tries per route: the band's floor, middle and ceiling


@dataclass(frozen=True, eq=False)
class Corridors:
    """What the graph stage gives a plan: the lower bound and candidate paths of distinct corridors."""

    bound: LowerBound | None  # None: no bound computed, ``note`` says why
    seeds: list[np.ndarray]  # (v + 2, 3) each, shortest route first
    note: str = ""
    evaluations: int = 0  # cost evaluations the stage made (each route at each tried cruise altitude)


def too_many_vertices(footprints: list[shapely.Polygon]) -> str:
    """Why no graph is built over ``footprints`` (more than ``MAX_GRAPH_NODES`` vertices), else ""."""
    vertices = sum(len(p.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in p.interiors) for p in footprints)
    if vertices <= MAX_GRAPH_NODES:
        return ""
    return (f"no lower bound computed: the obstacles in the way have {vertices} footprint vertices, more than the "
            f"graph takes ({MAX_GRAPH_NODES})")


def find_corridors(problem, routes: int = 4, seeds: bool = True) -> Corridors:
    """The lower bound and up to ``routes`` seed paths (none unless ``seeds``: the bound alone) for a :class:`~thetaplan.problem.PathProblem` on flat ground
    with the paper's cost; over terrain, or for another cost, :func:`find_terrain_corridors`.

    One visibility graph serves both. The bound's footprints are the smallest zones over the altitudes Z
    (:func:`bound_altitudes`, :func:`bound_radii`), shrunk by 1e-9 relative; the seeds follow
    :func:`distinct_routes` (:func:`seed_paths`, then :func:`refined`), or with no route clear of the zones
    :func:`least_penalty_seeds` (and no bound: its length is infinite).
    """
    cost, start, target = problem.cost, problem.start, problem.target
    if getattr(problem.scenario, "terrain", None) is not None or not isinstance(cost, PathCost):
        return find_terrain_corridors(problem, max(routes, TERRAIN_ROUTES))
    box = (problem.lower[:: problem.waypoints], problem.upper[:: problem.waypoints])
    z_range = bound_altitudes(cost, start, target, (box[0][2], box[1][2]))
    radii = bound_radii(cost, *z_range) * (1.0 - 1e-9)
    prism_radii = prism_bound_radii(problem, z_range)
    footprints = circle_footprints(cost.table[:, [CX, CY]], radii) + prism_footprints(problem, z_range)
    if too_many := too_many_vertices(footprints):
        return Corridors(None, [], too_many)
    graph = visibility_graph(start, target, footprints, box)
    horizontal, nodes = graph.shortest()
    length = float(np.hypot(horizontal, target[2] - start[2])) if nodes else np.inf
    segments = (problem.waypoints + 1) * cost.subdivisions * (len(cost.table) + len(cost.prisms))
    bound = LowerBound(length, horizontal, z_range, VIOLATION_ALLOWANCE / segments,
                       graph.points[nodes] if nodes else np.zeros((0, 2)))
    if not seeds:
        return Corridors(bound, [])
    view = _paper_view(problem, z_range, cruise_band(cost))
    if not nodes:  # no route clear of the zones: the least-penalty corridors
        seeds, evaluations = least_penalty_seeds(problem, view, routes)
        return Corridors(bound, seeds, evaluations=evaluations)
    chosen = distinct_routes(graph, routes)
    seeds, evaluations = refined(problem, seed_paths(problem, graph, radii, chosen, prism_radii), view)
    return Corridors(bound, seeds, evaluations=evaluations + CRUISE_ALTITUDES * len(chosen))


FLAT_REFINE_PASSES = 1  # refine_path's passes on a flat site's seeds, exactly (one is as good as two there, at half the cost)
DIVE_SHARE = 1e-3  # refined: a seed whose β2·J2 is above this share of its J is also tried from dive_path's chain


def refined(problem, seeds: list[np.ndarray], view: RouteView, dive: bool = False) -> tuple[list[np.ndarray], int]:
    """Each seed path improved in its corridor by :func:`refine_path` (``FLAT_REFINE_PASSES``), and also from
    :func:`dive_path`'s chain with ``dive`` or where both the seed and its refinement pay J2 above ``DIVE_SHARE``
    of J (a refinement that clears the zones needs no dive): the cheapest of the seed and its refinements whose J2 is
    no larger than the seed's (so that a cost that weighs J2 lightly cannot trade the seed's clearance for length),
    cheapest first; and the cost evaluations made (in paths)."""
    cost, out, evaluations = problem.cost, [], 0
    for path in seeds:
        better, count = refined_once(problem, path, view)
        tried, evaluations = [path, better], evaluations + count
        terms = cost.terms(np.array(tried))
        if dive or np.all(cost.weights.violation * terms.violation > DIVE_SHARE * terms.total):
            dived, count = dive_path(problem, path, view)
            evaluations += count
            if dived is not path:
                better, count = refined_once(problem, dived, view)
                tried, evaluations = tried + [better], evaluations + count
                terms = cost.terms(np.array(tried))
        allowed = terms.violation <= terms.violation[0]
        out.append(tried[int(np.argmin(np.where(allowed, terms.total, np.inf)))])
    return sorted(out, key=lambda p: float(cost(p[None])[0])), evaluations


def refined_once(problem, path: np.ndarray, view: RouteView) -> tuple[np.ndarray, int]:
    """:func:`refine_path` of a flat site's seed ``path``: ``FLAT_REFINE_PASSES`` passes exactly; and its count."""
    return refine_path(problem, path, view, FLAT_REFINE_PASSES, FLAT_REFINE_PASSES)


def least_penalty_seeds(problem, view: RouteView, routes: int) -> tuple[list[np.ndarray], int]:
    """Seed paths ``(v + 2, 3)`` of up to ``routes`` corridors when no route is clear of the zones: routes on a grid
    whose edges cost their share of J (:func:`grid_routes`, so a route through a zone pays its violation), each at
    the cruise altitude of :func:`cruise_band`'s floor, middle and ceiling where J is lowest, then refined
    (:func:`refined`, with the dive), each with its stretched variant (:func:`with_stretched`); cheapest first. Also
    the cost evaluations made (in paths)."""
    cost, v = problem.cost, problem.waypoints
    box = (problem.box_lower[::v], problem.box_upper[::v])
    band = cruise_band(cost)
    plane, legs = grid_routes(problem, view, box, routes)
    if not len(plane):
        return [], -(-legs // (v + 1))
    z = np.clip([band[0], 0.5 * (band[0] + band[1]), band[1]], box[0][2], box[1][2])
    paths = np.concatenate([np.broadcast_to(plane, (3,) + plane.shape),
                            np.broadcast_to(z[:, None, None, None], (3, len(plane), v + 2, 1))], axis=-1).copy()
    paths[:, :, 0, 2], paths[:, :, -1, 2] = problem.start[2], problem.target[2]
    fitness = cost(paths.reshape(-1, v + 2, 3)).reshape(paths.shape[:2])
    seeds = list(paths[np.argmin(fitness, axis=0), np.arange(len(plane))])
    seeds, count = refined(problem, seeds, view, dive=True)
    seeds, more = with_stretched(problem, seeds, view)
    return seeds, count + more + paths.shape[0] * paths.shape[1] + -(-legs // (v + 1))


def with_stretched(problem, seeds: list[np.ndarray], view: RouteView) -> tuple[list[np.ndarray], int]:
    """``seeds`` and beside each the cheaper path :func:`stretched` finds, if any, refined (:func:`refined_once`):
    cheapest first; and the cost evaluations made (in paths)."""
    out, count = list(seeds), 0
    for path in seeds:
        stretch, extra = stretched(problem, path)
        count += extra
        if stretch is not path:
            stretch, extra = refined_once(problem, stretch, view)
            out.append(stretch)
            count += extra
    return sorted(out, key=lambda p: float(problem.cost(p[None])[0])), count


STRETCH_STEPS = 9  # stretched: extensions tried at each end of a leg, from 0 ...
STRETCH_MOST = 0.4  # ... to this share of the leg's length


def stretched(problem, path: np.ndarray) -> tuple[np.ndarray, int]:
    """``path`` ``(v + 2, 3)`` with one leg stretched along its own line beyond both ends (each end moved out by 0 to
    ``STRETCH_MOST`` of the leg in ``STRETCH_STEPS`` steps, start and target staying, within the box): the cheapest
    by J over every leg and stretch if it is cheaper than ``path``; also the paths evaluated. Why: J2 takes V once
    per segment, at its point nearest the obstacle, and a leg has ``subdivisions`` segments whatever its length, so
    on a leg long enough that the segment crossing a thin zone has both ends outside it the zone is paid once,
    where a shorter leg pays on every segment within reach (docs/bound.md, "No route clear of the zones")."""
    v = problem.waypoints
    e = np.linspace(0.0, STRETCH_MOST, STRETCH_STEPS)
    legs = np.flatnonzero(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1) > 0.0)
    k = np.repeat(legs, len(e) ** 2)  # (P,) the leg each candidate stretches
    out_a = np.tile(np.repeat(e, len(e)), len(legs)) * (k > 0)  # the start cannot move
    out_b = np.tile(np.tile(e, len(e)), len(legs)) * (k + 2 < len(path))  # nor the target
    paths = np.repeat(path[None], len(k), axis=0)
    rows, leg = np.arange(len(k)), path[k + 1] - path[k]
    paths[rows, k] = path[k] - out_a[:, None] * leg
    paths[rows, k + 1] = path[k + 1] + out_b[:, None] * leg
    inner = paths[:, 1:-1]
    inner[..., :2] = np.clip(inner[..., :2], problem.lower[[0, v]], problem.upper[[0, v]])  # inside the box
    inner[..., 2] = np.clip(inner[..., 2], problem.lower[2 * v], problem.upper[2 * v])
    fitness = problem.cost(np.concatenate([path[None], paths]))
    i = int(np.argmin(fitness[1:]))
    return (paths[i] if fitness[1 + i] < fitness[0] else path), len(fitness)


DIVE_POINTS = 32  # dive_path: points along the path the nodes choose from
DIVE_LEVELS = 6  # dive_path: altitudes at each point from the box's floor to the band's ceiling
DIVE_ABOVE = 2  # and above it, up to the box's ceiling (to fly over what tops out inside the band)


def dive_path(problem, path: np.ndarray, view: RouteView) -> tuple[np.ndarray, int]:
    """The path's nodes chosen anew among ``DIVE_POINTS`` points along ``path`` ``(v + 2, 3)``, each at
    ``DIVE_LEVELS`` altitudes from the box's floor to the band's ceiling and ``DIVE_ABOVE`` above it, in order and
    repeats allowed, the cheapest chain by the cost's leg terms (:func:`_viterbi`): where the zones close a gap at
    the band, the chain dives to where they are narrower (the paper's zone shrinks with the altitude), or climbs over
    what tops out in the band, and pays J3 there only. Kept if it is cheaper than ``path``; also the legs evaluated
    (in paths)."""
    v = problem.waypoints
    xy = points_along(path, DIVE_POINTS)
    low, high = problem.box_lower[2 * v], problem.box_upper[2 * v]
    levels = sorted_unique(np.clip(np.r_[np.linspace(low, view.band[1], DIVE_LEVELS),
                                     np.linspace(view.band[1], high, DIVE_ABOVE + 1)[1:]], low, high))
    points = np.concatenate([[path[0]], np.column_stack([np.repeat(xy, len(levels), axis=0),
                                                         np.tile(levels, DIVE_POINTS)]), [path[-1]]])
    order = np.r_[-1, np.repeat(np.arange(DIVE_POINTS), len(levels)), DIVE_POINTS]  # position along the path
    i, j = np.nonzero(order[:, None] <= order[None, :])
    leg = np.full((len(points), len(points)), np.inf)
    leg[i, j] = view.leg_cost(problem, np.stack([points[i], points[j]], axis=1))
    node = np.zeros((v + 2, len(points)))
    pick = _viterbi(np.broadcast_to(leg, (v + 1,) + leg.shape), node, 0, len(points) - 1)
    chain = unpark(points[pick])
    better = problem.cost(chain[None])[0] < problem.cost(path[None])[0]
    return (chain if better else path), 2 + -(-len(i) // (v + 1))


def cruise_band(cost: PathCost) -> tuple[float, float]:
    """The centroid altitudes at which J3 is 0: the safe band, narrowed by the UAVs' vertical offsets when the band
    applies to each UAV (``altitude.applies_to: each``); its middle if the formation is taller than the band."""
    offsets = cost.band.offsets[:, 2]
    low, high = cost.band.z_min - offsets.min(), cost.band.z_max - offsets.max()
    return (low, high) if low <= high else (0.5 * (low + high),) * 2


def footprint_owners(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """The circle (index into ``centres`` ``(K, 2)``, ``radii`` ``(K,)``) each graph node ``(n, 2)`` lies on, for
    :func:`merge_corners`: -1 for start and target (nodes 0 and 1), a node's own negative code -2 − i for one on no
    circle (a prism's or the terrain's vertex: never merged)."""
    off_circle = np.abs(np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2) - radii)  # (n, K)
    owner = np.argmin(off_circle, axis=1) if radii.size else np.zeros(len(points), dtype=int)
    alone = ~(off_circle[np.arange(len(owner)), owner] <= 1e-6 * (1.0 + radii[owner])) if radii.size else \
        np.ones(len(owner), dtype=bool)
    owner[alone] = -2 - np.flatnonzero(alone)
    owner[:2] = -1
    return owner


def prism_owners(points: np.ndarray, polygons: list[shapely.Polygon], radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The prism (index into ``polygons``, -1 for none) each graph node ``(n, 2)`` is a vertex of, its footprint being
    the polygon grown by ``radii`` ``(K_p,)`` (:func:`prism_footprints`; radius 0: not in the graph), and the nearest
    point ``(n, 2)`` of that polygon (the node itself for none). Start and target (nodes 0 and 1) are on none."""
    owner, near = np.full(len(points), -1), points.copy()
    kept = np.flatnonzero(radii > 0)
    if not kept.size:
        return owner, near
    shapes = np.array(polygons, dtype=object)[kept]
    off = np.abs(shapely.distance(shapes[:, None], shapely.points(points)[None, :]) - radii[kept, None])  # (K', n)
    best = np.argmin(off, axis=0)
    on = off[best, np.arange(len(points))] <= 1e-6 * (1.0 + radii[kept[best]])
    on[:2] = False
    owner[on] = kept[best[on]]
    lines = shapely.shortest_line(shapes[best[on]], shapely.points(points[on]))
    near[on] = shapely.get_coordinates(lines).reshape(-1, 2, 2)[:, 0]
    return owner, near


def seed_paths(problem, graph: VisibilityGraph, radii: np.ndarray, routes: list[list[int]],
               prism_radii: np.ndarray | None = None) -> list[np.ndarray]:
    """One path ``(v + 2, 3)`` per route (node lists of ``graph``, whose footprints are circles of ``radii`` and the
    prisms grown by ``prism_radii``, :func:`prism_footprints`), in the order given: the route at the cruise altitude,
    of those tried, where its cost J is lowest.

    A cruise altitude z_c holds every waypoint between start and target at z_c; tried are the floor, middle and
    ceiling of :func:`cruise_band` (within the box). For each, the route's footprint vertices move out onto the
    polygon circumscribing the zone at z_c (a circle's radially from its centre, a prism's from the nearest point of
    its polygon), and :func:`merge_corners` (else :func:`apex_polyline`) and :func:`to_waypoints` make it a path.
    """
    cost, start, target, v = problem.cost, problem.start, problem.target, problem.waypoints
    centres = cost.table[:, [CX, CY]]
    offset = graph.points[:, None, :] - centres[None, :, :]  # (n, K, 2)
    owner = footprint_owners(graph.points, centres, radii)
    on_circle = np.flatnonzero(owner >= 0)
    k = owner[on_circle]
    prism_radii = np.zeros(len(cost.prisms)) if prism_radii is None else prism_radii
    prism, near = prism_owners(graph.points, problem.scenario.prism_polygons if len(cost.prisms) else [], prism_radii)
    on_prism = np.flatnonzero((prism >= 0) & (owner < -1))
    j = prism[on_prism]
    owner[on_prism] = len(radii) + j  # merge_corners may merge a prism's vertices too (its footprint is convex)
    out = graph.points[on_prism] - near[on_prism]
    out_norm = np.maximum(np.linalg.norm(out, axis=1), 1e-300)
    paths = []
    low, high = cruise_band(cost)
    for z in np.clip([low, 0.5 * (low + high), high], problem.lower[2 * v], problem.upper[2 * v]):
        scale = zone_radius(cost, np.full(len(radii), z)) / np.cos(np.pi / CIRCLE_SIDES) / np.maximum(radii, 1e-300)
        moved = graph.points.copy()
        moved[on_circle] = centres[k] + offset[on_circle, k] * np.maximum(scale[k], 1.0)[:, None]
        if on_prism.size:
            grown = zone_radius(cost, np.full(len(prism_radii), z), prism_rows(cost))[j] * PRISM_CIRCUMSCRIBE
            moved[on_prism] = near[on_prism] + out * np.maximum(grown / out_norm, 1.0)[:, None]
        profile = np.r_[start[2], np.full(v, z), target[2]]
        for r in routes:
            merged = merge_corners(moved[r], owner[r], v)
            if merged is None:
                merged = apex_polyline(moved[r], owner[r])
            paths.append(np.column_stack([to_waypoints(merged, v), profile]))
    if not routes:
        return []
    paths = np.array(paths).reshape(CRUISE_ALTITUDES, len(routes), v + 2, 3)
    paths[..., :2] = np.clip(paths[..., :2], problem.lower[[0, v]], problem.upper[[0, v]])  # inside the box
    fitness = cost(paths.reshape(-1, v + 2, 3)).reshape(paths.shape[:2])
    return list(paths[np.argmin(fitness, axis=0), np.arange(paths.shape[1])])


# ------------------------------------------------------------------ terrain and the SPSO cost (docs/bound.md)

TERRAIN_ROUTES = 6  # routes find_terrain_corridors asks for at least: the shortest is less often the cheapest
CIRCUMSCRIBE = 1.0 / np.cos(np.pi / CIRCLE_SIDES)  # a disc's radius → its circumscribing 16-gon's vertex radius
PRISM_CIRCUMSCRIBE = 1.0 / np.cos(np.pi / 8)  # shapely's buffer, quad_segs=2 (45° arcs) → one that holds the arcs
TERRAIN_MARGIN = 1.0  # metres: the seeds' nodes keep this much above the clearance over the ground under their legs


@dataclass(frozen=True, eq=False)
class RouteView:
    """How one cost sees the obstacles from above, for :func:`find_terrain_corridors`."""

    levels: np.ndarray  # (3, K) the routes' radii: beyond which a cylinder adds nothing to the cost at the seeds'
    # altitudes, the least at which it adds something finite (or its smallest zone there), and half-way
    bound: np.ndarray  # (K,) radius of the disc that no path the bound covers enters
    prisms_clear: list  # prisms' footprints grown like ``levels[0]`` (shapely polygons that hold the zones)
    prisms_bound: list  # and like ``bound`` (inside them)
    violation_limit: float  # J2 up to which the bound covers a path
    band: tuple[float, float]  # the seeds' heights: floor and ceiling (above the ground with reference: ground)
    clearance: float | None  # each seed node's least height above the ground under its legs; None: above its own
    leg_cost: Callable  # (problem, legs (n, 2, 3)) → (n,): a leg's share of J (:func:`refine_path`)
    node_cost: Callable  # (problem, points (n, 3)) → (n,): a free node's share of J beyond its legs'


def _paper_view(problem, z_box: tuple[float, float], z_seeds: tuple[float, float]) -> RouteView:
    """The paper's cost (:class:`PathCost`): the zones of :func:`zone_radius`, largest over the seeds' altitudes
    ``z_seeds``, and the bound's footprints over the box's ``z_box`` (:func:`bound_radii`); J2's terms: every
    segment against every cylinder and prism, and the terrain guard's (one more obstacle)."""
    cost = problem.cost
    clear = np.max([footprint_radii(cost, *z_seeds, np.max, model=m) for m in cost.models], axis=0)
    smallest = np.max([footprint_radii(cost, *z_seeds, np.min, model=m) for m in cost.models], axis=0)
    prisms_clear = []
    if len(cost.prisms):
        rows = prism_rows(cost)
        grown = np.max([footprint_radii(cost, *z_seeds, np.max, rows, m) for m in cost.models], axis=0)
        prisms_clear = [shapely.buffer(p, r * PRISM_CIRCUMSCRIBE, quad_segs=2)
                        for p, r in zip(problem.scenario.prism_polygons, grown) if r > 0]
    obstacles = len(cost.table) + len(cost.prisms) + (cost.guard is not None)
    segments = (problem.waypoints + 1) * cost.subdivisions * obstacles
    terrain = problem.scenario.terrain
    clearance = (terrain.clearance if terrain else 0.0) + TERRAIN_MARGIN - float(cost.band.offsets[:, 2].min())
    return RouteView(_levels(clear, smallest), bound_radii(cost, *z_box) * (1.0 - 1e-9), prisms_clear,
                     prism_footprints(problem, z_box),
                     VIOLATION_ALLOWANCE / segments, cruise_band(cost), clearance, _paper_leg_cost,
                     _no_node_cost)


def _spso_view(problem, z_box: tuple[float, float], z_seeds: tuple[float, float]) -> RouteView:
    """The SPSO cost: a leg farther than R + size + danger from a threat's axis adds 0 to J2, one nearer than
    R + size makes J infinite (:mod:`thetaplan.cost_spso`), so every finite-cost path avoids the discs of R + size."""
    cost = problem.cost
    radius = np.sqrt(cost.table[:, R2]) + cost.size
    return RouteView(_levels(radius + cost.weights.danger * cost.size, radius), radius * (1.0 - 1e-9), [], [],
                     float(np.finfo(float).max), (cost.z_min, cost.z_max), None,
                     _spso_leg_cost, _spso_node_cost)


def _levels(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """:attr:`RouteView.levels` from the radii ``(K,)`` of no cost and of the least finite one (kept just outside)."""
    inner = inner * (1.0 + 1e-6)
    return np.stack([outer, 0.5 * (outer + inner), inner])


ROUTE_VIEWS = {PathCost: _paper_view, SpsoCost: _spso_view}  # the cost's class → its view from above


def seed_altitudes(problem) -> tuple[float, float]:
    """The centroid altitudes the terrain seeds can fly at: the cost's band, above the ground's lowest and highest
    point in the box with ``altitude.reference: ground``, raised to clear the highest ground, within the box."""
    low, high = problem.cost.z_min, problem.cost.z_max
    grid, (lo, hi) = problem.scenario.terrain_grid, (problem.box_lower, problem.box_upper)
    if grid is not None:
        from thetaplan.site.terrain import ground_span

        g_low, g_high = ground_span(grid, lo[:: problem.waypoints], hi[:: problem.waypoints])
        clearance = problem.scenario.terrain.clearance + TERRAIN_MARGIN
        if problem.scenario.altitude.reference == "ground":
            low, high = low + g_low, high + g_high
        high = max(high, g_high + clearance)
    z_box = (lo[2 * problem.waypoints], hi[2 * problem.waypoints])
    return float(np.clip(low, *z_box)), float(np.clip(high, *z_box))


def find_terrain_corridors(problem, routes: int = TERRAIN_ROUTES) -> Corridors:
    """The lower bound and up to ``routes`` seed paths over terrain, or for the SPSO cost (docs/bound.md).

    Routes come from the visibility graphs of the zones' circumscribing footprints at the three radii of the cost's
    :class:`RouteView` (:func:`level_routes`) and from a grid over the DEM costed by the cost's own leg terms
    (:func:`grid_routes`); each becomes paths at the heights of :func:`terrain_profiles`, the cost keeps the cheapest
    of each corridor (homotopy class), and :func:`refine_path` improves the ``REFINE_ROUTES`` cheapest; seeds are
    ordered by :func:`_rank`. The bound is the flat one's argument with the terrain left out (a lower bound on the
    length of every path in the box that it covers: with fewer obstacles the shortest route can only be shorter).
    """
    cost, start, target, v = problem.cost, problem.start, problem.target, problem.waypoints
    view_of = ROUTE_VIEWS.get(type(cost))
    if view_of is None:
        return Corridors(None, [], f"no lower bound computed: no corridors are known for the {type(cost).__name__}")
    box = (problem.box_lower[::v], problem.box_upper[::v])
    z_box = (float(box[0][2]), float(box[1][2]))
    view = view_of(problem, z_box, seed_altitudes(problem))
    centres = cost.table[:, [CX, CY]]
    inner = circle_footprints(centres, view.bound) + view.prisms_bound
    if too_many := too_many_vertices(inner):
        return Corridors(None, [], too_many)
    horizontal, nodes = visibility_graph(start, target, inner, box).shortest()
    bound = LowerBound(float(np.hypot(horizontal, target[2] - start[2])) if nodes else np.inf, horizontal, z_box,
                       view.violation_limit, np.zeros((0, 2)))
    plane, legs = grid_routes(problem, view, box, routes)
    plane = np.concatenate([level_routes(problem, centres, radii, view.prisms_clear, box, routes)
                            for radii in view.levels] + [plane])  # (R, v + 2, 2)
    if not len(plane):
        return Corridors(bound, [])
    paths = terrain_profiles(problem, np.clip(plane, box[0][:2], box[1][:2]), view).reshape(-1, v + 2, 3)
    fitness = cost(paths)
    anchors = centres[view.levels[-1] > 0]
    best: dict[tuple[int, ...], int] = {}  # per corridor the cheapest of its paths
    for i in np.argsort(fitness, kind="stable"):
        best.setdefault(homotopy_key(paths[i, :, :2], anchors), int(i))
    seeds, evaluations = [paths[i] for i in list(best.values())[:routes]], len(paths) + -(-legs // (v + 1))
    for k in range(min(REFINE_ROUTES, len(seeds))):
        seeds[k], count = refine_path(problem, seeds[k], view)
        evaluations += count
    order = sorted(range(len(seeds)), key=lambda i: _rank(problem, seeds[i]))
    return Corridors(bound, [seeds[i] for i in order], evaluations=evaluations + len(seeds))


def _rank(problem, path: np.ndarray) -> tuple[bool, float]:
    """How :func:`find_terrain_corridors` orders paths ``(L, 3)``: clear of the ground as the certificate asks first
    (every leg's :meth:`~thetaplan.site.terrain.TerrainGrid.segment_clearance` above ``terrain.clearance``), then
    by the cost J."""
    grid = problem.scenario.terrain_grid
    cuts = grid is not None and any(grid.segment_clearance(a, b) <= problem.scenario.terrain.clearance
                                    for a, b in zip(path[:-1], path[1:]))
    return bool(cuts), float(problem.cost(path[None])[0])


def level_routes(problem, centres: np.ndarray, radii: np.ndarray, prisms: list, box: tuple, routes: int) -> np.ndarray:
    """Waypoints ``(R, v + 2, 2)`` of up to ``routes`` distinct routes (:func:`distinct_routes`) around the
    cylinders' 16-gons circumscribing circles of ``radii`` ``(K,)`` and the ``prisms``' polygons."""
    v = problem.waypoints
    footprints = circle_footprints(centres, radii * CIRCUMSCRIBE) + prisms
    if too_many_vertices(footprints):
        return np.zeros((0, v + 2, 2))
    graph = visibility_graph(problem.start, problem.target, footprints, box)
    owner = footprint_owners(graph.points, centres, radii * CIRCUMSCRIBE)
    chosen = distinct_routes(graph, routes)
    paths = [to_waypoints(_fewer_corners(graph.points[r], owner[r], v), v) for r in chosen]
    return np.array(paths).reshape(-1, v + 2, 2)


GRID_CELLS = 40  # grid_routes: nodes along each side of the box
GRID_STEPS = ((1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (1, 2), (2, -1), (1, -2))  # its edges (16 headings)
GRID_LINKS = 8  # grid nodes start and target are joined to (the nearest)


def grid_routes(problem, view: RouteView, box: tuple, routes: int) -> tuple[np.ndarray, int]:
    """Waypoints ``(R, v + 2, 2)`` of up to ``routes`` distinct routes on a grid over the box at the band's middle
    height (:func:`band_heights`), each edge weighted by the cost's own share of a leg (``view.leg_cost``, of the
    straight leg between its nodes): the routes :func:`level_routes` misses where the ground makes a detour cheaper
    than a climb. Edges of infinite cost (into a zone the cost forbids) are left out. Also the legs evaluated."""
    v = problem.waypoints
    axes = [np.linspace(box[0][i], box[1][i], GRID_CELLS) for i in (0, 1)]
    gx, gy = np.meshgrid(*axes, indexing="ij")
    index = np.arange(GRID_CELLS**2).reshape(GRID_CELLS, GRID_CELLS) + 2  # start 0, target 1
    pairs = [np.stack([index[max(0, -di):GRID_CELLS - max(0, di), max(0, -dj):GRID_CELLS - max(0, dj)].ravel(),
                       index[max(0, di):GRID_CELLS - max(0, -di) or None, max(0, dj):GRID_CELLS - max(0, -dj) or
                             None].ravel()], axis=1) for di, dj in GRID_STEPS]
    plane = np.concatenate([[problem.start[:2], problem.target[:2]], np.stack([gx.ravel(), gy.ravel()], axis=1)])
    z = np.concatenate([[problem.start[2], problem.target[2]], band_heights(problem, plane[2:], view,
                                                                              np.array([0.5]))[:, 0]])
    points = np.column_stack([plane, z])
    near = [np.argsort(np.linalg.norm(plane[2:] - end, axis=1))[:GRID_LINKS] + 2 for end in plane[:2]]
    ends = [np.stack([np.full(GRID_LINKS, k), near[k]], axis=1) for k in (0, 1)]
    edges = np.sort(np.concatenate(pairs + ends), axis=1)
    weights = _grid_edge_cost(problem, view, points[edges])
    keep = np.isfinite(weights)
    order = np.lexsort((edges[keep, 1], edges[keep, 0]))  # row by row, as distinct_routes reads them
    graph = VisibilityGraph(plane, edges[keep][order], weights[keep][order], problem.cost.table[:, [CX, CY]])
    chosen = distinct_routes(graph, routes)
    return np.array([to_waypoints(plane[r], v) for r in chosen]).reshape(-1, v + 2, 2), len(edges)


def _fewer_corners(route: np.ndarray, owner: np.ndarray, waypoints: int) -> np.ndarray:
    """The route with at most ``waypoints`` inner vertices if :func:`merge_corners` manages, else
    :func:`apex_polyline`'s."""
    merged = merge_corners(route, owner, waypoints)
    return apex_polyline(route, owner) if merged is None else merged


def terrain_profiles(problem, plane: np.ndarray, view: RouteView) -> np.ndarray:
    """Paths ``(3, R, v + 2, 3)`` over the routes' waypoints ``plane`` ``(R, v + 2, 2)``: every free node at the
    floor, the middle and the ceiling of the band (:func:`node_heights`)."""
    z = np.moveaxis(node_heights(problem, plane, view, np.array([0.0, 0.5, 1.0])), 2, 0)  # (3, R, v + 2)
    return np.concatenate([np.broadcast_to(plane, z.shape + (2,)), z[..., None]], axis=-1)


def node_heights(problem, plane: np.ndarray, view: RouteView, fractions: np.ndarray) -> np.ndarray:
    """Altitudes ``(..., L, F)`` the nodes ``plane`` ``(..., L, 2)`` of a path may take: the ``fractions``
    ``(F,)`` of ``view.band`` (above the ground under the node with ``altitude.reference: ground``), raised to
    ``view.clearance`` above the highest ground under the node's two legs
    (:meth:`~thetaplan.site.terrain.TerrainGrid.segment_top`; None: to the ground under the node), within the box;
    start and target at their own."""
    grid = problem.scenario.terrain_grid
    floor = None
    if view.clearance is not None and grid is not None:
        top = grid.segment_top(plane[..., :-1, :], plane[..., 1:, :])  # (..., L − 1)
        pad = [(0, 0)] * (top.ndim - 1)
        floor = np.maximum(np.pad(top, pad + [(1, 0)], mode="edge"), np.pad(top, pad + [(0, 1)], mode="edge"))
    z = band_heights(problem, plane, view, fractions, floor)
    z[..., 0, :], z[..., -1, :] = problem.start[2], problem.target[2]
    return z


def band_heights(problem, xy: np.ndarray, view: RouteView, fractions: np.ndarray,
                 top: np.ndarray | None = None) -> np.ndarray:
    """Altitudes ``(..., F)`` at points ``xy`` ``(..., 2)``: the ``fractions`` ``(F,)`` of ``view.band`` (above the
    ground with ``altitude.reference: ground``), raised to ``view.clearance`` above ``top`` ``(...)`` (default: the
    ground there; None clearance: to the ground), within the box."""
    scenario, v = problem.scenario, problem.waypoints
    ground = scenario.ground_height(xy)[..., None]
    low, high = view.band
    z = low + fractions * (high - low) + (ground if scenario.altitude.reference == "ground" else 0.0)
    if view.clearance is not None and scenario.terrain_grid is not None:
        z = np.maximum(z, (ground if top is None else top[..., None]) + view.clearance)
    else:
        z = np.maximum(z, ground)
    return np.clip(z, problem.box_lower[2 * v], problem.box_upper[2 * v])


REFINE_ROUTES = 3  # corridors whose cheapest path :func:`refine_path` improves
REFINE_ROUNDS = 4  # its lattice rounds a pass: the lattice's step halves each round
REFINE_PASSES = 2  # its passes at least: the nodes chosen anew along the path, then the lattice rounds
MAX_REFINE_PASSES = 6  # and at most: after REFINE_PASSES it stops at the first pass that improves nothing
REFINE_STEPS = (-1.0, 0.0, 1.0)  # lattice offsets along and across the path, in steps


def refine_path(problem, path: np.ndarray, view: RouteView, passes: int = REFINE_PASSES,
                most: int = MAX_REFINE_PASSES) -> tuple[np.ndarray, int]:
    """A cheaper path of the same corridor than ``path`` ``(v + 2, 3)``, and the cost evaluations made (in paths).

    Passes of :func:`_refine_pass`, ``passes`` at least, then more while a pass improves the path (a pass is a
    function of the path alone, so one that improves nothing ends at a fixed point), ``most`` at most.
    """
    v = problem.waypoints
    best, best_f = path, _rank(problem, path)
    legs = done = 0
    while done < most:
        before = best_f
        best, best_f, count = _refine_pass(problem, best, best_f, view)
        legs, done = legs + count, done + 1
        if done >= passes and not best_f < before:
            break
    return best, 1 + done * (REFINE_ROUNDS + 1) + -(-legs // (v + 1))


def _refine_pass(problem, best: np.ndarray, best_f: tuple, view: RouteView) -> tuple[np.ndarray, tuple, int]:
    """One pass of :func:`refine_path` from ``best`` (ranked ``best_f``): the nodes chosen anew along the path
    (:func:`_resampled`), then a lattice search in 3-D about it: each free node may move by the ``REFINE_STEPS``
    along and across the path (steps of a quarter of the mean leg, halved each round, ``REFINE_ROUNDS`` rounds), at
    its own height above the ground or at the band's middle (:func:`node_heights`); the cost's own terms of each leg
    between any two neighbouring candidates (``view.leg_cost``, which adds up along a path) and of each node
    (``view.node_cost``) give the cheapest chain by dynamic programming. A chain is kept if it ranks better
    (:func:`_rank`). Returns the best path, its rank and the legs evaluated."""
    chain, legs = _resampled(problem, best, view)
    if (f := _rank(problem, chain)) < best_f:
        best, best_f = chain, f
    step = 0.25 * float(np.mean(np.linalg.norm(np.diff(best[:, :2], axis=0), axis=1)))
    for _ in range(REFINE_ROUNDS):
        candidates = _lattice(problem, best, view, step)  # (v + 2, C, 3)
        chain, count = _cheapest_chain(problem, candidates, view)
        legs += count
        if (f := _rank(problem, chain)) < best_f:
            best, best_f = chain, f
        step *= 0.5
    return best, best_f, legs


RESAMPLE_POINTS = 48  # _resampled: points along the path the nodes choose from


def _resampled(problem, path: np.ndarray, view: RouteView) -> tuple[np.ndarray, int]:
    """The path's nodes chosen anew among ``RESAMPLE_POINTS`` points along it (equal steps of arc length, at the
    band's middle height, :func:`band_heights`), in order and repeats allowed (so a node may rest on the start or
    the target and the others take longer legs), the cheapest chain by the cost's leg and node terms
    (:func:`_clear_chain`); and the legs evaluated."""
    v = problem.waypoints
    xy = points_along(path, RESAMPLE_POINTS)
    z = band_heights(problem, xy, view, np.array([0.5]))[:, 0]
    z[[0, -1]] = path[[0, -1], 2]
    points = np.column_stack([xy, z])  # (M, 3)
    i, j = np.triu_indices(RESAMPLE_POINTS)  # legs from point i to point j ≥ i
    leg = np.full((RESAMPLE_POINTS, RESAMPLE_POINTS), np.inf)
    leg[i, j] = view.leg_cost(problem, np.stack([points[i], points[j]], axis=1))
    node = np.repeat(view.node_cost(problem, points)[None], v + 2, axis=0)
    node[[0, -1]] = 0.0  # start and target: no free node
    steps = np.broadcast_to(leg, (v + 1,) + leg.shape)  # the same legs at every step (a view: blocking one blocks all)
    pick = _clear_chain(problem, np.broadcast_to(points, (v + 2,) + points.shape), steps, node, 0, RESAMPLE_POINTS - 1,
                        leg)
    return unpark(points[pick]), len(i)


UNPARK_SHARE = 1e-3  # unpark: nodes that rest on one point spread over this share of the next leg


def unpark(path: np.ndarray) -> np.ndarray:
    """``path`` ``(L, 3)`` with each run of nodes on one point spread along the leg that leaves it (towards the target;
    the target's own run: along the leg that reaches it), ``UNPARK_SHARE`` of the leg in equal steps: the same path
    in space and length, but no zero-length legs, whose direction a swarm's rounding would make arbitrary (a turn
    term such as the SPSO cost's J4 reads it)."""
    out = path.copy()
    same = np.all(np.diff(path, axis=0) == 0.0, axis=1)  # (L − 1): node k + 1 on node k
    k = 0
    while k < len(path) - 1:
        if not same[k]:
            k += 1
            continue
        end = k
        while end < len(same) and same[end]:
            end += 1  # nodes k .. end rest on one point
        if end < len(path) - 1:  # leave along the next leg
            step = UNPARK_SHARE * (path[end + 1] - path[k]) / (end - k + 1)
            out[k + 1:end + 1] = path[k] + np.arange(1, end - k + 1)[:, None] * step
        elif k > 0:  # the target's run: arrive along the previous leg
            step = UNPARK_SHARE * (path[k - 1] - path[end]) / (end - k + 1)
            out[k:end] = path[end] + np.arange(end - k, 0, -1)[:, None] * step
        k = end + 1
    return out


def _viterbi(leg: np.ndarray, node: np.ndarray, first: int, last: int) -> list[int]:
    """Candidate indices ``(S + 1)`` of the chain from candidate ``first`` to candidate ``last`` of least total cost:
    ``leg`` ``(S, C, C)`` [step, from, to], ``node`` ``(S + 1, C)``; dynamic programming."""
    C = leg.shape[1]
    best, back = np.where(np.arange(C) == first, node[0], np.inf), []
    for k in range(len(leg)):
        total = best[:, None] + leg[k]
        back.append(np.argmin(total, axis=0))
        best = total[back[-1], np.arange(C)] + node[k + 1]
    pick = [last]
    for b in back[::-1]:
        pick.append(int(b[pick[-1]]))
    return pick[::-1]


LAZY_ROUNDS = 10  # _clear_chain: chains re-solved at most after blocking the legs that cut the ground


def _clear_chain(problem, candidates: np.ndarray, leg: np.ndarray, node: np.ndarray, first: int, last: int,
                 blocked: np.ndarray | None = None) -> list[int]:
    """:func:`_viterbi`'s chain through ``candidates`` ``(S + 1, C, 3)`` whose every leg clears the ground as the
    certificate asks (:meth:`~thetaplan.site.terrain.TerrainGrid.segment_clearance` > ``terrain.clearance`` +
    ``TERRAIN_MARGIN``): a leg that does not is made infinite and the chain solved again (lazy evaluation, so only
    the chosen legs are tested). ``blocked``: the array to write the infinities into (default ``leg``, copied); the
    last chain found if ``LAZY_ROUNDS`` do not suffice (the whole cost still judges it)."""
    grid = problem.scenario.terrain_grid
    if blocked is None:
        leg = blocked = leg.copy()
    pick = _viterbi(leg, node, first, last)
    if grid is None:
        return pick
    floor = problem.scenario.terrain.clearance + TERRAIN_MARGIN
    for _ in range(LAZY_ROUNDS):
        ends = [(candidates[k, pick[k]], candidates[k + 1, pick[k + 1]]) for k in range(len(leg))]
        cut = [k for k, (a, b) in enumerate(ends) if np.any(a != b) and grid.segment_clearance(a, b) <= floor]
        if not cut:
            break
        for k in cut:
            index = (pick[k], pick[k + 1]) if blocked.ndim == 2 else (k, pick[k], pick[k + 1])
            blocked[index] = np.inf
        pick = _viterbi(leg, node, first, last)
    return pick


def _lattice(problem, path: np.ndarray, view: RouteView, step: float) -> np.ndarray:
    """Candidates ``(v + 2, C, 3)`` of every node of ``path``: :func:`refine_path`'s lattice about each free node
    (start and target: themselves, repeated), inside the box."""
    v, scenario = problem.waypoints, problem.scenario
    xy = path[:, :2]
    along = np.gradient(xy, axis=0)
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-300)
    across = np.stack([-along[:, 1], along[:, 0]], axis=1)
    a, b = (np.array(g).ravel() for g in np.meshgrid(REFINE_STEPS, REFINE_STEPS))
    moved = xy[:, None, :] + step * (a[:, None] * along[:, None, :] + b[:, None] * across[:, None, :])  # (L, M, 2)
    moved = np.clip(moved, problem.box_lower[[0, v]], problem.box_upper[[0, v]])
    moved[[0, -1]] = xy[[0, -1], None, :]
    ground = scenario.ground_height(moved)
    above = path[:, 2:] - scenario.ground_height(xy)[:, None] if scenario.altitude.reference == "ground" else \
        path[:, 2:] - 0.0 * ground
    own = ground + above if scenario.altitude.reference == "ground" else np.broadcast_to(path[:, 2:], ground.shape)
    middle = node_heights(problem, moved.transpose(1, 0, 2), view, np.array([0.5]))[..., 0].T  # (L, M)
    z = np.concatenate([own, middle], axis=1)
    z = np.clip(z, problem.box_lower[2 * v], problem.box_upper[2 * v])
    z[[0, -1]] = path[[0, -1], 2:]
    return np.concatenate([np.concatenate([moved, moved], axis=1), z[..., None]], axis=2)


def _cheapest_chain(problem, candidates: np.ndarray, view: RouteView) -> tuple[np.ndarray, int]:
    """The chain ``(L, 3)`` through one of each node's ``candidates`` ``(L, C, 3)`` of least total leg and node cost
    (:func:`_clear_chain`), and the legs evaluated."""
    L, C, _ = candidates.shape
    pairs = np.stack([np.repeat(candidates[:-1], C, axis=1), np.tile(candidates[1:], (1, C, 1))], axis=2)
    leg = view.leg_cost(problem, pairs.reshape(-1, 2, 3)).reshape(L - 1, C, C)  # [leg, from, to]
    node = view.node_cost(problem, candidates.reshape(-1, 3)).reshape(L, C)
    pick = _clear_chain(problem, candidates, leg, node, 0, 0)
    return candidates[np.arange(L), pick], leg.size


def _grid_edge_cost(problem, view: RouteView, legs: np.ndarray) -> np.ndarray:
    """``view.leg_cost`` of short legs ``(n, 2, 3)``, infinite where the ground under a leg may come within
    ``terrain.clearance`` of it by :meth:`~thetaplan.site.terrain.TerrainGrid.segment_top` (an upper bound of the
    ground under it: the certificate would refuse such a leg, though the SPSO cost, which tests the nodes alone,
    would not)."""
    out = view.leg_cost(problem, legs)
    grid = problem.scenario.terrain_grid
    if grid is None:
        return out
    low = np.min(legs[..., 2], axis=1) - grid.segment_top(legs[:, 0], legs[:, 1])
    return np.where(low > problem.scenario.terrain.clearance, out, np.inf)


def _paper_leg_cost(problem, legs: np.ndarray) -> np.ndarray:
    """A leg's share ``(n,)`` of the paper's J, legs ``(n, 2, 3)``: β1·J1 + β2·J2/(v + 1) + β3·J3 of the one-leg
    path (J2 is a mean over the path's v + 1 legs; J3 counts the leg's ends, so a node is counted twice)."""
    t, w = problem.cost.terms(legs), problem.cost.weights
    return w.length * t.length + w.violation * t.violation / (problem.waypoints + 1) + w.altitude * t.altitude


def _spso_leg_cost(problem, legs: np.ndarray) -> np.ndarray:
    """A leg's share of the SPSO J: the one-leg path's J (J3 and J4 need free nodes: 0)."""
    return problem.cost(legs)


def _no_node_cost(problem, points: np.ndarray) -> np.ndarray:
    return np.zeros(len(points))


def _spso_node_cost(problem, points: np.ndarray) -> np.ndarray:
    """A free node's share ``(n,)`` of the SPSO J, points ``(n, 3)``: b3 × J3 of the node alone."""
    cost = problem.cost
    return cost.weights.altitude * cost.altitude_cost(np.repeat(points[:, None, :], 3, axis=1))
