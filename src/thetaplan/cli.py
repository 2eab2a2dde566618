"""The ``thetaplan`` command line (typer + rich). Bad input exits 2 with one line; a colliding plan exits 3."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Callable, Optional

from thetaplan.runtime import exit_command, tune_process

tune_process()  # the collector's and the allocator's thresholds, before the libraries load (thetaplan.runtime)

import typer  # noqa: E402 (after tune_process)
from typer.core import TyperGroup
from typer.main import get_command_name
from thetaplan.cli_output import JsonOption, LazyConsole, Output, QuietOption, key_value_table, numeric_table
from thetaplan.errors import InputError, Interrupted, NotCertifiable, caused_by_interrupt, literal
from thetaplan.names import ALGORITHMS, CRUISE_SPEED
from thetaplan.version import answer_version, say_version

if TYPE_CHECKING:
    from rich.table import Table

# Every command imports what it uses when it runs (docs/performance.md, "The whole command"): numpy, the site's
# readers, the optimisers, numba and the plotting libraries are not loaded to parse the arguments or print --version.

_UsageError = typer.BadParameter.__base__  # click's UsageError: typer vendors click, so it is reached through typer


class _OneLineUsageErrors(TyperGroup):
    """Command-line mistakes (a value of the wrong type, an unknown option or command) as one ``error:`` line."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except typer.BadParameter as exc:
            raise fail(_bad_parameter_line(exc)) from None
        except _UsageError as exc:
            raise fail(exc.format_message()) from None


def _bad_parameter_line(exc: typer.BadParameter) -> str:
    """An option's value that typer refused, in the one-line form of every other bad value (docs/errors.md):
    ``--runs: input should be greater than or equal to 1 (got 0)``."""
    from pydantic import ValidationError

    cause = exc.__cause__
    if exc.param is None or not isinstance(cause, ValidationError) or not cause.errors():
        return exc.format_message()
    error = cause.errors()[0]
    name = max(exc.param.opts, key=len) if exc.param.opts else exc.param.human_readable_name
    message, value = error["msg"][:1].lower() + error["msg"][1:], error["input"]
    number = isinstance(value, str) and value.lstrip("-").replace(".", "", 1).isdigit()
    return f"{name}: {message} (got {value if number or not isinstance(value, str) else repr(value)})"


app = typer.Typer(
    cls=_OneLineUsageErrors,
    name="thetaplan",
    help="Plan, export, show and simulate UAV formation paths with angle-encoded PSO.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)
console = LazyConsole()  # made (and rich loaded) when something is printed
err_console = LazyConsole(stderr=True)


def _print_version(value: bool) -> None:
    if value:
        say_version()
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", "-V", metavar="", is_eager=True, callback=_print_version,
                                          help="Print the version and exit.")] = False,
) -> None:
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
        except NotCertifiable as exc:  # a mission outside the certificate's closed world: as one that collides
            raise fail(exc.line(), EXIT_INFEASIBLE) from None
        except InputError as exc:
            raise fail(exc.line(as_option=True)) from None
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
    """What :func:`progress_bar` gives when stderr is not a terminal: a plain line now and then, never a bar (and
    none when ``quiet``)."""

    def __init__(self, description: str, quiet: bool = False):
        self.description, self.tasks, self.t0, self.quiet = description, {}, time.monotonic(), quiet
        self.last = self.t0

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def add_task(self, name: str, total: int, status: str = "") -> int:
        self.tasks[len(self.tasks)] = [name, total, 0, status]
        return len(self.tasks) - 1

    def update(self, task: int, completed: int | None = None, total: int | None = None, status: str | None = None) -> None:
        """As rich's ``Progress.update``: the fields given change, the others stay."""
        state = self.tasks[task]
        for i, value in ((1, total), (2, completed), (3, status)):
            if value is not None:
                state[i] = value
        now = time.monotonic()
        if not self.quiet and now - self.last >= PROGRESS_LINE_S:
            self.last = now
            name, total_, done, status_ = state
            err_console.print(literal(f"{self.description}: {name} {done}/{total_} {status_} "
                                      f"({now - self.t0:.0f} s)"), highlight=False, soft_wrap=True)


def progress_bar(total: int, description: str, output: Output | None = None) -> Progress | _ProgressLines:
    """A rich progress bar when stderr is a terminal (hidden with ``--json``); else a plain progress line every
    :data:`PROGRESS_LINE_S` seconds; nothing with ``--quiet`` (no summary and no progress: rich is not loaded)."""
    if output is not None and output.quiet:
        return _ProgressLines(description, quiet=True)
    if not err_console.is_terminal:
        return _ProgressLines(description)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
        console=err_console.made(), disable=output is not None and not output.human, transient=False,
    )


def _scenario_source(scenario: Optional[Path]) -> str:
    return str(scenario) if scenario is not None else "embedded bridge scenario"


SpeedOption = Annotated[float, typer.Option(
    help="Cruise speed on the longest UAV path, 0.1-30 m/s; the others are scaled to arrive together.")]
MaxMemoryOption = Annotated[Optional[float], typer.Option(
    "--max-memory", metavar="GIB", help="Refuse work estimated to need more memory than this, GiB (default 4).",
    show_default=False)]


def _check_estimate(estimate, max_memory: Optional[float]) -> None:
    """Refuse work estimated above the memory limit (exit 2); announce it when it will take over a minute."""
    from thetaplan.estimate import ANNOUNCE_S, check, describe_time

    check(estimate, max_memory)
    if estimate.seconds > ANNOUNCE_S:
        err_console.print(literal(f"estimate: {estimate.what} will take about {describe_time(estimate.seconds)} "
                                  f"(lower {estimate.lowers} to shorten it)"), highlight=False, soft_wrap=True)


def _plan_estimate(site, settings):
    from thetaplan.estimate import plan_estimate

    return plan_estimate(len(site.obstacles), settings.particles, settings.waypoints, settings.iterations,
                         settings.subdivisions, settings.restarts)




def _check_speed(speed: float) -> None:
    if not (math.isfinite(speed) and 0.1 <= speed <= 30.0):
        raise InputError(None, "--speed", f"must be a finite number in [0.1, 30] m/s (got {speed})")


DEFAULT_ALGORITHM = "graph+theta-pso+cma-polish"  # PlannerSettings.algorithm (not imported: the planner is heavy)
AlgorithmOption = Annotated[
    Optional[str], typer.Option("--algorithm", "-a", metavar="NAME", show_default=False, help=(
        f"Algorithm. Default: {DEFAULT_ALGORITHM} (corridor seeds, a θ-PSO swarm, a CMA-ES polish); also "
        f"{', '.join(name for name in ALGORITHMS if name != DEFAULT_ALGORITHM)}."))
]
EndOption = Annotated[Optional[str], typer.Option(
    help="End of each mission: reverse (fly the path back, land at home), land (at the target) or rtl "
         "(return to launch at --rtl-alt). Default: the plan's (on export), else the first of these certified on the "
         "site.",
    show_default=False)]
