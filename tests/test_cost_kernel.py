"""The cost kernels: numpy and numba agree with each other, with the direct translation of the paper's equations
(benchmarks/reference_cost.py) and with a per-path loop, on random swarms and on the edge cases of the pruning."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from thetaplan import cost as cost_module
from thetaplan.cost import PathCost
from thetaplan.errors import InputError
from thetaplan.kernels import policy
from thetaplan.kernels.policy import KERNEL_ENV, PATHS_PER_THREAD, THREADS_ENV, numba_available, resolve_kernel
from thetaplan.site.load import parse_scenario
from thetaplan.site.schema import Weights

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from reference_cost import ReferenceCost  # noqa: E402

KERNELS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(not numba_available(), reason="no numba"))]
MODELS = ["paper", "exact"]
TERMS = ("length", "violation", "altitude", "total")


def site(obstacles, offsets=((1, 0, 0), (-1, 0, 0)), band=(10, 30), **changes):
    """A 100 × 100 × 50 box; r_F = 1 and r_Q = 0.5 (r_Q + r_F = 1.5) with the default offsets. The band applies to
    the centroid, as in the paper's code that the reference translates; ``changes`` replace top-level keys."""
    return parse_scenario({
        "name": "kernel-test",
        "bounds": {"x": [0, 100], "y": [0, 100], "z": [0, 50]},
        "start": [10, 10, 20],
        "target": [90, 90, 20],
        "altitude": {"min": band[0], "max": band[1], "applies_to": "centroid"},
        "obstacles": [{"center": list(c), "radius": r, "height": h} for c, r, h in obstacles],
        "formation": {"offsets": [list(o) for o in offsets], "uav_radius": 0.5},
        **changes,
    }, source="kernel-test.yaml")


ONE = site([((50, 50, 0), 4, 20)])


def forest(rng, k):
    """``k`` cylinders of random radius, base height and top, some on raised ground (base z > 0)."""
    centers = np.column_stack([rng.uniform(0, 100, k), rng.uniform(0, 100, k), rng.choice([0.0, 0.0, 5.0], k)])
    tops = centers[:, 2] + rng.uniform(5, 45, k)
    radii = rng.uniform(1, 8, k)
    # keep the start (10, 10) and target (90, 90) outside every cylinder, as the scenario loader requires
    ends = np.array([[10.0, 10.0], [90.0, 90.0]])
    gap = np.linalg.norm(centers[:, None, :2] - ends[None], axis=2).min(axis=1)
    keep = gap > radii + 1.0
    return site([(c, float(r), float(t)) for c, r, t in zip(centers[keep], radii[keep], tops[keep])])


def edge_swarm(scenario, rng, n=60, legs=5):
    """Random paths plus the cases the bounds must get right: legs through an axis, beside it, vertical, of zero
    length, flat exactly at the exact model's z limits and the band's limits, above tops, at and below ground."""
    nodes = rng.uniform([-10, -10, -3], [110, 110, 55], size=(n, legs + 1, 3))
    c, top = scenario.centers[0], scenario.tops[0]
    margin = 0.5 + float(np.max(np.linalg.norm(scenario.offsets, axis=1)))
    z_cases = [c[2] + 1, top - 1, top, top + margin, top + 2 * margin, c[2] - margin, 10.0, 30.0, 0.0, -1.0]
    for i, z in enumerate(z_cases):
        nodes[i, 0] = [c[0], c[1] - 15, z]
        nodes[i, 1] = [c[0], c[1] + 15, z]  # flat through the axis
        nodes[i, 2] = [c[0] + 3, c[1] + 15, z + 5]  # rising beside it
    nodes[10, 1:3] = [c[0] + 2, c[1], 5], [c[0] + 2, c[1], 40]  # vertical leg beside the axis
    nodes[11, 1] = nodes[11, 2] = [c[0], c[1] + 1, 15]  # zero-length leg inside the cylinder
    nodes[12, :, 2] = rng.uniform(10, 30, legs + 1)  # all in the band: J3 = 0
    nodes[13, :, 2] = 55.0  # above every top (≤ 50 m) by more than any safe distance: J2 = 0
    return nodes


