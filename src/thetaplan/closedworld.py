"""The closed world of the mission certificate: every MAVLink command, frame and parameter it models, per firmware,
with the firmware source each rule follows (docs/model.md, "The closed world"). Everything else is refused as not
certifiable (:class:`~thetaplan.errors.NotCertifiable`, exit 3), naming the item, what it asks for, why and what to
do instead: the certificate never vouches for what it did not look at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from thetaplan.errors import NotCertifiable

# MAV_FRAME
FRAME_GLOBAL, FRAME_MISSION, FRAME_RELATIVE, FRAME_TERRAIN = 0, 2, 3, 10
FRAME_GLOBAL_INT, FRAME_RELATIVE_INT, FRAME_TERRAIN_INT = 5, 6, 11
FRAME_NAMES = {0: "GLOBAL", 2: "MISSION", 3: "GLOBAL_RELATIVE_ALT", 5: "GLOBAL_INT", 6: "GLOBAL_RELATIVE_ALT_INT",
               10: "GLOBAL_TERRAIN_ALT", 11: "GLOBAL_TERRAIN_ALT_INT"}
ABSOLUTE_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})  # metres above mean sea level
RELATIVE_FRAMES = frozenset({FRAME_RELATIVE, FRAME_RELATIVE_INT})  # metres above home
TERRAIN_FRAMES = frozenset({FRAME_TERRAIN, FRAME_TERRAIN_INT})  # metres above the terrain
KNOWN_FRAMES = frozenset(FRAME_NAMES)

Rule = Callable[[float], "str | None"]  # a parameter's value (NaN: "unchanged") → why it is refused, None if modelled


def ignored(value: float) -> str | None:
    """A parameter the firmware does not read for this command on a multicopter (or reads for heading only)."""
    return None


def zero(value: float) -> str | None:
    return None if math.isnan(value) or value == 0 else f"{value:g} is not modelled (only 0)"


def hold_seconds(limit: float) -> Rule:
    def rule(value: float) -> str | None:
        if math.isnan(value) or 0 <= value <= limit:
            return None
        return f"hold {value:g} s is outside 0..{limit:g} s"
    return rule


def one_of(*allowed: float) -> Rule:
    def rule(value: float) -> str | None:
        return None if value in allowed else f"{value:g} is not modelled (only {', '.join(f'{a:g}' for a in allowed)})"
    return rule


def acceptance(value: float) -> str | None:
    """PX4's NAV_WAYPOINT param2: metres, 0 = NAV_ACC_RAD (bounded as a swept turn, docs/model.md)."""
    return None if math.isnan(value) or 0 <= value <= MAX_ACCEPTANCE else \
        f"acceptance radius {value:g} m is outside 0..{MAX_ACCEPTANCE:g} m"


MAX_ACCEPTANCE = 100.0  # m: PX4 NAV_ACC_RAD's own range is 0.05..200; beyond 100 m a turn is no longer a corner
UINT16_MAX = 65535.0  # ArduPilot stores a waypoint's hold in a 16-bit field of whole seconds (AP_Mission)


@dataclass(frozen=True)
class Command:
    """A command the certificate models on one firmware: the frames it is certified in and a rule per param1..4."""

    name: str
    frames: frozenset[int]
    params: tuple[Rule, Rule, Rule, Rule]
    positional: bool  # its lat/lon/alt are a position (else they are not read)


AP_POSITION_FRAMES = ABSOLUTE_FRAMES | RELATIVE_FRAMES | TERRAIN_FRAMES  # AP_Mission: all three, plain and _INT
PX4_POSITION_FRAMES = ABSOLUTE_FRAMES | RELATIVE_FRAMES  # mavlink_mission.cpp: others → UNSUPPORTED_FRAME
AP_ANY_FRAME = KNOWN_FRAMES  # AP_Mission does not read the frame of an item without a location
PX4_MISSION_FRAME = frozenset({FRAME_MISSION})  # mavlink_mission.cpp: DO_ items and RTL only in MAV_FRAME_MISSION
SPEED_RULES = (one_of(0, 1), ignored, ignored, zero)  # type airspeed/ground speed; speed (the timing model); relative 0
# ArduCopter also applies type 2 (climb) and 3 (descent) speeds (mode_auto.cpp do_change_speed; thetaplan.mission)
AP_SPEED_RULES = (one_of(0, 1, 2, 3), ignored, ignored, zero)
DELAY_RULES = (ignored, ignored, ignored, ignored)  # param1 the delay, checked by the timing model (thetaplan.mission)
_IGNORE4 = (ignored,) * 4

# Passive DO_ items (relay, servo, camera, gimbal, ROI): they do not move the vehicle.
AP_PASSIVE = {181: "DO_SET_RELAY", 182: "DO_REPEAT_RELAY", 183: "DO_SET_SERVO", 184: "DO_REPEAT_SERVO",
              200: "DO_CONTROL_VIDEO", 201: "DO_SET_ROI", 202: "DO_DIGICAM_CONFIGURE", 203: "DO_DIGICAM_CONTROL",
              205: "DO_MOUNT_CONTROL", 206: "DO_SET_CAM_TRIGG_DIST", 214: "DO_SET_CAM_TRIGG_INTERVAL",
              1000: "DO_GIMBAL_MANAGER_PITCHYAW", 2000: "IMAGE_START_CAPTURE", 2001: "IMAGE_STOP_CAPTURE",
              2003: "VIDEO_START_CAPTURE", 2004: "VIDEO_STOP_CAPTURE"}
