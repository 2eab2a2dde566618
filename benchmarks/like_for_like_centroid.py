"""Like-for-like θ-PSO vs PSO on the bridge with the paper's centroid band (issue 24)."""
import json, sys, yaml
from scipy.stats import mannwhitneyu, fisher_exact
import numpy as np
from thetaplan.site.load import embedded_scenario_path, parse_scenario
from thetaplan import benchmark as bench
from thetaplan.experiments import InProcess

raw = yaml.safe_load(embedded_scenario_path("bridge").read_text())
raw.setdefault("altitude", {})["applies_to"] = "centroid"
site = parse_scenario(raw, source="bridge-centroid")
res = bench.like_for_like(site, sys.argv[1], InProcess, runs=30, seed=0)
for clamp, comp in res.items():
    by = {n: [r for r in comp.records if r.algorithm == n] for n in ("theta-pso-paper", "pso")}
    cost = {n: np.array([r.cost for r in rs]) for n, rs in by.items()}
    it = {n: np.array([r.iterations_to_converge for r in rs]) for n, rs in by.items()}
    best = min(c.min() for c in cost.values())
    within = {n: int((c <= 1.5 * best).sum()) for n, c in cost.items()}
    print(f"clamp {clamp}: median cost theta {np.median(cost['theta-pso-paper']):.2f} pso {np.median(cost['pso']):.2f} "
          f"MWU p={mannwhitneyu(cost['theta-pso-paper'], cost['pso']).pvalue:.3g}; "
          f"median iters theta {np.median(it['theta-pso-paper']):.0f} pso {np.median(it['pso']):.0f} "
          f"MWU p={mannwhitneyu(it['theta-pso-paper'], it['pso']).pvalue:.3g}; best {best:.2f}; within 1.5x best "
          f"{within} Fisher p={fisher_exact([[within['theta-pso-paper'], 30-within['theta-pso-paper']],[within['pso'], 30-within['pso']]]).pvalue:.3g}; "
          f"feasible theta {sum(r.feasible for r in by['theta-pso-paper'])} pso {sum(r.feasible for r in by['pso'])}")