def random_case(seed):
    rng = np.random.default_rng(seed)
    scenario = forest(rng, int(rng.integers(2, 25)))
    return scenario, edge_swarm(scenario, rng, legs=int(rng.integers(1, 12)))


def assert_terms_close(a, b, rtol):
    for name in TERMS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=rtol, atol=0, err_msg=name)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("seed", range(6))
def test_kernel_equals_the_reference_translation(seed, kernel, model):
    scenario, nodes = random_case(seed)
    for subdivisions in (1, 3, 8):
        ref = ReferenceCost(scenario, Weights(), model, subdivisions).terms(nodes)
        got = PathCost(scenario, Weights(), model, subdivisions, kernel=kernel).terms(nodes)
        assert_terms_close(got, ref, rtol=1e-9)
        assert np.array_equal(got.violation == 0, ref.violation == 0), "a pruned pair changed J2 = 0"


def both_kernels_agree(scenario, nodes, model):
    """The numba kernel's terms equal the numpy kernel's to 1e-12 relative; returns the numpy ones."""
    a = PathCost(scenario, Weights(), model, 8, kernel="numpy").terms(nodes)
    assert_terms_close(PathCost(scenario, Weights(), model, 8, kernel="numba").terms(nodes), a, rtol=1e-12)
    return a


@pytest.mark.skipif(not numba_available(), reason="no numba")
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("seed", range(6, 12))
def test_numba_equals_numpy(seed, model):
    a = both_kernels_agree(*random_case(seed), model)
    assert np.isinf(a.altitude).any() and (a.violation > 0).any() and (a.violation == 0).any()  # cases exercised


@pytest.mark.skipif(not numba_available(), reason="no numba")
def test_the_compiled_weighting_is_numpy_s_bits():
    """J2 and J of the compiled kernels' last loop are NumPy's operations in NumPy's order: the same bits, with
    infinities (J3 under the clearance) and a zero weight on one (0·∞ = NaN in both)."""
    from thetaplan.kernels.cost_numba import weighted_terms

    rng = np.random.default_rng(4)
    j1, v_sum, j3 = rng.uniform(50, 200, 64), rng.exponential(1.0, 64), rng.exponential(0.5, 64)
    v_sum[::5], j3[::7] = 0.0, np.inf
    for weights in ((1.0, 100.0, 10.0), (0.37, 1e3, 0.0)):
        j2, total = weighted_terms(j1, v_sum, j3, 88 * 10, *weights)
        np.testing.assert_array_equal(j2, v_sum / 880)
        with np.errstate(invalid="ignore"):
            np.testing.assert_array_equal(total, weights[0] * j1 + weights[1] * (v_sum / 880) + weights[2] * j3)
    assert np.isnan(total[::7]).all() and np.isfinite(total[1:7]).all()


def assert_batch_equals_loop(scenario, nodes, model, kernel):
    """``(n, L, 3)`` → ``(n,)`` of one call equals n calls of one path each (scipy's test_vectorized)."""
    cost = PathCost(scenario, Weights(), model, 8, kernel=kernel)
    batch = cost.terms(nodes)
    for i in range(len(nodes)):
        one = cost.terms(nodes[i : i + 1])
        for name in TERMS:
            np.testing.assert_allclose(getattr(one, name)[0], getattr(batch, name)[i], rtol=1e-13, atol=0)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("kernel", KERNELS)
def test_vectorised_cost_equals_a_per_path_loop(kernel, model):
    assert_batch_equals_loop(*random_case(12), model, kernel)


def test_numpy_kernel_in_chunks_gives_the_same_costs(monkeypatch):
    scenario, nodes = random_case(13)
    cost = PathCost(scenario, Weights(), "paper", 8, kernel="numpy")
    whole = cost.terms(nodes)
    monkeypatch.setattr(cost_module, "_CHUNK_ELEMENTS", 1)  # one particle at a time
    assert_terms_close(cost.terms(nodes), whole, rtol=1e-13)


