"""Critical speed: the lowest speed at which a physical eigenvalue reaches Re p = 0.

Algorithm (every step counts its eigen-analyses):

1. **Coarse scan** at speeds spaced geometrically with a ratio of at most
   :data:`SCAN_RATIO` (at least three points).  Each sample is one dgeev with left
   and right eigenvectors of A(V), which gives every physical eigenvalue p and its
   analytic derivative dp/dV = w^H A'(V) v / (w^H v).
2. **Tracking** between neighbouring samples: the eigenvalues (one per complex
   pair, Im p >= 0) are paired by assignment on the distance between the
   predicted p + dp/dV dV and the eigenvalues found.
3. **Dips**: on every interval the real part of every tracked mode is
   interpolated by a cubic Hermite polynomial (values and derivatives at both
   ends).  Where the interpolant rises above the neutral band although both ends
   are stable, or turns round inside the interval and comes within
   :data:`DIP_MARGIN` of its smaller end value of zero, the interval is split at
   the interpolant's maximum and looked at again (at most :data:`MAX_SPLITS`
   times), so a mode that crosses Re = 0 and comes back between two scan points
   is not missed.
4. **Crossings**: a sign change of Re p of a tracked mode brackets a crossing,
   located by Newton's method on Re p(V) with the analytic derivative, started
   from the root of the Hermite interpolant and kept inside the bracket (a step
   that leaves it, or does not shrink it enough, is replaced by bisection),
   until the Newton step is below ``tol`` times the speed.

Zero and spurious eigenvalues never count: at each sample the zero cluster is
removed by the count rule of :mod:`railstab.modes`.  By default the null-space
formulation is used (fewer states, no spurious modes); both give the same
physical eigenvalues.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...mechanics.assembly import assemble
from ...linear.eigen import eig_lr, pick_eigenvectors
from ...errors import RequestError
from ...linear.formulation import Formulation, deflate, formulate
from ..labels import coordinate_scales, mode_label
from ...model import Model, load_model
from ..modal import NEUTRAL_TOL, normalise_shape

__all__ = ["Crossing", "CriticalSpeed", "CriticalSpeedSolver", "critical_speed", "SCAN_RATIO", "MAX_SPLITS"]

#: Largest ratio of neighbouring speeds of the coarse scan.
SCAN_RATIO = 2.0
#: Most splits of scan intervals to look for dips.
MAX_SPLITS = 24
#: A mode's interpolated real part that turns round inside an interval and comes within this
#: fraction of its smaller end value of zero makes the interval split.
DIP_MARGIN = 0.5
#: Intervals narrower than this fraction of the speed are not split.
MIN_SPLIT = 1e-3
#: Most root-finding iterations per crossing.
MAX_ITER = 60


@dataclass
class _Sample:
    speed: float
    eigenvalues: np.ndarray     # physical, Im >= 0
    derivatives: np.ndarray     # dp/dV
    vectors: np.ndarray         # right eigenvectors (state space)


@dataclass
class Crossing:
    """A physical eigenvalue crossing Re p = 0.

    Attributes
    ----------
    speed : float
        m/s.
    eigenvalue : complex
        p at the crossing (Re p = 0 to the tolerance), Im p >= 0, 1/s.
    kind : str
        ``"hopf"`` (a complex pair) or ``"divergence"`` (a real eigenvalue).
    direction : str
        ``"destabilising"`` (Re p grows through 0 with speed) or ``"stabilising"``.
    frequency_hz : float
    label : str
    derivative : complex
        dp/dV at the crossing, 1/s per m/s.
    """

    speed: float
    eigenvalue: complex
    kind: str
    direction: str
    frequency_hz: float
    label: str
    derivative: complex
    shape: np.ndarray = field(repr=False, default=None)

    def to_dict(self) -> dict:
        return {"speed": self.speed, "speed_kmh": self.speed * 3.6,
                "eigenvalue": [self.eigenvalue.real, self.eigenvalue.imag], "kind": self.kind,
                "direction": self.direction, "frequency_hz": self.frequency_hz, "label": self.label,
                "derivative": [self.derivative.real, self.derivative.imag]}


@dataclass
class CriticalSpeed:
    """Result of :func:`critical_speed`.

    Attributes
    ----------
    critical_speed : float or None
        The lowest speed of loss of stability in the range, m/s; None when the
        motion is stable throughout or already unstable at the low end.
    status : str
        ``"ok"``, ``"stable-in-range"`` or ``"unstable-at-low-end"``.
    crossings : list of Crossing
        The crossing found first (or all of them with ``all_crossings``), by speed.
    unstable_at_low_end : list of complex
        Physical eigenvalues with Re p > 0 at the low end of the range.
    evaluations : int
        Eigen-analyses spent.
    """

    model: Model
    speed_range: tuple[float, float]
    method: str
    tol: float
    status: str
    critical: Crossing | None
    crossings: list[Crossing]
    unstable_at_low_end: list[tuple[complex, str]]
    evaluations: int
    samples: list[_Sample] = field(repr=False, default_factory=list)
    verification: int = 0   # of the evaluations, eigenvalue-only checks of the dense verification grid

    @property
    def critical_speed(self) -> float | None:
        return None if self.critical is None else self.critical.speed

    def summary(self) -> str:
        m = self.model
        head = m.name + (f" [{m.variant}]" if m.variant else "")
        lo, hi = self.speed_range
        rng = f"{lo:.4g}-{hi:.4g} m/s ({lo * 3.6:.4g}-{hi * 3.6:.4g} km/h)"
        if self.status == "unstable-at-low-end":
            p, label = max(self.unstable_at_low_end, key=lambda t: t[0].real)
            return (f"{head}: already UNSTABLE at the low end of {rng}: p = {p.real:.4g} + {abs(p.imag):.4g}i "
                    f"1/s ({label})")
        if self.critical is None:
            return f"{head}: stable over {rng}; no critical speed in the range"
        c = self.critical
        return (f"{head}: critical speed {c.speed:.6g} m/s ({c.speed * 3.6:.6g} km/h), {c.kind} at "
                f"{c.frequency_hz:.4g} Hz, {c.label}")

    def to_dict(self) -> dict:
        """The JSON document of CONTRACT.md (``railstab critical-speed --format json``)."""
        c = self.critical
        return {
            "model": self.model.name, "variant": self.model.variant,
            "range": [self.speed_range[0], self.speed_range[1]],
            "critical_speed": None if c is None else c.speed,
            "critical_speed_kmh": None if c is None else c.speed * 3.6,
            "frequency_hz": None if c is None else c.frequency_hz,
            "label": None if c is None else c.label,
            "eigenvalue": None if c is None else [c.eigenvalue.real, c.eigenvalue.imag],
            "kind": None if c is None else c.kind,
            "evaluations": self.evaluations,
            "verification_speeds": self.verification,
            "status": self.status,
            "method": self.method,
            "tol": self.tol,
            "unstable_at_low_end": [{"eigenvalue": [p.real, p.imag], "label": lab}
                                    for p, lab in self.unstable_at_low_end],
            "crossings": [x.to_dict() for x in self.crossings],
        }

    def plot(self, ax=None, steps: int = 200):
        """Real parts of the physical eigenvalues against speed with the crossings marked.

        Costs a sweep of ``steps`` eigenvalue computations (not counted in
        :attr:`evaluations`).
        """
        from ..tracking import sweep

        s = sweep(self.model, np.linspace(*self.speed_range, steps), method=self.method)
        ax = s.plot_real(ax=ax)
        for i, x in enumerate(self.crossings):
            ax.plot([x.speed * 3.6], [0.0], "o", color="C3", ms=8, zorder=5)
            ax.annotate(f"{x.speed * 3.6:.1f} km/h", (x.speed * 3.6, 0.0), textcoords="offset points",
                        xytext=(5, 8 + 14 * (i % 2)), fontsize=8)
        return ax


# ----------------------------------------------------------------------------- internals
class _Evaluator:
    def __init__(self, form: Formulation, model: Model):
        self.form = form
        self.model = model
        self.cluster = form.spurious + form.physical_zeros
        self.count = 0
        self.minus_a1 = -form.inverse_speed   # A'(V) = -A1 / V^2
        self.scales = None

    def sample(self, speed: float) -> _Sample:
        self.count += 1
        w, wi, vr_raw, vl_raw = eig_lr(self.form.state_matrix(speed), raw=True)
        order = np.argsort(np.abs(w), kind="stable")[self.cluster:]
        keep = order[wi[order] >= 0]
        # complex vectors of the kept members (Im p >= 0): re + i im of columns (k, k+1)
        pair = wi[keep] > 0
        nxt = keep + pair
        both = np.hstack([vr_raw, vl_raw])
        n = vr_raw.shape[1]
        idx = np.concatenate([keep, keep + n])
        vecs = both[:, idx] + 1j * (both[:, np.concatenate([nxt, nxt + n])] * np.concatenate([pair, pair]))
        vr, vlc = vecs[:, :keep.size], vecs[:, keep.size:].conj()
        d = (vlc * (self.minus_a1 @ vr)).sum(axis=0) / ((vlc * vr).sum(axis=0) * (speed * speed))
        return _Sample(speed, w[keep], d, vr)

    def max_real(self, speed: float) -> float:
        """max Re p over the physical eigenvalues (one eigenvalue-only analysis)."""
        self.count += 1
        w = self.form.eigenvalues_at(speed)
        phys = w[np.argsort(np.abs(w), kind="stable")[self.cluster:]]
        return float(_margins(phys).max()) if phys.size else -math.inf

    def label(self, vector: np.ndarray) -> tuple[str, np.ndarray]:
        gamma = normalise_shape(self.form.shapes_of(vector[:, None])[:, 0])
        if self.scales is None:
            self.scales = coordinate_scales(self.model)
        return mode_label(self.model, gamma, self.scales), gamma


def _match(a: _Sample, b: _Sample, cache: dict | None = None) -> list[tuple[int, int]]:
    """Pairs (i in a, j in b) of the same mode: greedy assignment on the distance between each
    eigenvalue and the other end's prediction (cheapest pairs first; no scipy.optimize import,
    which would cost a fifth of a second of start-up for a handful of pairs)."""
    if not len(a.eigenvalues) or not len(b.eigenvalues):
        return []
    key = (id(a), id(b))
    if cache is not None and key in cache:
        return cache[key]
    dv = b.speed - a.speed
    pred_a = a.eigenvalues + a.derivatives * dv
    pred_b = b.eigenvalues - b.derivatives * dv
    cost = np.abs(pred_a[:, None] - b.eigenvalues) + np.abs(a.eigenvalues[:, None] - pred_b)
    cost /= np.abs(b.eigenvalues) + 1e-300
    if cost.shape[0] == cost.shape[1]:
        best = np.argmin(cost, axis=1)
        if len(set(best.tolist())) == len(best):   # nearest neighbours already form a permutation
            pairs = list(enumerate(best.tolist()))
            if cache is not None:
                cache[key] = pairs
            return pairs
    pairs, used_i, used_j = [], set(), set()
    for flat in np.argsort(cost, axis=None, kind="stable"):
        i, j = divmod(int(flat), cost.shape[1])
        if i not in used_i and j not in used_j:
            pairs.append((i, j))
            used_i.add(i)
            used_j.add(j)
            if len(pairs) == min(cost.shape):
                break
    if cache is not None:
        cache[key] = pairs
    return pairs


def _hermite(v0, v1, r0, r1, d0, d1):
    """Cubic Hermite interpolant of Re p on [v0, v1]: coefficients in t = (v - v0) / h, t in [0, 1]."""
    h = v1 - v0
    m0, m1 = d0 * h, d1 * h
    # r(t) = c0 + c1 t + c2 t^2 + c3 t^3
    c0, c1 = r0, m0
    c2 = 3 * (r1 - r0) - 2 * m0 - m1
    c3 = 2 * (r0 - r1) + m0 + m1
    return np.array([c3, c2, c1, c0])


def _interior_max(v0: float, v1: float, r0: float, r1: float, d0: float, d1: float) -> tuple[float, float]:
    """(max, speed of the max, whether it is interior) of the cubic Hermite interpolant of Re p on [v0, v1].

    The interpolant's derivative is a quadratic, solved in closed form (plain floats:
    a handful of modes per interval make NumPy's per-call cost the larger one)."""
    h = v1 - v0
    m0, m1 = d0 * h, d1 * h
    c1 = m0
    c2 = 3.0 * (r1 - r0) - 2.0 * m0 - m1
    c3 = 2.0 * (r0 - r1) + m0 + m1
    a, b, c = 3.0 * c3, 2.0 * c2, c1
    ts = [0.0, 1.0]
    if a != 0.0:
        disc = b * b - 4.0 * a * c
        if disc >= 0.0:
            sq = math.sqrt(disc)
            ts += [(-b + sq) / (2.0 * a), (-b - sq) / (2.0 * a)]
    elif b != 0.0:
        ts.append(-c / b)
    best_v, best_t = -math.inf, 0.0
    for t in ts:
        if 0.0 <= t <= 1.0:
            val = r0 + t * (c1 + t * (c2 + t * c3))
            if val > best_v:
                best_v, best_t = val, t
    return best_v, v0 + best_t * h, 0.0 < best_t < 1.0


