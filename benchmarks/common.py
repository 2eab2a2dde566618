"""Shared by the benchmark scripts: one seeded planner run → a row of numbers, and summaries over seeds."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

from thetaplan.certificate import certify
from thetaplan.formation import uav_paths
from thetaplan.corridors import find_corridors
from thetaplan.optimizers import get_algorithm
from thetaplan.pipelines import get_pipeline
from thetaplan.planner import PlannerSettings, build_problem, run_seed
from thetaplan.site.load import load_scenario
from thetaplan.site.schema import Scenario

SCENARIOS = Path(__file__).parent / "scenarios"
PUBLISHED = Path(__file__).resolve().parent / "results"  # tracked: the numbers the docs quote
DEFAULT_OUT = Path("benchmark-results")  # in the working directory, ignored by git


def add_out_option(parser: argparse.ArgumentParser) -> None:
    """``--out DIR``: where a script writes its results. The tracked ``benchmarks/results/`` changes only when it is
    named here, by someone who means to publish new numbers."""
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"folder for the results (default ./{DEFAULT_OUT}/; {PUBLISHED} to publish)")


def scenario_by_name(name: str) -> Scenario:
    """``bridge`` (the embedded site) or a file ``benchmarks/scenarios/<name>.yaml``."""
    return load_scenario(None if name == "bridge" else SCENARIOS / f"{name}.yaml")


def run_one(
    scenario: Scenario, algorithm: str, seed: int, params: dict[str, Any] | None = None,
    init: str | None = None, problem_attrs: dict[str, Any] | None = None, **settings: Any,
) -> dict[str, Any]:
    """One run of the registered pipeline, as ``thetaplan plan`` makes it (same seed → same optimised path; the
    corridor fallback and the missions left out), with optional overrides.

    Returns final cost, centroid length, J2, whether the exact certificate passes, and the pipeline's wall time
    (the graph stage's corridors included when it has one).
    """
    st = PlannerSettings.resolve(scenario, algorithm=algorithm, seed=seed, init=init, **settings)
    if params:
        st = dataclasses.replace(st, params=get_algorithm(algorithm).make_params(params))
    problem = build_problem(scenario, st)
    for key, value in (problem_attrs or {}).items():  # init_spread, init_jitter, init_modes
        setattr(problem, key, value)
    pipeline = get_pipeline(algorithm)
    t0 = time.perf_counter()
    corridors = find_corridors(problem) if pipeline.seeds is not None else None
    result = pipeline.run(problem, st, st.seed, corridors)
    elapsed = time.perf_counter() - t0
    terms = problem.terms(result.x[None])
    centroid = problem.nodes(result.x[None])[0]
    cert = certify(uav_paths(centroid, scenario.offsets, scenario.formation.orientation), scenario)
    return {
        "algorithm": algorithm, "seed": seed, "cost": float(result.fun), "length": float(terms.length[0]),
        "violation": float(terms.violation[0]), "feasible": bool(cert.feasible), "evaluations": result.nfev,
        "elapsed_s": elapsed,
    }


def summarize(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Median / IQR of cost and length, collision-free share and median wall time over rows of one setting."""
    cost = np.array([r["cost"] for r in rows])
    length = np.array([r["length"] for r in rows])
    q = lambda a: np.percentile(a, [25, 50, 75])  # noqa: E731
    c25, c50, c75 = q(cost)
    l25, l50, l75 = q(length)
    return {
        "runs": len(rows), "cost_median": c50, "cost_iqr": c75 - c25, "length_median": l50, "length_iqr": l75 - l25,
        "length_q1": l25, "length_q3": l75, "length_min": float(length.min()),
        "feasible_rate": float(np.mean([r["feasible"] for r in rows])),
        "elapsed_median_s": float(np.median([r["elapsed_s"] for r in rows])),
    }


def fmt(summary: dict[str, float]) -> str:
    return (f"L med {summary['length_median']:7.2f} IQR {summary['length_iqr']:6.2f} min {summary['length_min']:7.2f} "
            f"| cost med {summary['cost_median']:8.2f} | feasible {summary['feasible_rate']:5.0%} "
            f"| {summary['elapsed_median_s']:.2f} s")


def spawn_seeds(base: int, runs: int) -> list[int]:
    """``runs`` independent integer seeds spawned from one SeedSequence (the same list for every algorithm, so
    run i of every algorithm starts from the same initial population)."""
    return [run_seed(s) for s in np.random.SeedSequence(base).spawn(runs)]


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def machine() -> str:
    """One line naming the machine, Python and NumPy, and the UTC date."""
    import datetime
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, NumPy {np.__version__}, {date}")