@pytest.mark.parametrize("model", ["paper", "exact", "union"])
def test_the_spread_prune_constants_give_the_same_costs_bit_for_bit(model):
    # The first evaluation of a shape prunes with the (K,) constants, later ones with them spread over the legs ×
    # obstacles array (cost.Zone.bounds): the same numbers, on the edge cases of random_case.
    scenario, nodes = random_case(14)
    cost = PathCost(scenario, Weights(), model, 8, kernel="numpy")
    first, second, third = (cost.terms(nodes) for _ in range(3))
    zone = cost.zones[0]
    spread = zone.bounds((len(nodes), nodes.shape[1] - 1, len(cost.table)))
    assert spread.cx.shape == (len(nodes), nodes.shape[1] - 1, len(cost.table)) and zone.constants.cx.ndim == 1
    for later in (second, third):
        assert np.array_equal(later.total, first.total) and np.array_equal(later.violation, first.violation)


@pytest.mark.parametrize("kernel", KERNELS)
def test_paper_zone_edge_by_hand(kernel):
    # A horizontal leg at z = 10, h from the axis of the cylinder (r = 4, base z 0, top 20), m = r_Q + r_F = 1.5:
    # V > 0 ⟺ √(h² + 10²) < 1.5 + √116 ⟺ h² < 16 + 2.25 + 3·√116 = 50.5609 (h < 7.1106).
    cost = PathCost(ONE, Weights(), "paper", 1, kernel=kernel)
    inside = cost.terms(np.array([[[43.0, 7.0 + 50, 10], [57.0, 7.0 + 50, 10]]]))  # midpoint (50, 57, 10)
    assert inside.violation[0] == pytest.approx(1 - math.sqrt(149) / (1.5 + math.sqrt(116)), rel=1e-12)  # 0.00519
    assert cost.terms(np.array([[[43.0, 57.2, 10], [57.0, 57.2, 10]]])).violation[0] == 0.0


@pytest.mark.parametrize("kernel", KERNELS)
def test_exact_zone_edge_by_hand(kernel):
    # Exact model: V = 1 − ρ/(4 + 1.5) for ρ < 5.5 within z ∈ [−1.5, 21.5].
    cost = PathCost(ONE, Weights(), "exact", 2, kernel=kernel)
    near = cost.terms(np.array([[[40.0, 55.4, 21.4], [60.0, 55.4, 21.4]]]))
    assert near.violation[0] == pytest.approx(1 - 5.4 / 5.5, rel=1e-12)  # both segments touch ρ = 5.4
    assert cost.terms(np.array([[[40.0, 55.6, 10], [60.0, 55.6, 10]]])).violation[0] == 0.0
    assert cost.terms(np.array([[[40.0, 50.0, 21.6], [60.0, 50.0, 21.6]]])).violation[0] == 0.0  # above top + m
    # climbing over the top: segment 1 (y 44 → 50, z 16.5 → 22.5) counts up to z = 21.5, i.e. y = 49, ρ = 1;
    # segment 2 (z 22.5 → 28.5) is wholly above.
    climb = cost.terms(np.array([[[50.0, 44.0, 16.5], [50.0, 56.0, 28.5]]]))
    assert climb.violation[0] == pytest.approx(0.5 * (1 - 1 / 5.5), rel=1e-12)


@pytest.mark.parametrize("kernel", KERNELS)
def test_ground_and_band_by_hand(kernel):
    cost = PathCost(ONE, Weights(), "paper", 4, kernel=kernel)
    t = cost.terms(np.array([[[10.0, 10, 5], [10, 30, 5]], [[10.0, 10, 0], [10, 30, 5]], [[10.0, 10, 20], [10, 30, 20]]]))
    assert t.altitude[0] == pytest.approx(25.0)  # 5 nodes, each 5 m below the band's floor
    assert t.altitude[1] == math.inf and t.total[1] == math.inf
    assert t.altitude[2] == 0.0


def test_kernel_choice(monkeypatch):
    monkeypatch.setenv(KERNEL_ENV, "numpy")
    assert resolve_kernel() == "numpy" and PathCost(ONE).kernel == "numpy"
    monkeypatch.setenv(KERNEL_ENV, "fortran")
    with pytest.raises(InputError, match="THETAPLAN_KERNEL: unknown kernel 'fortran'"):
        resolve_kernel()
    monkeypatch.delenv(KERNEL_ENV)
    monkeypatch.setattr(policy, "numba_available", lambda: False)
    assert resolve_kernel() == "numpy"
    with pytest.raises(InputError, match="kernel: the numba kernel needs numba"):
        resolve_kernel("numba")


