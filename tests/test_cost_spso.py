"""The SPSO benchmark's cost on its published site: a plan's cost recomputed from the site README's facts alone (its
own loops, the DEM read with rasterio), and the planned path above the ground and clear of every threat."""

import json
import math

import numpy as np
import pytest
import rasterio

from thetaplan.cost_spso import SpsoCost
from thetaplan.kernels.policy import numba_available
from thetaplan.planner import plan
from thetaplan.site.load import embedded_scenario_path, load_scenario

SITE = "christmas-island-spso"
# README facts: start/end (x, y, z above ground), band, threats (x, y, R), drone size 1, danger distance 10.
START, END = (200, 100, 150), (800, 800, 150)
Z_MIN, Z_MAX = 100, 200
THREATS = [(400, 500, 80), (600, 200, 70), (500, 350, 80), (350, 200, 70), (700, 550, 70), (650, 750, 80)]


def read_terrain():
    path = embedded_scenario_path(SITE).parent / "sites" / "christmas-island" / "ChrismasTerrain.tif"
    with rasterio.open(path) as dem:
        h = dem.read(1).astype(float)
    h[h < 0] = 0.0
    return h


def matlab_round(v):
    return math.floor(v + 0.5)  # half away from zero, for the positive pixel coordinates


def point_segment(p, a, b):
    """Horizontal distance from point p to segment a–b."""
    ax, ay, bx, by = a[0], a[1], b[0], b[1]
    dx, dy = bx - ax, by - ay
    if dx == 0 and dy == 0:
        return math.hypot(p[0] - ax, p[1] - ay)
    if (ax - bx) * (p[0] - bx) + (ay - by) * (p[1] - by) >= 0 and dx * (p[0] - ax) + dy * (p[1] - ay) >= 0:
        return abs(dx * (p[1] - ay) - dy * (p[0] - ax)) / math.hypot(dx, dy)
    return min(math.hypot(p[0] - ax, p[1] - ay), math.hypot(p[0] - bx, p[1] - by))


def spso_cost_by_loops(x, y, z_rel, H):
    """J = 5·J1 + J2 + 10·J3 + J4 of the path (start, free nodes, end), z above the ground, from the README."""
    xs, ys, zs = [START[0], *x, END[0]], [START[1], *y, END[1]], [START[2], *z_rel, END[2]]
    N = len(xs)
    z_abs = [zs[i] + H[matlab_round(ys[i]) - 1, matlab_round(xs[i]) - 1] for i in range(N)]
    j1 = sum(math.dist((xs[i], ys[i], z_abs[i]), (xs[i + 1], ys[i + 1], z_abs[i + 1])) for i in range(N - 1))
    j2 = 0.0
    for tx, ty, r in THREATS:
        for i in range(N - 1):
            d = point_segment((tx, ty), (xs[i], ys[i]), (xs[i + 1], ys[i + 1]))
            j2 += 0.0 if d > r + 1 + 10 else (math.inf if d < r + 1 else r + 1 + 10 - d)
    j3 = sum(math.inf if zr < 0 else abs(zr - (Z_MIN + Z_MAX) / 2) for zr in z_rel)
    j4 = 0.0
    for i in range(N - 2):
        for j in range(i, -1, -1):
            s1 = (xs[j + 1] - xs[j], ys[j + 1] - ys[j])
            if s1 != (0, 0):
                break
        for j in range(i, N - 2):
            s2 = (xs[j + 2] - xs[j + 1], ys[j + 2] - ys[j + 1])
            if s2 != (0, 0):
                break
        climb1 = math.degrees(math.atan2(z_abs[i + 1] - z_abs[i], math.hypot(*s1)))
        climb2 = math.degrees(math.atan2(z_abs[i + 2] - z_abs[i + 1], math.hypot(*s2)))
        turn = math.degrees(math.atan2(abs(s1[0] * s2[1] - s1[1] * s2[0]), s1[0] * s2[0] + s1[1] * s2[1]))
        j4 += (turn if turn > 45 else 0.0) + (abs(climb2 - climb1) if abs(climb2 - climb1) > 45 else 0.0)
    return 5 * j1 + j2 + 10 * j3 + j4


@pytest.fixture(scope="module")
def site():
    return load_scenario(embedded_scenario_path(SITE))


@pytest.fixture(scope="module")
def planned(site, tmp_path_factory):
    p = plan(site, particles=60, iterations=40, seed=0)
    return json.loads(p.write(tmp_path_factory.mktemp("spso") / "plan.json").read_text()), p


