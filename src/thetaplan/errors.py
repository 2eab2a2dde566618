"""Errors a user can act on: every one names the file, the field and the problem."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad input: the command line prints ``file: field: problem`` and exits with status 2."""

    def __init__(self, source: str | Path | None, field: str | None, problem: str):
        self.source = str(source) if source is not None else None
        self.field = field
        self.problem = problem
        super().__init__(self.line())

    def line(self) -> str:
        """The one-line message shown to the user."""
        parts = [p for p in (self.source, self.field) if p]
        return ": ".join([*parts, self.problem])
