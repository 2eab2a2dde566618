"""PNG figures of a plan (matplotlib, object API on the Agg canvas: no pyplot state, no display needed).

Each figure is a function ``plan -> Figure`` in :data:`FIGURES`; :func:`write_figures` writes them all.
Maps are drawn with east to the right and north up, whatever the scenario's ``axes`` or frame (pixel rows, which
run south, grow downwards: :mod:`thetaplan.site.units`). See docs/figures.md.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle
from matplotlib.patches import Polygon as PolygonPatch
from matplotlib.ticker import FuncFormatter, LogLocator
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from thetaplan.atomic import safe_name, write_atomic
from thetaplan.kernels.table import paper_safe_distance, safe_margin
from thetaplan.plans import Plan
from thetaplan.site.kinds import Prism, kind_of
from thetaplan.site.schema import Scenario
from thetaplan.site.units import axis_labels, distance_unit, length_unit, north_down

DPI = 130
UAV_COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
OBSTACLE_COLOUR = "#8c564b"
LOW_OBSTACLE_COLOUR = "#c7b299"  # obstacles whose top is below the altitude band
TERRAIN_COLOURS = "terrain"  # matplotlib: blue (sea level), green, brown, white (high)
LABELLED_OBSTACLES = 60  # the top view writes index and top on each obstacle up to this many


def colour(n: int) -> str:
    return UAV_COLOURS[n % len(UAV_COLOURS)]


def uav_bands(scenario: Scenario) -> np.ndarray:
    """The altitude band ``[z_min, z_max]`` each UAV is held to, ``(N, 2)``: the site's band for every UAV
    (``applies_to: each``, the paper's words), or the centroid's band shifted by the UAV's z offset (``centroid``).
    In z (above the datum) as the figures plot it; a band above ground (``reference: ground``) is drawn as given."""
    band = np.array([[scenario.altitude.min, scenario.altitude.max]])
    if scenario.altitude.applies_to == "centroid":
        return band + scenario.offsets[:, 2:3]
    return np.repeat(band, len(scenario.offsets), axis=0)


def east_north(points: np.ndarray, axes: str) -> tuple[np.ndarray, np.ndarray]:
    """Map coordinates of local points ``(..., ≥2)``: (east, north)."""
    return (points[..., 1], points[..., 0]) if axes == "NEU" else (points[..., 0], points[..., 1])


def paper_safe_radius(scenario: Scenario, z: float) -> np.ndarray:
    """Horizontal radius of the paper's safe zone at altitude ``z`` per obstacle ``(K,)``, NaN where none.

    The paper compares the 3D distance from the base centre C_k with r_s,k = r_Q + r_F + d_s,k (eqs. (12)-(15)), so at
    altitude z the zone's horizontal cut has radius sqrt(r_s,k² − (z − z_k)²).
    """
    reach = paper_safe_distance(scenario, z) ** 2 - (z - scenario.centers[:, 2]) ** 2
    return np.where(reach > 0, np.sqrt(np.maximum(reach, 0.0)), np.nan)


def paper_prism_reach(scenario: Scenario, z: float) -> np.ndarray:
    """How far the paper model's zone reaches out from each prism's footprint at altitude ``z`` ``(K_p,)``, NaN
    where none: d = √(δ² + (z − base)²) < m + |z_c| (docs/model.md) gives δ < √((m + |z_c|)² − (z − base)²)."""
    base = np.array([p.base for p in scenario.prisms])
    top = np.array([p.top for p in scenario.prisms])
    reach = (safe_margin(scenario) + np.abs(np.minimum(z, top) - base)) ** 2 - (z - base) ** 2
    return np.where(reach > 0, np.sqrt(np.maximum(reach, 0.0)), np.nan)


def paper_reach(scenario: Scenario, z: float) -> np.ndarray:
    """Per obstacle ``(K,)``, in the order of ``obstacles``: how far the paper's zone at altitude ``z`` reaches from
    the footprint's centre (cylinders: the zone's radius) or from the footprint (prisms); NaN where none."""
    out = np.empty(len(scenario.obstacles))
    out[scenario.cylinder_ids] = paper_safe_radius(scenario, z)
    out[scenario.prism_ids] = paper_prism_reach(scenario, z)
    return out


def _prism_3d(ax, prism: Prism, axes: str, colour_: str) -> None:
    """A prism's walls and roof on a 3D axes."""
    ring = np.array(prism.polygon, dtype=float)
    e, n = east_north(ring, axes)
    walls = [[(e[i], n[i], prism.base), (e[i - 1], n[i - 1], prism.base), (e[i - 1], n[i - 1], prism.top),
              (e[i], n[i], prism.top)] for i in range(len(ring))]
    roof = [list(zip(e, n, np.full(len(e), prism.top)))]
    ax.add_collection3d(Poly3DCollection(walls + roof, facecolor=colour_, edgecolor="k", linewidth=0.3, alpha=0.45))


