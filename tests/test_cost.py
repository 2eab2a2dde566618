"""Cost terms against values worked by hand from the paper's equations (docs/model.md)."""

import dataclasses
import math

import numpy as np
import pytest

from conftest import segment, tiny_site
from thetaplan.cost import Band, PathCost, band_excess, subdivide
from thetaplan.kernels.policy import numba_available
from thetaplan.site.load import parse_scenario
from thetaplan.site.schema import Weights


def cost(site, model="paper", subdivisions=1):
    return PathCost(site, Weights(), model, subdivisions)


def test_segment_through_a_cylinder_paper_model(tiny):
    # Midpoint (50, 50, 10) is 10 m from the base centre; d_s = √(4² + 10²); r_s = 1.5 + d_s.
    t = cost(tiny).terms(segment([50, 40, 10], [50, 60, 10]))
    expected = 1 - 10 / (1.5 + math.sqrt(116))  # 0.185026
    assert t.violation[0] == pytest.approx(expected, rel=1e-12)
    assert t.length[0] == pytest.approx(20.0)
    assert t.altitude[0] == 0.0
    assert t.total[0] == pytest.approx(20.0 + 1e6 * expected)


def test_segment_beside_a_cylinder_both_models(tiny):
    s = segment([54, 40, 10], [54, 60, 10])
    # paper: d = √(4² + 10²) = √116, r_s = 1.5 + √116
    assert cost(tiny).terms(s).violation[0] == pytest.approx(1 - math.sqrt(116) / (1.5 + math.sqrt(116)))
    # exact: horizontal distance 4 to the axis, safe radius 4 + 1.5
    assert cost(tiny, "exact").terms(s).violation[0] == pytest.approx(1 - 4 / 5.5)
    # exact, through the axis: full violation
    assert cost(tiny, "exact").terms(segment([50, 40, 10], [50, 60, 10])).violation[0] == pytest.approx(1.0)


def test_segment_above_the_top_has_no_violation(tiny):
    s = segment([50, 40, 25], [50, 60, 25])
    # paper: above the top d_s = √(4² + 20²) = 20.40, r_s = 21.90 < d = 25
    assert cost(tiny).terms(s).violation[0] == 0.0
    # exact: 25 m is above top + r_Q + r_F = 21.5 m
    assert cost(tiny, "exact").terms(s).violation[0] == 0.0


def test_violation_is_averaged_over_segments_and_obstacles(tiny):
    # Four subdivisions of y 30 → 70: the two middle segments end at the axis (50, 50) and are 10 m from the base
    # centre there; the outer two (y 30 → 40, 60 → 70) come no nearer than (50, 40, 10): √(100 + 100).
    t = cost(tiny, subdivisions=4).terms(segment([50, 30, 10], [50, 70, 10]))
    r_s = 1.5 + math.sqrt(116)
    assert t.violation[0] == pytest.approx((2 * (1 - 10 / r_s) + 2 * max(1 - math.sqrt(200) / r_s, 0)) / 4)


def test_a_long_leg_cannot_slip_past_between_sample_points(tiny):
    # The paper's midpoints of two segments of y 0 → 100 are (50, 25, 10) and (50, 75, 10), far outside the safe
    # zone: J2 would be 0 for a leg through the cylinder. Each segment is evaluated at its point nearest the axis.
    t = cost(tiny, subdivisions=2).terms(segment([50, 0, 10], [50, 100, 10]))
    assert t.violation[0] == pytest.approx(1 - 10 / (1.5 + math.sqrt(116)), rel=1e-12)


def test_below_the_band(tiny):
    # band 10..30; both nodes at z = 5 → 5 + 5 for each of the 2 UAVs (offsets with Δz = 0); with 4 subdivisions
    # the 5 nodes each count 5, per UAV.
    s = segment([10, 10, 5], [10, 30, 5])
    assert cost(tiny).terms(s).altitude[0] == pytest.approx(2 * 10.0)
    assert cost(tiny, subdivisions=4).terms(s).altitude[0] == pytest.approx(2 * 25.0)
    # above the band: 35 → 5 over the max at both ends
    assert cost(tiny).terms(segment([10, 10, 35], [10, 30, 35])).altitude[0] == pytest.approx(2 * 10.0)


