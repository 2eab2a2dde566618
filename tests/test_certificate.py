import pytest
import numpy as np

from thetaplan.certificate import certify
from thetaplan.site.validity import clearances


def one_uav(p0, p1):
    return np.array([[p0, p1]], dtype=float)


def test_clearance_is_horizontal_distance_to_the_surface(tiny):
    # cylinder centre (50, 50), radius 4, top 20; a segment along y at x = 55 passes 1 m from the surface
    assert np.isclose(clearances(one_uav([55, 40, 10], [55, 60, 10]), tiny)[0, 0, 0], 1.0)
    assert np.isclose(clearances(one_uav([54, 40, 10], [54, 60, 10]), tiny)[0, 0, 0], 0.0)


def test_only_the_part_below_top_plus_uav_radius_counts(tiny):
    # top 20 + r_Q 0.5: a UAV at 20.4 m over the axis is inside, at 20.6 m it is clear
    assert clearances(one_uav([50, 40, 20.4], [50, 60, 20.4]), tiny)[0, 0, 0] < 0
    assert np.isinf(clearances(one_uav([50, 40, 20.6], [50, 60, 20.6]), tiny)[0, 0, 0])
    # a climbing segment: from (50, 30, 10) to (50, 70, 30) reaches 20.5 m at y = 51 — it crosses the axis first
    assert np.isclose(clearances(one_uav([50, 30, 10], [50, 70, 30]), tiny)[0, 0, 0], -4.0)
    # a steeper climb, 14 m over 20 m, reaches 20.5 m at t = 0.75, i.e. at y = 45, 5 m before the axis
    c = clearances(one_uav([50, 30, 10], [50, 50, 24]), tiny)[0, 0, 0]
    assert np.isclose(c, 5.0 - 4.0)


def test_certify_reports_conflicts_and_bounds(tiny):
    ok = certify(one_uav([55, 40, 10], [55, 60, 10]), tiny)
    assert ok.feasible and np.isclose(ok.clearance, 1.0)
    bad = certify(one_uav([54.2, 40, 10], [54.2, 60, 10]), tiny)
    assert not bad.feasible
    assert [(c.uav, c.segment, c.obstacle) for c in bad.conflicts] == [(0, 0, 0)]
    assert "segment 0->1" in bad.describe(["uav1"]) and "obstacles[0]" in bad.describe(["uav1"])
    out = certify(one_uav([10, 10, 10], [10, 120, 10]), tiny)
    assert not out.feasible and out.out_of_bounds == [(0, 1)]
    ground = certify(one_uav([10, 10, 0], [10, 20, 10]), tiny)
    assert not ground.feasible and ground.out_of_bounds == [(0, 0)]


# --- polygon prisms: shapely's distance to the footprint, below top + uav_radius ---

from test_polygons import COURTYARD, prism_site  # noqa: E402


def test_prism_clearance_is_the_horizontal_distance_to_the_footprint():
    s = prism_site([COURTYARD], cylinders=[((20, 80, 0), 3, 25)])  # obstacles[0] the cylinder, [1] the prism
    c = clearances(one_uav([30, 61, 10], [70, 61, 10]), s)
    assert c.shape == (1, 1, 2) and c[0, 0, 1] == pytest.approx(1.0)
    assert clearances(one_uav([50, 30, 10], [50, 45, 10]), s)[0, 0, 1] == 0.0  # enters
    assert clearances(one_uav([50, 48, 10], [52, 50, 10]), s)[0, 0, 1] == pytest.approx(3.0)  # in the courtyard
    assert clearances(one_uav([50, 30, 20.4], [50, 70, 20.4]), s)[0, 0, 1] == 0.0  # over the roof, within r_Q
    assert np.isinf(clearances(one_uav([50, 30, 20.6], [50, 70, 20.6]), s)[0, 0, 1])
    # climbing over the south face: 10 → 30 m over y 30 → 50 reaches 20.5 m at y = 40.5, inside: clearance 0;
    # steeper, 10 → 30 m over y 30 → 38, it is above 20.5 m from y = 34.2, 5.8 m before the face
    assert clearances(one_uav([50, 30, 10], [50, 50, 30]), s)[0, 0, 1] == 0.0
    assert clearances(one_uav([50, 30, 10], [50, 38, 30]), s)[0, 0, 1] == pytest.approx(40 - 34.2)


def test_certify_names_the_prism_in_obstacle_order():
    s = prism_site([{**COURTYARD, "name": "hall"}], cylinders=[((20, 80, 0), 3, 25)])
    bad = certify(one_uav([50, 30, 10], [50, 45, 10]), s)
    assert not bad.feasible and [(c.obstacle, c.clearance) for c in bad.conflicts] == [(1, 0.0)]
    assert "uav1 segment 0->1 enters obstacles[1] (hall)" == bad.describe(["uav1"])
    assert certify(one_uav([30, 60.6, 10], [70, 60.6, 10]), s).feasible  # 0.6 m ≥ r_Q = 0.5
    assert not certify(one_uav([30, 60.4, 10], [70, 60.4, 10]), s).feasible


def test_exact_model_zero_implies_the_certificate_passes_for_prisms():
    """J2 = 0 under the exact model (zone: footprint + r_Q + r_F, z ± r_Q + r_F) means every UAV of a fixed
    formation keeps r_Q from every prism: the kernels and shapely's certificate, written apart, must agree."""
    from test_cost_kernel import city

    from thetaplan.cost import PathCost
    from thetaplan.formation import uav_paths

    checked = 0
    for seed in range(4):
        scenario, nodes = city(seed)
        only_prisms = prism_site([scenario.obstacles[k].model_dump() for k in scenario.prism_ids])
        rng = np.random.default_rng(seed)
        nodes = np.concatenate([nodes, rng.uniform([0, 0, 5], [100, 100, 45], size=(200, nodes.shape[1], 3))])
        violation = PathCost(only_prisms, violation="exact", subdivisions=1, kernel="numpy").terms(nodes).violation
        for path in nodes[violation == 0]:
            cert = certify(uav_paths(path, only_prisms.offsets), only_prisms)
            assert not cert.conflicts, cert.describe(["uav1", "uav2"])
            checked += 1
    assert checked > 20
