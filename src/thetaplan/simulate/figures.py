"""The paper's flight figures: 3D flown vs planned paths, altitudes with the band, planned-vs-flown error."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from thetaplan.atomic import write_atomic  # noqa: E402
from thetaplan.scenario import Scenario  # noqa: E402
from thetaplan.simulate.metrics import closest_point_error, equal_time_error, logged  # noqa: E402
from thetaplan.simulate.run import Flight  # noqa: E402


def _save(fig, path: Path) -> Path:
    written = write_atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight"))
    plt.close(fig)
    return written


def _cylinder(ax, center, radius, top, color="0.6"):
    theta = np.linspace(0, 2 * np.pi, 30)
    z = np.array([center[2], top])
    th, zz = np.meshgrid(theta, z)
    ax.plot_surface(center[0] + radius * np.cos(th), center[1] + radius * np.sin(th), zz, color=color, alpha=0.25,
                    linewidth=0)


def trajectories_3d(flight: Flight, scenario: Scenario, names: list[str], path: Path) -> Path:
    """Planned (dashed) and flown (solid) path of every UAV among the obstacles."""
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    for c, r, top in zip(scenario.centers, scenario.radii, scenario.tops):
        _cylinder(ax, c, r, top)
    flown = logged(flight, flight.flown_p)
    for n, name in enumerate(names):
        nodes = flight.trajectory.nodes[n]
        line, = ax.plot(*nodes.T, "--", lw=1, label=f"{name} planned")
        ax.plot(*flown[:, n].T, "-", lw=1.5, color=line.get_color(), label=f"{name} flown")
    ax.set_xlabel(f"x ({'north' if scenario.axes == 'NEU' else 'east'}), m")
    ax.set_ylabel(f"y ({'east' if scenario.axes == 'NEU' else 'north'}), m")
    ax.set_zlabel("z (up), m")
    lower, upper = scenario.bounds.lower, scenario.bounds.upper
    ax.set_xlim(lower[0], upper[0])
    ax.set_ylim(lower[1], upper[1])
    ax.set_zlim(lower[2], upper[2])
    ax.set_box_aspect(upper - lower)
    ax.set_title(f"{scenario.name}: planned vs flown paths", parse_math=False)  # a "$" in a name is text
    ax.legend(loc="upper left", fontsize=7)
    return _save(fig, path)


def altitudes(flight: Flight, scenario: Scenario, names: list[str], path: Path) -> Path:
    """Altitude of every UAV over time, planned and flown, with the safe altitude band (the paper's figure)."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    t = logged(flight, flight.times)
    ax.axhspan(scenario.altitude.min, scenario.altitude.max, color="tab:green", alpha=0.12,
               label=f"altitude band {scenario.altitude.min:g}–{scenario.altitude.max:g} m (centroid)")
    planned, flown = logged(flight, flight.planned_p), logged(flight, flight.flown_p)
    for n, name in enumerate(names):
        line, = ax.plot(t, flown[:, n, 2], lw=1.5, label=f"{name} flown")
        ax.plot(t, planned[:, n, 2], "--", lw=1, color=line.get_color(), label=f"{name} planned")
    ax.set_xlabel("time, s")
    ax.set_ylabel("altitude z, m")
    ax.set_title("UAV altitudes")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, path)


def errors(flight: Flight, names: list[str], path: Path) -> Path:
    """Planned-vs-flown error: closest flown point to each planned point (the paper's), and at equal time."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    t_closest, closest = closest_point_error(flight)
    t = logged(flight, flight.times)
    equal = logged(flight, equal_time_error(flight))
    for n, name in enumerate(names):
        top.plot(t_closest, closest[:, n], lw=1, label=name)
        bottom.plot(t, equal[:, n], lw=1, label=name)
    top.set_ylabel("closest-point error, m")
    top.set_title("Error between planned and flown paths")
    bottom.set_ylabel("equal-time error, m")
    bottom.set_xlabel("time of the planned point, s")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path)


def write_figures(flight: Flight, scenario: Scenario, names: list[str], out: Path) -> list[Path]:
    return [
        trajectories_3d(flight, scenario, names, out / "trajectories.png"),
        altitudes(flight, scenario, names, out / "altitude.png"),
        errors(flight, names, out / "error.png"),
    ]
