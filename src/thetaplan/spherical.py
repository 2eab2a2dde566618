"""SPSO's spherical-vector encoding of a path (Phung & Ha 2021; facts in ../shared/sites/christmas-island/README.md).

A particle is ``[r_1..r_v, ψ_1..ψ_v, φ_1..φ_v]``: node j is the previous node (the start for j = 1) plus a step of
length r_j, elevation ψ_j and azimuth φ_j. The published bounds are r ∈ [0, 2·|target − start|/v],
ψ ∈ [−π/4, π/4] and φ ∈ [φ0 − π/4, φ0 + π/4] with φ0 = atan2(Δy, Δx) of target − start, and the published
conversion is

    x_j = x_{j−1} + r·cos ψ·sin φ,   y_j = y_{j−1} + r·cos ψ·cos φ,   z_j = z_{j−1} + r·sin ψ,

which measures φ from the y axis although φ0 is measured from the x axis (the two conventions differ; SPSO's site
has Δx ≈ Δy, so it hardly matters there). ``paper_angles=True`` keeps both as published; ``False`` converts with
x ← cos φ, y ← sin φ, consistent with φ0. Heights z are above the ground: each node is clipped to the map and its z
to the band (above ground) right after its conversion, and the next node starts from the clipped one; the absolute
altitude is z plus ``ground(x, y)``. ``ground`` maps ``(..., 2)`` to ``(...)`` (flat ground: zeros).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

Ground = Callable[[np.ndarray], np.ndarray]  # (..., 2) -> (...)
QUARTER_PI = np.pi / 4


def flat_ground(xy: np.ndarray) -> np.ndarray:
    """Height 0 everywhere: ``(..., 2)`` → ``(...)``."""
    return np.zeros(np.shape(xy)[:-1])


@dataclass(frozen=True, eq=False)
class SphericalFrame:
    """What the conversion needs: the ends, the map, the band above ground, the node count and the ground."""

    start: np.ndarray  # (3,), absolute altitude
    target: np.ndarray  # (3,)
    map_lower: np.ndarray  # (2,) x, y
    map_upper: np.ndarray  # (2,)
    band: tuple[float, float]  # z above ground, low and high
    nodes: int  # v, free nodes between start and target
    ground: Ground = flat_ground
    paper_angles: bool = True

    @property
    def azimuth0(self) -> float:
        """φ0 = atan2(Δy, Δx) of target − start."""
        d = self.target - self.start
        return float(np.arctan2(d[1], d[0]))

    def relative_span(self) -> np.ndarray:
        """target − start ``(3,)`` with each end's z above the ground beneath it, as SPSO's code gives them (its
        r_max = 2‖target − start‖ / v is 184.39 on Christmas Island; absolute altitudes would give 184.67)."""
        heights = [float(p[2] - self.ground(p[:2])) for p in (self.start, self.target)]
        return np.array([*(self.target[:2] - self.start[:2]), heights[1] - heights[0]])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corner ``(3v,)`` of the particles' box, in the layout r..., ψ..., φ..."""
        v, phi0 = self.nodes, self.azimuth0
        r_max = 2.0 * float(np.linalg.norm(self.relative_span())) / v
        lower = np.repeat([0.0, -QUARTER_PI, phi0 - QUARTER_PI], v)
        upper = np.repeat([r_max, QUARTER_PI, phi0 + QUARTER_PI], v)
        return lower, upper

    def steps(self, particles: np.ndarray) -> np.ndarray:
        """The Cartesian step (Δx, Δy, Δz) of each node, ``(n, v, 3)``, in this frame's angle convention."""
        r, psi, phi = particles.reshape(len(particles), 3, self.nodes).transpose(1, 0, 2)  # each (n, v)
        horizontal = r * np.cos(psi)
        first, second = (np.sin(phi), np.cos(phi)) if self.paper_angles else (np.cos(phi), np.sin(phi))
        return np.stack([horizontal * first, horizontal * second, r * np.sin(psi)], axis=2)

    def to_nodes(self, particles: np.ndarray) -> np.ndarray:
        """Particles ``(n, 3v)`` to paths ``(n, v + 2, 3)`` (start and target included, absolute altitudes)."""
        n = len(particles)
        origin = np.array([*self.start[:2], self.start[2] - float(self.ground(self.start[:2]))])
        low = np.array([*self.map_lower, self.band[0]])
        high = np.array([*self.map_upper, self.band[1]])
        walk = clipped_walk(np.broadcast_to(origin, (n, 3)), self.steps(particles), low, high)  # z above ground
        out = np.empty((n, self.nodes + 2, 3))
        out[:, 0], out[:, -1] = self.start, self.target
        out[:, 1:-1, :2] = walk[..., :2]
        out[:, 1:-1, 2] = walk[..., 2] + self.ground(walk[..., :2])
        return out

    def to_particles(self, paths: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_nodes` for paths ``(n, v + 2, 3)`` whose steps fit the bounds → particles ``(n, 3v)``
        (azimuths within π of φ0)."""
        agl = paths[..., 2] - self.ground(paths[..., :2])  # (n, v + 2)
        d = np.diff(np.concatenate([paths[:, :-1, :2], agl[:, :-1, None]], axis=2), axis=1)  # (n, v, 3)
        r = np.linalg.norm(d, axis=2)
        psi = np.arcsin(np.divide(d[..., 2], r, out=np.zeros_like(r), where=r > 0))
        phi = np.arctan2(d[..., 0], d[..., 1]) if self.paper_angles else np.arctan2(d[..., 1], d[..., 0])
        phi0 = self.azimuth0
        phi = phi0 + (phi - phi0 + np.pi) % (2 * np.pi) - np.pi
        return np.concatenate([r, psi, phi], axis=1)


def clipped_walk(origin: np.ndarray, steps: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Positions p_j = clip(p_{j−1} + step_j, low, high) from p_0 = ``origin`` ``(n, k)``, ``steps`` ``(n, v, k)`` →
    ``(n, v, k)``. A running sum where no position leaves the box (the same additions in the same order), the
    step-by-step loop only for the walks that do."""
    walk = np.cumsum(np.concatenate([origin[:, None], steps], axis=1), axis=1)[:, 1:]
    leaving = np.flatnonzero(np.any((walk < low) | (walk > high), axis=(1, 2)))
    if leaving.size:
        position = origin[leaving]
        for j in range(steps.shape[1]):
            position = np.minimum(np.maximum(position + steps[leaving, j], low), high)
            walk[leaving, j] = position
    return walk
