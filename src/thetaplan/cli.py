"""The ``thetaplan`` command line (typer + rich). Bad input exits 2 with one line; a colliding plan exits 3."""

from __future__ import annotations

import functools
import sys
import time
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer
from typer.core import TyperGroup
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from thetaplan.errors import InputError
from thetaplan.optimizers import REGISTRY

_UsageError = typer.BadParameter.__base__  # click's UsageError: typer vendors click, so it is reached through typer


class _OneLineUsageErrors(TyperGroup):
    """Command-line mistakes (a value of the wrong type, an unknown option or command) as one ``error:`` line."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except _UsageError as exc:
            raise fail(exc.format_message()) from None


app = typer.Typer(
    cls=_OneLineUsageErrors,
    name="thetaplan",
    help="Plan, export, show and simulate UAV formation paths with angle-encoded PSO.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()
err_console = Console(stderr=True)


@app.callback()
def _root() -> None:
    """Plan, export, show and simulate UAV formation paths with angle-encoded PSO."""

EXIT_INPUT = 2
EXIT_INFEASIBLE = 3


def fail(message: str, code: int = EXIT_INPUT) -> typer.Exit:
    """Print one error line to stderr and return the Exit to raise."""
    err_console.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def reports_input_errors(command: Callable) -> Callable:
    """Turn :class:`InputError` from a command into one line on stderr and exit status 2."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except InputError as exc:
            raise fail(exc.line()) from None

    return wrapper


def progress_bar(total: int, description: str) -> Progress:
    """A rich progress bar, drawn only when stderr is a terminal."""
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
        console=err_console, disable=not err_console.is_terminal, transient=False,
    )


def _scenario_source(scenario: Optional[Path]) -> str:
    return str(scenario) if scenario is not None else "embedded bridge scenario"


AlgorithmOption = Annotated[
    Optional[str], typer.Option("--algorithm", "-a", help=f"Algorithm: {', '.join(REGISTRY)}.", show_default=False)
]


@app.command()
@reports_input_errors
def plan(
    scenario: Annotated[Optional[Path], typer.Argument(help="Scenario file (YAML, TOML, JSON). Default: the embedded bridge.")] = None,
    algorithm: AlgorithmOption = None,
    seed: Annotated[Optional[int], typer.Option(help="Random seed (default 0).")] = None,
    particles: Annotated[Optional[int], typer.Option(help="Swarm size N (default 100).")] = None,
    waypoints: Annotated[Optional[int], typer.Option(help="Free waypoints v (default 10).")] = None,
    iterations: Annotated[Optional[int], typer.Option(help="Iterations (default 300).")] = None,
    subdivisions: Annotated[Optional[int], typer.Option(help="Segments per leg for J2, J3 (default 8).")] = None,
    violation: Annotated[Optional[str], typer.Option(help="Violation model: paper or exact (default paper).")] = None,
    restarts: Annotated[Optional[int], typer.Option(
        help="Independent runs, seeds spawned from --seed; the plan is the best collision-free one (default 1).")] = None,
    cost: Annotated[Optional[str], typer.Option(
        help="Cost model: paper (eq. 8) or spso (the SPSO benchmark's J, docs/sites.md) (default paper).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Plan file to write.")] = Path("plan.json"),
) -> None:
    """Plan a collision-free formation path and write the plan JSON."""
    from thetaplan.atomic import check_writable
    from thetaplan.diagnose import prepare
    from thetaplan.planner import plan as run_plan

    site, settings, findings = prepare(
        scenario, algorithm=algorithm, seed=seed, particles=particles, waypoints=waypoints,
        iterations=iterations, subdivisions=subdivisions, violation=violation, restarts=restarts, cost=cost,
    )
    check_writable(out, inputs=(scenario,))
    report_findings(findings, _scenario_source(scenario))
    t0 = time.perf_counter()
    total = settings.restarts * settings.iterations
    with progress_bar(total, "planning") as bar:
        task = bar.add_task(f"{settings.algorithm}", total=total, status="")
        result = run_plan(site, settings, progress=lambda k, best: bar.update(task, completed=k, status=f"J={best:.2f}"))
    try:
        written = result.write(out)
    except OSError as exc:
        raise fail(f"{out}: cannot write the plan: {exc.strerror or exc}", 1) from None
    _print_summary(result, _scenario_source(scenario), written, time.perf_counter() - t0)
    if not result.feasible:
        raise fail(
            f"the plan is NOT collision-free (written to {written} with feasible: false): "
            f"{result.certificate.describe([u.name for u in result.uavs])}; more independent runs may find one: "
            f"--restarts {max(3, 2 * settings.restarts)}",
            EXIT_INFEASIBLE,
        )


