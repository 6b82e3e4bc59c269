"""The damping criterion: the speed below which every physical mode keeps a least damping ratio.

Many operators take a damping ratio of 5 % or 10 % as a linear design criterion: a bogie is
acceptable at a speed where every physical mode has zeta = -Re p / |p| >= zeta_min.  The modes
are tracked over a geometric grid of the range (:func:`railstab.analysis.tracking.sweep`: a
real root p < 0 has zeta = 1, p > 0 has zeta = -1); the speed is the lowest at which a mode
whose damping was at least zeta_min at the range's low end falls below it, located by
tracked sweeps of finer grids inside the grid interval (three levels of 20 points, then linear
interpolation of zeta: about 1e-6 of the speed).  Modes already below zeta_min at the low end
(lightly damped structural modes that the speed hardly changes, or a model without damping in
some direction) cannot "fall below": they are listed by name and damping, not counted, and
the result says so.

The scan can miss a dip below zeta_min narrower than the grid's spacing (``points`` sets it;
the default 200 points over 1-100 m/s are 2.3 % apart).  The critical speed is its own search
(:mod:`railstab.analysis.critical`), which this criterion does not replace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import RequestError

__all__ = ["DampingLimit", "damping_limit", "parse_damping"]


def parse_damping(text, option: str = "--min-damping") -> float:
    """A damping ratio from ``"5%"``, ``"5 %"`` or ``"0.05"``: 0 < zeta < 1.

    Raises
    ------
    RequestError
        Naming ``option``, for anything else.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value = float(text)
    else:
        s = str(text).strip()
        try:
            value = float(s[:-1].strip()) / 100.0 if s.endswith("%") else float(s)
        except ValueError:
            raise RequestError(f"{option}: expected a damping ratio such as 5% or 0.05, got {text!r}") from None
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise RequestError(f"{option}: expected a damping ratio between 0 and 100 % (exclusive), got {text!r}")
    return value


@dataclass
class DampingLimit:
    """Where a mode's damping ratio falls below a threshold.

    Attributes
    ----------
    threshold : float
        zeta_min (a ratio: 0.05 is 5 %).
    speed_range : (float, float)
        m/s.
    speed : float or None
        The lowest speed in the range where a mode falls below zeta_min, m/s (None when none does).
    status : str
        ``ok`` (every mode at or above zeta_min at the low end, one falls below at ``speed``),
        ``above-in-range`` (every mode at or above zeta_min over the whole range) or
        ``below-at-low-end`` (the criterion is not met at the low end: the modes of
        ``below_at_low_end``; ``speed`` is then where one of the others falls below, if one does).
    label : str
        That mode's label.
    eigenvalue : complex
        Its eigenvalue at ``speed``, 1/s (nan when none).
    least_damping : float
        The least damping ratio over the range of the modes counted (at or above zeta_min at the
        low end), and ``least_damping_speed`` where it is, m/s.
    below_at_low_end : list of (str, float)
        The modes already below zeta_min at the low end (label, zeta there): not counted.
    """

    threshold: float
    speed_range: tuple
    speed: float | None
    status: str
    label: str = ""
    eigenvalue: complex = complex("nan")
    least_damping: float = float("nan")
    least_damping_speed: float = float("nan")
    below_at_low_end: list = None

    def __repr__(self) -> str:
        v = "none" if self.speed is None else f"{self.speed:.6g} m/s"
        return (f"DampingLimit({100 * self.threshold:g} %, {self.status}, speed {v}, "
                f"{len(self.below_at_low_end or [])} modes below at the low end)")

    def _repr_html_(self) -> str:
        from html import escape

        return f"<div>{escape(self.summary())}</div>"

    @property
    def frequency_hz(self) -> float:
        return abs(self.eigenvalue.imag) / (2 * math.pi)

    def to_dict(self) -> dict:
        ok = self.speed is not None
        return {"threshold": self.threshold, "threshold_percent": 100.0 * self.threshold, "speed": self.speed,
                "speed_kmh": 3.6 * self.speed if ok else None, "status": self.status, "label": self.label,
                "eigenvalue": [float(self.eigenvalue.real), float(self.eigenvalue.imag)] if ok else None,
                "frequency_hz": self.frequency_hz if ok else None,
                "least_damping": None if not math.isfinite(self.least_damping) else self.least_damping,
                "least_damping_speed": None if not math.isfinite(self.least_damping_speed) else
                self.least_damping_speed,
                "below_at_low_end": [{"label": lab, "damping_ratio": z} for lab, z in self.below_at_low_end or []]}

    def summary(self) -> str:
        """The criterion's result in one sentence, its speed first."""
        pct = f"{100 * self.threshold:g} %"
        v1, v2 = self.speed_range
        low = self.below_at_low_end or []
        if self.speed is not None:
            text = (f"damping {pct}: every mode {'counted ' if low else ''}keeps it below {self.speed * 3.6:.5g} km/h "
                    f"({self.speed:.5g} m/s), where {self.label} ({self.frequency_hz:.4g} Hz) falls below it")
        else:
            text = f"damping {pct}: no mode {'counted ' if low else ''}falls below it in {v1:.4g}-{v2:.4g} m/s"
            if math.isfinite(self.least_damping):
                text += f" (least {100 * self.least_damping:.3g} % at {self.least_damping_speed:.4g} m/s)"
        if low:
            groups: dict = {}
            for lab, z in low:
                groups.setdefault(lab, []).append(z)
            parts = [f"{len(zs)} × {lab} ({100 * min(zs):.3g} %)" if len(zs) > 1 else f"{lab} ({100 * zs[0]:.3g} %)"
                     for lab, zs in groups.items()]
            text += (f". Not counted, as already below {pct} at {v1:.4g} m/s (so the criterion is not met there): "
                     + "; ".join(parts))
        return text