def _footprint_patch(ob, outline, grow: float, axes: str, **style):
    """A map patch of an obstacle's footprint grown by ``grow`` metres (``outline``: its shapely footprint; a disc
    is drawn as a circle)."""
    circle = kind_of(ob).circle(ob)
    if circle:
        return Circle(east_north(circle[0], axes), circle[1] + grow, **style)
    shape = outline.buffer(grow) if grow else outline
    e, n = east_north(np.asarray(shape.exterior.coords), axes)
    return PolygonPatch(np.column_stack([e, n]), closed=True, **style)


def terrain_mesh(scenario: Scenario, samples: int = 90) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The ground over the bounds on a ``samples`` × ``samples`` grid (the DEM downsampled for drawing): map
    coordinates east, north and heights, each ``(samples, samples)``; None on flat ground."""
    if scenario.terrain_grid is None:
        return None
    lo, hi = scenario.bounds.lower, scenario.bounds.upper
    x, y = np.meshgrid(np.linspace(lo[0], hi[0], samples), np.linspace(lo[1], hi[1], samples), indexing="ij")
    xy = np.stack([x, y], axis=-1)
    e, n = east_north(xy, scenario.axes)
    return e, n, scenario.ground_height(xy)


def _ground_along(scenario: Scenario, path: np.ndarray, per_leg: int = 60) -> tuple[np.ndarray, np.ndarray | None]:
    """Distance along ``path`` ``(L, 3)`` densely (``per_leg`` points a leg) and the ground height there; None for
    the ground on flat sites."""
    dense = np.concatenate([np.linspace(a, b, per_leg, endpoint=False) for a, b in zip(path[:-1], path[1:])])
    along = np.interp(np.arange(len(dense)) / per_leg, np.arange(len(path)), distance_along(path))
    return along, (scenario.ground_height(dense[:, :2]) if scenario.terrain is not None else None)


def drawn_top(scenario: Scenario, k: int) -> float:
    """Obstacle k's top as drawn: cut at the bounds' ceiling (threats of unlimited height)."""
    return float(min(scenario.tops[k], scenario.bounds.z[1]))


def distance_along(path: np.ndarray) -> np.ndarray:
    """Cumulative 3D distance at each node of ``path`` ``(L, 3)`` → ``(L,)``, metres."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def _verdict(plan: Plan) -> str:
    if plan.feasible:
        return f"collision-free, clearance {plan.certificate.clearance:.2f} {distance_unit(plan.scenario)}"
    return "NOT collision-free"


def _title(plan: Plan, what: str) -> str:
    return f"{plan.scenario.name}: {what} — {plan.settings.algorithm}, {_verdict(plan)}"


def scene_3d(plan: Plan) -> Figure:
    """The site in 3D: cylinders, the bounds box, every UAV path and the centroid."""
    s = plan.scenario
    fig = Figure(figsize=(10, 7.5), dpi=DPI, layout="constrained")
    ax = fig.add_subplot(projection="3d", computed_zorder=False)  # drawn in order: the paths over the terrain
    theta = np.linspace(0, 2 * np.pi, 40)
    for prism in s.prisms:
        _prism_3d(ax, prism, s.axes, LOW_OBSTACLE_COLOUR if prism.top < s.altitude.min else OBSTACLE_COLOUR)
    ground = terrain_mesh(s)
    if ground is not None:
        ax.plot_surface(*ground, cmap=TERRAIN_COLOURS, alpha=0.55, linewidth=0, rstride=2, cstride=2, shade=True,
                        zorder=0)
    _band_3d(ax, s, ground)
    for k in range(len(s.centers)):
        c, r = s.centers[k], s.radii[k]
        z = np.array([c[2], drawn_top(s, k)])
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
    xlabel, ylabel = axis_labels(s)
    ax.set(xlabel=xlabel, ylabel=ylabel, zlabel="z — altitude (m)", xlim=sorted((lo_e, hi_e)), ylim=sorted((lo_n, hi_n)),
           zlim=s.bounds.z)
    if north_down(s):
        ax.invert_yaxis()
    ax.view_init(elev=28, azim=-65)
    ax.set_title(_title(plan, "3D scene"), parse_math=False)
    ax.legend(loc="upper left", fontsize=8)
    return fig


