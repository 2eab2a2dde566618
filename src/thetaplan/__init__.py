"""thetaplan: formation path planning for UAVs with angle-encoded particle swarm optimisation (θ-PSO)."""

from thetaplan.errors import InputError
from thetaplan.planner import Plan, PlannerSettings, plan, read_plan
from thetaplan.scenario import Scenario, load_scenario

__version__ = "0.1.0"
__all__ = ["InputError", "Plan", "PlannerSettings", "Scenario", "load_scenario", "plan", "read_plan"]