def test_the_band_applies_to_each_uav_or_to_the_centroid():
    # UAVs 2 m above and 3 m below the centroid, band 10..30, centroid at z = 11 on a one-leg path (2 nodes):
    # each UAV: the lower one at 8 is 2 m below at both nodes → 4; the centroid alone (paper's code) is inside → 0.
    offsets = [[0, 1, 2], [0, -1, -3]]
    each = tiny_site(formation={"offsets": offsets, "uav_radius": 0.5})
    centroid = tiny_site(formation={"offsets": offsets, "uav_radius": 0.5},
                         altitude={"min": 10, "max": 30, "applies_to": "centroid"})
    s = segment([10, 10, 11], [10, 30, 11])
    assert cost(each).terms(s).altitude[0] == pytest.approx(4.0)
    assert cost(centroid).terms(s).altitude[0] == 0.0
    assert cost(each).terms(segment([10, 10, 2.5], [10, 30, 11])).altitude[0] == math.inf  # lower UAV at −0.5


def test_j3_skips_only_legs_that_add_exact_zeros(bridge):
    # Bridge heights around its band 28..32 for its three UAVs (Δz +2, −1, −1): legs inside, across, on the
    # edges (z + Δz = 28 or 32 exactly, and 28 + 1e-9), below the ground, NaN. J3 summed leg by leg, skipping the
    # legs strictly inside, equals the full per-point sum over the split path to rounding, with the same ∞ and NaN.
    rng = np.random.default_rng(4)
    choices = np.array([29.5, 29.0, 30.0, 26.0, 33.0, 29.0 + 1e-9, 30.0 - 1e-9, 34.0, -1.5, np.nan])
    nodes = np.concatenate([rng.uniform(0, 100, (400, 12, 2)), rng.choice(choices, (400, 12, 1))], axis=2)
    nodes[:200, :, 2] = rng.uniform(28.5, 31.0, (200, 12))  # mostly inside: the skip's usual case
    band = Band.of(bridge)
    z = subdivide((nodes[:, None, :, 2:] + band.offsets[:, None, 2:]).reshape(-1, 12, 1), 8)  # (1200, 89, 1)
    with np.errstate(invalid="ignore"):
        each = np.maximum(z - 32.0, 0.0) + np.maximum(28.0 - z, 0.0)
        expected = np.where(z <= 0.0, np.inf, each).reshape(400, -1).sum(axis=1)
        got = band_excess(nodes, band, 8)
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=0.0)
    assert np.array_equal(np.isnan(got), np.isnan(expected)) and np.isinf(got).sum() == np.isinf(expected).sum() > 0
    inside = rng.uniform(29.0 + 1e-6, 30.0 - 1e-6, (5, 12))  # every UAV strictly inside on every leg: exact 0
    assert np.array_equal(band_excess(np.dstack([nodes[:5, :, :2], inside]), band, 8), np.zeros(5))
    # Every UAV inside the closed band, edges included (centroid 29..30 puts them at 28..29 and 31..32): the
    # band's floor and top are within a factor 2, so every split point lies between its leg's ends (Sterbenz) and
    # adds exactly 0, as Band.closed_inside assumes when it skips these legs.
    closed = rng.choice(np.r_[29.0, 30.0, np.nextafter(29.0, 30.0), rng.uniform(29.0, 30.0, 7)], (50, 12))
    uav_z = subdivide((closed[:, None, :, None] + band.offsets[:, None, 2:]).reshape(-1, 12, 1), 8)
    assert uav_z.min() == 28.0 and uav_z.max() == 32.0
    assert np.all(np.maximum(uav_z - 32.0, 28.0 - uav_z) <= 0.0)  # no point outside, after rounding
    assert np.array_equal(band_excess(np.dstack([nodes[:50, :, :2], closed]), band, 8), np.zeros(50))


def test_uavs_at_one_height_share_one_j3_over_flat_ground(bridge):
    """The bridge's offsets have two distinct heights (Δz +2, −1, −1): J3 is computed once per height and summed
    over the UAVs in their order, the bits of the sum of each UAV's J3 alone (one UAV's band each)."""
    band = Band.of(bridge)
    heights, uav = band.heights
    assert heights.tolist() == [2.0, -1.0] and uav.tolist() == [0, 1, 1]
    rng = np.random.default_rng(6)
    nodes = np.concatenate([rng.uniform(0, 100, (300, 12, 2)), rng.uniform(25.0, 35.0, (300, 12, 1))], axis=2)
    alone = [band_excess(nodes, dataclasses.replace(band, offsets=band.offsets[u : u + 1]), 8) for u in range(3)]
    np.testing.assert_array_equal(band_excess(nodes, band, 8), (alone[0] + alone[1]) + alone[2])
    assert np.count_nonzero(alone[1]) > 100