def _print_summary(result, source: str, written: Path, wall_s: float) -> None:
    table = Table(title=f"thetaplan plan — {result.scenario.name} ({source})", show_header=False, box=None)
    table.add_column(style="bold")
    table.add_column()
    c = result.cost
    s = result.settings
    table.add_row("algorithm", f"{s.algorithm}  seed {s.seed}  {s.particles} particles × {len(result.history)} iterations")
    runs = result.extra.get("runs")
    if runs:
        costs = ", ".join("—" if r["cost"] is None else f"{r['cost']:.2f}" for r in runs)
        kept = runs[result.extra["kept_run"]]
        table.add_row("restarts", f"best of {len(runs)} runs (costs {costs}): run seed {kept['seed']}")
    table.add_row("cost J", f"{c['total']:.3f}")
    table.add_row("  length J1", f"{c['length']:.3f} m")
    table.add_row("  violation J2", f"{c['violation']:.3g}  ({'spso threats' if s.cost == 'spso' else s.violation + ' model'})")
    table.add_row("  altitude J3", f"{c['altitude']:.3f}")
    if "smoothness" in c:
        table.add_row("  smoothness J4", f"{c['smoothness']:.3f}  (spso cost)")
    band = result.certificate.band
    table.add_row("altitude band", "every UAV inside it" if not band else f"[yellow]{len(band)} excursions[/], the "
                  f"largest {max(b.excess for b in band):.2f} m ({result.uavs[band[0].uav].name} {band[0].where})")
    clearance = result.certificate.clearance
    table.add_row("clearance", f"{clearance:.2f} m to the nearest obstacle surface (need ≥ {result.scenario.formation.uav_radius} m)")
    verdict = "[green]yes — collision-free by the exact certificate[/]" if result.feasible else "[bold red]NO[/]"
    table.add_row("feasible", verdict)
    table.add_row("converged", f"iteration {result.iterations_to_converge} (within 0.1 % of the final best)")
    table.add_row("evaluations", f"{result.evaluations}")
    table.add_row("time", f"{result.elapsed_s:.2f} s optimiser, {wall_s:.2f} s in all")
    table.add_row("written", str(written))
    console.print(table)


# --- export ---


def _print_paths(paths: list[Path]) -> None:
    """The files a command wrote, one per line."""
    for path in paths:
        console.print(str(path), highlight=False, soft_wrap=True)


def _folder_option(path: Path, option: str) -> Path:
    """``path`` as an output folder: it must not be an existing file."""
    if path.exists() and not path.is_dir():
        raise InputError(path, option, "is a file, expected a folder")
    return path


def _refuse_infeasible(result, path: Path, force: bool) -> None:
    """Exit 3 unless the plan is collision-free or ``--force`` is given: an exported mission would be flown."""
    if not result.feasible and not force:
        raise fail(
            f"{path}: the plan is NOT collision-free (feasible: false): "
            f"{result.certificate.describe([u.name for u in result.uavs])}; refusing to export a mission that "
            f"would be flown (pass --force to export it anyway)",
            EXIT_INFEASIBLE,
        )


