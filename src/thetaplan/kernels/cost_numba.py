"""The compiled cost kernel (optional extra ``thetaplan[fast]``): J1, Σ V and J3 of a swarm, no big temporaries.

The same arithmetic as the numpy kernel in :mod:`thetaplan.cost`: every leg is tested against every obstacle with
the same exact bound (a loop the compiler vectorises), and only the leg–obstacle pairs that may interact are split
into segments and evaluated. Memory: 3·(s + 1) + 7 numbers for each of a block of legs (``_BLOCK_LEGS``) and the
results. Compiled once and cached on disk (``cache=True``). :func:`path_terms_threads` runs a swarm on several
threads, a slice of paths each (``thetaplan.kernels.policy.cost_threads`` says how many).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from thetaplan.kernels.table import CX, CY, CZ, FOUR_M2, R2, REACH2, SAFE, TOP, Z_HIGH, Z_LOW
from thetaplan.site.geometry import FLAT_DZ
from thetaplan.site.polygons import PBASE, PR, PTOP, PX, PY

# numba's on-disk cache is keyed to this file only: constants imported from elsewhere are baked into the cached
# machine code. They are repeated here, so that changing them there fails loudly instead of running stale code.
if (CX, CY, CZ, TOP, R2, REACH2, FOUR_M2, Z_LOW, Z_HIGH, SAFE) != tuple(range(10)) or FLAT_DZ != 1e-12:
    raise ImportError("thetaplan.kernels.cost_numba: the obstacle table or FLAT_DZ changed; update the check and this file")
if (PX, PY, PR, PBASE, PTOP) != tuple(range(5)):
    raise ImportError("thetaplan.kernels.cost_numba: the prism table changed; update the check and this file")

_BLOCK_LEGS = 2048  # legs held at a time: their 7 numbers each (0.1 MB) stay in cache across the obstacles


@njit(cache=True, inline="always", error_model="numpy")
def _paper_leg(nodes, i, leg, frac, table, k, margin, v):
    """Σ over the segments of path i's leg ``leg`` of V (eqs. (12)-(16)) at each segment's point nearest the axis,
    the leg's nearest point clipped into the segment, the same operations as ``thetaplan.cost._paper_pairs``, from
    the leg's first and last split points (:func:`_leg_points`' numbers); ``v`` ``(s,)`` scratch. Branch-free, so
    that the compiler vectorises it."""
    cx, cy, cz, top, r2 = table[k, CX], table[k, CY], table[k, CZ], table[k, TOP], table[k, R2]
    s = v.shape[0]
    (x0, y0, z0), (x1, y1, z1) = _leg_end(nodes, i, leg, frac, 0), _leg_end(nodes, i, leg, frac, 1)
    ox, oy, oz = x0 - cx, y0 - cy, z0 - cz  # the leg's start, from the base
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    dd = dx * dx + dy * dy
    vertical = not dd > 0.0
    scaled = 0.0 if vertical else -(ox * dx + oy * dy) * s / dd  # s·T, T the leg's nearest parameter
    inv, ztop = 1.0 / s, top - cz
    for j in range(s):
        u = ((0.5 if vertical else min(max(scaled - j, 0.0), 1.0)) + j) * inv
        px, py, pz = u * dx + ox, u * dy + oy, u * dz + oz
        d = math.sqrt(px * px + py * py + pz * pz)  # d_l,k (eq. (15))
        zc = min(pz, ztop)
        v[j] = max(1.0 - d / (margin + math.sqrt(r2 + zc * zc)), 0.0)  # r_s = r_Q + r_F + d_s (eqs. (12)-(13))
    total = 0.0
    for j in range(s):
        total += v[j]
    return total


@njit(cache=True, inline="always", error_model="numpy")
def _axis_distance(x0, y0, z0, x1, y1, z1, cx, cy, z_low, z_high, far2):
    """Scalar ``thetaplan.site.geometry.segment_axis_distance``; ``inf`` also where the squared distance is beyond
    ``far2`` (then without the ~15 ns of ``hypot``)."""
    dz = z1 - z0
    if abs(dz) < FLAT_DZ:
        if not (z0 >= z_low and z0 <= z_high):
            return math.inf
        t0, t1 = 0.0, 1.0
    else:
        ta, tb = (z_low - z0) / dz, (z_high - z0) / dz
        t0 = max(min(ta, tb), 0.0)
        t1 = min(max(ta, tb), 1.0)
        if not t0 <= t1:
            return math.inf
    ax, ay = x0 - cx, y0 - cy
    bx, by = x1 - x0, y1 - y0
    bb = bx * bx + by * by
    t = -(ax * bx + ay * by) / bb if bb > 0.0 else 0.0
    t = min(max(t, t0), t1)
    gx, gy = ax + t * bx, ay + t * by
    if gx * gx + gy * gy > far2:
        return math.inf
    return math.hypot(gx, gy)


@njit(cache=True, inline="always", error_model="numpy")
def _exact_leg(pts, table, k):
    """Σ over a leg's segments of V by the horizontal axis distance; ``pts`` ``(3, s + 1)`` its split points. A
    segment whose squared distance exceeds safe²·(1 + 10⁻⁹) is skipped: its distance (``hypot`` within an ulp of
    the exact one, the square within two) exceeds the safe distance, so V ≤ 0 and adds nothing."""
    total = 0.0
    far2 = table[k, SAFE] * table[k, SAFE] * (1.0 + 1e-9)
    for j in range(pts.shape[1] - 1):
        rho = _axis_distance(
            pts[0, j], pts[1, j], pts[2, j], pts[0, j + 1], pts[1, j + 1], pts[2, j + 1],
            table[k, CX], table[k, CY], table[k, Z_LOW], table[k, Z_HIGH], far2,
        )
        v = 1.0 - rho / table[k, SAFE]
        if v > 0.0:
            total += v
    return total


@njit(cache=True, inline="always", error_model="numpy")
def _excess(z, z_min, z_max, clearance):
    """One point's term of J3 (eq. (19)) over flat ground (``_band_point`` with the ground at 0)."""
    if z <= clearance:
        return math.inf
    return max(z - z_max, 0.0) + max(z_min - z, 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _leg_points(pts, nodes, i, leg, frac):
    """The s + 1 split points of path i's leg ``leg`` into ``pts`` ``(3, s + 1)``, computed as
    ``thetaplan.cost.subdivide`` does."""
    s = frac.shape[0]
    for c in range(3):
        a, b = nodes[i, leg, c], nodes[i, leg + 1, c]
        for j in range(s):
            pts[c, j] = a + frac[j] * (b - a)
        pts[c, s] = b


@njit(cache=True, inline="always", error_model="numpy")
def _leg_end(nodes, i, leg, frac, end):
    """Path i's leg's first (``end`` 0) or last split point (:func:`_leg_points`' numbers: a + 0·(b − a), b)."""
    if end:
        return nodes[i, leg + 1, 0], nodes[i, leg + 1, 1], nodes[i, leg + 1, 2]
    f = frac[0]
    x0, y0, z0 = nodes[i, leg, 0], nodes[i, leg, 1], nodes[i, leg, 2]
    return (x0 + f * (nodes[i, leg + 1, 0] - x0), y0 + f * (nodes[i, leg + 1, 1] - y0),
            z0 + f * (nodes[i, leg + 1, 2] - z0))


@njit(cache=True, error_model="numpy")
def _legs(nodes, i0, i1, frac, dz, z_min, z_max, clearance, slack, legs, j1, j3, band):
    """Paths i0 ≤ i < i1: J1 into ``j1[i]``; their legs e = (i − i0)·(L − 1) + leg into ``legs`` ``(7, ≥ e)`` as
    rows x0, y0, Δx, Δy, 1/(Δx² + Δy²) (0 for a vertical leg), lower and upper z (the split points of the few legs
    an obstacle keeps are computed where they are used).

    J3 over flat ground into ``j3[i]``, summed over the paths at heights z + ``dz[u]`` (``dz`` ``(N,)``, one per UAV
    whose band it is, or ``(1,)`` zero for the centroid; none: ``j3`` is left 0), each UAV's sum in ``band[u]``
    in the order of ``band_sum``, so that the two give the same bits; UAVs at equal offsets (two of the bridge's
    three, all of a level formation's) have the same sum, made once. A leg with both ends inside the band adds
    exactly 0 and is skipped (``thetaplan.cost.Band.closed_inside``: the closed band when its floor and top are
    within a factor 2, else strictly inside by more than rounding)."""
    L = nodes.shape[1]
    z_floor = max(z_min, clearance)
    z_low = z_floor + slack * (1.0 + abs(z_floor))
    z_high = z_max - slack * (1.0 + abs(z_max))
    closed = 0.0 < z_floor and z_max <= 2.0 * z_floor  # two ends' difference is exact: split points lie between them
    same = np.empty(dz.shape[0], dtype=np.int64)  # same[u]: the first UAV whose offset equals UAV u's
    for u in range(dz.shape[0]):
        same[u] = u
        for w in range(u):
            if dz[w] == dz[u]:
                same[u] = w
                break
    for i in range(i0, i1):
        length = 0.0  # the sums run in scalars, not in j1[i] and band[u]: the same additions in the same order
        for leg in range(L - 1):
            e = (i - i0) * (L - 1) + leg
            bx = nodes[i, leg + 1, 0] - nodes[i, leg, 0]
            by = nodes[i, leg + 1, 1] - nodes[i, leg, 1]
            z0, z1 = nodes[i, leg, 2], nodes[i, leg + 1, 2]
            bb = bx * bx + by * by
            legs[0, e], legs[1, e], legs[2, e], legs[3, e] = nodes[i, leg, 0], nodes[i, leg, 1], bx, by
            legs[4, e] = 1.0 / bb if bb > 0.0 else 0.0
            legs[5, e], legs[6, e] = min(z0, z1), max(z0, z1)
            length += math.sqrt(bb + (z1 - z0) * (z1 - z0))
        j1[i], j3[i] = length, 0.0
        for u in range(dz.shape[0]):
            if same[u] < u:  # a UAV at an earlier one's height offset: the same sum (the same additions)
                band[u] = band[same[u]]
                j3[i] += band[u]
                continue
            excess = 0.0
            for leg in range(L - 1):
                za, zb = nodes[i, leg, 2] + dz[u], nodes[i, leg + 1, 2] + dz[u]
                lo, hi = min(za, zb), max(za, zb)
                if (lo >= z_min and lo > clearance and hi <= z_max) if closed else (lo > z_low and hi < z_high):
                    continue
                for j in range(frac.shape[0]):
                    excess += _excess(za + frac[j] * (zb - za), z_min, z_max, clearance)
            excess += _excess(nodes[i, L - 1, 2] + dz[u], z_min, z_max, clearance)
            band[u] = excess
            j3[i] += excess


@njit(cache=True, error_model="numpy")
def _axis_gaps(legs, count, cx, cy, h2):
    """``h2[e]``, e < count: the squared horizontal distance from the axis (cx, cy) to leg e's nearest point (the
    prune's distance, :func:`_near`'s for every zone: their tables share the axes); vectorised."""
    for e in range(count):
        ax, ay, bx, by = cx - legs[0, e], cy - legs[1, e], legs[2, e], legs[3, e]
        t = min(max((ax * bx + ay * by) * legs[4, e], 0.0), 1.0)
        hx, hy = ax - t * bx, ay - t * by
        h2[e] = hx * hx + hy * hy


@njit(cache=True, error_model="numpy")
def _near(legs, count, h2, table, k, exact, slack, keep):
    """``keep[e]``, e < count: leg e may have V > 0 against obstacle k (``thetaplan.cost._prune_*``), ``h2`` its
    :func:`_axis_gaps`; vectorised."""
    cz, top = table[k, CZ], table[k, TOP]
    reach2, r2, four_m2 = table[k, REACH2], table[k, R2], table[k, FOUR_M2]
    safe2 = (1.0 + slack) * table[k, SAFE] ** 2
    z_slack = slack * (1.0 + abs(table[k, Z_LOW]) + abs(table[k, Z_HIGH]))
    z_low, z_high = table[k, Z_LOW] - z_slack, table[k, Z_HIGH] + z_slack
    for e in range(count):
        if exact:
            pruned = (h2[e] > safe2) | (legs[6, e] < z_low) | (legs[5, e] > z_high)
        else:
            zc_a, zc_b = min(legs[5, e], top) - cz, min(legs[6, e], top) - cz
            q = h2[e] - reach2
            reach = four_m2 * (r2 + max(zc_a * zc_a, zc_b * zc_b))
            pruned = (q > slack * reach2) & (q * q > (1.0 + slack) * reach)
        keep[e] = not pruned


@njit(cache=True, error_model="numpy")
def path_terms(nodes, subdivisions, tables, exact, margins, dz, z_min, z_max, clearance, slack):
    """J1, Σ_l,k V_l,k summed over the zones, and J3 of paths ``nodes`` ``(n, L, 3)`` (C-contiguous float64), each
    ``(n,)``.

    ``tables`` ``(Z, K, 10)``: each zone's ``thetaplan.cost.obstacle_table``, ``exact`` ``(Z,)`` whether it is the
    exact violation model (else the paper's), ``margins`` ``(Z,)`` its margin; the legs are laid out once for all
    zones, and each zone's Σ V is summed apart and added in zone order (as the numpy kernel adds them).
    ``dz`` ``(N,)``: the z offsets of the paths J3 is summed over on flat ground (``_legs``; empty: J3 = 0).
    """
    n, L, _ = nodes.shape
    zones, obstacles = tables.shape[0], tables.shape[1]
    frac = np.arange(subdivisions) / subdivisions  # as thetaplan.cost.subdivide
    j1, j3, zone_sum = np.empty(n), np.empty(n), np.zeros((zones, n))
    per_block = max(1, _BLOCK_LEGS // (L - 1))  # paths whose legs are tested against every obstacle at a time
    size = min(n, per_block) * (L - 1)
    legs, h2, pts = np.empty((7, size)), np.empty(size), np.empty((3, subdivisions + 1))
    words = (size + 7) // 8  # keep read 8 flags at a time: most legs are pruned for most obstacles
    keep, v, band = np.zeros(8 * words, dtype=np.bool_), np.empty(subdivisions), np.empty(dz.shape[0])
    packed = keep.view(np.uint64)  # a word is 0 when its 8 legs are all pruned (flags past count: never read)
    for i0 in range(0, n, per_block):
        i1 = min(n, i0 + per_block)
        count = (i1 - i0) * (L - 1)
        _legs(nodes, i0, i1, frac, dz, z_min, z_max, clearance, slack, legs, j1, j3, band)
        for k in range(obstacles):  # each zone's sums still run over obstacles, then legs, in order
            _axis_gaps(legs, count, tables[0, k, CX], tables[0, k, CY], h2)
            for z in range(zones):
                table, total = tables[z], zone_sum[z]
                _near(legs, count, h2, table, k, exact[z], slack, keep)
                for w in range((count + 7) // 8):
                    if packed[w] == 0:
                        continue
                    for e in range(8 * w, min(8 * w + 8, count)):
                        if not keep[e]:
                            continue
                        i, leg = i0 + e // (L - 1), e % (L - 1)
                        if exact[z]:
                            _leg_points(pts, nodes, i, leg, frac)
                            total[i] += _exact_leg(pts, table, k)
                        else:
                            total[i] += _paper_leg(nodes, i, leg, frac, table, k, margins[z], v)
    v_sum = zone_sum[0].copy()
    for z in range(1, zones):
        v_sum += zone_sum[z]
    return j1, v_sum, j3


@njit(cache=True, parallel=True, error_model="numpy")
def path_terms_threads(nodes, subdivisions, tables, exact, margins, dz, z_min, z_max, clearance, slack, chunks):
    """:func:`path_terms` of ``chunks`` consecutive slices of the paths, one per thread of numba's pool: each path's
    arithmetic is :func:`path_terms`'s, so the terms are the same bits. Not in the ahead-of-time build (numba.pycc
    compiles no parallel code)."""
    n = nodes.shape[0]
    j1, v_sum, j3 = np.empty(n), np.empty(n), np.empty(n)
    for c in prange(chunks):
        i0, i1 = c * n // chunks, (c + 1) * n // chunks
        a, b, d = path_terms(nodes[i0:i1], subdivisions, tables, exact, margins, dz, z_min, z_max, clearance, slack)
        j1[i0:i1], v_sum[i0:i1], j3[i0:i1] = a, b, d
    return j1, v_sum, j3


@njit(cache=True, error_model="numpy")
def weighted_terms(j1, v_sum, j3, share, length, violation, altitude):
    """J2 = Σ V / ``share`` (segments × obstacles, eqs. (17)-(18)) and J = β1·J1 + β2·J2 + β3·J3 (eq. (9)) of the
    terms ``(n,)``, each element by the NumPy operations of ``thetaplan.cost.PathCost.terms`` in their order (the
    same bits); returns (J2, J)."""
    n = j1.shape[0]
    j2, total = np.empty(n), np.empty(n)
    for i in range(n):
        j2[i] = v_sum[i] / share
        total[i] = length * j1[i] + violation * j2[i] + altitude * j3[i]
    return j2, total


# ------------------------------------------------------------------ polygon prisms (thetaplan.cost, prism_*)


@njit(cache=True, inline="always", error_model="numpy")
def _point_segment2(px, py, x0, y0, x1, y1):
    """Scalar ``thetaplan.site.polygons.point_segment2``: squared distance and the segment's parameter."""
    wx, wy = x1 - x0, y1 - y0
    ww = wx * wx + wy * wy
    t = min(max(((px - x0) * wx + (py - y0) * wy) / ww, 0.0), 1.0) if ww > 0.0 else 0.0
    dx, dy = x0 + t * wx - px, y0 + t * wy - py
    return dx * dx + dy * dy, t


@njit(cache=True, error_model="numpy")
def _inside(qx, qy, edges, e0, e1):
    """Scalar ``thetaplan.site.polygons.inside`` over edges e0 ≤ e < e1 (even–odd rule)."""
    count = 0
    for e in range(e0, e1):
        x0, y0, x1, y1 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        if (y0 > qy) != (y1 > qy) and qx < x0 + (qy - y0) * (x1 - x0) / (y1 - y0):
            count += 1
    return count % 2 == 1


@njit(cache=True, error_model="numpy")
def _depth(qx, qy, edges, e0, e1):
    """Scalar ``thetaplan.site.polygons.depth``."""
    if not _inside(qx, qy, edges, e0, e1):
        return 0.0
    best = math.inf
    for e in range(e0, e1):
        d2, _ = _point_segment2(qx, qy, edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3])
        best = min(best, d2)
    return math.sqrt(best)


@njit(cache=True, error_model="numpy")
def _segment_footprint(ax, ay, bx, by, edges, e0, e1):
    """Scalar ``thetaplan.site.polygons.segment_footprint``: δ and t, candidates in the same order; the inside test of
    ``a`` is made in the same pass over the edges."""
    best, t_best, crossings = math.inf, 0.0, 0
    for e in range(e0, e1):
        x0, y0, x1, y1 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        if (y0 > ay) != (y1 > ay) and ax < x0 + (ay - y0) * (x1 - x0) / (y1 - y0):
            crossings += 1
        oa = (x1 - x0) * (ay - y0) - (y1 - y0) * (ax - x0)
        ob = (x1 - x0) * (by - y0) - (y1 - y0) * (bx - x0)
        oc = (bx - ax) * (y0 - ay) - (by - ay) * (x0 - ax)
        od = (bx - ax) * (y1 - ay) - (by - ay) * (x1 - ax)
        if oa * ob < 0.0 and oc * od < 0.0 and 0.0 < best:
            best, t_best = 0.0, oa / (oa - ob)
        d2, _ = _point_segment2(ax, ay, x0, y0, x1, y1)
        if d2 < best:
            best, t_best = d2, 0.0
        d2, _ = _point_segment2(bx, by, x0, y0, x1, y1)
        if d2 < best:
            best, t_best = d2, 1.0
        d2, t = _point_segment2(x0, y0, ax, ay, bx, by)
        if d2 < best:
            best, t_best = d2, t
        d2, t = _point_segment2(x1, y1, ax, ay, bx, by)
        if d2 < best:
            best, t_best = d2, t
    if crossings % 2 == 1:
        return 0.0, 0.0
    return math.sqrt(best), t_best


@njit(cache=True, error_model="numpy")
def _prism_segment(x0, y0, z0, x1, y1, z1, table, j, edges, e0, e1, exact, margin):
    """V of one segment against prism j (``thetaplan.cost._prism_pairs``)."""
    base, top = table[j, PBASE], table[j, PTOP]
    if exact:
        dz = z1 - z0
        if abs(dz) < FLAT_DZ:
            if not (z0 >= base - margin and z0 <= top + margin):
                return 0.0
            t0, t1 = 0.0, 1.0
        else:
            ta, tb = (base - margin - z0) / dz, (top + margin - z0) / dz
            t0, t1 = max(min(ta, tb), 0.0), min(max(ta, tb), 1.0)
            if not t0 <= t1:
                return 0.0
        ax, ay = x0 + t0 * (x1 - x0), y0 + t0 * (y1 - y0)
        bx, by = x0 + t1 * (x1 - x0), y0 + t1 * (y1 - y0)
        delta, _ = _segment_footprint(ax, ay, bx, by, edges, e0, e1)
        sigma = delta if delta > 0.0 else -max(_depth(ax, ay, edges, e0, e1), _depth(bx, by, edges, e0, e1))
        return max(1.0 - sigma / margin, 0.0)
    delta, t = _segment_footprint(x0, y0, x1, y1, edges, e0, e1)
    z = z0 + t * (z1 - z0)
    d_s = abs(min(z, top) - base)
    d = math.sqrt(delta * delta + (z - base) * (z - base))
    return max(1.0 - d / (margin + d_s), 0.0)


@njit(cache=True, error_model="numpy")
def _prism_pruned(x0, y0, z0, bx, by, z1, table, j, exact, margin, slack):
    """``thetaplan.cost._prune_prisms`` for one leg (start x0, y0, z0; horizontal step bx, by; end height z1)."""
    ax, ay = table[j, PX] - x0, table[j, PY] - y0
    bb = bx * bx + by * by
    t = min(max((ax * bx + ay * by) / bb, 0.0), 1.0) if bb > 0.0 else 0.0
    hx, hy = ax - t * bx, ay - t * by
    g = math.sqrt(hx * hx + hy * hy) - table[j, PR]
    base, top = table[j, PBASE], table[j, PTOP]
    if exact:
        z_slack = slack * (1.0 + abs(base - margin) + abs(top + margin))
        return (g > (1.0 + slack) * margin) or max(z0, z1) < base - margin - z_slack or (
            min(z0, z1) > top + margin + z_slack)
    zc = max(abs(min(z0, top) - base), abs(min(z1, top) - base))
    return g > 0.0 and g * g > (1.0 + slack) * (margin * margin + 2.0 * margin * zc)


@njit(cache=True, error_model="numpy")
def _prism_limits(table, exact, margin, slack):
    """Per prism, a squared distance from the disc's centre beyond which a leg is pruned without more ado, and
    the lowest leg altitude for which that holds: the bound of ``_prism_pruned`` at its largest reach (paper model:
    |z_c| ≤ top − base for z ≥ base − (top − base))."""
    far2, floor = np.empty(table.shape[0]), np.empty(table.shape[0])
    for j in range(table.shape[0]):
        height = table[j, PTOP] - table[j, PBASE]
        if exact:
            reach, floor[j] = (1.0 + slack) * margin, -math.inf
        else:
            reach = math.sqrt((1.0 + slack) * (margin * margin + 2.0 * margin * height))
            floor[j] = table[j, PBASE] - height
        far2[j] = (table[j, PR] + reach) * (table[j, PR] + reach)
    return far2, floor


@njit(cache=True, error_model="numpy")
def prism_violation_sum(nodes, subdivisions, table, edges, offsets, exact, margin, slack):
    """Σ over segments and prisms of V of paths ``nodes`` ``(n, L, 3)`` (C-contiguous float64) → ``(n,)``.

    ``table``, ``edges``, ``offsets``: ``thetaplan.site.polygons.PrismTable``; ``exact``: the exact model, else the paper's.
    Each leg is tested against every prism (a quick bound first, then ``_prism_pruned``), each segment of a kept
    leg again, and only the segments that may interact are evaluated: pruned ones have V = 0 exactly.
    """
    n, L, _ = nodes.shape
    frac = np.arange(subdivisions) / subdivisions  # as thetaplan.cost.subdivide
    pts = np.empty((3, subdivisions + 1))
    out = np.zeros(n)
    far2, floor = _prism_limits(table, exact, margin, slack)
    for i in range(n):
        for leg in range(L - 1):
            x0, y0, z0 = nodes[i, leg, 0], nodes[i, leg, 1], nodes[i, leg, 2]
            bx, by, z1 = nodes[i, leg + 1, 0] - x0, nodes[i, leg + 1, 1] - y0, nodes[i, leg + 1, 2]
            bb = bx * bx + by * by
            inv_bb = 1.0 / bb if bb > 0.0 else 0.0
            z_low = min(z0, z1)
            filled = False
            for j in range(table.shape[0]):
                ax, ay = table[j, PX] - x0, table[j, PY] - y0
                t = min(max((ax * bx + ay * by) * inv_bb, 0.0), 1.0)
                hx, hy = ax - t * bx, ay - t * by
                if hx * hx + hy * hy > far2[j] and z_low >= floor[j]:
                    continue
                if _prism_pruned(x0, y0, z0, bx, by, z1, table, j, exact, margin, slack):
                    continue
                if not filled:
                    for c in range(3):
                        a, b = nodes[i, leg, c], nodes[i, leg + 1, c]
                        for s in range(subdivisions):
                            pts[c, s] = a + frac[s] * (b - a)
                        pts[c, subdivisions] = b
                    filled = True
                e0, e1 = offsets[j], offsets[j + 1]
                for s in range(subdivisions):
                    sx, sy, sz = pts[0, s], pts[1, s], pts[2, s]
                    ex, ey, ez = pts[0, s + 1], pts[1, s + 1], pts[2, s + 1]
                    if _prism_pruned(sx, sy, sz, ex - sx, ey - sy, ez, table, j, exact, margin, slack):
                        continue
                    out[i] += _prism_segment(sx, sy, sz, ex, ey, ez, table, j, edges, e0, e1, exact, margin)
    return out


# --- J3 over every UAV's path and over terrain (thetaplan.cost.band_excess) ---


@njit(cache=True, inline="always", error_model="numpy")
def _ground(x, y, to_index, heights, padded, nearest):
    """``thetaplan.site.terrain.TerrainGrid.ground`` at one point; ``to_index`` ``(6,)``, ``padded`` the edge-ringed
    heights."""
    u = to_index[0] * x + to_index[1] * y + to_index[2]
    v = to_index[3] * x + to_index[4] * y + to_index[5]
    rows, cols = heights.shape
    if nearest:
        c = int(min(max(math.floor(u + 0.5), 0.0), cols - 1.0))
        r = int(min(max(math.floor(v + 0.5), 0.0), rows - 1.0))
        return heights[r, c]
    uu, vv = min(max(u + 1.0, 0.0), cols + 1.0), min(max(v + 1.0, 0.0), rows + 1.0)
    c0, r0 = int(min(math.floor(uu), cols)), int(min(math.floor(vv), rows))
    fu, fv = uu - c0, vv - r0
    top = padded[r0, c0] + fu * (padded[r0, c0 + 1] - padded[r0, c0])
    bottom = padded[r0 + 1, c0] + fu * (padded[r0 + 1, c0 + 1] - padded[r0 + 1, c0])
    return top + fv * (bottom - top)


@njit(cache=True, inline="always", error_model="numpy")
def _band_point(x, y, z, z_min, z_max, above_ground, clearance, terrain, nearest, heights, padded, to_index):
    """One point's term of J3 (eq. (19)) over the ground."""
    g = _ground(x, y, to_index, heights, padded, nearest) if terrain else 0.0
    if z - g <= clearance:
        return math.inf
    h = z - g if above_ground else z
    return max(h - z_max, 0.0) + max(z_min - h, 0.0)


@njit(cache=True, error_model="numpy")
def band_sum(nodes, subdivisions, offsets, rotate, z_min, z_max, above_ground, clearance, terrain, nearest,
             heights, padded, to_index):
    """J3 of centroid paths ``nodes`` ``(n, L, 3)`` over each UAV's path centroid + ΔT_n (turned with the heading
    when ``rotate``, as ``thetaplan.formation.uav_paths``), every leg split into ``subdivisions``: ``(n,)``."""
    n, L, _ = nodes.shape
    frac = np.arange(subdivisions) / subdivisions  # as thetaplan.cost.subdivide
    out = np.zeros(n)
    uav = np.empty((L, 3))
    for i in range(n):
        psi0 = math.atan2(nodes[i, 1, 1] - nodes[i, 0, 1], nodes[i, 1, 0] - nodes[i, 0, 0])
        for k in range(offsets.shape[0]):
            for node in range(L):
                ox, oy = offsets[k, 0], offsets[k, 1]
                if rotate:
                    a = min(node, L - 2)  # the outgoing leg's heading; the last node the incoming
                    psi = math.atan2(nodes[i, a + 1, 1] - nodes[i, a, 1], nodes[i, a + 1, 0] - nodes[i, a, 0]) - psi0
                    c, s = math.cos(psi), math.sin(psi)
                    ox, oy = c * offsets[k, 0] - s * offsets[k, 1], s * offsets[k, 0] + c * offsets[k, 1]
                uav[node, 0], uav[node, 1] = nodes[i, node, 0] + ox, nodes[i, node, 1] + oy
                uav[node, 2] = nodes[i, node, 2] + offsets[k, 2]
            total = 0.0
            for leg in range(L - 1):
                for j in range(subdivisions):
                    x = uav[leg, 0] + frac[j] * (uav[leg + 1, 0] - uav[leg, 0])
                    y = uav[leg, 1] + frac[j] * (uav[leg + 1, 1] - uav[leg, 1])
                    z = uav[leg, 2] + frac[j] * (uav[leg + 1, 2] - uav[leg, 2])
                    total += _band_point(x, y, z, z_min, z_max, above_ground, clearance, terrain, nearest,
                                         heights, padded, to_index)
            total += _band_point(uav[L - 1, 0], uav[L - 1, 1], uav[L - 1, 2], z_min, z_max, above_ground, clearance,
                                 terrain, nearest, heights, padded, to_index)
            out[i] += total
    return out


# --- the SPSO benchmark's cost (thetaplan.cost_spso) ---


@njit(cache=True, inline="always", error_model="numpy")
def _turn_climb(ax, ay, bx, by, dz1, dz2, turning_max, climb_max):
    """J4's term of one pair of horizontal projections a, b with rises dz1, dz2 (``SpsoCost.smoothness_cost``)."""
    turning = math.degrees(math.atan2(abs(ax * by - ay * bx), ax * bx + ay * by))
    change = abs(math.degrees(math.atan2(dz2, math.hypot(bx, by))) - math.degrees(math.atan2(dz1, math.hypot(ax, ay))))
    return (turning if turning > turning_max else 0.0) + (change if change > climb_max else 0.0)


@njit(cache=True, error_model="numpy")
def spso_terms(nodes, threats, size, danger, z_mid, above_ground, turning_max, climb_max, terrain, nearest,
               heights, padded, to_index):
    """J1, J2, J3, J4 of the SPSO cost of paths ``nodes`` ``(n, L, 3)``, each ``(n,)``; ``threats`` ``(K, 3)`` rows
    x, y, radius."""
    n, L, _ = nodes.shape
    j1, j2, j3, j4 = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    for i in range(n):
        for leg in range(L - 1):
            x0, y0, z0 = nodes[i, leg, 0], nodes[i, leg, 1], nodes[i, leg, 2]
            bx, by, bz = nodes[i, leg + 1, 0] - x0, nodes[i, leg + 1, 1] - y0, nodes[i, leg + 1, 2] - z0
            j1[i] += math.sqrt(bx * bx + by * by + bz * bz)
            bb = bx * bx + by * by
            for k in range(threats.shape[0]):
                ax, ay = threats[k, 0] - x0, threats[k, 1] - y0
                t = min(max((ax * bx + ay * by) / bb, 0.0), 1.0) if bb > 0.0 else 0.0
                d = math.hypot(ax - t * bx, ay - t * by)
                edge = threats[k, 2] + size + danger
                if d < threats[k, 2] + size:
                    j2[i] += math.inf
                elif d <= edge:
                    j2[i] += edge - d
        for node in range(1, L - 1):
            x, y, z = nodes[i, node, 0], nodes[i, node, 1], nodes[i, node, 2]
            above = z - (_ground(x, y, to_index, heights, padded, nearest) if terrain else 0.0)
            j3[i] += math.inf if above < 0.0 else abs((above if above_ground else z) - z_mid)
        before = 0  # the nearest segment at or before k with a non-zero horizontal projection (else segment 0)
        for k in range(L - 2):
            if nodes[i, k + 1, 0] != nodes[i, k, 0] or nodes[i, k + 1, 1] != nodes[i, k, 1]:
                before = k
            after = L - 2  # the nearest at or after k + 1 (else the last)
            for m in range(k + 1, L - 1):
                if nodes[i, m + 1, 0] != nodes[i, m, 0] or nodes[i, m + 1, 1] != nodes[i, m, 1]:
                    after = m
                    break
            j4[i] += _turn_climb(
                nodes[i, before + 1, 0] - nodes[i, before, 0], nodes[i, before + 1, 1] - nodes[i, before, 1],
                nodes[i, after + 1, 0] - nodes[i, after, 0], nodes[i, after + 1, 1] - nodes[i, after, 1],
                nodes[i, k + 1, 2] - nodes[i, k, 2], nodes[i, k + 2, 2] - nodes[i, k + 1, 2], turning_max, climb_max,
            )
    return j1, j2, j3, j4


@njit(cache=True, parallel=True, error_model="numpy")
def spso_terms_threads(nodes, threats, size, danger, z_mid, above_ground, turning_max, climb_max, terrain, nearest,
                       heights, padded, to_index, chunks):
    """:func:`spso_terms` of ``chunks`` consecutive slices of the paths, one per thread of numba's pool: each path's
    arithmetic is :func:`spso_terms`'s, so the terms are the same bits (as :func:`path_terms_threads`)."""
    n = nodes.shape[0]
    j1, j2, j3, j4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for c in prange(chunks):
        i0, i1 = c * n // chunks, (c + 1) * n // chunks
        a, b, d, e = spso_terms(nodes[i0:i1], threats, size, danger, z_mid, above_ground, turning_max, climb_max,
                                terrain, nearest, heights, padded, to_index)
        j1[i0:i1], j2[i0:i1], j3[i0:i1], j4[i0:i1] = a, b, d, e
    return j1, j2, j3, j4
