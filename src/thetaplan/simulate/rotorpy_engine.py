"""The rotorpy engine (extra ``thetaplan[sim]``): one rotorpy ``Multirotor`` and ``SE3Control`` per UAV.

rotorpy integrates the full rigid body — attitude, body rates, four rotors with motor lag, parasitic drag — with
scipy's RK45 each step (about 2 ms a step per UAV), so it suits short runs and cross-checks of the built-in model.
Its SE3 controller gets the same position gains as the built-in engine and the UAV's *estimated* position and
velocity, like the built-in one.
"""

from __future__ import annotations

import numpy as np

from thetaplan.errors import InputError
from thetaplan.simulate.dynamics import GRAVITY, PositionGains, VehicleParams

ROTOR_SPEED_MAX = 1000.0  # rad/s, sets k_eta so that four rotors at full speed give thrust_to_weight × m g
TORQUE_RATIO = 0.0244  # k_m / k_eta, m (as rotorpy's Hummingbird)


def solo_params(vehicle: VehicleParams) -> dict:
    """rotorpy ``quad_params`` for a 3DR Solo-like vehicle described by ``vehicle``."""
    d = vehicle.arm_length / np.sqrt(2.0)
    k_eta = vehicle.thrust_to_weight * vehicle.mass * GRAVITY / (4 * ROTOR_SPEED_MAX**2)
    omega_att = 2.0 / vehicle.attitude_time_constant  # critically damped attitude loop, ~τ_att to settle 63 %
    ixx, iyy, izz = vehicle.inertia
    return {
        "mass": vehicle.mass, "Ixx": ixx, "Iyy": iyy, "Izz": izz, "Ixy": 0.0, "Iyz": 0.0, "Ixz": 0.0,
        "num_rotors": 4, "rotor_radius": 0.127,
        "rotor_pos": {f"r{i + 1}": np.array([sx * d, sy * d, 0.0])
                      for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, -1), (-1, 1)])},
        "rotor_directions": np.array([1, -1, 1, -1]), "rI": np.zeros(3),
        "c_Dx": vehicle.drag, "c_Dy": vehicle.drag, "c_Dz": vehicle.drag,
        "k_eta": k_eta, "k_m": TORQUE_RATIO * k_eta, "k_d": 0.0, "k_z": 0.0, "k_h": 0.0, "k_flap": 0.0,
        "tau_m": vehicle.thrust_time_constant / 2,  # thrust ∝ ω²: its time constant is half the rotor's
        "rotor_speed_min": 0.0, "rotor_speed_max": ROTOR_SPEED_MAX, "motor_noise_std": 0.0,
        "kp_att": omega_att**2, "kd_att": 2 * omega_att,
    }


class RotorpyEngine:
    """N rotorpy multirotors stepped one after the other (rotorpy's scalar API)."""

    def __init__(self, vehicle: VehicleParams, gains: PositionGains, positions: np.ndarray, dt: float):
        try:
            from rotorpy.controllers.quadrotor_control import SE3Control
            from rotorpy.vehicles.multirotor import Multirotor
        except ImportError:
            raise InputError.for_argument("engine", "rotorpy is not installed (pip install 'thetaplan[sim]')") from None
        params = solo_params(vehicle)
        hover = np.sqrt(vehicle.mass * GRAVITY / (4 * params["k_eta"]))
        self.dt, self.t = dt, 0.0
        self.vehicles, self.controllers, self.states = [], [], []
        for p in np.asarray(positions, dtype=float):
            state = {"x": p.copy(), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
                     "wind": np.zeros(3), "rotor_speeds": np.full(4, hover if p[2] > 0 else 0.0)}
            self.vehicles.append(Multirotor(params, state, aero=True, enable_ground=True))
            control = SE3Control(params)
            control.kp_pos, control.kd_pos = np.asarray(gains.kp, float), np.asarray(gains.kd, float)
            self.controllers.append(control)
            self.states.append(state)

    @property
    def p(self) -> np.ndarray:
        return np.array([s["x"] for s in self.states])

    @property
    def v(self) -> np.ndarray:
        return np.array([s["v"] for s in self.states])

    def step(self, ref_p, ref_v, acc_ff, est_p, est_v, wind) -> None:
        """Advance every UAV by ``dt``; arguments as :meth:`BuiltinEngine.step`, all ``(N, 3)``."""
        for n, (vehicle, control) in enumerate(zip(self.vehicles, self.controllers)):
            state = self.states[n]
            state["wind"] = np.array(wind[n], dtype=float)
            sensed = {**state, "x": est_p[n], "v": est_v[n]}
            flat = {"x": ref_p[n], "x_dot": ref_v[n], "x_ddot": acc_ff[n], "x_dddot": np.zeros(3),
                    "x_ddddot": np.zeros(3), "yaw": 0.0, "yaw_dot": 0.0}
            self.states[n] = vehicle.step(state, control.update(self.t, sensed, flat), self.dt)
        self.t += self.dt