RtlAltOption = Annotated[Optional[float], typer.Option(
    "--rtl-alt", metavar="M", help="RTL altitude above home, m (default: the firmware's, 15 m ArduPilot, "
    "60 m PX4).", show_default=False)]
FirmwareOption = Annotated[str, typer.Option(help="Autopilot the missions are modelled for: ardupilot or px4.")]
MarginOption = Annotated[Optional[float], typer.Option(
    metavar="M", help="Extra clearance to every obstacle on every leg beyond uav_radius, m, for what the "
    "mission model leaves out (wind drift, corner cutting). Default: the plan's (on export), else 0.",
    show_default=False)]


def check_mission_options(rtl_alt: Optional[float], margin: Optional[float]) -> None:
    """``--rtl-alt`` in [0, 10 000] m and ``--margin`` in [0, 1000] m (checked here rather than by typer, whose
    range text would crowd the help)."""
    for name, value, high in (("--rtl-alt", rtl_alt, 10_000.0), ("--margin", margin, 1000.0)):
        if value is not None and not 0.0 <= value <= high:
            raise InputError(None, name, f"input should be between 0 and {high:,.0f} m (got {value:g})")


def mission_spec(end: Optional[str], rtl_alt: Optional[float], firmware: str, speed: float = CRUISE_SPEED,
                 margin: Optional[float] = None):
    """The mission settings of the command line (``end`` None: reverse, until
    :func:`thetaplan.plans.with_certified_missions` chooses)."""
    from thetaplan.mission import ENDS, FIRMWARES, MissionSpec

    if end is not None and end not in ENDS:
        raise InputError(None, "--end", f"must be one of {', '.join(ENDS)} (got {end!r})")
    if firmware not in FIRMWARES:
        raise InputError(None, "--firmware", f"must be one of {', '.join(FIRMWARES)} (got {firmware!r})")
    check_mission_options(rtl_alt, margin)
    return MissionSpec(end=end or "reverse", firmware=firmware, rtl_alt=rtl_alt, speed=speed, margin=margin or 0.0)


def refuse_unsafe_mission(made, force: bool, where: str = "") -> None:
    """Exit 3 if the plan's path is collision-free but its missions are not, naming the leg, the obstacle and the
    certified ends; with ``force`` only a warning. (A colliding path is refused by the caller first.)"""
    from thetaplan.mission import safe_ends

    cert = made.mission_certificate
    if cert is None or cert.feasible or not made.feasible:  # None: a site in DEM pixels flies no mission
        return
    safe = safe_ends(made.names, made.paths, made.scenario, cert.spec)
    others = ", ".join(f"--end {e}" for e in safe) or "none of --end reverse, land, rtl at these settings"
    rtl = f" --rtl-alt {cert.spec.return_alt:g}" if cert.spec.end == "rtl" else ""
    message = (f"--end {cert.spec.end}{rtl}: the mission is NOT collision-free{where}: "
               f"{cert.describe(made.names)}; certified alternatives: {others}")
    if not force:
        raise fail(message + " (pass --force to accept it anyway)", EXIT_INFEASIBLE)
    err_console.print(f"[bold red]warning:[/] {literal(message)} (--force)", highlight=False, soft_wrap=True)


def mission_rows(table: Table, cert, names: list[str]) -> None:
    """The mission certificate's lines of a summary table."""
    spec = cert.spec
    rtl = f" at {spec.return_alt:g} m" if spec.end == "rtl" else ""
    verdict = "[green]certified[/]" if cert.feasible else "[bold red]NOT certified[/]"
    table.add_row("mission", f"end {spec.end}{rtl} ({spec.firmware}), {spec.speed:g} m/s: {verdict}; "
                  f"{max(cert.durations):.1f} s take-off to landing")
    leg_rows(table, cert, names)


def leg_rows(table: Table, cert, names: list[str]) -> None:
    """A mission certificate's clearance, separation and band lines (names shown literally)."""
    sep = cert.separation
    clearance = "—" if cert.clearance == float("inf") else f"{cert.clearance:.2f} m"
    table.add_row("  every leg", f"clearance {clearance} (need ≥ {cert.required_clearance:g} m), "
                  f"{'inside' if not cert.out_of_bounds else '[bold red]outside[/]'} the bounds")
    if cert.swept_clearance != float("inf"):
        table.add_row("  turns, terrain", f"clearance {cert.swept_clearance:.2f} m of the swept envelopes "
                      "(docs/model.md, \"The turn at a waypoint\")")
    if len(names) > 1:
        table.add_row("  separation", f"{sep.distance:.2f} m between {literal(names[sep.pair[0]])} and "
                      f"{literal(names[sep.pair[1]])} at t = {sep.time:.1f} s (need ≥ {cert.required_separation:g} m)")
    if cert.band:
        table.add_row("  band", "[yellow]path outside the band: " + ", ".join(
            f"{literal(names[n])} {low:.2f}–{high:.2f} m" for n, low, high in cert.band) + "[/]")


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
    violation: Annotated[Optional[str], typer.Option(help="Violation model: union (paper + exact zones), paper or exact (default union).")] = None,
    constraint: Annotated[Optional[str], typer.Option(
        help="Constraint handling: penalty or feasibility-first (default penalty).")] = None,
    restarts: Annotated[Optional[int], typer.Option(
        help="Independent runs, seeds spawned from --seed; the plan is the best collision-free one (default 1).")] = None,
    cost: Annotated[Optional[str], typer.Option(
        help="Cost model: paper (length + weighted violation + altitude) or spso (the SPSO benchmark's cost) (default paper).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Plan file to write.")] = Path("plan.json"),
    quiet: QuietOption = False,
    as_json: JsonOption = False,
    end: EndOption = None,
    rtl_alt: RtlAltOption = None,
    firmware: FirmwareOption = "ardupilot",
    force: Annotated[bool, typer.Option("--force/--no-force", metavar="", help=(
        "Keep a plan or an --end that is not certified: write it even over a collision-free --out."))] = False,
    max_memory: MaxMemoryOption = None,
) -> None:
    """Plan a collision-free formation path, certify the missions flown, and write the plan JSON."""
    from thetaplan.atomic import check_target
    from thetaplan.diagnose import prepare
    from thetaplan.planner import plan as run_plan

    output = Output(as_json, quiet)
    site, settings, findings = prepare(
        scenario, algorithm=algorithm, seed=seed, particles=particles, waypoints=waypoints,
        iterations=iterations, subdivisions=subdivisions, violation=violation, constraint=constraint,
        restarts=restarts, cost=cost,
    )
    spec = mission_spec(end, rtl_alt, firmware)
    check_target(out, inputs=(scenario,))
    keep = None if force else _feasible_plan_at(out)
    if keep is not None:
        check_target(keep, "--out", inputs=(scenario,))
    report_findings(findings, _scenario_source(scenario))
    estimate = _plan_estimate(site, settings)
    _check_estimate(estimate, max_memory)
    from thetaplan.kernels.policy import choose_for_one_run, heavy_graph_stage

    # one plan: numba's start-up may not pay
    choose_for_one_run(estimate.seconds, heavy_graph_stage(site), spso_cost=settings.cost == "spso")
    t0 = time.perf_counter()
    total = settings.restarts * settings.iterations
    with progress_bar(total, "planning", output) as bar:
        task = bar.add_task(f"{settings.algorithm}", total=total, status="")
        result = run_plan(site, settings, mission=spec, choose_end=end is None,
                          progress=lambda k, best: bar.update(task, completed=k, status=f"J={best:.2f}"))
    target = keep if keep is not None and not result.feasible else out
    try:
        written = result.write(target)
    except OSError as exc:
        raise fail(f"{target}: cannot write the plan: {exc.strerror or exc}", 1) from None
    wall_s = time.perf_counter() - t0
    if output.human:
        output.print(_plan_table(result, _scenario_source(scenario), written, wall_s))
    output.emit(_plan_json(result, _scenario_source(scenario), written, wall_s))
    if not result.feasible:
        kept = f"; {out}, a collision-free plan, is kept (--force replaces it)" if target != out else ""
        raise fail(
            f"the plan is NOT collision-free (written to {written} with feasible: false{kept}): "
            f"{result.certificate.describe([u.name for u in result.uavs])}; more independent runs may find one: "
            f"--restarts {max(3, 2 * settings.restarts)}",
            EXIT_INFEASIBLE,
        )
    refuse_unsafe_mission(result, force, f" (written to {written})")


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


