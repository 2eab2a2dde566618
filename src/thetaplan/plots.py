"""PNG figures of a plan (matplotlib, object API on the Agg canvas: no pyplot state, no display needed).

Each figure is a function ``plan -> Figure`` in :data:`FIGURES`; :func:`write_figures` writes them all.
Maps are drawn with east to the right and north up, whatever the scenario's ``axes``. See docs/figures.md.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from thetaplan.atomic import safe_name, write_atomic
from thetaplan.formation import formation_radius
from thetaplan.planner import Plan
from thetaplan.scenario import Scenario

DPI = 130
UAV_COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
UAV_MARKERS = ["o", "s", "^", "D", "v", "P"]
OBSTACLE_COLOUR = "#8c564b"
LOW_OBSTACLE_COLOUR = "#c7b299"  # obstacles whose top is below the altitude band


def colour(n: int) -> str:
    return UAV_COLOURS[n % len(UAV_COLOURS)]


def uav_style(n: int, count: int) -> dict:
    """Line style of UAV ``n`` of ``count``: colour, marker, and widths that shrink so overlapping lines all show."""
    return {"color": colour(n), "marker": UAV_MARKERS[n % len(UAV_MARKERS)], "markersize": 3 + 1.5 * (count - 1 - n),
            "linewidth": 1.2 + 0.9 * (count - 1 - n)}


def east_north(points: np.ndarray, axes: str) -> tuple[np.ndarray, np.ndarray]:
    """Map coordinates of local points ``(..., ≥2)``: (east, north)."""
    return (points[..., 1], points[..., 0]) if axes == "NEU" else (points[..., 0], points[..., 1])


def axis_labels(axes: str) -> tuple[str, str]:
    """Labels of the map's horizontal (east) and vertical (north) axes, naming the local coordinate."""
    return ("y — east (m)", "x — north (m)") if axes == "NEU" else ("x — east (m)", "y — north (m)")


def margin(scenario: Scenario) -> float:
    """r_Q + r_F (eq. 12): what the formation adds to an obstacle's radius."""
    return scenario.formation.uav_radius + formation_radius(scenario.offsets)


def paper_safe_radius(scenario: Scenario, z: float) -> np.ndarray:
    """Horizontal radius of the paper's safe zone at altitude ``z`` per obstacle ``(K,)``, NaN where none.

    The paper compares the 3D distance from the base centre C_k with r_s,k = r_Q + r_F + d_s,k (eqs. 11-14), so at
    altitude z the zone's horizontal cut has radius sqrt(r_s,k² − (z − z_k)²).
    """
    base = scenario.centers[:, 2]
    d_s = np.hypot(scenario.radii, np.minimum(z, scenario.tops) - base)
    r_s = margin(scenario) + d_s
    reach = r_s**2 - (z - base) ** 2
    return np.where(reach > 0, np.sqrt(np.maximum(reach, 0.0)), np.nan)


