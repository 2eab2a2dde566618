"""thetaplan: formation path planning for UAVs with angle-encoded particle swarm optimisation (θ-PSO)."""

from __future__ import annotations

import importlib
from typing import Any

from thetaplan.version import __version__
__all__ = ["__version__", "InputError", "Plan", "PlannerSettings", "Scenario", "load_scenario", "plan", "read_plan"]

# Imported on first use (PEP 562), so that ``python -m thetaplan`` can handle a Ctrl-C while numpy and numba load.
_HOME = {"InputError": "errors", "Plan": "plans", "PlannerSettings": "planner", "plan": "planner",
         "read_plan": "planner", "Scenario": "site.schema", "load_scenario": "site.load"}


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(f"thetaplan.{_HOME[name]}"), name)
    raise AttributeError(f"module 'thetaplan' has no attribute {name!r}")
