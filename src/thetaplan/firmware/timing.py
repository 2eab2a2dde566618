"""When a vehicle is where along its mission's legs: ArduCopter's S-curves, take-off and landing (docs/model.md).

:func:`time_legs` takes the straight legs :func:`thetaplan.mission.fly` builds (each with the speed limits in force and
whether the vehicle flies on through its end without stopping) and times them as ArduCopter flies them:

- a waypoint leg is a jerk-limited S-curve from rest to rest (:mod:`thetaplan.firmware.scurve`) with the track's
  speed and acceleration the largest within the horizontal and vertical limits (as ArduPilot's kinematic_limit);
- at a waypoint flown through, the next leg's S-curve starts while this one decelerates and the two add up: the
  first moment in this leg's deceleration at which the rest of it is no longer than the next leg's acceleration, and
  at which the middle of the overlap lies within WPNAV_RADIUS of the waypoint, slower than either leg's speed, with a
  horizontal acceleration under WPNAV_ACCEL_C and a vertical one under WPNAV_ACCEL_Z (AP_Math/SCurve.cpp's rule for
  a fast waypoint); the waypoint counts as reached at the middle of the overlap, when the mission moves on;
- a waypoint leg from rest (not flown into through a blend) starts ``start_lag`` s late, and the leg after a
  reversal (a blend turning back by more than 170°, through rest) ``reversal_lag`` s (both measured on SITL: the
  vehicle's S-curve target is slowed while the vehicle lags it, AC_WPNav's track time scaler);
- the take-off climbs at WPNAV_SPEED_UP with WPNAV_ACCEL_Z and PSC_JERK_Z, and the mission moves on
  ``takeoff_settle`` s after it is up; a landing starts ``land_start`` s after the vehicle is above its point (both
  measured on SITL), descends at LAND_SPEED_HIGH (0: WPNAV_SPEED_DN), slows with WPNAV_ACCEL_Z to LAND_SPEED by
  LAND_ALT_LOW above the ground and keeps it to touchdown.

The result is each leg's duration (from the moment the previous leg's end is reached to the moment its own is) and
the :class:`Timeline`: the position over time, sampled every :data:`SAMPLE_DT` s, on which the separation
certificate runs, and the exact position, velocity and acceleration at any time (:meth:`Timeline.state`), which
``thetaplan simulate``'s vehicles track.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from thetaplan.arrays import sorted_unique
from thetaplan.firmware.params import ArduCopterParams
from thetaplan.firmware.scurve import Limits, Profile

SAMPLE_DT = 0.05  # s between the timeline's samples (piecewise-linear between them: < 1 mm off at 2.5 m/s²)
SWITCH_DT = 0.0025  # s, the step at which the next leg's start is looked for (ArduCopter's 400 Hz loop)
SWITCH_FIRST = 16  # _next_start's first look: this many steps
VERTICAL_TJ = 1e-3  # s: the vertical position controller shapes by jerk alone (no snap ramp)
REVERSAL = float(np.cos(np.radians(170.0)))  # a blend between legs whose directions' cosine is below this reverses


@dataclass(frozen=True)
class Motion:
    """How a leg is flown: ``mode`` "wpnav" (an S-curve), "takeoff", "land" (vertical, by the position controller)
    or "hold"; ``speeds`` (horizontal, up, down, m/s) in force; ``through``: the next leg starts before this one stops."""

    mode: str = "wpnav"
    speeds: tuple[float, float, float] = (0.0, 0.0, 0.0)
    through: bool = False


class _Ramp:
    """A vertical speed law of piecewise-constant acceleration over ``length`` m from speed ``v0``: ``pieces`` are
    ``(duration, acceleration)``."""

    def __init__(self, length: float, v0: float, pieces: list[tuple[float, float]]):
        self.length, self._pieces = length, [(max(t, 0.0), a) for t, a in pieces] or [(0.0, 0.0)]
        starts, v, s = [0.0], [v0], [0.0]
        for t, acc in self._pieces:
            s.append(s[-1] + v[-1] * t + acc * t * t / 2)
            v.append(v[-1] + acc * t)
            starts.append(starts[-1] + t)
        self._starts, self._v, self._s = np.array(starts), np.array(v), np.array(s)
        self._acc = np.array([a for _, a in self._pieces])
        self.duration = float(starts[-1])

    def at(self, t):
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, len(self._pieces) - 1)
        tau = t - self._starts[k]
        s = self._s[k] + self._v[k] * tau + self._acc[k] * tau**2 / 2
        return np.minimum(s, self.length), self._v[k] + self._acc[k] * tau, self._acc[k]

    def curved(self) -> list[tuple[float, float]]:
        """The windows (s from the start) where the speed changes: the pieces of non-zero acceleration."""
        return [(float(self._starts[i]), float(self._starts[i + 1])) for i in np.flatnonzero(self._acc)]


def landing(length: float, fast: float, slow: float, a: float, final: bool, v0: float) -> _Ramp:
    """A landing's descent: above LAND_ALT_LOW (``final`` False) from rest up to ``fast`` and down to ``slow`` by its
    end; below it (``final``) at ``slow`` from ``v0`` (rest if the landing starts there) to touchdown."""
    slow = min(slow, fast)
    if final:
        ramp = [] if v0 >= slow else [(slow / a, a)]
        rest = length - (0.0 if v0 >= slow else slow**2 / (2 * a))
        return _Ramp(length, v0, ramp + [(max(rest, 0.0) / slow, 0.0)])
    if length <= 0:
        return _Ramp(0.0, 0.0, [])
    peak = min(fast, np.sqrt(a * length + slow**2 / 2))
    cruise = (length - peak**2 / (2 * a) - (peak**2 - slow**2) / (2 * a)) / peak
    return _Ramp(length, 0.0, [(peak / a, a), (max(cruise, 0.0), 0.0), ((peak - slow) / a, -a)])


def track_limit(direction: np.ndarray, horizontal: float, up: float, down: float) -> float:
    """The largest speed (or acceleration) along a unit ``direction`` whose horizontal part is ≤ ``horizontal`` and
    whose vertical part is ≤ ``up`` climbing, ``down`` descending (ArduPilot's kinematic_limit)."""
    h, dz = float(np.hypot(direction[0], direction[1])), float(direction[2])
    vertical = up if dz > 0 else down
    return min(horizontal / h if h > 1e-12 else np.inf, vertical / abs(dz) if abs(dz) > 1e-12 else np.inf)


def _profile(leg, params: ArduCopterParams, landing_speed: bool = False, delta: np.ndarray | None = None):
    """The speed law along ``leg`` and its unit direction (zero for a leg of no length); ``landing_speed``: the
    landing's fast part before it ended at LAND_SPEED; ``delta``: the displacement (default end − start)."""
    delta = np.asarray(leg.end, dtype=float) - np.asarray(leg.start, dtype=float) if delta is None else delta
    length = float(np.linalg.norm(delta))
    u = delta / length if length > 0 else np.zeros(3)
    xy, up, down = leg.motion.speeds
    if leg.motion.mode == "land":
        return landing(length, down, params.land_speed, params.wpnav_accel_z, False, 0.0), u
    if leg.motion.mode == "land_final":
        v0 = down if landing_speed else 0.0
        return landing(length, params.land_fast, down, params.wpnav_accel_z, True, v0), u
    if leg.motion.mode == "takeoff":
        lim = Limits(up, params.wpnav_accel_z, params.psc_jerk_z, params.psc_jerk_z * np.pi / (2 * VERTICAL_TJ))
        return Profile(length, lim), u
    speed = track_limit(u, xy, up, down) if length > 0 else 1.0
    accel = track_limit(u, params.wpnav_accel, params.wpnav_accel_z, params.wpnav_accel_z) if length > 0 else 1.0
    return Profile(length, Limits(speed, accel, params.wpnav_jerk, params.snap)), u


class _Shape:
    """Where a leg's speed law puts the vehicle: displacement from the leg's start after ``s`` m along it, for a
    straight leg or a polyline (the pieces of a terrain-following leg, one S-curve on the vehicle)."""

    def __init__(self, points: np.ndarray):
        self.points = points  # (P, 3), from the start
        self.cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        ends = [self._dir(points[1] - points[0]), self._dir(points[-1] - points[-2])] if len(points) > 1 else \
            [np.zeros(3), np.zeros(3)]
        self.first, self.last = ends

    @staticmethod
    def _dir(d):
        n = float(np.linalg.norm(d))
        return d / n if n > 0 else np.zeros(3)

    def at(self, s: np.ndarray) -> np.ndarray:
        if len(self.points) == 2:
            return s[:, None] * self.first if self.cum[-1] > 0 else np.zeros((len(s), 3))
        return np.stack([np.interp(s, self.cum, self.points[:, i] - self.points[0, i]) for i in range(3)], axis=1)

    def direction(self, s: np.ndarray) -> np.ndarray:
        """Unit direction of motion after ``s`` m along the shape ``(S, 3)`` (the piece's, on a polyline)."""
        if len(self.points) == 2:
            return np.broadcast_to(self.first, (len(s), 3))
        steps = np.diff(self.points, axis=0)
        units = steps / np.maximum(np.linalg.norm(steps, axis=1), 1e-12)[:, None]
        return units[np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(units) - 1)]


