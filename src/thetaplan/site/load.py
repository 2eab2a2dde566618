"""Loading a scenario: parse a file, validate it (:mod:`thetaplan.site.checks`), and resolve what it refers to (map
files in ``obstacles_from``, lat/lon obstacles, the DEM's path), so that every obstacle is in local metres."""

from __future__ import annotations

from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from thetaplan.errors import InputError
from thetaplan.site.checks import _bounds_problems, _geometry_problems, _terrain_problems, validation_problem
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.kinds import Cylinder, Prism, kind_of
from thetaplan.site.mapfiles import MapObstacle, map_obstacles, outside_bounds
from thetaplan.site.readers import read_mapping, read_text
from thetaplan.site.schema import Scenario
from thetaplan.site.terrain import UNKNOWN_HEIGHT, ground_span


def _resolved(s: Scenario, source: str | Path | None, folder: Path) -> Scenario:
    """``s`` with every obstacle in local metres: lat/lon circles and rings projected, ``obstacles_from`` read
    (paths relative to ``folder``, the scenario file's) and appended in order."""
    if not s.obstacles_from and all(kind_of(o).local for o in s.obstacles):
        return s
    frame = LocalFrame.of(s, source) if s.origin is not None else None  # a DEM's grid metres, else aeqd
    out: list[Any] = []
    for k, o in enumerate(s.obstacles):
        if kind_of(o).local:
            out.append(o)
            continue
        if frame is None:
            raise InputError(source, f"obstacles[{k}]", "an obstacle in lat/lon needs the scenario's origin "
                             "{lat, lon, alt}")
        ob = kind_of(o).to_local(o, frame)
        if outside_bounds(ob, (s.bounds.lower, s.bounds.upper)):
            raise InputError(source, f"obstacles[{k}]", "lies wholly outside the bounds (wrong origin, or lat and "
                             "lon swapped?)")
        out.append(_built(source, f"obstacles[{k}]", ob))
    for i, spec in enumerate(s.obstacles_from):
        path = folder / spec.file
        default_top = s.bounds.z[1]
        for ob in map_obstacles(read_text(path), path, spec, frame, (s.bounds.lower, s.bounds.upper), default_top):
            if ob.on_ground:
                ob = _on_ground(s, ob, path)
            out.append(_built(path, ob.label, replace(ob, label=f"{path.name} {ob.label}")))
    return s.model_copy(update={"obstacles": out, "obstacles_from": []})


def _on_ground(s: Scenario, ob: MapObstacle, path: Path) -> MapObstacle:
    """``ob`` (base 0, top its height) stood on the ground: from the lowest ground under its footprint's bounding
    box to its height above the highest (conservative on a slope; flat ground: unchanged)."""
    grid = s.terrain_grid
    if grid is None:
        return ob
    if ob.center is not None:
        lower, upper = np.subtract(ob.center, ob.radius), np.add(ob.center, ob.radius)
    else:
        lower, upper = ob.rings[0].min(axis=0), ob.rings[0].max(axis=0)
    low, high = ground_span(grid, lower, upper)
    if high >= UNKNOWN_HEIGHT:
        raise InputError(path, ob.label, "stands on unknown ground (the DEM's nodata, or beyond the DEM)")
    return replace(ob, base=low, top=high + ob.top)


def _built(source: str | Path | None, field: str, ob: MapObstacle) -> Cylinder | Prism:
    """The scenario model of a projected obstacle; :class:`InputError` if it breaks the limits of a field."""
    name = ob.label or None
    try:
        if ob.center is not None:
            return Cylinder(center=[float(ob.center[0]), float(ob.center[1]), ob.base], radius=float(ob.radius),
                            height=ob.top, name=name)
        shell, *holes = [np.asarray(r, dtype=float).tolist() for r in ob.rings]
        return Prism(polygon=shell, holes=holes, base=ob.base, top=ob.top, name=name)
    except ValidationError as exc:
        where, problem = validation_problem(exc)
        raise InputError(source, f"{field} ({where})", problem) from None


def _resolve_dem(data: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``terrain.dem`` made absolute, relative to ``folder`` (the scenario file's; a plan file then stores it so)."""
    terrain = data.get("terrain")
    if not (isinstance(terrain, dict) and isinstance(terrain.get("dem"), str) and terrain["dem"]):
        return data
    return {**data, "terrain": {**terrain, "dem": str((folder / terrain["dem"]).resolve())}}


def parse_scenario(data: Any, source: str | Path | None = None, folder: str | Path | None = None) -> Scenario:
    """Validate already-parsed scenario data; raise :class:`InputError` naming the first bad field.

    Map files named in ``obstacles_from`` and the DEM are read relative to ``folder`` (default: ``source``'s folder).
    """
    folder = Path(folder) if folder is not None else (Path(source).parent if source is not None else Path())
    if not isinstance(data, dict):
        raise InputError(source, "(top level)", "expected a mapping of scenario keys at the top level")
    data = _resolve_dem(data, folder)
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        field, problem = validation_problem(exc)
        raise InputError(source, field, problem) from None
    problems = _bounds_problems(scenario) or _terrain_problems(scenario)  # map files may stand on the DEM
    if problems:
        raise InputError(source, *problems[0])
    scenario = _resolved(scenario, source, folder)
    problems = _geometry_problems(scenario)
    if problems:
        raise InputError(source, *problems[0])
    return scenario


def embedded_scenario_path(name: str = "bridge") -> Path:
    """Path of a scenario shipped inside the package (``bridge`` is the paper's site)."""
    return Path(str(resources.files("thetaplan") / "data" / f"{name}.yaml"))


def named_scenario_path(name: str | Path) -> Path:
    """``name`` as a path; a name that is no file but an embedded scenario's (``bridge``, ``christmas-island-spso``)
    is that scenario's file."""
    embedded = embedded_scenario_path(str(name))
    plain = "/" not in str(name) and not Path(name).exists()
    return embedded if plain and embedded.exists() else Path(name)


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario file; ``None`` loads the embedded bridge scenario."""
    path = Path(path) if path is not None else embedded_scenario_path()
    return parse_scenario(read_mapping(path), source=path.name if path.parent == Path() else path, folder=path.parent)
