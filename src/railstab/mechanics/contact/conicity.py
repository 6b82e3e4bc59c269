"""Equivalent conicity of a rolling-radius difference function Δr(y), after EN 15302.

Δr(y) = r_left − r_right is the difference of the two wheels' rolling radii when the wheelset
is shifted laterally by y (positive to the left), so a restoring function increases through
zero at the equilibrium y0.  For a conical wheel of cone angle γ on a knife-edge rail,
Δr = 2 y tan γ.  Three methods of EN 15302 give an equivalent conicity tan γe at an amplitude
ŷ of the lateral motion:

``integration`` (the standard's reference method, Annex B)
    The wheelset's kinematic (Klingel) motion y'' = −Δr(y) / (2 e0 r0) along the track (e0 half
    the distance between the contact points, r0 the rolling radius) is a nonlinear
    oscillation with the first integral ψ² = (S(y2) − S(y)) / (e0 r0), S(y) = ∫ Δr dy, between
    the turning points y1 < y0 < y2 with S(y1) = S(y2) and ŷ = (y2 − y1) / 2.  Its wavelength
    is λ = 2 sqrt(e0 r0) I with I = ∫ dy / sqrt(S(y2) − S(y)) from y1 to y2, and Klingel's
    formula λ = 2π sqrt(e0 r0 / tan γe) gives tan γe = π² / I², which does not depend on
    e0 r0 (only the wavelength does).  I is taken with y = c + h sin θ (c, h the centre and
    half-width of [y1, y2]), which removes the inverse square-root singularities at the
    turning points, by Gauss–Legendre quadrature in θ; S is exact for the piecewise-linear Δr
    of a table.
``harmonic`` (harmonic linearization, the describing function)
    tan γe = 1 / (2π ŷ) ∫ Δr(y0 + ŷ sin φ) sin φ dφ over a period: the first Fourier
    coefficient of Δr along a sinusoid about the equilibrium.  It is also the slope / 2 of
    the regression of Δr on y weighted by the time a sinusoid spends at each y.
``regression`` (linear regression, Annex C)
    Δr ≈ a + 2 tan γe y by least squares over [y0 − ŷ, y0 + ŷ], uniformly weighted.

For a cone the three agree exactly; for a curved Δr they differ, and the standard's figures
(and its tolerances, Annex F: ± min(0.05, 0.5 tan γe)) belong to the integration method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ...errors import RequestError

__all__ = ["RollingRadiusDifference", "EquivalentConicity", "equivalent_conicity", "METHODS",
           "DEFAULT_AMPLITUDES"]

#: The methods of :func:`equivalent_conicity`.
METHODS = ("integration", "harmonic", "regression")
#: Amplitudes of the lateral motion reported by default, m (EN 15302's range of interest).
DEFAULT_AMPLITUDES = tuple(np.round(np.arange(1, 11) * 1e-3, 6))
#: Gauss–Legendre nodes of the integration method's integral in θ.
QUADRATURE_NODES = 400
#: Points per period of the harmonic linearization and of the regression's sampling.
HARMONIC_POINTS = 4096


class RollingRadiusDifference:
    """Δr(y) = r_left − r_right of a wheelset shifted by y (m, positive to the left), tabulated
    and linear between the points.

    Parameters
    ----------
    y : array_like
        Lateral displacements, m, strictly increasing.
    delta_r : array_like
        Rolling-radius differences at ``y``, m.
    source : str
        Where the table came from (named in messages).

    Raises
    ------
    RequestError
        For fewer than three points, values that are not finite, or ``y`` not strictly increasing.
    """

    def __init__(self, y, delta_r, source: str = "Δr"):
        try:
            y = np.asarray(y, dtype=float).reshape(-1)
            d = np.asarray(delta_r, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise RequestError(f"{source}: expected numbers for y and delta_r") from None
        if y.size != d.size or y.size < 3:
            raise RequestError(f"{source}: expected at least three points (y, delta_r), got {y.size} and {d.size}")
        if not (np.isfinite(y).all() and np.isfinite(d).all()):
            raise RequestError(f"{source}: every y and delta_r must be a finite number")
        steps = np.diff(y)
        if not (steps > 0).all():
            k = int(np.argmax(steps <= 0))
            raise RequestError(f"{source}: y must increase strictly (row {k + 2}: {y[k + 1]:g} m after {y[k]:g} m); "
                               "no point is reordered or dropped")
        self.y, self.delta_r, self.source = y, d, source
        # S at the points: the exact integral of the piecewise-linear Δr (trapezoids)
        self._s = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * steps)])
        self.equilibrium = self._zero()
        self._s -= self.potential(np.array([self.equilibrium]))[0]      # S(y0) = 0: the potential's minimum

    @classmethod
    def from_csv(cls, path) -> "RollingRadiusDifference":
        """A table from a CSV file with the header ``y,delta_r`` (m).

        Raises
        ------
        RequestError
            Naming the file and the row for anything else.
        """
        from .profiles import read_pairs

        y, d = read_pairs(path, ("y", "delta_r"), "--delta-r")
        return cls(y, d, source=f"--delta-r {path}")

    def __call__(self, y) -> np.ndarray:
        """Δr at ``y`` (m); refused outside the table (no extrapolation)."""
        y = np.asarray(y, dtype=float)
        self._inside(y)
        return np.interp(y, self.y, self.delta_r)

    def _inside(self, y) -> None:
        lo, hi = self.y[0], self.y[-1]
        tol = 1e-12 * max(1.0, abs(lo), abs(hi))
        if y.size and (y.min() < lo - tol or y.max() > hi + tol):
            raise RequestError(f"{self.source}: Δr is tabulated for y from {lo * 1e3:g} to {hi * 1e3:g} mm; "
                               f"{float(y.min() if y.min() < lo else y.max()) * 1e3:.4g} mm is outside "
                               "(no extrapolation)")

    def _zero(self) -> float:
        """y0: where Δr goes from negative to positive, once (a restoring function)."""
        d = self.delta_r
        pos = d > 0
        neg = d < 0
        if not pos.any() or not neg.any():
            raise RequestError(f"{self.source}: Δr does not change sign over the table: there is no equilibrium "
                               "position to oscillate about")
        sign = np.sign(d)
        nz = np.flatnonzero(sign != 0)
        changes = np.flatnonzero(sign[nz][1:] != sign[nz][:-1])
        if changes.size != 1 or sign[nz][changes[0]] > 0:
            raise RequestError(f"{self.source}: Δr must rise through zero once (a restoring function, Δr = "
                               f"r_left − r_right with y positive to the left); it changes sign {changes.size} "
                               "time(s)" + (" and falls through zero" if changes.size == 1 else ""))
        i, j = nz[changes[0]], nz[changes[0] + 1]         # last negative, first positive
        if j - i > 1:                                     # zeros in between: their middle
            return float(0.5 * (self.y[i + 1] + self.y[j - 1]))
        return float(self.y[i] - d[i] * (self.y[j] - self.y[i]) / (d[j] - d[i]))

    def potential(self, y) -> np.ndarray:
        """S(y) = ∫ Δr dy from the equilibrium y0 to y (m²), exact for the piecewise-linear Δr."""
        y = np.asarray(y, dtype=float)
        k = np.clip(np.searchsorted(self.y, y, side="right") - 1, 0, self.y.size - 2)
        t = y - self.y[k]
        h = self.y[k + 1] - self.y[k]
        d0, d1 = self.delta_r[k], self.delta_r[k + 1]
        return self._s[k] + d0 * t + (d1 - d0) * t * t / (2 * h)

    def rise(self, y, top) -> np.ndarray:
        """S(top) − S(y) = ∫ Δr from y to top (m²), exact, and without the cancellation of two
        large S values: the part within the intervals of y and top is taken locally."""
        y, top = np.broadcast_arrays(np.asarray(y, dtype=float), np.asarray(top, dtype=float))
        nodes, d, s = self.y, self.delta_r, self._s

        def piece(x):
            k = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, nodes.size - 2)
            t = x - nodes[k]
            h = nodes[k + 1] - nodes[k]
            return k, d[k] * t + (d[k + 1] - d[k]) * t * t / (2 * h)

        k, local = piece(y)
        k2, local2 = piece(top)
        whole = np.where(k2 == k, 0.0, s[k2] - s[k])         # the intervals in between (none if the same)
        return whole + (local2 - local)

    def _inverse(self, level: np.ndarray, right: bool) -> np.ndarray:
        """y on one side of y0 with S(y) = level (S is monotone on each side)."""
        y, s, d = self.y, self._s, self.delta_r
        k0 = int(np.searchsorted(y, self.equilibrium, side="right") - 1)
        if right:
            nodes = np.concatenate([[self.equilibrium], y[k0 + 1:]])
            values = np.concatenate([[0.0], s[k0 + 1:]])
        else:
            nodes = np.concatenate([y[:k0 + 1], [self.equilibrium]])[::-1]
            values = np.concatenate([s[:k0 + 1], [0.0]])[::-1]
        # S rises monotonically along ``nodes`` (away from y0); find the piece, then its quadratic root
        m = np.clip(np.searchsorted(values, level, side="right") - 1, 0, nodes.size - 2)
        a, b = nodes[m], nodes[m + 1]
        sa = values[m]
        da, db = np.interp(a, y, d), np.interp(b, y, d)
        width = b - a                                     # signed: negative on the left
        slope = (db - da) / width
        # S(a + u) = sa + da u + slope u^2 / 2 = level, the root between 0 and width
        c = sa - level
        with np.errstate(invalid="ignore", divide="ignore"):
            disc = np.sqrt(np.maximum(da * da - 2 * slope * c, 0.0))
            q = -0.5 * (da + np.copysign(disc, da))       # the stable form of the quadratic formula
            u1, u2 = q / (0.5 * slope), c / q
            lin = -c / da
            u = np.where(np.abs(slope * width) <= 1e-12 * np.abs(da) + 1e-300, lin,
                         np.where((u1 - 0) * (u1 - width) <= 0, u1, u2))
        return a + np.nan_to_num(u)

    def _top(self) -> float:
        """The highest level of S both sides of the table reach."""
        return float(min(self.potential(np.array([self.y[0]]))[0], self.potential(np.array([self.y[-1]]))[0]))

    def reach(self, method: str = "integration") -> float:
        """The largest amplitude (m) a method can take from this table: the integration method's
        motion between turning points of equal S; the others' sinusoid or interval about y0."""
        if method == "integration":
            top = np.array([self._top()])
            return float(0.5 * (self._inverse(top, True)[0] - self._inverse(top, False)[0]))
        return float(min(self.equilibrium - self.y[0], self.y[-1] - self.equilibrium))

    def turning_points(self, amplitudes) -> tuple[np.ndarray, np.ndarray]:
        """The turning points y1 < y0 < y2 of the kinematic motion of amplitude ŷ = (y2 − y1) / 2
        (m): S(y1) = S(y2), by bisection on the level S.

        Raises
        ------
        RequestError
            For an amplitude whose motion leaves the table.
        """
        amp = np.asarray(amplitudes, dtype=float).reshape(-1)
        top = self._top()
        reach = self.reach("integration")
        free = self.free_play()
        if (amp > reach * (1 + 1e-12)).any():
            raise RequestError(f"{self.source}: an amplitude of {amp.max() * 1e3:.4g} mm leaves the table (it covers "
                               f"amplitudes up to {reach * 1e3:.4g} mm about the equilibrium at "
                               f"{self.equilibrium * 1e3:.4g} mm); no extrapolation")
        lo, hi = np.zeros_like(amp), np.full_like(amp, top)
        for _ in range(80):                                # the span rises with the level: bisect
            mid = 0.5 * (lo + hi)
            span = self._inverse(mid, True) - self._inverse(mid, False)
            below = span < 2 * amp
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        level = 0.5 * (lo + hi)
        y1, y2 = self._inverse(level, False), self._inverse(level, True)
        inside = amp <= free               # within a plateau of Δr = 0: no restoring force, the motion is free
        return np.where(inside, self.equilibrium - amp, y1), np.where(inside, self.equilibrium + amp, y2)

    def free_play(self) -> float:
        """Half the width of the plateau of Δr = 0 about the equilibrium (m; 0 for a Δr that
        crosses zero at a point): amplitudes within it meet no restoring force."""
        left = np.flatnonzero((self.y < self.equilibrium) & (self.delta_r < 0))
        right = np.flatnonzero((self.y > self.equilibrium) & (self.delta_r > 0))
        if not left.size or not right.size:
            return 0.0
        a, b = self.y[left[-1] + 1], self.y[right[0] - 1]      # the outermost zeros of the plateau
        return float(max(0.0, 0.5 * (b - a))) if self.delta_r[left[-1] + 1] == 0 and \
            self.delta_r[right[0] - 1] == 0 else 0.0