def _hermite_root(v0, v1, r0, r1, d0, d1) -> float:
    c = _hermite(v0, v1, r0, r1, d0, d1)
    roots = [t.real for t in np.roots(c) if abs(t.imag) < 1e-9 and 0.0 <= t.real <= 1.0]
    if not roots:
        return v0 + r0 / (r0 - r1) * (v1 - v0)  # secant
    return v0 + min(roots) * (v1 - v0)


def hermite_bracket_root(v0, v1, r0, r1, d0, d1, steps: int = 48):
    """A root in [v0, v1] of the cubic Hermite interpolant of (r0, d0) and (r1, d1), r0 <= 0 < r1,
    by bisection on the cubic (element-wise for arrays; plain floats stay floats)."""
    h = v1 - v0
    m0, m1 = d0 * h, d1 * h
    c2 = 3.0 * (r1 - r0) - 2.0 * m0 - m1
    c3 = 2.0 * (r0 - r1) + m0 + m1
    if np.ndim(h) == 0:
        lo_t, hi_t = 0.0, 1.0
        for _ in range(steps):
            t = 0.5 * (lo_t + hi_t)
            if r0 + t * (m0 + t * (c2 + t * c3)) > 0:
                hi_t = t
            else:
                lo_t = t
        return v0 + 0.5 * (lo_t + hi_t) * h
    lo, hi = np.zeros_like(h), np.ones_like(h)
    for _ in range(steps):
        t = 0.5 * (lo + hi)
        up = r0 + t * (m0 + t * (c2 + t * c3)) > 0
        hi, lo = np.where(up, t, hi), np.where(up, lo, t)
    return v0 + 0.5 * (lo + hi) * h


