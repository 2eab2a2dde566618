"""The mission each UAV flies, modelled as its autopilot flies it, and its certificate (docs/model.md, "Missions").

A mission is a list of MAVLink items (:class:`Item`, in local metres). :func:`fly` turns it into the straight legs
the vehicle flies, timed as ArduPilot Copter or PX4 fly them (:class:`Firmware`, :mod:`thetaplan.firmware`): the take-off
climb at home, the transit to the first waypoint, the waypoints at the DO_CHANGE_SPEED speed, and the end — NAV_LAND
(fly there, descend) or NAV_RETURN_TO_LAUNCH (each firmware's RTL). :func:`uav_missions` writes thetaplan's
missions for a plan with the end the user chose (:data:`ENDS`); :func:`certify_missions` checks every leg of every
UAV against the site and every pair of UAVs over time. Export, ``validate --mission`` and the simulation use the same
legs, so what is certified is what is written and flown.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Literal, get_args

import numpy as np

from thetaplan.certificate import near_terrain
from thetaplan.closedworld import UINT16_MAX, check_item
from thetaplan.errors import InputError, NotCertifiable
from thetaplan.firmware.params import ArduCopterParams, PX4Params
from thetaplan.firmware.timing import Motion, Timeline, time_legs
from thetaplan.formation import CRUISE_SPEED
from thetaplan.separation import Approach, min_separation
from thetaplan.site.schema import Scenario
from thetaplan.site.validity import outside_site, segment_clearances
from thetaplan.sweep import sweep_clearances, sweep_heights, sweeps_outside, terrain_sweeps, turn_sweeps

# MAV_CMD
CMD_NAV_WAYPOINT = 16
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_NAV_DELAY = 93
CMD_DO_CHANGE_SPEED = 178
COMMAND_NAMES = {CMD_NAV_WAYPOINT: "NAV_WAYPOINT", CMD_NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH",
                 CMD_NAV_LAND: "NAV_LAND", CMD_NAV_TAKEOFF: "NAV_TAKEOFF", CMD_NAV_DELAY: "NAV_DELAY",
                 CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED"}
NAV_COMMANDS = frozenset({CMD_NAV_WAYPOINT, CMD_NAV_RETURN_TO_LAUNCH, CMD_NAV_LAND, CMD_NAV_TAKEOFF, CMD_NAV_DELAY})
GATHER_SETTLE = 1.0  # s every UAV waits at its first waypoint at least, so that all start the path at rest

End = Literal["reverse", "land", "rtl"]
ENDS: tuple[End, ...] = get_args(End)  # in the order of preference of the default end
FirmwareName = Literal["ardupilot", "px4"]
AltitudeFrame = Literal["relative", "terrain", "amsl"]
SEPARATION_MARGIN = 1.0  # m beyond 2·uav_radius between UAVs (docs/model.md: what the timing model leaves out)


@dataclass(frozen=True)
class Firmware:
    """The autopilot behaviour the model assumes: parameter defaults of ArduPilot Copter 4.x or PX4 (docs/model.md)."""

    name: str
    autopilot: int  # MAV_AUTOPILOT of a .plan file
    cruise_speed: float  # m/s horizontally before any DO_CHANGE_SPEED (WPNAV_SPEED; MPC_XY_CRUISE)
    climb_speed: float  # m/s up (WPNAV_SPEED_UP; MPC_Z_V_AUTO_UP)
    takeoff_speed: float  # m/s up during NAV_TAKEOFF (WPNAV_SPEED_UP; MPC_TKO_SPEED)
    descent_speed: float  # m/s down (WPNAV_SPEED_DN = LAND_SPEED_HIGH 0; MPC_Z_V_AUTO_DN)
    land_speed: float  # m/s for the last metres of a landing (LAND_SPEED; MPC_LAND_SPEED)
    land_slow_alt: float  # m: below this a landing descends at land_speed (LAND_ALT_LOW; MPC_LAND_ALT2)
    rtl_alt: float  # m above home, the return altitude (RTL_ALT; RTL_RETURN_ALT)
    rtl_climb_min: float  # m climbed at least before returning (RTL_CLIMB_MIN; none)
    rtl_cone_slope: float  # climb limit near home, m per m (RTL_CONE_SLOPE; 0: not modelled, see docs)
    rtl_speed: float  # m/s of the return leg (RTL_SPEED 0 = WPNAV_SPEED; MPC_XY_CRUISE)
    rtl_loiter_s: float  # s hovering above home before landing (RTL_LOIT_TIME; RTL_LAND_DELAY)
    rtl_descend_alt: float  # m: a fast descent above home stops here before the landing (none: 0; RTL_DESCEND_ALT)
    rtl_min_dist: float  # m: closer than this to home the vehicle lands where it is (none: 0; RTL_MIN_DIST)
    takeoff_to_position: bool  # does NAV_TAKEOFF fly to its lat/lon after the climb (ArduPilot Copter ignores them)
    params: ArduCopterParams | PX4Params  # the vehicle parameters these values come from (thetaplan.firmware)


def _ardupilot(p: ArduCopterParams) -> Firmware:
    return Firmware("ardupilot", 3, cruise_speed=p.wpnav_speed, climb_speed=p.wpnav_speed_up,
                    takeoff_speed=p.wpnav_speed_up, descent_speed=p.land_fast, land_speed=p.land_speed,
                    land_slow_alt=p.land_alt_low, rtl_alt=p.rtl_alt, rtl_climb_min=p.rtl_climb_min,
                    rtl_cone_slope=p.rtl_cone_slope, rtl_speed=p.rtl_speed or p.wpnav_speed,
                    rtl_loiter_s=p.rtl_loit_time, rtl_descend_alt=0.0, rtl_min_dist=0.0, takeoff_to_position=False,
                    params=p)


def _px4(p: PX4Params) -> Firmware:
    return Firmware("px4", 12, cruise_speed=p.mpc_xy_cruise, climb_speed=p.mpc_z_v_auto_up,
                    takeoff_speed=p.mpc_tko_speed, descent_speed=p.mpc_z_v_auto_dn, land_speed=p.mpc_land_speed,
                    land_slow_alt=p.mpc_land_alt2, rtl_alt=p.rtl_return_alt, rtl_climb_min=0.0, rtl_cone_slope=0.0,
                    rtl_speed=p.mpc_xy_cruise, rtl_loiter_s=p.rtl_land_delay, rtl_descend_alt=p.rtl_descend_alt,
                    rtl_min_dist=p.rtl_min_dist, takeoff_to_position=True, params=p)


ARDUPILOT = _ardupilot(ArduCopterParams())
PX4 = _px4(PX4Params())
FIRMWARES = {f.name: f for f in (ARDUPILOT, PX4)}
ARDUPILOT_CONE_MIN_SLOPE = 0.5  # RTL_MIN_CONE_SLOPE: shallower cones are ignored (ArduCopter mode_rtl.cpp)
ARDUPILOT_CONE_MIN_CLIMB = 2.5  # m, RTL_ABS_MIN_CLIMB: the cone never limits the climb below this


@dataclass(frozen=True)
class MissionSpec:
    """How the missions are written and flown: the end, the firmware, speeds and the margins certified."""

    end: End = "reverse"
    firmware: FirmwareName = "ardupilot"
    rtl_alt: float | None = None  # m above home for --end rtl; None: the firmware's default
    speed: float = CRUISE_SPEED  # m/s, cruise speed on the longest UAV path
    margin: float = 0.0  # m beyond uav_radius to every obstacle, on every leg
    separation_margin: float = SEPARATION_MARGIN  # m beyond 2·uav_radius between UAVs
    alt_frame: AltitudeFrame = "relative"  # mission altitudes above home, above the terrain, or above sea level

    @property
    def autopilot(self) -> Firmware:
        return FIRMWARES[self.firmware]

    @property
    def return_alt(self) -> float:
        return self.autopilot.rtl_alt if self.rtl_alt is None else self.rtl_alt

    def to_dict(self) -> dict:
        return {"end": self.end, "firmware": self.firmware, "rtl_alt": self.return_alt, "speed": self.speed,
                "margin": self.margin, "separation_margin": self.separation_margin}


@dataclass(frozen=True)
class Item:
    """One mission item in local metres: ``position`` None for items without one (DO_ items, RTL, LAND "here")."""

    command: int
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # param1..param4
    position: tuple[float, float, float] | None = None
    seq: int = 0  # the item's number in the mission file (home is 0)
    frame: int | None = None  # MAV_FRAME as read back from a file; None: written by thetaplan (--alt-frame)
    terrain: bool = False  # the altitude is above the terrain: the leg to it follows the ground (ArduPilot)


@dataclass(frozen=True, eq=False)
class Leg:
    """A straight piece of flight at constant velocity, from ``start`` to ``end`` (local metres) in ``duration`` s."""

    label: str  # what flies it, e.g. "take-off (item 1)", "item 3->4", "RTL return"
    kind: Literal["climb", "transit", "path", "hold", "end"]  # "path": between two waypoints (the band applies)
    start: np.ndarray
    end: np.ndarray
    duration: float
    turn: float = 0.0  # m: at its end the firmware may turn into the next leg this far from the corner (0: it stops)
    overshoot: float = 0.0  # m: and swing this far outside the two legs while it turns
    grounded: bool = False  # a take-off or landing leg, which touches the ground by design
    terrain: bool = False  # a piece of a terrain-following leg: z is the ground plus a linearly varying height
    motion: Motion = Motion()  # how the firmware flies it (the timing model's input)
    item: int = 0  # the mission item (its seq) this leg flies: the mission moves past that item at the leg's end


@dataclass(frozen=True, eq=False)
class UavMission:
    """What one UAV flies: its ``home`` on the ground and its legs, back to back from time 0."""

    name: str
    home: np.ndarray  # (3,)
    legs: list[Leg]
    items: list[Item] = field(default_factory=list)
    timeline: Timeline | None = None  # the firmware's motion, when it has a timing model (ArduCopter)

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Breakpoint times ``(K,)`` and positions ``(K, 3)``: position is linear in time between them (the
        firmware timing model's samples, or the legs' ends at constant velocity)."""
        if self.timeline is not None:
            return self.timeline.times, self.timeline.points
        times = np.concatenate([[0.0], np.cumsum([leg.duration for leg in self.legs])])
        points = np.array([self.home] + [leg.end for leg in self.legs], dtype=float)
        return times, points

    @property
    def duration(self) -> float:
        return float(sum(leg.duration for leg in self.legs))

    def item_times(self) -> dict[int, float]:
        """When the mission moves past each item that flies a leg, ``{seq: s from t = 0}``: the end of its last leg
        (the timing model's "reached", which ArduCopter reports as MISSION_ITEM_REACHED; for a waypoint flown
        through, the middle of the blend)."""
        ends = np.cumsum([leg.duration for leg in self.legs])
        return {leg.item: float(t) for leg, t in zip(self.legs, ends)}


