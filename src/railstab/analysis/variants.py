"""Variants of a model side by side: the eigenvalues of several variants in the form of the
paper's Table 2, with the physical modes paired across variants by eigenvector similarity
(MAC over the coordinates the variants share) and eigenvalue distance.

Pairing cost of two modes (p, gamma) and (q, eta):

    |p - q| / max(|p|, |q|) + (1 - MAC(gamma, eta)),   MAC = |gamma^H eta|^2 / (|gamma|^2 |eta|^2)

solved as an assignment (scipy.optimize.linear_sum_assignment) on the modes with Im >= 0;
a pair is kept when its MAC is at least :data:`railstab.linear.stability.MIN_MAC`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import RequestError
from ..linear.stability import MIN_MAC, mac, macs
from ..model import Model, load_model
from .modal import ModalAnalysis, modes

__all__ = ["Comparison", "compare", "pair_modes", "upper_modes", "mac"]


def upper_modes(result: ModalAnalysis):
    """Physical modes with Im p >= 0 (one per complex pair)."""
    return [m for m in result.physical if m.eigenvalue.imag >= 0]


def _shared(a: ModalAnalysis, b: ModalAnalysis):
    ca, cb = a.coordinates, b.coordinates
    common = [c for c in ca if c in cb]
    return [ca.index(c) for c in common], [cb.index(c) for c in common]


def pair_modes(a: ModalAnalysis, b: ModalAnalysis, min_mac: float = MIN_MAC):
    """Pairs (mode of a, mode of b, MAC, relative distance) of the same physical modes.

    Returns
    -------
    list of tuple
        ``(Mode, Mode, mac, relative_distance)``, for the modes of ``a`` in order.
    """
    from scipy.optimize import linear_sum_assignment

    ua, ub = upper_modes(a), upper_modes(b)
    if not ua or not ub:
        return []
    ia, ib = _shared(a, b)
    macs_ = macs(np.array([x.shape[ia] for x in ua])[:, None, :], np.array([y.shape[ib] for y in ub])[None, :, :])
    pa = np.array([x.eigenvalue for x in ua])
    pb = np.array([y.eigenvalue for y in ub])
    dist = np.abs(pa[:, None] - pb[None, :]) / np.maximum(np.abs(pa)[:, None], np.abs(pb)[None, :])
    rows, cols = linear_sum_assignment(dist + (1.0 - macs_))
    out = []
    for i, j in zip(rows, cols):
        if macs_[i, j] >= min_mac:
            out.append((ua[i], ub[j], float(macs_[i, j]), float(dist[i, j])))
    return sorted(out, key=lambda t: t[0].index)


@dataclass
class Comparison:
    """Variants of a model analysed at one speed, physical modes paired with the first variant's."""

    model_name: str
    speed: float
    results: dict[str, ModalAnalysis]
    pairs: dict[str, list] = field(default_factory=dict)

    def __repr__(self) -> str:
        verdicts = ", ".join(f"{k} {r.verdict}" for k, r in self.results.items())
        return f"Comparison({self.model_name!r}, V={self.speed:.4g} m/s: {verdicts})"

    def _repr_html_(self) -> str:
        from ..display import html_table

        rows = []
        for name, r in self.results.items():
            w = r.least_stable
            rows.append((name, r.verdict, "" if w is None else f"{w.eigenvalue.real:.4g} ± {abs(w.eigenvalue.imag):.4g}i",
                         "" if w is None else w.label))
        return html_table(repr(self), ("variant", "verdict", "least stable p (1/s)", "mode"), rows)

    def to_frame(self):
        """A pandas DataFrame: one row per variant and physical mode (variant, j, re, im, frequency_hz,
        damping_ratio, label)."""
        from ..display import frame

        return frame([{"variant": name, "j": m.index, "re": m.eigenvalue.real, "im": m.eigenvalue.imag,
                       "frequency_hz": m.frequency_hz, "damping_ratio": m.damping_ratio, "label": m.label}
                      for name, r in self.results.items() for m in r.physical])

    @property
    def reference(self) -> str:
        return next(iter(self.results))

    def counterpart(self, variant: str, index: int):
        """(mode, MAC, distance) of ``variant`` paired with mode ``index`` of the reference, or None."""
        for ma, mb, m, d in self.pairs.get(variant, []):
            if ma.index == index:
                return mb, m, d
        return None

    def plot(self, ax=None):
        """The physical eigenvalues of every variant in the complex plane (Im against Re, 1/s), one
        marker and colour per variant, each paired mode joined to its reference by a thin line.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 5))
        markers = "osD^v<>ph*"
        for k, (name, res) in enumerate(self.results.items()):
            ev = np.array([m.eigenvalue for m in res.physical if m.eigenvalue.imag >= 0])
            ax.plot(ev.real, ev.imag, markers[k % len(markers)], color=f"C{k % 10}", mfc="none", linestyle="none",
                    label=f"{name} ({res.verdict})")
        for k, (name, prs) in enumerate(self.pairs.items(), start=1):
            for a, b, _, _ in prs:
                if a.eigenvalue.imag >= 0:
                    ax.plot([a.eigenvalue.real, b.eigenvalue.real], [a.eigenvalue.imag, b.eigenvalue.imag],
                            color=f"C{k % 10}", lw=0.6, alpha=0.6)
        phys = [m.eigenvalue.real for r in self.results.values() for m in r.physical]
        if phys and min(phys) < -200.0:
            ax.set_xscale("symlog", linthresh=10.0)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("Re p (1/s)")
        ax.set_ylabel("Im p (1/s)")
        ax.set_title(f"{self.model_name} at {self.speed:.4g} m/s ({self.speed * 3.6:.4g} km/h)", fontsize=10)
        ax.legend(fontsize=8, title="variant")
        return ax.figure

    def to_dict(self) -> dict:
        ref = self.reference
        return {
            "model": self.model_name, "speed": self.speed, "reference": ref,
            "variants": {name: r.to_dict() for name, r in self.results.items()},
            "pairs": {name: [{"reference": a.index, "mode": b.index, "mac": m, "relative_distance": d}
                             for a, b, m, d in prs] for name, prs in self.pairs.items()},
        }


def compare(model: str | Model, variants, speed=None, method: str = "projector", overrides=()) -> Comparison:
    """Analyse several variants of a model at one speed and pair their physical modes.

    Parameters
    ----------
    model : str or Model
        A model file or bundled model (or a Model, whose file's variants are used).
    variants : list of str
        Variant names (``"none"`` for the file as written); the first is the reference.
    speed : float or str, optional
        Speed of the analysis, m/s or with a unit (default: the model's operating speed).
    method : {"projector", "nullspace"}
        Formulation of the constrained equations.
    overrides : iterable of (str, value)
        Key-path or parameter assignments applied after each variant.
    """
    if not variants:
        raise RequestError("give at least one variant to compare")
    results = {}
    for v in variants:
        m = model.with_overrides(overrides, variant=v) if isinstance(model, Model) else \
            load_model(model, variant=v, overrides=overrides)
        results[v] = modes(m, speed=speed, method=method)
    first = next(iter(results.values()))
    cmp = Comparison(model_name=first.model.name, speed=first.speed, results=results)
    ref = results[variants[0]]
    for v in variants[1:]:
        cmp.pairs[v] = pair_modes(ref, results[v])
    return cmp