@dataclass(frozen=True, eq=False)
class Timeline:
    """One vehicle's motion on its mission's clock (t = 0 at the take-off command): each leg's speed law from its
    start time along its shape, the laws of two legs blended at a waypoint added up (as SCurve adds them).
    ``times (T,)`` and :attr:`points` ``(T, 3)``: the sampled breakpoints (position linear between them)."""

    home: np.ndarray  # (3,)
    pieces: tuple  # (start s, speed law, _Shape) per leg flown
    times: np.ndarray

    @cached_property
    def points(self) -> np.ndarray:
        """The positions at :attr:`times` (increasing) ``(T, 3)``: :meth:`state`'s numbers, each piece's law
        evaluated over its own window of times only, the times after it adding its end's displacement (and those
        before it, none: its start's is zero). A piece spans seconds of a mission's minutes."""
        t = self.times
        p = np.tile(np.asarray(self.home, dtype=float), (len(t), 1))
        for start, law, shape in self.pieces:
            tau = t - start  # increasing
            first, after = np.searchsorted(tau, 0.0, side="right"), np.searchsorted(tau, law.duration, side="left")
            moved = shape.at(law.at(np.append(tau[first:after], law.duration))[0])  # the window's, then the end's
            p[first:after] += moved[:-1]
            p[after:] += moved[-1]
        return p

    def state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at times ``t (T,)`` (any order), each ``(T, 3)``: at rest at home
        before the take-off and where the mission ends after it."""
        t = np.asarray(t, dtype=float)
        p = np.tile(np.asarray(self.home, dtype=float), (len(t), 1))
        v, a = np.zeros_like(p), np.zeros_like(p)
        for start, law, shape in self.pieces:
            s, speed, acc = _law_at(law, t - start)
            p += shape.at(s)
            moving = (t >= start) & (t < start + law.duration)
            u = shape.direction(s[moving])
            v[moving] += speed[moving, None] * u
            a[moving] += acc[moving, None] * u
        return p, v, a


def _law_at(law, tau: np.ndarray) -> list[np.ndarray]:
    """``law.at(tau)`` for times ``tau`` ``(T,)``, its closed form evaluated only inside the law's (0, duration):
    at() clips a time before or after to an end, whose numbers are computed once (the same numbers: at() works
    element by element). Each piece of a timeline spans seconds of a mission's minutes."""
    inside = (tau > 0.0) & (tau < law.duration)
    if inside.all():
        return law.at(tau)
    out = [np.empty(len(tau)) for _ in range(3)]
    after = tau >= law.duration
    for values, ends, middle in zip(out, law.at(np.array([0.0, law.duration])), law.at(tau[inside])):
        values[:] = ends[0]
        values[after] = ends[1]
        values[inside] = middle
    return out


