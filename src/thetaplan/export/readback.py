"""Missions read back from ``.waypoints`` and ``.plan`` files, ground-station edits included, as the mission model's
items (``thetaplan validate SCENARIO --mission FILE...``; docs/export.md, "Checking a mission again").

Parsed strictly (exit 2, one line naming the file, the line or key and the problem): ``.waypoints`` as
QGroundControl reads them (the header, exactly 12 TAB-separated fields, plain ASCII decimal numbers, integers where
MAVLink has integers, indices in order, home in the absolute frame); ``.plan`` files as QGroundControl JSON
(SimpleItems with integer ``command`` and ``frame``, 7 params, ``null`` only for QGC's NaN). No NaN or infinity is
accepted anywhere. What is well formed but outside the certificate's closed world (a survey, autocontinue 0, rally
points, a home off the ground, an unknown firmware) is refused as not certifiable (exit 3,
:class:`~thetaplan.errors.NotCertifiable`); commands, frames and parameters are checked per firmware when flown
(:mod:`thetaplan.closedworld`). Home is where the vehicle arms, on the site's ground (docs/model.md, item 1): a file's
home must lie there, and relative altitudes are taken from it. Altitudes become local z by their MAV_FRAME: absolute
(AMSL) minus the origin's altitude, relative plus home's z, above terrain plus the site's ground there.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from thetaplan.closedworld import ABSOLUTE_FRAMES, FRAME_MISSION, RELATIVE_FRAMES, TERRAIN_FRAMES
from thetaplan.errors import InputError, NotCertifiable
from thetaplan.mission import CMD_NAV_TAKEOFF, FIRMWARES, Ground, Item
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.readers import parse_json, read_text

HEADER = "QGC WPL 110"
FIELDS = 12
NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")  # ASCII only: no "٣", no "nan"
INTEGER = re.compile(r"[+-]?[0-9]+")
INTEGER_FIELDS = {0: "index", 1: "current", 2: "frame", 3: "command", 11: "autocontinue"}
AUTOPILOTS = {fw.autopilot: fw.name for fw in FIRMWARES.values()}
MAV_AUTOPILOT_GENERIC = 0  # a .plan for no firmware in particular: --firmware (default ardupilot) decides
MAX_FRAME = 21  # MAV_FRAME_LOCAL_FLU, the last of common.xml's frames
HOME_TOLERANCE = 0.1  # m: a file's home this close to the ground at its position is taken as on it


@dataclass(frozen=True)
class MissionFile:
    """A mission read back: ``home`` (on the ground) and the items in local metres, the firmware it names."""

    name: str
    home: np.ndarray
    items: list[Item]
    firmware: str | None


@dataclass(frozen=True)
class _Raw:
    """One item as written: its place in the file, MAV_FRAME, MAV_CMD, param1..7 (NaN: null), autocontinue."""

    seq: int
    where: str
    frame: int
    command: int
    params: tuple[float, ...]
    autocontinue: bool


def _home(frame: LocalFrame, ground: Ground, path: Path, where: str, lat: float, lon: float, alt: float) -> np.ndarray:
    """Home in local metres: the file's position, on the ground there — refused if the file puts it elsewhere."""
    if not (-90 <= lat <= 90 and -180 <= lon <= 180) or (lat == 0 and lon == 0):
        raise InputError(path, where, f"home ({lat}, {lon}, {alt}) is not a position")
    x, y, _ = frame.to_local(np.array([lat, lon, 0.0]))
    g = float(ground(np.array([x, y])))
    off = alt - frame.origin.alt - g
    if abs(off) > HOME_TOLERANCE:
        raise NotCertifiable(path, where, f"home altitude {alt:g} m AMSL is {off:+.2f} m off the ground there "
                             f"({g + frame.origin.alt:.2f} m AMSL): the autopilot sets home where it arms, on the "
                             "ground, and flies relative altitudes from there; not certifiable: set the home altitude "
                             "to the ground's (or arm where the file's home is)")
    return np.array([x, y, g])


def _position(raw: _Raw, frame: LocalFrame, ground: Ground, home: np.ndarray, path: Path
              ) -> tuple[float, float, float] | None:
    """An item's position in local metres; None for an item without one (frame MISSION, lat/lon 0 or null)."""
    lat, lon, alt = raw.params[4:]
    if raw.command == CMD_NAV_TAKEOFF and ((lat == 0 and lon == 0) or math.isnan(lat) or math.isnan(lon)):
        lat, lon, _ = frame.to_geodetic(home)  # Mission Planner writes a take-off's lat/lon as 0: at home
    if raw.frame == FRAME_MISSION or (lat == 0 and lon == 0) or math.isnan(lat) or math.isnan(lon):
        return None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180) or math.isnan(alt) or abs(alt) >= 1e5:
        raise InputError(path, raw.where, f"position ({lat}, {lon}, {alt}) is not a latitude, longitude and altitude")
    x, y, _ = frame.to_local(np.array([lat, lon, 0.0]))
    if raw.frame in ABSOLUTE_FRAMES:
        z = alt - frame.origin.alt
    elif raw.frame in RELATIVE_FRAMES:
        z = float(home[2]) + alt
    elif raw.frame in TERRAIN_FRAMES:
        z = alt + float(ground(np.array([x, y])))
    else:
        return None  # a frame the closed world refuses when the item is flown (its fields are not a position)
    return float(x), float(y), float(z)