def _plan_table(result, source: str, written: Path, wall_s: float) -> Table:
    from thetaplan.site.units import distance_unit, in_pixels, length_unit

    table = key_value_table(literal(f"thetaplan plan — {result.scenario.name} ({source})"))
    c = result.cost
    s = result.settings
    table.add_row("algorithm", f"{s.algorithm}  seed {s.seed}  {s.particles} particles × {len(result.history)} iterations")
    runs = result.extra.get("runs")
    if runs:
        costs = ", ".join("—" if r["cost"] is None else f"{r['cost']:.2f}" for r in runs)
        kept = runs[result.extra["kept_run"]]
        table.add_row("restarts", f"best of {len(runs)} runs (costs {costs}): run seed {kept['seed']}")
    table.add_row("cost J", f"{c['total']:.3f}")
    table.add_row("  length J1", f"{c['length']:.3f} {length_unit(result.scenario)}")
    table.add_row("  violation J2", f"{c['violation']:.3g}  ({'spso threats' if s.cost == 'spso' else s.violation + ' model'})")
    table.add_row("  altitude J3", f"{c['altitude']:.3f}")
    if "smoothness" in c:
        table.add_row("  smoothness J4", f"{c['smoothness']:.3f}  (spso cost)")
    band = result.certificate.band
    worst = max(band, key=lambda b: b.excess) if band else None
    table.add_row("altitude band", "every UAV inside it" if worst is None else f"[yellow]{len(band)} excursions[/], "
                  f"the largest {worst.excess:.2f} m ({literal(result.uavs[worst.uav].name)} {worst.where})")
    table.add_row("clearance", _clearance_text(result.certificate.clearance, result.scenario.formation.uav_radius,
                                               distance_unit(result.scenario)))
    verdict = "[green]yes — collision-free by the exact certificate[/]" if result.feasible else "[bold red]NO[/]"
    table.add_row("feasible", verdict)
    if "bound" in result.extra:
        table.add_row("optimality", f"length {c['length']:.2f} {length_unit(result.scenario)}, "
                      f"{result.extra['bound']['summary']}")
    if "fallback" in result.extra:
        table.add_row("fallback", result.extra["fallback"])
    if result.mission_certificate is not None:
        mission_rows(table, result.mission_certificate, result.names)
    elif in_pixels(result.scenario):
        table.add_row("mission", "none: the site is in DEM pixels, not placed on Earth, so it cannot be exported or "
                      "flown (its metre twin can)")
    table.add_row("converged", f"iteration {result.iterations_to_converge} (within 0.1 % of the final best)")
    table.add_row("evaluations", f"{result.evaluations}")
    table.add_row("time", f"{result.elapsed_s:.2f} s optimiser, {wall_s:.2f} s in all")
    table.add_row("written", literal(written))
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
        "elapsed_s": result.elapsed_s, "wall_s": wall_s,
        "mission": result.mission_certificate.to_dict(result.names) if result.mission_certificate is not None else None, **result.extra,
    }


# --- init ---


@app.command()
@reports_input_errors
def init(
    folder: Annotated[Path, typer.Argument(metavar="[DIR]", help="Folder to write site.yaml into (default: here).")] = Path("."),
    force: Annotated[bool, typer.Option("--force/--no-force", metavar="", help="Overwrite an existing site.yaml.")] = False,
) -> None:
    """Write a commented template scenario (the bridge) as DIR/site.yaml, to edit into your own site."""
    from importlib.resources import files

    from thetaplan.atomic import check_folder, check_target, write_text_atomic

    check_folder(folder, "DIR")
    target = folder / "site.yaml"
    if target.exists() and not force:
        raise InputError(target, None, "already exists; pass --force to overwrite it")
    check_target(target, "DIR")
    text = files("thetaplan").joinpath("data", "template.yaml").read_text(encoding="utf-8")
    written = write_text_atomic(target, text)
    say(str(written))
    err_console.print(literal(f"next: thetaplan validate {written} && thetaplan plan {written}"), highlight=False,
                      soft_wrap=True)


# --- compile ---


@app.command("compile")
@reports_input_errors
def compile_kernels(
    force: Annotated[bool, typer.Option("--force/--no-force", metavar="", help="Build again even if built.")] = False,
) -> None:
    """Compile numba's kernels (the cost's and the optimisers' updates) ahead of time (needs numba, the fast extra,
    and a C compiler): a plan then starts them in a millisecond instead of numba's ~0.7 s, with the same results bit
    for bit. Prints the module's path."""
    from thetaplan.kernels import aot

    path = aot.module_path()
    if path is None:
        raise InputError(None, "compile", "the kernels are compiled by numba: pip install 'thetaplan[fast]'")
    if force or aot.load() is None:
        folder = aot.folder()
        try:
            folder.mkdir(parents=True, exist_ok=True)
            writable = os.access(folder, os.W_OK)
        except OSError as exc:
            writable, why = False, exc.strerror or type(exc).__name__
        else:
            why = "not writable"
        if not writable:
            field = aot.AOT_DIR_ENV if os.environ.get(aot.AOT_DIR_ENV) else "compile"
            raise InputError(None, field, f"cannot keep the compiled kernels in {folder}: {why}")
        err_console.print(f"compiling the kernels ahead of time, once: ~{aot.BUILD_S} s", highlight=False)
        try:
            path = aot.build()
        except Exception as exc:  # numba's or the C compiler's failure: one line, nothing left half-built
            raise fail(f"compile: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}", 1) from None
    say(str(path))