@pytest.mark.parametrize("model", ["paper", "exact", "union"])
@pytest.mark.parametrize("seed", range(4))
def test_the_swarm_prune_drops_only_pairs_every_path_prunes(seed, model, monkeypatch):
    """Swarms about one path of the edge cases (through an axis, at the zones' heights, vertical, zero-length; spread
    from 0 to 3 m, one with a NaN): every pair outside cost.swarm_candidates is pruned by every path's own test, and
    the numpy kernel's terms are the bits of the kernel without it."""
    scenario, nodes = random_case(seed)
    rng = np.random.default_rng(seed)
    cost = PathCost(scenario, Weights(), model, 8, kernel="numpy")
    used = 0
    for centre in range(0, 14, 3):
        for spread in (0.0, 1e-9, 0.05, 0.5, 3.0):
            swarm = nodes[centre][None] + rng.normal(0, spread, (40, *nodes.shape[1:]))
            if spread == 0.5:
                swarm[7, 2, 1] = np.nan
            candidates = cost_module.swarm_candidates(swarm, cost.zones)
            if candidates is not None:
                used += 1
                leg, k, any_near = candidates
                near = np.zeros((swarm.shape[1] - 1, len(cost.table)), dtype=bool)
                near[leg, k] = True
                h2 = cost_module.leg_axis_distance2(swarm[:, :-1], swarm[:, 1:] - swarm[:, :-1], cost.table)
                for zone, zone_near in zip(cost.zones, any_near):
                    kept = ~cost_module._prune(zone)(h2, swarm[:, :-1, 2:3], swarm[:, 1:, 2:3], zone.constants)
                    assert not kept[:, ~near].any() and (zone_near or not kept.any())
            with np.errstate(invalid="ignore"):
                pruned_first = cost.terms(swarm)
                monkeypatch.setattr(cost_module, "SWARM_PRUNE_PATHS", 10**9)
                full = cost.terms(swarm)
                monkeypatch.setattr(cost_module, "SWARM_PRUNE_PATHS", 16)
            for name in TERMS:
                np.testing.assert_array_equal(getattr(pruned_first, name), getattr(full, name), err_msg=name)
    assert used >= 8, "the swarm prune was hardly exercised"


def test_cost_threads(monkeypatch):
    """One thread per PATHS_PER_THREAD paths, at most THETAPLAN_THREADS (else numba's count); one off the main thread
    and in a forked child; a setting that is no positive whole number is an input error naming the variable."""
    import threading

    p = PATHS_PER_THREAD
    monkeypatch.setattr(policy, "_numba_threads", lambda: 2)
    monkeypatch.delenv(THREADS_ENV, raising=False)
    assert [policy.cost_threads(n) for n in (1, 2 * p - 1, 2 * p, 100 * p)] == [1, 1, 2, 2]
    monkeypatch.setenv(THREADS_ENV, "3")
    assert [policy.cost_threads(n) for n in (2 * p, 3 * p, 100 * p)] == [2, 3, 3]
    seen = []
    worker = threading.Thread(target=lambda: seen.append(policy.cost_threads(100 * p)))
    worker.start()
    worker.join()
    assert seen == [1]
    monkeypatch.setattr(policy, "_forked", [True])
    assert policy.cost_threads(100 * p) == 1
    monkeypatch.setattr(policy, "_forked", [])
    for bad in ("0", "two", "-2", ""):
        monkeypatch.setenv(THREADS_ENV, bad)
        with pytest.raises(InputError, match="THETAPLAN_THREADS: expected a positive whole number of threads"):
            policy.cost_threads(100 * p)


