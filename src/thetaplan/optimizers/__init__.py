"""Optimisers by name (nevergrad's registry): the planner, the CLI and the benchmarks read :data:`REGISTRY`.

Add an algorithm by subclassing :class:`~thetaplan.optimizers.base.Optimizer` and calling :func:`register`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

from thetaplan.errors import InputError
from thetaplan.optimizers.base import Optimizer, OptimizeResult, Status, iterations_to_converge
from thetaplan.optimizers.swarm import PAPER_THETA_PSO, PSO, PSOParams, ThetaPSO, ThetaPSOParams


@dataclass(frozen=True)
class Algorithm:
    """A registered algorithm: its class, its default hyper-parameters and a one-line description."""

    name: str
    optimizer: type[Optimizer]
    params: Any
    description: str

    def create(self, lower, upper, population, rng, params: Any = None) -> Optimizer:
        """An optimiser over the box ``[lower, upper]`` from ``population`` ``(n, dims)``; ``params`` None: this
        algorithm's registered hyper-parameters (not the class's defaults: ``theta-pso-paper`` is a ThetaPSO)."""
        return self.optimizer(lower, upper, population, rng, self.params if params is None else params)

    def make_params(self, overrides: Mapping[str, Any] | None, field: str = "planner.params") -> Any:
        """The default hyper-parameters with ``overrides`` applied; unknown names raise :class:`InputError`."""
        if not overrides:
            return self.params
        known = {f.name: f for f in dataclasses.fields(self.params)}
        for key, value in overrides.items():
            if key not in known:
                known_names = ", ".join(known)
                raise InputError(None, f"{field}.{key}", f"unknown parameter of {self.name} (known: {known_names})")
            default = getattr(self.params, key)
            if isinstance(default, bool) != isinstance(value, bool):
                raise InputError(None, f"{field}.{key}", f"expected {type(default).__name__}, got {value!r}")
        return dataclasses.replace(self.params, **overrides)


REGISTRY: dict[str, Algorithm] = {}


def register(name: str, optimizer: type[Optimizer], params: Any, description: str) -> None:
    """Make ``optimizer`` available as ``--algorithm name``."""
    REGISTRY[name] = Algorithm(name, optimizer, params, description)


def get_algorithm(name: str) -> Algorithm:
    """The registered algorithm called ``name``; :class:`InputError` naming the known ones otherwise."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise InputError(None, "algorithm", f"unknown algorithm {name!r} (known: {', '.join(REGISTRY)})") from None


register("theta-pso", ThetaPSO, ThetaPSOParams(), "angle-encoded PSO (eq. (5)), per-dimension r1, r2, final polish")
register("theta-pso-paper", ThetaPSO, PAPER_THETA_PSO, "angle-encoded PSO, exactly the paper's update (eq. (5))")
register("pso", PSO, PSOParams(), "conventional PSO on positions (eqs. (3)-(4))")

__all__ = [
    "REGISTRY", "Algorithm", "Optimizer", "OptimizeResult", "Status", "get_algorithm", "iterations_to_converge",
    "register",
]

from thetaplan.optimizers import peers as _peers  # noqa: E402  (registers after REGISTRY exists)

register("cma-es", _peers.CMAES, _peers.CMAESParams(), "CMA-ES (pycma; pip install 'thetaplan[bench]')")
register("de", _peers.DifferentialEvolution, _peers.DEParams(), "differential evolution (scipy), vectorised")
register("pyswarms", _peers.PySwarmsPSO, _peers.PySwarmsParams(),
         "pyswarms GlobalBestPSO (pip install 'thetaplan[bench]')")