def _neutral(p: complex) -> bool:
    return abs(p.real) <= NEUTRAL_TOL * abs(p)


def _locate(ev: _Evaluator, a: _Sample, ia: int, b: _Sample, ib: int, tol: float) -> Crossing | None:
    """Newton on Re p(V) = 0 inside the bracket [a.speed, b.speed] for the tracked mode (ia, ib)."""
    lo, hi = a.speed, b.speed
    p_lo, p_hi = complex(a.eigenvalues[ia]), complex(b.eigenvalues[ib])
    d_lo, d_hi = complex(a.derivatives[ia]), complex(b.derivatives[ib])
    destabilising = p_lo.real < 0
    v = _hermite_root(lo, hi, p_lo.real, p_hi.real, d_lo.real, d_hi.real)
    last_step = None
    for _ in range(MAX_ITER):
        # the eigenvalue predicted at v from the nearer end of the bracket identifies the mode
        ref_v, ref_p, ref_d = (lo, p_lo, d_lo) if abs(v - lo) <= abs(hi - v) else (hi, p_hi, d_hi)
        predicted = ref_p + ref_d * (v - ref_v)
        ev.count += 1
        w, wi, vr_raw, vl_raw = eig_lr(ev.form.state_matrix(v), raw=True)
        k = int(np.argmin(np.abs(w - (predicted if predicted.imag >= 0 else predicted.conjugate()))))
        if wi[k] < 0:
            k -= 1   # the member with Im >= 0 comes first in LAPACK's storage
        vr = pick_eigenvectors(wi, vr_raw, np.array([k]))
        vl = pick_eigenvectors(wi, vl_raw, np.array([k]))
        p = complex(w[k])
        d = complex(((vl.conj() * (ev.minus_a1 @ vr)).sum() / (vl.conj() * vr).sum()) / (v * v))
        r, dr = p.real, d.real
        if (r < 0) == destabilising:   # shrink the bracket
            lo, p_lo, d_lo = v, p, d
        else:
            hi, p_hi, d_hi = v, p, d
        step = -r / dr if dr != 0 and math.isfinite(dr) else math.inf
        # Newton converges quadratically: with K = |s_k| / s_(k-1)^2 from the last two steps, the
        # error left after this step is about K s_k^2; accept when that is well below the tolerance
        # (or when the step itself is) without spending another eigen-analysis
        converged = (abs(step) <= tol * v or (
            last_step is not None and last_step != 0 and math.isfinite(step)
            and abs(step) < 0.1 * abs(last_step)
            and abs(step) ** 3 / last_step ** 2 <= 0.1 * tol * v)) and lo <= v + step <= hi
        last_step = step
        if converged or hi - lo <= tol * v:
            v_c = v + step if converged else 0.5 * (lo + hi)
            if abs(p.real) > 1e-3 * abs(p) and not converged:
                return None   # the tracked eigenvalue is not the one crossing here
            label, gamma = ev.label(vr[:, 0])
            hopf = p.imag != 0 and abs(p.imag) > NEUTRAL_TOL * abs(p)
            p_c = complex(0.0, p.imag + (d.imag * step if converged else 0.0)) if hopf else 0j
            return Crossing(speed=float(v_c), eigenvalue=p_c, kind="hopf" if hopf else "divergence",
                            direction="destabilising" if destabilising else "stabilising",
                            frequency_hz=abs(p_c.imag) / (2 * math.pi), label=label, derivative=d, shape=gamma)
        v_new = v + step
        if not (lo < v_new < hi) or abs(step) > 0.5 * (hi - lo):
            v_new = 0.5 * (lo + hi)   # Newton leaves the bracket or converges slowly: bisection
            last_step = None
        v = v_new
    return None


