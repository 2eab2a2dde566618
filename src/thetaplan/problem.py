"""A scenario seen by a black-box optimiser: a box of 3v numbers, a fitness and an initial population.

The box holds the v free centroid waypoints in the layout ``[x_1..x_v, y_1..y_v, z_1..z_v]``; it is the scenario's
bounds shrunk by the formation's extent, so every UAV's waypoint stays inside the bounds.
"""

from __future__ import annotations

import numpy as np

from thetaplan.cost import CostTerms, PathCost
from thetaplan.encoding import particles_to_nodes
from thetaplan.errors import InputError
from thetaplan.scenario import Constraint, Initialisation, Scenario, centroid_box

INFEASIBLE = 1.0e9  # added to the fitness of colliding paths under "feasibility-first"


class PathProblem:
    """Fitness of centroid waypoints for one scenario and cost model."""

    def __init__(
        self,
        scenario: Scenario,
        cost: PathCost,
        waypoints: int,
        init: Initialisation = "line",
        constraint: Constraint = "penalty",
        init_spread: float = 0.1,
        init_jitter: float = 0.0,
        init_modes: int = 3,
    ):
        self.scenario = scenario
        self.cost = cost
        self.waypoints = waypoints
        self.init = init
        self.constraint = constraint
        self.init_spread = init_spread
        self.init_jitter = init_jitter
        self.init_modes = init_modes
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
        """``n`` particles ``(n, 3v)``: paths from start to target (``line``, the paper's step 4) or waypoints uniform
        over the box (``uniform``).

        A ``line`` path is the start–target line bent by a smooth random detour — per axis, the sum over the first
        ``init_modes`` sine modes sin(mπt) of Gaussian amplitudes with σ = ``init_spread``·range/m — plus
        independent Gaussian jitter of σ = ``init_jitter``·range per waypoint; "range" is the box's along x and y
        and the safe altitude band's along z. Smooth detours give short paths on either side of
        each obstacle; the jitter alone (``init_modes=0``) is the plain "line with random offsets".
        """
        if self.init == "uniform":
            return rng.uniform(self.lower, self.upper, size=(n, self.dims))
        v = self.waypoints
        t = np.arange(1, v + 1) / (v + 1)
        line = self.start[:, None] + (self.target - self.start)[:, None] * t[None, :]  # (3, v)
        span = (self.upper - self.lower).reshape(3, v)  # (3, v)
        span[2] = self.cost.z_max - self.cost.z_min  # vertical detours scale with the safe band, not the box
        modes = np.arange(1, self.init_modes + 1)
        shapes = np.sin(np.pi * modes[:, None] * t[None, :]) / modes[:, None]  # (M, v)
        amplitude = rng.normal(size=(n, 3, len(modes)))  # (n, 3, M)
        detour = self.init_spread * span * (amplitude @ shapes)  # (n, 3, v)
        jitter = self.init_jitter * span * rng.normal(size=(n, 3, v))
        x = (line + detour + jitter).reshape(n, self.dims)
        return np.clip(x, self.lower, self.upper)
