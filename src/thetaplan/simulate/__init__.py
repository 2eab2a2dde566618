"""Fly a plan in simulation: trajectories, multirotor dynamics, formation control over an IoT link, metrics."""

from thetaplan.simulate.run import Flight, SimParams, simulate

__all__ = ["Flight", "SimParams", "simulate"]
