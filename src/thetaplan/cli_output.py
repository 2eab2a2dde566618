"""What a command prints on stdout: rich tables (default), nothing (``--quiet``) or one JSON object (``--json``).

Errors, warnings and progress go to stderr whatever the mode, so ``thetaplan plan --json | jq`` reads only JSON.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich import box
from rich.console import Console
from rich.table import Table
from rich.text import Text

QuietOption = Annotated[bool, typer.Option("--quiet/--no-quiet", "-q", metavar="", help="Print no summary (errors and warnings still go to stderr).")]
JsonOption = Annotated[bool, typer.Option("--json/--no-json", metavar="", help="Print a machine-readable summary on stdout, and nothing else there.")]


def make_console(stderr: bool = False) -> Console:
    """A rich console on stdout (or stderr); made when a command runs, so that it reads ``COLUMNS`` then (80 when
    piped). The tables below fit that width without cutting numbers."""
    return Console(stderr=stderr, emoji=False)  # emoji=False: a ":name:" in user text stays text


@dataclass
class Output:
    """The stdout of one command run: human tables, JSON or nothing."""

    as_json: bool = False
    quiet: bool = False
    console: Console | None = None

    def __post_init__(self) -> None:
        self.console = self.console or make_console()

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


def key_value_table(title: str | None = None) -> Table:
    """A two-column ``name  value`` summary; the values wrap at spaces and fold, never end in an ellipsis."""
    table = Table(title=title, show_header=False, box=None)
    table.add_column(style="bold", no_wrap=True)
    table.add_column(overflow="fold")
    return table


HEADER_WIDTH = 7  # characters: a numeric column is at least this wide (its header wraps at spaces within it)


class _NumericTable(Table):
    """A table whose number columns are as wide as their longest header word or cell (at least
    :data:`HEADER_WIDTH`) when that fits the console: rich then wraps headers at spaces and never breaks a word.
    When it does not fit, rich folds them."""

    def __rich_console__(self, console, options):
        widths = [max([HEADER_WIDTH, *map(len, str(c.header).split()), *map(_cell_len, c._cells)])
                  for c in self.columns[1:]]
        names = max([len(str(self.columns[0].header)), *map(_cell_len, self.columns[0]._cells)])
        fits = names + sum(widths) + len(self.columns) + 1 <= options.max_width  # + the separators and edges
        for column, width in zip(self.columns[1:], widths):
            column.width = width if fits else None
        return super().__rich_console__(console, options)


def _cell_len(cell) -> int:
    return Text.from_markup(cell).cell_len if isinstance(cell, str) else 0


def numeric_table(title: str | None, columns: list[str]) -> Table:
    """A table of numbers that fits 80 columns: headers wrap at spaces, never inside a word; the first column (names)
    stays whole, on the left."""
    table = _NumericTable(title=title, box=box.SIMPLE_HEAD, padding=(0, 0))
    for i, column in enumerate(columns):
        table.add_column(column, justify="right" if i else "left", overflow="fold", no_wrap=i == 0)
    return table