@app.command()
@reports_input_errors
def export(
    plan_file: Annotated[Path, typer.Argument(metavar="PLAN", help="Plan JSON written by `thetaplan plan`.")],
    formats: Annotated[str, typer.Option("--format", "-f", help="waypoints, plan, geojson, kml, csv (comma-separated) or all.")] = "all",
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write the files into.")] = Path("mission"),
    speed: Annotated[float, typer.Option(min=0.1, max=30.0, help="Cruise speed on the longest UAV path, m/s; the others are scaled to arrive together.")] = 5.0,
    end: Annotated[str, typer.Option(help="Last mission item: rtl (return to launch) or land (at the target).")] = "rtl",
    force: Annotated[bool, typer.Option("--force", help="Export even a plan that is not collision-free.")] = False,
    alt_frame: Annotated[str, typer.Option(
        help="Mission altitudes: relative (above home), terrain (MAV_FRAME_GLOBAL_TERRAIN_ALT) or amsl.")] = "relative",
) -> None:
    """Export a plan as ground-station missions (.waypoints, .plan), GeoJSON, KML and CSV."""
    from thetaplan.export import ExportOptions, export as write_exports, parse_formats
    from thetaplan.planner import read_plan

    if end not in ("rtl", "land"):
        raise InputError(None, "--end", f"must be 'rtl' or 'land' (got {end!r})")
    if alt_frame not in ("relative", "terrain", "amsl"):
        raise InputError(None, "--alt-frame", f"must be 'relative', 'terrain' or 'amsl' (got {alt_frame!r})")
    names = parse_formats(formats)
    _folder_option(out, "--out")
    result = read_plan(plan_file)
    _refuse_infeasible(result, plan_file, force)
    written = write_exports(result, names, out, ExportOptions(speed=speed, end=end, alt_frame=alt_frame), source=f"{plan_file}: site")
    _print_paths(written)
    if not result.feasible:
        err_console.print("[bold red]warning:[/] exported a plan that is NOT collision-free (--force)")


# --- show ---


@app.command()
@reports_input_errors
def show(
    plan_file: Annotated[Path, typer.Argument(metavar="PLAN", help="Plan JSON written by `thetaplan plan`.")],
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Folder for the PNG figures.")] = None,
    html: Annotated[Optional[Path], typer.Option("--html", help="Self-contained interactive HTML viewer to write.")] = None,
) -> None:
    """Draw a plan: PNG figures (--out DIR) and/or an interactive offline HTML viewer (--html FILE)."""
    from thetaplan.planner import read_plan

    if out is None and html is None:
        raise InputError(None, "--out/--html", "give --out DIR for PNG figures and/or --html FILE for the viewer")
    if out is not None:
        _folder_option(out, "--out")
    if html is not None and html.is_dir():
        raise InputError(html, "--html", "is a folder, expected an .html file name")
    result = read_plan(plan_file)
    written: list[Path] = []
    if out is not None:
        from thetaplan.plots import write_figures

        written += write_figures(result, out)
    if html is not None:
        from thetaplan.viewer import write_html

        written.append(write_html(result, html))
    _print_paths(written)
    if not result.feasible:
        err_console.print("[bold red]warning:[/] this plan is NOT collision-free (feasible: false)")


# --- simulate ---


