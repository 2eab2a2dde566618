"""How well a flight went: tracking, formation shape, separation, obstacle clearance (exact), arrival, link."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from thetaplan.arrays import sorted_unique
from thetaplan.simulate.run import Flight
from thetaplan.simulate.trajectory import CLIMBING, FORMATION_PHASES
from thetaplan.site.schema import Scenario
from thetaplan.site.validity import clearances


LANDED_WITHIN = 0.5  # m: a UAV has landed if it ends this close (in height) to its mission's touchdown point


def logged(flight: Flight, array: np.ndarray) -> np.ndarray:
    """``array`` along the steps at the log rate, the last step always included."""
    idx = sorted_unique(np.append(np.arange(0, len(flight.times), flight.log_every), len(flight.times) - 1))
    return array[idx]


def pair_distances(positions: np.ndarray) -> np.ndarray:
    """Distances of every UAV pair i < j: ``(..., N, 3)`` → ``(..., N (N − 1) / 2)``."""
    i, j = np.triu_indices(positions.shape[-2], 1)
    return np.linalg.norm(positions[..., i, :] - positions[..., j, :], axis=-1)


def equal_time_error(flight: Flight) -> np.ndarray:
    """‖flown − planned‖ at the same time, ``(S, N)``."""
    return np.linalg.norm(flight.flown_p - flight.planned_p, axis=2)


def closest_point_error(flight: Flight) -> tuple[np.ndarray, np.ndarray]:
    """The paper's error: for each logged planned point (airborne), the distance to the closest flown point.

    Returns the times ``(T,)`` of the planned points and the errors ``(T, N)``.
    """
    airborne = flight.phase >= CLIMBING
    times = logged(flight, flight.times)[logged(flight, airborne)]
    planned = logged(flight, flight.planned_p)[logged(flight, airborne)]
    flown = flight.flown_p[airborne]
    errors = np.column_stack([cKDTree(flown[:, n]).query(planned[:, n])[0] for n in range(flown.shape[1])])
    return times, errors


def arrival_times(flight: Flight, radius: float) -> np.ndarray:
    """Time each UAV first comes within ``radius`` of its target after the formation left the first path nodes;
    NaN if it never does. ``(N,)``."""
    traj = flight.trajectory
    on_path = flight.times >= traj.path_start
    near = np.linalg.norm(flight.flown_p - traj.targets[None], axis=2) <= radius  # (S, N)
    near &= on_path[:, None]
    first = np.argmax(near, axis=0)
    return np.where(near.any(axis=0), flight.times[first], np.nan)


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def spacing_rule(scenario: Scenario, mission=None) -> tuple[float, float]:
    """The plan's rule, the one the flight is held to: the clearance to every obstacle and the distance between UAVs
    its mission certificate requires (without one, the default :class:`~thetaplan.mission.MissionSpec`'s), m."""
    if mission is not None:
        return mission.required_clearance, mission.required_separation
    from thetaplan.mission import MissionSpec

    spec = MissionSpec()
    return scenario.formation.uav_radius + spec.margin, 2 * scenario.formation.uav_radius + spec.separation_margin


def flight_clock(flight: Flight) -> tuple[float, float]:
    """The mission clock (the plan's): the time the take-off starts, s of the flight log, and the flight time, s
    from that take-off to the last landing of the references."""
    traj = flight.trajectory
    return traj.hold, traj.mission_end - traj.hold


def flight_metrics(flight: Flight, scenario: Scenario, names: list[str], mission=None) -> dict[str, Any]:
    """All metrics of ``flight`` over ``scenario`` (the metrics.json content); with the plan's ``mission``
    certificate, what it certified next to what was flown (``planned_mission``). Times are on the mission clock
    (:func:`flight_clock`); the flight is held to the plan's spacing rule (:func:`spacing_rule`). One UAV has no
    pairs: the pair metrics are None."""
    r = scenario.formation.uav_radius
    need_clearance, need_separation = spacing_rule(scenario, mission)
    takeoff, flight_time = flight_clock(flight)
    airborne = flight.phase >= CLIMBING
    err = equal_time_error(flight)[airborne]
    _, closest = closest_point_error(flight)
    formation = np.isin(flight.phase, FORMATION_PHASES)
    shape = np.abs(pair_distances(flight.flown_p[formation]) - pair_distances(flight.offsets))
    pairs = pair_distances(flight.flown_p)
    separation = float(pairs.min()) if pairs.size else None
    polylines = logged(flight, flight.flown_p).transpose(1, 0, 2)  # (N, T, 3)
    clearance = clearances(polylines, scenario).min(axis=(1, 2))  # (N,)
    lower, upper = scenario.bounds.lower, scenario.bounds.upper
    in_bounds = bool(np.all((flight.flown_p >= lower - 1e-9) & (flight.flown_p <= upper + 1e-9)))
    arrival = arrival_times(flight, flight.params.arrival_radius) - takeoff
    distance = np.linalg.norm(np.diff(flight.flown_p, axis=0), axis=2).sum(axis=0)
    collision_free = bool(clearance.min() >= need_clearance and (separation is None or separation >= need_separation))
    completed = bool(np.all(np.isfinite(arrival)))
    uavs = [
        {
            "name": names[n],
            "rms_tracking_error": float(np.sqrt(np.mean(err[:, n] ** 2))),
            "max_tracking_error": float(err[:, n].max()),
            "rms_closest_point_error": float(np.sqrt(np.mean(closest[:, n] ** 2))),
            "max_closest_point_error": float(closest[:, n].max()),
            "min_obstacle_clearance": _finite(clearance[n]),
            "arrival_time": _finite(arrival[n]),
            "distance": float(distance[n]),
        }
        for n in range(len(names))
    ]
    link = flight.link
    return {
        "engine": flight.params.engine,
        "seed": flight.params.seed,
        "uavs": uavs,
        "max_rms_tracking_error": max(u["rms_tracking_error"] for u in uavs),
        "formation_shape_error_max": float(shape.max()) if shape.size else None,
        "formation_shape_error_rms": float(np.sqrt(np.mean(shape**2))) if shape.size else None,
        "min_inter_uav_distance": separation,
        "min_obstacle_clearance": _finite(clearance.min()),
        "uav_radius": r,
        "required_clearance": need_clearance,
        "required_separation": need_separation if len(names) > 1 else None,
        "collision_free": collision_free,
        "in_bounds": in_bounds,
        "completed": completed,
        "arrival_time_spread": float(np.ptp(arrival)) if completed else None,
        "planned_arrival_time": flight.trajectory.arrival - takeoff,
        "landed": bool(np.all(np.abs(flight.flown_p[-1, :, 2] - flight.planned_p[-1, :, 2]) < LANDED_WITHIN)),
        "flight_time": flight_time if completed else None,
        "planned_flight_time": None if mission is None else max(mission.durations),
        "link": {
            "messages_sent": link.sent,
            "messages_delivered": link.delivered,
            "loss_rate": link.loss_rate,
            "mean_delay_s": float(link.delays.mean()) if link.delays.size else None,
            "mean_state_age_s": _finite(flight.neighbour_age),
            "neighbour_error_rms": _finite(flight.neighbour_error),
        },
        "planned_mission": None if mission is None else {
            "end": mission.spec.end,
            "min_separation": _finite(mission.separation.distance) if len(names) > 1 else None,
            "min_obstacle_clearance": _finite(mission.clearance), "certified": mission.feasible,
        },
        "elapsed_s": flight.elapsed_s,
        "params": dataclasses.asdict(flight.params),
    }
