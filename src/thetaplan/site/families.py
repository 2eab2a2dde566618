"""Generated site families: many solvable scenarios from a seed, a suite of sites as the unit of analysis (issue 24).

Instance ``k`` of family ``F`` is a validated :class:`~thetaplan.site.schema.Scenario`, the same on every machine and
in every process: its numbers are drawn from ``numpy.random.default_rng(SeedSequence([crc32(F), k, attempt]))``,
``attempt`` 0, 1, ... until the drawn site is *solvable* (:func:`witness`: start and target clear of every
obstacle for the whole formation, and a collision-free path from one to the other exists, found on a grid and
checked segment by segment with the exact clearances of :mod:`thetaplan.site.validity` and the DEM's cells). From
Python::

    from thetaplan.site.families import FAMILIES, instance, suite

    scenario = instance("forest", 3)                 # instance 3 of the dense forest
    sites = suite("synthetic-terrain", 20)           # instances 0..19 (their DEMs written to the cache folder)
    path = witness(scenario)                         # a collision-free centroid path (L, 3), or None

The families (:data:`FAMILIES`, a registry by name; ``register_family`` adds one):

- ``forest``: dense forest, 14–28 tall trees (cylinders) scattered between start and target;
- ``city``: city blocks, a street grid of prisms, some low enough to fly over, some towers;
- ``wall``: one or two walls (prisms) across the site with one or two gaps each;
- ``christmas-island``: SPSO's benchmark on the shipped Christmas Island DEM (its cost, pixel units, threats of
  unlimited height, 500 × 200); instance 0 *is* ``christmas-island-spso.yaml`` (only its name differs), the others
  draw start, target and the six threats;
- ``synthetic-terrain``: the same setting on a smooth random DEM (a sum of Gaussian hills), written as a GeoTIFF
  into ``folder`` (default :func:`default_folder`).

The flat families fly formations of 1–5 UAVs (:func:`formation`); the terrain ones one UAV, as SPSO's site.
docs/sites.md ("Generated families") gives the ranges and the choices.
"""

from __future__ import annotations

import warnings
import zlib
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from thetaplan.errors import InputError
from thetaplan.folders import user_cache
from thetaplan.site.load import embedded_scenario_path, parse_scenario
from thetaplan.site.readers import read_mapping
from thetaplan.site.schema import Scenario
from thetaplan.site.validity import clearances, outside_site

GENERATOR = 1  # bump when a family's drawing changes: cached DEMs carry it in their names
MAX_ATTEMPTS = 50  # draws of an instance before giving up (20 per family needed at most 2: benchmarks/families.py)
ORIGIN = {"lat": -33.87601, "lon": 151.191182, "alt": 0.0}  # flat sites sit at the bridge's origin (missions export)
FLAT_CELL = 2.0  # m: grid of the flat families' witness search
TERRAIN_CELL = 8.0  # px: grid of the terrain families' witness search


@dataclass(frozen=True)
class Family:
    """A family of generated sites: ``draw(rng, index, folder)`` returns the scenario's data (the keys of a
    scenario file); ``folder`` holds files an instance needs (a DEM)."""

    name: str
    description: str
    draw: Callable[[np.random.Generator, int, Path], dict[str, Any]]


FAMILIES: dict[str, Family] = {}


def register_family(family: Family) -> Family:
    if family.name in FAMILIES:
        raise ValueError(f"a site family named {family.name!r} is already registered")
    FAMILIES[family.name] = family
    return family


def get_family(name: str) -> Family:
    """The family called ``name``; :class:`InputError` naming the known ones otherwise."""
    if name not in FAMILIES:
        raise InputError.for_argument("suite", f"unknown site family {name!r} (known: {', '.join(FAMILIES)})")
    return FAMILIES[name]


def default_folder() -> Path:
    """Where generated DEMs go unless told: ``sites/`` in :func:`thetaplan.folders.user_cache`."""
    return user_cache() / "sites"


def instance_name(family: str, index: int) -> str:
    return f"{family}-{index:03d}"


def instance(family: str, index: int, folder: str | Path | None = None) -> Scenario:
    """Instance ``index`` (≥ 0) of ``family``: the first solvable draw (see the module docstring)."""
    fam = get_family(family)
    if index < 0:
        raise InputError.for_argument("suite", f"an instance index is 0 or more (got {index})")
    folder = Path(folder) if folder is not None else default_folder()
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(np.random.SeedSequence([zlib.crc32(family.encode()), index, attempt]))
        data = {**fam.draw(rng, index, folder), "name": instance_name(family, index)}
        scenario = parse_scenario(data, source=f"{instance_name(family, index)} (generated)", folder=folder)
        if witness(scenario) is not None:
            return scenario
    raise RuntimeError(f"no solvable draw of {family} instance {index} in {MAX_ATTEMPTS} attempts")


