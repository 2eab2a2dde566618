"""The ``thetaplan`` command line (typer + rich). Bad input exits 2 with one line; a colliding plan exits 3."""

from __future__ import annotations

import functools
import math
import os
import sys
import time
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer
from typer.core import TyperGroup
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from thetaplan.errors import InputError, Interrupted, caused_by_interrupt, literal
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
console = Console(emoji=False)  # emoji=False: a ":name:" in user text stays text
err_console = Console(stderr=True, emoji=False)


@app.callback()
def _root() -> None:
    """Plan, export, show and simulate UAV formation paths with angle-encoded PSO."""

EXIT_INPUT = 2
EXIT_INFEASIBLE = 3
EXIT_INTERRUPTED = 130


def fail(message: str, code: int = EXIT_INPUT) -> typer.Exit:
    """Print one error line to stderr and return the Exit to raise."""
    err_console.print(f"[bold red]error:[/] {literal(message)}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def warn(message: str) -> None:
    """One warning line on stderr (``message`` is shown literally)."""
    err_console.print(f"[bold yellow]warning:[/] {literal(message)}", highlight=False, soft_wrap=True)


def say(text: str) -> None:
    """One line on stdout, shown literally (paths and names the user chose)."""
    console.print(literal(text), highlight=False, soft_wrap=True)


_reported_interrupts: list[BaseException] = []  # the interrupts a command has already reported (see main)


def _interrupted(exc: BaseException, first_written: int) -> typer.Exit:
    """Ctrl-C or SIGTERM: one line saying what was kept (docs/errors.md), exit 130."""
    from thetaplan.atomic import WRITTEN

    _reported_interrupts.append(exc)
    if isinstance(exc, Interrupted) and str(exc):
        return fail(str(exc), EXIT_INTERRUPTED)
    kept = WRITTEN[first_written:]
    what = f"kept {', '.join(map(str, kept))}" if kept else "kept every file as it was, nothing half-written"
    return fail(f"interrupted: {what}", EXIT_INTERRUPTED)


def reports_input_errors(command: Callable) -> Callable:
    """Turn :class:`InputError` from a command into one line on stderr and exit status 2; Ctrl-C into one line and
    exit 130; an output that fails while being written (disk full) into one line and exit 1."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        from thetaplan.atomic import WRITTEN

        first_written = len(WRITTEN)
        try:
            return command(*args, **kwargs)
        except InputError as exc:
            raise fail(exc.line()) from None
        except typer.Exit:
            raise
        except OSError as exc:
            where = f"{exc.filename}: " if exc.filename else ""
            raise fail(f"{where}cannot write: {exc.strerror or exc}", 1) from None
        except BaseException as exc:  # noqa: BLE001 (Ctrl-C, also as numba's SystemError inside a compiled call)
            if caused_by_interrupt(exc):
                raise _interrupted(exc, first_written) from None
            raise

    return wrapper


PROGRESS_LINE_S = 10.0  # without a terminal, a progress line every this many seconds (none for shorter work)


class _ProgressLines:
    """What :func:`progress_bar` gives when stderr is not a terminal: a plain line now and then, never a bar."""

    def __init__(self, description: str):
        self.description, self.tasks, self.t0 = description, {}, time.monotonic()
        self.last = self.t0

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def add_task(self, name: str, total: int, status: str = "") -> int:
        self.tasks[len(self.tasks)] = (name, total)
        return len(self.tasks) - 1

    def update(self, task: int, completed: int = 0, status: str = "") -> None:
        now = time.monotonic()
        if now - self.last >= PROGRESS_LINE_S:
            self.last = now
            name, total = self.tasks[task]
            err_console.print(literal(f"{self.description}: {name} {completed}/{total} {status} "
                                      f"({now - self.t0:.0f} s)"), highlight=False, soft_wrap=True)


def progress_bar(total: int, description: str) -> Progress | _ProgressLines:
    """A rich progress bar when stderr is a terminal; else a progress line every :data:`PROGRESS_LINE_S` seconds."""
    if not err_console.is_terminal:
        return _ProgressLines(description)
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
        console=err_console, transient=False,
    )


def _scenario_source(scenario: Optional[Path]) -> str:
    return str(scenario) if scenario is not None else "embedded bridge scenario"


MaxMemoryOption = Annotated[Optional[float], typer.Option(
    "--max-memory", metavar="GIB", help="Refuse work estimated to need more memory than this, GiB (default 4).",
    show_default=False)]


def _check_budget(budget, max_memory: Optional[float]) -> None:
    """Refuse work estimated above the memory limit (exit 2); announce it when it will take over a minute."""
    from thetaplan.budget import ANNOUNCE_S, check, describe_time

    check(budget, max_memory)
    if budget.seconds > ANNOUNCE_S:
        err_console.print(literal(f"estimate: {budget.what} will take about {describe_time(budget.seconds)} "
                                  f"(lower {budget.lowers} to shorten it)"), highlight=False, soft_wrap=True)


def _plan_budget(site, settings):
    from thetaplan.budget import plan_budget

    return plan_budget(len(site.obstacles), settings.particles, settings.waypoints, settings.iterations,
                       settings.subdivisions, settings.restarts)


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
    out: Annotated[Path, typer.Option("--out", "-o", help="Plan file to write.")] = Path("plan.json"),
    force: Annotated[bool, typer.Option("--force", help="Replace a collision-free --out even by a plan that is not.")] = False,
    max_memory: MaxMemoryOption = None,
) -> None:
    """Plan a collision-free formation path and write the plan JSON."""
    from thetaplan.atomic import check_target
    from thetaplan.diagnose import prepare
    from thetaplan.planner import plan as run_plan

    site, settings, findings = prepare(
        scenario, algorithm=algorithm, seed=seed, particles=particles, waypoints=waypoints,
        iterations=iterations, subdivisions=subdivisions, violation=violation, restarts=restarts,
    )
    check_target(out, inputs=(scenario,))
    keep = None if force else _feasible_plan_at(out)
    if keep is not None:
        check_target(keep, "--out", inputs=(scenario,))
    report_findings(findings, _scenario_source(scenario))
    _check_budget(_plan_budget(site, settings), max_memory)
    t0 = time.perf_counter()
    total = settings.restarts * settings.iterations
    with progress_bar(total, "planning") as bar:
        task = bar.add_task(f"{settings.algorithm}", total=total, status="")
        result = run_plan(site, settings, progress=lambda k, best: bar.update(task, completed=k, status=f"J={best:.2f}"))
    target = keep if keep is not None and not result.feasible else out
    try:
        written = result.write(target)
    except OSError as exc:
        raise fail(f"{target}: cannot write the plan: {exc.strerror or exc}", 1) from None
    _print_summary(result, _scenario_source(scenario), written, time.perf_counter() - t0)
    if not result.feasible:
        kept = f"; {out}, a collision-free plan, is kept (--force replaces it)" if target != out else ""
        raise fail(
            f"the plan is NOT collision-free (written to {written} with feasible: false{kept}): "
            f"{result.certificate.describe([u.name for u in result.uavs])}; more independent runs may find one: "
            f"--restarts {max(3, 2 * settings.restarts)}",
            EXIT_INFEASIBLE,
        )


def _feasible_plan_at(out: Path) -> Path | None:
    """Where a plan that is not collision-free goes if ``out`` holds a collision-free plan (which it must not
    silently replace): ``NAME.infeasible.json`` beside it; None if ``out`` holds no such plan."""
    import json

    try:
        data = json.loads(out.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if isinstance(data, dict) and data.get("format") == "thetaplan-plan/1" and data.get("feasible") is True:
        return out.with_name(f"{out.stem}.infeasible{out.suffix or '.json'}")
    return None


def _print_summary(result, source: str, written: Path, wall_s: float) -> None:
    table = Table(title=literal(f"thetaplan plan — {result.scenario.name} ({source})"), show_header=False, box=None)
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
    table.add_row("  violation J2", f"{c['violation']:.3g}  ({s.violation} model)")
    table.add_row("  altitude J3", f"{c['altitude']:.3f}")
    table.add_row("clearance", _clearance_text(result.certificate.clearance, result.scenario.formation.uav_radius))
    verdict = "[green]yes — collision-free by the exact certificate[/]" if result.feasible else "[bold red]NO[/]"
    table.add_row("feasible", verdict)
    table.add_row("converged", f"iteration {result.iterations_to_converge} (within 0.1 % of the final best)")
    table.add_row("evaluations", f"{result.evaluations}")
    table.add_row("time", f"{result.elapsed_s:.2f} s optimiser, {wall_s:.2f} s in all")
    table.add_row("written", literal(written))
    console.print(table)


def _clearance_text(clearance: float, uav_radius: float) -> str:
    """The certificate's clearance in words; infinite means that no obstacle is at any altitude a UAV flies."""
    if math.isinf(clearance):
        return f"no obstacle at the altitudes flown (need ≥ {uav_radius:g} m)"
    return f"{clearance:.2f} m to the nearest obstacle surface (need ≥ {uav_radius:g} m)"


# --- export ---


def _print_paths(paths: list[Path]) -> None:
    """The files a command wrote, one per line."""
    for path in paths:
        say(str(path))


def _refuse_infeasible(result, path: Path, force: bool) -> None:
    """Exit 3 unless the plan is collision-free or ``--force`` is given: an exported mission would be flown."""
    if not result.feasible and not force:
        raise fail(
            f"{path}: the plan is NOT collision-free (feasible: false): "
            f"{result.certificate.describe([u.name for u in result.uavs])}; refusing to export a mission that "
            f"would be flown (pass --force to export it anyway)",
            EXIT_INFEASIBLE,
        )


def _read_plan_for(plan_file: Path, scenario: Optional[Path]):
    """The plan, checked against ``scenario`` if given (a plan file can be edited: docs/errors.md, "Trust")."""
    from thetaplan.planner import check_plan_matches, read_plan

    result = read_plan(plan_file)
    if scenario is not None:
        from thetaplan.scenario import load_scenario

        check_plan_matches(result, load_scenario(scenario), plan_file)
    return result


def _note_own_site(plan_file: Path, scenario: Optional[Path]) -> None:
    """Say plainly, after the work, when a plan was certified against the site stored in it only."""
    if scenario is None:
        err_console.print(literal(f"note: {plan_file}: certified against the site stored in the plan file only; "
                                  "give --scenario SITE to check it against your site"), highlight=False,
                          soft_wrap=True)


ScenarioOption = Annotated[Optional[Path], typer.Option(
    "--scenario", "-s", help="The scenario the plan was made for: check that the plan's site is this one.")]


@app.command()
@reports_input_errors
def export(
    plan_file: Annotated[Path, typer.Argument(metavar="PLAN", help="Plan JSON written by `thetaplan plan`.")],
    formats: Annotated[str, typer.Option("--format", "-f", help="waypoints, plan, geojson, kml, csv (comma-separated) or all.")] = "all",
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write the files into.")] = Path("mission"),
    speed: Annotated[float, typer.Option(help="Cruise speed on the longest UAV path, 0.1-30 m/s; the others are scaled to arrive together.")] = 5.0,
    end: Annotated[str, typer.Option(help="Last mission item: rtl (return to launch) or land (at the target).")] = "rtl",
    force: Annotated[bool, typer.Option("--force", help="Export even a plan that is not collision-free.")] = False,
    scenario: ScenarioOption = None,
) -> None:
    """Export a plan as ground-station missions (.waypoints, .plan), GeoJSON, KML and CSV."""
    from thetaplan.atomic import check_folder, check_targets
    from thetaplan.export import ExportOptions, parse_formats, render, write_files

    if end not in ("rtl", "land"):
        raise InputError(None, "--end", f"must be 'rtl' or 'land' (got {end!r})")
    if not (math.isfinite(speed) and 0.1 <= speed <= 30.0):
        raise InputError(None, "--speed", f"must be a finite number in [0.1, 30] m/s (got {speed})")
    names = parse_formats(formats)
    check_folder(out, "--out")
    result = _read_plan_for(plan_file, scenario)
    _refuse_infeasible(result, plan_file, force)
    files = render(result, names, ExportOptions(speed=speed, end=end), source=f"{plan_file}: site")
    check_targets([out / name for name in files], "--out", inputs=(plan_file, scenario))
    _print_paths(write_files(files, out))
    _note_own_site(plan_file, scenario)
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
    from thetaplan.atomic import all_or_nothing, check_folder, check_target, check_targets
    from thetaplan.planner import read_plan

    if out is None and html is None:
        raise InputError(None, "--out/--html", "give --out DIR for PNG figures and/or --html FILE for the viewer")
    if out is not None:
        check_folder(out, "--out")
    if html is not None:
        check_target(html, "--html", inputs=(plan_file,))
    result = read_plan(plan_file)
    written: list[Path] = []
    with all_or_nothing():
        if out is not None:
            from thetaplan.plots import figure_paths, write_figures

            check_targets(figure_paths(result, out).values(), "--out", inputs=(plan_file, html))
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
    max_memory: MaxMemoryOption = None,
    scenario: ScenarioOption = None,
) -> None:
    """Fly a plan in simulation (formation control over a simulated IoT link) and report planned vs flown."""
    from thetaplan.atomic import check_folder, check_targets
    from thetaplan.simulate import simulate as run_simulation
    from thetaplan.simulate.metrics import flight_metrics
    from thetaplan.simulate.options import sim_params
    from thetaplan.simulate.output import output_paths, write_outputs
    from thetaplan.simulate.run import flight_budget

    params = sim_params(engine, wind, gusts, gps_noise, loss, latency, jitter, rate, seed)
    check_folder(out, "--out")
    check_targets(output_paths(out), "--out", inputs=(plan_file, scenario))
    flight_plan = _read_plan_for(plan_file, scenario)
    _check_budget(flight_budget(flight_plan, params), max_memory)
    if not flight_plan.feasible:
        warn(f"{plan_file} is NOT collision-free as planned; simulating it anyway")
    names = [u.name for u in flight_plan.uavs]
    with progress_bar(100, "simulating") as bar:
        task = bar.add_task(params.engine, total=100, status="")
        flight = run_simulation(flight_plan, params, progress=lambda f: bar.update(task, completed=round(100 * f)))
    metrics = flight_metrics(flight, flight_plan.scenario, names)
    written = write_outputs(flight, metrics, flight_plan.scenario, names, out)
    _print_simulation_summary(metrics, out, written)
    _note_own_site(plan_file, scenario)
    if not metrics["collision_free"]:
        raise fail(f"the flown paths are NOT collision-free (clearance {metrics['min_obstacle_clearance']:.2f} m, "
                   f"closest UAVs {metrics['min_inter_uav_distance']:.2f} m); see {out / 'metrics.json'}",
                   EXIT_INFEASIBLE)
    if not metrics["completed"]:
        raise fail(f"the simulated flight did not complete: not every UAV reached its target; see "
                   f"{out / 'metrics.json'}", EXIT_INFEASIBLE)