def distance_along(path: np.ndarray) -> np.ndarray:
    """Cumulative 3D distance at each node of ``path`` ``(L, 3)`` → ``(L,)``, metres."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def _verdict(plan: Plan) -> str:
    if plan.feasible:
        return f"collision-free, clearance {plan.certificate.clearance:.2f} m"
    return "NOT collision-free"


def _title(plan: Plan, what: str) -> str:
    return f"{plan.scenario.name}: {what} — {plan.settings.algorithm}, {_verdict(plan)}"


def scene_3d(plan: Plan) -> Figure:
    """The site in 3D: cylinders, the bounds box, every UAV path and the centroid."""
    s = plan.scenario
    fig = Figure(figsize=(10, 7.5), dpi=DPI, layout="constrained")
    ax = fig.add_subplot(projection="3d")
    theta = np.linspace(0, 2 * np.pi, 40)
    for k in range(len(s.obstacles)):
        c, r = s.centers[k], s.radii[k]
        z = np.array([c[2], s.tops[k]])
        t, zz = np.meshgrid(theta, z)
        e, n = east_north(np.stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)], axis=-1), s.axes)
        low = s.tops[k] < s.altitude.min
        ax.plot_surface(e, n, zz, color=LOW_OBSTACLE_COLOUR if low else OBSTACLE_COLOUR, alpha=0.45, linewidth=0,
                        shade=True)
        ax.plot(e[1], n[1], zz[1], color="k", linewidth=0.6)
    _bounds_box(ax, s)
    for i, u in enumerate(plan.uavs):
        e, n = east_north(u.path, s.axes)
        ax.plot(e, n, u.path[:, 2], "-o", color=colour(i), markersize=2.5, linewidth=1.8, label=u.name)
    e, n = east_north(plan.centroid, s.axes)
    ax.plot(e, n, plan.centroid[:, 2], "--", color="k", linewidth=1.2, label="centroid")
    for point, marker, label in ((s.start_point, "^", "start"), (s.target_point, "*", "target")):
        pe, pn = east_north(point, s.axes)
        ax.scatter([pe], [pn], [point[2]], marker=marker, s=90, color="k", depthshade=False, label=label)
    (lo_e, lo_n), (hi_e, hi_n) = [east_north(b, s.axes) for b in (s.bounds.lower, s.bounds.upper)]
    ax.set_box_aspect((abs(hi_e - lo_e), abs(hi_n - lo_n), (s.bounds.z[1] - s.bounds.z[0]) * 1.5))
    xlabel, ylabel = axis_labels(s.axes)
    ax.set(xlabel=xlabel, ylabel=ylabel, zlabel="z — altitude (m)", xlim=sorted((lo_e, hi_e)), ylim=sorted((lo_n, hi_n)),
           zlim=s.bounds.z)
    ax.view_init(elev=28, azim=-65)
    ax.set_title(_title(plan, "3D scene"), parse_math=False)
    ax.legend(loc="upper left", fontsize=8)
    return fig


def _bounds_box(ax, s: Scenario) -> None:
    lo, hi = s.bounds.lower, s.bounds.upper
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    for a in range(8):
        for b in range(a + 1, 8):
            if np.count_nonzero(corners[a] != corners[b]) == 1:
                e, n = east_north(corners[[a, b]], s.axes)
                ax.plot(e, n, corners[[a, b], 2], color="0.6", linewidth=0.7)


def top_view(plan: Plan) -> Figure:
    """Top view: obstacles, their exact safe radius r_k + r_Q + r_F and the paper's safe zone at flight altitude."""
    s = plan.scenario
    z_fly = float(plan.centroid[1:-1, 2].mean()) if len(plan.centroid) > 2 else float(plan.centroid[:, 2].mean())
    paper = paper_safe_radius(s, z_fly)
    lowest = min(float(u.path[:, 2].min()) for u in plan.uavs)
    flown_over = s.tops + s.formation.uav_radius < lowest  # no UAV comes down to these tops: no horizontal limit
    fig = Figure(figsize=(11, 6.6), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    lo_e, lo_n = east_north(s.bounds.lower, s.axes)
    hi_e, hi_n = east_north(s.bounds.upper, s.axes)
    ax.add_patch(Rectangle((lo_e, lo_n), hi_e - lo_e, hi_n - lo_n, fill=False, color="0.5", label="bounds"))
    for k, ob in enumerate(s.obstacles):
        ce, cn = east_north(s.centers[k], s.axes)
        low = ob.height < s.altitude.min
        ax.add_patch(Circle((ce, cn), ob.radius, color=LOW_OBSTACLE_COLOUR if low else OBSTACLE_COLOUR, alpha=0.8,
                            label=("obstacle below the band" if low else "obstacle (radius r_k)") if k == _first(s, low) else None))
        if not flown_over[k]:
            ax.add_patch(Circle((ce, cn), ob.radius + margin(s), fill=False, linestyle="--", color="k", linewidth=0.9,
                                label="exact safe radius r_k + r_Q + r_F" if k == int(np.argmin(flown_over)) else None))
        if np.isfinite(paper[k]):
            ax.add_patch(Circle((ce, cn), paper[k], fill=False, linestyle=":", color="tab:purple", linewidth=1.1,
                                label=f"paper's safe zone (r_s) at z = {z_fly:.1f} m" if k == _first_finite(paper) else None))
        ax.annotate(f"{k}\n{ob.height:g} m", (ce, cn), ha="center", va="center", fontsize=7,
                    color="k" if low else "white")
    for i, u in enumerate(plan.uavs):
        e, n = east_north(u.path, s.axes)
        ax.plot(e, n, "-o", color=colour(i), markersize=3, linewidth=1.6, label=u.name)
    e, n = east_north(plan.centroid, s.axes)
    ax.plot(e, n, "--", color="k", linewidth=1.2, label="centroid")
    for point, marker, label in ((s.start_point, "^", "start"), (s.target_point, "*", "target")):
        pe, pn = east_north(point, s.axes)
        ax.plot([pe], [pn], marker, color="k", markersize=10, label=label)
    xlabel, ylabel = axis_labels(s.axes)
    pad = 5.0
    ax.set(xlabel=xlabel, ylabel=ylabel, aspect="equal", xlim=(lo_e - pad, hi_e + pad), ylim=(lo_n - pad, hi_n + pad))
    ax.set_title(_title(plan, "top view"), parse_math=False)
    fig.legend(loc="outside right center", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _first(s: Scenario, low: bool) -> int:
    return next(k for k, ob in enumerate(s.obstacles) if (ob.height < s.altitude.min) == low)


def _first_finite(values: np.ndarray) -> int:
    return int(np.flatnonzero(np.isfinite(values))[0])


def altitude_profile(plan: Plan) -> Figure:
    """Altitude of every UAV and the centroid against distance along its path, with the band z_min..z_max."""
    s = plan.scenario
    fig = Figure(figsize=(10, 5), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    d_max = max(distance_along(u.path)[-1] for u in plan.uavs)
    ax.axhspan(s.altitude.min, s.altitude.max, color="tab:green", alpha=0.12,
               label=f"altitude band {s.altitude.min:g}–{s.altitude.max:g} m")
    for i, u in enumerate(plan.uavs):
        ax.plot(distance_along(u.path), u.path[:, 2], label=u.name, **uav_style(i, len(plan.uavs)))
    ax.plot(distance_along(plan.centroid), plan.centroid[:, 2], "--", color="k", label="centroid")
    ax.set(xlabel="distance along path (m)", ylabel="z — altitude above the origin (m)", xlim=(0, d_max))
    ax.set_title(_title(plan, "altitude profile"), parse_math=False)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def convergence(plan: Plan) -> Figure:
    """Best cost J per iteration, log scale when it spans more than two decades."""
    fig = Figure(figsize=(8, 4.5), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    history = plan.history
    iterations = np.arange(1, len(history) + 1)
    ax.plot(iterations, history, color="tab:blue", linewidth=1.6, label="best cost J")
    finite = history[np.isfinite(history) & (history > 0)]
    if len(finite) and finite.max() / finite.min() > 100:
        ax.set_yscale("log")
    if len(history):
        k = plan.iterations_to_converge
        ax.axvline(k, color="0.4", linestyle=":", label=f"within 0.1 % of the final best (iteration {k})")
    ax.set(xlabel="iteration", ylabel="best cost J (length m + penalties)", xlim=(1, max(len(history), 2)))
    ax.set_title(f"{plan.scenario.name}: convergence — {plan.settings.algorithm}, final J = {plan.cost['total']:.2f}",
                 parse_math=False)  # a "$" in a name is text, not mathtext
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return fig


FIGURES: dict[str, Callable[[Plan], Figure]] = {
    "scene3d": scene_3d,
    "top": top_view,
    "altitude": altitude_profile,
    "convergence": convergence,
}


def figure_paths(plan: Plan, out_dir: str | Path) -> dict[str, Path]:
    """Where :func:`write_figures` puts each figure: ``<scenario>-<name>.png`` (the name made file-safe)."""
    return {name: Path(out_dir) / f"{safe_name(plan.scenario.name)}-{name}.png" for name in FIGURES}


def write_figures(plan: Plan, out_dir: str | Path) -> list[Path]:
    """Write every figure of :data:`FIGURES` into ``out_dir`` (see :func:`figure_paths`), atomically."""
    written = []
    for (name, draw), path in zip(FIGURES.items(), figure_paths(plan, out_dir).values()):
        fig = draw(plan)
        written.append(write_atomic(path, lambda tmp, fig=fig: fig.savefig(tmp, format="png", bbox_inches="tight", pad_inches=0.2)))
    return written
