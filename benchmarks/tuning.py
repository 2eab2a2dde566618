"""The study behind θ-PSO's defaults (issue 3): one factor at a time around the defaults, ≥ 10 seeds per setting.

    python benchmarks/tuning.py [--runs 30] [--study all|params|init] [--scenarios bridge,forest,wall,urban] [--seed 1]

At the paper's budget (100 particles × 300 iterations) on each scenario, for each setting: median and IQR of the
final centroid length, median final cost, collision-free share (exact certificate). Seeds are spawned from one
SeedSequence and shared by all settings. ``params`` varies θ-PSO's social target, inertia schedule, c1, c2, increment
clamp, r1/r2 drawing, polish share and step and the line initialisation's spread; ``init`` compares line against
uniform initialisation
for θ-PSO, the paper-exact θ-PSO and PSO. Writes tuning-<study>.md into --out (default ./benchmark-results/).
"""

from __future__ import annotations

import argparse
import math

from common import add_out_option, fmt, machine, markdown_table, run_one, scenario_by_name, spawn_seeds, summarize


# (label, algorithm, θ-PSO parameter overrides, PathProblem attribute overrides, init)
PARAMS_STUDY = [
    ("defaults", "theta-pso", {}, {}, None),
    ("g = global best (the paper)", "theta-pso", {"social_mean": False}, {}, None),
    ("w decay 0.98", "theta-pso", {"inertia_decay": 0.98}, {}, None),
    ("g = global best, w decay 0.98", "theta-pso", {"social_mean": False, "inertia_decay": 0.98}, {}, None),
    ("polish σ0 0.005", "theta-pso", {"polish_step": 0.005}, {}, None),
    ("polish σ0 0.1", "theta-pso", {"polish_step": 0.1}, {}, None),
    ("polish not mirrored", "theta-pso", {"polish_mirrored": False}, {}, None),
    ("c1 = c2 = 2 (earlier default)", "theta-pso", {"cognitive": 2.0, "social": 2.0}, {}, None),
    ("c1 = c2 = 1.5", "theta-pso", {"cognitive": 1.5, "social": 1.5}, {}, None),
    ("c2 = 1", "theta-pso", {"social": 1.0}, {}, None),
    ("clamp π/4", "theta-pso", {"increment_clamp": math.pi / 4}, {}, None),
    ("r1, r2 per particle (paper)", "theta-pso", {"per_dimension_random": False}, {}, None),
    ("polish share 0", "theta-pso", {"polish_share": 0.0}, {}, None),
    ("polish share 0.6", "theta-pso", {"polish_share": 0.6}, {}, None),
    ("polish share 0.8", "theta-pso", {"polish_share": 0.8}, {}, None),
    ("init spread 0.2", "theta-pso", {}, {"init_spread": 0.2}, None),
    ("init jitter only 0.05 (no detours)", "theta-pso", {}, {"init_spread": 0.0, "init_jitter": 0.05}, None),
]
INIT_STUDY = [
    (f"{algorithm}, {init}", algorithm, {}, {}, init)
    for algorithm in ("theta-pso", "theta-pso-paper", "pso") for init in ("line", "uniform")
]
STUDIES = {"params": PARAMS_STUDY, "init": INIT_STUDY}


def run_study(name: str, settings: list, runs: int, scenario_names: list[str], seed: int) -> str:
    seeds = spawn_seeds(seed, runs)
    table = []
    for scenario_name in scenario_names:
        scenario = scenario_by_name(scenario_name)
        for label, algorithm, params, attrs, init in settings:
            s = summarize([run_one(scenario, algorithm, k, params=params, problem_attrs=attrs, init=init)
                           for k in seeds])
            print(f"{scenario_name:7s} {label:40s} {fmt(s)}", flush=True)
            table.append([scenario_name, label, algorithm, f"{s['length_median']:.2f}",
                          f"{s['length_q1']:.2f}–{s['length_q3']:.2f}", f"{s['cost_median']:.2f}",
                          f"{s['cost_iqr']:.2f}", f"{s['feasible_rate']:.0%}"])
    header = ["scenario", "setting", "algorithm", "length median (m)", "length IQR (m)", "cost median", "cost IQR",
              "collision-free"]
    return (f"Study `{name}`, {runs} seeds per setting (root {seed}), 100 particles × 300 iterations. "
            f"Machine: {machine()}.\n\n" + markdown_table(header, table) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--study", choices=["all", *STUDIES], default="all")
    ap.add_argument("--scenarios", default="bridge,forest,wall,urban", help="comma-separated: bridge or benchmarks/scenarios/*")
    ap.add_argument("--seed", type=int, default=1, help="SeedSequence root (peers.py uses 0: tune on other seeds)")
    add_out_option(ap)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in STUDIES if args.study == "all" else [args.study]:
        text = run_study(name, STUDIES[name], args.runs, args.scenarios.split(","), args.seed)
        print("\n" + text)
        (args.out / f"tuning-{name}.md").write_text(text)
        print(f"written: {args.out / f'tuning-{name}.md'}")


if __name__ == "__main__":
    main()
