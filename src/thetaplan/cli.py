"""The ``thetaplan`` command line (typer + rich). Bad input exits 2 with one line; a colliding plan exits 3."""

from __future__ import annotations

import dataclasses
import functools
import sys
import time
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer
from typer.core import TyperGroup
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from thetaplan.cli_output import JsonOption, Output, QuietOption, key_value_table, make_console, numeric_table
from thetaplan.errors import InputError
from thetaplan.formation import CRUISE_SPEED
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
    context_settings={"help_option_names": ["-h", "--help"]},
)
console = make_console()
err_console = make_console(stderr=True)


def _print_version(value: bool) -> None:
    if value:
        from thetaplan import __version__

        console.print(f"thetaplan {__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", "-V", is_eager=True, callback=_print_version,
                                          help="Print the version and exit.")] = False,
) -> None:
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


def progress_bar(total: int, description: str, output: Output | None = None) -> Progress:
    """A rich progress bar, drawn only when stderr is a terminal (and not with ``--quiet``/``--json``)."""
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
        console=err_console, disable=not err_console.is_terminal or (output is not None and not output.human),
        transient=False,
    )


def _scenario_source(scenario: Optional[Path]) -> str:
    return str(scenario) if scenario is not None else "embedded bridge scenario"


SpeedOption = Annotated[float, typer.Option(
    min=0.1, max=30.0, help="Cruise speed on the longest UAV path, m/s; the others are scaled to arrive together.")]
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
    subdivisions: Annotated[Optional[int], typer.Option(
        help="Segments per leg where obstacles and the altitude band are checked (default 8).")] = None,
    violation: Annotated[Optional[str], typer.Option(help="Violation model: paper or exact (default paper).")] = None,
    restarts: Annotated[Optional[int], typer.Option(
        help="Independent runs, seeds spawned from --seed; the plan is the best collision-free one (default 1).")] = None,
    cost: Annotated[Optional[str], typer.Option(
        help="Cost model: paper (length + weighted violation + altitude) or spso (the SPSO benchmark's cost) (default paper).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Plan file to write.")] = Path("plan.json"),
    quiet: QuietOption = False,
    as_json: JsonOption = False,
) -> None:
    """Plan a collision-free formation path and write the plan JSON."""
    from thetaplan.atomic import check_writable
    from thetaplan.diagnose import prepare
    from thetaplan.planner import plan as run_plan

    output = Output(as_json, quiet)
    site, settings, findings = prepare(
        scenario, algorithm=algorithm, seed=seed, particles=particles, waypoints=waypoints,
        iterations=iterations, subdivisions=subdivisions, violation=violation, restarts=restarts, cost=cost,
    )
    check_writable(out, inputs=(scenario,))
    report_findings(findings, _scenario_source(scenario))
    t0 = time.perf_counter()
    total = settings.restarts * settings.iterations
    with progress_bar(total, "planning", output) as bar:
        task = bar.add_task(f"{settings.algorithm}", total=total, status="")
        result = run_plan(site, settings, progress=lambda k, best: bar.update(task, completed=k, status=f"J={best:.2f}"))
    try:
        written = result.write(out)
    except OSError as exc:
        raise fail(f"{out}: cannot write the plan: {exc.strerror or exc}", 1) from None
    wall_s = time.perf_counter() - t0
    output.print(_plan_table(result, _scenario_source(scenario), written, wall_s))
    output.emit(_plan_json(result, _scenario_source(scenario), written, wall_s))
    if not result.feasible:
        raise fail(
            f"the plan is NOT collision-free (written to {written} with feasible: false): "
            f"{result.certificate.describe([u.name for u in result.uavs])}; more independent runs may find one: "
            f"--restarts {max(3, 2 * settings.restarts)}",
            EXIT_INFEASIBLE,
        )


def _plan_table(result, source: str, written: Path, wall_s: float) -> Table:
    table = key_value_table(f"thetaplan plan — {result.scenario.name} ({source})")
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
    return table


