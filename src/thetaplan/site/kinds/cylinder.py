"""The vertical cylinder, the paper's obstacle: a base centre C_k, a radius r_k and an absolute top z_max,k."""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from pydantic import BaseModel

from thetaplan.site.fields import STRICT, Metres, PositiveFloat, Vec3
from thetaplan.site.geometry import axis_distance
from thetaplan.site.kinds.base import ObstacleKind


class Cylinder(BaseModel):
    """A vertical cylinder: ``center`` is the centre of its base C_k, ``height`` its absolute top z_max,k."""

    model_config = STRICT
    center: Vec3
    radius: PositiveFloat
    height: Metres
    name: str | None = None

    @property
    def base(self) -> float:
        """The base's altitude z_k (as a prism's ``base``)."""
        return self.center[2]

    @property
    def top(self) -> float:
        """The absolute top z_max,k (as a prism's ``top``)."""
        return self.height


class CylinderBatch:
    """Cylinders as arrays: centres ``(K, 3)``, radii and tops ``(K,)``."""

    def __init__(self, cylinders: list[Cylinder]):
        self.centers = np.array([c.center for c in cylinders], dtype=float).reshape(-1, 3)
        self.radii = np.array([c.radius for c in cylinders], dtype=float)
        self.tops = np.array([c.height for c in cylinders], dtype=float)

    def clearances(self, a: np.ndarray, b: np.ndarray, inflate: float) -> np.ndarray:
        """The horizontal distance from the axis to the part of the segment between ``base − inflate`` and
        ``top + inflate``, minus the radius (closed form, :mod:`thetaplan.site.geometry`)."""
        return axis_distance(a, b, self.centers, self.centers[:, 2] - inflate, self.tops + inflate) - self.radii

    def contains(self, p: np.ndarray, margin: float) -> np.ndarray:
        horizontal = np.hypot(p[0] - self.centers[:, 0], p[1] - self.centers[:, 1])
        return (horizontal < self.radii + margin) & (p[2] >= self.centers[:, 2] - margin) & (p[2] <= self.tops + margin)

    def footprints(self, inflate: float, quad_segs: int) -> list[shapely.Polygon]:
        return [shapely.Point(c[:2]).buffer(r + inflate, quad_segs=quad_segs) for c, r in zip(self.centers, self.radii)]


class CylinderKind(ObstacleKind):
    tag = "cylinder"
    key = "center"
    form = "a cylinder {center, radius, height}"
    model = Cylinder

    def problem(self, ob: Cylinder, diagonal: float) -> tuple[str, str] | None:
        if ob.height <= ob.center[2]:
            return "height", f"top {ob.height} must be above the base z {ob.center[2]}"
        if ob.radius > diagonal:
            return "radius", (f"radius {ob.radius} m is huge: larger than the whole site (the bounds' horizontal "
                              f"diagonal is {diagonal:.1f} m)")
        return None

    def kernel_shape(self, ob: Cylinder) -> Cylinder:
        return ob

    def batch(self, obstacles: list[Cylinder]) -> CylinderBatch:
        return CylinderBatch(obstacles)

    def circle(self, ob: Cylinder) -> tuple[np.ndarray, float]:
        return np.array(ob.center[:2], dtype=float), ob.radius

    def properties(self, ob: Cylinder) -> dict[str, Any]:
        return {"radius_m": ob.radius}

    def describe(self, ob: Cylinder) -> str:
        return f"radius {ob.radius} m"
