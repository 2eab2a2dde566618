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
        """The one-line message shown to the user (any line breaks in the parts become spaces)."""
        parts = [p for p in (self.source, self.field) if p]
        return " ".join(": ".join([*parts, self.problem]).split())

    def with_source(self, source: str | Path | None) -> "InputError":
        """This error with ``source`` filled in if it had none (command-line options, field ``--name``, keep none)."""
        if self.source is not None or source is None or (self.field or "").startswith("--"):
            return self
        return InputError(source, self.field, self.problem)
