"""The format registry and the options every exporter receives."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal

from thetaplan.formation import CRUISE_SPEED
from thetaplan.geodesy import LocalFrame
from thetaplan.planner import Plan

MissionEnd = Literal["rtl", "land"]
AltitudeFrame = Literal["relative", "terrain", "amsl"]


@dataclass(frozen=True)
class ExportOptions:
    """How missions are flown. ``speed`` is the cruise speed on the longest UAV path; see :func:`uav_speeds`."""

    speed: float = CRUISE_SPEED  # m/s, reference cruise speed
    end: MissionEnd = "rtl"  # last mission item: return to launch or land at the target
    alt_frame: AltitudeFrame = "relative"  # mission altitudes above home, above the terrain, or above sea level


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
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in plan.scenario.name)