def _plan_json(result, source: str, written: Path, wall_s: float) -> dict:
    """``plan --json``: the summary's numbers (the plan file holds the paths)."""
    s = result.settings
    return {
        "command": "plan", "scenario": result.scenario.name, "source": source, "written": str(written),
        "algorithm": s.algorithm, "seed": s.seed, "particles": s.particles, "iterations": len(result.history),
        "violation_model": s.violation, "cost": result.cost, "feasible": result.feasible,
        "clearance": result.certificate.clearance, "uav_radius": result.scenario.formation.uav_radius,
        "conflicts": [dataclasses.asdict(c) for c in result.certificate.conflicts],
        "iterations_to_converge": result.iterations_to_converge, "evaluations": result.evaluations,
        "elapsed_s": result.elapsed_s, "wall_s": wall_s, **result.extra,
    }


# --- init ---


@app.command()
@reports_input_errors
def init(
    folder: Annotated[Path, typer.Argument(metavar="[DIR]", help="Folder to write site.yaml into (default: here).")] = Path("."),
    force: Annotated[bool, typer.Option("--force/--no-force", help="Overwrite an existing site.yaml.")] = False,
) -> None:
    """Write a commented template scenario (the bridge) as DIR/site.yaml, to edit into your own site."""
    from importlib.resources import files

    from thetaplan.atomic import check_writable, write_text_atomic

    _folder_option(folder, "DIR")
    target = folder / "site.yaml"
    if target.exists() and not force:
        raise InputError(target, None, "already exists; pass --force to overwrite it")
    check_writable(target, "DIR")
    text = files("thetaplan").joinpath("data", "template.yaml").read_text(encoding="utf-8")
    written = write_text_atomic(target, text)
    console.print(str(written), markup=False, highlight=False, soft_wrap=True)
    err_console.print(f"next: thetaplan validate {written} && thetaplan plan {written}", markup=False, highlight=False,
                      soft_wrap=True)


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
    formats: Annotated[str, typer.Option("--format", "-f", help="waypoints, plan, geojson, kml, kmz, csv (comma-separated) or all.")] = "all",
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write the files into.")] = Path("mission"),
    speed: SpeedOption = CRUISE_SPEED,
    end: Annotated[str, typer.Option(help="Last mission item: rtl (return to launch) or land (at the target).")] = "rtl",
    force: Annotated[bool, typer.Option("--force/--no-force", help="Export even a plan that is not collision-free.")] = False,
    alt_frame: Annotated[str, typer.Option(
        help="Mission altitudes: relative (above home), terrain (MAV_FRAME_GLOBAL_TERRAIN_ALT) or amsl.")] = "relative",
) -> None:
    """Export a plan as ground-station missions (.waypoints, .plan), GeoJSON, KML, KMZ and CSV."""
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
    speed: SpeedOption = CRUISE_SPEED,
) -> None:
    """Fly a plan in simulation (formation control over a simulated IoT link) and report planned vs flown."""
    from thetaplan.planner import read_plan
    from thetaplan.simulate import simulate as run_simulation
    from thetaplan.simulate.metrics import flight_metrics
    from thetaplan.simulate.options import sim_params
    from thetaplan.simulate.output import write_outputs

    params = sim_params(engine, wind, gusts, gps_noise, loss, latency, jitter, rate, seed, speed)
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
    per_uav = numeric_table(
        f"thetaplan simulate — engine {m['engine']}, seed {m['seed']}",
        ["UAV", "tracking error RMS m", "tracking error max m", "closest-point error RMS m", "clearance m",
         "arrival s", "distance m"],
    )
    fmt = lambda v, spec=".2f": "—" if v is None else format(v, spec)  # noqa: E731
    for u in m["uavs"]:
        per_uav.add_row(u["name"], fmt(u["rms_tracking_error"]), fmt(u["max_tracking_error"]),
                        fmt(u["rms_closest_point_error"]), fmt(u["min_obstacle_clearance"]), fmt(u["arrival_time"], ".1f"),
                        fmt(u["distance"], ".1f"))
    console.print(per_uav)
    table = key_value_table()
    verdict = "[green]yes[/]" if m["collision_free"] else "[bold red]NO[/]"
    table.add_row("collision-free", f"{verdict} (clearance {fmt(m['min_obstacle_clearance'])} m ≥ {m['uav_radius']} m, "
                  f"closest UAVs {m['min_inter_uav_distance']:.2f} m ≥ {2 * m['uav_radius']} m)")
    table.add_row("tracking error", f"RMS ≤ {m['max_rms_tracking_error']:.2f} m, max "
                  f"{max(u['max_tracking_error'] for u in m['uavs']):.2f} m (flown vs planned at equal time)")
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


