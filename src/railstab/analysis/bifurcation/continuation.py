"""Pseudo-arclength continuation of periodic orbits in the parameter, from a Hopf point.

The branch is the curve y(s) = (x0, T, p) of solutions of the shooting equations
G(y) = [phi_T(x0; p) - x0, x0[phase]] = 0 (n + 1 equations in n + 2 unknowns), followed by

* a predictor along the tangent t (the null vector of dG/dy, oriented as the last one),
  y_pred = y + ds t, in variables scaled by the orbit's size, its period and the parameter;
* a corrector: the chord method on [G(y); t . (y - y_pred)] = 0 from the Jacobian of the last
  point, corrected by Broyden's rank-one update after every step (one flow per iteration), the
  Jacobian renewed at every point (n + 2 flows);
* step control: ds halved when the corrector fails, grown by 1.5 when it converges in a few
  iterations, between ``ds_min`` and ``ds_max``;
* folds where the tangent's parameter component changes sign, each located as the extremum of
  the parameter over the amplitude p(A) (orbits with the amplitude fixed and p free, Brent's
  method): the lowest fold of a subcritical branch is the nonlinear critical speed.

The first orbit is found near the Hopf point with a small amplitude fixed and p free, from the
critical eigenvector.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...errors import RequestError
from .periodic import PeriodicOrbit, describe_orbit, monodromy, newton, peak

__all__ = ["Branch", "Fold", "ShootingEquations", "orbit_at_amplitude", "continue_branch"]


@dataclass
class Fold:
    """A fold of the branch (a limit point in the parameter): a Floquet multiplier through +1."""

    parameter: float
    amplitude: float
    period: float
    #: The index of the first orbit of the branch past the fold.
    index: int = 0

    def to_dict(self) -> dict:
        return {"speed": self.parameter, "amplitude": self.amplitude, "period": self.period}


@dataclass
class Branch:
    """The orbits along a branch, in order from the Hopf point, its folds and its other
    bifurcations (period doubling, torus)."""

    orbits: list = field(default_factory=list)
    folds: list = field(default_factory=list)
    evaluations: int = 0
    notes: list = field(default_factory=list)
    events: list = field(default_factory=list)

    def find_events(self, margin: float = 0.02) -> list:
        """Period-doubling (a real multiplier through -1) and torus (Neimark-Sacker: a complex pair
        through the unit circle) points between consecutive orbits: where the number of multipliers
        outside the circle changes (the trivial one left out), every multiplier of both clear of it
        by ``margin`` (the multipliers of finite differences of adaptive flows are noisy at the 1e-3
        level), by the kind of those that crossed (a real positive one is a fold, found otherwise).
        Located by linear interpolation of the crossing multiplier's modulus; ``{"kind", "speed",
        "amplitude"}`` each."""
        def nontrivial(o):
            if o.others.size:
                return o.others
            m = o.multipliers
            return np.delete(m, int(np.argmin(np.abs(m - 1.0)))) if m.size else m

        def kinds(m):
            real = np.abs(m.imag) < 1e-6 * np.maximum(np.abs(m), 1e-300)
            return {"period-doubling": np.abs(m[real & (m.real < 0)]), "torus": np.abs(m[~real]),
                    "fold": np.abs(m[real & (m.real >= 0)])}

        out = []
        for a, b in zip(self.orbits[:-1], self.orbits[1:]):
            ma, mb = nontrivial(a), nontrivial(b)
            clear = all(((np.abs(m) < 1 - margin) | (np.abs(m) > 1 + margin)).all() for m in (ma, mb))
            if not clear or (np.abs(ma) > 1 + margin).sum() == (np.abs(mb) > 1 + margin).sum():
                continue
            ka, kb = kinds(ma), kinds(mb)
            for kind in ("period-doubling", "torus"):
                na, nb = int((ka[kind] > 1 + margin).sum()), int((kb[kind] > 1 + margin).sum())
                if na != nb:
                    # the crossing multiplier's modulus, interpolated to 1
                    inside_a = ka[kind][ka[kind] < 1 - margin] if nb > na else ka[kind][ka[kind] > 1 + margin]
                    outside_b = kb[kind][kb[kind] > 1 + margin] if nb > na else kb[kind][kb[kind] < 1 - margin]
                    if not (inside_a.size and outside_b.size):
                        continue
                    m1 = inside_a.max() if nb > na else inside_a.min()
                    m2 = outside_b.min() if nb > na else outside_b.max()
                    w = 0.5 if m2 == m1 else min(max((1.0 - m1) / (m2 - m1), 0.0), 1.0)
                    out.append({"kind": kind, "speed": a.parameter + w * (b.parameter - a.parameter),
                                "amplitude": a.amplitude + w * (b.amplitude - a.amplitude)})
        self.events = out
        return out

    def to_dict(self) -> dict:
        return {"speed": [o.parameter for o in self.orbits], "amplitude": [o.amplitude for o in self.orbits],
                "period": [o.period for o in self.orbits], "stable": [o.stable for o in self.orbits],
                "max_floquet": [o.max_floquet for o in self.orbits]}


class ShootingEquations:
    """The shooting equations of a field in scaled variables z = (x0 / sx, T / sT, p / sp)."""

    def __init__(self, field_, phase: int, amplitude_index: int, sx, st, sp):
        self.f, self.phase, self.k = field_, phase, amplitude_index
        self.sx, self.st, self.sp = np.asarray(sx, dtype=float), float(st), float(sp)
        self.n = field_.size

    def unpack(self, z):
        n = self.n
        return z[:n] * self.sx, z[n] * self.st, z[n + 1] * self.sp

    def pack(self, x0, period, p):
        return np.concatenate([np.asarray(x0) / self.sx, [period / self.st, p / self.sp]])

    def equations(self, z):
        x0, period, p = self.unpack(z)
        if not (np.isfinite(z).all() and 0.2 * self.st < period < 5.0 * self.st):
            raise RequestError(f"the orbit left the region of the branch (period {period:.4g} s, parameter {p:.4g})")
        end = self.f.flow(x0, period, p)
        return np.concatenate([(end - x0) / self.sx, [x0[self.phase] / self.sx[self.phase]]])

    def jacobian(self, z):
        """dG/dz, (n + 1, n + 2)."""
        n = self.n
        x0, period, p = self.unpack(z)
        mono, end = monodromy(self.f, x0, period, p, self.sx)
        #: The monodromy matrix of the last Jacobian (forward differences), for the Floquet multipliers.
        self.last_monodromy = mono
        hp = 1e-6 * max(abs(p), 1.0)
        dp = (self.f.flow(x0, period, p + hp) - end) / hp
        out = np.zeros((n + 1, n + 2))
        out[:n, :n] = (mono - np.eye(n)) * self.sx[None, :] / self.sx[:, None]
        out[:n, n] = self.f.rhs(end, p) * self.st / self.sx
        out[:n, n + 1] = dp * self.sp / self.sx
        out[n, self.phase] = 1.0
        return out


def _tolerance(field_, tol):
    """Newton's tolerance on the scaled step: 10^4 times the flows' relative tolerance unless given (their noise,
    amplified by the shooting equations' condition, is about that)."""
    return tol if tol is not None else 1e4 * getattr(field_, "rtol", 1e-10)


def _precise(field_) -> bool:
    """Whether the field's flows are precise enough (rtol <= 1e-11) for central differences to pay:
    else the Floquet multipliers come from the Jacobian's forward differences (half the flows)."""
    return getattr(field_, "rtol", 1e-9) <= 1e-11


def _tangent(jac, previous=None):
    _, _, vt = np.linalg.svd(jac)
    t = vt[-1]
    if previous is not None and t @ previous < 0:
        t = -t
    return t / np.linalg.norm(t)


def orbit_at_amplitude(shoot: ShootingEquations, amplitude: float, z_guess, tol: float | None = None,
                       jacobian=None) -> np.ndarray:
    """The orbit whose amplitude coordinate starts at ``amplitude`` (x0[k] fixed), p free: scaled z.

    With ``jacobian`` (dG/dz of a nearby orbit, (n + 1, n + 2)) the chord method is tried first (one
    flow an iteration), Newton with the Jacobian renewed at every step if it does not converge."""
    k, n = shoot.k, shoot.n
    tol = _tolerance(shoot.f, tol)
    free = [j for j in range(n + 2) if j != k]
    z = np.array(z_guess, dtype=float)
    z[k] = amplitude / shoot.sx[k]

    def full(w):
        out = z.copy()
        out[free] = w
        return out

    if jacobian is not None:
        try:
            w, _ = newton(lambda w: shoot.equations(full(w)), None, z[free], tol, max_iter=25,
                          chord=jacobian[:, free])
            return full(w)
        except RequestError:
            pass
    w, _ = newton(lambda w: shoot.equations(full(w)), lambda w: shoot.jacobian(full(w))[:, free], z[free], tol)
    return full(w)


def continue_branch(field_, start: PeriodicOrbit, p_range, amplitude_index: int, phase: int, scale,
                    ds: float = 0.05, ds_min: float = 1e-4, ds_max: float = 0.3, max_points: int = 200,
                    max_amplitude: float = np.inf, tol: float | None = None, locate_folds: bool = True,
                    on_point=None) -> Branch:
    """Follow the branch of periodic orbits through ``start`` while p stays in ``p_range``.

    Parameters
    ----------
    field_ : field (see :mod:`railstab.analysis.bifurcation.fields`)
    start : PeriodicOrbit
        The first orbit (from :func:`orbit_at_amplitude` near the Hopf point).
    p_range : (float, float)
    amplitude_index, phase : int
        The state whose peak is the amplitude, and the state that is zero on the section.
    scale : ndarray (n,)
        The size of each state on the orbits (the variables' scaling), e.g. the critical
        eigenvector's modulus times the largest amplitude expected.
    ds, ds_min, ds_max : float
        Arclength steps in the scaled variables.
    max_points : int
        Stop after this many orbits.
    max_amplitude : float
        Stop beyond this amplitude.
    tol : float, optional
        Newton's tolerance on the scaled step (default: 10^4 times the flows' rtol).
    locate_folds : bool
        Locate the folds precisely (the extremum of p over the amplitude) as they are passed.
    on_point : callable, optional
        ``on_point(orbit)`` after every orbit (a progress bar).
    """
    shoot = ShootingEquations(field_, phase, amplitude_index, np.maximum(scale, 1e-300), start.period,
                              max(abs(start.parameter), 1.0))
    tol = _tolerance(field_, tol)
    first = field_.evaluations
    z = shoot.pack(start.state, start.period, start.parameter)
    jac = shoot.jacobian(z)
    t = _tangent(jac)
    if t[amplitude_index] * np.sign(start.state[amplitude_index] or 1.0) < 0:
        t = -t                                            # away from the Hopf point: the amplitude grows
    branch = Branch(orbits=[start])
    step = ds
    while len(branch.orbits) < max_points:
        pred = z + step * t
        chord = np.vstack([jac, t])

        def h(y, _pred=pred, _t=t):
            return np.concatenate([shoot.equations(y), [_t @ (y - _pred)]])

        try:
            z_new, its = newton(h, None, pred, tol, max_iter=10, chord=chord, broyden=True)
            jac_new = shoot.jacobian(z_new)
            t_new = _tangent(jac_new, t)
            x0, period, p = shoot.unpack(z_new)
            orbit = describe_orbit(field_, x0, period, p, amplitude_index, shoot.sx,
                                   monodromy_=None if _precise(field_) else shoot.last_monodromy)
        except RequestError:
            if step / 2 < ds_min:
                branch.notes.append(f"the continuation stopped at p = {shoot.unpack(z)[2]:.6g}: the corrector did not "
                                    f"converge with the smallest step")
                break
            step /= 2
            continue
        if locate_folds and np.sign(t_new[-1]) != np.sign(t[-1]) and t[-1] != 0:
            try:
                fold = _locate_fold(shoot, z, z_new, amplitude_index, minimum=t[-1] < 0, jacobian=jac_new)
                fold.index = len(branch.orbits)          # the first orbit past it
                branch.folds.append(fold)
            except RequestError as exc:
                branch.notes.append(f"a fold near p = {p:.6g} could not be located: {exc}")
        branch.orbits.append(orbit)
        if on_point is not None:
            on_point(orbit)
        z, t, jac = z_new, t_new, jac_new
        step = min(step * 1.5, ds_max) if its <= 4 else step
        if not p_range[0] <= p <= p_range[1] or orbit.amplitude > max_amplitude:
            break
        # a fold the branch has really turned at: the speed has moved on from it (not the noise of a vertical branch)
        real = [f for f in _significant(branch.folds) if abs(p - f.parameter) > 1e-4 * max(abs(p), 1.0)]
        if real and orbit.amplitude > 2.0 * max(f.amplitude for f in real):
            branch.notes.append("the continuation went on to twice the amplitude of the last fold")
            break
    turned = _turned(_significant(branch.folds), branch.orbits)
    branch.folds = _crossed(turned, branch.orbits)
    for f in turned:
        if f not in branch.folds:
            branch.notes.append(f"a turn of the branch near p = {f.parameter:.6g} (amplitude {f.amplitude:.4g}) where "
                                "no Floquet multiplier crosses +1 (the orbits on both sides have as many outside the "
                                "circle): not a fold, the mark of a law that is not smooth there (a flange's corner)")
    branch.find_events()
    branch.evaluations = field_.evaluations - first
    return branch


def _turned(folds, orbits, relative: float = 1e-4):
    """The folds the branch turns at: between the fold before and the fold after, the speed of the
    orbits moves away from the fold's by more than ``relative`` (on a nearly vertical branch the
    noise makes lone turns that go nowhere)."""
    out = []
    for j, f in enumerate(folds):
        lo = folds[j - 1].index if j > 0 else 0
        hi = folds[j + 1].index if j + 1 < len(folds) else len(orbits)
        near = [o.parameter for o in orbits[lo:hi]]
        if not near or max(abs(v - f.parameter) for v in near) > relative * max(abs(f.parameter), 1.0):
            out.append(f)
    return out


def _outside(orbit) -> int | None:
    """How many of an orbit's non-trivial multipliers are outside the unit circle (None: unknown)."""
    m = orbit.others if orbit.others.size else None
    if m is None:
        if not orbit.multipliers.size:
            return None
        m = np.delete(orbit.multipliers, int(np.argmin(np.abs(orbit.multipliers - 1.0))))
    return int((np.abs(m) > 1.0).sum())


def _crossed(folds, orbits, reach: int = 2):
    """The folds at which a multiplier crosses +1: the orbits ``reach`` steps before and after have
    a different number of multipliers outside the circle.  A smooth fold always changes it by one;
    a turn where it does not is a corner of a non-smooth law (kept when unknown)."""
    out = []
    for f in folds:
        before = orbits[max(f.index - reach, 0)] if orbits else None
        after = orbits[min(f.index + reach - 1, len(orbits) - 1)] if orbits else None
        a, b = (_outside(before), _outside(after)) if before is not None else (None, None)
        if a is None or b is None or a != b or before is after:
            out.append(f)
    return out


def _significant(folds, relative: float = 1e-4):
    """The folds without the pairs that cancel (a turn and its return within ``relative`` of the
    parameter: the noise of a branch that is nearly vertical, not a fold)."""
    out = list(folds)
    changed = True
    while changed:
        changed = False
        for i in range(len(out) - 1):
            if abs(out[i].parameter - out[i + 1].parameter) < relative * max(abs(out[i].parameter), 1.0):
                del out[i:i + 2]
                changed = True
                break
    return out


def _locate_fold(shoot: ShootingEquations, z_a, z_b, k: int, minimum: bool, jacobian=None) -> Fold:
    """The extremum of p over the amplitude x0[k] between two orbits straddling a fold (Brent): a
    minimum where p decreased before the fold (``minimum``), else a maximum; each orbit by the chord
    method on ``jacobian`` (the branch's at z_b) where it converges."""
    from scipy.optimize import minimize_scalar

    a, b = sorted((z_a[k], z_b[k]))
    sign = 1.0 if minimum else -1.0
    cache = {}

    def p_of(amp):
        guess = z_a if abs(amp - z_a[k]) < abs(amp - z_b[k]) else z_b
        z = orbit_at_amplitude(shoot, amp * shoot.sx[k], guess, jacobian=jacobian)
        cache[amp] = z
        return sign * z[-1]

    span = b - a
    # the amplitude to 1e-7 on precise flows, to 1e-3 on adaptive ones: p is quadratic in it at the fold,
    # so either gives p to about the flows' own accuracy
    xatol = (1e-7 if _precise(shoot.f) else 1e-3) * max(abs(a), abs(b), 1e-12)
    res = minimize_scalar(p_of, bounds=(a - 0.5 * span, b + 0.5 * span), method="bounded", options={"xatol": xatol})
    z = cache.get(res.x) if res.x in cache else orbit_at_amplitude(shoot, res.x * shoot.sx[k], z_a,
                                                                    jacobian=jacobian)
    x0, period, p = shoot.unpack(z)
    return Fold(float(p), peak(shoot.f, x0, period, p, k), float(period))
