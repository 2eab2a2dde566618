"""A made-up obstacle kind, a sphere, written as a new kind would be: one module and one registration
(tests/test_obstacle_kinds.py registers it and follows it through the kernels, the certificate, the bound, the
plots and the geofence)."""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from pydantic import BaseModel

from thetaplan.site.fields import STRICT, PositiveFloat, Vec3
from thetaplan.site.kinds import Cylinder, ObstacleKind


class Sphere(BaseModel):
    """A ball: centre ``sphere`` (local metres), ``radius`` metres."""

    model_config = STRICT
    sphere: Vec3
    radius: PositiveFloat
    name: str | None = None

    @property
    def base(self) -> float:
        return self.sphere[2] - self.radius

    @property
    def top(self) -> float:
        return self.sphere[2] + self.radius


class SphereBatch:
    def __init__(self, spheres: list[Sphere]):
        self.centres = np.array([s.sphere for s in spheres], dtype=float).reshape(-1, 3)
        self.radii = np.array([s.radius for s in spheres], dtype=float)

    def clearances(self, a: np.ndarray, b: np.ndarray, inflate: float) -> np.ndarray:
        """3-D distance from each segment to each centre, minus the radius: ``(..., K)``."""
        a, b = a[..., None, :], b[..., None, :]
        d = b - a
        dd = np.sum(d * d, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip(np.where(dd > 0, np.sum((self.centres - a) * d, axis=-1) / dd, 0.0), 0.0, 1.0)
        closest = a + t[..., None] * d
        return np.linalg.norm(closest - self.centres, axis=-1) - self.radii

    def contains(self, p: np.ndarray, margin: float) -> np.ndarray:
        return np.linalg.norm(p - self.centres, axis=1) < self.radii + margin

    def footprints(self, inflate: float, quad_segs: int) -> list[shapely.Polygon]:
        return [shapely.Point(c[:2]).buffer(r + inflate, quad_segs=quad_segs) for c, r in zip(self.centres, self.radii)]


class SphereKind(ObstacleKind):
    tag = "sphere"
    key = "sphere"
    form = "a sphere {sphere: [x, y, z], radius}"
    model = Sphere

    def kernel_shape(self, ob: Sphere) -> Cylinder:
        """The circumscribed cylinder: the cost kernels see the ball as the cylinder that holds it."""
        x, y, z = ob.sphere
        return Cylinder(center=[x, y, z - ob.radius], radius=ob.radius, height=z + ob.radius, name=ob.name)

    def batch(self, obstacles: list[Sphere]) -> SphereBatch:
        return SphereBatch(obstacles)

    def circle(self, ob: Sphere) -> tuple[np.ndarray, float]:
        return np.array(ob.sphere[:2], dtype=float), ob.radius

    def properties(self, ob: Sphere) -> dict[str, Any]:
        return {"shape": "sphere", "radius_m": ob.radius}
