"""What a command prints on stdout: rich tables (default), nothing (``--quiet``) or one JSON object (``--json``).

Errors, warnings and progress go to stderr whatever the mode, so ``thetaplan plan --json | jq`` reads only JSON.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

if TYPE_CHECKING:
    from rich.console import Console
    from rich.table import Table

QuietOption = Annotated[bool, typer.Option("--quiet/--no-quiet", "-q", metavar="", help="Print no summary and no progress (errors and warnings still go to stderr).")]
JsonOption = Annotated[bool, typer.Option("--json/--no-json", metavar="", help="Print a machine-readable summary on stdout, and nothing else there.")]


def make_console(stderr: bool = False) -> "Console":
    """A rich console on stdout (or stderr); made when a command runs, so that it reads ``COLUMNS`` then (80 when
    piped). The tables below fit that width without cutting numbers."""
    from rich.console import Console

    return Console(stderr=stderr, emoji=False)  # emoji=False: a ":name:" in user text stays text


class LazyConsole:
    """A :func:`make_console` console made at its first use, so that a command that shows nothing (``--quiet``)
    does not load rich (~15 ms of a command)."""

    def __init__(self, stderr: bool = False):
        self._stderr = stderr
        self._console: "Console | None" = None

    def made(self) -> "Console":
        """The console itself (made now if not yet), for what rich keeps a console in (a progress bar, a live
        view)."""
        if self._console is None:
            self._console = make_console(self._stderr)
        return self._console

    def __getattr__(self, name: str) -> Any:
        return getattr(self.made(), name)


@dataclass
class Output:
    """The stdout of one command run: human tables, JSON or nothing."""

    as_json: bool = False
    quiet: bool = False
    console: Any = field(default_factory=LazyConsole)  # a rich Console, or a LazyConsole

    @property
    def human(self) -> bool:
        return not (self.as_json or self.quiet)

    def print(self, *renderables: Any, **options: Any) -> None:
        """``console.print`` in human mode; nothing otherwise."""
        if self.human:
            self.console.print(*renderables, **options)

    def emit(self, summary: dict[str, Any]) -> None:
        """The summary as one JSON object on stdout (``--json`` only); NaN and infinity become null."""
        if self.as_json:
            self.console.file.write(json.dumps(_json_safe(summary), indent=1, allow_nan=False) + "\n")
            self.console.file.flush()


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def key_value_table(title: str | None = None) -> "Table":
    """A two-column ``name  value`` summary; the values wrap at spaces and fold, never end in an ellipsis."""
    from rich.table import Table

    table = Table(title=title, show_header=False, box=None)
    table.add_column(style="bold", no_wrap=True)
    table.add_column(overflow="fold")
    return table


HEADER_WIDTH = 7  # characters: a numeric column is at least this wide (its header wraps at spaces within it)


@functools.cache
def _numeric_table_class() -> type:
    """rich's ``Table`` with number columns as wide as their longest header word or cell (at least
    :data:`HEADER_WIDTH`) when that fits the console: rich then wraps headers at spaces and never breaks a word.
    When it does not fit, rich folds them. (Made at the first numeric table: rich loads when something is shown.)"""
    from rich.table import Table
    from rich.text import Text

    def cell_len(cell) -> int:
        return Text.from_markup(cell).cell_len if isinstance(cell, str) else 0

    class NumericTable(Table):
        def __rich_console__(self, console, options):
            widths = [max([HEADER_WIDTH, *map(len, str(c.header).split()), *map(cell_len, c._cells)])
                      for c in self.columns[1:]]
            names = max([len(str(self.columns[0].header)), *map(cell_len, self.columns[0]._cells)])
            fits = names + sum(widths) + len(self.columns) + 1 <= options.max_width  # + the separators and edges
            for column, width in zip(self.columns[1:], widths):
                column.width = width if fits else None
            return super().__rich_console__(console, options)

    return NumericTable


def numeric_table(title: str | None, columns: list[str]) -> "Table":
    """A table of numbers that fits 80 columns: headers wrap at spaces, never inside a word; the first column (names)
    stays whole, on the left."""
    from rich import box

    table = _numeric_table_class()(title=title, box=box.SIMPLE_HEAD, padding=(0, 0))
    for i, column in enumerate(columns):
        table.add_column(column, justify="right" if i else "left", overflow="fold", no_wrap=i == 0)
    return table
