"""The angle encoding of θ-PSO (paper eq. (5)) and the particle layout of a path (paper eqs. (6)-(8)).

A particle is a vector of 3v numbers, ``[x_1..x_v, y_1..y_v, z_1..z_v]``: the coordinates of the v free
waypoints between the fixed start and target.
"""

from __future__ import annotations

import numpy as np

HALF_PI = np.pi / 2


def decode(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Phase angles θ ∈ [-π/2, π/2] to positions: x = ½[(x_max − x_min) sin θ + x_max + x_min] (eq. (5)).

    ``theta`` has shape ``(..., dims)``; ``lower`` and ``upper`` broadcast against it. The result is clipped to
    the box: at θ = ±π/2 rounding can otherwise land one ulp outside it. (In place on one fresh array: this runs
    once per swarm iteration.)
    """
    return decode_sine(np.sin(theta), lower, upper)


def decode_sine(sine: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """:func:`decode` from sin θ; :func:`thetaplan.kernels.updates_numba.decode_sine` does the same operations,
    fused."""
    x = (upper - lower) * sine
    x += upper
    x += lower
    x *= 0.5
    return np.minimum(np.maximum(x, lower, out=x), upper, out=x)


def encode(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Inverse of :func:`decode`: positions in ``[lower, upper]`` to phase angles in [-π/2, π/2]."""
    s = (2.0 * x - upper - lower) / (upper - lower)
    return np.arcsin(np.clip(s, -1.0, 1.0))


def particles_to_nodes(x: np.ndarray, start: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Particles ``(n, 3v)`` in the layout x..., y..., z... to path nodes ``(n, v + 2, 3)`` with start and target."""
    n, dims = x.shape
    nodes = np.empty((n, dims // 3 + 2, 3))
    nodes[:, 0] = start
    nodes[:, 1:-1] = x.reshape(n, 3, dims // 3).transpose(0, 2, 1)
    nodes[:, -1] = target
    return nodes


def nodes_to_particles(nodes: np.ndarray) -> np.ndarray:
    """Path nodes ``(n, v + 2, 3)`` (start and target included) to particles ``(n, 3v)``."""
    inner = nodes[:, 1:-1, :]
    return inner.transpose(0, 2, 1).reshape(nodes.shape[0], -1)
