"""What a plan or a simulation will cost before it starts: memory (refused above a limit) and time (announced).

The estimates are rough models with constants measured on the development machine (2 shared Xeon cores, numba
kernel; docs/errors.md, "Unbounded work"): memory within about a factor 2, time within about a factor 3. They exist
to refuse a run that cannot fit (a 10,000 km site simulated at 200 Hz wants tens of GiB) with the number and the
option that lowers it, and to warn before a run of many minutes, not to predict seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thetaplan.errors import InputError

GIB = 2.0**30
DEFAULT_MAX_MEMORY_GIB = 4.0  # refuse a run estimated above this (``--max-memory`` raises it)
ANNOUNCE_S = 60.0  # print the time estimate before starting when it is longer than this

# Measured constants (see the module docstring).
BASE_BYTES = 150 * 2**20  # Python, numpy, numba, the scenario
S_PER_SEGMENT_OBSTACLE = 3e-9  # cost kernel: one subdivided segment against one obstacle (or the band)
S_PER_COORDINATE = 5e-8  # optimiser update per particle and dimension
S_PER_COVARIANCE_ENTRY = 2e-9  # covariance-based steps (polish, CMA-ES): per particle and dims² entry
S_PER_SIM_UAV_STEP = 2e-4  # simulation loop, per UAV and step


@dataclass(frozen=True)
class Estimate:
    """Estimated peak memory and run time of one command, and the options that lower them."""

    what: str  # "the plan", "the simulation"
    bytes: float
    seconds: float
    lowers: str  # the options that reduce it, as a user would type them


def plan_estimate(obstacles: int, particles: int, waypoints: int, iterations: int, subdivisions: int,
                  restarts: int) -> Estimate:
    """A plan of ``restarts`` runs: the swarm's state (particles × 3·waypoints coordinates), the covariance of the
    polish (dims²), the history; time per iteration from the kernel's and the optimiser's work."""
    dims, legs = 3 * waypoints, waypoints + 1
    memory = BASE_BYTES + 8.0 * (20 * particles * dims + 10 * dims**2 + 2 * particles * legs * subdivisions
                                 + 2 * iterations * restarts)
    per_iteration = (S_PER_SEGMENT_OBSTACLE * particles * legs * subdivisions * (obstacles + 1)
                     + S_PER_COORDINATE * particles * dims + S_PER_COVARIANCE_ENTRY * particles * dims**2)
    return Estimate("the plan", memory, per_iteration * iterations * restarts,
                  "--particles, --waypoints, --subdivisions, --iterations or --restarts")


def simulation_estimate(duration_s: float, uavs: int, step_hz: float, rate_hz: float,
                        step_seconds: float = S_PER_SIM_UAV_STEP) -> Estimate:
    """A simulated flight of ``duration_s`` seconds: every per-step array ``(S, N, 3)`` and ``(S, N, N)`` of
    :func:`thetaplan.simulate.run.fly`, and the link's draws (N × N × broadcasts); ``step_seconds`` per UAV and step
    (the engine's)."""
    steps = duration_s * step_hz + 1
    broadcasts = duration_s * rate_hz + 1
    memory = BASE_BYTES + 2.0 * (steps * (uavs * 3 * 8 * 16 + uavs**2 * 8 * 2 + 96) + uavs**2 * broadcasts * 40)
    return Estimate("the simulation", memory, step_seconds * uavs * steps,
                  f"--rate (the flight lasts {duration_s:,.0f} s of simulated time)")


def check(estimate: Estimate, max_memory_gib: float | None, option: str = "max_memory") -> None:
    """Refuse ``estimate`` if its memory exceeds ``max_memory_gib`` (None: :data:`DEFAULT_MAX_MEMORY_GIB`)."""
    limit = DEFAULT_MAX_MEMORY_GIB if max_memory_gib is None else max_memory_gib
    if not (np.isfinite(limit) and limit > 0):
        raise InputError.for_argument(option, f"must be a positive number of GiB (got {limit})")
    if estimate.bytes > limit * GIB:
        raise InputError.for_argument(option, f"{estimate.what} would need about {estimate.bytes / GIB:,.1f} GiB of memory, "
                         f"more than the limit of {limit:g} GiB: lower {estimate.lowers}, or raise {option}")


def describe_time(seconds: float) -> str:
    """``seconds`` in the unit a person reads: ``40 s``, ``12 min``, ``3.5 h``, ``2.1 days``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:,.1f} days"
