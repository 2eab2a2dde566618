"""A synthetic city: polygon buildings read from a GeoJSON file, a formation of many UAVs (issue 13, item 5).

Prints, for the default planner budget on one core after a warm-up run (numba compiled, files cached):
the time to load the scenario (GeoJSON import and projection), the optimiser's time, how both grow with the number
of buildings and of UAVs (side by side, as ratios to the smallest size), and the peak resident memory of one
``thetaplan plan`` child process at the full size. Goal: under 2 s warm at 300 buildings and 10 UAVs, linear
growth, under 1 GiB.

The site is built as a user would bring it: footprints in a GeoJSON file with a ``height`` property (some with
``building:levels`` instead), imported by ``obstacles_from``. On flat ground (``--dem 0``) the footprints are in
lon/lat; with ``--dem N`` (default 1000: the issue's 1000 × 1000 DEM, 1 m cells) the script also writes a GeoTIFF of
smooth hills (0-40 m) in UTM, the footprints in the DEM's UTM metres (the GeoJSON ``crs`` member), the buildings
stand on the ground (``base: ground``) and the band is above the ground. ``--extra`` merges a YAML mapping into
every scenario (e.g. ``--extra '{planner: {violation: paper}}'``).

Run: PYTHONPATH=src python benchmarks/city.py [--buildings 300 --uavs 10 --out DIR]; the sites and plans go to
DIR/city/ (default ./benchmark-results/city/, ignored by git).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml
from pyproj import Transformer

from common import add_out_option
from thetaplan.planner import plan
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.load import load_scenario
from thetaplan.site.schema import Origin

ORIGIN = {"lat": -33.87, "lon": 151.2, "alt": 0.0}
UTM = "EPSG:32756"  # UTM zone 56 south, the origin's
SIDE = 1000.0  # metres
CELL = 50.0  # one building per cell of a 20 × 20 grid, streets between
# A dense city needs these (docs/sites.md): J2 is a mean over K obstacles, so with 300 buildings one building entered
# weighs 1/300 of what it does on a one-obstacle site and the default penalty lets paths through; and the paper's
# zones about towers (r_F = 6.3 m for 10 UAVs) nearly close 25 m streets at the band's altitude.
PLANNER = {"violation": "exact", "constraint": "feasibility-first"}
TALL = 0.3  # share of towers (30-80 m, above the 25-35 m band); the rest are 6-18 m, flown over


def footprint(rng: np.random.Generator, centre: np.ndarray) -> np.ndarray:
    """A rotated rectangle or L-shape of 10–25 m about ``centre``: its closed ring ``(M + 1, 2)``."""
    w, d = rng.uniform(10, 25, 2)
    if rng.random() < 0.3:  # an L: the rectangle without one quarter
        ring = np.array([[0, 0], [w, 0], [w, d / 2], [w / 2, d / 2], [w / 2, d], [0, d]]) - [w / 2, d / 2]
    else:
        ring = np.array([[0, 0], [w, 0], [w, d], [0, d]]) - [w / 2, d / 2]
    a = rng.uniform(0, np.pi)
    turned = ring @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]) + centre
    return np.vstack([turned, turned[:1]])


def hills(cells: int) -> np.ndarray:
    """A smooth terrain of ``cells`` × ``cells`` samples over the square, 0-40 m (rows from the north)."""
    t = (np.arange(cells) + 0.5) / cells * SIDE
    north, east = np.meshgrid(t[::-1], t, indexing="ij")
    return 20.0 + 20.0 * np.sin(2 * np.pi * east / 800.0) * np.cos(2 * np.pi * north / 600.0)


def write_dem(path: Path, heights: np.ndarray, east0: float, north0: float) -> None:
    """``heights`` as a GeoTIFF in ``UTM`` whose lower-left corner is (east0, north0)."""
    import rasterio
    from rasterio.transform import from_origin

    pixel = SIDE / heights.shape[0]
    with rasterio.open(path, "w", driver="GTiff", height=heights.shape[0], width=heights.shape[1], count=1,
                       dtype="float32", crs=UTM, transform=from_origin(east0, north0 + SIDE, pixel, pixel)) as dst:
        dst.write(heights.astype(np.float32), 1)


def city(buildings: int, uavs: int, folder: Path, extra: dict, dem_cells: int = 0, seed: int = 0) -> Path:
    """Write ``buildings.geojson`` (and with ``dem_cells`` a DEM ``ground.tif``) and ``city.yaml`` into ``folder``;
    return the scenario's path. Without a DEM the footprints are in lon/lat; with one, in the DEM's UTM metres
    (the GeoJSON ``crs`` member), standing on the ground (``base: ground``) with the band above the ground."""
    rng = np.random.default_rng(seed)
    start, target = np.array([25.0, 25.0, 30.0]), np.array([975.0, 975.0, 30.0])
    cells = [(i, j) for i in range(int(SIDE // CELL)) for j in range(int(SIDE // CELL)) if 0 < i + j < 37]
    chosen = rng.choice(len(cells), size=buildings, replace=False)
    frame = LocalFrame(Origin(**ORIGIN), "NEU")
    east0, north0 = Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(ORIGIN["lon"], ORIGIN["lat"])
    features = []
    for n in chosen:
        ring = footprint(rng, (np.array(cells[n]) + 0.5) * CELL)  # local x north, y east
        if dem_cells:
            geo = np.c_[east0 + ring[:, 1], north0 + ring[:, 0]]
        else:
            geo = frame.to_geodetic(np.c_[ring, np.zeros(len(ring))])[:, [1, 0]]
        tall = rng.random() < TALL
        if tall or rng.random() < 0.5:
            props = {"height": round(float(rng.uniform(30, 80) if tall else rng.uniform(6, 18)), 1)}
        else:
            props = {"building:levels": int(rng.integers(2, 7))}  # 6-18 m at 3 m a storey
        features.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [geo.tolist()]},
                         "properties": props})
    doc = {"type": "FeatureCollection", "features": features}
    if dem_cells:
        doc["crs"] = {"type": "name", "properties": {"name": UTM}}
        write_dem(folder / "ground.tif", hills(dem_cells), east0, north0)
    (folder / "buildings.geojson").write_text(json.dumps(doc))
    offsets = [[3.0 * (k % 5) - 6.0, 3.0 * (k // 5) - 1.5 * ((uavs - 1) // 5), 0.0] for k in range(uavs)]
    data = {
        "name": f"city-{buildings}-{uavs}", "origin": ORIGIN, "axes": "NEU",
        "bounds": {"x": [0, SIDE], "y": [0, SIDE], "z": [0, 200 if dem_cells else 100]}, "start": start.tolist(),
        "target": target.tolist(), "altitude": {"min": 25, "max": 35},
        "formation": {"offsets": offsets, "uav_radius": 0.5},
        "obstacles_from": [{"file": "buildings.geojson", "height": "height", "levels_property": "building:levels",
                            "storey_height": 3.0, "base": "ground" if dem_cells else 0.0}],
        "planner": PLANNER,
        **extra,
    }
    if dem_cells:
        data["terrain"] = {"dem": "ground.tif"}
        data["altitude"]["reference"] = "ground"
    path = folder / "city.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def timed(path: Path) -> tuple[float, float, bool]:
    """Load time, optimiser time and feasibility of one default plan of ``path`` (seed 0). Times are the
    process's CPU seconds (``time.process_time``): on a shared machine wall time measures the other jobs too."""
    t0 = time.process_time()
    scenario = load_scenario(path)
    loaded = time.process_time() - t0
    t0 = time.process_time()
    result = plan(scenario, seed=0, mission=None)
    return loaded, time.process_time() - t0, result.feasible