def test_at_or_below_ground_is_infinite(tiny):
    t = cost(tiny).terms(segment([10, 10, 0], [10, 30, 5]))
    assert t.altitude[0] == math.inf and t.total[0] == math.inf


def test_subdivide_keeps_the_nodes_and_splits_legs_evenly():
    nodes = np.array([[[0, 0, 0], [4, 0, 0], [4, 8, 0]]], dtype=float)
    pts = subdivide(nodes, 4)
    assert pts.shape == (1, 9, 3)
    assert np.allclose(pts[0, ::4], nodes[0])
    assert np.allclose(np.linalg.norm(np.diff(pts[0], axis=0), axis=1), [1, 1, 1, 1, 2, 2, 2, 2])


@pytest.mark.parametrize("kernel", ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="no numba"))])
def test_altitude_nodes_choose_the_nodes_j3_sums_over(tiny, kernel):
    # band 10..30 for each of the two UAVs (level offsets); one leg from z = 20 to z = 40 split in 8: z = 20, 22.5,
    # ..., 40 → excess 2.5 + 5 + 7.5 + 10 = 25 per UAV
    nodes = segment([10, 10, 20], [30, 10, 40])
    split = PathCost(tiny, subdivisions=8, kernel=kernel).terms(nodes).altitude
    own = PathCost(tiny, subdivisions=8, kernel=kernel, altitude_nodes="waypoints").terms(nodes).altitude
    np.testing.assert_allclose(split, [2 * 25.0])
    np.testing.assert_allclose(own, [2 * 10.0])  # only the target node is above the band


def test_split_nodes_weigh_the_band_about_seven_times_the_waypoints(bridge):
    # a centroid 1 m above the band everywhere: UAV 1 (offset z + 2) is 3 m above it, UAVs 2 and 3 (z − 1) on its
    # top; J3 counts 8 (v + 1) + 1 = 89 nodes against v + 2 = 12
    nodes = np.zeros((1, 12, 3))
    nodes[..., 2] = bridge.altitude.max + 1.0
    split = PathCost(bridge).terms(nodes).altitude[0]
    own = PathCost(bridge, altitude_nodes="waypoints").terms(nodes).altitude[0]
    assert (split, own) == (3 * 89.0, 3 * 12.0) and 7 < split / own < 7.5


# The best-known bridge path before the band applied to every UAV (docs/tuning.md, 2 decimals): x..., y..., z...
OLD_BEST = [39.38, 38.16, 33.19, 32.45, 32.24, 32.41, 32.92, 44.68, 45.27, 46.69, 10.39, 15.06, 34.14, 37.46, 39.83,
            42.27, 44.57, 82.99, 84.57, 87.28, 29.86, 29.55, 28.26, 28.04, 28.00, 28.00, 28.00, 28.00, 28.00, 28.00]


def test_the_paper_exact_variant_scores_the_old_best_bridge_path_as_before(bridge):
    from thetaplan.encoding import particles_to_nodes

    nodes = particles_to_nodes(np.array([OLD_BEST]), bridge.start_point, bridge.target_point)
    data = bridge.model_dump(mode="json")
    data["altitude"]["applies_to"] = "centroid"
    paper = PathCost(parse_scenario(data)).terms(nodes)
    # by hand: only the last leg (z 28 → 34, 8 segments) leaves the 28–32 band: 32.5, 33.25, 34 → 0.5 + 1.25 + 2
    assert paper.altitude[0] == pytest.approx(3.75, abs=1e-9)
    each = PathCost(bridge).terms(nodes)
    points = subdivide(nodes, 8)[0, :, 2]
    by_uav = sum(max(z + dz - 32, 0) + max(28 - z - dz, 0) for z in points for dz in bridge.offsets[:, 2])
    assert each.altitude[0] == pytest.approx(by_uav, rel=1e-12) and by_uav > 100  # UAVs 2, 3 at 27 m: 1 m below
    assert each.length[0] == paper.length[0] and each.violation[0] == paper.violation[0]
