"""A jerk-limited speed profile along a straight leg, rest to rest, as ArduPilot's S-curves shape it (docs/model.md).

The acceleration half of a leg is a positive jerk pulse, an optional stretch at constant acceleration and a negative
jerk pulse; each pulse's jerk rises and falls along a raised cosine over ``tj`` seconds (snap-limited) with a flat
top at ``jerk`` in between. The deceleration half mirrors it, with a cruise between. Of all such profiles the one used
has the highest peak speed that fits the speed, acceleration and jerk limits and half the leg's length. This is our
own construction of the profile family ArduPilot's AP_Math/SCurve.cpp builds (it solves the same limits in closed
form); evaluation is closed form per segment.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

RISE, FLAT, FALL = 0, 1, 2  # jerk: raised cosine up to ``jerk``, constant ``jerk``, raised cosine down from it


@dataclass(frozen=True)
class Limits:
    """Limits along the track: speed v (m/s), acceleration a (m/s²), jerk j (m/s³), snap s (m/s⁴)."""

    speed: float
    accel: float
    jerk: float
    snap: float

    @property
    def tj(self) -> float:
        """Duration of a raised-cosine jerk ramp at full jerk, s (jerk·π / (2·snap), as SCurve's calculate_path)."""
        return self.jerk * np.pi / (2.0 * self.snap)


def _pulse(tj: float, jerk: float, flat: float) -> list[tuple[int, float, float]]:
    return [(RISE, tj, jerk), (FLAT, flat, jerk), (FALL, tj, jerk)]


def _accel_phase(v: float, lim: Limits) -> list[tuple[int, float, float]]:
    """Segments ``(kind, duration, jerk)`` taking the speed from 0 to ``v`` within ``lim``."""
    tj0 = lim.tj
    jerk = min(lim.jerk, lim.accel / tj0)  # a single pulse at full jerk must not exceed the acceleration limit
    if v <= 2.0 * jerk * tj0**2:  # too small a change for a full ramp: shorter ramps at the snap limit
        tj = (v * np.pi / (4.0 * lim.snap)) ** (1.0 / 3.0)
        j = min(2.0 * lim.snap * tj / np.pi, jerk)
        tj = math.sqrt(v / (2.0 * j)) if j < 2.0 * lim.snap * tj / np.pi else tj
        return _pulse(tj, j, 0.0) + [(FLAT, 0.0, 0.0)] + _pulse(tj, -j, 0.0)
    top = 0.5 * jerk * (-tj0 + math.sqrt(tj0**2 + 4.0 * v / jerk))  # peak acceleration without a constant part
    if top <= lim.accel:
        flat = top / jerk - tj0
        return _pulse(tj0, jerk, flat) + [(FLAT, 0.0, 0.0)] + _pulse(tj0, -jerk, flat)
    flat = lim.accel / jerk - tj0
    hold = v / lim.accel - (tj0 + lim.accel / jerk)
    return _pulse(tj0, jerk, flat) + [(FLAT, hold, 0.0)] + _pulse(tj0, -jerk, flat)


def _advance(kind: int, tau, dur: float, jerk: float, a0: float, v0: float, p0: float, lib=np):
    """Acceleration, speed and distance ``tau`` s into a segment of ``dur`` s from ``(a0, v0, p0)``; a ramp's jerk
    is ``jerk/2·(1 ∓ cos(π·tau/dur))`` (RISE: −, FALL: +). ``tau``: an array of times with ``lib`` numpy, one time
    (a float) with ``lib`` math (the profile's construction: some 400 calls a leg, where NumPy's overhead on a
    scalar was most of a plan's certification time)."""
    if kind == FLAT or dur <= 0:
        integrals = _flat_integrals(tau, jerk)
    else:
        integrals = _ramp_integrals(tau, *_ramp_constants(kind, dur, jerk), lib)
    return _state(tau, a0, v0, p0, *integrals)


def _ramp_constants(kind: int, dur: float, jerk: float) -> tuple[float, ...]:
    """A ramp's b = π/dur, jerk/2, sign (RISE: −1, FALL: +1), b² and b³; zeros for a flat segment (:meth:`Profile.at`
    gathers them per time)."""
    if kind == FLAT or dur <= 0:
        return (0.0,) * 5
    b = np.pi / dur
    return b, jerk / 2, (-1.0 if kind == RISE else 1.0), b**2, b**3


def _flat_integrals(tau, jerk):
    """The first three integrals of a constant jerk over ``tau``."""
    return jerk * tau, jerk * tau**2 / 2, jerk * tau**3 / 6


def _ramp_integrals(tau, b, half, s, b2, b3, lib=np):
    """The first three integrals of a raised-cosine jerk ramp over ``tau`` (:func:`_ramp_constants`)."""
    bt = b * tau
    sine = lib.sin(bt)
    return (half * (tau + s * sine / b),
            half * (tau**2 / 2 + s * (1 - lib.cos(bt)) / b2),
            half * (tau**3 / 6 + s * (tau / b2 - sine / b3)))


def _state(tau, a0, v0, p0, i1, i2, i3):
    """Acceleration, speed and distance ``tau`` s on from ``(a0, v0, p0)``, given the jerk's integrals."""
    return a0 + i1, v0 + a0 * tau + i2, p0 + v0 * tau + a0 * tau**2 / 2 + i3


def _distance(segments) -> float:
    """Distance covered by ``segments`` ``(kind, duration, jerk)`` from rest."""
    a = v = p = 0.0
    for kind, t, j in segments:
        a, v, p = _advance(kind, float(t), t, j, a, v, p, math)
    return p


@functools.lru_cache(maxsize=4096)
def peak_speed(length: float, lim: Limits) -> float:
    """The highest peak speed within ``lim`` whose acceleration half fits in half of a leg of ``length`` m (a
    bisection to adjacent floats). Cached: a plan's missions fly many legs of the same length and limits (the
    bridge's certificate: 72 profiles, 13 distinct)."""
    if _distance(_accel_phase(lim.speed, lim)) <= length / 2:
        return lim.speed
    lo, hi = 0.0, lim.speed
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break  # adjacent floats: the interval cannot shrink any more
        lo, hi = (mid, hi) if _distance(_accel_phase(mid, lim)) <= length / 2 else (lo, mid)
    return lo


class Profile:
    """Speed profile of a straight leg of ``length`` m, rest to rest: ``duration``, ``accel_end`` (end of the
    acceleration half), ``decel_start`` (start of the deceleration half), ``peak`` speed, and :meth:`at`."""

    def __init__(self, length: float, lim: Limits):
        self.length = float(length)
        self.limits = lim
        if self.length <= 0:
            self.segments, self.peak = [], 0.0
        else:
            self.peak = peak_speed(self.length, lim)
            up = _accel_phase(self.peak, lim)
            d_up = _distance(up)
            cruise = (FLAT, max(self.length - 2 * d_up, 0.0) / self.peak, 0.0)
            down = [(kind, t, -j) for kind, t, j in up]
            self.segments = up + [cruise] + down
        self._tabulate()

    def _tabulate(self) -> None:
        starts, states = [0.0], [(0.0, 0.0, 0.0)]
        for kind, t, j in self.segments:
            states.append(_advance(kind, float(t), t, j, *states[-1], math))
            starts.append(starts[-1] + t)
        self._starts, self._states = np.array(starts), np.array(states)
        self._flat = np.array([kind == FLAT or t <= 0 for kind, t, _ in self.segments], dtype=bool)
        self._jerk = np.array([j for _, _, j in self.segments], dtype=float)
        self._ramp = np.array([_ramp_constants(kind, t, j) for kind, t, j in self.segments], dtype=float).reshape(-1, 5)
        self.duration = float(starts[-1])
        n = len(self.segments)
        self.accel_end = float(starts[n // 2]) if n else 0.0  # after the acceleration half (7 segments)
        self.decel_start = float(starts[n // 2 + 1]) if n else 0.0  # after the cruise

    def curved(self) -> list[tuple[float, float]]:
        """The windows (s from the start) where the speed changes: the acceleration and the deceleration halves."""
        return [(0.0, self.accel_end), (self.decel_start, self.duration)] if self.segments else []

    def at(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distance along the leg (m), speed (m/s) and acceleration (m/s²) at times ``t`` (s from the leg's start;
        clipped to [0, duration]): three arrays shaped like ``t``."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        if not self.segments:
            return np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        shape, t = t.shape, t.ravel()
        k = np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, len(self.segments) - 1)
        tau = t - self._starts[k]
        a0, v0, p0 = self._states[k].T
        i1, i2, i3 = np.empty_like(t), np.empty_like(t), np.empty_like(t)
        flat, ramp = self._flat[k], ~self._flat[k]  # each time's segment: _advance's operations, all at once
        i1[flat], i2[flat], i3[flat] = _flat_integrals(tau[flat], self._jerk[k[flat]])
        i1[ramp], i2[ramp], i3[ramp] = _ramp_integrals(tau[ramp], *self._ramp[k[ramp]].T)
        a, v, p = _state(tau, a0, v0, p0, i1, i2, i3)
        p, v, a = p.reshape(shape), v.reshape(shape), a.reshape(shape)
        return np.minimum(p, self.length), v, a
