"""Formation control (paper eqs. (20)-(22)): each UAV estimates the formation from what it has heard and corrects its slot.

UAV i knows the last received state of every neighbour j (its GPS-derived position and velocity, extrapolated by
the velocity over the state's age) and its own estimate. From these points it fits the formation as a rigid body
— the origin P̂_F and rotation R̂_OF that best place the offsets ΔT_j on the points (weighted Procrustes, the
paper's "inverse kinematics") — and takes its own slot P̂_F + R̂_OF ΔT_i as its desired position P_{i,d}:

* eq. (20): e_i = P_{i,d} − P_i (inertial frame);
* eq. (21): e_iF = R_FO e_i with R_FO = R̂_OFᵀ;
* eq. (22): T_i = T*_F + ΔT_i', the correction in the formation frame, ΔT_i' = R_OF,ref (ΔT_i + K_F e_iF),
  is added to the UAV's own reference (K_F: a gain per formation axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FormationControlParams:
    """Formation keeping and the integral part of the tracking loop."""

    gain: tuple[float, float, float] = (0.5, 0.5, 0.5)  # K_F, per formation-frame axis (x_F, y_F, z_F)
    rate: float = 50.0  # Hz, how often the onboard computer updates the correction
    integral_gain: tuple[float, float, float] = (1.0, 1.0, 1.5)  # k_i of the tracking loop, 1/s³
    integral_limit: float = 2.0  # m/s², largest integral acceleration


def fit_formation(
    points: np.ndarray, weights: np.ndarray, offsets: np.ndarray, prior: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Origin ``(B, 3)`` and rotation R_OF ``(B, 3, 3)`` that best map ``offsets (N, 3)`` onto ``points (B, N, 3)``.

    Weighted least squares over the points with ``weights (B, N)`` (0: not known). Directions the points do not
    fix (fewer than three non-collinear points) take the ``prior (3, 3)`` rotation.
    """
    total = weights.sum(axis=1, keepdims=True)  # (B, 1)
    q_bar = np.einsum("bn,bni->bi", weights, points) / total
    d_bar = weights @ offsets / total  # (B, 3)
    q = points - q_bar[:, None, :]
    d = offsets[None, :, :] - d_bar[:, None, :]
    h = np.einsum("bn,bni,bnj->bij", weights, q, d)
    spread = np.einsum("bn,bnj,bnj->b", weights, d, d)
    h += 1e-6 * spread[:, None, None] * prior
    u, _, vt = np.linalg.svd(h)
    flip = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= flip[:, None]
    rot = u @ vt
    return q_bar - np.einsum("bij,bj->bi", rot, d_bar), rot


def formation_errors(own: np.ndarray, origin: np.ndarray, rot: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """eqs. (20)-(21): each UAV's slot error in its estimated formation frame, ``(N, 3)``."""
    slot = origin + np.einsum("nij,nj->ni", rot, offsets)
    error = slot - own  # eq. (20), inertial frame
    return np.einsum("nji,nj->ni", rot, error)  # eq. (21), R_FO = R_OFᵀ


def formation_correction(
    params: FormationControlParams, points: np.ndarray, weights: np.ndarray, offsets: np.ndarray,
    planned: np.ndarray,
) -> np.ndarray:
    """Inertial correction ``(N, 3)`` of each UAV's reference (eq. (22)) from what it knows.

    ``points (N, N, 3)``: UAV i's view of every UAV j (its own estimate on the diagonal); ``weights (N, N)``;
    ``planned (3, 3)``: the planned formation rotation R_OF,ref at this time. A UAV that knows no neighbour
    does not correct.
    """
    own = points[np.arange(len(points)), np.arange(len(points))]
    origin, rot = fit_formation(points, weights, offsets, planned)
    e_f = formation_errors(own, origin, rot, offsets)
    knows = (weights > 0).sum(axis=1) >= 2
    return (e_f * np.asarray(params.gain)) @ planned.T * knows[:, None]