COMPARE_DEFAULTS = {"algorithms": "theta-pso,pso", "runs": 30, "seed": 0}


@app.command()
@reports_input_errors
def compare(
    scenario: Annotated[Optional[Path], typer.Argument(
        help="Scenario file (YAML, TOML, JSON). Default: the embedded bridge (with --resume: the stored one).")] = None,
    algorithms: Annotated[Optional[str], typer.Option(
        "--algorithms", help=f"Comma-separated algorithms ({', '.join(REGISTRY)}; default theta-pso,pso).")] = None,
    runs: Annotated[Optional[int], typer.Option(min=1, help="Seeded runs per algorithm (default 30).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for summary.json, runs.csv, table2.md, convergence.png.")] = Path("compare"),
    seed: Annotated[Optional[int], typer.Option(min=0, help="Root seed; every run's seed is spawned from it (default 0).")] = None,
    workers: Annotated[Optional[int], typer.Option(min=1, help="Worker processes (default: all cores; 1: in this process).", show_default=False)] = None,
    dask: Annotated[Optional[str], typer.Option(help="Run on Dask: 'local' (a LocalCluster) or tcp://HOST:PORT.", show_default=False)] = None,
    resume: Annotated[bool, typer.Option("--resume/--no-resume", help=(
        "Keep the finished runs in --out and do the rest, with the stored settings; an option that changes "
        "them needs --force."))] = False,
    force: Annotated[bool, typer.Option("--force/--no-force", help=(
        "Overwrite a compare already in --out; with --resume, accept changed settings and redo the runs they "
        "change."))] = False,
    particles: Annotated[Optional[int], typer.Option(min=1, help="Swarm size N (default 100).")] = None,
    waypoints: Annotated[Optional[int], typer.Option(min=1, help="Free waypoints v (default 10).")] = None,
    iterations: Annotated[Optional[int], typer.Option(min=1, help="Iterations (default 300).")] = None,
    violation: Annotated[Optional[str], typer.Option(help="Violation model: paper or exact (default paper).")] = None,
    quiet: QuietOption = False,
    as_json: JsonOption = False,
) -> None:
    """Run many seeded plans of several algorithms with one budget and compare them (the paper's Table 2)."""
    from thetaplan.experiments import CompareInterrupted, Experiment, make_backend, remembered_options, run_compare
    from thetaplan.scenario import load_scenario

    output = Output(as_json, quiet)
    if violation is not None and violation not in ("paper", "exact"):
        raise InputError(None, "--violation", f"must be 'paper' or 'exact' (got {violation!r})")
    stored = remembered_options(out) if resume else {}
    given = {"algorithms": algorithms, "runs": runs, "seed": seed, "particles": particles, "waypoints": waypoints,
             "iterations": iterations, "violation": violation}
    options = {k: v if v is not None else stored.get(k, COMPARE_DEFAULTS.get(k)) for k, v in given.items()}
    if options["runs"] is None:  # a compare.json written before the number of runs was stored
        options["runs"] = COMPARE_DEFAULTS["runs"]
    site = load_scenario(scenario) if scenario is not None or "scenario" not in stored else stored["scenario"]
    names = options.pop("algorithms")
    if isinstance(names, str):
        names = [a.strip() for a in names.split(",") if a.strip()]
    experiment = Experiment.resolve(site, names, options.pop("runs"), options.pop("seed"), **options)
    t0 = time.perf_counter()
    total = experiment.runs * len(names)
    with progress_bar(total, "runs", output) as bar:
        task = bar.add_task("runs", total=total, status="")

        def show(finished: int, total: int, record) -> None:
            status = "" if record is None else f"{record.algorithm} #{record.index}: J={record.cost:.2f}"
            bar.update(task, completed=finished, status=status)

        try:
            result = run_compare(experiment, out, make_backend(workers, dask), resume=resume, force=force, progress=show)
        except CompareInterrupted as exc:
            raise fail(str(exc), 130) from None
    wall_s = time.perf_counter() - t0
    _print_compare(output, result.summary, result.written, wall_s)
    output.emit({"command": "compare", **result.summary, "written": [str(p) for p in result.written], "wall_s": wall_s})