def suite(family: str, count: int, folder: str | Path | None = None) -> list[Scenario]:
    """Instances 0 .. ``count`` − 1 of ``family``."""
    if count < 1:
        raise InputError.for_argument("suite", f"the number of instances must be at least 1 (got {count})")
    return [instance(family, k, folder) for k in range(count)]


# --- solvability ----------------------------------------------------------------------------------------------------


def witness(scenario: Scenario) -> np.ndarray | None:
    """A collision-free centroid path ``(L, 3)`` from start to target, or None if the search finds none.

    The search: cells of a grid over the centroid's box (:data:`FLAT_CELL` m, or :data:`TERRAIN_CELL` DEM pixels
    over terrain) whose centre keeps every UAV more than uav_radius + half a diagonal step from every obstacle
    (clearance is 1-Lipschitz, so a step between two such cells is clear), a breadth-first search over the
    8-connected cells, and the path start → cell centres → target at the cruise altitude (the band's middle; over
    terrain above the highest ground within a cell of the node). The path is then checked exactly — every UAV
    segment's clearance to every obstacle, the bounds, the DEM's every cell crossed — and returned only if it passes.
    """
    from thetaplan.site.checks import centroid_box

    lower, upper = centroid_box(scenario)
    grid = scenario.terrain_grid
    cell = TERRAIN_CELL if grid is not None else FLAT_CELL
    xs = np.arange(lower[0] + cell / 2, upper[0], cell)
    ys = np.arange(lower[1] + cell / 2, upper[1], cell)
    centres = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)  # (X, Y, 2)
    z = cruise_altitude(scenario, centres, cell)  # (X, Y)
    points = np.concatenate([centres, z[..., None]], axis=-1)
    uavs = points[..., None, :] + scenario.offsets  # (X, Y, N, 3)
    clear = clearances_at(uavs, scenario) > scenario.formation.uav_radius + cell / np.sqrt(2) + 1e-6
    clear &= np.all(z[..., None] + scenario.offsets[:, 2] <= scenario.bounds.z[1], axis=-1)
    start, target = scenario.start_point, scenario.target_point
    route = grid_route(clear, _cell_of(start, lower, cell, clear.shape), _cell_of(target, lower, cell, clear.shape))
    if route is None:
        return None
    path = np.array([start, *(points[i, j] for i, j in route), target])
    return path if path_is_clear(path, scenario) else None


def cruise_altitude(scenario: Scenario, xy: np.ndarray, cell: float) -> np.ndarray:
    """The witness's centroid altitude over points ``(..., 2)``: the band's middle (above the highest ground within
    ``cell`` of the point, over terrain with a band above the ground)."""
    middle = 0.5 * (scenario.altitude.min + scenario.altitude.max)
    grid = scenario.terrain_grid
    if grid is None or scenario.altitude.reference != "ground":
        return np.full(xy.shape[:-1], middle)
    u, v = grid.index(xy)
    reach = int(np.ceil(cell * np.abs(grid.to_index[:, :2]).max())) + 1  # cells, either way
    top = grid.window_max(max(1, int(np.ceil(np.log2(reach)))))
    j = np.clip(np.floor(u + grid.cell_shift), 0, top.shape[1] - 1).astype(np.intp)
    i = np.clip(np.floor(v + grid.cell_shift), 0, top.shape[0] - 1).astype(np.intp)
    return top[i, j] + middle


def clearances_at(uavs: np.ndarray, scenario: Scenario) -> np.ndarray:
    """The least clearance of the UAVs at points ``(..., N, 3)`` to any obstacle, ``(...)``."""
    from thetaplan.site.validity import segment_clearances

    flat = uavs.reshape(-1, 3)
    c = segment_clearances(flat, flat, scenario).min(axis=-1, initial=np.inf)
    return c.reshape(uavs.shape[:-1]).min(axis=-1)