@app.command()
@reports_input_errors
def simulate(
    plan_file: Annotated[Path, typer.Argument(metavar="PLAN", help="Plan JSON written by `thetaplan plan`.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for flight.csv, metrics.json and figures.")],
    engine: Annotated[str, typer.Option(help="Vehicle engine: builtin or rotorpy.")] = "builtin",
    wind: Annotated[Optional[str], typer.Option(metavar="VX,VY,VZ", help="Steady wind, m/s (default none).")] = None,
    gusts: Annotated[Optional[float], typer.Option(metavar="SIGMA", help="Gust σ per axis, m/s (default 0).")] = None,
    gps_noise: Annotated[Optional[str], typer.Option(metavar="SIGMA[,V]", help="GPS σ horizontal[,vertical], m (default 0.3,0.5).")] = None,
    loss: Annotated[Optional[float], typer.Option(metavar="P", help="Message loss probability (default 0.02).")] = None,
    latency: Annotated[Optional[float], typer.Option(metavar="S", help="Link latency, s (default 0.05).")] = None,
    jitter: Annotated[Optional[float], typer.Option(metavar="S", help="Extra delay, uniform in [0, S] (default 0.02).")] = None,
    rate: Annotated[Optional[float], typer.Option(metavar="HZ", help="Broadcast rate per UAV, Hz (default 10).")] = None,
    seed: Annotated[int, typer.Option(help="Random seed of noise, gusts and link.")] = 0,
) -> None:
    """Fly a plan in simulation (formation control over a simulated IoT link) and report planned vs flown."""
    from thetaplan.planner import read_plan
    from thetaplan.simulate import simulate as run_simulation
    from thetaplan.simulate.metrics import flight_metrics
    from thetaplan.simulate.options import sim_params
    from thetaplan.simulate.output import write_outputs

    params = sim_params(engine, wind, gusts, gps_noise, loss, latency, jitter, rate, seed)
    flight_plan = read_plan(plan_file)
    if not flight_plan.feasible:
        err_console.print(f"[yellow]warning:[/] {plan_file} is NOT collision-free as planned; simulating it anyway")
    names = [u.name for u in flight_plan.uavs]
    with progress_bar(100, "simulating") as bar:
        task = bar.add_task(params.engine, total=100, status="")
        flight = run_simulation(flight_plan, params, progress=lambda f: bar.update(task, completed=round(100 * f)))
    metrics = flight_metrics(flight, flight_plan.scenario, names)
    written = write_outputs(flight, metrics, flight_plan.scenario, names, out)
    _print_simulation_summary(metrics, out, written)
    if not metrics["collision_free"]:
        raise fail(f"the flown paths are NOT collision-free (clearance {metrics['min_obstacle_clearance']:.2f} m, "
                   f"closest UAVs {metrics['min_inter_uav_distance']:.2f} m); see {out / 'metrics.json'}",
                   EXIT_INFEASIBLE)


def _print_simulation_summary(m: dict, out: Path, written: list[Path]) -> None:
    per_uav = Table(title=f"thetaplan simulate — engine {m['engine']}, seed {m['seed']}")
    for column in ("UAV", "RMS err m", "max err m", "closest m", "clear m", "arrive s", "dist m"):
        per_uav.add_column(column, justify="right")
    fmt = lambda v, spec=".2f": "—" if v is None else format(v, spec)  # noqa: E731
    for u in m["uavs"]:
        per_uav.add_row(u["name"], fmt(u["rms_tracking_error"]), fmt(u["max_tracking_error"]),
                        fmt(u["rms_closest_point_error"]), fmt(u["min_obstacle_clearance"]), fmt(u["arrival_time"], ".1f"),
                        fmt(u["distance"], ".1f"))
    console.print(per_uav)
    table = Table(show_header=False, box=None)
    table.add_column(style="bold")
    table.add_column()
    verdict = "[green]yes[/]" if m["collision_free"] else "[bold red]NO[/]"
    table.add_row("collision-free", f"{verdict} (clearance {fmt(m['min_obstacle_clearance'])} m ≥ {m['uav_radius']} m, "
                  f"closest UAVs {m['min_inter_uav_distance']:.2f} m ≥ {2 * m['uav_radius']} m)")
    table.add_row("formation shape", f"max {fmt(m['formation_shape_error_max'])} m, RMS {fmt(m['formation_shape_error_rms'])} m")
    table.add_row("arrival", f"spread {fmt(m['arrival_time_spread'])} s, flight time {fmt(m['flight_time'], '.1f')} s"
                  + ("" if m["completed"] else " [bold red](not every UAV arrived)[/]"))
    link = m["link"]
    table.add_row("link", f"loss {link['loss_rate']:.1%}, mean delay {fmt(link['mean_delay_s'], '.3f')} s, "
                  f"mean state age {fmt(link['mean_state_age_s'], '.3f')} s")
    table.add_row("time", f"{m['elapsed_s']:.1f} s simulation")
    table.add_row("written", ", ".join(p.name for p in written) + f" in {out}")
    console.print(table)