@dataclass
class EquivalentConicity:
    """Equivalent conicity against amplitude (EN 15302).

    Attributes
    ----------
    method : str
        One of :data:`METHODS`.
    amplitudes : ndarray
        ŷ, m.
    equivalent_conicity : ndarray
        tan γe at each amplitude.
    wavelength : ndarray
        Wavelength of the kinematic motion, m (the integration method's own; for the other
        methods Klingel's λ = 2π sqrt(e0 r0 / tan γe)).
    contact_distance, rolling_radius : float
        2 e0 and r0 used for the wavelength, m.
    delta_r : RollingRadiusDifference
    """

    method: str
    amplitudes: np.ndarray
    equivalent_conicity: np.ndarray
    wavelength: np.ndarray
    contact_distance: float
    rolling_radius: float
    delta_r: RollingRadiusDifference = field(repr=False)

    def __repr__(self) -> str:
        at = self.at(3e-3) if self.amplitudes.min() <= 3e-3 <= self.amplitudes.max() else None
        tail = f", tan γe(3 mm) = {at:.4f}" if at is not None else ""
        return (f"EquivalentConicity({self.method}, {self.amplitudes.size} amplitudes "
                f"{self.amplitudes.min() * 1e3:g}-{self.amplitudes.max() * 1e3:g} mm{tail})")

    def at(self, amplitude: float) -> float:
        """tan γe at ``amplitude`` (m), linear between the amplitudes computed."""
        return float(np.interp(amplitude, self.amplitudes, self.equivalent_conicity))

    def to_dict(self) -> dict:
        """``{"method", "amplitudes", "equivalent_conicity", "wavelength"}`` (m), in the order of the amplitudes."""
        return {"method": self.method, "amplitudes": self.amplitudes.tolist(),
                "equivalent_conicity": self.equivalent_conicity.tolist(), "wavelength": self.wavelength.tolist(),
                "contact_distance": self.contact_distance, "rolling_radius": self.rolling_radius,
                "equilibrium": self.delta_r.equilibrium}

    def to_csv(self) -> str:
        """``amplitude,equivalent_conicity,wavelength`` (m)."""
        lines = ["amplitude,equivalent_conicity,wavelength"]
        lines += [f"{a!r},{c!r},{w!r}" for a, c, w in zip(self.amplitudes.tolist(), self.equivalent_conicity.tolist(),
                                                         self.wavelength.tolist())]
        return "\n".join(lines) + "\n"

    def plot(self, fig=None):
        """tan γe against the amplitude (mm), and the Δr function with the equilibrium.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if fig is None:
            fig = plt.figure(figsize=(10, 4), constrained_layout=True)
        ax1, ax2 = fig.subplots(1, 2)
        ax1.plot(self.amplitudes * 1e3, self.equivalent_conicity, "o-", ms=3)
        ax1.set_xlabel("amplitude ŷ (mm)")
        ax1.set_ylabel("equivalent conicity tan γe")
        ax1.set_title(f"EN 15302, {self.method}", fontsize=10)
        ax1.grid(alpha=0.3)
        d = self.delta_r
        ax2.plot(d.y * 1e3, d.delta_r * 1e3)
        ax2.axvline(d.equilibrium * 1e3, color="k", lw=0.8, ls="--")
        ax2.axhline(0.0, color="k", lw=0.8)
        ax2.set_xlabel("lateral displacement y (mm)")
        ax2.set_ylabel("Δr = r_left − r_right (mm)")
        ax2.grid(alpha=0.3)
        return fig


@lru_cache(maxsize=4)
def _gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [-1, 1] (computed once: an eigenvalue problem of size n)."""
    return np.polynomial.legendre.leggauss(n)


