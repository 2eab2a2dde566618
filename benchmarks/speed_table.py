"""Issue 25's table: every row as a user meets it, each as a ratio to a reference run made in the same run.

    PYTHONPATH=src python benchmarks/speed.py --table     # this table alone (a few minutes on a busy machine)

The yardstick is the direct NumPy translation of the paper's equations (``reference_cost.py``, the exact violation
model) running the paper's θ-PSO at 100 × 300 on the bridge: the issue measured it at 1,700 ms on a quiet machine.
(That is the exact model's run: ``benchmarks/results/speed.md`` of 2026-12-15 has it at 1,684 ms and the paper model's
at 2,904 ms; timing the paper model against 1,700 ms would make every goal 1.7× easier than the issue's.) It runs in
a fresh process, at the start, the middle and the end of the table (the smallest counts): in a process that has
done other work first it took 2.5× less time (0.67 s of CPU against 1.5-2.0 s at equal load; about half of a fresh
process's is the kernel's, page faults of its large temporaries, which a grown heap spares), so the in-process
yardstick depended on what ran before it. Every row's time divided by it is compared with the goal divided by
1,700 ms, so a machine that is busy (or fast) moves both sides alike. Times are minima over ``repeats`` runs, taken
in turns where a row has several. Command rows run a fresh process, as a user does, timed from outside: from
starting the interpreter to its exit, both included (the sixth pass and earlier timed them inside the process, which
left out the ~10 ms start and an exit that took 0.09 s; see docs/performance.md); "default install" hides numba
from it (``sys.modules['numba'] = None``), "[fast]" has numba and its kernels cached, as ``thetaplan compile``
leaves them (the ahead-of-time build, ``kernels/aot.py``, in a folder of this run; ``THETAPLAN_KERNEL`` unset, as a
user has it: the one-shot policy of ``kernels/policy.py`` decides), and "first plan" gives it an empty cache
(``NUMBA_CACHE_DIR``) with numba forced. Each row also gives its CPU time (see
:func:`markdown`).
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np
from reference_cost import ReferenceCost

from thetaplan.optimizers import get_algorithm
from thetaplan.planner import PlannerSettings, plan
from thetaplan.problem import PathProblem
from thetaplan.site.load import embedded_scenario_path, load_scenario
from thetaplan.site.schema import Weights

ISSUE_REFERENCE_MS = 1700.0  # the yardstick's time in the issue's table (quiet machine)
NO_NUMBA = "import sys; sys.modules['numba'] = None; "  # the default install: numba does not import
# The one-shot optimiser row is the optimiser of `thetaplan plan`, whose process is set up by thetaplan.runtime
# (the collector's and malloc's thresholds) before anything loads; the library alone leaves a user's process as it is.
AS_THE_COMMAND = "from thetaplan.runtime import tune_process; tune_process(); "


Times = tuple[float, float]  # (wall, CPU) milliseconds


def reference_ms(scenario) -> Times:
    """The yardstick: θ-PSO (the paper's, 100 × 300, seed 0) on the direct NumPy translation of the exact violation
    model, milliseconds of wall and of CPU time."""
    problem = PathProblem(scenario, ReferenceCost(scenario, Weights(), "exact", 8), 10)
    rng = np.random.default_rng(0)
    optimizer = get_algorithm("theta-pso-paper").create(problem.lower, problem.upper,
                                                        problem.initial_population(rng, 100), rng)
    cpu = time.process_time()
    wall = optimizer.run(problem, 300).elapsed_s
    return 1e3 * wall, 1e3 * (time.process_time() - cpu)


def yardstick_ms(env: dict[str, str]) -> Times:
    """:func:`reference_ms` on the bridge (J3's band on the centroid, which the translation computes) in a fresh
    process."""
    return child("from speed import paper_exact\nfrom speed_table import reference_ms\n"
                 "from thetaplan.site.load import load_scenario\n"
                 "print(*reference_ms(paper_exact(load_scenario(None))))", env)


def child(code: str, env: dict[str, str]) -> Times:
    """A fresh Python process running ``code``, which prints two numbers (wall, CPU): those numbers."""
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(done.stderr)
    wall, cpu = map(float, done.stdout.strip().splitlines()[-1].split())
    return wall, cpu


def command_ms(args: list[str], env: dict[str, str], prefix: str = "") -> Times:
    """Wall time of ``thetaplan ARGS`` in a fresh process as a user waits for it, from starting the interpreter to
    its exit, and the process's CPU time, milliseconds."""
    code = f"{prefix}import sys; sys.argv = ['thetaplan', *{args!r}]\nfrom thetaplan.entry import main\nmain()"
    before, start = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    wall, after = time.perf_counter() - start, resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(done.stderr)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    return 1e3 * wall, 1e3 * cpu


def optimiser_ms(site: str | None, algorithm: str | None, env: dict[str, str], prefix: str = "",
                 warm: bool = True) -> Times:
    """The optimiser's time (``Plan.elapsed_s``) of the default plan of ``site`` in a fresh process, after one
    warm-up plan when ``warm``, and the CPU time of that plan (graph stage included, missions not), milliseconds."""
    path = "None" if site is None else repr(str(site))
    code = (f"import time\n{prefix}from thetaplan.planner import PlannerSettings, plan\n"
            "from thetaplan.site.load import load_scenario\n"
            f"s = load_scenario({path}); settings = PlannerSettings.resolve(s, algorithm={algorithm!r}, seed=0)\n"
            + ("plan(s, settings, mission=None)\n" if warm else "")
            + "cpu = time.process_time(); made = plan(s, settings, mission=None)\n"
            "print(1e3 * made.elapsed_s, 1e3 * (time.process_time() - cpu))")
    return child(code, env)


def rows(repeats: int, folder: Path) -> tuple[list[dict], list[Times]]:
    """The issue's rows, measured; and the yardstick's runs (ms of wall and CPU time: before, halfway and after)."""
    sys.path.insert(0, str(Path(__file__).parent))
    from city import city  # noqa: E402 (the benchmark's synthetic city)

    bridge = load_scenario(None)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    yardstick = [yardstick_ms(env)]
    spso = embedded_scenario_path("christmas-island-spso")
    small_city = city(34, 3, _dir(folder, "city34"), {}, dem_cells=1000)
    big_city = city(300, 10, _dir(folder, "city300"), {}, dem_cells=1000)
    env_numba = {**env, "THETAPLAN_KERNEL": "numba"}
    env_user = {k: v for k, v in env.items() if k != "THETAPLAN_KERNEL"}  # as installed: the kernel policy decides
    plan_args = ["plan", "-q", "-o", str(folder / "plan.json")]
    with tempfile.TemporaryDirectory() as empty:
        # numba forced: on the bridge the one-shot policy would keep NumPy and compile nothing (kernels/policy.py)
        first = command_ms(plan_args, {**env_numba, "NUMBA_CACHE_DIR": empty})  # compiles into the empty cache
    command_ms(plan_args, env_numba)  # the kernels into the ordinary cache, if they are not there yet
    env_fast = {**env_user, "THETAPLAN_AOT_DIR": str(folder / "aot")}
    command_ms(["compile"], env_fast)  # `thetaplan compile`, once after installing [fast] (kernels/aot.py)
    if not any((folder / "aot").glob("aot-*/*")):
        print("warning: thetaplan compile built nothing (no C compiler?): the [fast] row runs without the kernels "
              "compiled ahead of time", file=sys.stderr)
    measures: dict[str, Callable[[], Times]] = {
        "default planner, warm run with numba (library, same process)": lambda: _warm_plan(bridge),
        "default planner, one-shot, default install (no numba), optimiser time":
            lambda: optimiser_ms(None, None, env_user, NO_NUMBA + AS_THE_COMMAND, warm=False),
        "`thetaplan plan` wall time, default install": lambda: command_ms(plan_args, env_user, NO_NUMBA),
        "`thetaplan plan` wall time with `[fast]` (kernels cached)": lambda: command_ms(plan_args, env_fast),
        "`thetaplan --version`": lambda: command_ms(["--version"], env_numba),
        "`spso-paper` on SPSO's site at 500 × 200": lambda: optimiser_ms(spso, "spso-paper", env_numba),
        "SPSO's site, default planner, 500 × 200": lambda: optimiser_ms(spso, None, env_numba),
        "city-like site (34 prisms on a 1000 × 1000 DEM, 3 UAVs), default": lambda: optimiser_ms(
            small_city, None, env_numba),
        "`benchmarks/city.py` (300 prisms, 1000 × 1000 DEM, 10 UAVs)": lambda: optimiser_ms(big_city, None, env_numba),
    }
    best = {name: (np.inf, np.inf) for name in measures}
    for r in range(repeats):
        for name, measure in measures.items():
            best[name] = tuple(np.minimum(best[name], measure()))
        if r == repeats // 2:
            yardstick.append(yardstick_ms(env))
    best["first `plan` after installing `[fast]` (numba compiles)"] = first
    yardstick.append(yardstick_ms(env))
    return ([{"what": name, "ms": ms, "cpu_ms": cpu, "goal_ms": GOALS_MS[name]} for name, (ms, cpu) in best.items()],
            yardstick)


GOALS_MS = {
    "default planner, warm run with numba (library, same process)": 25.0,
    "default planner, one-shot, default install (no numba), optimiser time": 150.0,
    "`thetaplan plan` wall time, default install": 500.0,
    "`thetaplan plan` wall time with `[fast]` (kernels cached)": 400.0,
    "`thetaplan --version`": 100.0,
    "first `plan` after installing `[fast]` (numba compiles)": 10_000.0,
    "`spso-paper` on SPSO's site at 500 × 200": 1000.0,
    "SPSO's site, default planner, 500 × 200": 200.0,
    "city-like site (34 prisms on a 1000 × 1000 DEM, 3 UAVs), default": 500.0,
    "`benchmarks/city.py` (300 prisms, 1000 × 1000 DEM, 10 UAVs)": 700.0,
}


WARM_PLANS = 5  # _warm_plan: the warm plans timed after its warm-up one (the fastest counts)


def _warm_plan(bridge) -> Times:
    """The default plan of the bridge in this process, warm: after one plan, the fastest of :data:`WARM_PLANS` (a
    ~30 ms run on a shared host is hit by other machines' bursts far more often than the yardstick's ~2 s, so one
    plan per repeat measured the bursts; before the eighth pass the row timed that one)."""
    settings = PlannerSettings.resolve(bridge, seed=0)
    plan(bridge, settings, mission=None)
    best = (np.inf, np.inf)
    for _ in range(WARM_PLANS):
        cpu = time.process_time()
        made = plan(bridge, settings, mission=None)
        best = min(best, (1e3 * made.elapsed_s, 1e3 * (time.process_time() - cpu)))
    return best


def _dir(folder: Path, name: str) -> Path:
    (folder / name).mkdir(parents=True, exist_ok=True)
    return folder / name


def markdown(measured: list[dict], yardsticks: list[Times]) -> str:
    """The table: wall time ÷ the yardstick's against the goal in the same units, met or not; and each row's CPU
    time, for how much of its wall time was waiting on a busy machine (a fresh process reading ~550 modules waits
    far more than the yardstick's NumPy loop). Not a ratio to the yardstick's CPU time: about half of that is
    the kernel's (page faults of its large temporaries), and it varied 0.7-2.0 s between processes at equal load."""
    wall, cpu = np.min(yardsticks, axis=0)
    runs = ", ".join(f"{w:,.0f}" for w, _ in yardsticks)
    lines = [f"Yardstick (direct NumPy translation of the exact model, paper's θ-PSO 100 × 300 on the bridge): "
             f"{wall:,.0f} ms here ({cpu:,.0f} ms CPU; the fastest of its runs, {runs} ms), "
             f"{ISSUE_REFERENCE_MS:,.0f} ms in the issue; load average "
             + " ".join(f"{x:.1f}" for x in os.getloadavg()), "",
             "| what | here (ms) | ÷ yardstick | goal ÷ 1,700 ms | goal met | CPU (ms) |", "|---|---|---|---|---|---|"]
    for row in measured:
        ratio, goal = row["ms"] / wall, row["goal_ms"] / ISSUE_REFERENCE_MS
        lines.append(f"| {row['what']} | {row['ms']:,.0f} | {ratio:.4f} | {goal:.4f} | "
                     f"{'yes' if ratio <= goal else '**no**'} | {row['cpu_ms']:,.0f} |")
    return "\n".join(lines) + "\n"


def main(repeats: int, out: Path) -> str:
    """Measure, print and write ``speed_table.md`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        measured, yardsticks = rows(repeats, Path(tmp))
    text = markdown(measured, yardsticks) + f"\n({time.perf_counter() - t0:.0f} s in all)\n"
    (out / "speed_table.md").write_text(text)
    print(text)
    return text