def _clearance_text(clearance: float, uav_radius: float, unit: str = "m") -> str:
    """The certificate's clearance in words: the horizontal distance to the nearest obstacle side at the heights
    flown (a roof flown over more than uav_radius above does not count, as in
    :func:`thetaplan.certificate.segment_clearances`); infinite: no obstacle at any altitude a UAV flies."""
    if math.isinf(clearance):
        return f"no obstacle at the altitudes flown (need ≥ {uav_radius:g} {unit})"
    return (f"{clearance:.2f} {unit} horizontally to the nearest obstacle side at the heights flown (need ≥ "
            f"{uav_radius:g} {unit}; roofs flown over do not count)")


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
    from thetaplan.planner import read_plan
    from thetaplan.plans import check_plan_matches

    result = read_plan(plan_file)
    if scenario is not None:
        from thetaplan.site.load import load_scenario, named_scenario_path

        check_plan_matches(result, load_scenario(named_scenario_path(scenario)), plan_file)
    return result


def _note_own_site(plan_file: Path, scenario: Optional[Path]) -> None:
    """Say plainly, after the work, when a plan was certified against the site stored in it only."""
    if scenario is None:
        err_console.print(literal(f"note: {plan_file}: certified against the site stored in the plan file only; "
                                  "give --scenario SITE to check it against your site"), highlight=False,
                          soft_wrap=True)


ScenarioOption = Annotated[Optional[Path], typer.Option(
    "--scenario", "-s", help="The scenario the plan was made for (a file, or the name of an embedded one: bridge, "
    "christmas-island, christmas-island-spso): check that the plan's site is this one.")]


@app.command()
@reports_input_errors
def export(
    plan_file: Annotated[Path, typer.Argument(metavar="PLAN", help="Plan JSON written by `thetaplan plan`.")],
    formats: Annotated[str, typer.Option("--format", "-f", help="waypoints, plan, geojson, kml, kmz, csv (comma-separated) or all.")] = "all",
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write the files into.")] = Path("mission"),
    speed: SpeedOption = CRUISE_SPEED,
    end: EndOption = None,
    rtl_alt: RtlAltOption = None,
    firmware: Annotated[Optional[str], typer.Option(help="Autopilot: ardupilot or px4 (default: the plan's, else "
                                                        "ardupilot).", show_default=False)] = None,
    margin: MarginOption = None,
    force: Annotated[bool, typer.Option("--force/--no-force", metavar="", help="Export even a plan or an end that is not collision-free.")] = False,
    alt_frame: Annotated[str, typer.Option(
        help="Mission altitudes: relative (above home), terrain (MAV_FRAME_GLOBAL_TERRAIN_ALT) or amsl.")] = "relative",
    scenario: ScenarioOption = None,
) -> None:
    """Export a plan as ground-station missions (.waypoints, .plan), GeoJSON, KML, KMZ and CSV; the missions are
    certified end to end first (--end: the plan's end unless given)."""
    import dataclasses

    from thetaplan.atomic import check_folder, check_targets
    from thetaplan.export import ExportOptions, parse_formats, render, write_files
    from thetaplan.plans import reexport_spec, with_certified_missions

    if alt_frame not in ("relative", "terrain", "amsl"):
        raise InputError(None, "--alt-frame", f"must be 'relative', 'terrain' or 'amsl' (got {alt_frame!r})")
    _check_speed(speed)
    names = parse_formats(formats)
    check_folder(out, "--out")
    result = _read_plan_for(plan_file, scenario)
    recorded = result.mission_certificate.spec if result.mission_certificate is not None else None
    given = dataclasses.replace(mission_spec(end, rtl_alt, firmware or "ardupilot", speed, margin),
                                alt_frame=alt_frame)  # the frame written is the frame certified
    spec = reexport_spec(recorded, given, end=end is not None, rtl_alt=rtl_alt is not None,
                         firmware=firmware is not None, margin=margin is not None)
    _refuse_infeasible(result, plan_file, force)
    result = with_certified_missions(result, spec, end is None and recorded is None)
    refuse_unsafe_mission(result, force, f" ({plan_file})")
    options = ExportOptions(**dataclasses.asdict(result.mission_certificate.spec))
    files = render(result, names, options, source=f"{plan_file}: site")
    check_targets([out / name for name in files], "--out", inputs=(plan_file, scenario))
    _print_paths(write_files(files, out))
    _note_own_site(plan_file, scenario)
    for line in _export_notes(result.mission_certificate, len(result.uavs)):
        err_console.print(line, highlight=False, soft_wrap=True)
    if not result.feasible:
        err_console.print("[bold red]warning:[/] exported a plan that is NOT collision-free (--force)")


def _export_notes(m, uavs: int) -> list[str]:
    """What ``export`` says of the missions written: the verdict with the closest leg and approach, and for an RTL
    end the parameter to set, certified or (with ``--force``) not."""
    apart = f", UAVs ≥ {m.separation.distance:.2f} m apart over time" if uavs > 1 else ""
    swept = f" ({m.swept_clearance:.2f} m in the turns)" if m.swept_clearance != float("inf") else ""
    if m.feasible:
        lines = [f"mission: end {m.spec.end} ({m.spec.firmware}), certified: clearance ≥ {m.clearance:.2f} m on every "
                 f"leg{swept}{apart}"]
    else:
        lines = [f"mission: end {m.spec.end} ({m.spec.firmware}), NOT certified (--force): the closest leg's clearance "
                 f"is {m.clearance:.2f} m (need ≥ {m.required_clearance:g} m){swept}{apart}"]
    if m.spec.end == "rtl":
        param = f"RTL_ALT = {round(m.spec.return_alt * 100)} cm" if m.spec.firmware == "ardupilot" else \
            f"RTL_RETURN_ALT = {m.spec.return_alt:g} m"
        why = "the RTL was certified at that altitude" if m.feasible else \
            "the altitude modelled; the RTL is NOT certified there"
        lines.append(f"mission: set {param} on every vehicle ({why})")
    return lines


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
    speed: SpeedOption = CRUISE_SPEED,
    max_memory: MaxMemoryOption = None,
    scenario: ScenarioOption = None,
) -> None:
    """Fly a plan in simulation (formation control over a simulated IoT link) and report planned vs flown."""
    from thetaplan.atomic import check_folder, check_targets
    from thetaplan.plans import with_certified_missions
    from thetaplan.simulate import simulate as run_simulation
    from thetaplan.simulate.metrics import flight_metrics
    from thetaplan.simulate.options import sim_params
    from thetaplan.simulate.output import output_paths, write_outputs
    from thetaplan.simulate.run import flight_estimate

    params = sim_params(engine, wind, gusts, gps_noise, loss, latency, jitter, rate, seed)
    _check_speed(speed)
    check_folder(out, "--out")
    check_targets(output_paths(out), "--out", inputs=(plan_file, scenario))
    flight_plan = _read_plan_for(plan_file, scenario)
    cert = flight_plan.mission_certificate
    if cert is None or cert.spec.speed != speed:  # the missions flown are the export's at --speed
        spec = mission_spec(None, None, "ardupilot", speed) if cert is None else dataclasses.replace(cert.spec, speed=speed)
        flight_plan = with_certified_missions(flight_plan, spec, choose_end=cert is None)
    _check_estimate(flight_estimate(flight_plan, params), max_memory)
    if not flight_plan.feasible:
        warn(f"{plan_file} is NOT collision-free as planned; simulating it anyway")
    names = [u.name for u in flight_plan.uavs]
    with progress_bar(100, "simulating") as bar:
        task = bar.add_task(params.engine, total=100, status="")
        flight = run_simulation(flight_plan, params, progress=lambda f: bar.update(task, completed=round(100 * f)))
    metrics = flight_metrics(flight, flight_plan.scenario, names, flight_plan.mission_certificate)
    written = write_outputs(flight, metrics, flight_plan.scenario, names, out)
    _print_simulation_summary(metrics, out, written)
    _note_own_site(plan_file, scenario)
    if not metrics["collision_free"]:
        raise fail(f"the flown paths break the plan's spacing rule ({_flown_spacing(metrics)}); see "
                   f"{out / 'metrics.json'}", EXIT_INFEASIBLE)
    if not metrics["completed"]:
        raise fail(f"the simulated flight did not complete: not every UAV reached its target; see "
                   f"{out / 'metrics.json'}", EXIT_INFEASIBLE)


