"""Critical speeds of many systems of the same size at once (the design-study fast path).

The search of :mod:`railstab.critical`, step for step, carried out on a stack of state
matrices A_i(V) = A0_i + A1_i / V: each step is one batched LAPACK call over every system
still at that step (numpy's stacked ``eig``/``eigvals``) and array arithmetic instead of
a Python loop per system.  The steps, as in the one-system solver:

1. coarse scan at the speeds of ``critical._scan_speeds`` (lazily, upwards);
2. greedy pairing of the eigenvalues of neighbouring samples on the predicted distance;
3. the Hermite dip test on every pair, splitting the interval at the interpolant's maximum;
4. at the first sign change of g(V) = max (Re p - NEUTRAL_TOL |p|), Newton on the margin of
   the crossing eigenvalue (the most unstable one on the unstable side, the one with the
   largest MAC with it on the stable side) kept in the bracket, accepted only after g is
   seen to change sign across the result within the tolerance;
5. the probes below the result where rising modes would cross by their linear prediction.

Eigenvalue derivatives come from the right eigenvectors and the inverse of their matrix,
dp_k/dV = (V^-1 A'(V) V)_kk with A'(V) = -A1 / V^2 (the rows of V^-1 are the left
eigenvectors scaled so that w^H v = 1).  Agreement with the one-system solver is tested
on random families of models (``tests/test_parametric.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .search import DIP_MARGIN, MAX_ITER, MAX_SPLITS, MIN_SPLIT, _margins, _scan_speeds, hermite_bracket_root
from ..modal import MAX_EIGENVALUE, NEUTRAL_TOL

__all__ = ["BatchCriticalSpeeds", "batch_critical_speeds"]


@dataclass
class BatchCriticalSpeeds:
    """Result of :func:`batch_critical_speeds`, one entry per system.

    Attributes
    ----------
    status : list of str
        ``ok``, ``stable-in-range``, ``unstable-at-low-end`` or ``error: ...``.
    speed : ndarray
        Critical speed, m/s (NaN unless ``ok``).
    eigenvalue : ndarray (complex)
        The eigenvalue on the imaginary axis at the critical speed (i omega, or 0 for a
        divergence); for ``unstable-at-low-end``, the most unstable eigenvalue at vmin.
    vector : ndarray (P, S) complex
        Its eigenvector of A.
    evaluations : ndarray of int
        Eigen-analyses per system.
    """

    status: list
    speed: np.ndarray
    eigenvalue: np.ndarray
    vector: np.ndarray
    evaluations: np.ndarray

    @property
    def frequency_hz(self) -> np.ndarray:
        return np.abs(self.eigenvalue.imag) / (2 * math.pi)


class _Samples:
    """Eigen-analyses of systems ``idx`` at ``speed``: eigenvalues without the zero cluster,
    their derivatives and eigenvectors; ``valid`` marks one member per complex pair (Im >= 0)."""

    __slots__ = ("idx", "speed", "ev", "d", "vec", "valid", "g")

    def __init__(self, idx, speed, ev, d, vec, valid, g):
        self.idx, self.speed, self.ev, self.d, self.vec, self.valid, self.g = idx, speed, ev, d, vec, valid, g

    def take(self, sel) -> "_Samples":
        return _Samples(*(x[sel] for x in (self.idx, self.speed, self.ev, self.d, self.vec, self.valid, self.g)))

    @staticmethod
    def join(parts: list["_Samples"]) -> "_Samples":
        parts = [p for p in parts if p is not None and p.idx.size]
        joined = _Samples(*(np.concatenate([getattr(p, k) for p in parts]) for k in _Samples.__slots__))
        return joined.take(np.argsort(joined.idx, kind="stable"))


class _Family:
    def __init__(self, constant, inverse_speed, cluster):
        self.a0, self.a1, self.cluster = constant, inverse_speed, int(cluster)
        self.count = np.zeros(constant.shape[0], dtype=int)

    def _matrices(self, idx, speed):
        return self.a0[idx] + self.a1[idx] * (1.0 / speed)[:, None, None]

    def sample(self, idx, speed) -> _Samples:
        idx, speed = np.asarray(idx, dtype=int), np.asarray(speed, dtype=float)
        np.add.at(self.count, idx, 1)
        a = self._matrices(idx, speed)
        w, vr = np.linalg.eig(a)
        w, vr = w.astype(complex), vr.astype(complex)
        try:
            vinv = np.linalg.inv(vr)
        except np.linalg.LinAlgError:   # a defective eigenvalue somewhere: NaN derivatives there only
            vinv = np.full_like(vr, np.nan)
            for t in range(vr.shape[0]):
                try:
                    vinv[t] = np.linalg.inv(vr[t])
                except np.linalg.LinAlgError:
                    pass
        # dp_k/dV = (V^-1 A' V)_kk, A' = -A1 / V^2
        d = -np.einsum("qkj,qjk->qk", vinv, self.a1[idx] @ vr) / (speed * speed)[:, None]
        order = np.argsort(np.abs(w), axis=1, kind="stable")[:, self.cluster:]
        ev = np.take_along_axis(w, order, axis=1)
        d = np.take_along_axis(d, order, axis=1)
        vec = np.take_along_axis(vr, order[:, None, :], axis=2)
        g = _margins(ev).max(axis=1) if ev.shape[1] else np.full(idx.size, -np.inf)
        return _Samples(idx, speed, ev, d, vec, ev.imag >= 0, g)

    def max_real(self, idx, speed) -> np.ndarray:
        idx, speed = np.asarray(idx, dtype=int), np.asarray(speed, dtype=float)
        np.add.at(self.count, idx, 1)
        w = np.linalg.eigvals(self._matrices(idx, speed)).astype(complex)
        w = np.take_along_axis(w, np.argsort(np.abs(w), axis=1, kind="stable")[:, self.cluster:], axis=1)
        return _margins(w).max(axis=1) if w.shape[1] else np.full(idx.size, -np.inf)


def _pairs(a: _Samples, b: _Samples):
    """Greedy pairing (cheapest first) of the valid eigenvalues of a and b, as critical._match."""
    dv = (b.speed - a.speed)[:, None]
    pred_a = a.ev + a.d * dv
    pred_b = b.ev - b.d * dv
    cost = np.abs(pred_a[:, :, None] - b.ev[:, None, :]) + np.abs(a.ev[:, :, None] - pred_b[:, None, :])
    cost /= np.abs(b.ev)[:, None, :] + 1e-300
    cost[~(a.valid[:, :, None] & b.valid[:, None, :])] = np.inf
    q, m = cost.shape[:2]
    if m == 0 or cost.shape[2] == 0:
        empty = np.zeros((q, 0), dtype=int)
        return empty, empty, np.zeros((q, 0), dtype=bool)
    ia = np.zeros((q, m), dtype=int)
    ib = np.zeros((q, m), dtype=int)
    ok = np.zeros((q, m), dtype=bool)
    rows = np.arange(q)
    flat = cost.reshape(q, m * m)
    for t in range(m):
        f = np.argmin(flat, axis=1)
        i, j = np.divmod(f, m)
        good = np.isfinite(flat[rows, f])
        if not good.any():
            break
        ia[:, t], ib[:, t], ok[:, t] = i, j, good
        cost[rows, i, :] = np.inf
        cost[rows, :, j] = np.inf
    return ia, ib, ok


def _interior_max(v0, v1, r0, r1, d0, d1):
    """Vectorised critical._interior_max: (max, where, interior) of the cubic Hermite interpolant."""
    h = v1 - v0
    m0, m1 = d0 * h, d1 * h
    c1 = m0
    c2 = 3.0 * (r1 - r0) - 2.0 * m0 - m1
    c3 = 2.0 * (r0 - r1) + m0 + m1
    qa, qb, qc = 3.0 * c3, 2.0 * c2, c1
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = qb * qb - 4.0 * qa * qc
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        quad = qa != 0
        t2 = np.where(quad, (-qb + sq) / (2.0 * qa), np.where(qb != 0, -qc / qb, np.nan))
        t3 = np.where(quad, (-qb - sq) / (2.0 * qa), np.nan)
    ts = np.stack([np.zeros_like(h), np.ones_like(h), t2, t3])
    inside = (ts >= 0.0) & (ts <= 1.0)
    vals = r0 + ts * (c1 + ts * (c2 + ts * c3))
    vals = np.where(inside, vals, -np.inf)
    k = np.argmax(vals, axis=0)           # first of equal values, as the loop's strict '>'
    best = np.take_along_axis(vals, k[None], axis=0)[0]
    t = np.take_along_axis(np.where(inside, ts, 0.0), k[None], axis=0)[0]
    return best, v0 + t * h, (t > 0.0) & (t < 1.0)


def _dip_splits(a: _Samples, b: _Samples, splits):
    """Speed at which to split [a, b] for each system (NaN: no dip), as critical._solve step 1."""
    ia, ib, ok = _pairs(a, b)
    if not ia.shape[1]:
        return np.full(a.idx.size, np.nan)
    pa = np.take_along_axis(a.ev, ia, axis=1)
    pb = np.take_along_axis(b.ev, ib, axis=1)
    da = np.take_along_axis(a.d.real, ia, axis=1)
    db = np.take_along_axis(b.d.real, ib, axis=1)
    band = NEUTRAL_TOL * np.maximum(np.abs(pa), np.abs(pb))
    va, vb = a.speed[:, None] + 0 * pa.real, b.speed[:, None] + 0 * pa.real
    top, where, interior = _interior_max(va, vb, pa.real, pb.real, da, db)
    smaller = np.minimum(-pa.real, -pb.real)
    near = interior & (top > -DIP_MARGIN * smaller)
    cand = ok & (pa.real < -band) & (pb.real < -band) & ((top > band) | near) \
        & ((vb - va) > MIN_SPLIT * vb)
    score = np.where(top > band, top - band, top + DIP_MARGIN * smaller)
    score = np.where(cand, score, -np.inf)
    k = np.argmax(score, axis=1)
    rows = np.arange(k.size)
    at = where[rows, k]
    has = cand[rows, k] & (splits < MAX_SPLITS) & (a.speed < at) & (at < b.speed)
    return np.where(has, at, np.nan)


@dataclass
class _Found:
    idx: np.ndarray
    speed: np.ndarray
    eigenvalue: np.ndarray
    vector: np.ndarray
    error: np.ndarray


def _crossings(s: _Samples, k, v_c, step) -> tuple[np.ndarray, np.ndarray]:
    rows = np.arange(k.size)
    p, d = s.ev[rows, k], s.d[rows, k]
    hopf = (p.imag != 0) & (np.abs(p.imag) > NEUTRAL_TOL * np.abs(p))
    p_c = np.where(hopf, 1j * (p.imag + d.imag * step), 0j)
    return p_c, s.vec[rows, :, k]


def _locate(fam: _Family, a: _Samples, b: _Samples, tol: float) -> _Found:
    """Vectorised critical._locate_max on the brackets [a, b] (g(a) <= 0 < g(b))."""
    q = a.idx.size
    rows = np.arange(q)
    lo, hi = a.speed.copy(), b.speed.copy()
    mb = _margins(b.ev)
    kb = np.argmax(mb, axis=1)
    ga, gb = a.g, mb[rows, kb]
    v = lo + ga / (ga - gb) * (hi - lo)
    db = b.d.real[rows, kb]
    good = (db > 0) & np.isfinite(db)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(good, np.maximum(v, hi - gb / np.where(good, db, 1.0)), v)
    v = np.where((lo < v) & (v < hi), v, 0.5 * (lo + hi))
    # better: the root of the cubic Hermite interpolant of the crossing mode (its partner at a)
    ia, ib, okp = _pairs(a, b)
    hit = okp & (ib == kb[:, None])
    has = hit.any(axis=1)
    ja = np.take_along_axis(ia, np.argmax(hit, axis=1)[:, None], axis=1)[:, 0]
    ma = _margins(a.ev)[rows, ja]
    dja = a.d.real[rows, ja]
    usable = has & (ma <= 0) & np.isfinite(dja) & np.isfinite(db)
    if usable.any():
        vh = hermite_bracket_root(lo, hi, ma, gb, dja, db)
        v = np.where(usable & (lo < vh) & (vh < hi), vh, v)
    best_vec = b.vec[rows, :, kb]
    best_p, best_v = b.ev[rows, kb], b.speed.copy()
    newton = np.full(q, np.nan)
    out_v = np.full(q, np.nan)
    out_p = np.zeros(q, complex)
    out_vec = np.zeros((q, b.vec.shape[1]), complex)
    done = np.zeros(q, dtype=bool)
    for _ in range(MAX_ITER):
        act = np.flatnonzero(~done)
        if not act.size:
            break
        s = fam.sample(a.idx[act], v[act])
        r_ = np.arange(act.size)
        marg = _margins(s.ev)
        kmax = np.argmax(marg, axis=1)
        g = marg[r_, kmax]
        ref = best_vec[act]
        overlap = np.abs(np.einsum("qs,qsm->qm", ref.conj(), s.vec)) ** 2 / (
            np.sum(np.abs(s.vec) ** 2, axis=1) * np.sum(np.abs(ref) ** 2, axis=1)[:, None])
        overlap = np.where(s.valid, overlap, -1.0)
        k = np.where(g >= 0, kmax, np.argmax(overlap, axis=1))
        r, dr = marg[r_, k], s.d.real[r_, k]
        va = v[act]
        stable = g <= 0
        lo[act] = np.where(stable, va, lo[act])
        hi[act] = np.where(stable, hi[act], va)
        upd = act[~stable]
        best_vec[upd] = s.vec[r_[~stable], :, kmax[~stable]]
        best_p[upd] = s.ev[r_[~stable], kmax[~stable]]
        best_v[upd] = va[~stable]
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where((dr != 0) & np.isfinite(dr), -r / np.where(dr != 0, dr, 1.0), np.inf)
        inside = ((lo[act] < va + step) & (va + step < hi[act])) | (step == 0)
        conv = inside & (np.abs(step) <= tol * va)
        finished = np.zeros(act.size, dtype=bool)
        if conv.any():
            c = np.flatnonzero(conv)
            v_c = va[c] + step[c]
            delta = 0.5 * tol * v_c
            other = np.where(stable[c], v_c + delta, v_c - delta)
            g_other = fam.max_real(a.idx[act[c]], other)
            changed = stable[c] != (g_other <= 0)
            fin = c[changed]
            if fin.size:
                p_c, vec = _crossings(s.take(fin), k[fin], va[fin] + step[fin], step[fin])
                out_v[act[fin]], out_p[act[fin]], out_vec[act[fin]] = va[fin] + step[fin], p_c, vec
                finished[fin] = True
            rest = c[~changed]
            lo_rest = g_other[~changed] <= 0
            lo[act[rest]] = np.where(lo_rest, other[~changed], lo[act[rest]])
            hi[act[rest]] = np.where(lo_rest, hi[act[rest]], other[~changed])
        narrow = ~finished & (hi[act] - lo[act] <= tol * hi[act])
        if narrow.any():
            j = act[narrow]
            out_v[j] = 0.5 * (lo[j] + hi[j])
            hopf = (best_p[j].imag != 0) & (np.abs(best_p[j].imag) > NEUTRAL_TOL * np.abs(best_p[j]))
            out_p[j] = np.where(hopf, 1j * best_p[j].imag, 0j)
            out_vec[j] = best_vec[j]
            finished |= narrow
        done[act[finished]] = True
        go = ~finished
        use_newton = go & inside & (np.isnan(newton[act]) | (np.abs(step) <= 0.5 * np.abs(newton[act])))
        mid = 0.5 * (lo[act] + hi[act])
        v[act] = np.where(use_newton, va + step, np.where(go, mid, v[act]))
        newton[act] = np.where(use_newton, step, np.nan)
    return _Found(a.idx.copy(), out_v, out_p, out_vec, ~done)


def _probe_lower(fam: _Family, a: _Samples, found: _Found, tol: float) -> _Found:
    """critical._solve's lower-root probes: where a mode rising at a would cross by its linear
    prediction below 0.95 V_c, look for an earlier sign change of g."""
    for _ in range(4):
        ok = ~found.error
        m = _margins(a.ev)
        d = a.d.real
        with np.errstate(divide="ignore", invalid="ignore"):
            lin = np.where((d > 0) & a.valid, a.speed[:, None] - m / d, np.inf)
        vc = found.speed[:, None]
        lin = np.where(ok[:, None] & (lin > a.speed[:, None]) & (lin < 0.95 * vc), lin, np.inf)
        cand = np.sort(lin, axis=1)[:, :3]
        lower = np.full(a.idx.size, np.nan)
        for r in range(cand.shape[1]):
            todo = np.flatnonzero(np.isfinite(cand[:, r]) & np.isnan(lower))
            if not todo.size:
                break
            x = cand[todo, r]
            probe = np.minimum(x * (1 + 1e-3) + 1e-12, 0.5 * (x + found.speed[todo]))
            hit = fam.max_real(a.idx[todo], probe) > 0
            lower[todo[hit]] = probe[hit]
        again = np.flatnonzero(np.isfinite(lower))
        if not again.size:
            break
        sub = a.take(again)
        new = _locate(fam, sub, fam.sample(sub.idx, lower[again]), tol)
        found.speed[again], found.eigenvalue[again] = new.speed, new.eigenvalue
        found.vector[again], found.error[again] = new.vector, new.error
    return found


def batch_critical_speeds(constant: np.ndarray, inverse_speed: np.ndarray, cluster: int, vmin: float,
                          vmax: float, tol: float = 1e-6) -> BatchCriticalSpeeds:
    """The critical speed in [vmin, vmax] of every system A_i(V) = A0_i + A1_i / V of a stack.

    Parameters
    ----------
    constant, inverse_speed : ndarray (P, S, S)
        A0 and A1 of each system (deflated null-space form, see :func:`railstab.formulation.deflate`).
    cluster : int
        Number of smallest eigenvalues that are zeros (the same for every system).
    vmin, vmax : float
        Speed range, m/s (validated by the caller).
    tol : float
        Relative tolerance on the critical speed.

    Returns
    -------
    BatchCriticalSpeeds
    """
    npts, size = constant.shape[0], constant.shape[1]
    fam = _Family(constant, inverse_speed, cluster)
    status = ["stable-in-range"] * npts
    speed = np.full(npts, np.nan)
    eig = np.zeros(npts, complex)
    vector = np.zeros((npts, size), complex)
    if npts == 0:
        return BatchCriticalSpeeds(status, speed, eig, vector, fam.count)
    scan = np.array(_scan_speeds(vmin, vmax), dtype=float)
    low = fam.sample(np.arange(npts), np.full(npts, scan[0]))
    huge = np.abs(low.ev).max(axis=1, initial=0.0) > MAX_EIGENVALUE      # as critical._check_magnitude
    for i in np.flatnonzero(huge):
        status[i] = f"error: eigenvalues above {MAX_EIGENVALUE:g} 1/s at {scan[0]:g} m/s"
    unstable = low.valid & (low.ev.real > NEUTRAL_TOL * np.abs(low.ev)) & ~huge[:, None]
    for i in np.flatnonzero(unstable.any(axis=1)):
        j = int(np.argmax(np.where(unstable[i], low.ev[i].real, -np.inf)))
        status[i], eig[i], vector[i] = "unstable-at-low-end", low.ev[i, j], low.vec[i, :, j]
    a = low.take(~unstable.any(axis=1) & ~huge)
    nxt = np.ones(a.idx.size, dtype=int)
    splits = np.zeros(a.idx.size, dtype=int)
    stacks: dict[int, list] = {}
    b = fam.sample(a.idx, np.full(a.idx.size, scan[1])) if a.idx.size else None
    nxt += 1
    brackets_a, brackets_b = [], []
    while a.idx.size:
        split = _dip_splits(a, b, splits)
        has = np.isfinite(split)
        change = ~has & (a.g <= 0) & (b.g > 0)
        adv = ~has & ~change
        if change.any():
            brackets_a.append(a.take(change))
            brackets_b.append(b.take(change))
        # advancing systems: the next sample is a split point left on the stack, or the next scan speed
        popped, fresh_idx, fresh_v, keep = [], [], [], np.zeros(a.idx.size, dtype=bool)
        for i in np.flatnonzero(adv):
            st = stacks.get(int(a.idx[i]))
            if st:
                popped.append(st.pop())
                keep[i] = True
            elif nxt[i] < scan.size:
                fresh_idx.append(i)
                fresh_v.append(scan[nxt[i]])
                nxt[i] += 1
                keep[i] = True
        for i in np.flatnonzero(has):
            stacks.setdefault(int(a.idx[i]), []).append(b.take([i]))
            fresh_idx.append(i)
            fresh_v.append(split[i])
            splits[i] += 1
            keep[i] = True
        new_a = _Samples.join([b.take(adv & keep), a.take(has)]) if keep.any() else None
        fresh = fam.sample(a.idx[fresh_idx], np.array(fresh_v)) if fresh_idx else None
        if new_a is None:
            break
        new_b = _Samples.join([fresh] + popped)
        state = {int(x): t for t, x in enumerate(a.idx)}
        order = np.array([state[int(x)] for x in new_a.idx], dtype=int)
        nxt, splits = nxt[order], splits[order]
        a, b = new_a, new_b
    if brackets_a:
        ba, bb = _Samples.join(brackets_a), _Samples.join(brackets_b)
        found = _probe_lower(fam, ba, _locate(fam, ba, bb, tol), tol)
        for t, i in enumerate(found.idx):
            if found.error[t]:
                status[i] = "error: the crossing could not be located (no convergence)"
                continue
            status[i], speed[i], eig[i], vector[i] = "ok", found.speed[t], found.eigenvalue[t], found.vector[t]
    return BatchCriticalSpeeds(status, speed, eig, vector, fam.count)
