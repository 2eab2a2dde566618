"""The cross-field checks of a scenario (bounds ordered, start inside the bounds, ...) and the wording of pydantic's
errors, so that every message names the field it is about (docs/errors.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from thetaplan.errors import InputError
from thetaplan.site.kinds import KINDS, forms, kind_of
from thetaplan.site.schema import Scenario
from thetaplan.site.terrain import scale_problem
from thetaplan.site.validity import obstacles_containing


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if part in KINDS:  # the discriminator's tag of an obstacle entry
            continue
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


_HINTS = {  # clearer wording for the commonest mistakes, by (field, pydantic error type)
    ("formation.offsets", "too_short"): "a formation needs at least 1 UAV (offset [0, 0, 0] flies one alone)",
    ("obstacles", "too_short"): "the obstacle list is empty: at least one obstacle is required",
}


def _shown(value: Any) -> str:
    """`` (got value)`` for scalars, shortened; nothing for containers (they can be huge or nested deeply)."""
    if isinstance(value, (dict, list, tuple, set)):
        return ""
    text = repr(value)
    return f" (got {text[:60]}{'...' if len(text) > 60 else ''})"


def validation_problem(exc: ValidationError) -> tuple[str, str]:
    """The field and the problem of a pydantic error, worded for a user (the first error only)."""
    return _pydantic_problem(exc.errors()[0])


def _pydantic_problem(err: dict[str, Any]) -> tuple[str, str]:
    field = _format_loc(err["loc"]) or "(top level)"
    kind = err["type"]
    if kind == "extra_forbidden":
        return field, "unknown key"
    if kind == "missing":
        return field, "missing required key"
    if kind == "value_error":
        return field, str(err["ctx"]["error"])
    if kind in ("union_tag_not_found", "union_tag_invalid"):
        return field, forms()
    hint = _HINTS.get((field, kind))
    if hint is None and kind in ("too_short", "too_long"):
        ctx = err["ctx"]
        most = f"at least {ctx['min_length']}" if kind == "too_short" else f"at most {ctx['max_length']}"
        hint = f"needs {most} items (got {ctx.get('actual_length', 'more')})"
    message = hint or f"{err['msg'][0].lower()}{err['msg'][1:]}"
    return field, message + _shown(err.get("input")) + _quoted_number_hint(kind, err.get("input"))


def _quoted_number_hint(kind: str, value: Any) -> str:
    """YAML 1.1 reads ``1e5`` (no dot) as text: say so when a number was expected and text that is one was found."""
    if kind not in ("float_type", "int_type") or not isinstance(value, str):
        return ""
    try:
        float(value)
    except ValueError:
        return ""
    return ": write it without quotes, and in YAML with a dot before the exponent (1.0e5, not 1e5)"


def _bounds_problems(s: Scenario) -> list[tuple[str, str]]:
    problems = [
        (f"bounds.{axis}", f"min must be less than max (got [{lo}, {hi}]): the space is reversed or has zero size")
        for axis in ("x", "y", "z")
        for lo, hi in [getattr(s.bounds, axis)]
        if not lo < hi
    ]
    if s.bounds.z[0] < 0:
        problems.append(("bounds.z", f"must not go below the ground z = 0 (got min {s.bounds.z[0]})"))
    return problems


def _point_problems(s: Scenario) -> list[tuple[str, str]]:
    problems: list[tuple[str, str]] = []
    lower, upper = s.bounds.lower, s.bounds.upper
    for key in ("start", "target"):
        p = getattr(s, f"{key}_point")
        hit = obstacles_containing(s, p)
        ground = float(s.ground_height(p[:2]))
        if np.any(p < lower) or np.any(p > upper):
            problems.append((key, f"{p.tolist()} lies outside the bounds"))
        elif p[2] <= ground:
            problems.append((key, f"altitude {p[2]:g} is at or below the ground ({ground:g})"))
        elif len(hit):
            problems.append((key, f"{p.tolist()} lies inside obstacles[{hit[0]}]{_named(s, hit[0])} (the obstacle "
                             "itself)"))
    return problems


def _band_problems(s: Scenario) -> list[tuple[str, str]]:
    a, (z_lo, z_hi) = s.altitude, s.bounds.z
    if not a.min < a.max:
        return [("altitude", f"min must be less than max (got {a.min}, {a.max}): the band is inverted or empty")]
    if a.reference == "ground":
        return [] if a.min >= 0 else [("altitude.min", f"a band above the ground starts at 0 or higher (got {a.min})")]
    if a.min < z_lo or a.max > z_hi:
        return [("altitude", f"the band [{a.min}, {a.max}] must lie within bounds.z [{z_lo}, {z_hi}]")]
    return []


def _named(s: Scenario, k: int) -> str:
    name = s.obstacles[k].name
    return f" ({name})" if name else ""


def _obstacle_problems(s: Scenario) -> list[tuple[str, str]]:
    """At least one obstacle; each stands upright and is no larger than the site, by its kind's rule (a cylinder:
    "huge" is a radius above the bounds' diagonal; a prism's footprint is a valid polygon). (Obstacles in map
    coordinates must also touch the bounds: :func:`thetaplan.site.load._resolved`.)"""
    if not s.obstacles:
        return [("obstacles", "the obstacle list is empty: at least one obstacle is required (in obstacles or "
                 "obstacles_from)")]
    diagonal = float(np.hypot(*(s.bounds.upper - s.bounds.lower)[:2]))
    problems: list[tuple[str, str]] = []
    for k, o in enumerate(s.obstacles):
        bad = kind_of(o).problem(o, diagonal)
        if bad is not None:
            problems.append((f"obstacles[{k}].{bad[0]}", bad[1]))
    return problems


def centroid_box(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner ``(3,)`` of the region where the centroid keeps every UAV inside the bounds."""
    offsets = scenario.offsets
    if scenario.formation.orientation == "heading":
        horizontal = float(np.max(np.linalg.norm(offsets[:, :2], axis=1)))
        low_off = np.array([-horizontal, -horizontal, offsets[:, 2].min()])
        high_off = np.array([horizontal, horizontal, offsets[:, 2].max()])
    else:
        low_off, high_off = offsets.min(axis=0), offsets.max(axis=0)
    lower = scenario.bounds.lower - low_off
    upper = scenario.bounds.upper - high_off
    for axis, name in enumerate("xyz"):
        if not lower[axis] < upper[axis]:
            raise InputError(
                None, "formation.offsets", f"the formation ({high_off[axis] - low_off[axis]:g} m along {name}) "
                f"does not fit inside bounds.{name}",
            )
    return lower, upper


