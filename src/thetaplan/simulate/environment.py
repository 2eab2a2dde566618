"""What the UAVs do not control: GPS errors on every position they measure, steady wind and gusts.

Both are drawn for the whole flight before it starts, vectorised over time with first-order (Gauss–Markov) filters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter


@dataclass(frozen=True)
class GpsParams:
    """GPS fixes (white noise plus a slow bias) fused with the velocity in a navigation filter."""

    horizontal: float = 0.3  # σ_h, m: white noise of each fix, per horizontal axis
    vertical: float = 0.5  # σ_v, m
    bias: float = 0.33  # σ of the slow bias as a fraction of σ_h, σ_v
    bias_time: float = 60.0  # s, correlation time of the bias
    rate: float = 10.0  # Hz, fixes per second
    filter_time: float = 1.0  # s, the estimate is pulled toward each fix with this time constant
    velocity_noise: float = 0.05  # m/s, σ of the measured velocity (per axis, per fix)


@dataclass(frozen=True)
class WindParams:
    """Steady wind plus gusts; the drag of the airspeed is the force on the body."""

    steady: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s in the local axes
    gust_sigma: float = 0.0  # m/s, σ of the gust per axis (independent per UAV)
    gust_time: float = 2.0  # s, correlation time of the gusts


def gauss_markov(
    sigma: np.ndarray, tau: float, dt: float, shape: tuple[int, ...], rng: np.random.Generator
) -> np.ndarray:
    """Stationary first-order process with std ``sigma`` (broadcast over the last axis) along axis 0: ``shape``."""
    phi = np.exp(-dt / tau)
    white = rng.standard_normal(shape)
    start = rng.standard_normal(shape[1:]) * phi
    out, _ = lfilter([np.sqrt(1.0 - phi**2)], [1.0, -phi], white, axis=0, zi=start[None])
    return out * sigma


def gps_errors(
    params: GpsParams, n_uavs: int, steps: int, dt: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity measurement errors at every step, ``(S, N, 3)`` each (fixes held between updates)."""
    fixes = int(np.ceil(steps * dt * params.rate)) + 1
    sigma = np.array([params.horizontal, params.horizontal, params.vertical])
    shape = (fixes, n_uavs, 3)
    position = rng.standard_normal(shape) * sigma
    if params.bias > 0:
        position += gauss_markov(sigma * params.bias, params.bias_time, 1.0 / params.rate, shape, rng)
    velocity = rng.standard_normal(shape) * params.velocity_noise
    held = np.minimum((np.arange(steps) * dt * params.rate).astype(np.int64), fixes - 1)
    return position[held], velocity[held]


def wind_field(params: WindParams, n_uavs: int, steps: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """Wind velocity at every UAV and step, ``(S, N, 3)``."""
    wind = np.broadcast_to(np.asarray(params.steady, dtype=float), (steps, n_uavs, 3))
    if params.gust_sigma > 0:
        wind = wind + gauss_markov(np.full(3, params.gust_sigma), params.gust_time, dt, (steps, n_uavs, 3), rng)
    return wind