def leg_duration(start: np.ndarray, end: np.ndarray, speeds: tuple[float, float, float]) -> float:
    """Time of a straight leg at constant speed: the horizontal part at ``speeds[0]``, climbs at ``speeds[1]`` and
    descents at ``speeds[2]`` at most (ArduPilot and PX4 scale the track speed so that neither limit is exceeded).
    The constant-speed model of PX4's legs; ArduPilot's are retimed by :mod:`thetaplan.firmware.timing`."""
    horizontal = float(np.hypot(*(end[:2] - start[:2])))
    dz = float(end[2] - start[2])
    return max(horizontal / speeds[0], max(dz, 0.0) / speeds[1], max(-dz, 0.0) / speeds[2])


Ground = Callable[[np.ndarray], "np.ndarray | float"]  # local (x, y) → the ground's height there, m
TERRAIN_STEP = 2.0  # m: a terrain-following leg is flown as pieces this long at most (docs/model.md, item 4)
# The turn at a waypoint (docs/model.md, "The turn at a waypoint"): how far from the corner the firmware may start
# turning into the next leg, as a swept envelope. ArduPilot's S-curve corner, measured in ArduCopter SITL on 60°-150°
# corners: the inside blend within 4.5 m of the corner on either leg at 5 and 10 m/s (cut 0.9-1.7 m), and an
# overshoot outside the legs of 0.43 m at 5 m/s and 0.89 m at 10 m/s (0.09 s · v).
ARDUPILOT_TURN = 4.5  # m, the blend length d, measured up to ARDUPILOT_TURN_SPEED
ARDUPILOT_TURN_SPEED = 10.0  # m/s: above it d grows with v² (not measured: a turn at constant lateral acceleration)
ARDUPILOT_OVERSHOOT = 0.15  # s: the envelope grows by this × v (measured 0.09 s × v, outside the corner)
PX4_ACCEPTANCE = 10.0  # m, NAV_ACC_RAD: PX4's acceptance radius when NAV_WAYPOINT param2 is 0