@pytest.mark.skipif(not numba_available(), reason="no numba")
@pytest.mark.parametrize("model", ["paper", "exact", "union"])
@pytest.mark.parametrize("threads", [2, 3, 7])
def test_the_threaded_kernel_gives_the_serial_kernel_s_bits(threads, model, monkeypatch):
    """Paths split in ``threads`` slices (uneven: 130 paths) give every term the serial kernel's bits."""
    scenario = random_case(14)[0]
    nodes = edge_swarm(scenario, np.random.default_rng(14), n=130, legs=7)
    cost = PathCost(scenario, Weights(), model, 8, kernel="numba")
    monkeypatch.setenv(THREADS_ENV, "1")
    serial = cost.terms(nodes)
    monkeypatch.setenv(THREADS_ENV, str(threads))
    monkeypatch.setattr(policy, "PATHS_PER_THREAD", 1)
    assert policy.cost_threads(len(nodes)) == threads
    threaded = cost.terms(nodes)
    for name in TERMS:
        np.testing.assert_array_equal(getattr(threaded, name), getattr(serial, name), err_msg=name)


@pytest.mark.skipif(not numba_available(), reason="no numba")
def test_a_child_forked_after_threaded_kernels_runs_them_on_one_thread(monkeypatch):
    """GNU OpenMP's pool does not survive a fork: numba ends a forked child that starts a parallel region. After
    threaded calls here, a forked child computes the same costs (on one thread) and exits normally."""
    import os
    import signal
    import time

    scenario, nodes = random_case(15)
    nodes = np.concatenate([nodes] * 3)
    cost = PathCost(scenario, Weights(), "paper", 8, kernel="numba")
    monkeypatch.setenv(THREADS_ENV, "2")
    monkeypatch.setattr(policy, "PATHS_PER_THREAD", 1)
    expected = cost.terms(nodes).total  # on two threads: the pool is running
    pid = os.fork()
    if pid == 0:  # the child: never back into pytest
        ok = policy.cost_threads(len(nodes)) == 1 and np.array_equal(cost.terms(nodes).total, expected)
        os._exit(0 if ok else 3)
    deadline = time.monotonic() + 60
    while (done := os.waitpid(pid, os.WNOHANG))[0] == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    if done[0] == 0:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        pytest.fail("the forked child hung")
    assert os.waitstatus_to_exitcode(done[1]) == 0


@pytest.mark.parametrize("model, h_edge, z", [("paper", math.sqrt(18.25 + 3 * math.sqrt(116)), 10.0),
                                              ("exact", 5.5, 10.0), ("exact", 0.0, 21.5)])
@pytest.mark.parametrize("kernel", KERNELS)
def test_sweep_across_the_zone_edge_matches_the_reference(kernel, model, h_edge, z):
    # Legs at horizontal distance h (or height z) a hair inside and outside the zone's edge: the pruning bound
    # must never drop a pair that the reference counts, nor keep a different value.
    h = h_edge + np.linspace(-1e-3, 1e-3, 201)
    zs = z + np.linspace(-1e-3, 1e-3, 201) if h_edge == 0.0 else np.full_like(h, z)
    y = 50.0 + h
    nodes = np.stack([np.column_stack([np.full_like(h, 40.0), y, zs]), np.column_stack([np.full_like(h, 60.0), y, zs])],
                     axis=1)
    ref = ReferenceCost(ONE, Weights(), model, 3).terms(nodes)  # the middle segment's midpoint is at x = 50
    got = PathCost(ONE, Weights(), model, 3, kernel=kernel).terms(nodes)
    assert_terms_close(got, ref, rtol=1e-9)
    assert 0 < np.count_nonzero(ref.violation) < len(h)
    assert np.array_equal(got.violation == 0, ref.violation == 0)


@pytest.mark.skipif(not numba_available(), reason="no numba")
def test_uavs_at_equal_height_offsets_share_one_band_sum_with_numpy_s_bits():
    """The fused numba kernel sums J3 once for UAVs whose z offsets are equal (here three of four; one is higher):
    its J3 is the separate band kernel's, which sums every UAV, bit for bit, and the numpy kernel's to 1e-12, with
    legs in and out of the band and below the ground."""
    offsets = ((1, 0, 0), (-1, 0, 0), (0, 1, 2), (0, -1, 0))
    scenario = site([((50, 50, 0), 4, 20)], offsets=offsets, band=(12, 28))
    scenario = scenario.model_copy(update={"altitude": scenario.altitude.model_copy(update={"applies_to": "each"})})
    nodes = edge_swarm(scenario, np.random.default_rng(21), n=80, legs=6)
    cost = PathCost(scenario, Weights(), "exact", 8, kernel="numba")
    assert list(cost._fused_dz) == [0, 0, 2, 0], "J3 is fused into the kernel's pass over the legs"
    np.testing.assert_array_equal(cost.terms(nodes).altitude, cost.band_sum(nodes))
    j3 = both_kernels_agree(scenario, nodes, "exact").altitude
    assert np.isinf(j3).any() and (j3 == 0).any() and (np.isfinite(j3) & (j3 > 0)).any()


