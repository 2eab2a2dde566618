"""Pool the SPSO-site benchmarks that share the default planner and Holm-correct over the whole family.

The SPSO-site experiment of docs/benchmark.md ran as three ``thetaplan benchmark`` calls with the default planner
first in each (so its 30 held-out seeds, and its runs, are the same in all three: checked here). This script reads
their ``<out>/christmas-island-spso/runs.csv``, makes one cost table, and prints the two-sided Mann–Whitney U of the
default against every other algorithm, Holm-corrected over all of them, the Friedman test and mean ranks over the
pooled table, and each algorithm's median optimiser time per run:

    python benchmarks/spso_site_holm.py benchmarks/results/benchmark/christmas-island \
        benchmarks/results/benchmark/christmas-island-rest benchmarks/results/benchmark/christmas-island-ga-abc
"""

import sys

import pandas as pd
from scipy.stats import mannwhitneyu

from thetaplan.benchmark import DEFAULT_PLANNER, friedman, holm_against


def pooled_costs(folders: list[str]) -> tuple[pd.DataFrame, dict[str, float]]:
    """One column of final costs per algorithm (rows: run index) and the median optimiser seconds per run."""
    columns: dict[str, pd.Series] = {}
    seconds: dict[str, float] = {}
    for folder in folders:
        runs = pd.read_csv(f"{folder}/christmas-island-spso/runs.csv")
        for name, group in runs.groupby("algorithm"):
            costs = group.sort_values("run")["cost"].reset_index(drop=True)
            if name in columns and not (columns[name].values == costs.values).all():
                raise SystemExit(f"{name} has other costs in {folder}: the benchmarks do not share its seeds")
            columns[name] = costs
            seconds[name] = float(group["elapsed_s"].median())
    return pd.DataFrame(columns), seconds


def main(folders: list[str]) -> None:
    frame, seconds = pooled_costs(folders)
    print(f"{len(frame)} runs per algorithm; Mann–Whitney U of {DEFAULT_PLANNER} against each, Holm over all:")
    for row in holm_against(frame, DEFAULT_PLANNER):
        print(f"  {row['b']:16s} median {row['median_b']:9.2f} (default {row['median_a']:.2f})  "
              f"p {row['p']:.2g}  Holm p {row['p_holm']:.2g}")
    result = friedman(frame)
    ranks = ", ".join(f"{k} {v:.2f}" for k, v in sorted(result["mean_ranks"].items(), key=lambda kv: kv[1]))
    print(f"{result['test']} p = {result['p']:.2g}; Nemenyi CD {result['cd']:.2f}; mean ranks: {ranks}")
    if "spso-paper" in frame:
        print("spso-paper against each other (uncorrected): " + ", ".join(
            f"{c} p {mannwhitneyu(frame['spso-paper'], frame[c]).pvalue:.2g}"
            for c in frame.columns if c not in (DEFAULT_PLANNER, "spso-paper")))
    print("median optimiser seconds per run: " + ", ".join(f"{k} {v:.2f}" for k, v in seconds.items()))


if __name__ == "__main__":
    main(sys.argv[1:])
