"""GeoJSON (RFC 7946) of the site and the plan: the bounds polygon, obstacles as polygons (cylinders as circles,
prisms as their footprints with holes), the centroid path
and every UAV path as 3D LineStrings. Positions are ``[lon, lat, alt]`` with alt in metres above mean sea level
(``origin.alt + z``)."""

from __future__ import annotations

import json

import numpy as np

from thetaplan.export.base import ExportOptions, file_stem, register
from thetaplan.export.site import bounds_ring, obstacle_rings
from thetaplan.plans import Plan
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.kinds import kind_of


def _positions(frame: LocalFrame, points: np.ndarray, decimals: int = 8) -> list[list[float]]:
    geo = frame.to_geodetic(points, amsl=True)
    return np.round(geo[:, [1, 0, 2]], decimals).tolist()


def _polygon(frame: LocalFrame, *rings: np.ndarray) -> list[list[list[float]]]:
    """A Polygon's coordinates (the exterior ring, then any holes, of ``[lon, lat]``)."""
    return [[p[:2] for p in _positions(frame, ring)] for ring in rings]


def _feature(geometry_type: str, coordinates, properties: dict) -> dict:
    return {"type": "Feature", "geometry": {"type": geometry_type, "coordinates": coordinates}, "properties": properties}


def features(plan: Plan, frame: LocalFrame) -> list[dict]:
    """Bounds, K obstacles, the centroid path and N UAV paths, in that order."""
    s = plan.scenario
    out = [_feature("Polygon", _polygon(frame, bounds_ring(s)),
                    {"kind": "bounds", "name": s.name, "z_min_m": s.bounds.z[0], "z_max_m": s.bounds.z[1]})]
    for k, ob in enumerate(s.obstacles):
        shape = kind_of(ob).properties(ob)
        out.append(_feature("Polygon", _polygon(frame, *obstacle_rings(s, k, 0.0)), {
            "kind": "obstacle", "index": k, **shape, "base_m": ob.base, "height_m": ob.top,
            "top_amsl_m": frame.origin.alt + ob.top, **({"name": ob.name} if ob.name else {}),
        }))
    out.append(_feature("LineString", _positions(frame, plan.centroid), {"kind": "centroid", "name": "centroid"}))
    for u in plan.uavs:
        out.append(_feature("LineString", _positions(frame, u.path), {"kind": "uav", "name": u.name,
                                                                      "offset_m": u.offset.tolist()}))
    return out


@register("geojson", "GeoJSON: site bounds, obstacles, centroid and UAV paths (3D)")
def render(plan: Plan, frame: LocalFrame, options: ExportOptions) -> dict[str, str]:
    doc = {"type": "FeatureCollection", "name": plan.scenario.name, "features": features(plan, frame)}
    return {f"{file_stem(plan)}.geojson": json.dumps(doc, indent=1, allow_nan=False) + "\n"}