def _fmt(value: float | None, spec: str = ".2f") -> str:
    return "—" if value is None else format(value, spec)


def _flown_spacing(m: dict) -> str:
    """The flown clearance and separation against the plan's spacing rule, in words."""
    text = f"clearance {_fmt(m['min_obstacle_clearance'])} m ≥ {m['required_clearance']:g} m"
    if m["min_inter_uav_distance"] is not None:
        text += f", closest UAVs {m['min_inter_uav_distance']:.2f} m ≥ {m['required_separation']:g} m"
    return text


def _print_simulation_summary(m: dict, out: Path, written: list[Path]) -> None:
    per_uav = numeric_table(
        f"thetaplan simulate — engine {m['engine']}, seed {m['seed']}",
        ["UAV", "tracking error RMS m", "tracking error max m", "closest-point error RMS m", "clearance m",
         "arrival s", "distance m"],
    )
    for u in m["uavs"]:
        per_uav.add_row(literal(u["name"]), _fmt(u["rms_tracking_error"]), _fmt(u["max_tracking_error"]),
                        _fmt(u["rms_closest_point_error"]), _fmt(u["min_obstacle_clearance"]), _fmt(u["arrival_time"], ".1f"),
                        _fmt(u["distance"], ".1f"))
    console.print(per_uav)
    table = key_value_table()
    verdict = "[green]yes[/]" if m["collision_free"] else "[bold red]NO[/]"
    table.add_row("collision-free", f"{verdict} ({_flown_spacing(m)}: the plan's rule)")
    table.add_row("tracking error", f"RMS ≤ {m['max_rms_tracking_error']:.2f} m, max "
                  f"{max(u['max_tracking_error'] for u in m['uavs']):.2f} m (flown vs planned at equal time)")
    if m["formation_shape_error_max"] is not None:
        table.add_row("formation shape", f"max {_fmt(m['formation_shape_error_max'])} m, "
                      f"RMS {_fmt(m['formation_shape_error_rms'])} m")
    planned = m.get("planned_mission")
    mission = "" if planned is None else f" (the plan's mission model: {_fmt(m['planned_flight_time'], '.1f')} s)"
    table.add_row("flight time", f"{_fmt(m['flight_time'], '.1f')} s take-off to landing{mission}"
                  + ("" if m["completed"] else " [bold red](not every UAV arrived)[/]"))
    if m["arrival_time_spread"] is not None and len(m["uavs"]) > 1:
        table.add_row("arrival", f"spread {m['arrival_time_spread']:.2f} s")
    if planned is not None:
        closest = "" if planned["min_separation"] is None else (
            f"; closest UAVs certified {_fmt(planned['min_separation'])} m, flown {_fmt(m['min_inter_uav_distance'])} m")
        table.add_row("mission", f"end {planned['end']}: {'landed' if m['landed'] else '[bold red]not landed[/]'}"
                      f"{closest}; clearance certified {_fmt(planned['min_obstacle_clearance'])} m, flown "
                      f"{_fmt(m['min_obstacle_clearance'])} m")
    link = m["link"]
    if len(m["uavs"]) > 1:
        table.add_row("link", f"loss {link['loss_rate']:.1%}, mean delay {_fmt(link['mean_delay_s'], '.3f')} s, "
                      f"mean state age {_fmt(link['mean_state_age_s'], '.3f')} s")
    table.add_row("time", f"{m['elapsed_s']:.1f} s simulation")
    table.add_row("written", literal(", ".join(p.name for p in written) + f" in {out}"))
    console.print(table)


# --- compare ---


COMPARE_DEFAULTS = {"algorithms": "theta-pso+cma-polish,pso", "runs": 30, "seed": 0}


@app.command()
@reports_input_errors
def compare(
    scenario: Annotated[Optional[Path], typer.Argument(
        help="Scenario file (YAML, TOML, JSON). Default: the embedded bridge (with --resume: the stored one).")] = None,
    algorithms: Annotated[Optional[str], typer.Option(
        "--algorithms", metavar="NAMES", help="Comma-separated algorithms (default: theta-pso+cma-polish and pso; "
        "the names: thetaplan plan -h).")] = None,
    runs: Annotated[Optional[int], typer.Option(min=1, help="Seeded runs per algorithm (default 30).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for summary.json, runs.csv, table2.md, convergence.png.")] = Path("compare"),
    seed: Annotated[Optional[int], typer.Option(min=0, help="Root seed; every run's seed is spawned from it (default 0).")] = None,
    workers: Annotated[Optional[int], typer.Option(min=1, help="Worker processes (default: all cores; 1: in this process); never more than the runs or the cores.", show_default=False)] = None,
    dask: Annotated[Optional[str], typer.Option(help="Run on Dask: 'local' (a LocalCluster) or tcp://HOST:PORT.", show_default=False)] = None,
    resume: Annotated[bool, typer.Option("--resume/--no-resume", metavar="", help=(
        "Keep the finished runs in --out and do the rest, with the stored settings; an option that changes "
        "them needs --force."))] = False,
    force: Annotated[bool, typer.Option("--force/--no-force", metavar="", help=(
        "Overwrite a compare already in --out; with --resume, accept changed settings and redo the runs they "
        "change."))] = False,
    particles: Annotated[Optional[int], typer.Option(min=1, help="Swarm size N (default 100).")] = None,
    waypoints: Annotated[Optional[int], typer.Option(min=1, help="Free waypoints v (default 10).")] = None,
    iterations: Annotated[Optional[int], typer.Option(min=1, help="Iterations (default 300).")] = None,
    violation: Annotated[Optional[str], typer.Option(help="Violation model: union (paper + exact zones), paper or exact (default union).")] = None,
    quiet: QuietOption = False,
    as_json: JsonOption = False,
    max_memory: MaxMemoryOption = None,
) -> None:
    """Run many seeded plans of several algorithms with one budget and compare them (the paper's Table 2)."""
    from thetaplan.experiments import Experiment, make_backend, remembered_options, run_compare, worker_count
    from thetaplan.site.load import load_scenario

    output = Output(as_json, quiet)
    if violation is not None and violation not in ("union", "paper", "exact"):
        raise InputError(None, "--violation", f"must be 'union', 'paper' or 'exact' (got {violation!r})")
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
    _check_compare_estimate(experiment, workers, dask, max_memory)
    tasks = experiment.runs * len(names)
    if dask is None and workers is not None and worker_count(workers, tasks) < workers:
        warn(f"--workers {workers}: starting {worker_count(workers, tasks)} worker process(es), one per run at most "
             f"({tasks}) and at most one per core ({os.cpu_count() or 1})")
    t0 = time.perf_counter()
    total = experiment.runs * len(names)
    with progress_bar(total, "runs", output) as bar:
        task = bar.add_task("runs", total=total, status="")

        def show(finished: int, total: int, record) -> None:
            status = "" if record is None else f"{record.algorithm} #{record.index}: J={record.cost:.2f}"
            bar.update(task, completed=finished, status=status)

        result = run_compare(experiment, out, make_backend(workers, dask, tasks), resume=resume, force=force,
                             progress=show)
    wall_s = time.perf_counter() - t0
    _print_compare(output, result.summary, result.written, wall_s)
    output.emit({"command": "compare", **result.summary, "written": [str(p) for p in result.written], "wall_s": wall_s})


