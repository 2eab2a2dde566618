"""A large scenario (300 obstacles, 30 waypoints, 400 particles) plans with bounded memory and reports progress.

The full-size case (1,000 obstacles, 50 waypoints, 2,000 particles) is `benchmarks/large_input.py`; numbers in
docs/errors.md.
"""

from __future__ import annotations

import sys
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
from large_input import large_scenario  # noqa: E402

from thetaplan.diagnose import diagnose  # noqa: E402
from thetaplan.planner import plan  # noqa: E402
from thetaplan.site.load import parse_scenario  # noqa: E402

PEAK_LIMIT = 400 * 2**20  # bytes; unchunked, the violation's (particles, segments, obstacles, 3) array alone is 714 MiB


def test_a_large_scenario_plans_in_bounded_memory_with_progress():
    scenario = parse_scenario(large_scenario(300), "large")
    assert diagnose(scenario) == []
    seen = []
    tracemalloc.start()
    try:
        result = plan(scenario, particles=400, waypoints=30, iterations=2, seed=0,
                      progress=lambda k, best: seen.append((k, best)))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert [k for k, _ in seen] == [1, 2]
    assert all(np.isfinite(best) for _, best in seen)
    assert result.centroid.shape == (32, 3) and result.evaluations == 800
    assert peak < PEAK_LIMIT, f"peak {peak / 2**20:.0f} MiB: is the swarm still evaluated in chunks?"
