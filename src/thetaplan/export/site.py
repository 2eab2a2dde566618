"""Site geometry in local metres for the map formats: the bounds ring, obstacle circles and prism footprints."""

from __future__ import annotations

import numpy as np

from thetaplan.site.kinds import kind_of
from thetaplan.site.schema import Scenario

CIRCLE_VERTICES = 48


def _counter_clockwise(ring: np.ndarray, axes: str) -> np.ndarray:
    """Orient a closed ring ``(M, 3)`` counter-clockwise as seen on a map (east right, north up)."""
    east, north = (ring[:, 1], ring[:, 0]) if axes == "NEU" else (ring[:, 0], ring[:, 1])
    area2 = float(np.sum(east[:-1] * north[1:] - east[1:] * north[:-1]))
    return ring if area2 > 0 else ring[::-1]


def bounds_ring(scenario: Scenario, z: float = 0.0) -> np.ndarray:
    """The operation space's outline at altitude ``z``, closed (first = last), counter-clockwise: ``(5, 3)``."""
    (x0, y0, _), (x1, y1, _) = scenario.bounds.lower, scenario.bounds.upper
    ring = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z], [x0, y0, z]], dtype=float)
    return _counter_clockwise(ring, scenario.axes)


def circle_ring(center: np.ndarray, radius: float, z: float, axes: str, vertices: int = CIRCLE_VERTICES) -> np.ndarray:
    """A closed counter-clockwise polygon approximating a circle at altitude ``z``: ``(vertices + 1, 3)``."""
    t = np.linspace(0.0, 2 * np.pi, vertices + 1)
    ring = np.stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t), np.full_like(t, z)], axis=1)
    ring[-1] = ring[0]
    return _counter_clockwise(ring, axes)


def obstacle_rings(scenario: Scenario, k: int, z: float) -> list[np.ndarray]:
    """Obstacle ``k``'s footprint at altitude ``z`` as closed rings ``(M, 3)``: the exterior counter-clockwise on
    the map, then a prism's holes clockwise (a cylinder: its circle, :data:`CIRCLE_VERTICES` sides)."""
    ob = scenario.obstacles[k]
    circle = kind_of(ob).circle(ob)
    if circle:
        return [circle_ring(circle[0], circle[1], z, scenario.axes)]
    polygon = scenario.footprints()[k]
    rings = [np.c_[np.asarray(r.coords), np.full(len(r.coords), z)] for r in (polygon.exterior, *polygon.interiors)]
    outer = _counter_clockwise(rings[0], scenario.axes)
    return [outer] + [_counter_clockwise(r, scenario.axes)[::-1] for r in rings[1:]]