def _check_magnitude(s: _Sample) -> None:
    """Refuse eigenvalues beyond MAX_EIGENVALUE (largest at the low end of the range, where the
    creep damping F1/V is largest): their rounding errors would swamp the real parts that decide."""
    from ..modal import MAX_EIGENVALUE

    top = float(np.abs(s.eigenvalues).max(initial=0.0))
    if top > MAX_EIGENVALUE:
        raise RequestError(f"eigenvalues up to {top:.3g} 1/s at {s.speed:g} m/s: the range starts too low, or "
                           f"masses, stiffnesses or dimensions of the model are out of any physical range "
                           f"(a railway vehicle's are below {MAX_EIGENVALUE:g} 1/s)")


def _margins(ev: np.ndarray) -> np.ndarray:
    """Re p - NEUTRAL_TOL |p|: positive exactly when an eigenvalue is unstable beyond the neutral band."""
    return ev.real - NEUTRAL_TOL * np.abs(ev)


def _max_real(s: _Sample) -> float:
    """g(V) = max over the physical eigenvalues of Re p - NEUTRAL_TOL |p| (> 0: unstable)."""
    return float(_margins(s.eigenvalues).max()) if s.eigenvalues.size else -math.inf


def _unstable_count(s: _Sample) -> int:
    """Number of physical eigenvalues (one per complex pair) with Re p beyond the neutral band."""
    ev = s.eigenvalues
    return int(np.sum(ev.real > NEUTRAL_TOL * np.abs(ev)))


