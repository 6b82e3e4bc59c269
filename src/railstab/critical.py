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
   are stable, the interval is split at the interpolant's maximum and looked at
   again (at most :data:`MAX_SPLITS` times), so a mode that crosses Re = 0 and
   comes back between two scan points is not missed.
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

from .assembly import assemble
from .eigen import eig_lr, eigenvalue_derivatives
from .errors import RequestError
from .formulation import Formulation, deflate, formulate
from .labels import mode_label
from .model import Model, load_model
from .modes import NEUTRAL_TOL, normalise_shape

__all__ = ["Crossing", "CriticalSpeed", "critical_speed", "SCAN_RATIO", "MAX_SPLITS"]

#: Largest ratio of neighbouring speeds of the coarse scan.
SCAN_RATIO = 2.0
#: Most splits of scan intervals to look for dips.
MAX_SPLITS = 24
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
        from .sweep import sweep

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

    def full(self, speed: float):
        """All eigenvalues, right and left vectors at ``speed`` (one dgeev)."""
        self.count += 1
        w, vr, vl = eig_lr(self.form.state_matrix(speed))
        return w, vr, vl

    def sample(self, speed: float) -> _Sample:
        w, vr, vl = self.full(speed)
        order = np.argsort(np.abs(w), kind="stable")[self.cluster:]
        keep = order[w[order].imag >= 0]
        d = eigenvalue_derivatives(self.form.inverse_speed, speed, w[keep], vr[:, keep], vl[:, keep])
        return _Sample(speed, w[keep], d, vr[:, keep])

    def label(self, vector: np.ndarray) -> tuple[str, np.ndarray]:
        gamma = normalise_shape(self.form.shapes_of(vector[:, None])[:, 0])
        return mode_label(self.model, gamma), gamma


def _match(a: _Sample, b: _Sample) -> list[tuple[int, int]]:
    """Pairs (i in a, j in b) of the same mode: greedy assignment on the distance between each
    eigenvalue and the other end's prediction (cheapest pairs first; no scipy.optimize import,
    which would cost a fifth of a second of start-up for a handful of pairs)."""
    if not len(a.eigenvalues) or not len(b.eigenvalues):
        return []
    dv = b.speed - a.speed
    pred_a = a.eigenvalues + a.derivatives * dv
    pred_b = b.eigenvalues - b.derivatives * dv
    scale = np.maximum(np.abs(a.eigenvalues)[:, None], np.abs(b.eigenvalues)[None, :]) + 1e-300
    cost = (np.abs(pred_a[:, None] - b.eigenvalues[None, :]) +
            np.abs(a.eigenvalues[:, None] - pred_b[None, :])) / scale
    pairs, used_i, used_j = [], set(), set()
    for flat in np.argsort(cost, axis=None, kind="stable"):
        i, j = divmod(int(flat), cost.shape[1])
        if i not in used_i and j not in used_j:
            pairs.append((i, j))
            used_i.add(i)
            used_j.add(j)
            if len(pairs) == min(cost.shape):
                break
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


def _interior_max(v0, v1, r0, r1, d0, d1) -> tuple[float, float]:
    """(max of the Hermite interpolant on [v0, v1], speed of it)."""
    c = _hermite(v0, v1, r0, r1, d0, d1)
    ts = [0.0, 1.0]
    dc = np.polyder(c)
    for t in np.roots(dc) if np.any(dc) else []:
        if abs(t.imag) < 1e-12 and 0.0 < t.real < 1.0:
            ts.append(t.real)
    vals = [np.polyval(c, t) for t in ts]
    k = int(np.argmax(vals))
    return float(vals[k]), v0 + ts[k] * (v1 - v0)


def _hermite_root(v0, v1, r0, r1, d0, d1) -> float:
    c = _hermite(v0, v1, r0, r1, d0, d1)
    roots = [t.real for t in np.roots(c) if abs(t.imag) < 1e-9 and 0.0 <= t.real <= 1.0]
    if not roots:
        return v0 + r0 / (r0 - r1) * (v1 - v0)  # secant
    return v0 + min(roots) * (v1 - v0)


def _neutral(p: complex) -> bool:
    return abs(p.real) <= NEUTRAL_TOL * abs(p)