def band_surfaces(s: Scenario, ground) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The altitude band's floor and ceiling as map surfaces ``(east, north, z)``: flat planes over the bounds, or the
    ground's mesh raised by them for a band above the ground (``ground``: :func:`terrain_mesh`'s)."""
    low, high = s.altitude.min, s.altitude.max
    if ground is not None and s.altitude.reference == "ground":
        e, n, h = ground
        return [(e, n, h + low), (e, n, h + high)]
    (lo_e, lo_n), (hi_e, hi_n) = [east_north(b, s.axes) for b in (s.bounds.lower, s.bounds.upper)]
    e, n = np.meshgrid([lo_e, hi_e], [lo_n, hi_n])
    return [(e, n, np.full_like(e, low)), (e, n, np.full_like(e, high))]


def _band_3d(ax, s: Scenario, ground) -> None:
    """The altitude band's floor and ceiling, faint, under the paths."""
    for e, n, z in band_surfaces(s, ground):
        ax.plot_surface(e, n, z, color="tab:green", alpha=0.08, linewidth=0, shade=False, zorder=1)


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
    paper = paper_reach(s, z_fly) if plan.settings.cost == "paper" else np.full(len(s.obstacles), np.nan)
    lowest = min(float(u.path[:, 2].min()) for u in plan.uavs)
    tops = np.array([ob.top for ob in s.obstacles])
    flown_over = tops + s.formation.uav_radius < lowest  # no UAV comes down to these tops: no horizontal limit
    fig = Figure(figsize=(11, 6.6), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    lo_e, lo_n = east_north(s.bounds.lower, s.axes)
    hi_e, hi_n = east_north(s.bounds.upper, s.axes)
    ax.add_patch(Rectangle((lo_e, lo_n), hi_e - lo_e, hi_n - lo_n, fill=False, color="0.5", label="bounds"))
    outlines = s.footprints()
    labelled = len(s.obstacles) <= LABELLED_OBSTACLES
    ground = terrain_mesh(s, samples=300)
    if ground is not None:
        shaded = ax.contourf(*ground, levels=20, cmap=TERRAIN_COLOURS, alpha=0.6)
        fig.colorbar(shaded, ax=ax, shrink=0.7, label="ground height (m)")
    for k, ob in enumerate(s.obstacles):
        low = ob.top < s.altitude.min
        ax.add_patch(_footprint_patch(ob, outlines[k], 0.0, s.axes, color=LOW_OBSTACLE_COLOUR if low else OBSTACLE_COLOUR,
                                      alpha=0.8, label=("obstacle below the band" if low else "obstacle (footprint)")
                                      if k == _first(s, low) else None))
        if not flown_over[k]:
            ax.add_patch(_footprint_patch(ob, outlines[k], safe_margin(s), s.axes, fill=False, linestyle="--", color="k",
                                          linewidth=0.9, label="exact safe zone: footprint + r_Q + r_F"
                                          if k == int(np.argmin(flown_over)) else None))
        if np.isfinite(paper[k]):
            circle = kind_of(ob).circle(ob)
            grow = paper[k] - circle[1] if circle else paper[k]
            ax.add_patch(_footprint_patch(ob, outlines[k], grow, s.axes, fill=False, linestyle=":",
                                          color="tab:purple", linewidth=1.1,
                                          label=f"paper's safe zone (r_s) at z = {z_fly:.1f} m"
                                          if k == _first_finite(paper) else None))
        if labelled:
            circle = kind_of(ob).circle(ob)
            spot = circle[0] if circle else outlines[k].representative_point().coords[0]
            ce, cn = east_north(np.array(spot), s.axes)
            top = f"{ob.top:g} m" if ob.top <= s.bounds.z[1] else "∞"
            ax.annotate(f"{k}\n{top}", (ce, cn), ha="center", va="center", fontsize=7,
                        color="k" if low else "white")
    for i, u in enumerate(plan.uavs):
        e, n = east_north(u.path, s.axes)
        ax.plot(e, n, "-o", color=colour(i), markersize=3, linewidth=1.6, label=u.name)
    e, n = east_north(plan.centroid, s.axes)
    ax.plot(e, n, "--", color="k", linewidth=1.2, label="centroid")
    for point, marker, label in ((s.start_point, "^", "start"), (s.target_point, "*", "target")):
        pe, pn = east_north(point, s.axes)
        ax.plot([pe], [pn], marker, color="k", markersize=10, label=label)
    xlabel, ylabel = axis_labels(s)
    pad = 5.0
    ax.set(xlabel=xlabel, ylabel=ylabel, aspect="equal", xlim=(lo_e - pad, hi_e + pad), ylim=(lo_n - pad, hi_n + pad))
    if north_down(s):
        ax.invert_yaxis()
    ax.set_title(_title(plan, "top view"), parse_math=False)
    fig.legend(loc="outside right center", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _first(s: Scenario, low: bool) -> int:
    return next((k for k, ob in enumerate(s.obstacles) if (ob.top < s.altitude.min) == low), -1)


def _first_finite(values: np.ndarray) -> int:
    return int(np.flatnonzero(np.isfinite(values))[0])


def altitude_profile(plan: Plan) -> Figure:
    """Altitude of every UAV against distance along its path, one panel per UAV (so that UAVs at the same height
    do not hide each other) with its altitude band and the centroid for reference."""
    s = plan.scenario
    fig = Figure(figsize=(10, 1.5 + 1.9 * len(plan.uavs)), dpi=DPI, layout="constrained")
    panels = fig.subplots(len(plan.uavs), 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    d_max = max(distance_along(u.path)[-1] for u in plan.uavs)
    datum = "the DEM's datum" if s.terrain is not None else "the origin"
    for i, (u, ax, (low, high)) in enumerate(zip(plan.uavs, panels, uav_bands(s))):
        along, ground = _ground_along(s, u.path)
        if ground is not None:
            ax.fill_between(along, ground, color="0.55", alpha=0.6, label="ground")
        if ground is not None and s.altitude.reference == "ground":
            ax.fill_between(along, ground + low, ground + high, color="tab:green", alpha=0.12,
                            label=f"altitude band {low:g}–{high:g} m above the ground")
        else:
            ax.axhspan(low, high, color="tab:green", alpha=0.12, label=f"altitude band {low:g}–{high:g} m")
        ax.plot(distance_along(plan.centroid), plan.centroid[:, 2], "--", color="0.5", linewidth=1, label="centroid")
        ax.plot(distance_along(u.path), u.path[:, 2], "-o", color=colour(i), markersize=3, linewidth=1.6, label=u.name)
        ax.set(ylabel=f"{u.name} z (m)", xlim=(0, d_max))
        ax.legend(loc="best", fontsize=7, ncol=3)
        ax.grid(alpha=0.3)
    panels[-1].set_xlabel(f"distance along path (m); z = altitude above {datum}")
    panels[0].set_title(_title(plan, "altitude profile"), parse_math=False)
    return fig


def cost_label(plan: Plan) -> str:
    """What the convergence axis measures: the cost the plan was optimised for, in the site's units."""
    if plan.settings.cost == "spso":
        return "best cost J (SPSO cost 5·J1 + J2 + 10·J3 + J4)"
    return f"best cost J (length {length_unit(plan.scenario)} + penalties)"


def convergence(plan: Plan) -> Figure:
    """Best cost J per iteration on a logarithmic axis (collision penalties early on, metres at the end)."""
    fig = Figure(figsize=(8, 4.5), dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    history = plan.history
    iterations = np.arange(1, len(history) + 1)
    ax.plot(iterations, history, color="tab:blue", linewidth=1.6, label="best cost J")
    if np.any(np.isfinite(history) & (history > 0)):
        ax.set_yscale("log")
        plain = FuncFormatter(lambda value, _: f"{value:g}")
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_locator(LogLocator(subs=(2, 3, 5)))
        ax.yaxis.set_minor_formatter(plain)
    if len(history):
        k = plan.iterations_to_converge
        ax.axvline(k, color="0.4", linestyle=":", label=f"within 0.1 % of the final best (iteration {k})")
    ax.set(xlabel="iteration", ylabel=cost_label(plan), xlim=(1, max(len(history), 2)))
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
