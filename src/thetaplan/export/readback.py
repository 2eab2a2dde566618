"""Missions read back from ``.waypoints`` and ``.plan`` files, ground-station edits included, as the mission model's
items (``thetaplan validate SCENARIO --mission FILE...``; docs/export.md, "Checking a mission again").

``.waypoints`` are checked line by line as QGroundControl reads them (header, exactly 12 TAB-separated numeric
fields) and then loaded with pymavlink's ``mavwp`` loader, which alone is laxer (it splits on any whitespace).
``.plan`` files are QGroundControl JSON (SimpleItems only; a survey or other ComplexItem is refused, not guessed).
Altitudes are turned into local z by their MAV_FRAME: absolute (AMSL) minus the origin's altitude, relative to home
plus home's z, above terrain plus the site's ground there (flat, or its DEM).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from thetaplan.errors import InputError
from thetaplan.mission import FIRMWARES, Ground, Item
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.readers import parse_json
from thetaplan.site.readers import read_text

HEADER = "QGC WPL 110"
FIELDS = 12
ABSOLUTE_FRAMES = {0, 5}  # MAV_FRAME_GLOBAL, GLOBAL_INT: metres above mean sea level
RELATIVE_FRAMES = {3, 6}  # GLOBAL_RELATIVE_ALT(_INT): metres above home
TERRAIN_FRAMES = {10, 11}  # GLOBAL_TERRAIN_ALT(_INT): above the ground, flat at the origin's altitude here
NO_POSITION_FRAME = 2  # MAV_FRAME_MISSION
AUTOPILOTS = {fw.autopilot: fw.name for fw in FIRMWARES.values()}


@dataclass(frozen=True)
class MissionFile:
    """A mission read back: ``home`` and the items in local metres, the firmware it names (None: not said)."""

    name: str
    home: np.ndarray
    items: list[Item]
    firmware: str | None


def _local(frame: LocalFrame, ground: Ground, home_z: float, where: str, path: Path, mav_frame: int, lat: float,
           lon: float, alt: float) -> tuple[float, float, float] | None:
    """An item's position in local metres; None for an item without one (frame MISSION, or lat = lon = 0)."""
    if mav_frame == NO_POSITION_FRAME or (lat == 0 and lon == 0) or math.isnan(lat) or math.isnan(lon):
        return None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt) and abs(alt) < 1e5):
        raise InputError(path, where, f"position ({lat}, {lon}, {alt}) is not a latitude, longitude and altitude")
    if mav_frame in ABSOLUTE_FRAMES:
        z = alt - frame.origin.alt
    elif mav_frame in RELATIVE_FRAMES:
        z = home_z + alt
    elif mav_frame not in TERRAIN_FRAMES:
        raise InputError(path, where, f"MAV_FRAME {mav_frame} is not supported (use 0 absolute, 3 relative to home or "
                         "10 above terrain)")
    x, y, _ = frame.to_local(np.array([lat, lon, 0.0]))
    if mav_frame in TERRAIN_FRAMES:
        z = alt + float(ground(np.array([x, y])))
    return float(x), float(y), float(z)


def _home(frame: LocalFrame, path: Path, where: str, lat: float, lon: float, alt: float) -> np.ndarray:
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)) or (lat == 0 and lon == 0):
        raise InputError(path, where, f"home ({lat}, {lon}, {alt}) is not a position")
    x, y, _ = frame.to_local(np.array([lat, lon, 0.0]))
    return np.array([x, y, alt - frame.origin.alt])