def _check_compare_estimate(experiment, workers: Optional[int], dask: Optional[str], max_memory: Optional[float]) -> None:
    """Every local worker holds one run at a time: memory is the largest run's times the local workers; time is
    the sum of the runs spread over them."""
    import dataclasses

    from thetaplan.experiments import worker_count

    estimates = [_plan_estimate(experiment.scenario, s) for s in experiment.settings]
    local = 1 if dask is not None and dask != "local" else worker_count(workers, experiment.runs * len(estimates))
    largest = max(estimates, key=lambda b: b.bytes)
    seconds = sum(b.seconds for b in estimates) * experiment.runs / local
    _check_estimate(dataclasses.replace(largest, what=f"the compare ({local} worker(s))", bytes=largest.bytes * local,
                                        seconds=seconds, lowers=f"--workers, {largest.lowers.replace(' or --restarts', '')} or --runs"),
                    max_memory)


def _print_compare(output: Output, summary: dict, written: list[Path], wall_s: float) -> None:
    """Two tables that fit 80 columns: the costs, then the convergence."""
    if not output.human:
        return
    title = literal(f"thetaplan compare — {summary['scenario']}, {summary['runs']} runs each, seed {summary['seed']}")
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
        output.print(literal(f"  {path}"), highlight=False, soft_wrap=True)


# --- benchmark ---


@app.command()
@reports_input_errors
def benchmark(
    scenarios: Annotated[Optional[list[str]], typer.Argument(help="Scenario files; a name of an embedded scenario (bridge, christmas-island-spso) is that one (default: bridge).", show_default=False)] = None,
    algorithms: Annotated[Optional[str], typer.Option("--algorithms", metavar="NAMES", help="Comma-separated algorithms; the first is tested against the others (default: every algorithm of the study).", show_default=False)] = None,
    suite: Annotated[Optional[list[str]], typer.Option("--suite", metavar="FAMILY:N", help="Instances 0..N-1 of a generated site family (forest, city, wall, christmas-island, synthetic-terrain), repeatable; the scenarios given join them. Registered hyper-parameters, no tuning; a report over the instances (docs/benchmark.md).", show_default=False)] = None,
    particles: Annotated[Optional[int], typer.Option(min=4, metavar="N", help="Population of every algorithm, at least 4 (default 30; with --suite: each instance's own).", show_default=False)] = None,
    iterations: Annotated[Optional[int], typer.Option(min=2, metavar="N", help="Iterations, at least 2: the budget is particles × iterations evaluations (default 100; with --suite: each instance's own).", show_default=False)] = None,
    runs: Annotated[Optional[int], typer.Option(metavar="N", help="Held-out seeds per algorithm and scenario, at least 5 (default 30; with --suite 10).", show_default=False)] = None,
    trials: Annotated[Optional[int], typer.Option(min=1, metavar="N", help="Tuning trials per algorithm and scenario (optuna; default 8; not with --suite).", show_default=False)] = None,
    tuning_seeds: Annotated[Optional[int], typer.Option(min=1, metavar="N", help="Runs per tuning trial, seeds apart from the held-out ones (default 3; not with --suite).", show_default=False)] = None,
    like_for_like: Annotated[Optional[bool], typer.Option("--like-for-like/--no-like-for-like", metavar="", help="Also θ-PSO vs PSO at equal hyper-parameters on the bridge, 100 × 300 (default: yes; not with --suite).", show_default=False)] = None,
    set_: Annotated[Optional[list[str]], typer.Option("--set", metavar="KEY=VALUE", help="A planner setting for every run, e.g. violation=exact.", show_default=False)] = None,
    out: Annotated[Path, typer.Option("--out", "-o", metavar="DIR", help="Folder for the report, figures and each scenario's compare.")] = Path("benchmark"),
    seed: Annotated[int, typer.Option(min=0, metavar="N", help="Root seed of tuning and held-out seeds.")] = 0,
    workers: Annotated[Optional[int], typer.Option(min=1, metavar="N", help="Worker processes (default: all cores; 1: in this process); never more than the runs or the cores.", show_default=False)] = None,
    dask: Annotated[Optional[str], typer.Option(metavar="WHERE", help="Run on Dask: 'local' (a LocalCluster) or tcp://HOST:PORT.", show_default=False)] = None,
    resume: Annotated[bool, typer.Option("--resume/--no-resume", metavar="", help="Keep the tuning and finished runs in --out and do the rest.")] = False,
    force: Annotated[bool, typer.Option("--force/--no-force", metavar="", help="Overwrite a benchmark already in --out.")] = False,
) -> None:
    """Tune every algorithm alike, run held-out seeds at one budget, and test the differences; or, with --suite, judge
    them over generated sites (docs/benchmark.md)."""
    from thetaplan import benchmark as bench
    from thetaplan.experiments import make_backend

    names = tuple(a.strip() for a in algorithms.split(",") if a.strip()) if algorithms else bench.DEFAULT_ALGORITHMS
    if suite:
        for option, value in (("trials", trials), ("tuning-seeds", tuning_seeds), ("like-for-like", like_for_like)):
            if value is not None:
                raise InputError(None, f"--{option}", "a suite benchmark does not tune; drop it or drop --suite")
        protocol = bench.Protocol(names, particles, iterations, 10 if runs is None else runs, seed=seed,
                                  overrides=bench.parse_overrides(set_ or []))
        _suite_benchmark(suite, scenarios or [], protocol, out, lambda: make_backend(workers, dask), resume, force)
        return
    sites = bench.load_scenarios(scenarios or [])
    protocol = bench.Protocol(names, particles or 30, iterations or 100, 30 if runs is None else runs,
                              trials or 8, tuning_seeds or 3, seed, bench.parse_overrides(set_ or []))
    t0 = time.perf_counter()
    with progress_bar(1, "benchmark") as bar:
        tasks: dict[str, int] = {}

        def show(phase: str, finished: int, total: int) -> None:
            if phase not in tasks:
                tasks[phase] = bar.add_task(phase, total=total, status="")
            bar.update(tasks[phase], completed=finished, status=phase)

        result = bench.run_benchmark(sites, protocol, out, lambda: make_backend(workers, dask), resume=resume,
                                     force=force, progress=show)
        if like_for_like is not False:
            bench.like_for_like(bench.load_scenarios([])[0], out / "like-for-like", lambda: make_backend(workers, dask),
                                runs=runs, seed=seed)
    overall = result.stats["all scenarios"]["omnibus"]
    ranks = ", ".join(f"{k} {v:.2f}" for k, v in sorted(overall["mean_ranks"].items(), key=lambda kv: kv[1]))
    console.print(f"{overall['test']} p = {overall['p']:.3g} ({overall['why']}); mean ranks (1 = lowest cost): {ranks}",
                  highlight=False)
    console.print(f"wall time {time.perf_counter() - t0:.1f} s; written:", highlight=False)
    _print_paths(result.written)


