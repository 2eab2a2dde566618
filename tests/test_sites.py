"""The shipped real site, Christmas Island: the published pixel scenario and its georeferenced variant agree, and the
variant's missions fly over Christmas Island with altitudes in the frame asked for."""

import numpy as np
import pytest

from thetaplan.export import ExportOptions, render
from thetaplan.export.mission import FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_TERRAIN_ALT
from thetaplan.planner import PlannerSettings
from thetaplan.plans import make_plan
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.load import embedded_scenario_path, load_scenario

CHRISTMAS_ISLAND = {"lat": (-10.58, -10.41), "lon": (105.53, 105.72)}  # the island's bounding box, degrees


@pytest.fixture(scope="module")
def pixels():
    return load_scenario(embedded_scenario_path("christmas-island-spso"))


@pytest.fixture(scope="module")
def metres():
    return load_scenario(embedded_scenario_path("christmas-island"))


def to_metres(xy):
    """Pixel (x = column, y = row, 1-based) → the variant's metres (x east, y north from the lower-left corner)."""
    xy = np.asarray(xy, dtype=float)
    return np.stack([5 * (xy[..., 0] - 0.5), 5 * (879 - xy[..., 1] + 0.5)], axis=-1)


def test_both_scenarios_see_the_same_ground_at_pixel_centres(pixels, metres):
    xy = np.random.default_rng(0).integers([1, 1], [1046, 880], size=(200, 2))
    np.testing.assert_allclose(metres.ground_height(to_metres(xy)), pixels.ground_height(xy), atol=1e-6)
    assert pixels.start_point[2] == pytest.approx(metres.start_point[2])  # 150 above the same cell
    np.testing.assert_allclose(metres.start_point[:2], to_metres(pixels.start_point[:2]))
    np.testing.assert_allclose(metres.centers[:, :2], to_metres(pixels.centers[:, :2]))


def test_the_local_frame_is_the_dems_grid_and_round_trips(metres):
    frame = LocalFrame.of(metres)
    p = np.array([[997.5, 3897.5, 300.0], [3997.5, 397.5, 250.0]])
    np.testing.assert_allclose(frame.to_local(frame.to_geodetic(p)), p, atol=1e-6)


def test_pixels_cannot_be_placed_on_earth(pixels):
    from thetaplan.errors import InputError
    from thetaplan.site.schema import Origin

    with pytest.raises(InputError, match="cannot be placed on Earth"):
        LocalFrame.of(pixels.model_copy(update={"origin": Origin(lat=-10.5, lon=105.6)}))


def waypoint_rows(text):
    return [line.split("\t") for line in text.splitlines()[1:]]


@pytest.mark.parametrize("alt_frame, mav_frame", [("relative", FRAME_GLOBAL_RELATIVE_ALT),
                                                  ("terrain", FRAME_GLOBAL_TERRAIN_ALT), ("amsl", FRAME_GLOBAL)])
def test_missions_land_on_christmas_island_in_the_frame_asked_for(metres, alt_frame, mav_frame):
    centroid = np.linspace(metres.start_point, metres.target_point, 5)
    centroid[1:-1, 2] = metres.ground_height(centroid[1:-1, :2]) + 150
    p = make_plan(metres, PlannerSettings(cost="spso"), centroid, np.zeros(0), 0, 0.0, "test")
    (text,) = render(p, ["waypoints"], ExportOptions(end="land", alt_frame=alt_frame)).values()
    rows = waypoint_rows(text)
    home, items = rows[0], [r for r in rows[1:] if int(r[3]) in (16, 21, 22)]
    ground = metres.ground_height(centroid[:, :2])
    assert float(home[10]) == pytest.approx(ground[0], abs=1e-5)  # home on the ground under the start, AMSL
    for r in rows:
        if int(r[3]) in (16, 21, 22):
            assert CHRISTMAS_ISLAND["lat"][0] < float(r[8]) < CHRISTMAS_ISLAND["lat"][1]
            assert CHRISTMAS_ISLAND["lon"][0] < float(r[9]) < CHRISTMAS_ISLAND["lon"][1]
    assert all(int(r[2]) == mav_frame for r in items)
    alts = np.array([float(r[10]) for r in items if int(r[3]) == 16])
    want = {"relative": centroid[:, 2] - ground[0], "terrain": centroid[:, 2] - ground, "amsl": centroid[:, 2]}
    np.testing.assert_allclose(alts, want[alt_frame], atol=1e-5)
    land = float(items[-1][10])
    assert land == pytest.approx({"relative": ground[-1] - ground[0], "terrain": 0.0, "amsl": ground[-1]}[alt_frame],
                                 abs=1e-5)


def test_kml_over_a_dem_is_absolute(metres):
    import xml.etree.ElementTree as ET

    centroid = np.linspace(metres.start_point, metres.target_point, 4)
    p = make_plan(metres, PlannerSettings(cost="spso"), centroid, np.zeros(0), 0, 0.0, "test")
    (text,) = [t for name, t in render(p, ["kml"]).items() if name.endswith(".kml")]
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    line = ET.fromstring(text.split("\n", 1)[1]).find(".//k:LineString", ns)
    assert line.find("k:altitudeMode", ns).text == "absolute"
    alts = [float(c.split(",")[2]) for c in line.find("k:coordinates", ns).text.split()]
    np.testing.assert_allclose(alts, centroid[:, 2], atol=1e-3)  # z is above the DEM's datum (origin.alt = 0)