def test_a_planned_paths_cost_agrees_with_the_readme_by_loops(planned):
    data, _ = planned
    H = read_terrain()
    nodes = np.array(data["centroid"])
    assert data["settings"]["cost"] == "spso" and len(nodes) == 12
    assert nodes[0, :2].tolist() == [200, 100] and nodes[-1, :2].tolist() == [800, 800]
    ground = [H[matlab_round(y) - 1, matlab_round(x) - 1] for x, y, _ in nodes]
    assert nodes[0, 2] == pytest.approx(150 + ground[0]) and nodes[-1, 2] == pytest.approx(150 + ground[-1])
    z_rel = [z - g for (_, _, z), g in zip(nodes[1:-1], ground[1:-1])]
    want = spso_cost_by_loops(nodes[1:-1, 0], nodes[1:-1, 1], z_rel, H)
    assert math.isfinite(want)
    assert data["cost"]["total"] == pytest.approx(want, rel=1e-9)


def test_the_planned_path_never_goes_below_ground_or_into_a_threat(planned, site):
    data, p = planned
    assert p.feasible and not p.certificate.ground
    nodes = np.array(data["centroid"])
    for a, b in zip(nodes[:-1], nodes[1:]):
        for tx, ty, r in THREATS:
            assert point_segment((tx, ty), a, b) > r + 1
    H = read_terrain()
    for a, b in zip(nodes[:-1], nodes[1:]):  # densely sampled, the nearest cell: an independent look
        for t in np.linspace(0, 1, 2001):
            x, y, z = a + t * (b - a)
            assert z > H[matlab_round(y) - 1, matlab_round(x) - 1]


def test_the_infinities_are_kept(site):
    cost = SpsoCost(site)
    line = np.linspace(site.start_point, site.target_point, 12)[None]
    into_threat = line.copy()
    into_threat[0, 5, :2] = [400, 500]  # a node on a threat's axis
    underground = line.copy()
    underground[0, 5, 2] = 0.0
    t = cost.terms(np.concatenate([into_threat, underground]))
    assert t.violation[0] == math.inf and t.altitude[1] == math.inf and np.all(np.isinf(t.total))


@pytest.mark.skipif(not numba_available(), reason="no numba")
@pytest.mark.parametrize("threads", [2, 3])
def test_the_threaded_kernel_gives_the_serial_kernel_s_bits(site, planned, threads, monkeypatch):
    """The swarm split into ``threads`` slices (uneven: 81 paths), inside and outside the threats, above and below
    the ground: every term the serial kernel's bits."""
    from thetaplan.kernels import policy

    rng = np.random.default_rng(7)
    nodes = rng.uniform([1, 1, 0], [1045, 879, 600], size=(81, 12, 3))
    nodes[:10] = planned[1].centroid
    cost = SpsoCost(site, kernel="numba")
    monkeypatch.setenv(policy.THREADS_ENV, "1")
    serial = cost.terms(nodes)
    monkeypatch.setenv(policy.THREADS_ENV, str(threads))
    monkeypatch.setattr(policy, "PATHS_PER_THREAD", 1)
    assert policy.cost_threads(len(nodes)) == threads
    threaded = cost.terms(nodes)
    for name in ("length", "violation", "altitude", "smoothness", "total"):
        np.testing.assert_array_equal(getattr(threaded, name), getattr(serial, name), err_msg=name)
    assert np.isfinite(serial.total).any() and np.isinf(serial.total).any()


@pytest.mark.skipif(not numba_available(), reason="no numba")
def test_numba_equals_numpy_and_a_per_path_loop(site, planned):
    rng = np.random.default_rng(4)
    nodes = rng.uniform([1, 1, 0], [1045, 879, 600], size=(80, 12, 3))
    nodes[:, 0], nodes[:, -1] = site.start_point, site.target_point
    nodes[:10] = planned[1].centroid  # clear of the threats; other heights above the ground: finite costs
    nodes[:10, 1:-1, 2] = site.ground_height(nodes[:10, 1:-1, :2]) + rng.uniform(20, 280, size=(10, 10))
    nodes[10:40] = nodes[10:40, [0, 0, 1, 2, 3, 3, 3, 4, 5, 6, 11, 11]]  # zero-length legs (also at the ends)
    nodes[40:45, 5:7, :2] = nodes[40:45, 4:5, :2]  # vertical legs: projections of length zero
    a = SpsoCost(site, kernel="numpy").terms(nodes)
    b = SpsoCost(site, kernel="numba").terms(nodes)
    for name in ("length", "violation", "altitude", "smoothness", "total"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-12, err_msg=name)
    assert np.isfinite(a.total).any() and np.isinf(a.total).any() and (a.smoothness > 0).any()
    H = read_terrain()
    for n in nodes[:10]:
        ground = [H[matlab_round(y) - 1, matlab_round(x) - 1] for x, y, _ in n[1:-1]]
        want = spso_cost_by_loops(n[1:-1, 0], n[1:-1, 1], n[1:-1, 2] - ground, H)
        assert SpsoCost(site, kernel="numba")(n[None])[0] == pytest.approx(want, rel=1e-9)