def _damping(eigenvalues):
    with np.errstate(divide="ignore", invalid="ignore"):
        return -eigenvalues.real / np.abs(eigenvalues)


def damping_limit(model, vmin: float, vmax: float, threshold, points: int = 200) -> DampingLimit:
    """The lowest speed in [vmin, vmax] at which a mode's damping ratio falls below ``threshold``
    (the module).

    Parameters
    ----------
    model : Model
    vmin, vmax : float
        m/s.
    threshold : float or str
        zeta_min: a ratio (0.05) or a text ("5%", :func:`parse_damping`).
    points : int
        The scan's geometric grid.

    Returns
    -------
    DampingLimit
    """
    from .tracking import sweep

    if not (0 < vmin < vmax):
        raise RequestError(f"--range: expected 0 < V1 < V2, got {vmin:g}:{vmax:g}")
    threshold = parse_damping(threshold)
    sw = sweep(model, np.geomspace(vmin, vmax, max(int(points), 3)))
    zeta = _damping(sw.eigenvalues)
    start = zeta[0]
    counted = np.isfinite(start) & (start >= threshold)
    low = [(sw.labels[j], float(start[j])) for j in np.flatnonzero(np.isfinite(start) & ~counted)]
    first, mode = None, None
    for j in np.flatnonzero(counted):
        below = np.flatnonzero(zeta[:, j] < threshold)
        if below.size and (first is None or below[0] < first):
            first, mode = int(below[0]), int(j)
    with np.errstate(invalid="ignore"):
        z_counted = np.where(counted[None, :] & np.isfinite(zeta), zeta, np.inf)
    s_min, j_min = np.unravel_index(np.argmin(z_counted), z_counted.shape) if counted.any() else (0, 0)
    least = float(z_counted[s_min, j_min]) if counted.any() else float("nan")
    least_at = float(sw.speeds[s_min]) if counted.any() else float("nan")
    if first is None:
        return DampingLimit(threshold, (vmin, vmax), None, "below-at-low-end" if low else "above-in-range",
                            least_damping=least, least_damping_speed=least_at, below_at_low_end=low)
    lo, hi = float(sw.speeds[first - 1]), float(sw.speeds[first])
    p_lo = sw.eigenvalues[first - 1, mode]
    for _ in range(3):           # finer tracked grids inside the interval
        fine = sweep(model, np.linspace(lo, hi, 20))
        j = int(np.nanargmin(np.abs(fine.eigenvalues[0] - p_lo)))
        z = _damping(fine.eigenvalues[:, j])
        k = int(np.flatnonzero(z < threshold)[0]) if (z < threshold).any() else z.size - 1
        k = max(k, 1)
        lo, hi, p_lo = float(fine.speeds[k - 1]), float(fine.speeds[k]), fine.eigenvalues[k - 1, j]
        z_lo, z_hi = float(z[k - 1]), float(z[k])
        p_hi = fine.eigenvalues[k, j]
    t = (z_lo - threshold) / (z_lo - z_hi) if z_lo != z_hi else 1.0
    speed = lo + t * (hi - lo)
    return DampingLimit(threshold, (vmin, vmax), speed, "below-at-low-end" if low else "ok", sw.labels[mode],
                        complex(p_lo + t * (p_hi - p_lo)), least, least_at, low)
