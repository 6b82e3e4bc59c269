"""The critical-speed search, once, for one system or a stack of many.

The search runs on a family of state matrices (:class:`railstab.linear.formulation.InverseSpeedFamily`
or any object with its interface): it asks only for A(V) and dA/dV.  Each system walks its
own way through the speed range; every step that needs eigen-analyses is carried out for all
systems at that step at once (one LAPACK ``dgeev`` per matrix, array arithmetic across the
systems), and no step of one system depends on another, so a system gives the same result
alone (``critical_speed``) or in a stack of thousands (a design study).

Algorithm, per system (every eigen-analysis is counted):

1. **Coarse scan** at speeds spaced geometrically with a ratio of at most :data:`SCAN_RATIO`
   (at least three points), evaluated lazily upwards.  A sample is one ``dgeev`` with left and
   right eigenvectors of A(V): every physical eigenvalue p and its analytic derivative
   dp/dV = w^H A'(V) v / (w^H v).
2. **Tracking** between neighbouring samples: the eigenvalues (one per complex pair, Im p >= 0)
   are paired by greedy assignment on the distance between the predicted p + dp/dV dV and the
   eigenvalues found (:func:`~railstab.analysis.critical.kernels.pair_modes`).
3. **Dips**: on every interval the real part of every tracked mode is interpolated by a cubic
   Hermite polynomial.  Where the interpolant rises above the neutral band although both ends
   are stable, or turns round inside the interval and comes within :data:`DIP_MARGIN` of its
   smaller end value of zero, the interval is split at the interpolant's maximum and looked at
   again (at most :data:`MAX_SPLITS` times), so a mode that crosses Re = 0 and comes back
   between two scan points is not missed.
4. **Loss of stability**: where g(V) = max over the physical eigenvalues of Re p - NEUTRAL_TOL |p|
   changes sign (this needs no tracking), Newton's method on the margin of the crossing
   eigenvalue, started from the root of its Hermite interpolant and kept inside the bracket
   (bisection when a step leaves it or does not shrink it enough); a converged step is accepted
   only when g is seen to change sign across it within the tolerance.  Then probes below the
   result, where modes rising at the bracket's low end would cross by their linear prediction,
   look for an earlier sign change.
5. With ``all_crossings``, every sign change of a tracked mode (re-stabilisation, second modes) is
   located by Newton on that mode; an interval whose located crossings do not account for the
   change of the number of unstable eigenvalues is split and looked at again.
6. With ``verify = N``, max Re p is checked (eigenvalues only) at N speeds below the result,
   and the search is resumed from an instability found there (a window too narrow for step 3).

Zero and spurious eigenvalues never count: the family's counted cluster is removed at every
sample by :func:`railstab.linear.stability.cluster_mask` (the deflated null-space family has
none).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...linear.eigen import eig_real_stack, eigenvalue_derivative_rows, eigenvector_rows, eigvals_stack
from ...linear.stability import MAX_EIGENVALUE, MIN_SPECTRUM, cluster_mask, is_hopf, is_neutral, macs, margins, neutral_band
from .kernels import hermite_bracket_root, hermite_interior_max, pair_modes, scan_speeds

__all__ = ["SearchSettings", "Found", "SystemSearch", "search", "SCAN_RATIO", "MAX_SPLITS", "DIP_MARGIN",
           "MIN_SPLIT", "MAX_ITER"]

#: Largest ratio of neighbouring speeds of the coarse scan.
SCAN_RATIO = 2.0
#: Most splits of scan intervals to look for dips.
MAX_SPLITS = 24
#: A mode's interpolated real part that turns round inside an interval and comes within this
#: fraction of its smaller end value of zero makes the interval split.
DIP_MARGIN = 0.5
#: Intervals narrower than this fraction of the speed are not split.
MIN_SPLIT = 1e-3
#: Most Newton iterations per crossing.
MAX_ITER = 60
#: Most restarts of the search from instabilities the verification finds.
VERIFY_ROUNDS = 8
#: State matrices (with eigenvectors) formed at a time, bytes: memory stays bounded for large models.
CHUNK_BYTES = 64e6
#: ``verify="auto"``: this many eigenvalue-only checks per eigen-analysis the search spent (an
#: eigenvalue-only dgeev costs 0.4 to 0.7 of one with both eigenvectors, more the larger the model,
#: docs/performance.md), so the check costs less than the search itself; at least
#: :data:`VERIFY_MIN`, at most :data:`VERIFY_MAX`.
VERIFY_PER_ANALYSIS = 1.0
VERIFY_MIN, VERIFY_MAX = 8, 200


@dataclass
class SearchSettings:
    """Settings of :func:`search` (the module's constants by default, read when the search runs).

    Attributes
    ----------
    tol : float
        Relative tolerance on the critical speed.
    all_crossings : bool
        Locate every crossing in the range, not only the first loss of stability.
    verify : int or "auto"
        Speeds of the eigenvalue-only check below the result (0: none; ``"auto"``: about as many
        as cost the search's own eigen-analyses, :data:`VERIFY_PER_ANALYSIS`).
    """

    tol: float = 1e-6
    all_crossings: bool = False
    verify: int | str = 0
    scan_ratio: float | None = None
    max_splits: int | None = None
    dip_margin: float | None = None
    min_split: float | None = None
    max_iter: int | None = None

    def resolved(self) -> "SearchSettings":
        return SearchSettings(self.tol, self.all_crossings, self.verify if self.verify == "auto" else int(self.verify),
                              SCAN_RATIO if self.scan_ratio is None else self.scan_ratio,
                              MAX_SPLITS if self.max_splits is None else self.max_splits,
                              DIP_MARGIN if self.dip_margin is None else self.dip_margin,
                              MIN_SPLIT if self.min_split is None else self.min_split,
                              MAX_ITER if self.max_iter is None else self.max_iter)


@dataclass
class Found:
    """A physical eigenvalue crossing Re p = 0 (before labelling).

    Attributes
    ----------
    speed : float
        m/s.
    eigenvalue : complex
        At the crossing: i omega for a Hopf crossing, 0 for a divergence.
    derivative : complex
        dp/dV there, 1/s per m/s.
    direction : str
        ``"destabilising"`` or ``"stabilising"``.
    vector : ndarray (S,) complex
        The eigenvector of A at ``sample_speed``, whose eigenvalue is ``sample_eigenvalue``.
    """

    speed: float
    eigenvalue: complex
    derivative: complex
    direction: str
    vector: np.ndarray = field(repr=False)
    sample_speed: float = 0.0
    sample_eigenvalue: complex = 0j

    @property
    def kind(self) -> str:
        return "hopf" if self.eigenvalue.imag != 0 else "divergence"


@dataclass
class SystemSearch:
    """The result of the search for one system.

    Attributes
    ----------
    status : str
        ``"ok"``, ``"stable-in-range"``, ``"unstable-at-low-end"`` or ``"error: ..."``.
    crossings : list of Found
        By speed.
    unstable_at_low_end : list of (complex, ndarray)
        Unstable physical eigenvalues at vmin (Im p >= 0) and their eigenvectors, most unstable first.
    evaluations : int
        Eigen-analyses spent (those of the verification included).
    verification : int
        Of them, the eigenvalue-only checks of the verification grid.
    doubtful : bool
        A sample's counted cluster was ambiguous.
    """

    status: str = "stable-in-range"
    crossings: list = field(default_factory=list)
    unstable_at_low_end: list = field(default_factory=list)
    evaluations: int = 0
    verification: int = 0
    doubtful: bool = False
    low_speed: float = 0.0

    @property
    def critical(self) -> Found | None:
        """The first destabilising crossing (None unless ``status == "ok"``)."""
        if self.status != "ok":
            return None
        return next((c for c in self.crossings if c.direction == "destabilising"), None)


# ----------------------------------------------------------------------------- samples
class _Sample:
    """One system's eigen-analysis at one speed: its physical eigenvalues with Im p >= 0 (the
    member of a pair that is tracked), their derivatives dp/dV and eigenvectors (rows)."""

    __slots__ = ("speed", "ev", "d", "vec", "g")

    def __init__(self, speed, ev, d, vec, g):
        self.speed, self.ev, self.d, self.vec, self.g = speed, ev, d, vec, g


class _Stack:
    """Samples of several systems side by side (a leading system axis; ``valid`` marks the entries
    of systems with fewer eigenvalues than the widest)."""

    __slots__ = ("speed", "ev", "d", "vec", "valid", "g")

    def __init__(self, rows: list):
        self.speed = np.array([r.speed for r in rows])
        self.g = np.array([r.g for r in rows])
        if len(rows) == 1:
            r = rows[0]
            self.ev, self.d, self.vec = r.ev[None], r.d[None], r.vec[None]
            self.valid = np.ones(self.ev.shape, dtype=bool)
            return
        k, s = len(rows), rows[0].vec.shape[1]
        sizes = [r.ev.size for r in rows]
        m = max(sizes)
        # one concatenation per array (np.stack would cost a Python call per row)
        ev, d = np.concatenate([r.ev for r in rows]), np.concatenate([r.d for r in rows])
        vec = np.concatenate([r.vec for r in rows])
        if min(sizes) == m:
            self.ev, self.d, self.vec = ev.reshape(k, m), d.reshape(k, m), vec.reshape(k, m, s)
            self.valid = np.ones((k, m), dtype=bool)
            return
        self.valid = np.arange(m) < np.array(sizes)[:, None]       # each row's entries first, in order
        self.ev, self.d = np.zeros((k, m), complex), np.zeros((k, m), complex)
        self.vec = np.zeros((k, m, s), complex)
        self.ev[self.valid], self.d[self.valid], self.vec[self.valid] = ev, d, vec


class _Engine:
    """Eigen-analyses of a family's systems, counted per system.

    Every quantity of a system is computed by the same operations whatever the other systems of
    the stack (one ``dgeev`` per matrix, element-wise arithmetic, products per matrix and sums
    along contiguous rows), so a system's search does not depend on its company.
    """

    def __init__(self, family):
        self.family = family
        self.count = np.zeros(family.systems, dtype=int)
        self.doubt = np.zeros(family.systems, dtype=bool)
        #: State matrices (with their eigenvectors) per chunk of at most :data:`CHUNK_BYTES`.
        self.per_chunk = max(1, int(CHUNK_BYTES // (24 * family.states ** 2 + 1)))

    def _chunks(self, k: int):
        """Slices of at most :attr:`per_chunk` state matrices."""
        per = self.per_chunk
        return [slice(i, min(i + per, k)) for i in range(0, k, per)]

    def analyse(self, idx, speed) -> list[_Sample]:
        idx = np.asarray(idx, dtype=int)
        speed = np.asarray(speed, dtype=float)
        np.add.at(self.count, idx, 1)
        if idx.size <= self.per_chunk:
            return self._analyse(idx, speed)
        out: list[_Sample] = []
        for sl in self._chunks(idx.size):
            out += self._analyse(idx[sl], speed[sl])
        return out

    def _analyse(self, idx, speed) -> list[_Sample]:
        fam = self.family
        wr, wi, vectors = eig_real_stack(fam.state_matrices(speed, idx))
        valid = wi >= 0
        if fam.cluster:
            inside, ambiguous = cluster_mask(wr + 1j * wi, fam.cluster)
            valid &= ~inside
            self.doubt[idx[ambiguous]] = True
        k = idx.size
        at_row, at_col = np.nonzero(valid)
        counts = np.bincount(at_row, minlength=k) if k > 1 else np.array([at_col.size])
        m = int(counts.max(initial=0))
        padded = at_col.size < k * m
        if not padded:                          # as many at every system (always for one)
            cols = at_col.reshape(k, m)
            im, re = wi[valid].reshape(k, m), wr[valid].reshape(k, m)
        else:                                   # the valid columns first, padded
            cols = np.argsort(~valid, axis=1, kind="stable")[:, :m]
            rows = np.arange(k)[:, None]
            im, re = wi[rows, cols], wr[rows, cols]
        ev = re + 1j * im
        both = eigenvector_rows(im, vectors, cols)
        vr_rows, vl_rows = both[:, 0], both[:, 1]
        d = _family_derivatives(fam, speed, idx, vr_rows, vl_rows)
        g = margins(ev)
        if padded:
            g[np.arange(m) >= counts[:, None]] = -np.inf
        g = g.max(axis=1, initial=-np.inf).tolist()
        speeds, counts = speed.tolist(), counts.tolist()
        return [_Sample(speeds[t], ev[t, :counts[t]], d[t, :counts[t]], vr_rows[t, :counts[t]], g[t])
                for t in range(k)]

    def max_margin(self, idx, speed) -> np.ndarray:
        """g = max (Re p - NEUTRAL_TOL |p|) over the physical eigenvalues (eigenvalues only)."""
        idx = np.asarray(idx, dtype=int)
        speed = np.asarray(speed, dtype=float)
        np.add.at(self.count, idx, 1)
        if idx.size <= self.per_chunk:
            w = eigvals_stack(self.family.state_matrices(speed, idx))
        else:
            w = np.concatenate([eigvals_stack(self.family.state_matrices(speed[sl], idx[sl]))
                                for sl in self._chunks(idx.size)])
        g = margins(w)
        if self.family.cluster:
            inside, ambiguous = cluster_mask(w, self.family.cluster)
            g[inside] = -np.inf
            self.doubt[idx[ambiguous]] = True
        return g.max(axis=1, initial=-np.inf)


def _family_derivatives(family, speed, idx, vr_rows, vl_rows) -> np.ndarray:
    """dp/dV (:func:`~railstab.linear.eigen.eigenvalue_derivative_rows`) of the systems ``idx`` at
    ``speed``, from the family's products where it offers them, else from its dA/dV."""
    products = getattr(family, "derivative_products", None)
    if products is not None:
        return eigenvalue_derivative_rows(None, vr_rows, vl_rows,
                                          products=lambda wc, vr: products(wc, vr, speed, idx))
    return eigenvalue_derivative_rows(family.derivatives(speed, idx), vr_rows, vl_rows)


def _crossing(s: _Sample, k: int, speed: float, step: float, direction: str = "destabilising") -> Found:
    p, d = complex(s.ev[k]), complex(s.d[k])
    p_c = complex(0.0, p.imag + d.imag * step) if is_hopf(p) else 0j
    return Found(float(speed), p_c, d, direction, s.vec[k], s.speed, p)


# ----------------------------------------------------------------------------- steps
def _dip_splits(a: _Stack, b: _Stack, ib, ok, splits, st: SearchSettings) -> np.ndarray:
    """Speed at which to split each interval [a, b] (NaN: no dip), step 3; mode t of a is paired
    with ib[:, t] of b where ok (:func:`pair_modes`: every mode of a, in order).

    The cubic Hermite interpolant of a mode is at most max(r0, r1) + 4/27 (max(m0, 0) + max(-m1, 0))
    (m = slope times the interval; the basis functions t (1 - t)^2 and t^2 (1 - t) peak at 4/27): a
    mode whose bound stays below both thresholds has no dip, so only the others are interpolated."""
    nan = np.full(a.speed.size, np.nan)
    if not ib.shape[1]:
        return nan
    rows = np.arange(a.speed.size)[:, None]
    pa, pb = a.ev, b.ev[rows, ib]
    ra, rb = pa.real, pb.real
    da, db = a.d.real, b.d[rows, ib].real
    va, vb = a.speed[:, None], b.speed[:, None]
    h = vb - va
    band = neutral_band(np.maximum(np.abs(pa), np.abs(pb)))
    top_end = np.maximum(ra, rb)
    smaller = -top_end          # min(-ra, -rb): where it matters both are negative, so the same number
    m0, m1 = da * h, db * h
    bound = top_end + (4.0 / 27.0) * (np.maximum(m0, 0.0) + np.maximum(-m1, 0.0))
    bound += 1e-9 * (np.abs(ra) + np.abs(rb) + np.abs(m0) + np.abs(m1))      # round-off of the interpolant
    # both ends below the band: max(ra, rb) < -band
    maybe = ok & (top_end < -band) & ((bound > band) | (bound > -st.dip_margin * smaller))
    maybe &= (h > st.min_split * vb) & (splits < st.max_splits)[:, None]
    if not maybe.any():
        return nan
    top, where, interior = hermite_interior_max(va, vb, ra, rb, da, db)
    near = interior & (top > -st.dip_margin * smaller)
    cand = maybe & ((top > band) | near)
    score = np.where(cand, np.where(top > band, top - band, top + st.dip_margin * smaller), -np.inf)
    k = np.argmax(score, axis=1)
    r = rows[:, 0]
    at = where[r, k]
    has = cand[r, k] & (a.speed < at) & (at < b.speed)
    return np.where(has, at, np.nan)


def _start_points(sa: _Stack, sb: _Stack, pairs=None):
    """Step 4's first guess in each bracket [a, b]: the secant of g, improved by Newton from the
    unstable end, replaced by the root of the crossing mode's Hermite interpolant when that is inside
    the bracket; (speeds, the most unstable eigenvalue at b per bracket)."""
    rows = np.arange(sa.speed.size)
    lo, hi = sa.speed, sb.speed
    mb = margins(sb.ev)
    if not sb.valid.all():
        mb[~sb.valid] = -np.inf
    kb = np.argmax(mb, axis=1)
    ga, gb = sa.g, mb[rows, kb]
    v = lo + ga / (ga - gb) * (hi - lo)
    db = sb.d.real[rows, kb]
    good = (db > 0) & np.isfinite(db)
    v = np.where(good, np.maximum(v, hi - gb / np.where(good, db, 1.0)), v)
    v = np.where((lo < v) & (v < hi), v, 0.5 * (lo + hi))
    ib, okp = pairs if pairs is not None else \
        pair_modes(sa.ev, sa.d, sa.valid, sb.ev, sb.d, sb.valid, sb.speed - sa.speed)[1:]
    hit = okp & (ib == kb[:, None])
    ja = np.argmax(hit, axis=1)         # the partner at a of the most unstable mode at b (ia[:, t] = t)
    ma = margins(sa.ev[rows, ja])
    dja = sa.d.real[rows, ja]
    usable = hit.any(axis=1) & (ma <= 0) & np.isfinite(dja) & np.isfinite(db)
    if usable.any():
        vh = hermite_bracket_root(lo, hi, ma, gb, dja, db)
        v = np.where(usable & (lo < vh) & (vh < hi), vh, v)
    return v, kb


def _crossing_modes(s: _Stack, best: list, kbest: list, todo: list):
    """The margin g and the crossing eigenvalue of each sample of a Newton round: the most unstable
    one, except on the stable side, where it is the one most like (MAC) the most unstable one at the
    bracket's unstable end; (g, the most unstable, the crossing one)."""
    marg = margins(s.ev)
    if not s.valid.all():
        marg[~s.valid] = -np.inf
    kmax = marg.argmax(axis=1)
    g = marg[np.arange(len(todo)), kmax]
    k = kmax.copy()
    stable_rows = np.flatnonzero(g < 0)
    if stable_rows.size:
        ref = np.stack([best[todo[u]].vec[kbest[todo[u]]] for u in stable_rows.tolist()])
        overlap = macs(ref[:, None, :], s.vec[stable_rows])
        overlap[~s.valid[stable_rows]] = -1.0        # padded entries
        k[stable_rows] = overlap.argmax(axis=1)
    return marg, g, kmax, k


def _locate(eng: _Engine, idx, a: list, b: list, st: SearchSettings, pairs=None) -> list:
    """The loss of stability inside each bracket [a, b] with g(a) <= 0 < g(b), step 4: a root of g
    by Newton on the crossing eigenvalue's margin; a Found per bracket, or None without convergence.
    ``pairs``: (ib, ok) of :func:`pair_modes` for the brackets, when known."""
    tol = st.tol
    sa, sb = _Stack(a), _Stack(b)
    q = len(a)
    v, kb = _start_points(sa, sb, pairs)
    lo, hi = sa.speed.copy(), sb.speed.copy()
    best = list(b)                      # per bracket: the unstable end and its most unstable eigenvalue
    kbest = kb.tolist()
    newton = [None] * q
    out: list = [None] * q
    todo = list(range(q))
    v = v.tolist()
    lo, hi = lo.tolist(), hi.tolist()
    for _ in range(st.max_iter):
        if not todo:
            break
        samples = eng.analyse(idx[todo], [v[t] for t in todo])
        s = _Stack(samples)
        marg, g, kmax, k = _crossing_modes(s, best, kbest, todo)
        r_ = np.arange(len(todo))
        r, dr = marg[r_, k].tolist(), s.d.real[r_, k].tolist()
        steps = [-ru / du if du != 0 and math.isfinite(du) else math.inf for ru, du in zip(r, dr)]
        checks, later = [], []
        for u, t in enumerate(todo):
            vt, gt, step = v[t], float(g[u]), steps[u]
            if gt <= 0:
                lo[t] = vt
            else:
                hi[t], best[t], kbest[t] = vt, samples[u], int(kmax[u])
            inside = lo[t] < vt + step < hi[t] or step == 0
            if inside and abs(step) <= tol * vt:
                v_c = vt + step
                delta = 0.5 * tol * v_c
                checks.append((u, t, v_c, step, v_c + delta if gt <= 0 else v_c - delta, gt <= 0, inside))
            else:
                later.append((u, t, step, inside))
        if checks:
            g_other = eng.max_margin(idx[[c[1] for c in checks]], [c[4] for c in checks])
            for (u, t, v_c, step, other, stable, inside), go in zip(checks, g_other.tolist()):
                if stable != (go <= 0):       # g changes sign between v and other: done
                    out[t] = _crossing(samples[u], int(k[u]), v_c, step)
                    continue
                if go <= 0:
                    lo[t] = other
                else:
                    hi[t] = other
                later.append((u, t, step, inside))
        nxt = []
        for u, t, step, inside in sorted(later, key=lambda x: x[0]):
            if hi[t] - lo[t] <= tol * hi[t]:
                out[t] = _crossing(best[t], kbest[t], 0.5 * (lo[t] + hi[t]), 0.0)
                continue
            # Newton while it stays inside the bracket and its steps at least halve; else bisection
            if inside and (newton[t] is None or abs(step) <= 0.5 * abs(newton[t])):
                v[t], newton[t] = v[t] + step, step
            else:
                v[t], newton[t] = 0.5 * (lo[t] + hi[t]), None
            nxt.append(t)
        todo = nxt
    return out


def _probe_lower(eng: _Engine, idx, a: list, found: list, st: SearchSettings) -> list:
    """Where a mode rising at a would cross by its linear prediction below 0.95 V_c, look for an
    earlier sign change of g (up to four rounds); the located crossings, updated."""
    ends = _Stack(a)
    d = ends.d.real
    # where each mode's linear prediction from a crosses (padded entries have d = 0: never)
    lin = np.where(d > 0, ends.speed[:, None] - margins(ends.ev) / d, np.inf)
    above = lin > ends.speed[:, None]
    for _ in range(4):
        live = [t for t, c in enumerate(found) if c is not None]
        if not live:
            break
        below = np.array([0.95 * found[t].speed for t in live])[:, None]
        here = lin[live]
        ahead = np.where(above[live] & (here < below), here, np.inf)
        cand = []
        for t, xs in zip(live, np.sort(ahead, axis=1)[:, :3].tolist()):     # the three nearest, in order
            xs = [x for x in xs if x < np.inf]
            if xs:
                c = found[t]
                cand.append((t, [min(x * (1 + 1e-3) + 1e-12, 0.5 * (x + c.speed)) for x in xs]))
        lower: dict[int, float] = {}
        for r in range(3):
            ask = [(t, probes[r]) for t, probes in cand if t not in lower and r < len(probes)]
            if not ask:
                break
            g = eng.max_margin(idx[[t for t, _ in ask]], [x for _, x in ask])
            for (t, x), gt in zip(ask, g.tolist()):
                if gt > 0:
                    lower[t] = x
        if not lower:
            break
        again = sorted(lower)
        ends = eng.analyse(idx[again], [lower[t] for t in again])
        new = _locate(eng, idx[again], [a[t] for t in again], ends, st)
        for t, c in zip(again, new):
            found[t] = c
    return found


def _tracked(eng: _Engine, items: list, st: SearchSettings) -> list:
    """Newton on Re p(V) = 0 of tracked modes, step 5: items (system, a, ia, b, ib) with a sign
    change; a Found each, or None where tracking lost the mode."""
    tol = st.tol
    out: list = [None] * len(items)
    state = []
    for sys_, a, ia, b, ib in items:
        p_lo, p_hi = complex(a.ev[ia]), complex(b.ev[ib])
        d_lo, d_hi = complex(a.d[ia]), complex(b.d[ib])
        dest = p_lo.real < 0
        sgn = 1.0 if dest else -1.0
        v = float(hermite_bracket_root(a.speed, b.speed, sgn * p_lo.real, sgn * p_hi.real, sgn * d_lo.real,
                                       sgn * d_hi.real))
        state.append([sys_, a.speed, b.speed, p_lo, p_hi, d_lo, d_hi, dest, v, None])
    todo = list(range(len(items)))
    for _ in range(st.max_iter):
        if not todo:
            break
        preds = []
        for t in todo:
            _, lo, hi, p_lo, p_hi, d_lo, d_hi, _, v, _ = state[t]
            ref_v, ref_p, ref_d = (lo, p_lo, d_lo) if abs(v - lo) <= abs(hi - v) else (hi, p_hi, d_hi)
            pred = ref_p + ref_d * (v - ref_v)
            preds.append(pred if pred.imag >= 0 else pred.conjugate())
        samples = eng.analyse(np.array([state[t][0] for t in todo]), [state[t][8] for t in todo])
        nxt = []
        for t, s, pred in zip(todo, samples, preds):
            sys_, lo, hi, p_lo, p_hi, d_lo, d_hi, dest, v, last = state[t]
            k = int(np.argmin(np.abs(s.ev - pred)))
            p, d = complex(s.ev[k]), complex(s.d[k])
            r, dr = p.real, d.real
            if (r < 0) == dest:
                lo, p_lo, d_lo = v, p, d
            else:
                hi, p_hi, d_hi = v, p, d
            step = -r / dr if dr != 0 and math.isfinite(dr) else math.inf
            # Newton converges quadratically: with K = |s_k| / s_(k-1)^2 from the last two steps, the
            # error left after this step is about K s_k^2; accept when that is well below the tolerance
            converged = (abs(step) <= tol * v or (
                last is not None and last != 0 and math.isfinite(step) and abs(step) < 0.1 * abs(last)
                and abs(step) ** 3 / last ** 2 <= 0.1 * tol * v)) and lo <= v + step <= hi
            last = step
            if converged or hi - lo <= tol * v:
                if abs(p.real) > 1e-3 * abs(p) and not converged:
                    continue    # the tracked eigenvalue is not the one crossing here
                out[t] = _crossing(s, k, v + step if converged else 0.5 * (lo + hi), step if converged else 0.0,
                                   "destabilising" if dest else "stabilising")
                continue
            v_new = v + step
            if not (lo < v_new < hi) or abs(step) > 0.5 * (hi - lo):
                v_new, last = 0.5 * (lo + hi), None   # Newton leaves the bracket or converges slowly
            state[t] = [sys_, lo, hi, p_lo, p_hi, d_lo, d_hi, dest, v_new, last]
            nxt.append(t)
        todo = nxt
    return out


def _unstable_count(s: _Sample) -> int:
    return int(np.sum(margins(s.ev) > 0))


# ----------------------------------------------------------------------------- the walk
class _Walk:
    """One system's way through the speed range."""

    __slots__ = ("system", "samples", "i", "nxt", "splits", "crossings", "first_only", "done", "found")

    def __init__(self, system: int, low: _Sample, first_only: bool):
        self.system, self.samples, self.i, self.nxt, self.splits = system, [low], 0, 1, 0
        self.crossings: list = []
        self.first_only, self.done, self.found = first_only, False, False


def _round(eng: _Engine, walks: list, scan: np.ndarray, st: SearchSettings, failed: set) -> None:
    """One step of every walk: look at its current interval, split it, locate a crossing, or move on."""
    sa, sb = _Stack([w.samples[w.i] for w in walks]), _Stack([w.samples[w.i + 1] for w in walks])
    ia, ib, ok = pair_modes(sa.ev, sa.d, sa.valid, sb.ev, sb.d, sb.valid, sb.speed - sa.speed)
    split = _dip_splits(sa, sb, ib, ok, np.array([w.splits for w in walks]), st)
    splitting = np.isfinite(split).tolist()
    # the loss of stability: g changes sign (no tracking needed, so modes passing each other cannot hide it)
    brackets = [t for t, (here, ga, gb) in enumerate(zip(splitting, sa.g.tolist(), sb.g.tolist()))
                if not here and ga <= 0 < gb]
    if brackets:
        idx = np.array([walks[t].system for t in brackets])
        lows = [walks[t].samples[walks[t].i] for t in brackets]
        sel = np.array(brackets)
        pairs = (ib[sel], ok[sel]) if len(walks) > 1 else (ib, ok)
        found = _locate(eng, idx, lows, [walks[t].samples[walks[t].i + 1] for t in brackets], st, pairs)
        found = _probe_lower(eng, idx, lows, found, st)
        for t, c in zip(brackets, found):
            if c is None:        # one system's failure never stops the others
                failed.add(walks[t].system)
                walks[t].done = True
                continue
            walks[t].crossings.append(c)
            walks[t].found = True
    requests: list = []        # (walk, speed, position to insert at)
    if st.all_crossings:
        _all_crossings(eng, walks, splitting, ia, ib, ok, st, requests)
    asked = {id(r[0]) for r in requests}
    for t, w in enumerate(walks):
        if w.done:
            continue
        if splitting[t]:
            requests.append((w, float(split[t]), w.i + 1))
            w.splits += 1
        elif id(w) not in asked:
            if w.found and w.first_only:
                w.done = True
                continue
            w.i += 1
            if w.i == len(w.samples) - 1:     # the next scan speed
                if w.nxt == scan.size:
                    w.done = True
                else:
                    requests.append((w, float(scan[w.nxt]), len(w.samples)))
                    w.nxt += 1
    if requests:
        new = eng.analyse([r[0].system for r in requests], [r[1] for r in requests])
        for (w, _, at), s in zip(requests, new):
            w.samples.insert(at, s)


def _all_crossings(eng, walks, splitting, ia, ib, ok, st, requests) -> None:
    """Step 5 for the walks not splitting a dip."""
    items, owner = [], []
    for t, w in enumerate(walks):
        if splitting[t]:
            continue
        a, b = w.samples[w.i], w.samples[w.i + 1]
        for u in np.flatnonzero(ok[t]):
            i, j = int(ia[t, u]), int(ib[t, u])
            pa, pb = a.ev[i], b.ev[j]
            if is_neutral(pa) or is_neutral(pb) or (pa.real < 0) == (pb.real < 0):
                continue
            items.append((w.system, a, i, b, j))
            owner.append(t)
    located = _tracked(eng, items, st) if items else []
    here: dict[int, list] = {}
    for t, c in zip(owner, located):
        w = walks[t]
        a, b = w.samples[w.i], w.samples[w.i + 1]
        if c is None or not a.speed <= c.speed <= b.speed:
            continue    # tracking lost the mode here
        mine = here.setdefault(t, [])
        if not any(abs(c.speed - x.speed) <= 1e3 * st.tol * c.speed and c.direction == x.direction
                   for x in w.crossings + mine):
            mine.append(c)
    for t, w in enumerate(walks):
        if splitting[t]:
            continue
        a, b = w.samples[w.i], w.samples[w.i + 1]
        mine = here.get(t, [])
        # the number of unstable eigenvalues must change by what was found; if not, tracking over this
        # interval is not trustworthy: split it and look at both halves
        change = _unstable_count(b) - _unstable_count(a)
        net = sum(1 if c.direction == "destabilising" else -1 for c in mine)
        net += sum(1 for c in w.crossings if a.speed <= c.speed <= b.speed and c.direction == "destabilising"
                   and c not in mine)
        if net != change and w.splits < 4 * st.max_splits and (b.speed - a.speed) > st.min_split * b.speed:
            w.crossings = [c for c in w.crossings if not a.speed <= c.speed <= b.speed]
            w.found = False
            requests.append((w, math.sqrt(a.speed * b.speed), w.i + 1))
            w.splits += 1
            continue
        w.crossings += mine


def verify_speeds(setting, evaluations: int) -> int:
    """The number of speeds of the verification: ``setting``, or for ``"auto"`` about as many
    eigenvalue-only checks as cost the ``evaluations`` eigen-analyses of the search."""
    if setting == "auto":
        return int(min(VERIFY_MAX, max(VERIFY_MIN, round(VERIFY_PER_ANALYSIS * evaluations))))
    return int(setting)


def _verify(eng: _Engine, walks: list, results: list, vmin: float, vmax: float, st: SearchSettings,
            failed: set) -> None:
    """Step 6: max Re p at ``verify`` speeds below each result; the search resumes from an instability found."""
    sizes = {w.system: verify_speeds(st.verify, int(eng.count[w.system])) for w in walks}
    todo = [w for w in walks if sizes[w.system] > 0]
    for _ in range(VERIFY_ROUNDS):
        if not todo:
            break
        grids = []
        for w in todo:
            first = next((c for c in sorted(w.crossings, key=lambda c: c.speed)
                          if c.direction == "destabilising"), None)
            grids.append(np.geomspace(vmin, first.speed if first else vmax, sizes[w.system] + 2)[1:-1])
        idx = np.concatenate([np.full(g.size, w.system) for w, g in zip(todo, grids)])
        g_all = eng.max_margin(idx, np.concatenate(grids))
        hits, start = [], 0
        for w, grid in zip(todo, grids):
            g = g_all[start:start + grid.size]
            start += grid.size
            results[w.system].verification += grid.size
            j = np.flatnonzero(g > 0)
            if j.size:
                j = int(j[0])
                hits.append((w, float(grid[j - 1]) if j else vmin, float(grid[j])))
        if not hits:
            break
        ends = eng.analyse([w.system for w, _, _ in hits] * 2, [x for _, x, _ in hits] + [y for _, _, y in hits])
        lows, highs = ends[:len(hits)], ends[len(hits):]
        go = [t for t in range(len(hits)) if lows[t].g <= 0 < highs[t].g]
        if not go:
            break
        idx = np.array([hits[t][0].system for t in go])
        found = _locate(eng, idx, [lows[t] for t in go], [highs[t] for t in go], st)
        todo = []
        for t, c in zip(go, found):
            w = hits[t][0]
            if c is None:
                failed.add(w.system)
                continue
            w.crossings.append(c)
            todo.append(w)


def search(family, vmin: float, vmax: float, settings: SearchSettings | None = None) -> list[SystemSearch]:
    """The critical speed in [vmin, vmax] of every system of a family of state matrices.

    Parameters
    ----------
    family : InverseSpeedFamily (or a family with its interface)
    vmin, vmax : float
        The speed range, m/s (checked by the caller: :func:`railstab.analysis.critical.check_range`).
    settings : SearchSettings, optional

    Returns
    -------
    list of SystemSearch
        One per system of the family.
    """
    # the search computes with inf and NaN on purpose (w^H v = 0, modes that never cross, padded entries)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _search(family, vmin, vmax, settings)


def _search(family, vmin: float, vmax: float, settings: SearchSettings | None) -> list[SystemSearch]:
    st = (settings or SearchSettings()).resolved()
    npts = family.systems
    eng = _Engine(family)
    results = [SystemSearch(low_speed=vmin) for _ in range(npts)]
    if npts == 0:
        return results
    scan = scan_speeds(vmin, vmax, st.scan_ratio)
    low = eng.analyse(np.arange(npts), np.full(npts, vmin))
    ends = _Stack(low)                  # the checks of every system at once (padded entries are 0)
    tops = np.abs(ends.ev).max(axis=1, initial=0.0).tolist()
    unstable = margins(ends.ev) > 0
    walks = []
    for i, (s, top, some) in enumerate(zip(low, tops, unstable.any(axis=1).tolist())):
        if not top <= MAX_EIGENVALUE:
            results[i].status = (f"error: eigenvalues up to {top:.3g} 1/s at {vmin:g} m/s: the range starts too "
                                 f"low, or masses, stiffnesses or dimensions of the model are out of any physical "
                                 f"range (a railway vehicle's are below {MAX_EIGENVALUE:g} 1/s)")
            continue
        if s.ev.size and top < MIN_SPECTRUM:
            results[i].status = (f"error: every eigenvalue is below {MIN_SPECTRUM:g} 1/s at {vmin:g} m/s (the "
                                 f"largest {top:.3g}): masses, inertias or stiffnesses of the model are out of any "
                                 "physical range")
            continue
        if some:
            bad = np.flatnonzero(unstable[i])
            bad = bad[np.argsort(-s.ev.real[bad], kind="stable")]
            results[i].unstable_at_low_end = [(complex(s.ev[j]), s.vec[j]) for j in bad]
            if not st.all_crossings:
                results[i].status = "unstable-at-low-end"
                continue
        walks.append(_Walk(i, s, first_only=not st.all_crossings and not some))
    active = list(walks)
    failed: set[int] = set()
    # the right end of the first interval (the scan is evaluated lazily, upwards)
    if active:
        nxt = eng.analyse([w.system for w in active], np.full(len(active), scan[1]))
        for w, s in zip(active, nxt):
            w.samples.append(s)
            w.nxt = 2
    while active:
        _round(eng, active, scan, st, failed)
        active = [w for w in active if not w.done]
    if st.verify:
        checked = [w for w in walks if w.system not in failed and not results[w.system].unstable_at_low_end]
        _verify(eng, checked, results, vmin, vmax, st, failed)
    for w in walks:
        r = results[w.system]
        if w.system in failed:
            r.status = "error: the crossing could not be located (no convergence)"
            continue
        r.crossings = sorted(w.crossings, key=lambda c: c.speed)
        if r.unstable_at_low_end:
            r.status = "unstable-at-low-end"
        elif any(c.direction == "destabilising" for c in r.crossings):
            r.status = "ok"
    for i, r in enumerate(results):
        r.evaluations = int(eng.count[i])
        r.doubtful = bool(eng.doubt[i])
    return results
