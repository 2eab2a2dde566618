"""Large inputs: 1,000 obstacles, 50 waypoints, 2,000 particles through `thetaplan plan` (2 iterations).

Prints the peak resident memory of the planning process next to that of a tiny run of the same command (so the
ratio, not the absolute number, is what to compare across machines), and the size one unchunked violation array
would have. Run: PYTHONPATH=src python benchmarks/large_input.py [--obstacles 1000 --waypoints 50 --particles 2000]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml


def large_scenario(obstacles: int, seed: int = 0) -> dict:
    """A 1 km square with ``obstacles`` random cylinders, none within 30 m of the start or the target."""
    rng = np.random.default_rng(seed)
    start, target = np.array([50.0, 50.0, 30.0]), np.array([950.0, 950.0, 30.0])
    out = []
    while len(out) < obstacles:
        c = rng.uniform(0, 1000, 2)
        if min(np.linalg.norm(c - start[:2]), np.linalg.norm(c - target[:2])) > 30:
            out.append({"center": [float(c[0]), float(c[1]), 0.0], "radius": float(rng.uniform(2, 6)),
                        "height": float(rng.uniform(10, 60))})
    return {
        "name": f"large-{obstacles}", "bounds": {"x": [0, 1000], "y": [0, 1000], "z": [0, 60]},
        "start": start.tolist(), "target": target.tolist(), "altitude": {"min": 25, "max": 35},
        "formation": {"offsets": [[0, 0, 2], [3, 0, -1], [-3, 0, -1]], "uav_radius": 0.5}, "obstacles": out,
    }


def run(scenario: Path, out: Path, particles: int, waypoints: int, iterations: int) -> tuple[float, float, int]:
    """Peak RSS (MiB) and wall time of one `thetaplan plan` child process, and its exit status."""
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "thetaplan", "plan", str(scenario), "-o", str(out), "--particles", str(particles),
         "--waypoints", str(waypoints), "--iterations", str(iterations)], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 3):
        sys.exit(done.stderr)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # the largest child so far, KiB → MiB
    return peak, wall, done.returncode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--obstacles", type=int, default=1000)
    parser.add_argument("--waypoints", type=int, default=50)
    parser.add_argument("--particles", type=int, default=2000)
    parser.add_argument("--iterations", type=int, default=2)
    a = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        scenario = Path(folder) / "large.yaml"
        scenario.write_text(yaml.safe_dump(large_scenario(a.obstacles)))
        tiny, tiny_wall, _ = run(scenario, Path(folder) / "tiny.json", 4, 2, 1)
        big, big_wall, status = run(scenario, Path(folder) / "large.json", a.particles, a.waypoints, a.iterations)
    segments = (a.waypoints + 1) * 8
    unchunked = a.particles * segments * a.obstacles * 8 / 2**20
    print(f"{a.obstacles} obstacles, {a.waypoints} waypoints, {a.particles} particles, {a.iterations} iterations "
          f"(exit {status})")
    print(f"peak RSS: tiny run {tiny:.0f} MiB ({tiny_wall:.1f} s), large run {big:.0f} MiB ({big_wall:.1f} s): "
          f"ratio {big / tiny:.2f}")
    print(f"one unchunked (particles x segments x obstacles) float array would take {unchunked:,.0f} MiB")


if __name__ == "__main__":
    main()
