"""Errors a user can act on: every one names the file, the field and the problem."""

from __future__ import annotations

import unicodedata
from pathlib import Path


def printable(text: object) -> str:
    """``text`` with every control or format character (terminal escapes, bidi overrides, NUL, ...) written as its
    Python escape (``\\x1b``, ``\\u202e``), so that a message shows what is in a file and never acts on the terminal."""
    return "".join(repr(c)[1:-1] if unicodedata.category(c)[0] == "C" else c for c in str(text))


def literal(text: object) -> str:
    """User-supplied text ready for rich: control characters escaped (:func:`printable`) and markup such as ``[/]``
    or ``[link=...]`` escaped, so it is shown as written. Use it for every user string a message or table shows."""
    from rich.markup import escape  # rich loads when something is shown (``plan --quiet`` shows nothing)

    return escape(printable(text))


def caused_by_interrupt(exc: BaseException) -> bool:
    """True for Ctrl-C, also when it surfaced inside compiled code: a KeyboardInterrupt raised while a numba function
    ran comes out as ``SystemError: ... returned a result with an exception set`` with the interrupt as its context."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        if not isinstance(exc, SystemError):
            return False
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) with a message saying what was kept, e.g. the runs of a compare that ``--resume`` continues."""


class InputError(Exception):
    """Bad input: the command line prints ``file: field: problem`` and exits with status 2."""

    def __init__(self, source: str | Path | None, field: str | None, problem: str, argument: bool = False):
        self.source = str(source) if source is not None else None
        self.field = field
        self.problem = problem
        self.argument = argument  # ``field`` names an argument of the function that raised it, not a file's field
        super().__init__(self.line())

    @classmethod
    def for_argument(cls, name: str, problem: str, source: str | Path | None = None) -> "InputError":
        """Bad value of the argument ``name`` of a library function; the command line shows it as ``--name``."""
        return cls(source, name, problem, argument=True)

    def line(self, as_option: bool = False) -> str:
        """The one-line message shown to the user (line breaks in the parts become spaces, other control characters
        are shown escaped); ``as_option``: an argument's name as the command-line option ``--name``."""
        field = self.field
        if as_option and self.argument and field:
            field = "--" + field.lstrip("-").replace("_", "-")
        parts = [p for p in (self.source, field) if p]
        return printable(" ".join(": ".join([*parts, self.problem]).split()))

    def with_source(self, source: str | Path | None) -> "InputError":
        """This error with ``source`` filled in if it had none (command-line options, field ``--name``, keep none)."""
        if self.source is not None or source is None or self.argument or (self.field or "").startswith("--"):
            return self
        return InputError(source, self.field, self.problem)


class NotCertifiable(InputError):
    """A well-formed mission that asks for something the certificate does not model (a command, frame or parameter
    outside the closed world of docs/model.md): the command line prints ``file: item N: problem`` and exits with
    status 3, as for a mission that is not collision-free."""

    def with_source(self, source: str | Path | None) -> "NotCertifiable":
        if self.source is not None or source is None:
            return self
        return NotCertifiable(source, self.field, self.problem)
