"""Periodic orbits by shooting: Newton on phi_T(x0) - x0 = 0 with a phase condition.

The unknowns are the state x0 on a Poincaré section and the period T (and, in the continuation,
the parameter p).  The section is ``x0[phase] = 0``: for a vehicle the rate of the amplitude
coordinate (ws1.y' = 0: the orbit starts at an extremum of ws1.y).  The Jacobian of the
shooting equations is [M - I, F(x(T)), d phi / dp], M the monodromy matrix; M is taken by finite
differences of the flow (forward differences inside Newton; for the Floquet multipliers of a
converged orbit, its eigenvalues, central differences on precise flows and the last Jacobian's
forward differences on adaptive ones).  One multiplier is 1 (the flow's direction
along the orbit): the orbit is stable when all the others are inside the unit circle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...errors import RequestError

__all__ = ["PeriodicOrbit", "monodromy", "describe_orbit", "peak", "newton"]


@dataclass
class PeriodicOrbit:
    """A periodic orbit of a field at a parameter.

    Attributes
    ----------
    state : ndarray (n,)
        x(0), on the section.
    period : float
        T, s.
    parameter : float
        p (the speed, m/s).
    amplitude : float
        The peak of |x_k| over the orbit, k the amplitude coordinate (m for a vehicle).
    multipliers : ndarray (n,) complex
        The Floquet multipliers (eigenvalues of the monodromy matrix), by decreasing modulus.
    trivial : float
        The multiplier nearest 1 (the flow along the orbit): how near 1 it is measures the orbit's accuracy.
    max_floquet : float
        The largest modulus of the others (:attr:`others`).
    stable : bool
        All the others inside the unit circle.
    residual : float
        |phi_T(x0) - x0| relative to the orbit's size, from an integration over one period.
    """

    state: np.ndarray
    period: float
    parameter: float
    amplitude: float = 0.0
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=complex))
    trivial: float = float("nan")
    max_floquet: float = float("nan")
    stable: bool = False
    residual: float = float("nan")
    #: The multipliers but the trivial one (deflated: :func:`nontrivial_multipliers`), by decreasing modulus.
    others: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=complex))

    def __repr__(self) -> str:
        return (f"PeriodicOrbit(p={self.parameter:.6g}, T={self.period:.6g}, amplitude={self.amplitude:.4g}, "
                f"{'stable' if self.stable else 'unstable'}, max |mu|={self.max_floquet:.4g})")


def _steps(field_, x0, scale):
    """Finite-difference steps per state: relative to the state or to the orbit's size in it."""
    tol = max(getattr(field_, "rtol", 1e-9), 1e-14)
    return np.maximum(np.abs(x0), scale) * (tol ** 0.5 if tol > 1e-11 else 1e-5)


def monodromy(field_, x0, period, p, scale, central=False):
    """M = d phi_T / d x0 (n, n) by finite differences of the flow, and phi_T(x0)."""
    n = x0.size
    h = _steps(field_, x0, scale) * (10.0 if central else 1.0)
    steps = np.diag(h)
    starts = [x0] + [x0 + e for e in steps] + ([x0 - e for e in steps] if central else [])
    ends = field_.flows(starts, period, p)
    end = ends[0]
    plus = np.array(ends[1:n + 1]).T
    if central:
        out = (plus - np.array(ends[n + 1:]).T) / (2 * h[None, :])
    else:
        out = (plus - end[:, None]) / h[None, :]
    return out, end


def describe_orbit(field_, x0, period, p, amplitude_index, scale, samples: int = 100,
                   monodromy_=None) -> PeriodicOrbit:
    """The orbit through x0: its Floquet multipliers (the eigenvalues of ``monodromy_`` if given, else
    of the monodromy matrix by central differences), amplitude and residual."""
    if monodromy_ is None:
        mono, _ = monodromy(field_, x0, period, p, scale, central=True)
    else:
        mono = monodromy_
    mults = np.linalg.eigvals(mono)
    mults = mults[np.argsort(-np.abs(mults))]
    k = int(np.argmin(np.abs(mults - 1.0)))
    others = nontrivial_multipliers(mono, field_.rhs(np.asarray(x0, dtype=float), p), scale)
    top, states = _peak(field_, x0, period, p, amplitude_index, samples)
    end = states[-1]
    size = np.abs(states).max(axis=0)
    residual = float(np.max(np.abs(end - x0) / np.maximum(size, scale)))
    worst = float(np.abs(others).max(initial=0.0))
    return PeriodicOrbit(np.array(x0, dtype=float), float(period), float(p), top,
                         mults, float(abs(mults[k] - 1.0)), worst, bool(worst < 1.0), residual, others)


