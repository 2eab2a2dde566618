"""The units and map axes of a site's frame: local metres, or DEM pixels (the SPSO benchmark's published frame).

In the pixel frame x is the DEM's column (it grows to the east) and y its row (it grows to the south), one unit a
pixel horizontally and a metre vertically (docs/sites.md). Figures, the viewer and the summaries label their axes
and lengths from here, and draw rows growing down so that north is up on every map.
"""

from __future__ import annotations

from thetaplan.site.schema import Scenario


def in_pixels(scenario: Scenario) -> bool:
    """Whether the site's horizontal coordinates are DEM pixels (x column, y row) rather than metres."""
    return scenario.terrain is not None and scenario.terrain.frame == "pixels"


def axis_labels(scenario: Scenario) -> tuple[str, str]:
    """Labels of the map's horizontal (east) and vertical (north) axes, naming the local coordinate and its unit."""
    if in_pixels(scenario):
        return "x — column, east (px)", "y — row, south (px)"
    return ("y — east (m)", "x — north (m)") if scenario.axes == "NEU" else ("x — east (m)", "y — north (m)")


def north_down(scenario: Scenario) -> bool:
    """Whether the map's vertical coordinate grows to the south (pixel rows): its axis is drawn reversed."""
    return in_pixels(scenario)


def length_unit(scenario: Scenario) -> str:
    """The unit of a path length on the site: metres, or pixels horizontally and metres vertically."""
    return "(px horizontally, m vertically)" if in_pixels(scenario) else "m"


def distance_unit(scenario: Scenario) -> str:
    """The unit of a horizontal distance on the site (a clearance to an obstacle's side): ``m`` or ``px``."""
    return "px" if in_pixels(scenario) else "m"