PX4_PASSIVE = {c: n for c, n in AP_PASSIVE.items() if c in {200, 203, 205, 206, 214, 1000, 2000, 2001, 2003, 2004}}

ARDUPILOT_COMMANDS = {
    16: Command("NAV_WAYPOINT", AP_POSITION_FRAMES, (hold_seconds(UINT16_MAX), ignored, ignored, ignored), True),
    20: Command("NAV_RETURN_TO_LAUNCH", AP_ANY_FRAME, _IGNORE4, False),
    21: Command("NAV_LAND", AP_POSITION_FRAMES | {FRAME_MISSION}, (ignored, zero, ignored, ignored), True),
    22: Command("NAV_TAKEOFF", AP_POSITION_FRAMES, _IGNORE4, True),
    93: Command("NAV_DELAY", AP_ANY_FRAME, DELAY_RULES, False),
    178: Command("DO_CHANGE_SPEED", AP_ANY_FRAME, AP_SPEED_RULES, False),
    **{c: Command(n, AP_ANY_FRAME, _IGNORE4, False) for c, n in AP_PASSIVE.items()},
}
PX4_COMMANDS = {
    16: Command("NAV_WAYPOINT", PX4_POSITION_FRAMES, (hold_seconds(math.inf), acceptance, ignored, ignored), True),
    20: Command("NAV_RETURN_TO_LAUNCH", PX4_MISSION_FRAME, _IGNORE4, False),
    21: Command("NAV_LAND", PX4_POSITION_FRAMES, (ignored, zero, ignored, ignored), True),
    22: Command("NAV_TAKEOFF", PX4_POSITION_FRAMES, _IGNORE4, True),
    93: Command("NAV_DELAY", PX4_MISSION_FRAME, DELAY_RULES, False),
    178: Command("DO_CHANGE_SPEED", PX4_MISSION_FRAME, SPEED_RULES, False),
    **{c: Command(n, PX4_MISSION_FRAME, _IGNORE4, False) for c, n in PX4_PASSIVE.items()},
}
COMMANDS = {"ardupilot": ARDUPILOT_COMMANDS, "px4": PX4_COMMANDS}
SOURCES = {"ardupilot": "ArduPilot AP_Mission.cpp (mavlink_int_to_mission_cmd) and ArduCopter mode_auto.cpp",
           "px4": "PX4 mavlink_mission.cpp (parse_mavlink_mission_item) and navigator/mission_block.cpp"}
NAMES = {**{c: cmd.name for c, cmd in ARDUPILOT_COMMANDS.items()}, 17: "NAV_LOITER_UNLIM", 18: "NAV_LOITER_TURNS",
         19: "NAV_LOITER_TIME", 31: "NAV_LOITER_TO_ALT", 82: "NAV_SPLINE_WAYPOINT", 92: "NAV_GUIDED_ENABLE",
         93: "NAV_DELAY", 112: "CONDITION_DELAY", 114: "CONDITION_DISTANCE", 115: "CONDITION_YAW",
         177: "DO_JUMP", 179: "DO_SET_HOME", 189: "DO_LAND_START"}


def command_name(command: int) -> str:
    return f"command {command}" + (f" ({NAMES[command]})" if command in NAMES else "")


def frame_name(frame: int) -> str:
    return f"frame {frame}" + (f" ({FRAME_NAMES[frame]})" if frame in FRAME_NAMES else "")


def check_item(command: int, frame: int | None, params: tuple[float, float, float, float], firmware: str,
               where: str) -> Command:
    """The model of one item on ``firmware``, or :class:`NotCertifiable` naming what is outside the closed world;
    ``frame`` None: an item thetaplan wrote itself (its frame follows --alt-frame)."""
    table = COMMANDS[firmware]
    model = table.get(command)
    if model is None:
        raise NotCertifiable(None, where, f"{command_name(command)} is not certifiable on {firmware}: the certificate "
                             "does not model what it makes the vehicle do (it models NAV_TAKEOFF, NAV_WAYPOINT, "
                             "NAV_DELAY, NAV_LAND, NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED and passive DO_ items: "
                             "docs/model.md); "
                             "replace it by NAV_WAYPOINTs")
    if frame is not None and frame not in model.frames:
        allowed = ", ".join(str(f) for f in sorted(model.frames))
        raise NotCertifiable(None, where, f"{model.name} in {frame_name(frame)} is not certifiable on {firmware} "
                             f"({SOURCES[firmware]} takes it in frames {allowed} only); write it in one of those")
    for n, (rule, value) in enumerate(zip(model.params, params), start=1):
        why = rule(value)
        if why is not None:
            raise NotCertifiable(None, where, f"{model.name} param{n}: {why}: not certifiable on {firmware}; "
                                 "change the parameter to a modelled value")
    return model
