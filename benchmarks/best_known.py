"""Our own best-known centroid length for a scenario: many long CMA-ES runs restarted from the start–target line.

    python benchmarks/best_known.py [SCENARIO] [--restarts 12] [--evaluations 120000] [--seed 0] [--from-corridors]

Each restart: CMA-ES (pycma) in box-normalised coordinates, mean at the line initialisation's centre, σ0 = 0.1,
then a second CMA-ES with σ0 = 0.005 from its best point (the polish). Prints every restart and the best.
``--from-corridors``: the restarts start instead from the graph's corridor paths in turn (thetaplan.corridors), with
σ0 = 0.01 — a search in each corridor rather than from the line.
"""

from __future__ import annotations

import argparse

import cma
import numpy as np

from thetaplan.corridors import find_corridors
from thetaplan.encoding import nodes_to_particles
from thetaplan.planner import PlannerSettings, build_problem
from thetaplan.site.load import load_scenario


def cma_run(problem, x0_unit: np.ndarray, sigma0: float, evaluations: int, seed: int) -> tuple[np.ndarray, float]:
    """One CMA-ES run in unit coordinates; returns (best x in the box, its fitness)."""
    span = problem.upper - problem.lower
    es = cma.CMAEvolutionStrategy(x0_unit, sigma0, {
        "bounds": [0.0, 1.0], "maxfevals": evaluations, "seed": seed, "verbose": -9, "tolfun": 1e-11, "tolx": 1e-12,
    })
    while not es.stop():
        u = np.array(es.ask())
        es.tell(list(u), list(problem(problem.lower + u * span)))
    u = np.asarray(es.result.xbest)
    return problem.lower + u * span, float(es.result.fbest)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?")
    ap.add_argument("--restarts", type=int, default=12)
    ap.add_argument("--evaluations", type=int, default=120_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from-corridors", action="store_true")
    args = ap.parse_args()
    scenario = load_scenario(args.scenario)
    problem = build_problem(scenario, PlannerSettings.resolve(scenario))
    span = problem.upper - problem.lower
    t = np.arange(1, problem.waypoints + 1) / (problem.waypoints + 1)
    line = (problem.start[:, None] + (problem.target - problem.start)[:, None] * t).reshape(-1)
    x0 = np.clip((line - problem.lower) / span, 0.0, 1.0)
    best = (None, np.inf, np.inf)
    seeds = np.random.SeedSequence(args.seed).generate_state(args.restarts)
    starts = [x0] * args.restarts
    if args.from_corridors:
        paths = nodes_to_particles(np.array(find_corridors(problem).seeds))
        starts = [np.clip((paths[i % len(paths)] - problem.lower) / span, 0.0, 1.0) for i in range(args.restarts)]
    for i, seed in enumerate(seeds):
        x, _ = cma_run(problem, starts[i], 0.01 if args.from_corridors else 0.1, args.evaluations, int(seed))
        x, f = cma_run(problem, (x - problem.lower) / span, 0.005, args.evaluations // 4, int(seed) + 1)
        terms = problem.terms(x[None])
        print(f"restart {i:2d}: cost {f:.4f}  length {terms.length[0]:.3f} m  violation {terms.violation[0]:.2e}",
              flush=True)
        if f < best[1]:
            best = (x, f, float(terms.length[0]))
    print(f"best: cost {best[1]:.4f}  length {best[2]:.3f} m")
    print("x =", np.array2string(best[0], precision=4, separator=", ", max_line_width=200))


if __name__ == "__main__":
    main()