def _units(legs: list) -> list[list]:
    """Legs grouped as the vehicle flies them: each alone, except the pieces of one terrain-following leg."""
    units: list[list] = []
    for leg in legs:
        if units and getattr(leg, "terrain", False) and getattr(units[-1][-1], "terrain", False) \
                and units[-1][-1].label == leg.label and units[-1][-1].motion.through:
            units[-1].append(leg)
        else:
            units.append([leg])
    return units


def _next_start(this: Profile, u: np.ndarray, nxt: Profile, w: np.ndarray, params: ArduCopterParams,
                speed_min: float) -> float:
    """Time into ``this`` leg at which the ``nxt`` leg starts (this leg's end if never earlier): SCurve's fast
    waypoint rule, looked for every :data:`SWITCH_DT` s of this leg's deceleration, in the first
    :data:`SWITCH_FIRST` steps and then in the rest (the rule holds at once at almost every waypoint: the bridge's
    missions, 62 of 63; each step's numbers are the same either way)."""
    tau = np.arange(this.decel_start, this.duration, SWITCH_DT)
    rem = this.duration - tau
    tau, rem = tau[rem <= nxt.accel_end], rem[rem <= nxt.accel_end]
    for steps in (slice(0, SWITCH_FIRST), slice(SWITCH_FIRST, None)):
        ok = _fast_waypoint(this, u, nxt, w, params, speed_min, tau[steps], rem[steps])
        if ok.any():
            return float(tau[steps][np.argmax(ok)])
    return this.duration


