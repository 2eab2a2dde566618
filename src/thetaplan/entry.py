"""The ``thetaplan`` script: ``--version`` answered before the command line's libraries load (typer and rich: ~70 ms
of a 0.11 s answer otherwise), everything else by :func:`thetaplan.cli.main`."""

from __future__ import annotations

import sys

from thetaplan.version import answer_version


def main() -> None:
    """Entry point of the ``thetaplan`` script."""
    if answer_version():
        sys.exit(0)
    from thetaplan.cli import main as command_line

    command_line()