def _integration(d: RollingRadiusDifference, amp: np.ndarray) -> np.ndarray:
    y1, y2 = d.turning_points(amp)
    theta, weight = _gauss_legendre(QUADRATURE_NODES)
    theta = (theta + 1) * (np.pi / 4)                     # nodes on (0, π/2)
    weight = weight * (np.pi / 4)
    y0 = d.equilibrium
    integral = np.zeros_like(amp)
    # each half from y0 to its own turning point, y = y0 + (end - y0) sin θ, the gap taken from that
    # end (exact there, where it vanishes): the two ends' levels S(y1) = S(y2) agree only to round-off
    for end in (y2, y1):
        h = end - y0
        y = y0 + h[:, None] * np.sin(theta)[None, :]
        gap = np.abs(d.rise(y, end[:, None]))
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.abs(h)[:, None] * np.cos(theta)[None, :] / np.sqrt(gap)
        integral += (np.where(np.isfinite(f), f, 0.0) * weight).sum(axis=1)
    with np.errstate(divide="ignore"):
        tan = np.pi ** 2 / integral ** 2
    return np.where(amp <= d.free_play(), 0.0, tan)     # within the free play: no oscillation (tan γe = 0)


def _check_reach(d: RollingRadiusDifference, amp: np.ndarray, method: str) -> None:
    reach = d.reach(method)
    if (amp > reach * (1 + 1e-12)).any():
        raise RequestError(f"{d.source}: an amplitude of {amp.max() * 1e3:.4g} mm leaves the table for the {method} "
                           f"method (it covers amplitudes up to {reach * 1e3:.4g} mm about the equilibrium at "
                           f"{d.equilibrium * 1e3:.4g} mm); no extrapolation")