# --- compare ---


@app.command()
@reports_input_errors
def compare(
    scenario: Annotated[Optional[Path], typer.Argument(help="Scenario file (YAML, TOML, JSON). Default: the embedded bridge.")] = None,
    algorithms: Annotated[str, typer.Option("--algorithms", help=f"Comma-separated algorithms ({', '.join(REGISTRY)}).")] = "theta-pso+cma-polish,pso",
    runs: Annotated[int, typer.Option(min=1, help="Seeded runs per algorithm.")] = 30,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for summary.json, runs.csv, table2.md, convergence.png.")] = Path("compare"),
    seed: Annotated[int, typer.Option(min=0, help="Root seed; every run's seed is spawned from it (see docs/compare.md).")] = 0,
    workers: Annotated[Optional[int], typer.Option(min=1, help="Worker processes (default: all cores; 1: in this process).", show_default=False)] = None,
    dask: Annotated[Optional[str], typer.Option(help="Run on Dask: 'local' (a LocalCluster) or tcp://HOST:PORT.", show_default=False)] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Keep the finished runs in --out and do the rest.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite a compare already in --out.")] = False,
    particles: Annotated[Optional[int], typer.Option(min=1, help="Swarm size N (default 100).")] = None,
    waypoints: Annotated[Optional[int], typer.Option(min=1, help="Free waypoints v (default 10).")] = None,
    iterations: Annotated[Optional[int], typer.Option(min=1, help="Iterations (default 300).")] = None,
    violation: Annotated[Optional[str], typer.Option(help="Violation model: paper or exact (default paper).")] = None,
) -> None:
    """Run many seeded plans of several algorithms with one budget and compare them (the paper's Table 2)."""
    from thetaplan.experiments import CompareInterrupted, Experiment, make_backend, run_compare
    from thetaplan.scenario import load_scenario

    if violation is not None and violation not in ("paper", "exact"):
        raise InputError(None, "--violation", f"must be 'paper' or 'exact' (got {violation!r})")
    site = load_scenario(scenario)
    names = [a.strip() for a in algorithms.split(",") if a.strip()]
    experiment = Experiment.resolve(
        site, names, runs, seed, particles=particles, waypoints=waypoints, iterations=iterations, violation=violation,
    )
    t0 = time.perf_counter()
    with progress_bar(runs * len(names), "runs") as bar:
        task = bar.add_task("runs", total=runs * len(names), status="")

        def show(finished: int, total: int, record) -> None:
            status = "" if record is None else f"{record.algorithm} #{record.index}: J={record.cost:.2f}"
            bar.update(task, completed=finished, status=status)

        try:
            result = run_compare(experiment, out, make_backend(workers, dask), resume=resume, force=force, progress=show)
        except CompareInterrupted as exc:
            raise fail(str(exc), 130) from None
    _print_compare(result.summary, result.written, time.perf_counter() - t0)


