"""Record the centroid paths that tests/test_mission_rebuild.py exports (default planner, seeded): run
``PYTHONPATH=src python tests/record_plans.py`` to refresh tests/data/recorded_plans.json after a planner change."""

from __future__ import annotations

import json
from pathlib import Path

from thetaplan.planner import plan
from thetaplan.site.load import load_scenario

HERE = Path(__file__).parent
SCENARIOS = HERE.parent / "benchmarks" / "scenarios"
CASES = [("bridge", seed) for seed in range(10)] + [(p.stem, 0) for p in sorted(SCENARIOS.glob("*.yaml"))]


def scenario_path(name: str) -> Path | None:
    return None if name == "bridge" else SCENARIOS / f"{name}.yaml"


def main() -> None:
    records = []
    for name, seed in CASES:
        made = plan(load_scenario(scenario_path(name)), seed=seed, restarts=3 if name != "bridge" else 1)
        assert made.feasible, (name, seed)
        records.append({"scenario": name, "seed": seed, "centroid": made.centroid.round(6).tolist()})
        print(name, seed, made.cost["length"])
    (HERE / "data" / "recorded_plans.json").write_text(json.dumps(records, indent=0) + "\n")


if __name__ == "__main__":
    main()
