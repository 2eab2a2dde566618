"""The numbers README.md quotes, and its figure: the README's five-minute tour, run on the embedded bridge.

Run: PYTHONPATH=src python benchmarks/readme_numbers.py [--out DIR] [--figure docs/figures/readme-bridge.png]

Every command of the tour is run as a user would type it (default settings, seed 0), in DIR/readme/ (default
./benchmark-results/readme/); the script prints the lines the README quotes. With ``--figure`` it also copies the
plan's 3-D scene there (the README's figure).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

from common import add_out_option

TOUR = [
    ["init"],
    ["validate", "site.yaml"],
    ["plan", "site.yaml", "--json"],
    ["export", "plan.json", "--out", "mission/"],
    ["show", "plan.json", "--out", "figures/", "--html", "plan.html"],
    ["simulate", "plan.json", "--out", "flight/"],
]


def thetaplan(args: list[str], cwd: Path) -> str:
    """Run one command of the tour; its stdout (exit on a failure)."""
    done = subprocess.run([sys.executable, "-m", "thetaplan", *args], cwd=cwd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"thetaplan {' '.join(args)}: exit {done.returncode}\n{done.stderr}")
    return done.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_option(ap)
    ap.add_argument("--figure", type=Path, default=None, help="copy the plan's 3-D scene here (the README's figure)")
    a = ap.parse_args()
    folder = a.out / "readme"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    outputs = {args[0]: thetaplan(args, folder) for args in TOUR}
    made = json.loads(outputs["plan"])
    flight = json.loads((folder / "flight" / "metrics.json").read_text())
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip() or "unknown"
    print(f"measured at commit {commit} with `thetaplan plan site.yaml` (the bridge, default settings, seed 0):")
    print(f"  length {made['cost']['length']:.2f} m, {made['bound']['summary']}")
    print(f"  clearance {made['clearance']:.2f} m (need ≥ {made['uav_radius']:g} m), collision-free: {made['feasible']}")
    mission = made["mission"]
    print(f"  mission: end {mission['end']}, {max(mission['durations_s']):.1f} s take-off to landing at "
          f"{mission['speed']:g} m/s, certified: {mission['certified']}")
    print(f"  optimiser {made['elapsed_s']:.2f} s, {made['wall_s']:.2f} s in all")
    print(f"  simulate: {flight['flight_time']:.1f} s take-off to landing, tracking error RMS ≤ "
          f"{flight['max_rms_tracking_error']:.2f} m, closest UAVs {flight['min_inter_uav_distance']:.2f} m, "
          f"collision-free: {flight['collision_free']}")
    if a.figure is not None:
        shutil.copyfile(folder / "figures" / "bridge-scene3d.png", a.figure)
        print(f"  figure: {a.figure}")


if __name__ == "__main__":
    main()
