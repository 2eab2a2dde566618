"""The optimisers' element-wise updates compiled (optional extra ``thetaplan[fast]``), bit for bit their NumPy twins.

Each function does the floating-point operations of its twin, on each element, in the same order, so the results
are identical (tests/test_updates_numba.py checks it): the twin's dozen array passes, each a NumPy call of a few
microseconds on a 100 × 30 swarm, become one loop. Matrix products and the swarm's uniform draws stay in NumPy;
the polish's normal draws are numba's ``Generator``, which runs numpy's algorithm on the same bit generator.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def swarm_step(position, velocity, personal_best, social, r1, r2, inertia, cognitive, social_weight,
               max_velocity, low, high):
    """:func:`thetaplan.optimizers.swarm.swarm_step`."""
    n, dims = position.shape
    new_position, new_velocity = position.copy(), velocity.copy()
    for i in range(n):
        g = i if social.shape[0] > 1 else 0
        for j in range(dims):
            jr = j if r1.shape[1] > 1 else 0
            v = inertia * velocity[i, j]
            v += cognitive * r1[i, jr] * (personal_best[i, j] - position[i, j])
            v += social_weight * r2[i, jr] * (social[g, j] - position[i, j])
            v = min(max(v, -max_velocity[j]), max_velocity[j])
            x = position[i, j] + v
            if x < low[j] or x > high[j]:
                v = -v
            new_position[i, j] = min(max(x, low[j]), high[j])
            new_velocity[i, j] = v
    return new_position, new_velocity


@njit(cache=True, error_model="numpy")
def polish_batch(step, mean, span, lower, u):
    """:func:`thetaplan.optimizers.polish.polish_batch`."""
    p, n = step.shape
    lam = u.shape[0]
    x = np.empty((lam, n))
    for i in range(lam):
        for j in range(n):
            s = step[i, j] if i < p else -step[i - p, j]
            v = min(max(s + mean[j], 0.0), 1.0)
            u[i, j] = v
            x[i, j] = v * span[j] + lower[j]
    return x


@njit(cache=True, error_model="numpy")
def pair_ranks(fitness, p):
    """:func:`thetaplan.optimizers.polish.pair_ranks`."""
    better, key = np.empty(p, np.int64), np.empty(p)
    for i in range(p):
        minus = fitness[p + i] if p + i < fitness.shape[0] else np.inf
        better[i] = i + p if minus < fitness[i] else i
        key[i] = min(fitness[i], minus)
    order = _stable_order(key)
    for k in range(p):
        order[k] = better[order[k]]
    return order


@njit(cache=True, error_model="numpy")
def _stable_order(key):
    """The stable ascending order of ``key`` ``(p,)`` (no NaN), NumPy's ``argsort(kind="stable")``: a bottom-up
    merge sort that takes the left run's index on ties (numba's own stable argsort takes 1.4 s more to compile)."""
    p = key.shape[0]
    order, spare = np.arange(p), np.empty(p, np.int64)
    width = 1
    while width < p:
        for lo in range(0, p, 2 * width):
            mid, hi = min(lo + width, p), min(lo + 2 * width, p)
            i, j = lo, mid
            for k in range(lo, hi):
                if i < mid and (j >= hi or key[order[i]] <= key[order[j]]):
                    spare[k], i = order[i], i + 1
                else:
                    spare[k], j = order[j], j + 1
        order, spare = spare, order
        width *= 2
    return order


@njit(cache=True, error_model="numpy")
def move_mean(mean, sigma, y_w, path_sigma, decay, gain, white_w):
    """:func:`thetaplan.optimizers.polish.move_mean`."""
    for j in range(mean.shape[0]):
        mean[j] = mean[j] + sigma * y_w[j]
        path_sigma[j] = decay * path_sigma[j] + gain * white_w[j]


@njit(cache=True, error_model="numpy")
def covariance_rows(y, path_c, decay, gain, y_w, norms2, update_weights, mu, rows, weighted, cov, cov_decay):
    """:func:`thetaplan.optimizers.polish.covariance_rows`."""
    p, n = y.shape
    for j in range(n):
        path_c[j] = decay * path_c[j] + gain * y_w[j]
    for r in range(p + 1):
        w = update_weights[r]
        if mu <= r < p:
            w *= n / max(norms2[r - mu], 1e-300)
        for j in range(n):
            rows[r, j] = y[r, j] if r < p else path_c[j]
            weighted[j, r] = rows[r, j] * w
    for i in range(n):
        for j in range(n):
            cov[i, j] = cov[i, j] * cov_decay


@njit(cache=True, error_model="numpy")
def standard_normals(rng, rows, n):
    """:func:`thetaplan.optimizers.polish.standard_normals` (numba's ``Generator``: numpy's ziggurat on the same bit
    generator)."""
    return rng.standard_normal((rows, n))


@njit(cache=True, error_model="numpy")
def polish_steps(u, rows, mean, sigma, z):
    """:func:`thetaplan.optimizers.polish.polish_steps`."""
    p, n = z.shape
    y, white = np.empty((len(rows), n)), np.empty((len(rows), n))
    for r in range(len(rows)):
        i = rows[r]
        for j in range(n):
            y[r, j] = (u[i, j] - mean[j]) / sigma
            white[r, j] = z[i, j] if i < p else -z[i - p, j]
    inside = True
    for i in range(u.shape[0]):
        for j in range(n):
            inside &= (u[i, j] > 0.0) & (u[i, j] < 1.0)  # without branches: the compiler vectorises it
    return y, white, inside


@njit(cache=True, error_model="numpy")
def decode_sine(sine, lower, upper):
    """:func:`thetaplan.encoding.decode_sine`."""
    x = np.empty_like(sine)
    for i in range(sine.shape[0]):
        for j in range(sine.shape[1]):
            v = ((upper[j] - lower[j]) * sine[i, j] + upper[j] + lower[j]) * 0.5
            x[i, j] = min(max(v, lower[j]), upper[j])
    return x


@njit(cache=True, error_model="numpy")
def particles_to_nodes(x, start, target):
    """:func:`thetaplan.encoding.particles_to_nodes`."""
    n, dims = x.shape
    v = dims // 3
    nodes = np.empty((n, v + 2, 3))
    for i in range(n):
        for c in range(3):
            nodes[i, 0, c] = start[c]
            for j in range(v):
                nodes[i, j + 1, c] = x[i, c * v + j]
            nodes[i, v + 1, c] = target[c]
    return nodes
