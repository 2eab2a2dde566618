"""A synthetic city: polygon buildings read from a GeoJSON file, a formation of many UAVs (issue 13, item 5).

Prints, for the default planner budget on one core after a warm-up run (numba compiled, files cached):
the time to load the scenario (GeoJSON import and projection), the optimiser's time, how both grow with the number
of buildings and of UAVs (side by side, as ratios to the smallest size), and the peak resident memory of one
``thetaplan plan`` child process at the full size. Goal: under 2 s warm at 300 buildings and 10 UAVs, linear
growth, under 1 GiB.

The site is built as a user would bring it: footprints in lon/lat in a GeoJSON file with a ``height`` property
(some with ``building:levels`` instead), imported by ``obstacles_from``. The terrain is flat; ``--extra`` merges a
YAML mapping into every scenario, which is where a DEM goes once terrain lands (e.g.
``--extra '{terrain: {dem: city.tif}}'``, the file covering the 1 km square) — the rest of the script is unchanged.

Run: PYTHONPATH=src python benchmarks/city.py [--buildings 300 --uavs 10 --out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from thetaplan.geodesy import LocalFrame
from thetaplan.planner import plan
from thetaplan.scenario import Origin, load_scenario

ORIGIN = {"lat": -33.87, "lon": 151.2, "alt": 0.0}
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


def city(buildings: int, uavs: int, folder: Path, extra: dict, seed: int = 0) -> Path:
    """Write ``buildings.geojson`` and ``city.yaml`` into ``folder``; return the scenario's path."""
    rng = np.random.default_rng(seed)
    start, target = np.array([25.0, 25.0, 30.0]), np.array([975.0, 975.0, 30.0])
    cells = [(i, j) for i in range(int(SIDE // CELL)) for j in range(int(SIDE // CELL)) if 0 < i + j < 37]
    chosen = rng.choice(len(cells), size=buildings, replace=False)
    frame = LocalFrame(Origin(**ORIGIN), "NEU")
    features = []
    for n in chosen:
        ring = footprint(rng, (np.array(cells[n]) + 0.5) * CELL)
        geo = frame.to_geodetic(np.c_[ring, np.zeros(len(ring))])[:, [1, 0]]
        tall = rng.random() < TALL
        if tall or rng.random() < 0.5:
            props = {"height": round(float(rng.uniform(30, 80) if tall else rng.uniform(6, 18)), 1)}
        else:
            props = {"building:levels": int(rng.integers(2, 7))}  # 6-18 m at 3 m a storey
        features.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [geo.tolist()]},
                         "properties": props})
    (folder / "buildings.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    offsets = [[3.0 * (k % 5) - 6.0, 3.0 * (k // 5) - 1.5 * ((uavs - 1) // 5), 0.0] for k in range(uavs)]
    data = {
        "name": f"city-{buildings}-{uavs}", "origin": ORIGIN, "axes": "NEU",
        "bounds": {"x": [0, SIDE], "y": [0, SIDE], "z": [0, 100]}, "start": start.tolist(),
        "target": target.tolist(), "altitude": {"min": 25, "max": 35},
        "formation": {"offsets": offsets, "uav_radius": 0.5},
        "obstacles_from": [{"file": "buildings.geojson", "height": "height", "levels_property": "building:levels",
                            "storey_height": 3.0}],
        "planner": PLANNER,
        **extra,
    }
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
    result = plan(scenario, seed=0)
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
    ap.add_argument("--out", type=Path, default=None, help="folder for the generated files (default: a temp dir)")
    ap.add_argument("--extra", default="{}", help="YAML mapping merged into every scenario (e.g. terrain)")
    a = ap.parse_args()
    extra = yaml.safe_load(a.extra) or {}
    with tempfile.TemporaryDirectory() as tmp:
        root = a.out or Path(tmp)

        def run(buildings: int, uavs: int) -> tuple[float, float, bool]:
            folder = root / f"city-{buildings}-{uavs}"
            folder.mkdir(parents=True, exist_ok=True)
            return timed(city(buildings, uavs, folder, extra))

        run(a.buildings // 4, 3)  # warm-up: compiles the kernels
        load, opt, ok = run(a.buildings, a.uavs)
        print(f"city: {a.buildings} buildings, {a.uavs} UAVs, default budget (100 × 300), {PLANNER}, warm, CPU "
              f"seconds (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
        print(f"  load (GeoJSON import + projection) {load:.3f} s, plan (optimiser + certificate) {opt:.3f} s "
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