def _cell_of(p: np.ndarray, lower: np.ndarray, cell: float, shape: tuple[int, int]) -> tuple[int, int]:
    return (int(np.clip((p[0] - lower[0]) // cell, 0, shape[0] - 1)),
            int(np.clip((p[1] - lower[1]) // cell, 0, shape[1] - 1)))


STEPS = [(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]


def grid_route(clear: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]] | None:
    """The cells of a shortest 8-connected route (in steps) through ``clear`` ``(X, Y)`` cells, ends included; None
    if the ends are not clear or not connected."""
    if not (clear[start] and clear[goal]):
        return None
    previous = {start: start}
    todo = deque([start])
    while todo:
        here = todo.popleft()
        if here == goal:
            route = [here]
            while route[-1] != start:
                route.append(previous[route[-1]])
            return route[::-1]
        for di, dj in STEPS:
            nxt = (here[0] + di, here[1] + dj)
            if 0 <= nxt[0] < clear.shape[0] and 0 <= nxt[1] < clear.shape[1] and clear[nxt] and nxt not in previous:
                previous[nxt] = here
                todo.append(nxt)
    return None


def path_is_clear(path: np.ndarray, scenario: Scenario) -> bool:
    """Whether every UAV flying centroid path ``(L, 3)`` with the fixed formation keeps clear: obstacles by
    uav_radius, nodes in the bounds, every segment above the DEM's cells by ``terrain.clearance``."""
    uavs = path[None, :, :] + scenario.offsets[:, None, :]  # (N, L, 3)
    if np.any(clearances(uavs, scenario) < scenario.formation.uav_radius) or np.any(outside_site(uavs, scenario)):
        return False
    grid = scenario.terrain_grid
    if grid is None:
        return True
    return all(grid.segment_clearance(p[s], p[s + 1]) > scenario.terrain.clearance
               for p in uavs for s in range(len(p) - 1))


# --- drawing --------------------------------------------------------------------------------------------------------


def formation(rng: np.random.Generator) -> dict[str, Any]:
    """1–5 UAVs 2.5–4 m apart: abreast, in column or in a wedge, with the vertical stagger of the paper's
    formation (every other UAV 1.5 m lower), centred on the centroid."""
    n = int(rng.integers(1, 6))
    spacing = float(rng.uniform(2.5, 4.0))
    shape = rng.choice(["abreast", "column", "wedge"])
    k = np.arange(n) - (n - 1) / 2
    x, y = {"abreast": (k, 0 * k), "column": (0 * k, k),
            "wedge": (k, -np.abs(k))}[str(shape)]
    offsets = np.stack([x * spacing, y * spacing, -1.5 * (np.arange(n) % 2)], axis=1)
    offsets -= offsets.mean(axis=0)
    return {"offsets": np.round(offsets, 3).tolist(), "uav_radius": 0.5}


def _flat_site(bounds: dict[str, list[float]], start: list[float], target: list[float], band: tuple[float, float],
               obstacles: list[dict[str, Any]], rng: np.random.Generator) -> dict[str, Any]:
    return {"origin": ORIGIN, "axes": "NEU", "bounds": bounds, "start": start, "target": target,
            "altitude": {"min": band[0], "max": band[1]}, "formation": formation(rng), "obstacles": obstacles}


def scatter(rng: np.random.Generator, count: int, lower: np.ndarray, upper: np.ndarray, spacing: float,
            keep_clear: list[np.ndarray], clear_radius: float) -> np.ndarray:
    """Up to ``count`` points ``(n, 2)`` uniform in the rectangle, at least ``spacing`` apart and ``clear_radius``
    from each point of ``keep_clear`` (dart throwing, 50 darts per point)."""
    points: list[np.ndarray] = []
    for _ in range(50 * count):
        p = rng.uniform(lower, upper)
        if all(np.linalg.norm(p - q) >= spacing for q in points) and \
                all(np.linalg.norm(p - q) >= clear_radius for q in keep_clear):
            points.append(p)
            if len(points) == count:
                break
    return np.array(points).reshape(-1, 2)


def draw_forest(rng: np.random.Generator, index: int, folder: Path) -> dict[str, Any]:
    """Width 150–250 m, length 300 m, band 28–32 m; 14–28 trees of radius 2–4 m, 40 m tall (above the bounds:
    never overflown), at least 24 m apart, in y ∈ [40, 260] m."""
    width = float(rng.uniform(150, 250))
    start = [float(rng.uniform(0.3, 0.7) * width), 10.0, 30.0]
    target = [float(rng.uniform(0.3, 0.7) * width), 290.0, 30.0]
    trees = scatter(rng, int(rng.integers(14, 29)), np.array([0, 40]), np.array([width, 260]), 24.0,
                    [np.array(start[:2]), np.array(target[:2])], 20.0)
    obstacles = [{"center": [round(float(x), 2), round(float(y), 2), 0], "radius": round(float(rng.uniform(2, 4)), 2),
                  "height": 40} for x, y in trees]
    return _flat_site({"x": [0, round(width, 2)], "y": [0, 300], "z": [0, 40]}, start, target, (28, 32), obstacles, rng)


def _box(centre: np.ndarray, half: np.ndarray, angle: float) -> list[list[float]]:
    """The corners of a rectangle of half-sides ``half`` about ``centre``, turned by ``angle`` (counter-clockwise)."""
    c, s = np.cos(angle), np.sin(angle)
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    return np.round(centre + corners @ np.array([[c, s], [-s, c]]), 3).tolist()


def draw_city(rng: np.random.Generator, index: int, folder: Path) -> dict[str, Any]:
    """250 × 250 m, band 26–36 m, start and target near opposite corners; a street grid (blocks 25–40 m, streets
    12–20 m), each block built with probability 0.75: a rectangle 60–90 % of the block turned by up to 10°, either
    low (12–20 m: flown over) or a tower (45–60 m: flown around), one in three low."""
    size, block, street = 250.0, float(rng.uniform(25, 40)), float(rng.uniform(12, 20))
    start = [float(rng.uniform(10, 30)), float(rng.uniform(10, 30)), 31.0]
    target = [float(rng.uniform(220, 240)), float(rng.uniform(220, 240)), 31.0]
    pitch = block + street
    centres = np.arange(street + block / 2, size - block / 2, pitch)
    obstacles = []
    for cx in centres:
        for cy in centres:
            centre = np.array([cx, cy])
            if rng.random() > 0.75 or min(np.linalg.norm(centre - start[:2]), np.linalg.norm(centre - target[:2])) < pitch:
                continue
            half = 0.5 * block * rng.uniform(0.6, 0.9, size=2)
            top = float(rng.uniform(12, 20)) if rng.random() < 1 / 3 else float(rng.uniform(45, 60))
            obstacles.append({"polygon": _box(centre, half, float(rng.uniform(-0.17, 0.17))), "base": 0,
                              "top": round(top, 1)})
    return _flat_site({"x": [0, size], "y": [0, size], "z": [0, 60]}, start, target, (26, 36), obstacles, rng)


def draw_wall(rng: np.random.Generator, index: int, folder: Path) -> dict[str, Any]:
    """Width 160–240 m, band 28–32 m; one wall (length 150 m) or two (220 m) across the site, 4 m thick and 40 m
    tall, each with one or two gaps 14–30 m wide placed anywhere along it: the short paths press against the wall."""
    width = float(rng.uniform(160, 240))
    walls = int(rng.integers(1, 3))
    length = 150.0 if walls == 1 else 220.0
    start = [float(rng.uniform(0.2, 0.8) * width), 10.0, 30.0]
    target = [float(rng.uniform(0.2, 0.8) * width), length - 10.0, 30.0]
    obstacles = []
    for w in range(walls):
        y = length * (w + 1) / (walls + 1) + float(rng.uniform(-10, 10))
        gaps = sorted((float(rng.uniform(10, width - 40)), float(rng.uniform(14, 30))) for _ in range(rng.integers(1, 3)))
        edges, x = [], 0.0
        for left, gap in gaps:
            if left > x:
                edges.append((x, left))
            x = max(x, left + gap)
        edges.append((x, width))
        obstacles += [{"polygon": _box(np.array([(a + b) / 2, y]), np.array([(b - a) / 2, 2.0]), 0.0), "base": 0,
                       "top": 40} for a, b in edges if b - a > 1.0]
    return _flat_site({"x": [0, round(width, 2)], "y": [0, length], "z": [0, 40]}, start, target, (28, 32),
                      obstacles, rng)


SPSO_SITE = "christmas-island-spso"


def _threats(rng: np.random.Generator, start: np.ndarray, target: np.ndarray, count: int = 6) -> list[dict[str, Any]]:
    """``count`` threats of radius 70–80 px (unlimited height) strewn along start → target: at a uniform share
    0.15–0.85 of the way, offset sideways by N(0, 150 px), ≥ radius + 40 px from start and target."""
    direction = (target - start) / np.linalg.norm(target - start)
    side = np.array([-direction[1], direction[0]])
    out: list[dict[str, Any]] = []
    while len(out) < count:
        radius = float(rng.uniform(70, 80))
        centre = start + rng.uniform(0.15, 0.85) * (target - start) + rng.normal(0, 150) * side
        if min(np.linalg.norm(centre - start), np.linalg.norm(centre - target)) > radius + 40:
            out.append({"center": [round(float(centre[0]), 1), round(float(centre[1]), 1), 0], "radius": round(radius, 1),
                        "height": 100000})
    return out


def _terrain_site(base: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """``base`` (SPSO's site, perhaps on another DEM) with start and target drawn ≥ 60 % of the diagonal apart,
    50 px inside the bounds, and six threats between them."""
    (x0, x1), (y0, y1) = base["bounds"]["x"], base["bounds"]["y"]
    lower, upper = np.array([x0 + 50, y0 + 50]), np.array([x1 - 50, y1 - 50])
    while True:
        start, target = rng.uniform(lower, upper), rng.uniform(lower, upper)
        if np.linalg.norm(target - start) >= 0.6 * np.hypot(x1 - x0, y1 - y0):
            break
    start, target = np.round(start, 1), np.round(target, 1)
    return {**base, "start": [*start.tolist(), 150], "target": [*target.tolist(), 150],
            "obstacles": _threats(rng, start, target)}


def _spso_data() -> dict[str, Any]:
    data = dict(read_mapping(embedded_scenario_path(SPSO_SITE)))
    terrain = data["terrain"]
    data["terrain"] = {**terrain, "dem": str(embedded_scenario_path(SPSO_SITE).parent / terrain["dem"])}
    return data


def draw_christmas_island(rng: np.random.Generator, index: int, folder: Path) -> dict[str, Any]:
    """Instance 0: SPSO's own site; the others: start, target and threats drawn (:func:`_terrain_site`)."""
    return _spso_data() if index == 0 else _terrain_site(_spso_data(), rng)


DEM_SHAPE = (700, 800)  # rows, columns of a synthetic DEM (pixels)


def synthetic_heights(rng: np.random.Generator, shape: tuple[int, int] = DEM_SHAPE) -> np.ndarray:
    """A smooth random DEM ``shape`` (float32, metres): 20 m plus 5–9 Gaussian hills 40–220 m high with widths
    (σ) of 80–220 px, capped at 340 m (Christmas Island rises to 296 m; the hills' slopes are of its order: median
    0.3–0.6 m per pixel against its 0.32)."""
    rows, cols = shape
    v, u = np.mgrid[0:rows, 0:cols].astype(float)
    heights = np.full(shape, 20.0)
    for _ in range(int(rng.integers(4, 9))):
        cu, cv = rng.uniform(0, cols), rng.uniform(0, rows)
        su, sv = rng.uniform(80, 220, size=2)
        heights += rng.uniform(40, 180) * np.exp(-0.5 * (((u - cu) / su) ** 2 + ((v - cv) / sv) ** 2))
    return np.minimum(heights, 340.0).astype(np.float32)


def write_dem(path: Path, heights: np.ndarray) -> Path:
    """``heights`` as a GeoTIFF without a CRS (read with ``terrain.frame: pixels``), unless ``path`` exists."""
    if path.exists():
        return path
    import rasterio
    from rasterio.errors import NotGeoreferencedWarning

    from thetaplan.atomic import write_atomic

    def write(tmp: Path) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(tmp, "w", driver="GTiff", height=heights.shape[0], width=heights.shape[1], count=1,
                               dtype="float32") as dem:
                dem.write(heights, 1)

    return write_atomic(path, write)


def draw_synthetic_terrain(rng: np.random.Generator, index: int, folder: Path) -> dict[str, Any]:
    """SPSO's setting (:func:`_terrain_site`) on a DEM of its own (:func:`synthetic_heights`), written to
    ``folder``."""
    rows, cols = DEM_SHAPE
    dem = write_dem(folder / f"synthetic-terrain-{index:03d}-g{GENERATOR}-{int(rng.integers(1 << 30))}.tif",
                    synthetic_heights(rng))
    base = {**_spso_data(), "bounds": {"x": [1, cols], "y": [1, rows], "z": [0, 600]},
            "terrain": {**_spso_data()["terrain"], "dem": str(dem.resolve())}}
    return _terrain_site(base, rng)


for _family in (
    Family("forest", "dense forest: 14–28 tall trees (cylinders), formations of 1–5 UAVs", draw_forest),
    Family("city", "city blocks: a street grid of prisms, low ones and towers, formations of 1–5 UAVs", draw_city),
    Family("wall", "one or two walls (prisms) with one or two gaps each, formations of 1–5 UAVs", draw_wall),
    Family("christmas-island", "SPSO's Christmas Island DEM, its cost; start, target and 6 threats drawn "
           "(instance 0: christmas-island-spso)", draw_christmas_island),
    Family("synthetic-terrain", "SPSO's setting on a smooth random DEM (Gaussian hills), start, target and 6 "
           "threats drawn", draw_synthetic_terrain),
):
    register_family(_family)
