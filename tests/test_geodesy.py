import numpy as np
import pytest
from pyproj import Geod

from thetaplan.errors import InputError
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.schema import Origin

GEOD = Geod(ellps="WGS84")
SITE_SW = (-33.87601, 151.191182)  # the paper's operation space, south-west corner (= the bridge origin)
SITE_NE = (-33.875086, 151.192676)  # and north-east corner


@pytest.fixture(scope="module")
def frame(bridge):
    return LocalFrame.of(bridge)


def test_round_trip_below_one_centimetre(frame):
    rng = np.random.default_rng(7)
    points = rng.uniform([-500, -500, 0], [500, 500, 120], size=(2000, 3))
    for amsl in (False, True):
        back = frame.to_local(frame.to_geodetic(points, amsl=amsl), amsl=amsl)
        assert np.max(np.abs(back - points)) < 0.01


def test_paper_site_extent_is_103_by_138_m(frame):
    x, y, _ = frame.to_local(np.array([*SITE_NE, 0.0]))
    assert x == pytest.approx(102.5, abs=1.0)  # north–south
    assert y == pytest.approx(138.2, abs=1.0)  # east–west
    # the same numbers from geodesic distances along the corner's meridian and parallel
    assert GEOD.inv(SITE_SW[1], SITE_SW[0], SITE_SW[1], SITE_NE[0])[2] == pytest.approx(x, abs=0.05)
    assert GEOD.inv(SITE_SW[1], SITE_SW[0], SITE_NE[1], SITE_SW[0])[2] == pytest.approx(y, abs=0.1)


def test_start_lies_40_m_north_8_m_east_of_the_origin(frame, bridge):
    lat, lon, alt = frame.to_geodetic(bridge.start_point)
    azimuth, _, distance = GEOD.inv(SITE_SW[1], SITE_SW[0], lon, lat)
    assert distance == pytest.approx(np.hypot(40, 8), abs=0.01)
    assert azimuth == pytest.approx(np.degrees(np.arctan2(8, 40)), abs=0.01)  # east of north
    assert lat > SITE_SW[0] and lon > SITE_SW[1] and alt == 30


def test_enu_swaps_the_horizontal_axes():
    origin = Origin(lat=-33.87601, lon=151.191182, alt=12.0)
    neu, enu = LocalFrame(origin, "NEU"), LocalFrame(origin, "ENU")
    p = np.array([[40.0, 8.0, 30.0]])
    np.testing.assert_allclose(neu.to_geodetic(p), enu.to_geodetic(p[:, [1, 0, 2]]), atol=1e-12)


def test_amsl_adds_the_origin_altitude():
    frame = LocalFrame(Origin(lat=10.0, lon=20.0, alt=12.5))
    assert frame.to_geodetic(np.array([0.0, 0.0, 30.0]), amsl=True)[2] == 42.5
    assert frame.to_geodetic(np.array([0.0, 0.0, 30.0]))[2] == 30.0


def test_vectorised_shapes(frame):
    assert frame.to_geodetic(np.zeros((4, 5, 3))).shape == (4, 5, 3)
    assert frame.to_local(np.tile([[-33.87, 151.19, 1.0]], (7, 1))).shape == (7, 3)


def test_scenario_without_origin_names_origin(bridge):
    with pytest.raises(InputError) as info:
        LocalFrame.of(bridge.model_copy(update={"origin": None}), "site.yaml")
    assert info.value.field == "origin" and info.value.source == "site.yaml"
