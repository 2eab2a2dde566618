"""The built-in vehicle model: multirotors as rigid bodies with a thrust vector, vectorised over the UAVs.

Each UAV is a point mass pushed by a thrust T along its body axis b3, by quadratic drag of its airspeed and by
gravity. A PD position controller (the translational part of an SE(3) controller) asks for a force
``f = m (a_ff + kp e_p + kd e_v + g e3)``; its tilt and magnitude are limited, the thrust follows with a first-order
motor lag and b3 turns toward the commanded direction with a first-order attitude response (the closed attitude
loop of the autopilot). Fixed-step semi-implicit Euler integration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81  # m/s²
E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class VehicleParams:
    """A 3DR Solo-like quadcopter."""

    mass: float = 1.5  # m, kg
    arm_length: float = 0.23  # m, centre to motor (0.46 m motor to motor)
    thrust_to_weight: float = 2.0  # T_max / (m g)
    max_tilt_deg: float = 35.0  # largest commanded tilt of b3 from the vertical
    attitude_time_constant: float = 0.1  # τ_att, s: b3 follows its command
    thrust_time_constant: float = 0.04  # τ_T, s: motor response
    drag: float = 0.04  # ½ ρ C_D A, kg/m: drag force = −drag |v − w| (v − w)
    inertia: tuple[float, float, float] = (0.012, 0.012, 0.022)  # Ixx, Iyy, Izz, kg m² (used by rotorpy)


@dataclass(frozen=True)
class PositionGains:
    """Gains of the position loop, per axis (x, y, z), shared by every engine."""

    kp: tuple[float, float, float] = (4.0, 4.0, 6.0)  # 1/s²
    kd: tuple[float, float, float] = (3.2, 3.2, 4.4)  # 1/s


def _norm(x: np.ndarray) -> np.ndarray:
    """Row norms of ``(N, 3)`` (cheaper than ``np.linalg.norm`` on small arrays)."""
    return np.sqrt(np.einsum("ni,ni->n", x, x))


class BuiltinEngine:
    """N multirotors integrated together: ``step`` advances all of them by ``dt``."""

    def __init__(self, vehicle: VehicleParams, gains: PositionGains, positions: np.ndarray, dt: float):
        n = len(positions)
        self.vehicle, self.dt = vehicle, dt
        self.kp, self.kd = np.asarray(gains.kp, dtype=float), np.asarray(gains.kd, dtype=float)
        self.weight = vehicle.mass * GRAVITY
        self.max_thrust = vehicle.thrust_to_weight * self.weight
        self.tan_tilt = np.tan(np.radians(vehicle.max_tilt_deg))
        self.p = np.array(positions, dtype=float)  # (N, 3) true position
        self.v = np.zeros((n, 3))  # (N, 3) true velocity
        self.b3 = np.tile(E3, (n, 1))  # (N, 3) thrust direction
        self.thrust = np.where(self.p[:, 2] > 0, self.weight, 0.0)  # (N,) on the ground: idle

    def force_command(self, ref_p, ref_v, acc_ff, est_p, est_v) -> np.ndarray:
        """Desired thrust vector ``(N, 3)`` of the PD position loop, tilt and thrust limits applied."""
        f = self.vehicle.mass * (acc_ff + self.kp * (ref_p - est_p) + self.kd * (ref_v - est_v) + GRAVITY * E3)
        fz = np.clip(f[:, 2], 0.1 * self.weight, self.max_thrust)
        h = np.hypot(f[:, 0], f[:, 1])
        h_max = np.minimum(fz * self.tan_tilt, np.sqrt(np.maximum(self.max_thrust**2 - fz**2, 0.0)))
        scale = np.where(h > h_max, h_max / np.maximum(h, 1e-12), 1.0)
        f[:, :2] *= scale[:, None]
        f[:, 2] = fz
        return f

    def step(self, ref_p, ref_v, acc_ff, est_p, est_v, wind) -> None:
        """Advance by ``dt`` tracking ``ref_p, ref_v`` plus feed-forward ``acc_ff`` from the estimates; ``(N, 3)``."""
        veh, dt = self.vehicle, self.dt
        f = self.force_command(ref_p, ref_v, acc_ff, est_p, est_v)
        t_cmd = np.einsum("ni,ni->n", f, self.b3)  # thrust along the present body axis (as SE(3) does)
        self.b3 += (f / _norm(f)[:, None] - self.b3) * (dt / veh.attitude_time_constant)
        self.b3 /= _norm(self.b3)[:, None]
        self.thrust += (t_cmd - self.thrust) * (dt / veh.thrust_time_constant)
        air = self.v - wind
        acc = (self.thrust[:, None] * self.b3 - veh.drag * _norm(air)[:, None] * air) / veh.mass - GRAVITY * E3
        self.v += acc * dt
        self.p += self.v * dt
        grounded = self.p[:, 2] <= 0.0
        if grounded.any():  # the ground holds the vehicle: no sinking, no sliding
            self.p[grounded, 2] = 0.0
            self.v[grounded] = np.where(self.v[grounded, 2:3] > 0, self.v[grounded] * E3, 0.0)