def _check_waypoint_lines(text: str, path: Path) -> None:
    """What QGroundControl insists on and pymavlink does not: the header, TABs, 12 numeric fields, indices in order."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        raise InputError(path, "line 1", f"expected the header {HEADER!r}")
    rows = [(n, line) for n, line in enumerate(lines[1:], start=2) if line.strip()]
    if not rows:
        raise InputError(path, None, "holds no home line and no items")
    for index, (n, line) in enumerate(rows):
        fields = line.rstrip("\r\n").split("\t")
        if len(fields) != FIELDS:
            hint = " (separated by spaces, not TABs?)" if len(fields) == 1 and len(line.split()) == FIELDS else ""
            raise InputError(path, f"line {n}", f"has {len(fields)} TAB-separated fields, QGroundControl needs exactly "
                             f"{FIELDS}{hint}")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise InputError(path, f"line {n}", "every field must be a number") from None
        if values[0] != index:
            raise InputError(path, f"line {n}", f"index {fields[0]} out of order (expected {index})")


def read_waypoints(path: Path, frame: LocalFrame, ground: Ground) -> MissionFile:
    """A ``QGC WPL 110`` file: line 0 is home (absolute), the rest the items."""
    from pymavlink import mavwp

    _check_waypoint_lines(read_text(path), path)
    loader = mavwp.MAVWPLoader()
    try:
        loader.load(str(path))
    except Exception as exc:  # pymavlink raises bare Exceptions for bad lines
        raise InputError(path, None, f"pymavlink cannot read it: {exc}") from None
    points = loader.wpoints
    home = _home(frame, path, "line 2 (home)", points[0].x, points[0].y, points[0].z)
    items = []
    for wp in points[1:]:
        where = f"line {wp.seq + 2} (item {wp.seq})"
        if not wp.autocontinue:
            raise InputError(path, where, "autocontinue 0: the vehicle would stop here and wait, the rest is not flown")
        position = _local(frame, ground, float(home[2]), where, path, wp.frame, wp.x, wp.y, wp.z)
        items.append(Item(wp.command, (wp.param1, wp.param2, wp.param3, wp.param4), position, wp.seq))
    return MissionFile(path.stem, home, items, None)


def _number(value, path: Path, where: str) -> float:
    if value is None:
        return math.nan  # QGC writes NaN ("unchanged") as null
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(path, where, f"expected a number (got {value!r:.40})")
    return float(value)


def read_qgc_plan(path: Path, frame: LocalFrame, ground: Ground) -> MissionFile:
    """A QGroundControl ``.plan``: ``mission.plannedHomePosition`` and ``mission.items`` (SimpleItems)."""
    doc = parse_json(read_text(path), path)  # duplicate keys refused, as in scenario files
    mission = doc.get("mission") if isinstance(doc, dict) else None
    if not isinstance(mission, dict) or doc.get("fileType") != "Plan":
        raise InputError(path, "fileType", "not a QGroundControl plan (fileType 'Plan' with a mission)")
    home_pos = mission.get("plannedHomePosition")
    if not isinstance(home_pos, list) or len(home_pos) != 3:
        raise InputError(path, "mission.plannedHomePosition", "expected [lat, lon, alt]")
    home = _home(frame, path, "mission.plannedHomePosition",
                 *(_number(v, path, "mission.plannedHomePosition") for v in home_pos))
    raw = mission.get("items")
    if not isinstance(raw, list):
        raise InputError(path, "mission.items", "expected a list of items")
    items = []
    for seq, entry in enumerate(raw, start=1):
        where = f"mission.items[{seq - 1}]"
        if not isinstance(entry, dict) or entry.get("type") != "SimpleItem":
            raise InputError(path, where, "only SimpleItems are modelled (a survey or pattern is not certified; "
                             "convert it to waypoints in QGroundControl)")
        params = entry.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise InputError(path, f"{where}.params", "expected 7 params")
        p = [_number(v, path, f"{where}.params") for v in params]
        if entry.get("autoContinue") is not True:
            raise InputError(path, where, "autoContinue is not true: the vehicle would stop here and wait")
        command, mav_frame = (int(_number(entry.get(k), path, f"{where}.{k}")) for k in ("command", "frame"))
        position = _local(frame, ground, float(home[2]), where, path, mav_frame, p[4], p[5], p[6])
        head = tuple(0.0 if math.isnan(v) else v for v in p[:4])
        items.append(Item(command, head, position, seq))
    firmware = AUTOPILOTS.get(mission.get("firmwareType"))
    return MissionFile(path.stem, home, items, firmware)


def read_mission(path: str | Path, frame: LocalFrame, ground: Ground = lambda xy: 0.0) -> MissionFile:
    """A ``.waypoints`` or ``.plan`` mission file, by its extension; ``ground``: the site's ground height at a local
    (x, y), for altitudes above terrain."""
    path = Path(path)
    readers = {".waypoints": read_waypoints, ".txt": read_waypoints, ".plan": read_qgc_plan}
    reader = readers.get(path.suffix.lower())
    if reader is None:
        raise InputError(path, None, "expected a .waypoints or .plan mission file")
    return reader(path, frame, ground)