def turn_distance(firmware: Firmware, speed: float, acceptance: float) -> float:
    """How far before a waypoint (and after it, for ArduPilot) the vehicle may leave the straight legs, m."""
    if firmware.name == "px4":
        return acceptance if acceptance > 0 else PX4_ACCEPTANCE
    return ARDUPILOT_TURN * max(1.0, (speed / ARDUPILOT_TURN_SPEED) ** 2)


def turn_overshoot(firmware: Firmware, speed: float) -> float:
    """How far outside the legs the turn may swing, m (PX4: not measured, 0)."""
    return ARDUPILOT_OVERSHOOT * speed if firmware.name == "ardupilot" else 0.0


def _number(value: float, where: str, what: str) -> float:
    if not np.isfinite(value):
        raise InputError(None, where, f"{what} is {value!r}: it must be a finite number")
    return float(value)


class _Flyer:
    """The state of a vehicle while :func:`fly` steps through its items: where it is and the speed limits in force
    (horizontal, up, down, m/s)."""

    def __init__(self, home: np.ndarray, firmware: Firmware, ground: Ground):
        self.fw = firmware
        self.ground = ground
        self.home = home
        self.pos = home.copy()
        self.speeds = (firmware.cruise_speed, firmware.climb_speed, firmware.descent_speed)
        self.legs: list[Leg] = []
        self.item = 0  # the seq of the item being flown (Leg.item)

    def go(self, to, label: str, kind: str, speeds: tuple[float, float, float] | None = None, mode: str = "wpnav",
           through: bool = False, grounded: bool = False) -> None:
        to = np.asarray(to, dtype=float)
        speeds = speeds or self.speeds
        self.legs.append(Leg(label, kind, self.pos.copy(), to, leg_duration(self.pos, to, speeds), grounded=grounded,
                             motion=Motion(mode, speeds, through), item=self.item))
        self.pos = to

    def follow_terrain(self, to, label: str, kind: str, through: bool = False) -> None:
        """A leg to a waypoint above the terrain as ArduPilot flies it: the height above the ground varies linearly
        along the leg (AC_WPNav with terrain altitudes), z follows the ground; pieces of at most TERRAIN_STEP, flown
        through one into the next (one S-curve on the vehicle)."""
        to = np.asarray(to, dtype=float)
        h0, h1 = (float(p[2] - self.ground(p[:2])) for p in (self.pos, to))
        pieces = max(1, int(np.ceil(np.hypot(*(to[:2] - self.pos[:2])) / TERRAIN_STEP)))
        start = self.pos.copy()
        for t in np.arange(1, pieces + 1) / pieces:
            xy = start[:2] + t * (to[:2] - start[:2])
            z = to[2] if t == 1 else float(self.ground(xy)) + h0 + t * (h1 - h0)
            before = len(self.legs)
            self.go([*xy, z], label, kind, through=through if t == 1 else True)
            self.legs[before] = replace(self.legs[before], terrain=True)

    def hold(self, seconds: float, label: str) -> None:
        if seconds > 0:
            self.legs.append(Leg(label, "hold", self.pos.copy(), self.pos.copy(), float(seconds),
                                 motion=Motion("hold"), item=self.item))

    def land(self, label: str, speeds: tuple[float, float, float] | None = None) -> None:
        """Vertical descent to the ground: fast down to the slow-landing height above it, then at the landing speed
        (fast: LAND_SPEED_HIGH, or the descent limit in force; MPC_Z_V_AUTO_DN)."""
        xy, up, down = speeds or self.speeds
        p = self.fw.params
        fast = p.land_speed_high if isinstance(p, ArduCopterParams) and p.land_speed_high > 0 else down
        to_z = float(self.ground(self.pos[:2]))
        slow = min(to_z + self.fw.land_slow_alt, self.pos[2])
        self.go([*self.pos[:2], slow], f"{label}: descent", "end", (xy, up, fast), mode="land", grounded=True)
        self.go([*self.pos[:2], to_z], f"{label}: final descent", "end", (xy, up, self.fw.land_speed),
                mode="land_final", grounded=True)

    def change_speed(self, item: Item) -> bool:
        """Apply a DO_CHANGE_SPEED as the firmware does; True if a limit changed. ArduCopter (mode_auto.cpp
        do_change_speed, AC_WPNav): type 0/1 horizontal, 2 climb, 3 descent; speed ≤ 0 (−1: "no change") ignored,
        a horizontal one under WPNAV_WP_SPEED_MIN ignored. PX4: type 0/1 the cruise speed. The types themselves are
        the closed world's (:mod:`thetaplan.closedworld`); a speed above the firmware's range is refused."""
        where = f"item {item.seq}"
        _checked(item, self.fw)
        kind, speed = int(item.params[0]), float(item.params[1])
        ardupilot = isinstance(self.fw.params, ArduCopterParams)
        if speed <= 0:
            if ardupilot or speed == -1:
                return False
            raise NotCertifiable(None, where, f"DO_CHANGE_SPEED speed {speed:g} m/s: PX4's reset to the default is "
                                 "not modelled; not certifiable: use −1 for no change")
        index, top = (0, self._top_speed()) if kind in (0, 1) else (kind - 1, (10.0, 5.0)[kind - 2])
        if ardupilot and index == 0 and speed < self.fw.params.wpnav_speed_min:
            return False  # AC_WPNav::set_speed_xy ignores it: the vehicle keeps its speed
        if speed > top:
            raise NotCertifiable(None, where, f"DO_CHANGE_SPEED speed {speed:g} m/s is above the {self.fw.name} "
                                 f"limit {top:g} m/s the model certifies; not certifiable: lower it")
        speeds = list(self.speeds)
        speeds[index] = speed
        changed, self.speeds = tuple(speeds) != self.speeds, tuple(speeds)
        return changed

    def _top_speed(self) -> float:
        p = self.fw.params
        return p.wpnav_speed_max if isinstance(p, ArduCopterParams) else p.mpc_xy_vel_max