def _print_compare(output: Output, summary: dict, written: list[Path], wall_s: float) -> None:
    """Two tables that fit 80 columns: the costs, then the convergence."""
    if not output.human:
        return
    title = f"thetaplan compare — {summary['scenario']}, {summary['runs']} runs each, seed {summary['seed']}"
    costs = numeric_table(title, ["algorithm", "feasible", "min J", "median J", "max J", "median length m",
                                  "median time s"])
    convergence = numeric_table(None, ["algorithm", "iterations to converge (median)", "interquartile range",
                                       "iterations to 1 % of best (median)", "runs that got there"])
    for name, a in summary["algorithms"].items():
        c, it, best = a["cost"], a["iterations_to_converge"], a["iterations_to_best"]
        feasible = f"{a['feasible']}/{a['runs']}"
        costs.add_row(
            name, feasible if a["feasible"] == a["runs"] else f"[bold red]{feasible}[/]", f"{c['min']:.2f}",
            f"{c['median']:.2f}", f"{c['max']:.2f}", f"{a['median_length']:.2f}", f"{a['median_elapsed_s']:.2f}",
        )
        convergence.add_row(
            name, f"{it['median']:.0f}", f"{it['q1']:.0f}–{it['q3']:.0f}",
            f"{best['median']:.0f}" if best["median"] is not None else "never", f"{best['reached']}",
        )
    output.print(costs)
    output.print(convergence)
    output.print(
        "converge = within 0.1 % of the run's final best; 1 % of best = within 1 % of the best cost of any run",
        highlight=False,
    )
    for t in summary["tests"]:
        p_cost, p_iter = ("undefined" if t[k]["p"] is None else f"{t[k]['p']:.3g}" for k in ("cost", "iterations_to_converge"))
        output.print(
            f"two-sided Mann–Whitney U, {t['a']} vs {t['b']}: final cost p = {p_cost}, "
            f"iterations to converge p = {p_iter}", highlight=False,
        )
    output.print(f"wall time {wall_s:.1f} s; written:", highlight=False)
    for path in written:
        output.print(f"  {path}", highlight=False, soft_wrap=True)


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
    quiet: QuietOption = False,
    as_json: JsonOption = False,
) -> None:
    """Check a scenario (and a plan) without planning; exit 2 if planning cannot succeed, 3 if the plan collides."""
    from thetaplan.diagnose import certain, prepare
    from thetaplan.planner import check_plan_matches, read_plan

    output = Output(as_json, quiet)
    summary: dict = {"command": "validate"}
    made = read_plan(plan_file) if plan_file is not None else None
    findings = []
    if made is None or scenario is not None:
        site, settings, findings = prepare(scenario, violation=violation)
        if made is not None:
            check_plan_matches(made, site, plan_file)
        source = _scenario_source(scenario)
        summary.update(source=source, scenario=site.name, violation_model=settings.violation, certain=len(certain(findings)),
                       findings=[{"severity": f.severity, "field": f.field, "problem": f.problem} for f in findings])
        output.print(_findings_table(findings, source, settings.violation))
    if made is not None:
        summary.update(plan=str(plan_file), plan_scenario=made.scenario.name, feasible=made.feasible,
                       clearance=made.certificate.clearance,
                       conflicts=[dataclasses.asdict(c) for c in made.certificate.conflicts])
        if made.feasible:
            output.print(f"{plan_file}: plan for {made.scenario.name!r} is consistent and collision-free "
                         f"(clearance {made.certificate.clearance:.2f} m)", soft_wrap=True)
    output.emit(summary)
    if made is not None and not made.feasible:
        raise fail(f"{plan_file}: the plan is NOT collision-free: "
                   f"{made.certificate.describe([u.name for u in made.uavs])}", EXIT_INFEASIBLE)
    if certain(findings):
        raise fail(f"{source}: {len(certain(findings))} certain finding(s): planning cannot succeed")


def _findings_table(findings, source: str, violation: str):
    """The findings as a table (or one line when there are none)."""
    if not findings:
        return f"{source}: no findings ({violation} violation model)"
    table = Table(title=f"thetaplan validate — {source} ({violation} violation model)")
    table.add_column("severity", no_wrap=True)
    table.add_column("field", overflow="fold")
    table.add_column("finding", overflow="fold")
    for f in findings:
        style = "bold red" if f.severity == "certain" else "yellow"
        table.add_row(f"[{style}]{f.severity}[/]", escape(f.field), escape(f.problem))
    return table


def main() -> None:
    """Entry point of the ``thetaplan`` script."""
    try:
        app()
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)