def _print_compare(summary: dict, written: list[Path], wall_s: float) -> None:
    table = Table(title=f"thetaplan compare — {summary['scenario']}, {summary['runs']} runs each, seed {summary['seed']}")
    for column in ("algorithm", "feasible", "min J", "median J", "max J", "length m", "converge it", "1 % of best",
                   "time s"):
        table.add_column(column, justify="left" if column == "algorithm" else "right", no_wrap=column == "algorithm")
    for name, a in summary["algorithms"].items():
        c, it, best = a["cost"], a["iterations_to_converge"], a["iterations_to_best"]
        feasible = f"{a['feasible']}/{a['runs']}"
        table.add_row(
            name, feasible if a["feasible"] == a["runs"] else f"[bold red]{feasible}[/]", f"{c['min']:.2f}",
            f"{c['median']:.2f}", f"{c['max']:.2f}", f"{a['median_length']:.2f}",
            f"{it['median']:.0f} [{it['q1']:.0f}–{it['q3']:.0f}]",
            f"{best['median']:.0f} ({best['reached']})" if best["median"] is not None else "never",
            f"{a['median_elapsed_s']:.2f}",
        )
    console.print(table)
    console.print(
        "medians; converge it = iterations to within 0.1 % of the run's final best, interquartile range in brackets; "
        "1 % of best = iterations to within 1 % of the best cost of any run (runs that got there)", highlight=False,
    )
    for t in summary["tests"]:
        p_cost, p_iter = ("undefined" if t[k]["p"] is None else f"{t[k]['p']:.3g}" for k in ("cost", "iterations_to_converge"))
        console.print(
            f"two-sided Mann–Whitney U, {t['a']} vs {t['b']}: final cost p = {p_cost}, "
            f"iterations to converge p = {p_iter}", highlight=False,
        )
    console.print(f"wall time {wall_s:.1f} s; written:", highlight=False)
    for path in written:
        console.print(f"  {path}", highlight=False, soft_wrap=True)


# --- benchmark ---


@app.command()
@reports_input_errors
def benchmark(
    scenarios: Annotated[Optional[list[str]], typer.Argument(help="Scenario files; a name of an embedded scenario (bridge, christmas-island-spso) is that one (default: bridge).", show_default=False)] = None,
    algorithms: Annotated[Optional[str], typer.Option("--algorithms", help="Comma-separated algorithms; the first is tested against the others (default: all of docs/benchmark.md).", show_default=False)] = None,
    particles: Annotated[int, typer.Option(min=4, help="Population of every algorithm.")] = 30,
    iterations: Annotated[int, typer.Option(min=2, help="Iterations: the budget is particles × iterations evaluations.")] = 100,
    runs: Annotated[int, typer.Option(min=5, help="Held-out seeds per algorithm and scenario.")] = 30,
    trials: Annotated[int, typer.Option(min=1, help="Tuning trials per algorithm and scenario (optuna).")] = 8,
    tuning_seeds: Annotated[int, typer.Option(min=1, help="Runs per tuning trial (seeds apart from the held-out ones).")] = 3,
    like_for_like: Annotated[bool, typer.Option("--like-for-like/--no-like-for-like", help="Also θ-PSO vs PSO at equal hyper-parameters on the bridge, 100 × 300.")] = True,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="KEY=VALUE planner setting for every run, e.g. violation=exact.", show_default=False)] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the report, figures and each scenario's compare.")] = Path("benchmark"),
    seed: Annotated[int, typer.Option(min=0, help="Root seed of tuning and held-out seeds.")] = 0,
    workers: Annotated[Optional[int], typer.Option(min=1, help="Worker processes (default: all cores; 1: in this process).", show_default=False)] = None,
    dask: Annotated[Optional[str], typer.Option(help="Run on Dask: 'local' (a LocalCluster) or tcp://HOST:PORT.", show_default=False)] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Keep the tuning and finished runs in --out and do the rest.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite a benchmark already in --out.")] = False,
) -> None:
    """Tune every algorithm alike, run held-out seeds at one budget, and test the differences (docs/benchmark.md)."""
    from thetaplan import benchmark as bench
    from thetaplan.experiments import make_backend

    sites = bench.load_scenarios(scenarios or [])
    names = tuple(a.strip() for a in algorithms.split(",") if a.strip()) if algorithms else bench.DEFAULT_ALGORITHMS
    protocol = bench.Protocol(names, particles, iterations, runs, trials, tuning_seeds, seed,
                              bench.parse_overrides(set_ or []))
    t0 = time.perf_counter()
    with progress_bar(1, "benchmark") as bar:
        task = bar.add_task("benchmark", total=1, status="")

        def show(phase: str, finished: int, total: int) -> None:
            bar.update(task, completed=finished, total=total, status=phase)

        result = bench.run_benchmark(sites, protocol, out, lambda: make_backend(workers, dask), resume=resume,
                                     force=force, progress=show)
        if like_for_like:
            bar.update(task, status="like-for-like")
            bench.like_for_like(bench.load_scenarios([])[0], out / "like-for-like", lambda: make_backend(workers, dask),
                                runs=runs, seed=seed)
    overall = result.stats["all scenarios"]["friedman"]
    ranks = ", ".join(f"{k} {v:.2f}" for k, v in sorted(overall["mean_ranks"].items(), key=lambda kv: kv[1]))
    console.print(f"Friedman p = {overall['p']:.3g}; mean ranks (1 = lowest cost): {ranks}", highlight=False)
    console.print(f"wall time {time.perf_counter() - t0:.1f} s; written:", highlight=False)
    _print_paths(result.written)