@pytest.mark.skipif(not numba_available(), reason="no numba")
def test_segments_a_hair_from_the_exact_zone_s_edge_give_numpy_s_bits():
    """The numba kernel skips ``hypot`` for segments whose squared distance is beyond the safe distance's by a
    relative 1e-9: across the edge, to 1e-13 of it, its Σ V is the numpy kernel's bit for bit."""
    safe = 5.5  # r + r_Q + r_F: 4 + 1.5
    h = safe * (1 + np.concatenate([np.linspace(-1e-8, 1e-8, 101), np.linspace(-1e-12, 1e-12, 101)]))
    nodes = np.stack([np.column_stack([np.full_like(h, 40.0), 50.0 + h, np.full_like(h, 10.0)]),
                      np.column_stack([np.full_like(h, 60.0), 50.0 + h, np.full_like(h, 10.0)])], axis=1)
    got, want = (PathCost(ONE, Weights(), "exact", 3, kernel=k).terms(nodes) for k in ("numba", "numpy"))
    np.testing.assert_array_equal(got.violation, want.violation)
    assert 0 < np.count_nonzero(want.violation) < len(h)


@pytest.mark.parametrize("kernel", KERNELS)
def test_empty_swarm_and_integer_nodes(kernel):
    cost = PathCost(ONE, Weights(), "paper", 8, kernel=kernel)
    assert cost(np.empty((0, 4, 3))).shape == (0,)
    nodes = np.array([[[10, 10, 20], [50, 45, 20], [90, 90, 20]]])
    assert cost(nodes)[0] == cost(nodes.astype(float))[0]


# --- polygon prisms (docs/model.md, "Polygon prisms") ---

from test_polygons import CONCAVE, COURTYARD, SQUARE, prism_site, star  # noqa: E402

from thetaplan.cost import _prism_pairs, subdivide  # noqa: E402
from thetaplan.site.polygons import prism_table  # noqa: E402

BLOCK = prism_site([{"polygon": SQUARE, "top": 20}])  # m = r_Q + r_F = 1.5


def city(seed):
    """Prisms (star-shaped, one with a courtyard, one raised) among cylinders, and an edge-case swarm."""
    rng = np.random.default_rng(seed)
    prisms = [COURTYARD, CONCAVE] + [
        {"polygon": star(rng, c, 2, 7, int(rng.integers(3, 12))), "base": float(rng.choice([0.0, 4.0])),
         "top": float(rng.uniform(12, 45))} for c in ([28, 72], [72, 70], [30, 30])]
    s = prism_site(prisms, cylinders=[((50, 85, 0), 4, 30), ((85, 55, 0), 3, 15)])
    return s, edge_swarm(s, rng, legs=int(rng.integers(1, 9)))


def unpruned(scenario, nodes, model, subdivisions):
    """Σ of V over every segment and prism, no pruning (the kernels' pair function on all pairs)."""
    pts = subdivide(nodes, subdivisions)
    t = prism_table(scenario)
    margin = 1.5
    a, b = pts[:, :-1][:, :, None, :], pts[:, 1:][:, :, None, :]
    v = _prism_pairs(np.broadcast_to(a, (*a.shape[:2], len(t), 3)), np.broadcast_to(b, (*b.shape[:2], len(t), 3)),
                     t.table[None, None], t.padded[None, None], margin, model == "exact")
    return v.sum(axis=(1, 2))


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("seed", range(3))
def test_prism_kernels_equal_the_unpruned_sum(seed, kernel, model):
    scenario, nodes = city(seed)
    only_prisms = prism_site([scenario.obstacles[k].model_dump() for k in scenario.prism_ids])
    for subdivisions in (1, 4):
        got = PathCost(only_prisms, Weights(), model, subdivisions, kernel=kernel).terms(nodes)
        ref = unpruned(only_prisms, nodes, model, subdivisions) / ((nodes.shape[1] - 1) * subdivisions * 5)
        np.testing.assert_allclose(got.violation, ref, rtol=1e-12, atol=0)
        assert np.array_equal(got.violation == 0, ref == 0) and (ref > 0).any() and (ref == 0).any()


