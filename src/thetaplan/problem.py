"""A scenario seen by a black-box optimiser: a box of 3v numbers, a fitness and an initial population.

The box holds the v free centroid waypoints in the layout ``[x_1..x_v, y_1..y_v, z_1..z_v]``; it is the scenario's
bounds shrunk by the formation's extent, so every UAV's waypoint stays inside the bounds.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from thetaplan.cost import CostTerms, PathCost
from thetaplan.encoding import particles_to_nodes
from thetaplan.errors import InputError
from thetaplan.kernels.policy import twin
from thetaplan.site.checks import centroid_box
from thetaplan.site.schema import Constraint, Initialisation, Scenario
from thetaplan.spherical import SphericalFrame, flat_ground

INFEASIBLE = 1.0e9  # added to the fitness of colliding paths under "feasibility-first"


def make_cost(scenario: Scenario, settings: Any) -> PathCost:
    """The cost J of ``settings.cost``: the paper's eq. (9) (:class:`PathCost` with the settings' weights, violation
    model, subdivisions and altitude nodes) or the SPSO benchmark's (:class:`thetaplan.cost_spso.SpsoCost`)."""
    if settings.cost == "spso":
        from thetaplan.cost_spso import SpsoCost

        return SpsoCost(scenario)
    return PathCost(scenario, settings.weights, settings.violation, settings.subdivisions,
                    altitude_nodes=settings.altitude_nodes)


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
        self.box_lower = np.repeat(box_low, waypoints)  # (3v,), the waypoints' box
        self.box_upper = np.repeat(box_high, waypoints)
        self.lower, self.upper = self.box_lower, self.box_upper  # the particles' box (a subclass may differ)
        self._to_nodes = twin(particles_to_nodes)

    @property
    def dims(self) -> int:
        return 3 * self.waypoints

    def nodes(self, x: np.ndarray) -> np.ndarray:
        """Particles ``(n, 3v)`` → centroid paths ``(n, v + 2, 3)``."""
        return self._to_nodes(x, self.start, self.target)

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
            return rng.uniform(self.box_lower, self.box_upper, size=(n, self.dims))
        v = self.waypoints
        t = np.arange(1, v + 1) / (v + 1)
        line = self.start[:, None] + (self.target - self.start)[:, None] * t[None, :]  # (3, v)
        span = (self.box_upper - self.box_lower).reshape(3, v)  # (3, v)
        span[2] = self.cost.z_max - self.cost.z_min  # vertical detours scale with the safe band, not the box
        modes = np.arange(1, self.init_modes + 1)
        shapes = np.sin(np.pi * modes[:, None] * t[None, :]) / modes[:, None]  # (M, v)
        amplitude = rng.normal(size=(n, 3, len(modes)))  # (n, 3, M)
        detour = self.init_spread * span * (amplitude @ shapes)  # (n, 3, v)
        jitter = self.init_jitter * span * rng.normal(size=(n, 3, v))
        x = (line + detour + jitter).reshape(n, self.dims)
        return np.clip(x, self.box_lower, self.box_upper)


class SphericalProblem(PathProblem):
    """The same fitness over SPSO's spherical vectors (:mod:`thetaplan.spherical`): particles ``(n, 3v)`` are
    ``[r..., ψ..., φ...]``, decoded relative to the previous node and clipped to the centroid box's x, y and to the
    altitude band ∩ the box's z, heights measured from the band's reference: above the ground
    (``Scenario.ground_height``) for a band given above the ground, else above the datum (flat ground).

    ``init="uniform"`` draws particles uniformly over the spherical box (SPSO's published initialisation);
    ``"line"`` converts the box problem's line paths (:meth:`PathProblem.initial_population`) and clips them to it.
    """

    def __init__(self, scenario: Scenario, cost: PathCost, waypoints: int, paper_angles: bool = True, **kwargs):
        super().__init__(scenario, cost, waypoints, **kwargs)
        box_low, box_high = centroid_box(scenario)
        band = (max(cost.z_min, box_low[2]), min(cost.z_max, box_high[2]))
        above_ground = getattr(scenario.altitude, "reference", "datum") == "ground"  # (the real-sites work)
        ground = scenario.ground_height if above_ground else flat_ground
        self.frame = SphericalFrame(self.start, self.target, box_low[:2], box_high[:2], band, waypoints, ground,
                                    paper_angles)
        self.lower, self.upper = self.frame.bounds()

    def nodes(self, x: np.ndarray) -> np.ndarray:
        """Spherical particles ``(n, 3v)`` → centroid paths ``(n, v + 2, 3)``."""
        return self.frame.to_nodes(x)

    def initial_population(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.init == "uniform":
            return rng.uniform(self.lower, self.upper, size=(n, self.dims))
        paths = particles_to_nodes(super().initial_population(rng, n), self.start, self.target)
        return np.clip(self.frame.to_particles(paths), self.lower, self.upper)