# --- validate ---


def report_findings(findings, source: str) -> None:
    """Stop with exit 2 on a certain finding; print each doubtful one as a warning line on stderr."""
    from thetaplan.diagnose import refusal

    error = refusal(findings, source)
    if error is not None:
        raise error
    for f in findings:
        err_console.print(f"[bold yellow]warning:[/] {escape(f'{source}: {f.field}: {f.problem}')}", highlight=False,
                          soft_wrap=True)


@app.command()
@reports_input_errors
def validate(
    scenario: Annotated[Optional[Path], typer.Argument(help="Scenario file (YAML, TOML, JSON). Default: the embedded bridge.")] = None,
    plan_file: Annotated[Optional[Path], typer.Option("--plan", help="Also check this plan file (against SCENARIO if given).")] = None,
    violation: Annotated[Optional[str], typer.Option(help="Violation model: paper or exact (default: the scenario's).")] = None,
) -> None:
    """Check a scenario (and a plan) without planning; exit 2 if planning cannot succeed, 3 if the plan collides."""
    from thetaplan.diagnose import certain, prepare
    from thetaplan.planner import check_plan_matches, read_plan

    if plan_file is not None:
        made = read_plan(plan_file)
        if scenario is None:
            return _validate_plan(made, plan_file)
    site, settings, findings = prepare(scenario, violation=violation)
    if plan_file is not None:
        check_plan_matches(made, site, plan_file)
        _validate_plan(made, plan_file)
    source = _scenario_source(scenario)
    if not findings:
        console.print(f"{source}: no findings ({settings.violation} violation model)", soft_wrap=True)
        return
    table = Table(title=f"thetaplan validate — {source} ({settings.violation} violation model)")
    for column in ("severity", "field", "finding"):
        table.add_column(column)
    for f in findings:
        style = "bold red" if f.severity == "certain" else "yellow"
        table.add_row(f"[{style}]{f.severity}[/]", escape(f.field), escape(f.problem))
    console.print(table)
    if certain(findings):
        raise fail(f"{source}: {len(certain(findings))} certain finding(s): planning cannot succeed")


def _validate_plan(made, source: Path) -> None:
    """Print a plan's verdict; exit 3 if its certificate fails."""
    if not made.feasible:
        raise fail(f"{source}: the plan is NOT collision-free: {made.certificate.describe([u.name for u in made.uavs])}",
                   EXIT_INFEASIBLE)
    console.print(f"{source}: plan for {made.scenario.name!r} is consistent and collision-free "
                  f"(clearance {made.certificate.clearance:.2f} m)", soft_wrap=True)


def main() -> None:
    """Entry point of the ``thetaplan`` script."""
    try:
        app()
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)
