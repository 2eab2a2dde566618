"""Formation keeping from the ground station: one common clock τ along the certified, time-parametrised trajectory.

Every vehicle is sent, at the rate of the loop, the GUIDED target of its own slot at τ — position T_n(τ), velocity
Ṫ_n(τ)·ρ and acceleration T̈_n(τ)·ρ² (feed-forward) — so the formation is the plan's at every instant and all
arrive together by construction. The clock runs at a rate ρ ∈ [0, 1] of the vehicles' own (simulated or real)
time; it slows down when any vehicle lags behind its slot along its path:

    ρ = clip(1 − (max_n lag_n − d₀) / (d₁ − d₀), 0, 1),   lag_n = (T_n(τ) − p_n) · Ṫ_n(τ)/‖Ṫ_n(τ)‖

so the others wait for a vehicle held back (wind, a slow climb), and the formation keeps its shape instead of
stretching. A vehicle whose last state is older than ``stale_s`` stops the clock (ρ = 0: every vehicle holds its
slot, velocity 0) until it is heard again; older than ``lost_s`` it is declared lost (the flight aborts).

The formation error is the paper's tracking error in the formation frame (eqs. (20)–(21)): the slot of UAV n in
the formation as flown, P_{n,d} = P̂_F + R_OF ΔT_n with P̂_F from the vehicles' mean position, minus its position;
its norm does not depend on the rotation into the formation frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.simulate.trajectory import Trajectory, TrajectoryParams, build_trajectory


@dataclass(frozen=True)
class KeeperParams:
    """Gains and timeouts of the formation keeping (docs/fly.md, "Formation keeping")."""

    rate_hz: float = 10.0  # targets sent to every vehicle per second (of the vehicles' time)
    lag_deadband: float = 0.3  # d₀, m: along-track lag below which the clock runs at full rate
    lag_stop: float = 1.5  # d₁, m: lag at which the clock stops
    stale_s: float = 0.6  # s: a state older than this stops the clock
    lost_s: float = 3.0  # s: a vehicle not heard for this long is lost
    max_step_s: float = 0.25  # s: the clock never jumps further in one step (a late batch of states)


@dataclass(frozen=True)
class Targets:
    """GUIDED targets of every UAV in local metres: ``(N, 3)`` position, velocity, acceleration."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class FormationReference:
    """The path part of the simulate module's trajectory (from rest at the start nodes to rest at the targets):
    τ = 0 at the start, ``duration`` at the targets."""

    def __init__(self, paths: np.ndarray, params: TrajectoryParams = TrajectoryParams()):
        self.trajectory: Trajectory = build_trajectory(np.asarray(paths, dtype=float), params, climb=False)
        self.begin = float(self.trajectory.t_start[0])
        self.duration = self.trajectory.arrival - self.begin

    def sample(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration of every slot at clock ``tau``, each ``(N, 3)``."""
        t = np.array([self.begin + min(max(tau, 0.0), self.duration)])
        p, v, a = self.trajectory.sample(t)
        return p[0], v[0], a[0]


def along_track_lag(slot: np.ndarray, velocity: np.ndarray, position: np.ndarray) -> np.ndarray:
    """How far each UAV is behind its slot along the slot's direction of motion, m ``(N,)`` (0 for a slot at rest)."""
    speed = np.linalg.norm(velocity, axis=1)
    direction = np.divide(velocity, speed[:, None], out=np.zeros_like(velocity), where=speed[:, None] > 1e-6)
    return np.einsum("ni,ni->n", slot - position, direction)


def clock_rate(lag: np.ndarray, params: KeeperParams) -> float:
    """ρ of the common clock from the lags of the vehicles that count ``(K,)``."""
    if lag.size == 0:
        return 0.0
    worst = float(lag.max())
    return float(np.clip(1.0 - (worst - params.lag_deadband) / (params.lag_stop - params.lag_deadband), 0.0, 1.0))


def formation_errors(position: np.ndarray, slot: np.ndarray) -> np.ndarray:
    """eq. (20) for every UAV: P̂_F + R_OF ΔT_n − p_n with the formation's origin from the positions ``(N, 3)`` and
    the slots ``(N, 3)`` of the plan at the same instant (their offsets from their mean are R_OF ΔT_n)."""
    return position.mean(axis=0) + (slot - slot.mean(axis=0)) - position


class FormationKeeper:
    """The clock law above, stepped by the vehicles' time: ``step(dt, positions, ages, alive) -> Targets``."""

    def __init__(self, reference: FormationReference, params: KeeperParams = KeeperParams()):
        self.reference, self.params = reference, params
        self.tau, self.rate = 0.0, 0.0

    @property
    def finished(self) -> bool:
        return self.tau >= self.reference.duration

    def step(self, dt: float, positions: np.ndarray, ages: np.ndarray, alive: np.ndarray) -> Targets:
        """Advance τ by ρ·``dt`` (s of the vehicles' time) from ``positions (N, 3)``, the ``ages (N,)`` of the states
        and which vehicles count ``alive (N,)``; the targets at the new τ."""
        slot, velocity, _ = self.reference.sample(self.tau)
        stale = bool(np.any(ages[alive] > self.params.stale_s))
        lag = along_track_lag(slot, velocity, positions)[alive]
        self.rate = 0.0 if stale else clock_rate(lag, self.params)
        self.tau = min(self.tau + self.rate * min(dt, self.params.max_step_s), self.reference.duration)
        p, v, a = self.reference.sample(self.tau)
        return Targets(p, v * self.rate, a * self.rate**2)
