"""The numerical pieces of the critical-speed search, each once, on arrays of any shape.

* :func:`scan_speeds` -- the coarse scan, geometric with a ratio of at most ``ratio``;
* :func:`hermite_coefficients`, :func:`hermite_interior_max`, :func:`hermite_bracket_root` --
  the cubic Hermite interpolant of Re p(V) on an interval from the values and derivatives
  at its ends, its largest value, and a root in a bracket;
* :func:`pair_modes` -- the same mode at two neighbouring speeds: greedy assignment
  (cheapest pairs first) on the distance between each eigenvalue and the other end's
  first-order prediction p + dp/dV dV.

Every function works element-wise on NumPy arrays (one entry per system, mode or interval);
the search (:mod:`railstab.analysis.critical.engine`) calls them for one system or many alike.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["scan_speeds", "hermite_coefficients", "hermite_interior_max", "hermite_bracket_root", "pair_modes"]


def scan_speeds(vmin: float, vmax: float, ratio: float = 2.0) -> np.ndarray:
    """Speeds from vmin to vmax (m/s), geometric with neighbouring ratios of at most ``ratio``
    (at least three, the ends exact)."""
    n = max(3, int(math.ceil(math.log(vmax / vmin) / math.log(ratio))) + 1)
    span = vmax / vmin
    return np.array([vmin] + [vmin * span ** (k / (n - 1)) for k in range(1, n - 1)] + [vmax])


def hermite_coefficients(v0, v1, r0, r1, d0, d1):
    """Coefficients (c0, c1, c2, c3) of the cubic Hermite interpolant r(t) = c0 + c1 t + c2 t^2 + c3 t^3,
    t = (v - v0) / (v1 - v0) in [0, 1], of the values r0, r1 and derivatives d0, d1 (per m/s) at v0, v1
    (arrays or floats: arithmetic only)."""
    h = v1 - v0
    m0, m1 = d0 * h, d1 * h
    c2 = 3.0 * (r1 - r0) - 2.0 * m0 - m1
    c3 = 2.0 * (r0 - r1) + m0 + m1
    return r0, m0, c2, c3


def hermite_interior_max(v0, v1, r0, r1, d0, d1):
    """The largest value of the cubic Hermite interpolant on [v0, v1], where it is reached, and
    whether that is inside the interval (not at an end).

    The interpolant's derivative is a quadratic, solved in closed form; of equal values the
    first of (v0, v1, the two stationary points) is taken.

    Returns
    -------
    top, where : ndarray
        The maximum and its speed.
    interior : ndarray of bool
    """
    c0, c1, c2, c3 = hermite_coefficients(v0, v1, r0, r1, d0, d1)
    qa, qb = 3.0 * c3, 2.0 * c2
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(qb * qb - 4.0 * qa * c1)          # NaN where the stationary points are complex
        quad = qa != 0
        t2 = np.where(quad, (-qb + sq) / (2.0 * qa), -c1 / qb)
        t3 = np.where(quad, (-qb - sq) / (2.0 * qa), np.nan)
    best = np.asarray(c0, dtype=float).copy()
    at = np.zeros(best.shape)
    r1 = np.broadcast_to(r1, best.shape)
    up = r1 > best
    best, at = np.where(up, r1, best), np.where(up, 1.0, at)
    for ts in (t2, t3):
        val = c0 + ts * (c1 + ts * (c2 + ts * c3))
        up = (ts >= 0.0) & (ts <= 1.0) & (val > best)      # NaN compares False
        best, at = np.where(up, val, best), np.where(up, ts, at)
    return best, v0 + at * (v1 - v0), (at > 0.0) & (at < 1.0)


def hermite_bracket_root(v0, v1, r0, r1, d0, d1, tol: float = 1e-15):
    """A root in [v0, v1] of the cubic Hermite interpolant of (r0, d0) and (r1, d1), r0 <= 0 < r1
    (element-wise): Newton's method on the cubic from the secant root, kept in the bracket by
    bisection, until the bracket or the step is below ``tol`` (in t = (v - v0) / (v1 - v0)).

    Each entry iterates on its own in plain floats (the same IEEE operations as NumPy's): the
    number of iterations varies from entry to entry (up to about 55, when Newton lands on the root
    exactly and bisection takes over), and a stack in NumPy would pay the most iterations of any
    entry at a NumPy call per operation, one system alone a thousand times its share."""
    args = (v0, v1, r0, r1, d0, d1)
    shape = np.broadcast_shapes(*(np.shape(x) for x in args))
    entries = zip(*(np.ravel(x if np.shape(x) == shape else np.broadcast_to(x, shape)).tolist() for x in args))
    t = [_bracket_root(*entry, tol) for entry in entries]
    return v0 + np.array(t).reshape(shape) * (v1 - v0)


def _bracket_root(v0: float, v1: float, r0: float, r1: float, d0: float, d1: float, tol: float) -> float:
    """:func:`hermite_bracket_root` of one entry, in t (the start clip(secant, 0, 1) written out for
    floats)."""
    c0, c1, c2, c3 = hermite_coefficients(v0, v1, r0, r1, d0, d1)      # plain arithmetic: floats too
    t = r0 / (r0 - r1) if r1 != r0 else 0.5
    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
    lo, hi = 0.0, 1.0
    c2_twice = 2.0 * c2
    for _ in range(60):
        f = c0 + t * (c1 + t * (c2 + t * c3))
        if f > 0:
            hi = t
        else:
            lo = t
        slope = c1 + t * (c2_twice + 3.0 * t * c3)
        step = f / slope if slope else _divide_by_zero(f, slope)
        new = t - step
        good = lo < new < hi
        width = hi - lo
        t = new if good else 0.5 * (lo + hi)
        if width <= tol or (good and abs(step) <= tol):
            break
    return t


def _divide_by_zero(x: float, zero: float) -> float:
    """x / zero (a signed zero) as IEEE arithmetic (and NumPy) gives it: a signed infinity, NaN for 0 / 0."""
    if x != x or x == 0:
        return math.nan
    return math.copysign(math.inf, x) * math.copysign(1.0, zero)


def pair_modes(ev_a, d_a, valid_a, ev_b, d_b, valid_b, dv):
    """Pairs (i at a, j at b) of the same mode at two speeds, for each system of a stack.

    The cost of a pair is |p_i + p'_i dV - q_j| + |p_i - (q_j - q'_j dV)|, relative to |q_j|;
    pairs are taken cheapest first (ties in index order), each eigenvalue once, among the
    ``valid`` ones.  When every row's cheapest column is a different one (the usual case),
    that is the greedy result at once; else the mutually cheapest pairs are (greedy takes them
    whatever the order), and the rest are taken greedily.

    Parameters
    ----------
    ev_a, d_a, ev_b, d_b : ndarray (K, m) complex
        Eigenvalues and their derivatives dp/dV at the two speeds.
    valid_a, valid_b : ndarray (K, m) bool
    dv : ndarray (K,)
        Speed step from a to b.

    Returns
    -------
    ia, ib : ndarray (K, m) of int
    ok : ndarray (K, m) of bool
        Pair t of system s is (ia[s, t], ib[s, t]) where ok[s, t]; ia[s, t] = t (each row of a in
        order, whatever the way the pairs were found).
    """
    k, m = ev_a.shape
    mb = ev_b.shape[1]
    if m == 0 or mb == 0:
        empty = np.zeros((k, m), dtype=int)
        return empty, empty.copy(), np.zeros((k, m), dtype=bool)
    step = dv[:, None]
    cost = np.abs((ev_a + d_a * step)[:, :, None] - ev_b[:, None, :])
    cost += np.abs(ev_a[:, :, None] - (ev_b - d_b * step)[:, None, :])
    cost /= (np.abs(ev_b) + 1e-300)[:, None, :]
    full = valid_a.all() and valid_b.all()
    if not full:
        cost[~(valid_a[:, :, None] & valid_b[:, None, :])] = np.inf
    ib = cost.argmin(axis=2)
    ia = np.arange(m)[None].repeat(k, axis=0)
    ok = valid_a.copy()
    # the cheapest columns form a one-to-one pairing (equal numbers of valid eigenvalues at both ends)
    if full and k == 1:
        slow = [] if m == mb and len(set(ib[0].tolist())) == m else [0]
    else:
        srt = np.sort(np.where(ok, ib, -1 - np.arange(m)), axis=1)
        good = (ok.sum(axis=1) == valid_b.sum(axis=1)) & (srt[:, 1:] != srt[:, :-1]).all(axis=1)
        slow = np.flatnonzero(~good).tolist()
    if len(slow) > 8:        # many: the greedy steps for all of them at once
        ib[slow], ok[slow] = _greedy_stack(cost[slow], m, mb)
    else:
        for s in slow:
            ib[s], ok[s] = _greedy(cost[s], valid_a[s], ib[s], m, mb)
    return ia, ib, ok


def _greedy(c, valid, best, m, mb):
    """Greedy pairs of one cost matrix, as the column of each row (and whether it has one): the
    mutually cheapest pairs (greedy takes them whatever the order), then the rest cheapest first
    among the rows and columns left (plain lists: a few rows are left, and a handful of entries
    are cheaper as Python floats than as NumPy calls)."""
    cost = c.tolist()
    back = c.argmin(axis=0).tolist()       # each column's cheapest row
    col, ok = [0] * m, [False] * m
    taken: set = set()
    rem_i = []
    valid = valid.tolist()
    for i, (j, good) in enumerate(zip(best.tolist(), valid)):
        if not good:
            continue
        if cost[i][j] < np.inf and back[j] == i:
            col[i], ok[i] = j, True
            taken.add(j)
        else:
            rem_i.append(i)
    t = len(taken)
    need = min(sum(valid), mb)
    if t < need:
        rem_j = [j for j in range(mb) if j not in taken]
        width = len(rem_j)
        sub = [cost[i][j] for i in rem_i for j in rem_j]
        order = sorted(range(len(sub)), key=sub.__getitem__)   # stable: ties in order
        used_i, used_j = set(), set()
        for f in order:
            i, j = divmod(f, width)
            if i in used_i or j in used_j:
                continue
            if not sub[f] < np.inf:
                break
            col[rem_i[i]], ok[rem_i[i]] = rem_j[j], True
            used_i.add(i)
            used_j.add(j)
            t += 1
            if t == need:
                break
    return col, ok


def _greedy_stack(cost, m, mb):
    """Greedy pairs of a stack of cost matrices (R, m, mb), as the column of each row: the global
    cheapest pair of each matrix (the first in index order among equal ones), its row and column
    struck out, repeated."""
    r = cost.shape[0]
    cost = cost.copy()
    col, ok = np.zeros((r, m), dtype=int), np.zeros((r, m), dtype=bool)
    rows = np.arange(r)
    flat = cost.reshape(r, m * mb)
    for _ in range(min(m, mb)):
        f = flat.argmin(axis=1)
        i, j = np.divmod(f, mb)
        good = np.isfinite(flat[rows, f])
        if not good.any():
            break
        col[rows[good], i[good]], ok[rows[good], i[good]] = j[good], True
        cost[rows, i, :] = np.inf
        cost[rows, :, j] = np.inf
    return col, ok