def _harmonic(d: RollingRadiusDifference, amp: np.ndarray) -> np.ndarray:
    _check_reach(d, amp, "harmonic")
    phi = (np.arange(HARMONIC_POINTS) + 0.5) * (2 * np.pi / HARMONIC_POINTS)
    y = d.equilibrium + amp[:, None] * np.sin(phi)[None, :]
    values = d(y)
    return (values * np.sin(phi)).mean(axis=1) / amp          # (1/2π) ∫ Δr sin φ dφ / ŷ


def _regression(d: RollingRadiusDifference, amp: np.ndarray) -> np.ndarray:
    _check_reach(d, amp, "regression")
    # the continuous least squares over [y0 - A, y0 + A] (Gauss-Legendre, exact for a polynomial Δr)
    u, w = _gauss_legendre(QUADRATURE_NODES)
    y = d.equilibrium + amp[:, None] * u[None, :]
    values = d(y)
    w = w / w.sum()
    ym = (w * y).sum(axis=1, keepdims=True)
    vm = (w * values).sum(axis=1, keepdims=True)
    slope = (w * (y - ym) * (values - vm)).sum(axis=1) / (w * (y - ym) ** 2).sum(axis=1)
    return 0.5 * slope


def equivalent_conicity(delta_r: RollingRadiusDifference, amplitudes=DEFAULT_AMPLITUDES,
                        method: str = "integration", contact_distance: float = 1.5,
                        rolling_radius: float = 0.46) -> EquivalentConicity:
    """Equivalent conicity tan γe of a Δr function at each amplitude (EN 15302).

    Parameters
    ----------
    delta_r : RollingRadiusDifference
    amplitudes : array_like
        ŷ, m, positive (for an asymmetric Δr, half the distance between the turning points).
    method : {"integration", "harmonic", "regression"}
        See the module's documentation for the formulas.
    contact_distance : float
        2 e0, the distance between the two contact points, m (for the wavelength only; 1.5 m
        for standard gauge).
    rolling_radius : float
        r0, m (for the wavelength only; 0.46 m for a 920 mm wheel).

    Returns
    -------
    EquivalentConicity

    Raises
    ------
    RequestError
        For an unknown method, amplitudes that are not positive, or beyond the table.

    Examples
    --------
    >>> import numpy as np
    >>> y = np.linspace(-0.01, 0.01, 201)
    >>> cone = RollingRadiusDifference(y, 2 * 0.2 * y)            # a 0.2 cone on a knife-edge rail
    >>> round(equivalent_conicity(cone, [0.003]).at(0.003), 6)
    0.2
    """
    if method not in METHODS:
        raise RequestError(f"--method: expected one of {', '.join(METHODS)}, got {method!r}")
    try:
        amp = np.asarray(amplitudes, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise RequestError(f"--amplitudes: expected numbers (m), got {amplitudes!r}") from None
    if amp.size == 0 or not (np.isfinite(amp).all() and (amp > 0).all()):
        raise RequestError("--amplitudes: expected positive amplitudes")
    for name, v in (("--contact-distance", contact_distance), ("--rolling-radius", rolling_radius)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise RequestError(f"{name}: expected a positive length, got {v!r}")
    tan = {"integration": _integration, "harmonic": _harmonic, "regression": _regression}[method](delta_r, amp)
    e0r0 = 0.5 * contact_distance * rolling_radius
    with np.errstate(divide="ignore", invalid="ignore"):
        wavelength = 2 * np.pi * np.sqrt(e0r0 / tan)
    wavelength = np.where(tan > 0, wavelength, np.inf)
    return EquivalentConicity(method, amp, tan, wavelength, float(contact_distance), float(rolling_radius), delta_r)
