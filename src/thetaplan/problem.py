"""A scenario seen by a black-box optimiser: a box of 3v numbers, a fitness and an initial population.

The box holds the v free centroid waypoints in the layout ``[x_1..x_v, y_1..y_v, z_1..z_v]``; it is the scenario's
bounds shrunk by the formation's extent, so every UAV's waypoint stays inside the bounds.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from thetaplan.cost import CostTerms, PathCost
from thetaplan.encoding import particles_to_nodes
from thetaplan.errors import InputError
from thetaplan.scenario import Scenario

Initialisation = Literal["line", "uniform"]
Constraint = Literal["penalty", "feasibility-first"]
INFEASIBLE = 1.0e9  # added to the fitness of colliding paths under "feasibility-first"


def centroid_box(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner ``(3,)`` of the region where the centroid keeps every UAV inside the bounds."""
    offsets = scenario.offsets
    if scenario.formation.orientation == "heading":
        horizontal = float(np.max(np.linalg.norm(offsets[:, :2], axis=1)))
        low_off = np.array([-horizontal, -horizontal, offsets[:, 2].min()])
        high_off = np.array([horizontal, horizontal, offsets[:, 2].max()])
    else:
        low_off, high_off = offsets.min(axis=0), offsets.max(axis=0)
    lower = scenario.bounds.lower - low_off
    upper = scenario.bounds.upper - high_off
    for axis, name in enumerate("xyz"):
        if not lower[axis] < upper[axis]:
            raise InputError(
                None, "formation.offsets", f"the formation ({high_off[axis] - low_off[axis]:g} m along {name}) "
                f"does not fit inside bounds.{name}",
            )
    return lower, upper


class PathProblem:
    """Fitness of centroid waypoints for one scenario and cost model."""

    def __init__(
        self,
        scenario: Scenario,
        cost: PathCost,
        waypoints: int,
        init: Initialisation = "line",
        constraint: Constraint = "penalty",
        init_spread: float = 0.15,
    ):
        self.scenario = scenario
        self.cost = cost
        self.waypoints = waypoints
        self.init = init
        self.constraint = constraint
        self.init_spread = init_spread
        self.start, self.target = scenario.start_point, scenario.target_point
        box_low, box_high = centroid_box(scenario)
        self.lower = np.repeat(box_low, waypoints)
        self.upper = np.repeat(box_high, waypoints)

    @property
    def dims(self) -> int:
        return 3 * self.waypoints

    def nodes(self, x: np.ndarray) -> np.ndarray:
        """Particles ``(n, 3v)`` → centroid paths ``(n, v + 2, 3)``."""
        return particles_to_nodes(x, self.start, self.target)

    def terms(self, x: np.ndarray) -> CostTerms:
        """Cost terms of particles ``(n, 3v)``, each ``(n,)``."""
        return self.cost.terms(self.nodes(x))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Fitness of particles ``(n, 3v)`` → ``(n,)``: J, or J plus a large constant for colliding paths."""
        terms = self.terms(x)
        if self.constraint == "penalty":
            return terms.total
        return terms.total + np.where(terms.violation > 0, INFEASIBLE, 0.0)

    def initial_population(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` particles: waypoints along the start–target line with Gaussian offsets (``line``, the paper's step 4)
        or uniform over the box (``uniform``)."""
        if self.init == "uniform":
            return rng.uniform(self.lower, self.upper, size=(n, self.dims))
        t = np.arange(1, self.waypoints + 1) / (self.waypoints + 1)
        line = self.start[:, None] + (self.target - self.start)[:, None] * t[None, :]  # (3, v)
        sigma = self.init_spread * (self.upper - self.lower)
        x = line.reshape(-1) + rng.normal(size=(n, self.dims)) * sigma
        return np.clip(x, self.lower, self.upper)