def _unstable(s: _Sample) -> bool:
    """Some physical eigenvalue has Re p beyond the neutral band."""
    ev = s.eigenvalues
    return bool(np.any(ev.real > NEUTRAL_TOL * np.abs(ev))) if ev.size else False


def _crossing(ev: _Evaluator, s: _Sample, k: int, speed: float, step: float = 0.0,
              direction: str = "destabilising") -> Crossing:
    p, d = complex(s.eigenvalues[k]), complex(s.derivatives[k])
    label, gamma = ev.label(s.vectors[:, k])
    hopf = p.imag != 0 and abs(p.imag) > NEUTRAL_TOL * abs(p)
    p_c = complex(0.0, p.imag + d.imag * step) if hopf else 0j
    return Crossing(speed=float(speed), eigenvalue=p_c, kind="hopf" if hopf else "divergence", direction=direction,
                    frequency_hz=abs(p_c.imag) / (2 * math.pi), label=label, derivative=d, shape=gamma)


def _locate_max(ev: _Evaluator, a: _Sample, b: _Sample, tol: float, cache: dict | None = None) -> Crossing:
    """The loss of stability inside [a.speed, b.speed]: a root of g(V) = max Re p over the
    physical eigenvalues, where g(a) < 0 <= g(b).

    Newton steps use the derivative of the eigenvalue that attains the maximum (near the root,
    the crossing one), kept inside the bracket [lo, hi] with g(lo) < 0 <= g(hi) (bisection when a
    step leaves it or does not shrink it enough).  A converged Newton step is accepted only when
    g is checked to change sign across it within the tolerance (one eigenvalue-only analysis),
    so the result is always within ``tol`` of a sign change of g: it needs no mode tracking.
    """
    lo, hi = a.speed, b.speed
    kb = int(np.argmax(_margins(b.eigenvalues)))
    # starting point: secant of g, improved by Newton from the unstable end, and replaced by the
    # root of the crossing mode's Hermite interpolant when that is inside the bracket
    ga, gb = _max_real(a), float(_margins(b.eigenvalues)[kb])
    v = lo + ga / (ga - gb) * (hi - lo)
    db = float(b.derivatives[kb].real)
    if db > 0 and math.isfinite(db):
        v = max(v, hi - gb / db)
    if not lo < v < hi:
        v = 0.5 * (lo + hi)
    # better: the root of the cubic Hermite interpolant of the crossing mode (its partner at a)
    ja = next((i for i, j in _match(a, b, cache) if j == kb), None)
    if ja is not None:
        ma, dja = float(_margins(a.eigenvalues[ja:ja + 1])[0]), float(a.derivatives[ja].real)
        if ma <= 0 and math.isfinite(dja) and math.isfinite(db):
            vh = float(hermite_bracket_root(lo, hi, ma, gb, dja, db))
            if lo < vh < hi:
                v = vh
    best, kbest = b, kb       # the unstable end of the bracket and its most unstable eigenvalue
    newton_step = None
    for _ in range(MAX_ITER):
        s = ev.sample(v)
        margins = _margins(s.eigenvalues)
        kmax = int(np.argmax(margins))
        g = float(margins[kmax])
        # the crossing eigenvalue: the most unstable one on the unstable side; on the stable side, the
        # one whose eigenvector is most like that of the most unstable one at the unstable end (MAC)
        if g >= 0:
            k = kmax
        else:
            ref = best.vectors[:, kbest]
            overlap = np.abs(ref.conj() @ s.vectors) ** 2 / (
                np.sum(np.abs(s.vectors) ** 2, axis=0) * np.vdot(ref, ref).real)
            k = int(np.argmax(overlap))
        r, dr = float(margins[k]), float(s.derivatives[k].real)
        if g <= 0:
            lo = v
        else:
            hi, best, kbest = v, s, kmax
        step = -r / dr if dr != 0 and math.isfinite(dr) else math.inf
        inside = lo < v + step < hi or step == 0
        if inside and abs(step) <= tol * v:
            v_c = v + step
            delta = 0.5 * tol * v_c
            other = v_c + delta if g <= 0 else v_c - delta
            g_other = ev.max_real(other)
            if (g <= 0) != (g_other <= 0):      # g changes sign between v and other: done
                return _crossing(ev, s, k, v_c, step)
            if g_other <= 0:
                lo = other
            else:
                hi = other
        if hi - lo <= tol * hi:
            return _crossing(ev, best, kbest, 0.5 * (lo + hi))
        # Newton while it stays inside the bracket and its steps at least halve; else bisection
        if inside and (newton_step is None or abs(step) <= 0.5 * abs(newton_step)):
            v, newton_step = v + step, step
        else:
            v, newton_step = 0.5 * (lo + hi), None
    raise RequestError("the crossing could not be located (no convergence)")  # pragma: no cover