def _suite_benchmark(entries, files, protocol, out, backend_factory, resume, force) -> None:
    """``benchmark --suite``: the instances, their runs under one progress bar, the report's headline per scope."""
    from thetaplan import suites
    from thetaplan.benchmark import load_scenarios

    t0 = time.perf_counter()
    instances = suites.suite_instances(entries, load_scenarios(files) if files else [], out / "sites")
    total = len(instances) * len(protocol.algorithms) * protocol.runs
    with progress_bar(total, "suite") as bar:
        task = bar.add_task("suite", total=total, status=f"{len(instances)} instances")
        result = suites.run_suite(instances, protocol, out, backend_factory(), resume=resume, force=force,
                                  progress=lambda d, t: bar.update(task, completed=d))
    for scope, per in result.report["summaries"].items():
        best = ", ".join(f"{a} {s['within_1pc']}/{s['runs']}" for a, s in per.items())
        console.print(f"{scope}: runs within 1 % of the best known: {best}", highlight=False)
    stats = result.report["statistics"]["all instances"]
    if stats["test"] is not None:
        order = ", ".join(f"{a} {r:.2f}" for a, r in sorted(stats["mean_ranks"].items(), key=lambda kv: kv[1]))
        console.print(f"{stats['test']} p = {stats['p']:.3g} over the instances; mean ranks: {order}", highlight=False)
    console.print(f"wall time {time.perf_counter() - t0:.1f} s; written:", highlight=False)
    _print_paths(result.written)


# --- validate ---


WARNINGS_SHOWN = 10  # doubtful findings printed one a line before the rest are counted


def report_findings(findings, source: str) -> None:
    """Stop with exit 2 on a certain finding; print each doubtful one as a warning line on stderr."""
    from thetaplan.diagnose import refusal

    error = refusal(findings, source)
    if error is not None:
        raise error
    for f in findings[:WARNINGS_SHOWN]:
        warn(f"{source}: {f.field}: {f.problem}")
    if len(findings) > WARNINGS_SHOWN:
        warn(f"{source}: and {len(findings) - WARNINGS_SHOWN} more doubtful findings (thetaplan validate --json "
             "lists them all)")


@app.command()
@reports_input_errors
def validate(
    scenario: Annotated[Optional[Path], typer.Argument(help="Scenario file (YAML, TOML, JSON). Default: the embedded bridge.")] = None,
    plan_file: Annotated[Optional[Path], typer.Option("--plan", help="Also check this plan file (against SCENARIO if given).")] = None,
    violation: Annotated[Optional[str], typer.Option(help="Violation model: union, paper or exact (default: the scenario's).")] = None,
    quiet: QuietOption = False,
    as_json: JsonOption = False,
    missions: Annotated[Optional[list[Path]], typer.Option("--mission", help="Certify these .waypoints/.plan missions "
                        "(edited ones too) against SCENARIO and each other; repeat for each UAV.", show_default=False)] = None,
    firmware: Annotated[Optional[str], typer.Option(help="Autopilot of the missions: ardupilot or px4 (default: the "
                        ".plan's firmwareType, else ardupilot).", show_default=False)] = None,
    rtl_alt: RtlAltOption = None,
    margin: MarginOption = None,
) -> None:
    """Check a scenario (and a plan, or missions) without planning; exit 2 if planning cannot succeed, 3 if the plan or
    a mission collides."""
    from thetaplan.diagnose import certain, prepare
    from thetaplan.planner import read_plan
    from thetaplan.plans import check_plan_matches

    if missions:
        check_mission_options(rtl_alt, margin)
        return _validate_missions(Output(as_json, quiet), scenario, missions, firmware, rtl_alt, margin or 0.0)
    output = Output(as_json, quiet)
    summary: dict = {"command": "validate"}
    made = read_plan(plan_file) if plan_file is not None else None
    findings = []
    against = "against the site stored in the plan file only; give SCENARIO to check it against your site"
    if made is None or scenario is not None:
        site, settings, findings = prepare(scenario, violation=violation)
        source = _scenario_source(scenario)
        if made is not None:
            check_plan_matches(made, site, plan_file)
            against = f"against {source}"
        summary.update(source=source, scenario=site.name, violation_model=settings.violation, certain=len(certain(findings)),
                       findings=[{"severity": f.severity, "field": f.field, "problem": f.problem} for f in findings])
        output.print(_findings_table(findings, source, settings.violation))
    if made is not None:
        summary.update(plan=str(plan_file), plan_scenario=made.scenario.name, feasible=made.feasible,
                       clearance=made.certificate.clearance, certified=against,
                       conflicts=[dataclasses.asdict(c) for c in made.certificate.conflicts],
                       mission=made.mission_certificate.to_dict(made.names) if made.mission_certificate is not None else None)
    output.emit(summary)
    if made is not None:
        _validate_plan(output, made, plan_file, against)
    if certain(findings):
        raise fail(f"{source}: {len(certain(findings))} certain finding(s): planning cannot succeed")


def _findings_table(findings, source: str, violation: str):
    """The findings as a table (or one line when there are none)."""
    if not findings:
        return literal(f"{source}: no findings ({violation} violation model)")
    from rich.table import Table

    table = Table(title=literal(f"thetaplan validate — {source} ({violation} violation model)"))
    table.add_column("severity", no_wrap=True)
    table.add_column("field", overflow="fold")
    table.add_column("finding", overflow="fold")
    for f in findings:
        style = "bold red" if f.severity == "certain" else "yellow"
        table.add_row(f"[{style}]{f.severity}[/]", literal(f.field), literal(f.problem))
    return table


def _validate_plan(output: Output, made, source: Path, against: str) -> None:
    """Print a plan's verdict and its missions', saying what they were certified ``against``; exit 3 if
    either certificate fails."""
    if not made.feasible:
        raise fail(f"{source}: the plan is NOT collision-free: {made.certificate.describe([u.name for u in made.uavs])}",
                   EXIT_INFEASIBLE)
    from thetaplan.site.units import distance_unit

    clearance = _clearance_text(made.certificate.clearance, made.scenario.formation.uav_radius,
                                distance_unit(made.scenario))
    output.print(literal(f"{source}: plan for {made.scenario.name!r} is consistent and collision-free ({clearance}), "
                         f"certified {against}"), highlight=False, soft_wrap=True)
    if made.mission_certificate is not None:
        table = key_value_table()
        mission_rows(table, made.mission_certificate, made.names)
        output.print(table)
        refuse_unsafe_mission(made, False, f" ({source})")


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


