"""``thetaplan --version``: answered by the script before the command line's libraries load (:mod:`thetaplan.entry`)
and by :func:`thetaplan.cli.main` alike."""

from __future__ import annotations

import sys

__version__ = "0.1.0"  # pyproject.toml's
VERSION_ARGUMENTS = (["--version"], ["-V"])  # alone on the command line


def say_version() -> None:
    print(f"thetaplan {__version__}", flush=True)


def answer_version() -> bool:
    """Print the version if the arguments ask for it alone; whether they did."""
    if sys.argv[1:] not in VERSION_ARGUMENTS:
        return False
    say_version()
    return True