def _rtl(flyer: _Flyer, rtl_alt: float, label: str) -> None:
    """Return to launch as the firmware flies it: climb, straight line home at that altitude, loiter, land. RTL
    starts from the vehicle's default speeds (RTL_SPEED or WPNAV_SPEED; ArduCopter's wp_and_spline_init)."""
    fw, pos, home = flyer.fw, flyer.pos, flyer.home
    defaults = (fw.rtl_speed, fw.climb_speed, fw.descent_speed)
    dist = float(np.hypot(*(pos[:2] - home[:2])))
    if dist < fw.rtl_min_dist:  # PX4: close to home it lands where it is
        flyer.land(label, defaults)
        return
    z = pos[2] - home[2]
    target = max(rtl_alt, z + fw.rtl_climb_min) if rtl_alt > 0 else z
    if fw.rtl_cone_slope >= ARDUPILOT_CONE_MIN_SLOPE:
        target = max(z, min(target, max(dist * fw.rtl_cone_slope, z + ARDUPILOT_CONE_MIN_CLIMB)))
    target = home[2] + max(target, z)
    flyer.go([*pos[:2], target], f"{label}: climb", "end", defaults)
    flyer.go([*home[:2], target], f"{label}: return", "end", defaults)
    if fw.rtl_descend_alt > 0:  # a leg even when already lower (of length 0): every UAV flies as many legs
        flyer.go([*home[:2], min(target, home[2] + fw.rtl_descend_alt)], f"{label}: descent to RTL_DESCEND_ALT", "end",
                 defaults)
    flyer.hold(fw.rtl_loiter_s, f"{label}: loiter")
    flyer.land(label, defaults)


def _hold(item: Item, firmware: Firmware) -> float:
    """NAV_WAYPOINT param1 as the firmware holds it: ArduPilot keeps whole seconds (AP_Mission's 16-bit p1); NaN
    ("unchanged") is 0; infinity is bad input."""
    if np.isnan(item.params[0]):
        return 0.0
    value = _number(item.params[0], f"item {item.seq}", "NAV_WAYPOINT's hold (param1)")
    return float(np.floor(value)) if firmware.name == "ardupilot" else value


def _delay(item: Item) -> float:
    where = f"item {item.seq}"
    delay = _number(item.params[0], where, "NAV_DELAY's delay (param1)")
    if not 0 <= delay <= UINT16_MAX:
        raise NotCertifiable(None, where, f"NAV_DELAY {delay:g} s: a delay until a time of day (param1 −1) depends "
                             f"on the vehicle's clock; not certifiable: give a delay of 0..{UINT16_MAX:g} s")
    return delay