def _items(raws: list[_Raw], frame: LocalFrame, ground: Ground, home: np.ndarray, path: Path) -> list[Item]:
    items = []
    for raw in raws:
        if not raw.autocontinue:
            raise NotCertifiable(path, raw.where, "autocontinue 0: the vehicle would stop here and wait, the rest is "
                                 "not flown; not certifiable: set autocontinue 1")
        items.append(Item(raw.command, raw.params[:4], _position(raw, frame, ground, home, path), raw.seq, raw.frame,
                          raw.frame in TERRAIN_FRAMES))
    return items


def _waypoint_rows(text: str, path: Path) -> list[tuple[str, list[float]]]:
    """The lines of a ``QGC WPL 110`` file as (where, 12 values), checked field by field."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        raise InputError(path, "line 1", f"expected the header {HEADER!r}")
    rows = [(n, line) for n, line in enumerate(lines[1:], start=2) if line.strip()]
    if len(rows) < 2:
        raise InputError(path, None, "holds no mission items (a home line and at least one item are needed)")
    out = []
    for index, (n, line) in enumerate(rows):
        where = f"line {n}"
        fields = line.rstrip("\r\n").split("\t")
        if len(fields) != FIELDS:
            hint = " (separated by spaces, not TABs?)" if len(fields) == 1 and len(line.split()) == FIELDS else ""
            raise InputError(path, where, f"has {len(fields)} TAB-separated fields, QGroundControl needs exactly "
                             f"{FIELDS}{hint}")
        values = [_field(f, i, path, where) for i, f in enumerate(fields)]
        if values[0] != index:
            raise InputError(path, where, f"index {fields[0]} out of order (expected {index})")
        if values[1] not in (0, 1) or values[11] not in (0, 1):
            raise InputError(path, where, "current and autocontinue must be 0 or 1")
        out.append((where, values))
    return out


def _field(text: str, i: int, path: Path, where: str) -> float:
    name = INTEGER_FIELDS.get(i, f"param{i - 3}")
    pattern = INTEGER if i in INTEGER_FIELDS else NUMBER
    if not pattern.fullmatch(text.strip()):
        kind = "an integer" if i in INTEGER_FIELDS else "a decimal number"
        raise InputError(path, where, f"{name} must be {kind} in ASCII digits (got {text.strip()[:20]!r})")
    value = float(text)
    if not math.isfinite(value):
        raise InputError(path, where, f"{name} {text.strip()[:20]} is not a finite number")
    return value


def read_waypoints(path: Path, frame: LocalFrame, ground: Ground) -> MissionFile:
    """A ``QGC WPL 110`` file: line 0 is home (absolute frame), the rest the items."""
    rows = _waypoint_rows(read_text(path), path)
    (home_where, home_row), rest = rows[0], rows[1:]
    if home_row[2] not in ABSOLUTE_FRAMES:
        raise InputError(path, f"{home_where} (home)", f"home must be in frame 0 (MAV_FRAME_GLOBAL, metres above sea "
                         f"level), not frame {home_row[2]:g}")
    home = _home(frame, ground, path, f"{home_where} (home)", *home_row[8:11])
    for where, v in rest:
        _check_codes(int(v[3]), int(v[2]), path, where)
    raws = [_Raw(int(v[0]), f"{where} (item {int(v[0])})", int(v[2]), int(v[3]), tuple(v[4:11]), v[11] == 1)
            for where, v in rest]
    return MissionFile(path.stem, home, _items(raws, frame, ground, home, path), None)


def _check_codes(command: int, mav_frame: int, path: Path, where: str) -> None:
    """MAV_CMD is a uint16 and MAV_FRAME one of 0..21 (common.xml); which of them are modelled is the closed world's."""
    if not 0 <= command <= 65535:
        raise InputError(path, where, f"command {command} is not a MAV_CMD (0..65535)")
    if not 0 <= mav_frame <= MAX_FRAME:
        raise InputError(path, where, f"frame {mav_frame} is not a MAV_FRAME (0..{MAX_FRAME})")


def _number(value, path: Path, where: str, nullable: bool = True) -> float:
    if value is None and nullable:
        return math.nan  # QGC writes NaN ("unchanged") as null
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(path, where, f"expected a number (got {value!r:.40})")
    if not math.isfinite(value):
        raise InputError(path, where, f"{value!r} is not a finite number")
    return float(value)