@pytest.mark.skipif(not numba_available(), reason="no numba")
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("seed", range(3, 6))
def test_numba_equals_numpy_with_prisms(seed, model):
    a = both_kernels_agree(*city(seed), model)
    assert (a.violation > 0).any() and (a.violation == 0).any()


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("kernel", KERNELS)
def test_vectorised_cost_equals_a_per_path_loop_with_prisms(kernel, model):
    assert_batch_equals_loop(*city(6), model, kernel)


@pytest.mark.parametrize("kernel", KERNELS)
def test_prism_exact_model_by_hand(kernel):
    # Square footprint [40, 60]², base 0, top 20; m = 1.5; V = max(1 − σ/m, 0) within z ∈ [−1.5, 21.5].
    cost = PathCost(BLOCK, Weights(), "exact", 1, kernel=kernel)
    j2 = lambda p, q: cost.terms(np.array([[p, q]], dtype=float)).violation[0]  # noqa: E731
    assert j2([30, 61, 10], [70, 61, 10]) == pytest.approx(1 - 1 / 1.5, rel=1e-12)  # 1 m beside the north face
    assert j2([30, 61.6, 10], [70, 61.6, 10]) == 0.0  # 1.6 m: outside the zone
    assert j2([50, 30, 10], [50, 45, 10]) == pytest.approx(1 + 5 / 1.5, rel=1e-12)  # ends 5 m deep inside
    assert j2([50, 30, 21.4], [50, 70, 21.4]) == pytest.approx(1.0, rel=1e-12)  # skims the roof: σ = 0
    assert j2([50, 30, 21.6], [50, 70, 21.6]) == 0.0  # above top + m


@pytest.mark.parametrize("kernel", KERNELS)
def test_prism_paper_model_by_hand(kernel):
    # The paper's zone about the footprint (r = 0): d = √(δ² + (z − base)²) < m + |z_c|; at z = 10 below the top,
    # δ² < m² + 2m·10 = 32.25 (δ < 5.679).
    cost = PathCost(BLOCK, Weights(), "paper", 1, kernel=kernel)
    j2 = lambda p, q: cost.terms(np.array([[p, q]], dtype=float)).violation[0]  # noqa: E731
    assert j2([30, 61, 10], [70, 61, 10]) == pytest.approx(1 - math.sqrt(101) / 11.5, rel=1e-12)
    assert j2([30, 65.6, 10], [70, 65.6, 10]) > 0 and j2([30, 65.7, 10], [70, 65.7, 10]) == 0.0
    assert j2([50, 30, 21], [50, 70, 21]) == pytest.approx(1 - 21 / 21.5, rel=1e-12)  # 1 m over the roof
    assert j2([50, 30, 21.6], [50, 70, 21.6]) == 0.0


@pytest.mark.parametrize("model, y_edge, z", [("paper", 60 + math.sqrt(32.25), 10.0), ("exact", 61.5, 10.0),
                                              ("exact", 50.0, 21.5)])
@pytest.mark.parametrize("kernel", KERNELS)
def test_prism_sweep_across_the_zone_edge(kernel, model, y_edge, z):
    # Legs a hair inside and outside the zone's edge: the pruning bound never drops a pair that counts.
    dy = np.linspace(-1e-3, 1e-3, 201)
    ys = y_edge + dy if z == 10.0 else np.full_like(dy, y_edge)
    zs = z + dy if z != 10.0 else np.full_like(dy, z)
    nodes = np.stack([np.column_stack([np.full_like(dy, 30.0), ys, zs]),
                      np.column_stack([np.full_like(dy, 70.0), ys, zs])], axis=1)
    got = PathCost(BLOCK, Weights(), model, 3, kernel=kernel).terms(nodes).violation
    ref = unpruned(BLOCK, nodes, model, 3) / 3
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0)
    assert 0 < np.count_nonzero(ref) < len(dy)