def _checked(item: Item, firmware: Firmware):
    """The closed world's model of ``item`` (:func:`thetaplan.closedworld.check_item`), after the timing numbers
    are checked to be numbers: an infinite hold or delay, a speed or speed type that is not finite, is bad input."""
    where = f"item {item.seq}"
    if item.command == CMD_DO_CHANGE_SPEED:
        _number(item.params[0], where, "DO_CHANGE_SPEED's speed type (param1)")
        _number(item.params[1], where, "DO_CHANGE_SPEED's speed (param2)")
    elif item.command in (CMD_NAV_WAYPOINT, CMD_NAV_DELAY) and np.isinf(item.params[0]):
        _number(item.params[0], where, f"{COMMAND_NAMES[item.command]}'s hold (param1)")
    return check_item(item.command, item.frame, item.params, firmware.name, where)


def _is_do(item: Item) -> bool:
    """A DO_ item (not a NAV_ one): AP_Mission runs those after the NAV item before them has started."""
    return item.command not in NAV_COMMANDS


def _next_nav(items: list[Item], i: int) -> Item | None:
    return next((it for it in items[i + 1:] if not _is_do(it)), None)


def _start_speed_changes(flyer: _Flyer, items: list[Item], i: int) -> None:
    """ArduCopter runs the DO_ items after a NAV item as soon as that item starts (AP_Mission): their speed changes
    apply to its own leg. Refused when that leg is already under way, flown into from the waypoint before without a
    stop, because ArduCopter then re-plans it in flight (SCurve::set_speed_max), which is not modelled."""
    for item in items[i + 1:]:
        if not _is_do(item):
            break
        if item.command == CMD_DO_CHANGE_SPEED and flyer.change_speed(item) and flyer.legs \
                and flyer.legs[-1].motion.through:
            raise NotCertifiable(None, f"item {item.seq}", "DO_CHANGE_SPEED runs while ArduCopter is already flying "
                                 f"into item {items[i].seq} (the waypoint before it is flown through), and its "
                                 "re-planning in flight is not modelled; not certifiable: give the waypoint before it "
                                 "a hold of 1 s")


def fly(name: str, home, items: list[Item], firmware: Firmware, rtl_alt: float | None = None,
        ground: Ground | None = None) -> UavMission:
    """The legs a vehicle armed at ``home`` flies for ``items`` (landings end on ``ground``, by default flat at
    home's height), timed as the firmware flies them (:mod:`thetaplan.firmware.timing`);
    :class:`~thetaplan.errors.NotCertifiable` (field ``item N``) for an item, frame or parameter outside the closed
    world (:mod:`thetaplan.closedworld`), so that nothing unmodelled is certified."""
    home = np.asarray(home, dtype=float)
    flyer = _Flyer(home, firmware, ground or (lambda xy: home[2]))
    rtl_alt = firmware.rtl_alt if rtl_alt is None else rtl_alt
    ardupilot = isinstance(firmware.params, ArduCopterParams)
    airborne, waypoints, last_wp = False, 0, 0
    for i, item in enumerate(items):
        c, where = item.command, f"item {item.seq}"
        model = _checked(item, firmware)
        flyer.item = item.seq
        if item.terrain and firmware.name != "ardupilot":
            raise NotCertifiable(None, where, f"an altitude above the terrain (MAV_FRAME_GLOBAL_TERRAIN_ALT) is not "
                                 f"certifiable on {firmware.name}: PX4 refuses the frame on upload "
                                 "(mavlink_mission.cpp); use altitudes relative to home (--alt-frame relative)")
        if c == CMD_DO_CHANGE_SPEED:
            if not ardupilot:  # PX4 applies it when the mission reaches it; ArduCopter as the NAV item before starts
                flyer.change_speed(item)
            continue
        if not model.positional and c not in (CMD_NAV_RETURN_TO_LAUNCH, CMD_NAV_DELAY):
            continue  # passive DO_ items
        if ardupilot:
            _start_speed_changes(flyer, items, i)
        if c == CMD_NAV_DELAY:
            flyer.hold(_delay(item), f"delay ({where})")
            continue
        if c == CMD_NAV_RETURN_TO_LAUNCH:
            _need_airborne(airborne, model.name, where)
            _rtl(flyer, rtl_alt, f"RTL ({where})")
            break
        if c == CMD_NAV_TAKEOFF:
            if item.position is None:
                raise NotCertifiable(None, where, "NAV_TAKEOFF has no altitude: not certifiable; give it one")
            xy, up, down = flyer.speeds
            flyer.go([*flyer.pos[:2], max(item.position[2], flyer.pos[2])], f"take-off ({where})", "climb",
                     (xy, up if ardupilot else firmware.takeoff_speed, down), mode="takeoff", grounded=not airborne)
            if firmware.takeoff_to_position and np.hypot(*(np.array(item.position[:2]) - flyer.pos[:2])) > 0:
                flyer.go([*item.position[:2], flyer.pos[2]], f"take-off to its position ({where})", "transit")
            airborne = True
            continue
        _need_airborne(airborne, model.name, where)
        if c == CMD_NAV_WAYPOINT:
            if item.position is None:
                raise NotCertifiable(None, where, "NAV_WAYPOINT without a position (latitude and longitude 0) flies "
                                     "to wherever the vehicle is: not certifiable; give it its position")
            hold = _hold(item, firmware)
            after = _next_nav(items, i)
            through = hold == 0 and after is not None and after.command == CMD_NAV_WAYPOINT  # a "fast" waypoint
            label = f"item {last_wp}->{item.seq}" if waypoints else f"transit to the first waypoint ({where})"
            kind = "path" if waypoints else "transit"
            if item.terrain:
                flyer.follow_terrain(item.position, label, kind, through)
            else:
                flyer.go(item.position, label, kind, through=through)
            if hold == 0:
                flyer.legs[-1] = replace(flyer.legs[-1], turn=turn_distance(firmware, flyer.speeds[0], item.params[1]),
                                         overshoot=turn_overshoot(firmware, flyer.speeds[0]))
            flyer.hold(hold, f"hold at {where}")
            waypoints, last_wp = waypoints + 1, item.seq
        else:  # NAV_LAND
            if item.position is not None:
                flyer.go([*item.position[:2], flyer.pos[2]], f"land ({where}): approach", "end")
            flyer.land(f"land ({where})")
            break
    legs, timeline = flyer.legs, None
    if ardupilot and legs:
        durations, timeline = time_legs(legs, home, firmware.params)
        legs = [replace(leg, duration=float(d)) for leg, d in zip(legs, durations)]
    return UavMission(name, flyer.home, legs, list(items), timeline)