def _speed_arg(v, name):
    if isinstance(v, str):
        from ...errors import ModelError
        from ...units import to_si

        try:
            return to_si(v, "speed")
        except ModelError as exc:
            raise RequestError(f"{name}: {exc.message}") from None
    return v


def _scan_speeds(vmin: float, vmax: float) -> list[float]:
    n = max(3, int(math.ceil(math.log(vmax / vmin) / math.log(SCAN_RATIO))) + 1)
    ratio = vmax / vmin
    return [vmin] + [vmin * ratio ** (k / (n - 1)) for k in range(1, n - 1)] + [vmax]


class CriticalSpeedSolver:
    """A model formulated once for many critical-speed searches (design studies).

    Parameters
    ----------
    model : Model or str
    method : {"nullspace", "projector"}

    Examples
    --------
    >>> solver = CriticalSpeedSolver("cooperrider")
    >>> [round(solver.solve(v0, 100.0).critical_speed, 2) for v0 in (10.0, 20.0)]
    [63.13, 63.13]
    """

    def __init__(self, model: Model | str, method: str = "nullspace", variant: str | None = None, overrides=()):
        if not isinstance(model, Model):
            model = load_model(model, variant=variant, overrides=overrides)
        self.model = model
        self.method = method
        form = formulate(assemble(model), method)
        self.formulation = deflate(form) if method == "nullspace" else form

    def solve(self, vmin, vmax, tol: float = 1e-6, all_crossings: bool = False, verify: int = 0) -> "CriticalSpeed":
        """The critical speed in [vmin, vmax] (m/s, or strings with units); see :func:`critical_speed`."""
        return _solve(self.model, self.formulation, self.method, vmin, vmax, tol, all_crossings, verify)


