"""The format registry and the options every exporter receives."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from thetaplan.atomic import safe_name
from thetaplan.mission import AltitudeFrame, MissionSpec
from thetaplan.plans import Plan
from thetaplan.site.geodesy import LocalFrame

__all__ = ["AltitudeFrame", "ExportOptions", "FORMATS", "Format", "file_stem", "register"]


@dataclass(frozen=True)
class ExportOptions(MissionSpec):
    """How missions are written and flown: the mission model's settings (end, firmware, RTL altitude, speed on the
    longest UAV path, margins, the altitude frame the files use: ``alt_frame``, certified with the rest)."""


Renderer = Callable[[Plan, "LocalFrame | None", ExportOptions], "dict[str, str] | dict[str, bytes]"]


@dataclass(frozen=True)
class Format:
    """One export format: ``render(plan, frame, options) -> {file name: text (or bytes, for a binary file)}``."""

    name: str
    description: str
    render: Renderer
    geographic: bool = True  # needs the scenario's origin (frame is never None)


FORMATS: dict[str, Format] = {}


def register(name: str, description: str, geographic: bool = True) -> Callable[[Renderer], Renderer]:
    """Decorator: register ``render`` as format ``name``."""

    def wrap(render: Renderer) -> Renderer:
        FORMATS[name] = Format(name, description, render, geographic)
        return render

    return wrap


def file_stem(plan: Plan) -> str:
    """Prefix of every exported file: the scenario name, safe for file systems."""
    return safe_name(plan.scenario.name)