def _need_airborne(airborne: bool, name: str, where: str) -> None:
    if not airborne:
        raise NotCertifiable(None, where, f"{name} comes before any NAV_TAKEOFF: a copter on the ground does not "
                             "start a mission without one; put a NAV_TAKEOFF first")


# --- the missions thetaplan writes for a plan ------------------------------------------------------------------------


def uav_speeds(paths: np.ndarray, speed: float) -> np.ndarray:
    """Cruise speed per UAV so that all arrive together: ``speed`` on the longest path (horizontally, as the
    autopilot's speed limit counts), the others scaled by their length ratio. Paths ``(N, L, 3)`` → ``(N,)`` m/s."""
    lengths = np.linalg.norm(np.diff(paths[..., :2], axis=1), axis=2).sum(axis=1)
    longest = lengths.max()
    return speed * lengths / longest if longest > 0 else np.full(len(paths), speed)


def gather_delays(heights: np.ndarray, firmware: Firmware) -> np.ndarray:
    """NAV_DELAY at the first waypoint per UAV, s (0.01 s steps), so that all UAVs, climbing together from the ground
    to their first waypoints ``heights`` ``(N,)`` m above it, leave it together, each after at least GATHER_SETTLE s
    at rest there: the take-off climbs timed by the firmware's model. ``(N,)``."""
    climbs = np.array([fly("", [0.0, 0.0, 0.0], [Item(CMD_NAV_TAKEOFF, position=(0.0, 0.0, float(h)), seq=1)],
                           firmware).duration for h in heights])
    return np.round(climbs.max() - climbs + GATHER_SETTLE, 2)


def gathering_item(items: list[Item]) -> int | None:
    """The seq of the gathering NAV_DELAY of a mission thetaplan wrote (:func:`mission_items`: the NAV_DELAY right
    after the first NAV_WAYPOINT, where the formation gathers), None if it has none."""
    nav = [it for it in items if it.command in NAV_COMMANDS]
    first = next((k for k, it in enumerate(nav) if it.command == CMD_NAV_WAYPOINT), None)
    if first is None or first + 1 >= len(nav) or nav[first + 1].command != CMD_NAV_DELAY:
        return None
    return nav[first + 1].seq


def mission_items(path: np.ndarray, speed: float, delay: float, end: End,
                  ground: tuple[float, float] = (0.0, 0.0), terrain: bool = False) -> list[Item]:
    """thetaplan's items for one UAV path ``(L, 3)``: take-off, speed, the path's first node and a NAV_DELAY there
    (the formation gathers), the rest of the path, the end; ``ground``: the ground's height under the start and the
    target (where LAND items are); ``terrain``: the waypoints' altitudes are written above the terrain
    (``--alt-frame terrain``), so their legs follow it."""
    nodes = [tuple(map(float, p)) for p in path]
    items = [Item(CMD_NAV_TAKEOFF, position=nodes[0]), Item(CMD_DO_CHANGE_SPEED, (1.0, float(speed), -1.0, 0.0)),
             Item(CMD_NAV_WAYPOINT, position=nodes[0]), Item(CMD_NAV_DELAY, (float(delay), 0.0, 0.0, 0.0))]
    items += [Item(CMD_NAV_WAYPOINT, position=p) for p in nodes[1:]]
    if end == "land":
        items.append(Item(CMD_NAV_LAND, position=(*nodes[-1][:2], ground[1])))
    elif end == "reverse":
        items += [Item(CMD_NAV_WAYPOINT, position=p) for p in nodes[-2::-1]]
        items.append(Item(CMD_NAV_LAND, position=(*nodes[0][:2], ground[0])))
    else:
        items.append(Item(CMD_NAV_RETURN_TO_LAUNCH))
    return [Item(it.command, it.params, it.position, seq, terrain=terrain and it.command == CMD_NAV_WAYPOINT)
            for seq, it in enumerate(items, start=1)]


