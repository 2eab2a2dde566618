"""Obstacles given in WGS84 degrees: input forms that loading projects to local cylinders and prisms."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import BaseModel, Field

from thetaplan.site.fields import STRICT, LatLon, Latitude, Longitude, Metres, PositiveFloat
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.kinds.base import ObstacleKind
from thetaplan.site.mapfiles import MapObstacle, wgs84


class GeoCircle(BaseModel):
    """A cylinder given in WGS84 degrees: centre ``lat``, ``lon``, ``radius`` metres, from ``base`` to ``top``
    (local z, metres above the origin). Becomes a :class:`~thetaplan.site.kinds.cylinder.Cylinder` when loaded."""

    model_config = STRICT
    lat: Latitude
    lon: Longitude
    radius: PositiveFloat
    base: Metres = 0.0
    top: Metres
    name: str | None = None


class GeoPrism(BaseModel):
    """A :class:`~thetaplan.site.kinds.prism.Prism` whose footprint ``latlon`` is ``[[lat, lon], ...]`` (WGS84)."""

    model_config = STRICT
    latlon: Annotated[list[LatLon], Field(min_length=3)]
    base: Metres = 0.0
    top: Metres
    name: str | None = None


class GeoCircleForm(ObstacleKind):
    tag = "circle"
    key = "lat"
    form = "a circle {lat, lon, radius, top}"
    model = GeoCircle
    local = False

    def to_local(self, ob: GeoCircle, frame: LocalFrame) -> MapObstacle:
        x, y = frame.project(np.array([ob.lon, ob.lat]), wgs84())
        return MapObstacle(ob.name or "", ob.base, ob.top, center=(x, y), radius=ob.radius)


class GeoPrismForm(ObstacleKind):
    tag = "geoprism"
    key = "latlon"
    form = "a prism in degrees {latlon: [[lat, lon], ...], top}"
    model = GeoPrism
    local = False

    def to_local(self, ob: GeoPrism, frame: LocalFrame) -> MapObstacle:
        return MapObstacle(ob.name or "", ob.base, ob.top, rings=[frame.project(np.array(ob.latlon)[:, ::-1], wgs84())])
