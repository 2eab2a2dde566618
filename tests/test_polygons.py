"""The prism table and the kernels' segment-to-footprint geometry, checked against shapely on random cases and by
hand."""

import numpy as np
import pytest
import shapely

from thetaplan.site.load import parse_scenario
from thetaplan.site.polygons import PR, PX, PY, depth, inside, prism_table, segment_footprint

SQUARE = [[40, 40], [60, 40], [60, 60], [40, 60]]


def prism_site(prisms, cylinders=(), offsets=((1, 0, 0), (-1, 0, 0))):
    """A 100 × 100 × 50 box, band 10..30, r_Q = 0.5 and r_F = 1 (r_Q + r_F = 1.5) with the default offsets."""
    return parse_scenario({
        "name": "prisms",
        "bounds": {"x": [0, 100], "y": [0, 100], "z": [0, 50]},
        "start": [10, 10, 20],
        "target": [90, 90, 20],
        "altitude": {"min": 10, "max": 30},
        "obstacles": [*({"center": list(c), "radius": r, "height": h} for c, r, h in cylinders), *prisms],
        "formation": {"offsets": [list(o) for o in offsets], "uav_radius": 0.5},
    }, source="prisms.yaml")


def star(rng, centre, r_min, r_max, vertices):
    """A random star-shaped (hence simple) polygon about ``centre``."""
    angles = np.sort(rng.uniform(0, 2 * np.pi, vertices))
    radii = rng.uniform(r_min, r_max, vertices)
    return (np.asarray(centre) + np.c_[radii * np.cos(angles), radii * np.sin(angles)]).tolist()


COURTYARD = {"polygon": SQUARE, "holes": [[[45, 45], [55, 45], [55, 55], [45, 55]]], "top": 20}
CONCAVE = {"polygon": [[70, 20], [85, 20], [85, 35], [78, 27], [70, 35]], "base": 5, "top": 40}


def test_table_holds_a_disc_around_each_footprint_and_a_flat_edge_list():
    s = prism_site([COURTYARD, CONCAVE])
    t = prism_table(s)
    assert t.offsets.tolist() == [0, 8, 13]  # 4 + 4 edges (exterior and hole), then 5
    assert t.padded.shape == (2, 8, 4) and np.all(t.padded[1, 5:] == [70, 20, 70, 20])  # zero-length padding
    assert t.table[0, [PX, PY]].tolist() == [50, 50] and t.table[0, PR] == pytest.approx(np.sqrt(200))
    for j, polygon in enumerate(s.prism_polygons):
        disc = shapely.Point(t.table[j, [PX, PY]]).buffer(t.table[j, PR] + 1e-9, quad_segs=256)
        assert disc.contains(polygon)


@pytest.mark.parametrize("seed", range(3))
def test_segment_footprint_distance_and_nearest_point_agree_with_shapely(seed):
    rng = np.random.default_rng(seed)
    shapes = [COURTYARD, CONCAVE, {"polygon": star(rng, (30, 70), 3, 12, 9), "top": 25}]
    s = prism_site(shapes)
    t = prism_table(s)
    a = rng.uniform(15, 95, (4000, 2))
    b = a + rng.normal(0, 6, (4000, 2))
    b[:50] = a[:50]  # zero-length segments
    for j, polygon in enumerate(s.prism_polygons):
        edges = np.broadcast_to(t.padded[j], (len(a), *t.padded[j].shape))
        delta, where = segment_footprint(a, b, edges)
        expected = shapely.distance(shapely.linestrings(np.stack([a, b], axis=1)), polygon)
        np.testing.assert_allclose(delta, expected, rtol=0, atol=1e-12)
        nearest = shapely.points(a + where[:, None] * (b - a))
        np.testing.assert_allclose(shapely.distance(nearest, polygon), expected, rtol=0, atol=1e-12)
        assert 0 < np.count_nonzero(expected == 0) < len(a)
        assert np.array_equal(inside(a, edges), shapely.contains_xy(polygon, a[:, 0], a[:, 1]))
        boundary = shapely.distance(shapely.points(a), polygon.boundary)
        np.testing.assert_allclose(depth(a, edges), np.where(inside(a, edges), boundary, 0.0), atol=1e-12)


def test_by_hand():
    s = prism_site([COURTYARD])
    edges = prism_table(s).padded[0]
    seg = lambda p, q: segment_footprint(np.array(p, float), np.array(q, float), edges)  # noqa: E731
    assert seg([30, 61], [70, 61])[0] == pytest.approx(1.0)  # along the north face, 1 m out
    assert seg([50, 30], [50, 45])[0] == 0.0  # crosses the south face
    assert seg([50, 30], [50, 45])[1] == pytest.approx(10 / 15)  # ... at y = 40
    assert seg([50, 48], [52, 50])[0] == pytest.approx(3.0)  # in the courtyard, 3 m from its wall y = 45
    assert seg([63, 63], [63, 63])[0] == pytest.approx(np.hypot(3, 3))  # a point, off the corner
    assert depth(np.array([50.0, 42.0]), edges) == pytest.approx(2.0)
    assert depth(np.array([50.0, 50.0]), edges) == 0.0  # the courtyard is outside