def _print_simulation_summary(m: dict, out: Path, written: list[Path]) -> None:
    per_uav = Table(title=literal(f"thetaplan simulate — engine {m['engine']}, seed {m['seed']}"))
    for column in ("UAV", "RMS err m", "max err m", "closest m", "clear m", "arrive s", "dist m"):
        per_uav.add_column(column, justify="right")
    fmt = lambda v, spec=".2f": "—" if v is None else format(v, spec)  # noqa: E731
    for u in m["uavs"]:
        per_uav.add_row(literal(u["name"]), fmt(u["rms_tracking_error"]), fmt(u["max_tracking_error"]),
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
    table.add_row("written", literal(", ".join(p.name for p in written) + f" in {out}"))
    console.print(table)


# --- compare ---


@app.command()
@reports_input_errors
def compare(
    scenario: Annotated[Optional[Path], typer.Argument(help="Scenario file (YAML, TOML, JSON). Default: the embedded bridge.")] = None,
    algorithms: Annotated[str, typer.Option("--algorithms", help=f"Comma-separated algorithms ({', '.join(REGISTRY)}).")] = "theta-pso,pso",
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
    max_memory: MaxMemoryOption = None,
) -> None:
    """Run many seeded plans of several algorithms with one budget and compare them (the paper's Table 2)."""
    from thetaplan.experiments import Experiment, make_backend, run_compare
    from thetaplan.scenario import load_scenario

    if violation is not None and violation not in ("paper", "exact"):
        raise InputError(None, "--violation", f"must be 'paper' or 'exact' (got {violation!r})")
    site = load_scenario(scenario)
    names = [a.strip() for a in algorithms.split(",") if a.strip()]
    experiment = Experiment.resolve(
        site, names, runs, seed, particles=particles, waypoints=waypoints, iterations=iterations, violation=violation,
    )
    _check_compare_budget(experiment, workers, dask, max_memory)
    t0 = time.perf_counter()
    with progress_bar(runs * len(names), "runs") as bar:
        task = bar.add_task("runs", total=runs * len(names), status="")

        def show(finished: int, total: int, record) -> None:
            status = "" if record is None else f"{record.algorithm} #{record.index}: J={record.cost:.2f}"
            bar.update(task, completed=finished, status=status)

        result = run_compare(experiment, out, make_backend(workers, dask), resume=resume, force=force, progress=show)
    _print_compare(result.summary, result.written, time.perf_counter() - t0)


def _check_compare_budget(experiment, workers: Optional[int], dask: Optional[str], max_memory: Optional[float]) -> None:
    """Every local worker holds one run at a time: memory is the largest run's times the local workers; time is
    the sum of the runs spread over them."""
    import dataclasses
    import os

    budgets = [_plan_budget(experiment.scenario, s) for s in experiment.settings]
    local = 1 if dask is not None and dask != "local" else min(workers or os.cpu_count() or 1, experiment.runs * len(budgets))
    largest = max(budgets, key=lambda b: b.bytes)
    seconds = sum(b.seconds for b in budgets) * experiment.runs / local
    _check_budget(dataclasses.replace(largest, what=f"the compare ({local} worker(s))", bytes=largest.bytes * local,
                                      seconds=seconds, lowers=f"--workers, {largest.lowers.replace(' or --restarts', '')} or --runs"),
                  max_memory)


def _print_compare(summary: dict, written: list[Path], wall_s: float) -> None:
    table = Table(title=literal(f"thetaplan compare — {summary['scenario']}, {summary['runs']} runs each, seed {summary['seed']}"))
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
        say(f"  {path}")


# --- validate ---


def report_findings(findings, source: str) -> None:
    """Stop with exit 2 on a certain finding; print each doubtful one as a warning line on stderr."""
    from thetaplan.diagnose import refusal

    error = refusal(findings, source)
    if error is not None:
        raise error
    for f in findings:
        warn(f"{source}: {f.field}: {f.problem}")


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
            return _validate_plan(made, plan_file, "against the site stored in the plan file only; give SCENARIO "
                                  "to check it against your site")
    site, settings, findings = prepare(scenario, violation=violation)
    if plan_file is not None:
        check_plan_matches(made, site, plan_file)
        _validate_plan(made, plan_file, f"against {_scenario_source(scenario)}")
    source = _scenario_source(scenario)
    if not findings:
        say(f"{source}: no findings ({settings.violation} violation model)")
        return
    table = Table(title=literal(f"thetaplan validate — {source} ({settings.violation} violation model)"))
    for column in ("severity", "field", "finding"):
        table.add_column(column)
    for f in findings:
        style = "bold red" if f.severity == "certain" else "yellow"
        table.add_row(f"[{style}]{f.severity}[/]", literal(f.field), literal(f.problem))
    console.print(table)
    if certain(findings):
        raise fail(f"{source}: {len(certain(findings))} certain finding(s): planning cannot succeed")


def _validate_plan(made, source: Path, against: str) -> None:
    """Print a plan's verdict, saying what it was certified ``against``; exit 3 if its certificate fails."""
    if not made.feasible:
        raise fail(f"{source}: the plan is NOT collision-free: {made.certificate.describe([u.name for u in made.uavs])}",
                   EXIT_INFEASIBLE)
    clearance = _clearance_text(made.certificate.clearance, made.scenario.formation.uav_radius)
    say(f"{source}: plan for {made.scenario.name!r} is consistent and collision-free ({clearance}), certified "
        f"{against}")


def _exit_interrupted() -> None:
    """Leave at once with the one interrupt line: a Ctrl-C that struck outside a command (while a library loaded,
    while typer parsed the options) may have left the interpreter marked as killed by SIGINT."""
    err_console.print("error: interrupted: nothing written", highlight=False)
    _exit_now(EXIT_INTERRUPTED)


def _exit_now(code: int) -> None:
    """Exit with ``code`` without the interpreter's shutdown, which after a KeyboardInterrupt that passed through
    a library's embedded interpreter calls can replace the status by death-by-SIGINT (-2)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def main() -> None:
    """Entry point of the ``thetaplan`` script."""
    from thetaplan.interrupts import install

    install()  # SIGINT, SIGTERM and SIGHUP raise KeyboardInterrupt, held while compiled code runs
    try:
        code = app(standalone_mode=False)  # typer would turn a Ctrl-C outside a command into a silent exit 130
    except _UsageError.__base__ as exc:  # click's ClickException outside a command, e.g. an unknown option
        if not exc.format_message().strip():  # no arguments: typer has printed the help
            sys.exit(exc.exit_code)
        code = fail(exc.format_message(), exc.exit_code).exit_code
    except typer.Abort:
        code = fail("aborted (end of input)", 1).exit_code
    except BaseException as exc:
        if not caused_by_interrupt(exc):
            raise
        _exit_interrupted()
    if code == EXIT_INTERRUPTED:
        if not _reported_interrupts:
            err_console.print("error: interrupted: nothing written", highlight=False)
        _exit_now(EXIT_INTERRUPTED)
    sys.exit(code if isinstance(code, int) else 0)