def critical_speed(model: Model | str, vmin, vmax, tol: float = 1e-6,
                   method: str = "nullspace", all_crossings: bool = False, variant: str | None = None,
                   overrides=(), verify: int = 0) -> CriticalSpeed:
    """The lowest speed in [vmin, vmax] at which the motion loses stability.

    Parameters
    ----------
    model : Model or str
        A validated model or a model file / bundled model name.
    vmin, vmax : float or str
        The speed range, m/s or strings with units ("10 km/h"), 0 < vmin < vmax.
    tol : float
        Relative tolerance on the critical speed.
    method : {"nullspace", "projector"}
        Formulation used; the null space is the cheaper one.
    all_crossings : bool
        Locate every crossing in the range (a second mode, re-stabilisation),
        not only the first loss of stability.
    verify : int
        Also check max Re p on this many speeds (geometric grid, eigenvalues only, one
        batched call) below the result, and restart from any instability found there: a
        guard against windows of instability too narrow or shallow for the Hermite dip
        test (they are rare; the command line uses 200).  Counted in ``evaluations``.

    Returns
    -------
    CriticalSpeed

    Examples
    --------
    >>> from railstab import critical_speed
    >>> r = critical_speed("wheelset", 1.0, 100.0)
    >>> round(r.critical_speed, 3)
    90.508
    """
    return CriticalSpeedSolver(model, method, variant, overrides).solve(vmin, vmax, tol, all_crossings, verify)


