"""The graph stage's goals (issue 15), measured on held-out seeds: the default against theta-pso, side by side.

    python benchmarks/corridors.py [--seeds 30] [--root 2000] [--sites bridge,forest,wall,urban]

Per site and seed, like ``thetaplan plan --seed S``: whether the plan is collision-free (the certificate) and whether
the default fell back to a corridor path, its length against the best known (``BEST_KNOWN``, from
benchmarks/best_known.py), the gap to the lower bound it reports, the evaluations until its best cost is within 1 % of
the best final cost of any run of the site here (``thetaplan compare``'s yardstick, :func:`thetaplan.report.yardstick`),
and the time of the graph stage (bound and seeds, :func:`thetaplan.corridors.find_corridors`) against the whole
plan's, measured one after the other. Seeds
``root .. root + seeds − 1`` are held out: theta-pso's defaults were chosen on seeds 0-9 and the graph stage's on
1000-1002. Writes
benchmarks/results/corridors.json and .md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from common import scenario_by_name
from thetaplan.corridors import find_corridors
from thetaplan.planner import PlannerSettings, build_problem, plan
from thetaplan.report import iterations_to_reach, yardstick

RESULTS = Path(__file__).parent / "results"
# length m of the best path known: benchmarks/best_known.py (bridge: 10 restarts from the line, 150,000 evaluations
# each, docs/tuning.md; the others: --from-corridors --restarts 2 --evaluations 30000, 2026-12-15)
BEST_KNOWN = {"bridge": 110.242, "forest": 286.215, "wall": 203.538, "urban": 303.309}
ALGORITHMS = ("graph+theta-pso+cma-polish", "theta-pso")


def one_run(scenario, algorithm: str, seed: int) -> dict:
    """One plan; its length, cost, verdict, fallback, gap, best cost per iteration and times."""
    settings = PlannerSettings.resolve(scenario, algorithm=algorithm, seed=seed)
    t0 = time.perf_counter()
    find_corridors(build_problem(scenario, settings))
    graph_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = plan(scenario, settings, mission=None)
    plan_s = time.perf_counter() - t0
    bound = result.extra["bound"]
    return {
        "seed": seed, "length": result.cost["length"], "cost": result.cost["total"], "feasible": result.feasible,
        "fallback": result.status == "corridor-fallback", "bound": bound["length"], "gap": bound["gap"],
        "history": result.history, "particles": settings.particles, "graph_s": graph_s, "plan_s": plan_s,
    }


def add_reach(rows: list[dict], best_cost: float) -> None:
    """Each row's evaluations until its best cost is within 1 % of ``best_cost`` (None: never); drops the history."""
    for r in rows:
        reach = iterations_to_reach(r.pop("history"), yardstick(best_cost))
        r["evaluations_to_1pct"] = None if reach is None else reach * r.pop("particles")


def summary(site: str, algorithm: str, rows: list[dict]) -> dict:
    best_length = BEST_KNOWN[site]
    length = np.array([r["length"] for r in rows])
    gaps = [r["gap"] for r in rows if r["gap"] is not None]
    reach = [r["evaluations_to_1pct"] for r in rows]
    return {
        "site": site, "algorithm": algorithm, "runs": len(rows),
        "collision_free": sum(r["feasible"] for r in rows), "fallbacks": sum(r["fallback"] for r in rows),
        "median_length": float(np.median(length)), "best_length": float(length.min()),
        "median_over_best_known": float(np.median(length) / best_length - 1),
        "bound": rows[0]["bound"], "covered": len(gaps), "median_gap": float(np.median(gaps)) if gaps else None,
        "max_gap": float(max(gaps)) if gaps else None,
        "median_evaluations_to_1pct": float(np.median([np.inf if r is None else r for r in reach])),
        "graph_share": float(np.median([r["graph_s"] for r in rows]) / np.median([r["plan_s"] for r in rows])),
        "median_plan_s": float(np.median([r["plan_s"] for r in rows])),
    }


def markdown(summaries: list[dict]) -> str:
    head = ("| site | algorithm | collision-free | fallbacks | median length m | vs best known | bound m | gap median "
            "(max) | evals to 1 % | graph share |\n|---|---|---|---|---|---|---|---|---|---|\n")
    rows = []
    for s in summaries:
        gap = "—" if s["median_gap"] is None else f"{100 * s['median_gap']:.2f} % ({100 * s['max_gap']:.2f} %)"
        gap += "" if s["covered"] == s["runs"] else f", {s['covered']}/{s['runs']} covered"
        rows.append(f"| {s['site']} | {s['algorithm']} | {s['collision_free']}/{s['runs']} | {s['fallbacks']} | "
                    f"{s['median_length']:.2f} | {100 * s['median_over_best_known']:+.2f} % | {s['bound']:.2f} | "
                    f"{gap} | {s['median_evaluations_to_1pct']:.0f} | {100 * s['graph_share']:.1f} % |")
    return head + "\n".join(rows) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--root", type=int, default=2000)
    ap.add_argument("--sites", default="bridge,forest,wall,urban")
    args = ap.parse_args()
    summaries, runs = [], {}
    for site in args.sites.split(","):
        scenario = scenario_by_name(site)
        plan(scenario, iterations=2, mission=None)  # warm-up: numba, imports
        by_algorithm = {a: [one_run(scenario, a, args.root + i) for i in range(args.seeds)] for a in ALGORITHMS}
        best_cost = min(r["cost"] for rows in by_algorithm.values() for r in rows)
        for algorithm, rows in by_algorithm.items():
            add_reach(rows, best_cost)
            runs[f"{site}/{algorithm}"] = rows
            summaries.append(summary(site, algorithm, rows))
            print(markdown(summaries[-1:]).splitlines()[-1], flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "corridors.json").write_text(json.dumps({"summaries": summaries, "runs": runs}, indent=1) + "\n")
    (RESULTS / "corridors.md").write_text(markdown(summaries))
    print(markdown(summaries))


if __name__ == "__main__":
    main()
