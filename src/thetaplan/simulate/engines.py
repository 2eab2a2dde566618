"""Vehicle engines by name. An engine advances N UAVs: ``step(ref_p, ref_v, acc_ff, est_p, est_v, wind)``.

Every engine is built as ``factory(vehicle, gains, positions (N, 3), dt)`` and exposes the true state ``p, v``
``(N, 3)``. ``builtin`` is the fast vectorised model of :mod:`thetaplan.simulate.dynamics`; ``rotorpy`` wraps the
rotorpy simulator (extra ``thetaplan[sim]``) and is imported only when asked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from thetaplan.errors import InputError
from thetaplan.estimate import S_PER_SIM_UAV_STEP


@dataclass(frozen=True)
class EngineSpec:
    name: str
    factory: Callable  # (vehicle, gains, positions, dt) -> engine
    description: str
    step_seconds: float  # wall time per UAV and step, measured (the time estimate: thetaplan.estimate)


ENGINES: dict[str, EngineSpec] = {}


def register_engine(name: str, factory: Callable, description: str, step_seconds: float) -> None:
    ENGINES[name] = EngineSpec(name, factory, description, step_seconds)


def get_engine(name: str) -> EngineSpec:
    """The engine called ``name``; :class:`InputError` naming the known ones otherwise."""
    if name not in ENGINES:
        raise InputError.for_argument("engine", f"unknown engine {name!r} (known: {', '.join(ENGINES)})")
    return ENGINES[name]


def _builtin(*args):
    from thetaplan.simulate.dynamics import BuiltinEngine

    return BuiltinEngine(*args)


def _rotorpy(*args):
    from thetaplan.simulate.rotorpy_engine import RotorpyEngine

    return RotorpyEngine(*args)


# Step times per UAV: docs/simulation.md, "Speed" (builtin 0.2-0.25 ms a step for 3 UAVs with the loop around it,
# rotorpy 6-12 ms for 3 UAVs, i.e. 30-50 times more).
register_engine("builtin", _builtin, "vectorised rigid-body multirotors with PD position loop (fast, default)",
                S_PER_SIM_UAV_STEP)
register_engine("rotorpy", _rotorpy, "rotorpy Multirotor + SE3Control per UAV (needs thetaplan[sim]; ~2 ms a step)",
                3e-3)