def _integer(value, path: Path, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(path, where, f"expected an integer (got {value!r:.40})")
    return value


def _list(value, path: Path, where: str, what: str) -> list:
    if not isinstance(value, list):
        raise InputError(path, where, f"expected a list of {what} (got {type(value).__name__})")
    return value


def _plan_item(entry, seq: int, path: Path) -> _Raw:
    where = f"mission.items[{seq - 1}]"
    if not isinstance(entry, dict):
        raise InputError(path, where, "expected an item object")
    if entry.get("type") != "SimpleItem":
        raise NotCertifiable(path, where, f"a {str(entry.get('type'))[:20]} (survey, pattern) is not certifiable: only "
                             "SimpleItems are modelled; convert it to waypoints in QGroundControl")
    params = _list(entry.get("params"), path, f"{where}.params", "7 numbers")
    if len(params) != 7:
        raise InputError(path, f"{where}.params", f"expected 7 params (got {len(params)})")
    p = tuple(_number(v, path, f"{where}.params[{i}]") for i, v in enumerate(params))
    command, mav_frame = (_integer(entry.get(k), path, f"{where}.{k}") for k in ("command", "frame"))
    _check_codes(command, mav_frame, path, where)
    if not isinstance(entry.get("autoContinue"), bool):
        raise InputError(path, f"{where}.autoContinue", "expected true or false")
    return _Raw(seq, f"{where} (item {seq})", mav_frame, command, p, entry["autoContinue"])


def _firmware(mission: dict, path: Path) -> str | None:
    if "firmwareType" not in mission:
        return None
    value = _integer(mission["firmwareType"], path, "mission.firmwareType")
    if value != MAV_AUTOPILOT_GENERIC and value not in AUTOPILOTS:
        raise NotCertifiable(path, "mission.firmwareType", f"MAV_AUTOPILOT {value} is neither ArduPilot (3) nor PX4 "
                             "(12): not certifiable, the model knows only those two; set firmwareType or --firmware")
    return AUTOPILOTS.get(value)


def _check_fence_and_rally(doc: dict, path: Path) -> None:
    """The geofence (not used by the certificate: it can only stop a vehicle) must be well formed; rally points
    change where RTL goes (ArduPilot), which the model does not follow."""
    fence = doc.get("geoFence", {})
    if not isinstance(fence, dict):
        raise InputError(path, "geoFence", "expected an object")
    for key, inner in (("circles", "circle"), ("polygons", "polygon")):
        for i, entry in enumerate(_list(fence.get(key, []), path, f"geoFence.{key}", f"{key[:-1]} objects")):
            if not isinstance(entry, dict) or inner not in entry or not isinstance(entry.get("inclusion"), bool):
                raise InputError(path, f"geoFence.{key}[{i}]", f"expected {{{inner!r}: ..., 'inclusion': true/false}}")
    rally = doc.get("rallyPoints", {})
    points = _list(rally.get("points", []), path, "rallyPoints.points", "points") if isinstance(rally, dict) else None
    if points is None:
        raise InputError(path, "rallyPoints", "expected an object")
    if points:
        raise NotCertifiable(path, "rallyPoints.points", "rally points change where RTL flies (ArduPilot's nearest "
                             "rally point): not certifiable, the model returns home; remove them")


def read_qgc_plan(path: Path, frame: LocalFrame, ground: Ground) -> MissionFile:
    """A QGroundControl ``.plan``: ``mission.plannedHomePosition`` and ``mission.items`` (SimpleItems)."""
    doc = parse_json(read_text(path), path)  # duplicate keys refused, as in scenario files
    mission = doc.get("mission") if isinstance(doc, dict) else None
    if not isinstance(mission, dict) or doc.get("fileType") != "Plan":
        raise InputError(path, "fileType", "not a QGroundControl plan (fileType 'Plan' with a mission)")
    home_pos = mission.get("plannedHomePosition")
    if not isinstance(home_pos, list) or len(home_pos) != 3:
        raise InputError(path, "mission.plannedHomePosition", "expected [lat, lon, alt]")
    where = "mission.plannedHomePosition"
    home = _home(frame, ground, path, where, *(_number(v, path, where, nullable=False) for v in home_pos))
    raw = _list(mission.get("items"), path, "mission.items", "items")
    if not raw:
        raise InputError(path, "mission.items", "is empty: there is no mission to certify")
    firmware = _firmware(mission, path)
    _check_fence_and_rally(doc, path)
    raws = [_plan_item(entry, seq, path) for seq, entry in enumerate(raw, start=1)]
    return MissionFile(path.stem, home, _items(raws, frame, ground, home, path), firmware)


def read_mission(path: str | Path, frame: LocalFrame, ground: Ground = lambda xy: 0.0) -> MissionFile:
    """A ``.waypoints`` or ``.plan`` mission file, by its extension; ``ground``: the site's ground height at a local
    (x, y), for home and altitudes above terrain."""
    path = Path(path)
    readers = {".waypoints": read_waypoints, ".txt": read_waypoints, ".plan": read_qgc_plan}
    reader = readers.get(path.suffix.lower())
    if reader is None:
        raise InputError(path, None, "expected a .waypoints or .plan mission file")
    return reader(path, frame, ground)