def _formation_problems(s: Scenario) -> list[tuple[str, str]]:
    """UAVs at least 2·r_Q apart (a rigid formation keeps these distances), and the formation fits the bounds."""
    offsets, gap = s.offsets, 2 * s.formation.uav_radius
    distance = np.linalg.norm(offsets[:, None, :] - offsets[None, :, :], axis=2)
    close = np.argwhere(np.tril(distance < gap, k=-1))  # pairs (n, m) with m < n, in order
    if len(close):
        n, m = close[0]
        what = "duplicates" if distance[n, m] == 0 else f"is {distance[n, m]:.3g} m from"
        return [(f"formation.offsets[{n}]", f"{what} offset {m} ({offsets[m].tolist()}), closer than "
                 f"2·uav_radius = {gap:g} m: the UAVs would collide")]
    try:
        centroid_box(s)
    except InputError as exc:
        return [(exc.field or "formation.offsets", exc.problem)]
    return []


def _terrain_problems(s: Scenario) -> list[tuple[str, str]]:
    """The DEM reads, covers the bounds, and its heights share the datum of z (``origin.alt`` 0)."""
    if s.terrain is None:
        return []
    try:
        grid = s.terrain_grid
    except InputError as exc:
        return [(exc.field or "terrain.dem", exc.problem)]
    rows, cols = grid.heights.shape
    corners = np.array([[x, y] for x in s.bounds.x for y in s.bounds.y])
    u, v = grid.index(corners)
    if np.any((u < -0.5) | (u > cols - 0.5) | (v < -0.5) | (v > rows - 0.5)):
        return [("bounds", f"the bounds reach beyond the DEM {Path(s.terrain.dem).name} ({cols} × {rows} cells): "
                 "the ground there is unknown")]
    scale = scale_problem(grid, s.bounds.lower, s.bounds.upper, Path(s.terrain.dem))
    if scale:
        return [("terrain.dem", scale)]
    if s.terrain.frame == "crs" and s.origin is not None and s.origin.alt != 0:
        return [("origin.alt", f"must be 0 with a DEM: z is measured from the DEM's datum (got {s.origin.alt})")]
    return []


def _geometry_problems(s: Scenario) -> list[tuple[str, str]]:
    """Cross-field rules that a single field cannot check, in the order they are reported (docs/errors.md)."""
    problems = _bounds_problems(s) or _terrain_problems(s)
    if problems:
        return problems
    return [*_obstacle_problems(s), *_point_problems(s), *_band_problems(s), *_formation_problems(s)]