def uav_missions(names: list[str], paths: np.ndarray, spec: MissionSpec, ground: Ground | None = None
                  ) -> list[UavMission]:
    """The mission of every UAV path ``(N, L, 3)``, home on the ``ground`` (default flat, z = 0) below each path's
    start."""
    fw, ground = spec.autopilot, ground or (lambda xy: 0.0)
    heights = np.array([[float(ground(p[0, :2])), float(ground(p[-1, :2]))] for p in paths])  # (N, 2)
    speeds, holds = uav_speeds(paths, spec.speed), gather_delays(paths[:, 0, 2] - heights[:, 0], fw)
    terrain = spec.alt_frame == "terrain"
    return [fly(name, [*path[0, :2], g[0]], mission_items(path, v, h, spec.end, tuple(g), terrain), fw,
                spec.return_alt, ground)
            for name, path, v, h, g in zip(names, paths, speeds, holds, heights)]


# --- the certificate of the missions ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class LegConflict:
    """A leg of UAV ``uav`` closer than uav_radius + margin to obstacle ``obstacle`` (surface clearance, m)."""

    uav: int
    label: str
    obstacle: int
    clearance: float


@dataclass(frozen=True)
class MissionCertificate:
    """Every leg of every UAV against the site, and every pair of UAVs over time (:func:`certify_missions`)."""

    spec: MissionSpec
    clearance: float  # smallest surface clearance over all legs, m
    required_clearance: float  # uav_radius + margin
    conflicts: list[LegConflict]
    out_of_bounds: list[tuple[int, str]]  # (uav, leg label)
    separation: Approach  # closest approach of two UAVs over time
    required_separation: float  # 2·uav_radius + separation margin
    band: list[tuple[int, float, float]]  # UAVs whose path legs leave the altitude band: (uav, lowest, highest) m
    durations: list[float]  # s, each UAV's mission from take-off to landing
    ground: list[tuple[int, str, float]] = field(default_factory=list)  # (uav, leg, height) too close to the terrain
    swept_clearance: float = np.inf  # smallest surface clearance of the swept envelopes (turns, terrain legs), m
    release_separation: float = np.nan  # m, closest approach in the gathering whatever its timing (a hold released
    # together: release_separation()); NaN when a mission has no gathering straight above its home

    @property
    def releasable(self) -> bool:
        """The missions stay certified when the gathering is a hold released together (all at once, once every UAV
        is at its gathering point): certified, and the gathering columns far enough apart."""
        return self.feasible and bool(self.release_separation >= self.required_separation)

    @property
    def feasible(self) -> bool:
        return (not self.conflicts and not self.out_of_bounds and not self.ground
                and self.separation.distance >= self.required_separation)

    def problems(self, names: list[str]) -> list[str]:
        """A phrase per reason the missions are unsafe, naming the UAV, the leg and the obstacle."""
        out = [f"{names[c.uav]} leg '{c.label}' {_how_close(c.clearance, self.required_clearance)} obstacles"
               f"[{c.obstacle}]" for c in self.conflicts]
        out += [f"{names[u]} leg '{label}' leaves the bounds" for u, label in self.out_of_bounds]
        out += [f"{names[u]} leg '{label}' {near_terrain(h)}" for u, label, h in self.ground]
        s = self.separation
        if s.distance < self.required_separation:
            out.append(f"{names[s.pair[0]]} and {names[s.pair[1]]} come {s.distance:.2f} m apart at t = {s.time:.1f} s "
                       f"(need ≥ {self.required_separation:g} m)")
        return out

    def describe(self, names: list[str]) -> str:
        parts = self.problems(names)
        return "; ".join(parts[:5]) + (f"; and {len(parts) - 5} more" if len(parts) > 5 else "")

    def to_dict(self, names: list[str]) -> dict:
        s = self.separation
        return {
            **self.spec.to_dict(),
            "certified": self.feasible,
            "clearance": _finite(self.clearance),
            "swept_clearance": _finite(self.swept_clearance),
            "required_clearance": self.required_clearance,
            "min_separation": _finite(s.distance),
            "min_separation_time_s": s.time,
            "min_separation_pair": [names[s.pair[0]], names[s.pair[1]]] if len(names) > 1 else [],
            "required_separation": self.required_separation,
            "problems": self.problems(names),
            "band_excursions": [{"uav": names[u], "lowest": lo, "highest": hi} for u, lo, hi in self.band],
            "durations_s": self.durations,
            "release_separation": _finite(self.release_separation),
        }


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _how_close(clearance: float, need: float) -> str:
    if clearance < 0:
        return f"cuts {-clearance:.2f} m into"
    return f"passes {clearance:.2f} m from the surface (need ≥ {need:g} m) of"