def _locate(ev: _Evaluator, a: _Sample, ia: int, b: _Sample, ib: int, tol: float) -> Crossing:
    """Newton on Re p(V) = 0 inside the bracket [a.speed, b.speed] for the tracked mode (ia, ib)."""
    lo, hi = a.speed, b.speed
    r_lo, r_hi = a.eigenvalues[ia].real, b.eigenvalues[ib].real
    p_lo, p_hi = a.eigenvalues[ia], b.eigenvalues[ib]
    d_lo, d_hi = a.derivatives[ia], b.derivatives[ib]
    destabilising = r_lo < 0
    v = _hermite_root(lo, hi, r_lo, r_hi, d_lo.real, d_hi.real)
    # predicted eigenvalue at v, from the nearer end
    for _ in range(MAX_ITER):
        ref_v, ref_p, ref_d = (lo, p_lo, d_lo) if abs(v - lo) <= abs(hi - v) else (hi, p_hi, d_hi)
        predicted = ref_p + ref_d * (v - ref_v)
        w, vr, vl = ev.full(v)
        k = int(np.argmin(np.abs(w - predicted)))
        if w[k].imag < 0:
            k = int(np.argmin(np.abs(w - np.conj(w[k]))))  # the member with Im >= 0
        p = w[k]
        d = eigenvalue_derivatives(ev.form.inverse_speed, v, w[k:k + 1], vr[:, k:k + 1], vl[:, k:k + 1])[0]
        r, dr = p.real, d.real
        # shrink the bracket
        if (r < 0) == destabilising:
            lo, p_lo, d_lo = v, p, d
        else:
            hi, p_hi, d_hi = v, p, d
        step = -r / dr if dr != 0 and math.isfinite(dr) else math.inf
        if abs(step) <= tol * v:
            v_new = v + step
            label, gamma = ev.label(vr[:, k])
            p_c = complex(0.0, p.imag + d.imag * step)
            kind = "hopf" if abs(p.imag) > NEUTRAL_TOL * max(abs(p), 1e-300) and p.imag != 0 else "divergence"
            if kind == "divergence":
                p_c = 0j
            return Crossing(speed=float(v_new), eigenvalue=p_c, kind=kind,
                            direction="destabilising" if destabilising else "stabilising",
                            frequency_hz=abs(p_c.imag) / (2 * math.pi), label=label, derivative=complex(d),
                            shape=gamma)
        v_new = v + step
        width = hi - lo
        if not (lo < v_new < hi) or abs(step) > 0.5 * width:
            # Newton leaves the bracket or converges slowly: bisection, unless the secant is inside
            v_new = 0.5 * (lo + hi)
        if width <= tol * v:
            v_new = 0.5 * (lo + hi)
            label, gamma = ev.label(vr[:, k])
            kind = "hopf" if p.imag != 0 else "divergence"
            pc = complex(0.0, p.imag) if kind == "hopf" else 0j
            return Crossing(speed=float(v_new), eigenvalue=pc, kind=kind,
                            direction="destabilising" if destabilising else "stabilising",
                            frequency_hz=abs(pc.imag) / (2 * math.pi), label=label, derivative=complex(d),
                            shape=gamma)
        v = v_new
    raise RequestError("the crossing could not be located (no convergence)")  # pragma: no cover


def _speed_arg(v, name):
    if isinstance(v, str):
        from .errors import ModelError
        from .units import to_si

        try:
            return to_si(v, "speed")
        except ModelError as exc:
            raise RequestError(f"{name}: {exc.message}") from None
    return v


def _scan_speeds(vmin: float, vmax: float) -> np.ndarray:
    n = max(3, int(math.ceil(math.log(vmax / vmin) / math.log(SCAN_RATIO))) + 1)
    return np.geomspace(vmin, vmax, n)


def critical_speed(model: Model | str, vmin: float, vmax: float, tol: float = 1e-6,
                   method: str = "nullspace", all_crossings: bool = False, variant: str | None = None,
                   overrides=()) -> CriticalSpeed:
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

    Returns
    -------
    CriticalSpeed

    Examples
    --------
    >>> from railstab import critical_speed
    >>> r = critical_speed("wheelset", 1.0, 100.0)
    >>> round(r.critical_speed, 3) > 0
    True
    """
    if not isinstance(model, Model):
        model = load_model(model, variant=variant, overrides=overrides)
    vmin, vmax = (_speed_arg(v, name) for v, name in ((vmin, "vmin"), (vmax, "vmax")))
    for name, v in (("vmin", vmin), ("vmax", vmax)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise RequestError(f"the speed range needs positive finite speeds; {name} = {v!r}")
    if not vmin < vmax:
        raise RequestError(f"the speed range is empty: {vmin:g} m/s is not below {vmax:g} m/s")
    if not (0 < tol < 0.1):
        raise RequestError(f"the tolerance must be between 0 and 0.1, got {tol!r}")
    form = formulate(assemble(model), method)
    if method == "nullspace":
        form = deflate(form)
    ev = _Evaluator(form, model)
    samples = [ev.sample(float(v)) for v in _scan_speeds(vmin, vmax)]

    # dips: split intervals where a tracked mode's interpolated real part rises above zero
    splits = 0
    i = 0
    while i < len(samples) - 1 and splits < MAX_SPLITS:
        a, b = samples[i], samples[i + 1]
        split_at = None
        for ia, ib in _match(a, b):
            pa, pb = a.eigenvalues[ia], b.eigenvalues[ib]
            if pa.real >= 0 or pb.real >= 0 or _neutral(pa) or _neutral(pb):
                continue
            top, where = _interior_max(a.speed, b.speed, pa.real, pb.real, a.derivatives[ia].real,
                                       b.derivatives[ib].real)
            if top > NEUTRAL_TOL * max(abs(pa), abs(pb)):
                split_at = where
                break
        if split_at is not None and a.speed < split_at < b.speed:
            samples.insert(i + 1, ev.sample(split_at))
            splits += 1
            continue  # look at the left half again
        i += 1

    low = samples[0]
    unstable_low = [(p, ev.label(low.vectors[:, j])[0]) for j, p in enumerate(low.eigenvalues)
                    if p.real > 0 and not _neutral(p)]

    crossings: list[Crossing] = []
    for a, b in zip(samples[:-1], samples[1:]):
        for ia, ib in _match(a, b):
            pa, pb = a.eigenvalues[ia], b.eigenvalues[ib]
            if _neutral(pa) or _neutral(pb):
                continue
            if (pa.real < 0) != (pb.real < 0):
                destab = pa.real < 0
                if not all_crossings and not destab:
                    continue
                crossings.append(_locate(ev, a, ia, b, ib, tol))
                if not all_crossings and not unstable_low:
                    break
        if crossings and not all_crossings and not unstable_low:
            break
    crossings.sort(key=lambda c: c.speed)
    if unstable_low:
        status, critical = "unstable-at-low-end", None
    else:
        first = [c for c in crossings if c.direction == "destabilising"]
        critical = first[0] if first else None
        status = "ok" if critical else "stable-in-range"
    return CriticalSpeed(model=model, speed_range=(float(vmin), float(vmax)), method=method, tol=tol,
                         status=status, critical=critical, crossings=crossings, unstable_at_low_end=unstable_low,
                         evaluations=ev.count, samples=samples)
