"""The SPSO benchmark site at SPSO's budget: 500 particles × 200 iterations on Christmas Island with the SPSO cost.

    PYTHONPATH=src python benchmarks/spso_site.py [--algorithm theta-pso] [--repeats 3] [--kernel numba]

Goal (issue 13): under 1 s of optimiser time, warm (numba compiled and cached), with the numba kernel. One warm-up
run compiles; then ``--repeats`` runs with seeds 0, 1, ... are timed and the median optimiser time is printed with
the cost kernel's share (the same swarm's 200 evaluations timed alone, numpy and numba side by side). On a shared
machine wall time overstates the work: the CPU time of the process is printed next to it, with the load average.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from thetaplan.cost_spso import SpsoCost
from thetaplan.kernels.policy import KERNEL_ENV
from thetaplan.planner import PlannerSettings, build_problem, plan
from thetaplan.site.load import embedded_scenario_path, load_scenario


def kernel_seconds(problem, kernel: str, particles: int, calls: int) -> float:
    """Seconds for ``calls`` evaluations of a ``particles`` swarm by the SPSO cost in ``kernel``."""
    cost = SpsoCost(problem.scenario, kernel=kernel)
    nodes = problem.nodes(problem.initial_population(np.random.default_rng(0), particles))
    cost(nodes)
    t0 = time.process_time()
    for _ in range(calls):
        cost(nodes)
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algorithm", default="theta-pso")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--kernel", default="numba", choices=["numpy", "numba"])
    args = ap.parse_args()
    os.environ[KERNEL_ENV] = args.kernel
    scenario = load_scenario(embedded_scenario_path("christmas-island-spso"))
    settings = PlannerSettings.resolve(scenario, algorithm=args.algorithm)  # the scenario's 500 × 200, cost spso
    print(f"{scenario.name}: {args.algorithm}, {settings.particles} particles × {settings.iterations} iterations, "
          f"cost {settings.cost}, kernel {args.kernel}, {os.cpu_count()} cores")
    plan(scenario, settings, mission=None, iterations=2)  # warm-up: compile
    runs = []
    for seed in range(args.repeats):
        cpu = time.process_time()
        p = plan(scenario, PlannerSettings.resolve(scenario, algorithm=args.algorithm, seed=seed), mission=None)
        cpu = time.process_time() - cpu
        runs.append((p.elapsed_s, cpu))
        print(f"  seed {seed}: optimiser {p.elapsed_s:.3f} s wall, {cpu:.3f} s CPU (plan and certificate included), "
              f"cost {p.cost['total']:.2f}, feasible {p.feasible}")
    median, median_cpu = (float(np.median([r[i] for r in runs])) for i in (0, 1))
    problem = build_problem(scenario, settings)
    cost_s = {k: kernel_seconds(problem, k, settings.particles, settings.iterations) for k in ("numpy", "numba")}
    print(f"median optimiser time {median:.3f} s wall, {median_cpu:.3f} s CPU (load average "
          f"{os.getloadavg()[0]:.1f}) — goal < 1 s: {'met' if median < 1 else 'NOT met'} by wall time, "
          f"{'met' if median_cpu < 1 else 'NOT met'} by CPU time")
    print(f"the cost alone, {settings.iterations} swarm evaluations (CPU): numpy {cost_s['numpy']:.3f} s, "
          f"numba {cost_s['numba']:.3f} s (numba {cost_s['numpy'] / cost_s['numba']:.1f}× faster)")


if __name__ == "__main__":
    main()
