"""How fast is the cost? The direct translation of the paper's equations against the package's kernels, in one run.

    python benchmarks/speed.py            # everything (a few minutes on a busy 2-core machine)
    python benchmarks/speed.py --quick    # fewer repeats, smaller scaling sweep

Prints, and writes to ``--out`` (default ``./benchmark-results/``; speed.md, speed.json, speed_scaling.png):
1. the machine; 2. time per swarm evaluation on the bridge (100 particles, 10 waypoints, 8 subdivisions), both
violation models: reference vs numpy vs numba kernel, and their ratio; 3. the paper's whole run (300 iterations of
θ-PSO, same seed) with each cost, the optimiser's own overhead per iteration, and a lock-step check that the kernels
give the reference's costs on every swarm of the run; 4. that run for each swarm algorithm (the paper's θ-PSO, the
default θ-PSO, PSO) with the fastest kernel; 5. kernel time against particles, waypoints, subdivisions and
obstacles (log–log, should be linear); 6. one evaluation at issue 7's size and the numba start-up latency; 7. issue 25's table, every row as a user meets it
(``speed_table.py``; ``--table`` for it alone).

Timings are the minimum over interleaved repeats (backends take turns), so that a machine shared with other jobs
slows all of them alike; compare the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import add_out_option  # noqa: E402
from reference_cost import ReferenceCost  # noqa: E402
import speed_table  # noqa: E402

from thetaplan.cost import PathCost  # noqa: E402
from thetaplan.kernels.policy import KERNEL_ENV, numba_available  # noqa: E402
from thetaplan.optimizers import get_algorithm  # noqa: E402
from thetaplan.problem import PathProblem  # noqa: E402
from thetaplan.site.load import load_scenario, parse_scenario
from thetaplan.site.schema import Weights  # noqa: E402
from thetaplan.site.schema import Scenario  # noqa: E402

BACKENDS = ["reference", "numpy"] + (["numba"] if numba_available() else [])
MODELS = ("paper", "exact")


def machine() -> dict[str, str]:
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    versions = {"numpy": np.__version__}
    if numba_available():
        import numba

        versions["numba"] = numba.__version__
    return {
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": cpu,
        "cores": f"{os.cpu_count()} logical, {len(os.sched_getaffinity(0))} usable; load average "
                 + " ".join(f"{x:.1f}" for x in os.getloadavg()),
        "python": platform.python_version(),
        **versions,
    }


def make_cost(backend: str, scenario: Scenario, model: str, subdivisions: int = 8):
    if backend == "reference":
        return ReferenceCost(scenario, Weights(), model, subdivisions)
    return PathCost(scenario, Weights(), model, subdivisions, kernel=backend)


def interleaved_min(calls: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Seconds per call: the minimum over ``repeats`` rounds in which every call runs once, in turn."""
    best = {name: np.inf for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            t0 = time.perf_counter()
            call()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def theta_pso(problem: PathProblem, seed: int, particles: int):
    rng = np.random.default_rng(seed)
    algorithm = get_algorithm("theta-pso+cma-polish")
    return algorithm.create(problem.lower, problem.upper, problem.initial_population(rng, particles), rng)


def swarms(scenario: Scenario, particles=100, waypoints=10, seed=0) -> dict[str, np.ndarray]:
    """Two realistic swarms of the bridge run: the initial one and the one after 150 iterations."""
    problem = PathProblem(scenario, make_cost(BACKENDS[-1], scenario, "paper"), waypoints)
    opt = theta_pso(problem, seed, particles)
    out = {}
    for k in range(151):
        x = opt.ask()
        if k in (0, 150):
            out["initial" if k == 0 else "iteration 150"] = problem.nodes(x)
        opt.tell(x, problem(x))
    return out


def per_evaluation(scenario: Scenario, repeats: int) -> list[dict]:
    rows = []
    for label, nodes in swarms(scenario).items():
        for model in MODELS:
            costs = {b: make_cost(b, scenario, model) for b in BACKENDS}
            t = interleaved_min({b: (lambda c=c: c(nodes)) for b, c in costs.items()}, repeats)
            rows.append({"swarm": label, "model": model, **{f"{b}_us": 1e6 * t[b] for b in BACKENDS}})
    return rows


def whole_run(scenario: Scenario, repeats: int, iterations=300, particles=100, seed=0) -> list[dict]:
    rows = []
    for model in MODELS:
        problems = {b: PathProblem(scenario, make_cost(b, scenario, model), 10) for b in BACKENDS}
        best = {b: np.inf for b in BACKENDS}
        cpu = {b: np.inf for b in BACKENDS}
        results = {}
        for r in range(repeats):
            for b, problem in problems.items():
                if b == "reference" and r >= max(1, repeats // 3):
                    continue  # the slow yardstick: fewer repeats
                t0 = time.thread_time()
                res = theta_pso(problem, seed, particles).run(problem, iterations)
                cpu[b] = min(cpu[b], time.thread_time() - t0)
                best[b] = min(best[b], res.elapsed_s)
                results[b] = res
        reference = problems["reference"].cost
        for b, res in results.items():  # every reported final cost is the reference's cost of that path
            true = reference(problems[b].nodes(res.x[None]))[0]
            assert abs(true - res.fun) <= 1e-9 * abs(true), (b, model, true, res.fun)
        rows.append({"model": model, **{f"{b}_ms": 1e3 * best[b] for b in BACKENDS},
                     **{f"{b}_cpu_ms": 1e3 * cpu[b] for b in BACKENDS},
                     **{f"{b}_final": float(results[b].fun) for b in BACKENDS},
                     "lockstep": lockstep(scenario, model, iterations, particles, seed)})
    return rows


def lockstep(scenario: Scenario, model: str, iterations: int, particles: int, seed: int) -> dict:
    """Run θ-PSO on the reference cost; on every swarm, every kernel must give the reference's costs (1e-9), and
    the runs with each kernel must follow the same trajectory until the swarm's spread reaches rounding level."""
    ref = make_cost("reference", scenario, model)
    problem = PathProblem(scenario, ref, 10)
    kernels = {b: make_cost(b, scenario, model) for b in BACKENDS[1:]}
    opt = theta_pso(problem, seed, particles)
    worst = 0.0
    for _ in range(iterations):
        x = opt.ask()
        nodes = problem.nodes(x)
        f = ref(nodes)
        for cost in kernels.values():
            g = cost(nodes)
            assert np.array_equal(np.isinf(g), np.isinf(f))
            finite = np.isfinite(f)
            worst = max(worst, float(np.max(np.abs(g - f)[finite] / np.abs(f[finite]), initial=0.0)))
        opt.tell(x, f)
    assert worst <= 1e-9, worst
    return {"max_rel_diff": worst, "same_path_until": {b: same_until(scenario, model, b, iterations, particles, seed)
                                                        for b in BACKENDS[1:]}}


def same_until(scenario, model, backend, iterations, particles, seed) -> int:
    """The number of iterations for which θ-PSO proposes bit-identical swarms with ``backend`` and the reference."""
    a = PathProblem(scenario, make_cost("reference", scenario, model), 10)
    b = PathProblem(scenario, make_cost(backend, scenario, model), 10)
    oa, ob = theta_pso(a, seed, particles), theta_pso(b, seed, particles)
    for k in range(iterations):
        xa, xb = oa.ask(), ob.ask()
        if not np.array_equal(xa, xb):
            return k
        oa.tell(xa, a(xa))
        ob.tell(xb, b(xb))
    return iterations


ALGORITHMS = ("theta-pso-paper", "theta-pso+cma-polish", "pso")
UPDATES = ["numpy"] + (["numba"] if numba_available() else [])  # the optimisers' element-wise updates


def create(name: str, problem: PathProblem, particles: int, updates: str, seed: int = 0):
    """``name``'s optimiser from the seeded line start, its updates in NumPy or compiled (``$THETAPLAN_KERNEL``
    decides at construction; both give the same numbers)."""
    previous = os.environ.get(KERNEL_ENV)
    os.environ[KERNEL_ENV] = updates
    try:
        rng = np.random.default_rng(seed)
        return get_algorithm(name).create(problem.lower, problem.upper, problem.initial_population(rng, particles), rng)
    finally:
        if previous is None:
            del os.environ[KERNEL_ENV]
        else:
            os.environ[KERNEL_ENV] = previous


def by_algorithm(scenario: Scenario, repeats: int, reference_ms: float, iterations=300, particles=100) -> list[dict]:
    """The paper-sized run of each swarm algorithm with the fastest kernel (paper model), its updates in NumPy and
    compiled, all interleaved; the ratio is against the reference cost's run of the default θ-PSO (the reference
    does no pruning: its time per run hardly depends on the algorithm)."""
    backend = BACKENDS[-1]
    problem = PathProblem(scenario, make_cost(backend, scenario, "paper"), 10)
    best = interleaved_min({(name, u): lambda name=name, u=u: create(name, problem, particles, u).run(problem, iterations)
                            for name in ALGORITHMS for u in UPDATES}, repeats)
    return [{"algorithm": name, "kernel": backend, **{f"{u}_updates_ms": 1e3 * best[name, u] for u in UPDATES},
             "vs_reference": reference_ms / (1e3 * best[name, UPDATES[-1]])} for name in ALGORITHMS]


def overhead(scenario: Scenario, repeats: int, iterations=300, particles=100) -> list[dict]:
    """Each algorithm's own time per iteration, its updates in NumPy and compiled: ask/tell and run() bookkeeping
    with a free objective; and the kernel's time per iteration over the same run, for scale."""
    problem = PathProblem(scenario, make_cost(BACKENDS[-1], scenario, "paper"), 10)
    free = lambda xs: np.zeros(len(xs))  # noqa: E731
    best = interleaved_min({(name, u): lambda name=name, u=u: create(name, problem, particles, u).run(free, iterations)
                            for name in ALGORITHMS for u in UPDATES}, repeats)
    rows = []
    for name in ALGORITHMS:
        optimizer, swarms = create(name, problem, particles, UPDATES[-1]), []
        optimizer.run(lambda xs: swarms.append(problem.nodes(xs)) or problem(xs), iterations)
        kernel = interleaved_min({"kernel": lambda: [problem.cost(nodes) for nodes in swarms]}, repeats)["kernel"]
        rows.append({"algorithm": name, **{f"{u}_updates_us": 1e6 * best[name, u] / iterations for u in UPDATES},
                     f"{BACKENDS[-1]}_kernel_us": 1e6 * kernel / iterations})
    return rows


def paper_exact(scenario: Scenario) -> Scenario:
    """``scenario`` with J3's band on the centroid (``altitude.applies_to: centroid``): the paper's equations, which
    the reference translation computes. The default band on every UAV adds its own term (docs/model.md)."""
    return scenario.model_copy(update={"altitude": scenario.altitude.model_copy(update={"applies_to": "centroid"})})


def forest(k: int, seed: int = 1, scale: float = 1.0) -> Scenario:
    """The bridge's box, start, target and formation with ``k`` random cylinders (radius 2-7 m, top 15-40 m);
    ``scale`` stretches the box and the start and target horizontally."""
    base = paper_exact(load_scenario())
    rng = np.random.default_rng(seed)
    data = base.model_dump(mode="json", exclude={"planner"})
    for key in ("x", "y"):
        data["bounds"][key] = [scale * v for v in data["bounds"][key]]
    for key in ("start", "target"):
        data[key] = [scale * data[key][0], scale * data[key][1], data[key][2]]
    lo = np.array([data["bounds"][a][0] for a in "xyz"])
    hi = np.array([data["bounds"][a][1] for a in "xyz"])
    ends = np.array([data["start"][:2], data["target"][:2]])
    data["obstacles"] = []
    while len(data["obstacles"]) < k:  # cylinders anywhere but over the start or the target (the loader refuses that)
        centre, radius = rng.uniform(lo[:2], hi[:2]), float(rng.uniform(2, 7))
        if np.min(np.linalg.norm(ends - centre, axis=1)) > radius + 1.0:
            data["obstacles"].append({"center": [float(centre[0]), float(centre[1]), 0.0], "radius": radius,
                                      "height": float(rng.uniform(15, 40))})
    return parse_scenario(data, source=f"forest-{k}")


def scaling(repeats: int, quick: bool) -> list[dict]:
    """Kernel time per swarm evaluation (paper model) as one of particles, waypoints, subdivisions, obstacles grows."""
    base = {"particles": 100, "waypoints": 10, "subdivisions": 8, "obstacles": 10}
    sweeps = {
        "particles": [25, 50, 100, 200, 400, 800] if not quick else [25, 100, 400],
        "waypoints": [5, 10, 20, 40, 80] if not quick else [5, 20, 80],
        "subdivisions": [2, 4, 8, 16, 32, 64] if not quick else [2, 8, 32],
        "obstacles": [5, 10, 20, 40, 80, 160, 320] if not quick else [5, 40, 320],
    }
    rows = []
    for name, values in sweeps.items():
        for value in values:
            p = {**base, name: value}
            scenario = forest(p["obstacles"])
            problem = PathProblem(scenario, make_cost("numpy", scenario, "paper"), p["waypoints"])
            nodes = problem.nodes(problem.initial_population(np.random.default_rng(0), p["particles"]))
            costs = {b: make_cost(b, scenario, "paper", p["subdivisions"]) for b in BACKENDS[1:]}
            t = interleaved_min({b: (lambda c=c: c(nodes)) for b, c in costs.items()}, repeats)
            pairs = p["particles"] * (p["waypoints"] + 1) * p["subdivisions"] * p["obstacles"]
            rows.append({"sweep": name, "value": value, "pairs": pairs, **{f"{b}_us": 1e6 * t[b] for b in costs}})
    return rows


def large() -> dict:
    """One evaluation at issue 7's size: 2000 particles × 50 waypoints × 1000 obstacles, 8 subdivisions, on a site
    10 × the bridge's in x and y (the bridge's density of obstacles). Peak memory: traced by Python for the numpy
    kernel; numba's own arrays are not traced, so its scratch (3·(s + 1) + 7 numbers and a flag per leg of one block
    of legs, and its three results) is counted instead."""
    scenario = forest(1000, seed=2, scale=10.0)
    n, v = 2000, 50
    problem = PathProblem(scenario, make_cost("numpy", scenario, "paper"), v)
    nodes = problem.nodes(problem.initial_population(np.random.default_rng(0), n))
    out = {"pairs": n * (v + 1) * 8 * 1000, "one_piece_mb": n * (v + 1) * 8 * 1000 * 8 / 1e6}
    for b in BACKENDS[1:]:
        cost = make_cost(b, scenario, "paper")
        tracemalloc.start()
        t0 = time.perf_counter()
        cost(nodes)
        out[f"{b}_s"] = time.perf_counter() - t0
        out[f"{b}_peak_mb"] = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
    if "numba" in BACKENDS:
        from thetaplan.kernels.cost_numba import _BLOCK_LEGS

        out["numba_peak_mb"] = (min(n, _BLOCK_LEGS // (v + 1)) * (v + 1) * ((3 * 9 + 7) * 8 + 1) + 3 * n * 8) / 1e6
    return out


def startup() -> dict:
    """Wall time of a fresh process that builds the numba cost and evaluates one swarm: with an empty cache
    (compilation) and with the cache just written; and ``thetaplan plan`` at the paper's budget per kernel (numba:
    the first plan, which compiles the optimisers' updates into the cache, and the next)."""
    if not numba_available():
        return {}
    snippet = ("import time; t = time.perf_counter(); import numpy as np; from thetaplan.site.load import load_scenario;"
               "from thetaplan.cost import PathCost; c = PathCost(load_scenario(), kernel='numba');"
               "c(np.full((100, 12, 3), 30.0)); print(time.perf_counter() - t)")
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for key in ("cold_s", "cached_s"):
            run = subprocess.run([sys.executable, "-c", snippet], env=env, capture_output=True, text=True, check=True)
            out[key] = float(run.stdout.strip())
        with tempfile.TemporaryDirectory() as tmp:  # the first numba plan compiles the optimisers' updates
            for key, kernel in (("plan_cli_numpy_s", "numpy"), ("plan_cli_numba_first_s", "numba"),
                                ("plan_cli_numba_s", "numba")):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "thetaplan", "plan", "-o", str(Path(tmp) / "p.json")],
                               env={**env, "THETAPLAN_KERNEL": kernel}, capture_output=True)
                out[key] = time.perf_counter() - t0
    return out


def table(rows: list[dict], columns: list[str], fmt: str = "{:.1f}") -> str:
    head = "| " + " | ".join(columns) + " |\n|" + "---|" * len(columns) + "\n"
    body = "".join("| " + " | ".join(fmt.format(r[c]) if isinstance(r[c], float) else str(r[c]) for c in columns)
                   + " |\n" for r in rows)
    return head + body


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweeps = list(dict.fromkeys(r["sweep"] for r in rows))
    fig, axes = plt.subplots(1, len(sweeps), figsize=(4 * len(sweeps), 3.6), sharey=True)
    for ax, sweep in zip(np.atleast_1d(axes), sweeps):
        sub = [r for r in rows if r["sweep"] == sweep]
        x = np.array([r["value"] for r in sub], dtype=float)
        for b in BACKENDS[1:]:
            y = np.array([r[f"{b}_us"] for r in sub])
            ax.loglog(x, y, "o-", label=b)
        ax.loglog(x, y[0] * x / x[0], "k:", lw=1, label="slope 1")
        ax.set_xticks(x, [f"{v:g}" for v in x])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel(sweep)
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("µs per swarm evaluation")
    np.atleast_1d(axes)[0].legend()
    fig.suptitle("Cost kernel time (paper model; others at 100 particles, 10 waypoints, 8 subdivisions, 10 obstacles)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and a smaller sweep")
    parser.add_argument("--no-large", action="store_true", help="skip the issue-7-sized evaluation")
    parser.add_argument("--table", action="store_true", help="only issue 25's table (speed_table.py)")
    add_out_option(parser)
    args = parser.parse_args()
    out = args.out
    reps = 10 if args.quick else 40
    if args.table:
        speed_table.main(2 if args.quick else 3, out)
        return
    bridge = paper_exact(load_scenario())
    if numba_available():  # compile (or load) the kernel before anything is timed
        make_cost("numba", bridge, "paper")(np.full((2, 3, 3), 30.0))

    report: dict = {"machine": machine()}
    print("\n".join(f"{k}: {v}" for k, v in report["machine"].items()))
    md = ["| | |\n|---|---|\n" + "".join(f"| {k} | {v} |\n" for k, v in report["machine"].items())]

    rows = per_evaluation(bridge, reps * 5)
    for r in rows:
        for b in BACKENDS[1:]:
            r[f"{b}_speedup"] = r["reference_us"] / r[f"{b}_us"]
    cols = ["swarm", "model"] + [f"{b}_us" for b in BACKENDS] + [f"{b}_speedup" for b in BACKENDS[1:]]
    report["per_evaluation"] = rows
    md.append("### One swarm evaluation (bridge: 100 particles, 10 waypoints, 8 subdivisions, 10 obstacles)\n\n"
              + table(rows, cols))
    print("\n" + md[-1])

    runs = whole_run(bridge, max(3, reps // 4))
    for r in runs:
        for b in BACKENDS[1:]:
            r[f"{b}_speedup"] = r["reference_ms"] / r[f"{b}_ms"]
            r[f"{b}_cpu_speedup"] = r["reference_cpu_ms"] / r[f"{b}_cpu_ms"]
        r["until"] = ", ".join(f"{b} {n}" for b, n in r["lockstep"]["same_path_until"].items())
        r["lockstep_rel"] = f"{r['lockstep']['max_rel_diff']:.1e}"
    report["whole_run"] = runs
    cols = (["model"] + [f"{b}_ms" for b in BACKENDS] + [f"{b}_speedup" for b in BACKENDS[1:]]
            + [f"{b}_cpu_ms" for b in BACKENDS] + [f"{b}_cpu_speedup" for b in BACKENDS[1:]])
    md.append("### The paper's run: 300 iterations of θ-PSO, 100 particles, seed 0 (optimiser time)\n\n"
              "Wall time (`_ms`, the optimiser's `elapsed_s`) and CPU time of the process (`_cpu_ms`, less sensitive"
              " to other jobs on the machine), minimum over repeats.\n\n"
              + table(runs, cols, "{:.1f}") + "\n"
              + table(runs, ["model"] + [f"{b}_final" for b in BACKENDS] + ["lockstep_rel", "until"], "{:.6f}")
              + "\n`lockstep_rel`: largest relative difference between a kernel's and the reference's cost over every swarm"
              " of a reference-driven run; `until`: iterations for which the run with that kernel proposes swarms"
              " bit-identical to the reference run's.\n")
    print("\n" + md[-1])

    reference_ms = next(r["reference_ms"] for r in runs if r["model"] == "paper")
    report["by_algorithm"] = algos = by_algorithm(bridge, max(3, reps // 4), reference_ms)
    md.append("### The paper-sized run by algorithm (bridge, paper model, 100 particles × 300 iterations, seed 0)\n\n"
              "Optimiser wall time, minimum over interleaved repeats, with the optimiser's element-wise updates in"
              " NumPy and compiled (the same numbers either way); `vs_reference`: the reference cost's θ-PSO run"
              " above divided by the fastest.\n\n"
              + table(algos, ["algorithm", "kernel"] + [f"{u}_updates_ms" for u in UPDATES] + ["vs_reference"]))
    print("\n" + md[-1])
    report["overhead"] = ovh = overhead(bridge, max(3, reps // 4))
    md.append("### The optimiser's own time per iteration (µs), next to the kernel's\n\n"
              "ask/tell and `run()` bookkeeping with a free objective, updates in NumPy and compiled; the kernel's"
              " time per iteration is over the swarms of the same run. Particles → paths (`PathProblem.nodes`) and"
              " the cost's bookkeeping come on top of both.\n\n"
              + table(ovh, ["algorithm"] + [f"{u}_updates_us" for u in UPDATES] + [f"{BACKENDS[-1]}_kernel_us"]))
    print("\n" + md[-1])

    sc = scaling(max(3, reps // 4), args.quick)
    report["scaling"] = sc
    out.mkdir(parents=True, exist_ok=True)
    plot(sc, out / "speed_scaling.png")
    md.append("### Kernel time against the problem's size (paper model, initial swarms; µs per evaluation)\n\n"
              + table(sc, ["sweep", "value", "pairs"] + [f"{b}_us" for b in BACKENDS[1:]])
              + "\n![scaling](speed_scaling.png)\n")
    print("\n" + md[-1])

    if not args.no_large:
        report["large"] = big = large()
        md.append("### Issue 7's size: 2000 particles × 50 waypoints × 1000 obstacles × 8 subdivisions, one evaluation"
                  "\n\n" + table([big], list(big), "{:.2f}"))
        print("\n" + md[-1])
    report["startup"] = st = startup()
    if st:
        md.append("### Start-up (fresh process; seconds)\n\n" + table([st], list(st), "{:.2f}"))
        print("\n" + md[-1])

    md.append("### Issue 25's table (`speed.py --table`)\n\n" + speed_table.main(3, out))
    (out / "speed.json").write_text(json.dumps(report, indent=1, default=str) + "\n")
    (out / "speed.md").write_text("\n".join(md))
    print(f"\nwritten: {out / 'speed.md'}, speed.json, speed_scaling.png")


if __name__ == "__main__":
    main()
