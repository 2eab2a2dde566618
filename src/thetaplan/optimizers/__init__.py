"""Optimisers by name (nevergrad's registry): the planner, the CLI and the benchmarks read :data:`REGISTRY`.

Add an algorithm by subclassing :class:`~thetaplan.optimizers.base.Optimizer` and calling :func:`register`.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Any, Literal, Mapping

from thetaplan.errors import InputError
from thetaplan.optimizers.base import Optimizer, OptimizeResult, Status
from thetaplan.optimizers.bees import ABCParams, ArtificialBeeColony
from thetaplan.optimizers.qpso import QPSO, QPSOParams
from thetaplan.optimizers.spso import PAPER_SPSO, SPSO
from thetaplan.optimizers.swarm import PAPER_THETA_PSO, PSO, PSOParams, ThetaPSO, ThetaPSOParams

Encoding = Literal["box", "spherical", "spherical-paper"]
"""What an algorithm's points mean, i.e. which problem the planner builds for it: ``box``, the free waypoints'
coordinates in the centroid box (θ-PSO maps the box to phase angles itself), or SPSO's (r, ψ, φ) per node relative to
the previous one (:mod:`thetaplan.spherical`), ``spherical-paper`` with the published code's two angle conventions,
``spherical`` with one."""

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Algorithm:
    """A registered algorithm: its class, its default hyper-parameters, a one-line description and its encoding."""

    name: str
    optimizer: type[Optimizer]
    params: Any
    description: str
    encoding: Encoding = "box"

    def create(self, lower, upper, population, rng, params: Any = None) -> Optimizer:
        """An optimiser over the box ``[lower, upper]`` from ``population`` ``(n, dims)``; ``params`` None: this
        algorithm's registered hyper-parameters (not the class's defaults: ``theta-pso-paper`` is a ThetaPSO)."""
        return self.optimizer(lower, upper, population, rng, self.params if params is None else params)

    def check_population(self, particles: int, params: Any = None, field: str = "particles") -> None:
        """:class:`InputError` on ``field`` if this algorithm cannot run with ``particles`` (its minimum)."""
        least = self.optimizer.min_population(self.params if params is None else params)
        if particles < least:
            raise InputError(None, field, f"{self.name} needs at least {least} particles (got {particles})")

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
ALIASES: dict[str, tuple[str, str]] = {}  # old name -> (registered name, the note shown once when it is used)
_noted: set[str] = set()


def register(name: str, optimizer: type[Optimizer], params: Any, description: str, encoding: Encoding = "box") -> None:
    """Make ``optimizer`` available as ``--algorithm name``; a name already taken (or an alias) is refused."""
    if name in REGISTRY or name in ALIASES:
        raise ValueError(f"an algorithm named {name!r} is already registered")
    REGISTRY[name] = Algorithm(name, optimizer, params, description, encoding)


def register_alias(alias: str, name: str, note: str) -> None:
    """Let ``alias`` stand for the registered ``name``; ``note`` is logged (as a warning) the first time it is used."""
    if alias in REGISTRY or alias in ALIASES:
        raise ValueError(f"an algorithm named {alias!r} is already registered")
    if name not in REGISTRY:
        raise ValueError(f"no algorithm named {name!r} to alias")
    ALIASES[alias] = (name, note)


def get_algorithm(name: str) -> Algorithm:
    """The registered algorithm called ``name`` (or that ``name`` is an alias of, with its note logged once per
    process); :class:`InputError` naming the known ones otherwise."""
    if name in ALIASES:
        target, note = ALIASES[name]
        if name not in _noted:
            _noted.add(name)
            _log.warning("note: %s", note)
        return REGISTRY[target]
    try:
        return REGISTRY[name]
    except KeyError:
        raise InputError(None, "algorithm", f"unknown algorithm {name!r} (known: {', '.join(REGISTRY)})") from None


DEFAULT_PIPELINE = "theta-pso+cma-polish"
register(DEFAULT_PIPELINE, ThetaPSO, ThetaPSOParams(),
         "pipeline: θ-PSO swarm (eq. (5), per-dimension r1, r2) for 30 % of the iterations, then a CMA-ES polish")
register_alias("theta-pso", DEFAULT_PIPELINE, f"'theta-pso' is now called '{DEFAULT_PIPELINE}' (a θ-PSO swarm, then "
               "a CMA-ES polish for 70 % of the budget); the old name keeps working")
register("theta-pso-paper", ThetaPSO, PAPER_THETA_PSO, "angle-encoded PSO, exactly the paper's update (eq. (5))")
register("pso", PSO, PSOParams(), "conventional PSO on positions (eqs. (3)-(4))")
register("spso-paper", SPSO, PAPER_SPSO, "spherical-vector PSO (Phung & Ha 2021) exactly as published",
         "spherical-paper")
register("spso", SPSO, PAPER_SPSO, "spherical-vector PSO, its azimuth φ measured from the x axis throughout",
         "spherical")
register("qpso", QPSO, QPSOParams(), "quantum-behaved PSO (Sun, Feng & Xu 2004), β 1.0 → 0.5")
register("graph+theta-pso+cma-polish", ThetaPSO, ThetaPSOParams(polish_share=0.9, polish_step=0.01),
         "pipeline: corridor seeds from the visibility graph (the planner's graph stage), a θ-PSO swarm for 10 % of "
         "the iterations, then a finer CMA-ES polish")

__all__ = [
    "ALIASES", "DEFAULT_PIPELINE", "REGISTRY", "Algorithm", "Encoding", "Optimizer", "OptimizeResult", "Status", "get_algorithm",
    "register", "register_alias",
]

from thetaplan.optimizers import peers as _peers  # noqa: E402  (registers after REGISTRY exists)

register("cma-es", _peers.CMAES, _peers.CMAESParams(), "CMA-ES (pycma; pip install 'thetaplan[bench]')")
register("de", _peers.DifferentialEvolution, _peers.DEParams(), "differential evolution (scipy), vectorised")
register("ga", _peers.GeneticAlgorithm, _peers.GAParams(),
         "real-coded GA (pymoo: SBX, polynomial mutation; pip install 'thetaplan[bench]')")
register("abc", ArtificialBeeColony, ABCParams(), "artificial bee colony (Karaboga & Basturk 2007)")
register("pyswarms", _peers.PySwarmsPSO, _peers.PySwarmsParams(),
         "pyswarms GlobalBestPSO (pip install 'thetaplan[bench]')")
