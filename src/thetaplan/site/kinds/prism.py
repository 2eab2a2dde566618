"""The vertical polygon prism (a building): a footprint polygon with holes, from a base altitude to a top."""

from __future__ import annotations


import numpy as np
import shapely
from pydantic import BaseModel

from thetaplan.site.fields import STRICT, Metres, Ring
from thetaplan.site.geometry import z_slab
from thetaplan.site.kinds.base import ObstacleKind
from thetaplan.site.mapfiles import footprint, polygon_problem


class Prism(BaseModel):
    """A vertical polygon prism (a building): footprint ``polygon`` ``[[x, y], ...]`` in local metres (the ring
    closes itself; ``holes`` are inner rings), from altitude ``base`` up to the absolute ``top``."""

    model_config = STRICT
    polygon: Ring
    holes: list[Ring] = []
    base: Metres = 0.0
    top: Metres
    name: str | None = None


def rings(prism: Prism) -> list[np.ndarray]:
    """A prism's rings ``(M, 2)``: the exterior, then the holes."""
    return [np.array(prism.polygon, dtype=float), *(np.array(h, dtype=float) for h in prism.holes)]


class PrismBatch:
    """Prisms with their footprints as shapely polygons (exterior counter-clockwise in local x, y)."""

    def __init__(self, prisms: list[Prism]):
        self.base = np.array([p.base for p in prisms], dtype=float)
        self.top = np.array([p.top for p in prisms], dtype=float)
        self.polygons = [footprint(rings(p)) for p in prisms]

    def clearances(self, a: np.ndarray, b: np.ndarray, inflate: float) -> np.ndarray:
        """The horizontal distance from the footprint to the part of the segment with z in [base − inflate,
        top + inflate], by shapely (0 where it enters): independent of the cost kernels' prism geometry."""
        a, b = a[..., None, :], b[..., None, :]
        t0, t1, hit = z_slab(a, b, self.base - inflate, self.top + inflate)
        lo = a[..., :2] + t0[..., None] * (b - a)[..., :2]
        hi = a[..., :2] + np.maximum(t0, t1)[..., None] * (b - a)[..., :2]
        lines = shapely.linestrings(np.stack([lo, hi], axis=-2).reshape(-1, 2, 2))
        polygons = np.broadcast_to(np.array(self.polygons, dtype=object), hit.shape).reshape(-1)
        distance = shapely.distance(lines, polygons).reshape(hit.shape)
        return np.where(hit, distance, np.inf)

    def contains(self, p: np.ndarray, margin: float) -> np.ndarray:
        if not self.polygons:
            return np.zeros(0, dtype=bool)
        point = shapely.Point(p[:2])
        near = shapely.distance(point, self.polygons) < margin if margin > 0 else shapely.intersects(point, self.polygons)
        return near & (p[2] >= self.base - margin) & (p[2] <= self.top + margin)

    def footprints(self, inflate: float, quad_segs: int) -> list[shapely.Polygon]:
        return [p.buffer(inflate, quad_segs=quad_segs) if inflate else p for p in self.polygons]


class PrismKind(ObstacleKind):
    tag = "prism"
    key = "polygon"
    form = "a prism {polygon: [[x, y], ...], top}"
    model = Prism

    def problem(self, ob: Prism, diagonal: float) -> tuple[str, str] | None:
        bad = polygon_problem(rings(ob))
        return ("polygon", bad) if bad else super().problem(ob, diagonal)

    def kernel_shape(self, ob: Prism) -> Prism:
        return ob

    def batch(self, obstacles: list[Prism]) -> PrismBatch:
        return PrismBatch(obstacles)
