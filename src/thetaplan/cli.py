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

class _OneLineUsageErrors(TyperGroup):
    """Command-line mistakes (a value of the wrong type, an unknown option or command) as one ``error:`` line."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except typer.BadParameter.__base__ as exc:  # click's UsageError, which typer vendors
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


@app.callback()
def _root() -> None:
    """Plan, export, show and simulate UAV formation paths with angle-encoded PSO."""

err_console = Console(stderr=True)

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
    out: Annotated[Path, typer.Option("--out", "-o", help="Plan file to write.")] = Path("plan.json"),
) -> None:
    """Plan a collision-free formation path and write the plan JSON."""
    from thetaplan.atomic import check_writable
    from thetaplan.diagnose import prepare
    from thetaplan.planner import plan as run_plan

    site, settings, findings = prepare(
        scenario, algorithm=algorithm, seed=seed, particles=particles, waypoints=waypoints,
        iterations=iterations, subdivisions=subdivisions, violation=violation,
    )
    check_writable(out, inputs=(scenario,))
    report_findings(findings, _scenario_source(scenario))
    t0 = time.perf_counter()
    with progress_bar(settings.iterations, "planning") as bar:
        task = bar.add_task(f"{settings.algorithm}", total=settings.iterations, status="")
        result = run_plan(site, settings, progress=lambda k, best: bar.update(task, completed=k, status=f"J={best:.2f}"))
    try:
        written = result.write(out)
    except OSError as exc:
        raise fail(f"{out}: cannot write the plan: {exc.strerror or exc}", 1) from None
    _print_summary(result, _scenario_source(scenario), written, time.perf_counter() - t0)
    if not result.feasible:
        raise fail(
            f"the plan is NOT collision-free (written to {written} with feasible: false): "
            f"{result.certificate.describe([u.name for u in result.uavs])}",
            EXIT_INFEASIBLE,
        )


def _print_summary(result, source: str, written: Path, wall_s: float) -> None:
    table = Table(title=f"thetaplan plan — {result.scenario.name} ({source})", show_header=False, box=None)
    table.add_column(style="bold")
    table.add_column()
    c = result.cost
    s = result.settings
    table.add_row("algorithm", f"{s.algorithm}  seed {s.seed}  {s.particles} particles × {len(result.history)} iterations")
    table.add_row("cost J", f"{c['total']:.3f}")
    table.add_row("  length J1", f"{c['length']:.3f} m")
    table.add_row("  violation J2", f"{c['violation']:.3g}  ({s.violation} model)")
    table.add_row("  altitude J3", f"{c['altitude']:.3f}")
    clearance = result.certificate.clearance
    table.add_row("clearance", f"{clearance:.2f} m to the nearest obstacle surface (need ≥ {result.scenario.formation.uav_radius} m)")
    verdict = "[green]yes — collision-free by the exact certificate[/]" if result.feasible else "[bold red]NO[/]"
    table.add_row("feasible", verdict)
    table.add_row("converged", f"iteration {result.iterations_to_converge} (within 0.1 % of the final best)")
    table.add_row("evaluations", f"{result.evaluations}")
    table.add_row("time", f"{result.elapsed_s:.2f} s optimiser, {wall_s:.2f} s in all")
    table.add_row("written", str(written))
    console.print(table)


def main() -> None:
    """Entry point of the ``thetaplan`` script."""
    try:
        app()
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)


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