def peak_rss(path: Path, out: Path) -> float:
    """Peak resident memory (MiB) of one ``thetaplan plan`` child process."""
    done = subprocess.run([sys.executable, "-m", "thetaplan", "plan", str(path), "-o", str(out / "plan.json")],
                          capture_output=True, text=True)
    if done.returncode not in (0, 3):
        sys.exit(done.stderr)
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--buildings", type=int, default=300)
    ap.add_argument("--uavs", type=int, default=10)
    add_out_option(ap)  # the generated sites and plans go to OUT/city/, never the working directory
    ap.add_argument("--dem", type=int, default=1000, help="DEM samples along each side (0: flat ground)")
    ap.add_argument("--extra", default="{}", help="YAML mapping merged into every scenario")
    a = ap.parse_args()
    extra = yaml.safe_load(a.extra) or {}
    root = a.out / "city"

    def run(buildings: int, uavs: int) -> tuple[float, float, bool]:
        folder = root / f"city-{buildings}-{uavs}"
        folder.mkdir(parents=True, exist_ok=True)
        return timed(city(buildings, uavs, folder, extra, a.dem))

    run(a.buildings // 4, 3)  # warm-up: compiles the kernels
    load, opt, ok = run(a.buildings, a.uavs)
    ground = f"a {a.dem} × {a.dem} DEM" if a.dem else "flat ground"
    print(f"city: {a.buildings} buildings on {ground}, {a.uavs} UAVs, default budget (100 × 300), {PLANNER}, warm, CPU "
          f"seconds (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    print(f"  load (DEM, GeoJSON import + projection) {load:.3f} s, plan (optimiser + certificate) {opt:.3f} s "
          f"(goal < 2 s), {'collision-free' if ok else 'NOT collision-free'}")
    print("  growth in buildings (UAVs fixed):")
    sizes = [a.buildings // 4, a.buildings // 2, a.buildings]
    rows = [run(b, a.uavs) for b in sizes]
    for b, (ld, t, f) in zip(sizes, rows):
        print(f"    {b:5d} buildings: load {ld:.3f} s, plan {t:.3f} s = {t / rows[0][1]:.2f}× "
              f"(buildings {b / sizes[0]:.0f}×){'' if f else ', colliding'}")
    print("  growth in UAVs (buildings fixed):")
    counts = [max(2, a.uavs // 4), max(2, a.uavs // 2), a.uavs]
    rows = [run(a.buildings, u) for u in counts]
    for u, (ld, t, f) in zip(counts, rows):
        print(f"    {u:5d} UAVs:      plan {t:.3f} s = {t / rows[0][1]:.2f}×{'' if f else ', colliding'}")
    rss = peak_rss(root / f"city-{a.buildings}-{a.uavs}" / "city.yaml", root)
    print(f"  peak RSS of `thetaplan plan` (one child process, cold): {rss:.0f} MiB (goal < 1024 MiB)")


if __name__ == "__main__":
    main()
