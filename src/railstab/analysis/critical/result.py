"""Results of the critical-speed search: crossings with their labels, and the critical speed."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...model import Model

__all__ = ["Crossing", "CriticalSpeed", "STATUSES"]

#: The statuses of a search (a failure is ``"error: <message>"``).
STATUSES = ("ok", "stable-in-range", "unstable-at-low-end")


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
    shape : ndarray of complex
        The mode shape in q, largest component 1 at argument 0.
    """

    speed: float
    eigenvalue: complex
    kind: str
    direction: str
    frequency_hz: float
    label: str
    derivative: complex
    shape: np.ndarray = field(repr=False, default=None)

    def __repr__(self) -> str:
        return (f"Crossing({self.speed:.6g} m/s, {self.direction} {self.kind} at {self.frequency_hz:.4g} Hz, "
                f"{self.label!r})")

    def to_dict(self) -> dict:
        return {"speed": self.speed, "speed_kmh": self.speed * 3.6,
                "eigenvalue": [self.eigenvalue.real, self.eigenvalue.imag], "kind": self.kind,
                "direction": self.direction, "frequency_hz": self.frequency_hz, "label": self.label,
                "derivative": [self.derivative.real, self.derivative.imag]}


@dataclass
class CriticalSpeed:
    """Result of :func:`railstab.critical_speed`.

    Attributes
    ----------
    critical_speed : float or None
        The lowest speed of loss of stability in the range, m/s; None when the
        motion is stable throughout or already unstable at the low end.
    status : str
        ``"ok"``, ``"stable-in-range"`` or ``"unstable-at-low-end"``.
    crossings : list of Crossing
        The crossing found first (or all of them with ``all_crossings``), by speed.
    unstable_at_low_end : list of (complex, str)
        Physical eigenvalues with Re p > 0 at the low end of the range, and their labels.
    evaluations : int
        Eigen-analyses spent.
    verification : int
        Of the evaluations, eigenvalue-only checks of the verification grid.
    notes : list of str
        Doubts (an ambiguous count of zero eigenvalues; a small or still shrinking margin at the
        top of a range without a crossing).
    margin_at_top : dict or None
        Without a crossing: at the range's top, ``max_real`` (the largest Re p of the physical
        eigenvalues, 1/s), ``damping_ratio`` of that eigenvalue and ``trend`` (its d/dV, 1/s per
        m/s): how close the motion came (:func:`railstab.analysis.critical.solver.margin_at_top`).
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
    verification: int = 0
    notes: list[str] = field(default_factory=list)
    margin_at_top: dict | None = None

    @property
    def critical_speed(self) -> float | None:
        return None if self.critical is None else self.critical.speed

    def __repr__(self) -> str:
        from ...display import model_title

        lo, hi = self.speed_range
        vc = "" if self.critical is None else f", critical_speed={self.critical.speed:.6g} m/s"
        return (f"CriticalSpeed({model_title(self.model)!r}, range={lo:.4g}-{hi:.4g} m/s, {self.status}{vc}, "
                f"{len(self.crossings)} crossing{'s' if len(self.crossings) != 1 else ''})")

    def _repr_html_(self) -> str:
        from ...display import html_table

        rows = [(f"{x.speed:.6g}", f"{x.speed * 3.6:.6g}", x.direction, x.kind, f"{x.frequency_hz:.4g}", x.label)
                for x in self.crossings]
        return html_table(self.summary(), ("m/s", "km/h", "crossing", "kind", "Hz", "mode"), rows)

    def to_frame(self):
        """A pandas DataFrame of the crossings (speed, speed_kmh, direction, kind, frequency_hz, label)."""
        from ...display import frame

        return frame([{k: v for k, v in x.to_dict().items() if k not in ("eigenvalue", "derivative")}
                      for x in self.crossings],
                     columns=["speed", "speed_kmh", "kind", "direction", "frequency_hz", "label"])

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
        """The JSON document of the contract (``railstab critical-speed --format json``)."""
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
            "notes": list(self.notes),
            "margin_at_top": self.margin_at_top,
        }

    def plot(self, sweep=None, ax=None):
        """Real parts of the physical eigenvalues against speed with the crossings marked.

        Parameters
        ----------
        sweep : Sweep, optional
            The tracked modes to draw (:func:`railstab.sweep` over the range); without it only
            the crossings are drawn.
        ax : matplotlib.axes.Axes, optional

        Returns
        -------
        matplotlib.figure.Figure
            The figure (of ``ax`` when given): every result's ``.plot()`` returns one.
        """
        import matplotlib.pyplot as plt

        if sweep is not None:
            ax = sweep.plot_real(ax=ax)
        elif ax is None:
            _, ax = plt.subplots(figsize=(7, 4.5))
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_xlabel("speed (km/h)")
            ax.set_ylabel("Re p (1/s)")
        for i, x in enumerate(self.crossings):
            ax.plot([x.speed * 3.6], [0.0], "o", color="C3", ms=8, zorder=5)
            ax.annotate(f"{x.speed * 3.6:.1f} km/h", (x.speed * 3.6, 0.0), textcoords="offset points",
                        xytext=(5, 8 + 14 * (i % 2)), fontsize=8)
        return ax.figure


def frequency_hz(eigenvalue: complex) -> float:
    """|Im p| / (2 pi), Hz."""
    return abs(eigenvalue.imag) / (2 * math.pi)