def certify_missions(missions: list[UavMission], scenario: Scenario, spec: MissionSpec) -> MissionCertificate:
    """Certify every leg of every mission against ``scenario`` (obstacles with uav_radius + margin, bounds; the band
    on path legs only, reported), the swept envelopes of its turns and terrain-following legs (:mod:`thetaplan.sweep`)
    and the separation of every pair over time."""
    r = scenario.formation.uav_radius
    need = r + spec.margin
    conflicts, out, band, ground, lowest, swept_lowest, relief = [], [], [], [], np.inf, np.inf, 0.0
    z_lo, z_hi = scenario.altitude.min, scenario.altitude.max
    above_ground = scenario.altitude.reference == "ground"
    for n, mission in enumerate(missions):
        if not mission.legs:
            continue
        p0 = np.array([leg.start for leg in mission.legs])
        p1 = np.array([leg.end for leg in mission.legs])
        c = segment_clearances(p0, p1, scenario, inflate=need)  # (M, K)
        conflicts += [LegConflict(n, mission.legs[m].label, int(k), float(c[m, k])) for m, k in np.argwhere(c < need)]
        sweeps, rough = terrain_sweeps(mission.legs, scenario.terrain_grid, scenario.ground_height)
        sweeps += turn_sweeps(mission.legs, spec.firmware, scenario.terrain_grid, scenario.ground_height,
                              f"{mission.name}: turns")
        relief = max(relief, rough)
        swept = sweep_clearances(sweeps, scenario, need)  # (S, K)
        conflicts += [LegConflict(n, sweeps[m].label, int(k), float(swept[m, k])) for m, k in np.argwhere(swept < need)]
        lowest = min(lowest, float(c.min()))
        swept_lowest = min(swept_lowest, float(swept.min(initial=np.inf)))
        outside = outside_site(p0, scenario, on_ground=True) | outside_site(p1, scenario, on_ground=True)
        out += [(n, mission.legs[m].label) for m in np.flatnonzero(outside)[:1]]  # the first leg that leaves
        out += [(n, label) for label in sweeps_outside(sweeps, scenario)[:1]]
        z = [p[2] - (scenario.ground_height(p[:2]) if above_ground else 0.0)
             for leg in mission.legs if leg.kind == "path" for p in (leg.start, leg.end)]
        if z and not z_lo <= min(z) <= max(z) <= z_hi:
            band.append((n, float(min(z)), float(max(z))))
        ground += _ground_conflicts(n, mission, sweeps, scenario)
    conflicts.sort(key=lambda x: x.clearance)
    separation = min_separation([m.trajectory() for m in missions])
    required = 2 * r + spec.separation_margin + 2 * relief  # terrain pieces: z within the relief under them
    return MissionCertificate(spec, lowest, need, conflicts, out, separation, required, band,
                              [m.duration for m in missions], ground, swept_lowest, release_separation(missions))


def release_separation(missions: list[UavMission]) -> float:
    """How close two UAVs can come during the take-off and the gathering whatever their timing, m: each climbs
    straight up from its home to its gathering point and holds there (:func:`gathering_item`), so two UAVs are never
    closer than their homes' horizontal distance, however late either climbs or however long it holds — a hold
    released together (docs/model.md) leaves the certified timeline after the release unchanged, shifted in time for
    all alike. NaN when a mission has no gathering or leaves its home's vertical before it; inf for one UAV."""
    columns = []
    for m in missions:
        seq = gathering_item(m.items)
        if seq is None or any(np.hypot(*(np.asarray(leg.end[:2]) - m.home[:2])) > 1e-6
                              for leg in m.legs if leg.item <= seq):
            return float("nan")
        columns.append(m.home[:2])
    if len(columns) < 2:
        return float("inf")
    xy = np.array(columns, dtype=float)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    return float(d[np.triu_indices(len(xy), 1)].min())


def _ground_conflicts(n: int, mission: UavMission, sweeps: list, scenario: Scenario) -> list[tuple[int, str, float]]:
    """Over a DEM, the legs and envelopes of UAV ``n`` that come within ``terrain.clearance`` of the ground: a
    straight leg over every cell it crosses (:meth:`thetaplan.site.terrain.TerrainGrid.segment_clearance`), vertical
    legs included; a terrain-following piece by its height above the ground (linear along the leg); an envelope by its
    lowest altitude over the highest ground under it. Take-off and landing legs touch the ground by design."""
    grid = scenario.terrain_grid
    if grid is None:
        return []
    floor = scenario.terrain.clearance
    heights = [(leg.label, _leg_height(leg, grid, scenario)) for leg in mission.legs if not leg.grounded]
    heights += zip([s.label for s in sweeps], sweep_heights(sweeps, grid)) if sweeps else []
    return [(n, label, float(h)) for label, h in heights if h <= floor]


def _leg_height(leg: Leg, grid, scenario: Scenario) -> float:
    if leg.terrain:
        return float(min(p[2] - scenario.ground_height(p[:2]) for p in (leg.start, leg.end)))
    return grid.segment_clearance(leg.start, leg.end)


def certify_plan(names: list[str], paths: np.ndarray, scenario: Scenario, spec: MissionSpec) -> MissionCertificate:
    """The certificate of the missions thetaplan writes for UAV paths ``(N, L, 3)`` under ``spec``."""
    return certify_missions(uav_missions(names, paths, spec, scenario.ground_height), scenario, spec)


def safe_ends(names: list[str], paths: np.ndarray, scenario: Scenario, spec: MissionSpec) -> list[End]:
    """The ends (in :data:`ENDS` order) whose missions are certified, other settings as in ``spec``."""
    return [cert.spec.end for cert in _certified_ends(names, paths, scenario, spec)]


def first_safe_end(names: list[str], paths: np.ndarray, scenario: Scenario, spec: MissionSpec) -> MissionCertificate | None:
    """The certificate of the first end (in :data:`ENDS` order) whose missions are certified, other settings as in
    ``spec``; None if none is. ``safe_ends(...)[0]``'s certificate, without certifying the ends after it."""
    return next(_certified_ends(names, paths, scenario, spec), None)


def _certified_ends(names: list[str], paths: np.ndarray, scenario: Scenario, spec: MissionSpec):
    """The feasible certificates of the ends in :data:`ENDS` order, each made when asked for."""
    for end in ENDS:
        cert = certify_plan(names, paths, scenario, replace(spec, end=end))
        if cert.feasible:
            yield cert