def _validate_missions(output: Output, scenario: Optional[Path], files: list[Path], firmware: Optional[str], rtl_alt,
                       margin: float) -> None:
    """``validate --mission``: rebuild what each vehicle flies from its file and certify all of them together."""
    from thetaplan.export.readback import read_mission
    from thetaplan.site.geodesy import LocalFrame
    from thetaplan.mission import FIRMWARES, MissionSpec, certify_missions, fly
    from thetaplan.site.load import load_scenario

    site = load_scenario(scenario)
    source = _scenario_source(scenario)
    if firmware is not None and firmware not in FIRMWARES:
        raise InputError(None, "--firmware", f"must be one of {', '.join(FIRMWARES)} (got {firmware!r})")
    frame = LocalFrame.of(site, source)
    read = [read_mission(f, frame, site.ground_height) for f in files]
    chosen = {firmware or m.firmware or "ardupilot" for m in read}
    if len(chosen) > 1:
        raise InputError(None, "--firmware", f"the missions name different firmware ({', '.join(sorted(chosen))}): "
                         "give --firmware")
    spec = MissionSpec(firmware=chosen.pop(), rtl_alt=rtl_alt, margin=margin)
    flown = []
    for path, m in zip(files, read):
        try:
            flown.append(fly(m.name, m.home, m.items, spec.autopilot, spec.return_alt, site.ground_height))
        except InputError as exc:
            raise exc.with_source(path) from None
    cert = certify_missions(flown, site, spec)
    names = [m.name for m in flown]
    output.emit({"command": "validate", "source": source, "missions": [str(f) for f in files], "firmware": spec.firmware,
                 "feasible": cert.feasible, "clearance": cert.clearance,
                 "separation": cert.separation.distance if len(flown) > 1 else None})
    from rich.table import Table

    table = Table(title=literal(f"thetaplan validate — {len(files)} mission(s) on {site.name} ({source}), {spec.firmware}"),
                  show_header=False, box=None)
    table.add_column(style="bold")
    table.add_column()
    for m in flown:
        ends = {20: "RTL", 21: "LAND"}
        last = next((ends[it.command] for it in reversed(m.items) if it.command in ends), "hovers at its last waypoint")
        table.add_row(literal(m.name), f"{len(m.items)} items, {len(m.legs)} legs, {m.duration:.1f} s, ends: {last}")
    verdict = "[green]certified[/]" if cert.feasible else "[bold red]NOT certified[/]"
    table.add_row("missions", verdict)
    leg_rows(table, cert, names)
    output.print(table)
    if not cert.feasible:
        raise fail(f"{source}: the missions are NOT collision-free: {cert.describe(names)}", EXIT_INFEASIBLE)


# --- fly ---


@app.command("fly")
@reports_input_errors
def fly_command(
    plan_file: Annotated[Path, typer.Argument(metavar="PLAN", help="Plan JSON written by `thetaplan plan`.")],
    connect: Annotated[list[str], typer.Option("--connect", "-c", metavar="URL",
                                               help="MAVLink URL of a vehicle (tcp:HOST:PORT, udp:..., a serial "
                                                    "device), one per UAV in the plan's order.")],
    scenario: Annotated[Optional[Path], typer.Option(
        "--scenario", "-s", help="The site flown at: the plan must have been made for it.")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the logs and the report.")] = Path("flight"),
    check: Annotated[bool, typer.Option("--check", metavar="", help="Dry run: the pre-flight checks only, nothing uploaded "
                                                       "or armed.")] = False,
    set_params: Annotated[bool, typer.Option("--set-params", metavar="", help="Set the parameters the flight relies on where "
                                                                  "they differ (read back after).")] = False,
    home_tolerance: Annotated[float, typer.Option(min=0.0, max=1000.0, help="Largest distance of a vehicle from "
                                                  "its planned home, m (at most the track tolerance).")] = 0.5,
    abort_on: Annotated[Optional[str], typer.Option(metavar="KEY=VALUE,...", help="Abort the flight beyond these "
                                                    "limits: formation=M (default 0.8) and track=M (0.5), the "
                                                    "certified envelope's tolerances; clearance=M, link=S.")] = None,
    timeout: Annotated[float, typer.Option(min=1.0, max=600.0, help="Seconds to wait for each vehicle's "
                                           "heartbeat.")] = 30.0,
) -> None:
    """Fly a certified plan as one formation on ArduPilot vehicles over MAVLink: pre-flight checks, upload,
    take-off, formation keeping along the certified trajectory, the certified end; logs and a report."""
    from thetaplan.atomic import check_folder, check_targets
    from thetaplan.fly.command import report_paths, run
    from thetaplan.plans import with_certified_missions

    if scenario is None:
        raise InputError(None, "--scenario", "give the site flown at (--scenario SITE): a plan is only flown "
                         "where it was certified")
    flight_plan = _read_plan_for(plan_file, scenario)
    if flight_plan.mission_certificate is None and flight_plan.feasible:
        flight_plan = with_certified_missions(flight_plan, mission_spec(None, None, "ardupilot"), True)
    if flight_plan.mission_certificate is not None and flight_plan.mission_certificate.spec.firmware != "ardupilot":
        raise InputError(plan_file, "mission.firmware", "fly flies ArduPilot Copter only (the plan's missions are "
                         f"for {flight_plan.mission_certificate.spec.firmware})")
    if not check:
        check_folder(out, "--out")
        check_targets(report_paths(out, flight_plan.names), "--out", inputs=(plan_file, scenario))
    from thetaplan.site.load import load_scenario

    code = run(flight_plan, load_scenario(scenario), connect, out, check, set_params, home_tolerance, abort_on,
               timeout, console.made(), err_console.made())
    if code:
        raise typer.Exit(code)


@contextlib.contextmanager
def _only_the_command(first: list[str]):
    """The app with only the command named by ``first`` (the first argument) registered, when it names one: typer
    builds every registered command's options (their annotations, ~2 ms a command) before it parses any; the others
    are put back afterwards. Anything else (``--help``, a typo) keeps them all."""
    commands = app.registered_commands
    named = [c for c in commands if first and (c.name or get_command_name(c.callback.__name__)) == first[0]]
    app.registered_commands = named or commands
    try:
        yield
    finally:
        app.registered_commands = commands


def main() -> None:
    """The command line (:func:`thetaplan.entry.main` calls it for the ``thetaplan`` script)."""
    from thetaplan.interrupts import install

    install()  # SIGINT, SIGTERM and SIGHUP raise KeyboardInterrupt, held while compiled code runs
    if answer_version():  # before typer builds any command (~15 ms); the script answers before importing this module
        sys.exit(0)
    try:
        with _only_the_command(sys.argv[1:2]):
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
    exit_command(code if isinstance(code, int) else 0)  # without the interpreter's teardown (thetaplan.runtime)