def _fast_waypoint(this: Profile, u: np.ndarray, nxt: Profile, w: np.ndarray, params: ArduCopterParams,
                   speed_min: float, tau: np.ndarray, rem: np.ndarray) -> np.ndarray:
    """Whether the next leg may start at each time ``tau`` ``(S,)`` into this one, ``rem`` before its end: the
    middle of the overlap near the waypoint, slow, and accelerating within limits."""
    s1, v1, a1 = this.at(tau + rem / 2)
    s2, v2, a2 = nxt.at(rem / 2)
    pos = (s1 - this.length)[:, None] * u + s2[:, None] * w
    vel = v1[:, None] * u + v2[:, None] * w
    acc = a1[:, None] * u + a2[:, None] * w
    return ((np.linalg.norm(pos, axis=1) < params.wpnav_radius) & (np.linalg.norm(vel, axis=1) < speed_min)
            & (np.hypot(acc[:, 0], acc[:, 1]) < params.wpnav_accel_c) & (np.abs(acc[:, 2]) < params.wpnav_accel_z))


def time_legs(legs: list, home: np.ndarray, params: ArduCopterParams) -> tuple[list[float], Timeline]:
    """Durations of ``legs`` ``(M,)`` as ArduCopter flies them, and the vehicle's :class:`Timeline`."""
    pieces = []  # (start time, speed law, shape)
    reached, t, waiting, mode_before = [], 0.0, None, ""  # waiting: (law, direction, start, speed) of a leg flown through
    for unit in _units(legs):
        leg, last = unit[0], unit[-1]
        if leg.motion.mode == "hold":
            t = max(t, reached[-1] if reached else 0.0) + leg.duration
            reached.append(t)
            continue
        shape = _Shape(np.array([leg.start] + [p.end for p in unit], dtype=float) - np.asarray(leg.start, dtype=float))
        chord = np.asarray(last.end, dtype=float) - np.asarray(leg.start, dtype=float)
        along = chord / max(float(np.linalg.norm(chord)), 1e-12) * shape.cum[-1]  # the chord's limits, the path's length
        law, u = _profile(leg, params, bool(pieces) and pieces[-1][1].length > 0 and mode_before == "land", along)
        mode_before = leg.motion.mode
        speed_max = track_limit(u, *leg.motion.speeds) if law.length > 0 and leg.motion.mode == "wpnav" else 0.0
        start, blended = t + (params.land_start if leg.motion.mode == "land" else 0.0), False
        if waiting is not None:
            prev_law, prev_u, prev_start, prev_speed = waiting
            into = _next_start(prev_law, prev_u, law, shape.first, params, min(prev_speed, speed_max)) \
                if law.length > 0 else prev_law.duration
            start = max(prev_start + into, reached[-2] if len(reached) > 1 else 0.0)
            end_prev = prev_start + prev_law.duration
            blended = start < end_prev
            reached[-1] = 0.5 * (start + end_prev) if blended else end_prev
            if blended and float(np.dot(prev_u, shape.first)) < REVERSAL:  # turns back through rest
                start += params.reversal_lag
        if not blended and leg.motion.mode == "wpnav" and law.length > 0:  # a leg from rest
            start += params.start_lag
        pieces.append((start, law, shape))
        if len(unit) > 1:  # the pieces' ends are passed when the law has covered their distance
            grid = np.linspace(0.0, law.duration, 2001)
            reached += list(start + np.interp(shape.cum[1:-1], law.at(grid)[0], grid))
        t = start + law.duration + (params.takeoff_settle if leg.motion.mode == "takeoff" else 0.0)
        reached.append(t)
        waiting = (law, shape.last, start, speed_max) if last.motion.through and law.length > 0 else None
    bounds = np.concatenate([[0.0], reached])
    return list(np.diff(bounds)), Timeline(np.asarray(home, dtype=float), tuple(pieces),
                                           _sample_times(pieces, reached + [0.0, t]))


def _sample_times(pieces: list, breakpoints: list[float]) -> np.ndarray:
    """The timeline's times ``(T,)``: every :data:`SAMPLE_DT` s where a speed law changes speed, and only the
    breakpoints where every vehicle motion is at constant velocity (linear in time there: no sample needed), so that
    a long cruise costs two samples, not one per 0.05 s."""
    windows = [(start + w0, start + w1) for start, law, _ in pieces for w0, w1 in law.curved()]
    ends = [(start, start + law.duration) for start, law, _ in pieces]
    dense = [np.arange(t0, t1, SAMPLE_DT) for t0, t1 in windows]
    return sorted_unique(np.concatenate([np.asarray(breakpoints, dtype=float), np.ravel(windows + ends), *dense]))
