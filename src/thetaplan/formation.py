"""The formation as a virtual rigid body (paper section II and eq. (22)): centroid, radius, R_OF, UAV paths."""

from __future__ import annotations

import numpy as np

from thetaplan.names import CRUISE_SPEED  # noqa: F401 (re-exported: the missions and the simulation read it here)
from thetaplan.site.schema import Orientation


def centroid(positions: np.ndarray) -> np.ndarray:
    """P_F = (1/N) Σ P_n (eq. (1)): positions ``(N, ..., 3)`` → ``(..., 3)``."""
    return positions.mean(axis=0)


def formation_radius(offsets: np.ndarray) -> float:
    """r_F = max_n ‖ΔT_n‖ (eq. (14))."""
    return float(np.max(np.linalg.norm(offsets, axis=1)))


def rotation_matrix(roll: np.ndarray | float, pitch: np.ndarray | float, yaw: np.ndarray | float) -> np.ndarray:
    """R_OF(φ, θ, ψ) of eq. (2) (Z-Y-X Euler angles); array angles give shape ``(..., 3, 3)``.

    R_FO = R_OF⁻¹ = R_OFᵀ turns inertial vectors into the formation frame (eq. (21)).
    """
    roll, pitch, yaw = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (roll, pitch, yaw)))
    cf, sf = np.cos(roll), np.sin(roll)
    ct, st = np.cos(pitch), np.sin(pitch)
    cp, sp = np.cos(yaw), np.sin(yaw)
    rows = [
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def headings(nodes: np.ndarray) -> np.ndarray:
    """Horizontal heading ψ of paths at each node ``(..., L, 3)`` → ``(..., L)``: the outgoing leg's, the last node
    the incoming."""
    legs = np.diff(nodes, axis=-2)
    psi = np.arctan2(legs[..., 1], legs[..., 0])
    return np.concatenate([psi, psi[..., -1:]], axis=-1)


def uav_paths(centroid_nodes: np.ndarray, offsets: np.ndarray, orientation: Orientation = "fixed") -> np.ndarray:
    """Individual paths T_n = T*_F + ΔT_n (eq. (22)): centroid ``(..., L, 3)``, offsets ``(N, 3)`` → ``(..., N, L, 3)``.

    ``fixed`` adds the offsets as given (the paper's case). ``heading`` turns them rigidly about the vertical by
    the change of heading since the first leg, so the formation keeps its shape relative to the direction of travel
    and starts exactly as the offsets say.
    """
    if orientation == "fixed":
        return centroid_nodes[..., None, :, :] + offsets[:, None, :]
    psi = headings(centroid_nodes)
    rot = rotation_matrix(0.0, 0.0, psi - psi[..., :1])  # (..., L, 3, 3)
    turned = np.einsum("...lij,nj->...nli", rot, offsets)
    return centroid_nodes[..., None, :, :] + turned