def check_range(vmin, vmax, tol) -> tuple[float, float]:
    """The speed range in m/s (strings with units accepted), checked with the tolerance.

    Raises
    ------
    RequestError
        For speeds that are not positive and finite, an empty range, a range outside
        MIN_SPEED to MAX_SPEED, or a tolerance outside (0, 0.1).
    """
    vmin, vmax = (_speed_arg(v, name) for v, name in ((vmin, "vmin"), (vmax, "vmax")))
    for name, v in (("vmin", vmin), ("vmax", vmax)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise RequestError(f"the speed range needs positive finite speeds; {name} = {v!r}")
    if not vmin < vmax:
        raise RequestError(f"the speed range is empty: {vmin:g} m/s is not below {vmax:g} m/s")
    if not (0 < tol < 0.1):
        raise RequestError(f"the tolerance must be between 0 and 0.1, got {tol!r}")
    from ...linear.formulation import MAX_SPEED, MIN_SPEED

    if vmin < MIN_SPEED or vmax > MAX_SPEED:
        raise RequestError(f"the speed range must lie within {MIN_SPEED:g} to {MAX_SPEED:g} m/s, "
                           f"got {vmin:g} to {vmax:g}")
    return float(vmin), float(vmax)


def _solve(model: Model, form: Formulation, method: str, vmin, vmax, tol, all_crossings,
           verify: int = 0) -> CriticalSpeed:
    vmin, vmax = check_range(vmin, vmax, tol)
    ev = _Evaluator(form, model)
    match_cache: dict = {}   # pairs of samples of this search (keyed by id: local, never stale)
    scan = [float(v) for v in _scan_speeds(vmin, vmax)]
    samples = [ev.sample(scan[0])]
    low = samples[0]
    _check_magnitude(low)
    unstable_low = [(p, ev.label(low.vectors[:, j])[0]) for j, p in enumerate(low.eigenvalues)
                    if p.real > 0 and not _neutral(p)]
    # the first loss of stability only: stop at the first destabilising crossing (the scan goes up)
    first_only = not all_crossings and not unstable_low
    crossings: list[Crossing] = []
    splits, i, nxt = 0, 0, 1
    while True:
        if i == len(samples) - 1:
            if nxt == len(scan):
                break
            samples.append(ev.sample(scan[nxt]))   # the scan is evaluated lazily, upwards
            nxt += 1
        a, b = samples[i], samples[i + 1]
        pairs = _match(a, b, match_cache)
        ea, eb = a.eigenvalues.tolist(), b.eigenvalues.tolist()
        da, db = a.derivatives.real.tolist(), b.derivatives.real.tolist()
        # 1. a dip of a mode stable at both ends: split the interval and look again
        split_at, best = None, 0.0
        if splits < MAX_SPLITS:
            for ia, ib in pairs:
                pa, pb = ea[ia], eb[ib]
                band = NEUTRAL_TOL * max(abs(pa), abs(pb))
                if pa.real >= -band or pb.real >= -band:
                    continue   # a crossing or a neutral mode, not a dip
                top, where, interior = _interior_max(a.speed, b.speed, pa.real, pb.real, da[ia], db[ib])
                # a dip: the interpolant rises above zero, or the mode turns round inside the interval
                # and comes near zero (within DIP_MARGIN of its smaller end value): a cubic may miss
                # the top of a wide bump, so look closer
                near = interior and top > -DIP_MARGIN * min(-pa.real, -pb.real)
                if (top > band or near) and (b.speed - a.speed) > MIN_SPLIT * b.speed:
                    score = top - band if top > band else top + DIP_MARGIN * min(-pa.real, -pb.real)
                    if score > best or split_at is None:
                        best, split_at = score, where
        if split_at is not None and a.speed < split_at < b.speed:
            samples.insert(i + 1, ev.sample(split_at))
            splits += 1
            continue
        # 2. the loss of stability: max Re p over the physical eigenvalues changes sign (this needs no
        #    tracking, so modes that pass each other in the complex plane cannot hide it)
        found = False
        if _max_real(a) <= 0 < _max_real(b):
            c = _locate_max(ev, a, b, tol, match_cache)
            # g may change sign more than once inside [a, b] (a crossing right above a, then another
            # mode's): probe where each mode rising at a would cross by its linear prediction, and
            # take the lowest sign change found
            for _ in range(4):
                m = _margins(a.eigenvalues)
                d = a.derivatives.real
                with np.errstate(divide="ignore", invalid="ignore"):
                    lin = np.where(d > 0, a.speed - m / d, np.inf)
                cand = sorted(x for x in lin.tolist() if a.speed < x < 0.95 * c.speed)
                lower = None
                for x in cand[:3]:
                    probe = min(x * (1 + 1e-3) + 1e-12, 0.5 * (x + c.speed))
                    if ev.max_real(probe) > 0:
                        lower = probe
                        break
                if lower is None:
                    break
                c = _locate_max(ev, a, ev.sample(lower), tol)
            crossings.append(c)
            found = True
        # 3. with all_crossings, every sign change of a tracked mode (re-stabilisation, second modes)
        if all_crossings:
            here = []
            for ia, ib in pairs:
                pa, pb = ea[ia], eb[ib]
                if _neutral(pa) or _neutral(pb) or (pa.real < 0) == (pb.real < 0):
                    continue
                c = _locate(ev, a, ia, b, ib, tol)
                if c is None or not a.speed <= c.speed <= b.speed:
                    continue   # tracking lost the mode here
                if not any(abs(c.speed - x.speed) <= 1e3 * tol * c.speed and c.direction == x.direction
                           for x in crossings + here):
                    here.append(c)
            # the number of unstable eigenvalues must change by what was found; if not, tracking over
            # this interval is not trustworthy: split it and look at both halves
            change = _unstable_count(b) - _unstable_count(a)
            net = sum(1 if c.direction == "destabilising" else -1 for c in here)
            net += sum(1 for c in crossings if a.speed <= c.speed <= b.speed and c.direction == "destabilising"
                       and c not in here)
            if net != change and splits < 4 * MAX_SPLITS and (b.speed - a.speed) > MIN_SPLIT * b.speed:
                crossings = [c for c in crossings if not a.speed <= c.speed <= b.speed]
                samples.insert(i + 1, ev.sample(math.sqrt(a.speed * b.speed)))
                splits += 1
                continue
            crossings += here
        if found and first_only:
            break
        i += 1

    crossings.sort(key=lambda c: c.speed)
    checked = 0
    if verify and not unstable_low:
        # an eigenvalue-only check on a dense grid below the result (one batched LAPACK call): a
        # window of instability too narrow or too shallow for the Hermite dip test is found here
        from ..spectrum import physical_mask

        for _ in range(8):
            first = next((c for c in crossings if c.direction == "destabilising"), None)
            top = first.speed if first else vmax
            grid = np.geomspace(vmin, top, verify + 2)[1:-1]
            w = form.eigenvalues(grid)
            ev.count += len(grid)
            checked += len(grid)
            mask = physical_mask(w, ev.cluster)
            g = np.where(mask, _margins(w), -np.inf).max(axis=1)
            hit = np.flatnonzero(g > 0)
            if not hit.size:
                break
            j = int(hit[0])
            a = ev.sample(float(grid[j - 1]) if j else vmin)
            b = ev.sample(float(grid[j]))
            if not _max_real(a) <= 0 < _max_real(b):
                break
            crossings.append(_locate_max(ev, a, b, tol))
            crossings.sort(key=lambda c: c.speed)
    if unstable_low:
        status, critical = "unstable-at-low-end", None
    else:
        first = [c for c in crossings if c.direction == "destabilising"]
        critical = first[0] if first else None
        status = "ok" if critical else "stable-in-range"
    return CriticalSpeed(model=model, speed_range=(float(vmin), float(vmax)), method=method, tol=tol,
                         status=status, critical=critical, crossings=crossings, unstable_at_low_end=unstable_low,
                         evaluations=ev.count, samples=samples, verification=checked)