def nontrivial_multipliers(mono, flow_direction, scale) -> np.ndarray:
    """The Floquet multipliers but the trivial one, by Wielandt's deflation of the flow direction.

    The trivial multiplier's eigenvector is known exactly: the field at x0, f = F(x0) (M f = f).
    M_d = M - (M f) r^T with r^T f = 1 has the multipliers of M with that 1 replaced by 0, so the
    others are the eigenvalues of M_d but the one nearest 0.  Near a fold the trivial multiplier
    and the fold's make a near-Jordan pair, whose eigenvalues the errors of a finite-difference M
    perturb by the square root of those errors (1e-3 of 1e-6); deflated, the fold's multiplier is
    simple again and moves by the errors themselves (tested on a synthetic pair: 4e-3 -> 1.5e-5).
    The deflation is done in the states scaled by ``scale``, where M's entries are comparable.
    """
    sc = np.asarray(scale, dtype=float)
    m_s = (mono / sc[:, None]) * sc[None, :]           # D^-1 M D, D = diag(scale): M on x / scale
    f = np.asarray(flow_direction, dtype=float) / sc
    if not np.any(f):
        w = np.linalg.eigvals(mono)
        return np.delete(w, int(np.argmin(np.abs(w - 1.0))))
    deflated = m_s - np.outer(m_s @ f, f / (f @ f))
    w = np.linalg.eigvals(deflated)
    w = np.delete(w, int(np.argmin(np.abs(w))))
    return w[np.argsort(-np.abs(w))]


def _peak(field_, x0, period, p, k, samples):
    times = np.linspace(0.0, period, samples + 1)
    _, states = field_.flow(x0, period, p, outputs=times)
    x = np.abs(states[:, k])
    i = int(np.argmax(x))
    top = x[i]
    if 0 < i < samples:              # a parabola through the samples about the peak
        a, b, c = x[i - 1:i + 2]
        denom = a - 2 * b + c
        if denom < 0:
            top = b - 0.125 * (a - c) ** 2 / denom
    return float(max(top, abs(x0[k]))), states


def peak(field_, x0, period, p, k, samples: int = 100) -> float:
    """The peak of |x_k| over the orbit through x0 (samples refined by a parabola)."""
    return _peak(field_, x0, period, p, k, samples)[0]


def newton(residual, jacobian, z0, tol: float, max_iter: int = 12, chord=None, broyden: bool = False):
    """Newton (or the chord method from a ``chord`` matrix) on residual(z) = 0: (z, iterations).

    With ``broyden`` the chord matrix is corrected after every step by Broyden's rank-one update,
    A += r_new s^T / (s^T s) (s the step, r_new the residual it reached; A s = -r makes this the
    "good" update): superlinear convergence for no flow more, where the fixed chord converges
    linearly.

    Raises
    ------
    RequestError
        When it does not converge to ``tol`` (the max-norm of the scaled step).
    """
    z = np.array(z0, dtype=float)
    mat = None if chord is None else np.array(chord, dtype=float)
    last = None
    for it in range(1, max_iter + 1):
        r = residual(z)
        if mat is None or chord is None:
            mat = jacobian(z)
        elif broyden and last is not None:
            mat = mat + np.outer(r, last) / (last @ last)
        try:
            step = np.linalg.solve(mat, -r)
        except np.linalg.LinAlgError:
            raise RequestError("the shooting equations are singular here (a fold or a branch point?)") from None
        z = z + step
        last = step
        if np.abs(step).max() < tol:
            return z, it
    raise RequestError(f"the periodic orbit's Newton iteration did not converge in {max_iter} steps")
