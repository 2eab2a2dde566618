"""The paper's flight figures: 3D flown vs planned paths, altitudes with the band, planned-vs-flown error."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from thetaplan.atomic import write_atomic  # noqa: E402
from thetaplan.plots import east_north, uav_bands  # noqa: E402
from thetaplan.site.units import axis_labels, north_down  # noqa: E402
from thetaplan.simulate.metrics import closest_point_error, equal_time_error, logged  # noqa: E402
from thetaplan.simulate.run import Flight  # noqa: E402
from thetaplan.site.schema import Scenario  # noqa: E402


def _save(fig, path: Path) -> Path:
    written = write_atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight"))
    plt.close(fig)
    return written


def _cylinder(ax, center, radius, top, axes: str, color="0.6"):
    theta = np.linspace(0, 2 * np.pi, 30)
    z = np.array([center[2], top])
    th, zz = np.meshgrid(theta, z)
    e, n = east_north(np.stack([center[0] + radius * np.cos(th), center[1] + radius * np.sin(th)], axis=-1), axes)
    ax.plot_surface(e, n, zz, color=color, alpha=0.25, linewidth=0)


def _enu(points: np.ndarray, axes: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plot coordinates of local points ``(..., 3)``: east, north, up (a right-handed frame, as matplotlib's)."""
    return (*east_north(points, axes), points[..., 2])


def _prism(ax, ring, base, top, axes, color="0.6"):
    e, n = east_north(ring, axes)
    walls = [[(e[i], n[i], base), (e[i - 1], n[i - 1], base), (e[i - 1], n[i - 1], top), (e[i], n[i], top)]
             for i in range(len(ring))]
    ax.add_collection3d(Poly3DCollection(walls, facecolor=color, alpha=0.25, linewidth=0))


def trajectories_3d(flight: Flight, scenario: Scenario, names: list[str]):
    """Planned (dashed) and flown (solid) path of every UAV among the obstacles, east to the right, north ahead."""
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    for c, r, top in zip(scenario.centers, scenario.radii, scenario.tops):
        _cylinder(ax, c, r, top, scenario.axes)
    for prism in scenario.prisms:
        _prism(ax, np.array(prism.polygon, dtype=float), prism.base, prism.top, scenario.axes)
    flown = logged(flight, flight.flown_p)
    for n, name in enumerate(names):
        line, = ax.plot(*_enu(flight.trajectory.nodes[n], scenario.axes), "--", lw=1, label=f"{name} planned")
        ax.plot(*_enu(flown[:, n], scenario.axes), "-", lw=1.5, color=line.get_color(), label=f"{name} flown")
    xlabel, ylabel = axis_labels(scenario)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_zlabel("z — up (m)")
    lower, upper = (np.array(_enu(b, scenario.axes)) for b in (scenario.bounds.lower, scenario.bounds.upper))
    ax.set_xlim(lower[0], upper[0])
    ax.set_ylim(*sorted((lower[1], upper[1]), reverse=north_down(scenario)))
    ax.set_zlim(lower[2], upper[2])
    ax.set_box_aspect(upper - lower)
    ax.set_title(f"{scenario.name}: planned vs flown paths", parse_math=False)  # a "$" in a name is text
    ax.legend(loc="upper left", fontsize=7)
    return fig


def altitudes(flight: Flight, scenario: Scenario, names: list[str]):
    """Altitude of every UAV over time, planned and flown, one panel per UAV with its altitude band (the paper's
    figure, with the UAVs' lines apart: UAVs at the same height would hide each other in one panel)."""
    fig, panels = plt.subplots(len(names), 1, figsize=(9, 1.2 + 1.8 * len(names)), sharex=True, sharey=True,
                               squeeze=False)
    t = logged(flight, flight.times)
    planned, flown = logged(flight, flight.planned_p), logged(flight, flight.flown_p)
    for n, (name, ax, (low, high)) in enumerate(zip(names, panels[:, 0], uav_bands(scenario))):
        ax.axhspan(low, high, color="tab:green", alpha=0.12, label=f"altitude band {low:g}–{high:g} m")
        line, = ax.plot(t, flown[:, n, 2], lw=1.5, color=f"C{n}", label=f"{name} flown")
        ax.plot(t, planned[:, n, 2], "--", lw=1, color="k", label=f"{name} planned")
        ax.set_ylabel(f"{name} z, m")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="best")
    panels[-1, 0].set_xlabel("time, s")
    panels[0, 0].set_title("UAV altitudes")
    return fig


def errors(flight: Flight, scenario: Scenario, names: list[str]):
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
    return fig


FIGURES = {"trajectories.png": trajectories_3d, "altitude.png": altitudes, "error.png": errors}


def write_figures(flight: Flight, scenario: Scenario, names: list[str], out: Path) -> list[Path]:
    """Draw and write every figure of :data:`FIGURES` into ``out``."""
    return [_save(draw(flight, scenario, names), out / name) for name, draw in FIGURES.items()]
