"""Quality for the budget: θ-PSO against PSO, CMA-ES, differential evolution and pyswarms (issue 6).

    python benchmarks/peers.py                       # 30 runs each on bridge, forest, wall, urban (~10 min)
    python benchmarks/peers.py --runs 5 --scenarios bridge   # a quick look

Every algorithm gets the same cost function, box, budget (particles × iterations evaluations, default 100 × 300 =
30,000) and, run by run, the same seed — hence the same initial population (line initialisation) — with seeds
spawned from one SeedSequence. Collision-free = the exact certificate of all UAV paths. Wall time is the
optimiser's, measured in this one process (compare ratios, not absolute values, on a shared machine).
Needs ``pip install 'thetaplan[bench]'`` for cma-es and pyswarms. Writes peers.md and peers.json into --out (default ./benchmark-results/).
"""

from __future__ import annotations

import argparse
import json

from common import add_out_option, fmt, machine, markdown_table, run_one, scenario_by_name, spawn_seeds, summarize



def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--scenarios", default="bridge,forest,wall,urban")
    ap.add_argument("--algorithms", default="theta-pso+cma-polish,pso,cma-es,de,pyswarms")
    ap.add_argument("--seed", type=int, default=0, help="root of the SeedSequence")
    add_out_option(ap)
    args = ap.parse_args()
    seeds = spawn_seeds(args.seed, args.runs)
    table, records = [], []
    for name in args.scenarios.split(","):
        scenario = scenario_by_name(name)
        for algorithm in args.algorithms.split(","):
            rows = [run_one(scenario, algorithm, seed) for seed in seeds]
            s = summarize(rows)
            print(f"{name:7s} {algorithm:10s} {fmt(s)}", flush=True)
            records.append({"scenario": name, "algorithm": algorithm, **s, "rows": rows})
            table.append([name, algorithm, str(s["runs"]), f"{s['cost_median']:.2f}", f"{s['cost_iqr']:.2f}",
                          f"{s['length_median']:.2f}", f"{s['length_iqr']:.2f}", f"{s['feasible_rate']:.0%}",
                          f"{s['elapsed_median_s']:.2f}"])
    header = ["scenario", "algorithm", "runs", "cost median", "cost IQR", "length median (m)", "length IQR (m)",
              "collision-free", "wall time median (s)"]
    text = f"Machine: {machine()}; seed root {args.seed}.\n\n" + markdown_table(header, table) + "\n"
    print("\n" + text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "peers.md").write_text(text)
    (args.out / "peers.json").write_text(json.dumps(records, indent=1) + "\n")
    print(f"written: {args.out / 'peers.md'}, peers.json")


if __name__ == "__main__":
    main()
