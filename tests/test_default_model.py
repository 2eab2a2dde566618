"""The default violation model (``union``: the paper's zone and the exact one) plans what the certificate accepts:
J2 = 0 implies the certificate's clearance (docs/model.md, "The default violation model")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from thetaplan.certificate import certify
from thetaplan.cost import PathCost
from thetaplan.formation import uav_paths
from thetaplan.planner import plan
from thetaplan.site.load import parse_scenario

FORMATIONS = {  # 1 to 5 UAVs, offsets ΔT_n about the centroid
    1: [[0, 0, 0]],
    2: [[0, 1.5, 0], [0, -1.5, 0]],
    3: [[0, 0, 1], [2, 0, -0.5], [-2, 0, -0.5]],
    4: [[2, 0, 0], [-2, 0, 0], [0, 2, 0], [0, -2, 0]],
    5: [[0, 0, 0], [2, 2, 0], [2, -2, 0], [-2, 2, 0], [-2, -2, 0]],
}
TOPS = {"below": 27.5, "inside": 31.5, "above": 32.5}  # the obstacle's top against the band 28-32


def family_site(kind: str, top: float, uavs: int, radius: float = 12.0):
    """One obstacle on the direct line, start and target at 30 m, band 28-32: a cylinder (default radius 12 m,
    which the formation may pass beside or over) or a 30 m deep prism across the whole width of the space, which
    every plan must fly over."""
    obstacle = ({"center": [50, 30, 0], "radius": radius, "height": top} if kind == "cylinder"
                else {"polygon": [[35, 0], [65, 0], [65, 60], [35, 60]], "top": top})
    return parse_scenario({
        "name": f"{kind}-{top}-{uavs}", "bounds": {"x": [0, 100], "y": [0, 60], "z": [0, 45]},
        "start": [5, 30, 30], "target": [95, 30, 30], "altitude": {"min": 28, "max": 32},
        "formation": {"offsets": FORMATIONS[uavs], "uav_radius": 0.5}, "obstacles": [obstacle],
    }, source="family.yaml")


def single_uav_over(top=31.5, radius=15.0):
    """One UAV (r_Q = 0.5, r_F = 0), one cylinder at the origin of a 100 m box."""
    return parse_scenario({
        "name": "over", "bounds": {"x": [-50, 50], "y": [-50, 50], "z": [0, 45]},
        "start": [-45, 0, 30], "target": [45, 0, 30], "altitude": {"min": 28, "max": 32},
        "formation": {"offsets": [[0, 0, 0]], "uav_radius": 0.5},
        "obstacles": [{"center": [0, 0, 0], "radius": radius, "height": top}],
    }, source="over.yaml")


def test_the_paper_zone_misses_the_corner_above_a_top_and_the_default_does_not():
    # Hand-worked: cylinder r = 15, top H = 31.5, one UAV (m = r_Q = 0.5). A level leg at z = 31.9 passing
    # 15.4 m from the axis: the paper's r_s = 0.5 + √(15² + 31.5²) = 35.389 < d = √(15.4² + 31.9²) = 35.423, so
    # V = 0; but 31.9 ≤ top + r_Q and 15.4 − 15 = 0.4 < r_Q: the certificate refuses it. The default (union)
    # sees the exact zone: V = 1 − 15.4/15.5 at the tangent point, > 0.
    site = single_uav_over()
    assert 0.5 + math.hypot(15, 31.5) < math.hypot(15.4, 31.9)
    leg = np.array([[[-10.0, 15.4, 31.9], [10.0, 15.4, 31.9]]])
    assert PathCost(site, violation="paper").terms(leg).violation[0] == 0.0
    assert not certify(leg, site).feasible
    union = PathCost(site, violation="union", subdivisions=2).terms(leg).violation[0]
    # the two half-legs both end at the tangent point (0, 15.4): each has ρ = 15.4; J2 = ΣV / (m·K) = ΣV / 2
    assert union == pytest.approx((1 - 15.4 / (15.5 + 1e-6)), rel=1e-6)


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_zero_union_violation_means_certified_on_random_paths(kernel):
    # Paths crowding the top corner of a cylinder (r = 6) and of a prism, for 1-5 UAVs: every path that the
    # default model scores J2 = 0 passes the certificate's obstacle check (no conflict), and some paths do score 0.
    rng = np.random.default_rng(7)
    for kind in ("cylinder", "prism"):
        for uavs in FORMATIONS:
            site = family_site(kind, TOPS["inside"], uavs, radius=6.0)
            cost = PathCost(site, violation="union", kernel=kernel)
            line = np.linspace([5, 30, 30], [95, 30, 30], 6)
            nodes = line + rng.normal(0, 1, (400, 6, 3)) * [8, 8, 4] + [0, 0, 4]
            nodes[:, [0, -1]] = line[[0, -1]]
            zero = cost.terms(nodes).violation == 0
            assert zero.sum() >= 10, (kind, uavs)
            for centroid in nodes[zero]:
                paths = uav_paths(centroid[None], site.offsets, "fixed")[0]
                assert not certify(paths, site).conflicts, (kind, uavs, centroid)


@pytest.mark.parametrize("uavs", sorted(FORMATIONS))
@pytest.mark.parametrize("top", sorted(TOPS))
@pytest.mark.parametrize("kind", ["cylinder", "prism"])
def test_the_default_planner_is_certified_over_tops_near_the_band(kind, top, uavs):
    # The family of docs/model.md: tops just below, inside and just above the band, 1-5 UAVs; the default planner
    # (small budget: 40 particles × 80 iterations, 4 waypoints, one run) is certified on 10 of 10 seeds, by its
    # own optimised path (not the corridor fallback).
    site = family_site(kind, TOPS[top], uavs)
    for seed in range(10):
        made = plan(site, seed=seed, particles=40, iterations=80, waypoints=4)
        assert made.settings.violation == "union" and made.settings.restarts == 1
        assert made.feasible and made.status != "corridor-fallback", (seed, made.certificate.describe(
            [f"uav{n}" for n in range(uavs)]))


def test_paper_model_plans_fail_the_certificate_where_the_default_does_not():
    # The case in small: one UAV over a wide building whose top (31.5 m) is inside the band: the paper
    # model's plans fly through the corner of the certificate's zone on every seed tried; the default's do not.
    site = family_site("prism", TOPS["inside"], 1)
    paper = [plan(site, seed=s, particles=40, iterations=80, waypoints=4, violation="paper") for s in range(3)]
    assert all(p.cost["violation"] == 0.0 and not p.feasible for p in paper)
    default = [plan(site, seed=s, particles=40, iterations=80, waypoints=4) for s in range(3)]
    assert all(p.feasible for p in default)


def write_ridge(path, crest: float):
    """A 101 × 61 raster of 1 m pixels (frame: pixels) with a parabolic ridge across its whole width: height
    crest·(1 − ((x − 50)/15)²) for |x − 50| < 15, else 0."""
    import rasterio
    from affine import Affine

    x = np.arange(101.0)
    heights = np.tile(crest * np.clip(1 - ((x - 50) / 15) ** 2, 0, None), (61, 1)).astype("float32")
    with rasterio.open(path, "w", driver="GTiff", width=101, height=61, count=1, dtype="float32",
                       crs="EPSG:32756", transform=Affine.translation(300000, 6250061) @ Affine.scale(1, -1)) as dem:
        dem.write(heights, 1)
    return path


def ridge_site(dem, uavs: int):
    return parse_scenario({
        "name": "ridge", "bounds": {"x": [1, 100], "y": [1, 60], "z": [0, 45]},
        "start": [5, 30, 30], "target": [95, 30, 30], "altitude": {"min": 28, "max": 32},
        "formation": {"offsets": FORMATIONS[uavs], "uav_radius": 0.5},
        "obstacles": [{"center": [90, 55, 0], "radius": 1, "height": 5}],
        "terrain": {"dem": str(dem), "frame": "pixels", "clearance": 1.0},
    }, source=dem.parent / "ridge.yaml")


@pytest.fixture(scope="module")
def ridges(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ridges")
    return {name: write_ridge(folder / f"{name}.tif", top) for name, top in TOPS.items()}


@pytest.mark.parametrize("uavs", [1, 3, 5])
@pytest.mark.parametrize("top", sorted(TOPS))
def test_the_default_planner_is_certified_over_a_ridge_near_the_band(ridges, top, uavs):
    # Terrain in the family: a ridge across the whole space (crest below, inside, above the band), clearance 1 m.
    # The default model's terrain term (cost.TerrainGuard) bounds every UAV segment over the cells it crosses, as
    # the certificate does; 20 particles × 40 iterations, 3 waypoints, one run: certified on 10 of 10 seeds. (With
    # violation: paper, J3 = ∞ near the ground, and every plan over a crest inside or above the band is infinite.)
    site = ridge_site(ridges[top], uavs)
    for seed in range(10):
        made = plan(site, seed=seed, particles=20, iterations=40, waypoints=3)
        assert made.feasible and made.status != "corridor-fallback", (seed, made.certificate.describe(
            [f"uav{n}" for n in range(uavs)]))


def test_zero_union_violation_means_clear_of_the_terrain_on_random_paths(ridges):
    rng = np.random.default_rng(3)
    for uavs in (1, 3, 5):
        site = ridge_site(ridges["inside"], uavs)
        cost = PathCost(site, violation="union")
        line = np.linspace([5, 30, 30], [95, 30, 30], 5)
        nodes = line + rng.normal(0, 1, (300, 5, 3)) * [6, 6, 3] + [0, 0, 3]
        nodes[:, [0, -1]] = line[[0, -1]]
        zero = cost.terms(nodes).violation == 0
        assert 10 <= zero.sum() < len(nodes), uavs
        for centroid in nodes[zero]:
            certificate = certify(uav_paths(centroid[None], site.offsets, "fixed")[0], site)
            assert not certificate.ground and not certificate.conflicts, (uavs, centroid)
