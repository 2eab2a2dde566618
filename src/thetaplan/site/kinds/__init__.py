"""Obstacle kinds: one module each, registered here by name (:mod:`thetaplan.site.kinds.base` is the protocol).

A new kind is one module with its model and its :class:`~thetaplan.site.kinds.base.ObstacleKind`, and one
``register_kind`` call (here for the built-in kinds; a plug-in or a test may call it too).
"""

from thetaplan.site.kinds.base import (
    KINDS, ObstacleBatch, ObstacleKind, forms, kind_of, obstacle_entry, on_register, register_kind, unregister_kind,
)
from thetaplan.site.kinds.cylinder import Cylinder, CylinderKind
from thetaplan.site.kinds.geo import GeoCircle, GeoCircleForm, GeoPrism, GeoPrismForm
from thetaplan.site.kinds.prism import Prism, PrismKind, rings

for _kind in (CylinderKind(), PrismKind(), GeoCircleForm(), GeoPrismForm()):
    register_kind(_kind)

__all__ = [
    "KINDS", "Cylinder", "GeoCircle", "GeoPrism", "ObstacleBatch", "ObstacleKind", "Prism", "forms", "kind_of",
    "obstacle_entry", "on_register", "register_kind", "rings", "unregister_kind",
]
