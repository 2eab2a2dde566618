"""The interactive viewer: one self-contained HTML file (plotly, its JavaScript inlined, so it opens offline).

The 3D scene (cylinders and polygon prisms as meshes, bounds box, paths with hover labels in local metres and lat/lon) and an
animation of the formation flying the plan: every UAV moves along its own path at a speed proportional to the
path's length, so all arrive together, as the exported missions fly (docs/export.md).
"""

from __future__ import annotations

import html

from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import shapely

from thetaplan.atomic import write_text_atomic
from thetaplan.plans import Plan
from thetaplan.plots import band_surfaces, distance_along, drawn_top, east_north, terrain_mesh
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.schema import Scenario
from thetaplan.site.units import axis_labels, in_pixels, north_down

FRAMES = 80
CYLINDER_SIDES = 32
# Low to high as matplotlib's "terrain" without its sea blue: green lowland, tan, brown, white summits (plotly's
# "Earth" runs the other way round for heights: brown low, teal high).
TERRAIN_COLOURS = [[0.0, "#2e8b57"], [0.35, "#9acd32"], [0.6, "#d2b48c"], [0.85, "#8b5a2b"], [1.0, "#ffffff"]]
UAV_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]


def positions_at(path: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at ``fractions`` (0..1) of the length of ``path`` ``(L, 3)`` → ``(F, 3)``."""
    s = distance_along(path)
    s = s / s[-1] if s[-1] > 0 else np.linspace(0, 1, len(path))
    return np.stack([np.interp(fractions, s, path[:, i]) for i in range(3)], axis=1)


def _xyz(points: np.ndarray, axes: str) -> dict:
    e, n = east_north(points, axes)
    return {"x": e, "y": n, "z": points[..., 2]}


def _hover(points: np.ndarray, frame: LocalFrame | None, name: str, unit: str = "m") -> list[str]:
    geo = frame.to_geodetic(points) if frame is not None else None
    labels = []
    for i, p in enumerate(points):
        text = f"<b>{name}</b> node {i}<br>x {p[0]:.2f} {unit}, y {p[1]:.2f} {unit}, z {p[2]:.2f} m"
        if geo is not None:
            text += f"<br>lat {geo[i, 0]:.7f}°, lon {geo[i, 1]:.7f}°<br>alt {p[2]:.2f} m above home"
        labels.append(text)
    return labels


def cylinder_mesh(scenario: Scenario, k: int) -> go.Mesh3d:
    """Obstacle ``k`` as a closed mesh: side wall and top cap."""
    c, r, top = scenario.centers[k], scenario.radii[k], drawn_top(scenario, k)
    t = np.linspace(0, 2 * np.pi, CYLINDER_SIDES, endpoint=False)
    ring = np.stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)], axis=1)
    points = np.concatenate([np.c_[ring, np.full(len(t), c[2])], np.c_[ring, np.full(len(t), top)], [[c[0], c[1], top]]])
    m = len(t)
    j = np.arange(m)
    nxt = (j + 1) % m
    tri = np.concatenate([np.c_[j, nxt, j + m], np.c_[nxt, nxt + m, j + m], np.c_[j + m, nxt + m, np.full(m, 2 * m)]])
    low = top < scenario.altitude.min
    xyz = _xyz(points, scenario.axes)
    index = int(scenario.cylinder_ids[k])
    return go.Mesh3d(**xyz, i=tri[:, 0], j=tri[:, 1], k=tri[:, 2], color="#c7b299" if low else "#8c564b",
                     opacity=0.55 if low else 0.75, flatshading=True, name=f"obstacle {index}", showlegend=False,
                     hovertemplate=f"obstacle {index}<br>radius {r:g} m, top {top:g} m<extra></extra>")


def _prism_triangles(polygon: shapely.Polygon, base: float, top: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(V, 3)`` and triangles ``(T, 3)`` of a prism: two per wall edge (every ring), the roof by
    shapely's constrained Delaunay triangulation (concave footprints and holes included)."""
    points, tris = [], []
    for ring in (polygon.exterior, *polygon.interiors):
        xy = np.asarray(ring.coords)[:-1]
        m, start = len(xy), sum(len(p) for p in points)
        points.append(np.r_[np.c_[xy, np.full(m, base)], np.c_[xy, np.full(m, top)]])
        j = np.arange(m)
        nxt = (j + 1) % m
        tris.append(start + np.r_[np.c_[j, nxt, j + m], np.c_[nxt, nxt + m, j + m]])
    for triangle in shapely.get_parts(shapely.constrained_delaunay_triangles(polygon)):
        corners = np.asarray(triangle.exterior.coords)[:3]
        start = sum(len(p) for p in points)
        points.append(np.c_[corners, np.full(3, top)])
        tris.append(start + np.array([[0, 1, 2]]))
    return np.concatenate(points), np.concatenate(tris)


def prisms_mesh(scenario: Scenario) -> go.Mesh3d:
    """Every prism as one mesh (walls and roof), each vertex's hover naming its obstacle and top."""
    points, tris, text, count = [], [], [], 0
    for k, polygon, prism in zip(scenario.prism_ids, scenario.prism_polygons, scenario.prisms):
        p, t = _prism_triangles(polygon, prism.base, prism.top)
        points.append(p)
        tris.append(t + count)
        text += [f"obstacle {k}{f' ({prism.name})' if prism.name else ''}<br>base {prism.base:g} m, top "
                 f"{prism.top:g} m"] * len(p)
        count += len(p)
    points_, tri = np.concatenate(points), np.concatenate(tris)
    return go.Mesh3d(**_xyz(points_, scenario.axes), i=tri[:, 0], j=tri[:, 1], k=tri[:, 2], color="#8c564b",
                     opacity=0.75, flatshading=True, name="prisms", showlegend=False, text=text,
                     hovertemplate="%{text}<extra></extra>")


def _bounds_lines(scenario: Scenario) -> go.Scatter3d:
    lo, hi = scenario.bounds.lower, scenario.bounds.upper
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    segments = [corners[[a, b]] for a in range(8) for b in range(a + 1, 8)
                if np.count_nonzero(corners[a] != corners[b]) == 1]
    pts = np.concatenate([np.vstack([s, [np.nan] * 3]) for s in segments])
    return go.Scatter3d(**_xyz(pts, scenario.axes), mode="lines", line={"color": "#999", "width": 2}, name="bounds",
                        hoverinfo="skip")


def _formation_traces(points: np.ndarray, axes: str) -> tuple[go.Scatter3d, go.Scatter3d]:
    """The UAVs ``(N, 3)`` at one instant: markers and the polygon joining them."""
    ring = np.vstack([points, points[:1]])
    colours = [UAV_COLOURS[n % len(UAV_COLOURS)] for n in range(len(points))]
    markers = go.Scatter3d(**_xyz(points, axes), mode="markers", name="formation",
                           marker={"size": 7, "color": colours, "line": {"color": "black", "width": 1}},
                           hoverinfo="skip")
    shape = go.Scatter3d(**_xyz(ring, axes), mode="lines", line={"color": "black", "width": 3}, showlegend=False,
                         name="formation shape", hoverinfo="skip")
    return markers, shape


def terrain_surface(scenario: Scenario) -> list[go.Surface]:
    """The ground (the DEM downsampled to 120 × 120 over the bounds) as a surface with its colour bar, and the
    altitude band's floor and ceiling, faint; on flat ground only the band."""
    ground = terrain_mesh(scenario, samples=120)
    band = [go.Surface(x=e, y=n, z=z, colorscale=[[0, "#2ca02c"], [1, "#2ca02c"]], opacity=0.12, showscale=False,
                       name="altitude band", showlegend=i == 0, legendgroup="band", hoverinfo="skip")
            for i, (e, n, z) in enumerate(band_surfaces(scenario, ground))]
    if ground is None:
        return band
    e, n, h = ground
    return [go.Surface(x=e, y=n, z=h, colorscale=TERRAIN_COLOURS, opacity=0.85, name="terrain",
                       colorbar={"title": {"text": "ground (m)"}, "len": 0.6, "y": 0.6},
                       hovertemplate="ground %{z:.1f} m<extra></extra>"), *band]


def _frame(scenario: Scenario) -> LocalFrame | None:
    """The geographic frame for the hover labels, None where the site has no place on Earth."""
    if scenario.origin is None or in_pixels(scenario):
        return None
    return LocalFrame.of(scenario)


def figure(plan: Plan) -> go.Figure:
    """The plotly figure of the viewer."""
    s = plan.scenario
    frame = _frame(s)
    unit = "px" if in_pixels(s) else "m"
    traces: list = [cylinder_mesh(s, k) for k in range(len(s.centers))] + [_bounds_lines(s), *terrain_surface(s)]
    if s.prisms:
        traces.insert(0, prisms_mesh(s))
    for n, u in enumerate(plan.uavs):
        traces.append(go.Scatter3d(**_xyz(u.path, s.axes), mode="lines+markers", name=u.name,
                                   line={"color": UAV_COLOURS[n % len(UAV_COLOURS)], "width": 5},
                                   marker={"size": 3}, text=_hover(u.path, frame, u.name, unit), hoverinfo="text"))
    traces.append(go.Scatter3d(**_xyz(plan.centroid, s.axes), mode="lines+markers", name="centroid",
                               line={"color": "black", "width": 3, "dash": "dash"}, marker={"size": 2},
                               text=_hover(plan.centroid, frame, "centroid", unit), hoverinfo="text"))
    fractions = np.linspace(0.0, 1.0, FRAMES + 1)
    fleet = np.stack([positions_at(u.path, fractions) for u in plan.uavs], axis=1)  # (F, N, 3)
    first = len(traces)
    traces.extend(_formation_traces(fleet[0], s.axes))
    frames = [go.Frame(data=list(_formation_traces(fleet[f], s.axes)), traces=[first, first + 1], name=f"{f}")
              for f in range(len(fractions))]
    fig = go.Figure(data=traces, frames=frames)
    _layout(fig, plan, fractions)
    return fig


def _layout(fig: go.Figure, plan: Plan, fractions: np.ndarray) -> None:
    s = plan.scenario
    (lo_e, lo_n), (hi_e, hi_n) = [east_north(b, s.axes) for b in (s.bounds.lower, s.bounds.upper)]
    span = max(abs(hi_e - lo_e), abs(hi_n - lo_n))
    xlabel, ylabel = axis_labels(s)
    play = {"frame": {"duration": 80, "redraw": True}, "fromcurrent": True, "transition": {"duration": 0}}
    verdict = "collision-free" if plan.feasible else "NOT collision-free"
    fig.update_layout(
        title=f"thetaplan — {html.escape(s.name)}: {plan.settings.algorithm}, {verdict}, clearance "  # plotly reads tags
              f"{_metres(plan.certificate.clearance)}, J = {plan.cost['total']:.2f}",
        scene={
            "xaxis": {"title": {"text": xlabel}, "range": sorted((lo_e, hi_e))},
            "yaxis": {"title": {"text": ylabel}, "range": sorted((lo_n, hi_n), reverse=north_down(s))},
            "zaxis": {"title": {"text": "z — altitude (m)"}, "range": list(s.bounds.z)},
            "aspectmode": "manual",
            "aspectratio": {"x": abs(hi_e - lo_e) / span, "y": abs(hi_n - lo_n) / span,
                            "z": 1.5 * (s.bounds.z[1] - s.bounds.z[0]) / span},
            "camera": {"eye": camera_eye(s)},
            "domain": {"x": [0.0, 1.0], "y": [0.16, 1.0]},  # the play buttons and the slider below it
        },
        height=760,
        margin={"l": 0, "r": 0, "t": 50, "b": 0},
        legend={"x": 0.01, "y": 0.95},
        updatemenus=[{
            "type": "buttons", "direction": "left", "x": 0.05, "y": 0.02, "xanchor": "left", "yanchor": "bottom",
            "buttons": [
                {"label": "▶ Play", "method": "animate", "args": [None, play]},
                {"label": "❚❚ Pause", "method": "animate",
                 "args": [[None], {"frame": {"duration": 0, "redraw": False}, "mode": "immediate"}]},
            ],
        }],
        sliders=[{
            "x": 0.25, "y": 0.02, "len": 0.7, "yanchor": "bottom", "currentvalue": {"prefix": "flown: "},
            "steps": [{"label": f"{100 * f:.0f}%", "method": "animate",
                       "args": [[f"{i}"], {"frame": {"duration": 0, "redraw": True}, "mode": "immediate"}]}
                      for i, f in enumerate(fractions)],
        }],
    )


def camera_eye(s: Scenario) -> dict:
    """The default camera: from the side of the start→target line (not along it, where the path hides itself),
    from above; in plotly's scene units (map east, north, up), the y axis mirrored for pixel rows."""
    de, dn = np.subtract(east_north(s.target_point, s.axes), east_north(s.start_point, s.axes))
    if north_down(s):
        dn = -dn  # plotly's y grows north-down here: the scene's own direction is the mirrored one
    side = np.array([dn, -de]) / (np.hypot(de, dn) or 1.0)  # to the right of the direction of flight
    return {"x": float(1.7 * side[0]), "y": float(1.7 * side[1]), "z": 0.9}


def _metres(value: float) -> str:
    return "∞ (no obstacle at the altitudes flown)" if np.isinf(value) else f"{value:.2f} m"


def write_html(plan: Plan, path: str | Path) -> Path:
    """Write the viewer as one self-contained HTML file (plotly.js inlined, ~5 MB), atomically."""
    html = figure(plan).to_html(include_plotlyjs=True, full_html=True, auto_play=False)
    return write_text_atomic(path, html)
