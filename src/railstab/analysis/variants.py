"""Constrained against elastic systems: variants side by side, and the stiff limit.

* :func:`compare` — the eigenvalues of several variants of a model in the form of the
  paper's Table 2, with the physical modes paired across variants by eigenvector
  similarity (MAC over the coordinates the variants share) and eigenvalue distance.
* :func:`stiff_limit` — the chosen directions of the chosen connections made stiffer and
  stiffer, against the same model with those directions rigid: every physical mode of
  the constrained system paired with its elastic counterpart at each stiffness (relative
  eigenvalue distance, MAC), the fitted convergence rate (expected: distance ~ 1/stiffness)
  and the elastic modes with no counterpart (those that break the constraints, whose
  frequencies grow like sqrt(stiffness)).

Pairing cost of two modes (p, gamma) and (q, eta):

    |p - q| / max(|p|, |q|) + (1 - MAC(gamma, eta)),   MAC = |gamma^H eta|^2 / (|gamma|^2 |eta|^2)

solved as an assignment (scipy.optimize.linear_sum_assignment) on the modes with Im >= 0;
a pair is kept when its MAC is at least :data:`MIN_MAC`.
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import RequestError
from ..model import Model, load_model
from .modal import ModalAnalysis, modes, resolve_speed

__all__ = ["Comparison", "compare", "StiffLimit", "stiff_limit", "mac", "pair_modes", "MIN_MAC"]

#: Smallest MAC for two modes to count as the same mode.
MIN_MAC = 0.5


def mac(a: np.ndarray, b: np.ndarray) -> float:
    """Modal assurance criterion |a^H b|^2 / (|a|^2 |b|^2) of two shapes."""
    den = np.vdot(a, a).real * np.vdot(b, b).real
    return float(abs(np.vdot(a, b)) ** 2 / den) if den > 0 else 0.0


def _upper(result: ModalAnalysis):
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

    ua, ub = _upper(a), _upper(b)
    if not ua or not ub:
        return []
    ia, ib = _shared(a, b)
    macs = np.array([[mac(x.shape[ia], y.shape[ib]) for y in ub] for x in ua])
    pa = np.array([x.eigenvalue for x in ua])
    pb = np.array([y.eigenvalue for y in ub])
    dist = np.abs(pa[:, None] - pb[None, :]) / np.maximum(np.abs(pa)[:, None], np.abs(pb)[None, :])
    rows, cols = linear_sum_assignment(dist + (1.0 - macs))
    out = []
    for i, j in zip(rows, cols):
        if macs[i, j] >= min_mac:
            out.append((ua[i], ub[j], float(macs[i, j]), float(dist[i, j])))
    return sorted(out, key=lambda t: t[0].index)


@dataclass
class Comparison:
    """Variants of a model analysed at one speed, physical modes paired with the first variant's."""

    model_name: str
    speed: float
    results: dict[str, ModalAnalysis]
    pairs: dict[str, list] = field(default_factory=dict)

    @property
    def reference(self) -> str:
        return next(iter(self.results))

    def counterpart(self, variant: str, index: int):
        """(mode, MAC, distance) of ``variant`` paired with mode ``index`` of the reference, or None."""
        for ma, mb, m, d in self.pairs.get(variant, []):
            if ma.index == index:
                return mb, m, d
        return None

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


# ----------------------------------------------------------------------------- the stiff limit
@dataclass
class LimitPair:
    """A constrained physical mode and its elastic counterpart at every stiffness."""

    constrained: complex
    label: str
    index: int
    elastic: list            # complex or None per stiffness
    relative_distance: list  # float or None
    mac: list                # float or None
    shapes: list = field(repr=False, default_factory=list)   # elastic shapes (normalised like the constrained)
    constrained_shape: np.ndarray = field(repr=False, default=None)


@dataclass
class StiffLimit:
    """Result of :func:`stiff_limit`."""

    model: Model
    connections: list[str]
    directions: list[str]
    stiffness: np.ndarray
    speed: float
    constrained: ModalAnalysis
    elastic: list[ModalAnalysis]
    pairs: list[LimitPair]
    unmatched: list[dict]
    rate: float | None
    upper_rate: float | None = None

    def to_dict(self) -> dict:
        """The JSON document of CONTRACT.md (``railstab limit --format json``)."""
        def cx(p):
            return None if p is None else [float(p.real), float(p.imag)]
        return {
            "model": self.model.name, "variant": self.model.variant, "speed": self.speed,
            "connections": self.connections, "directions": self.directions,
            "stiffness": [float(k) for k in self.stiffness], "rate": self.rate, "upper_rate": self.upper_rate,
            "pairs": [{"constrained": cx(pr.constrained), "elastic": [cx(p) for p in pr.elastic],
                       "relative_distance": pr.relative_distance, "mac": pr.mac, "label": pr.label,
                       "index": pr.index} for pr in self.pairs],
            "unmatched": self.unmatched,
        }

    def plot(self, mode: int | None = None, fig=None, components: int = 6):
        """The paper's Fig. 2: components of a mode's eigenvector against stiffness, the
        constrained values as asymptotes; and the eigenvalue paths in the complex plane.

        Parameters
        ----------
        mode : int, optional
            Index j of the constrained mode (default: the least stable one).
        """
        import matplotlib.pyplot as plt

        if fig is None:
            fig = plt.figure(figsize=(12, 5), constrained_layout=True)
        ax1, ax2 = fig.subplots(1, 2)
        target = mode if mode is not None else self.constrained.least_stable.index
        pair = next((p for p in self.pairs if p.index == target), None)
        if pair is None:
            raise RequestError(f"mode {target} of the constrained system has no elastic counterpart to plot")
        coords = self.constrained.coordinates
        order = np.argsort(-np.abs(pair.constrained_shape))[:components]
        for n, i in enumerate(order):
            col = f"C{n}"
            vals = [abs(s[i]) if s is not None else np.nan for s in pair.shapes]
            ax1.plot(self.stiffness, vals, "o-", color=col, ms=3, label=coords[i])
            ax1.axhline(abs(pair.constrained_shape[i]), color=col, ls="--", lw=0.8)
        ax1.set_xscale("log")
        ax1.set_xlabel("stiffness (N/m)")
        ax1.set_ylabel("|γ| (largest component of the constrained mode = 1)")
        ax1.set_title(f"mode {target}: {pair.label}\n(dashed: the constrained system)", fontsize=9)
        ax1.legend(fontsize=8)
        for n, pr in enumerate(self.pairs):
            pts = np.array([p if p is not None else np.nan for p in pr.elastic])
            ax2.plot(pts.real, pts.imag, ".-", color=f"C{n % 10}", lw=0.8, ms=4)
            ax2.plot([pr.constrained.real], [pr.constrained.imag], "x", color=f"C{n % 10}", ms=9, mew=2)
        ax2.axvline(0.0, color="k", lw=0.8)
        ax2.set_xscale("symlog", linthresh=10.0)
        ax2.set_xlabel("Re p (1/s)")
        ax2.set_ylabel("Im p (1/s)")
        ax2.set_title("elastic eigenvalues (dots, stiffness growing) and their constrained limits (x)", fontsize=9)
        return fig


def _fit_rate(stiffness: np.ndarray, pairs: list[LimitPair]) -> float | None:
    """Common slope of log(distance) against log(stiffness), one intercept per pair (pooled fit);
    distances at round-off level (< 1e-11) are left out."""
    xs, ys = [], []
    for pr in pairs:
        pts = [(math.log(k), math.log(d)) for k, d in zip(stiffness, pr.relative_distance)
               if d is not None and d > 1e-11]
        if len(pts) >= 2:
            x = np.array([p[0] for p in pts])
            y = np.array([p[1] for p in pts])
            xs.append(x - x.mean())
            ys.append(y - y.mean())
    if not xs:
        return None
    x, y = np.concatenate(xs), np.concatenate(ys)
    den = float(x @ x)
    return float(x @ y / den) if den > 0 else None


def stiff_limit(model: str | Model, connections: str = "*", directions=("x", "y"), stiffness=None,
                speed=None, method: str = "projector", variant: str | None = None, overrides=()) -> StiffLimit:
    """The chosen connection directions made stiffer and stiffer, against them rigid.

    Parameters
    ----------
    model : str or Model
    connections : str
        Pattern of connection names (``*`` matches any run of characters).
    directions : sequence of str
        Any of ``"x"``, ``"y"``, ``"yaw"``.
    stiffness : array_like
        Stiffnesses of the elastic system, N/m (N m/rad for yaw).
    speed : float or str, optional

    Returns
    -------
    StiffLimit
    """
    base = model if isinstance(model, Model) else load_model(model, variant=variant, overrides=overrides)
    names = [c.name for c in base.connections if fnmatch.fnmatchcase(c.name, connections)]
    if not names:
        raise RequestError(f"no connection matches {connections!r}; the model has "
                           + ", ".join(c.name for c in base.connections))
    dirs = list(directions)
    for d in dirs:
        if d not in ("x", "y", "yaw"):
            raise RequestError(f"unknown direction {d!r}; expected x, y or yaw")
    k = np.asarray(stiffness if stiffness is not None else np.geomspace(1e7, 1e12, 11), dtype=float).ravel()
    if k.size == 0 or np.any(~(k > 0)) or np.any(~np.isfinite(k)):
        raise RequestError("the stiffnesses must be positive finite numbers")
    by_name = {c.name: c for c in base.connections}
    rigid_on = [(f"connections.{n}.rigid", sorted(set(by_name[n].rigid) | set(dirs))) for n in names]
    rigid_off = [(f"connections.{n}.rigid", [d for d in by_name[n].rigid if d not in dirs]) for n in names]
    prior = list(overrides)
    cons_model = base.with_overrides(prior + rigid_on)
    v = resolve_speed(speed, base)
    constrained = modes(cons_model, speed=v, method=method)
    targets = _upper(constrained)
    elastic = []
    pairs = [LimitPair(constrained=t.eigenvalue, label=t.label, index=t.index, elastic=[], relative_distance=[],
                       mac=[], constrained_shape=t.shape) for t in targets]
    unmatched = []
    for kk in k:
        sets = prior + rigid_off + [(f"connections.{n}.stiffness.{d}", float(kk)) for n in names for d in dirs]
        res = modes(base.with_overrides(sets), speed=v, method=method)
        elastic.append(res)
        found = {a.index: (b, m, d) for a, b, m, d in pair_modes(constrained, res)}
        used = set()
        for pr in pairs:
            hit = found.get(pr.index)
            if hit is None:
                pr.elastic.append(None)
                pr.relative_distance.append(None)
                pr.mac.append(None)
                pr.shapes.append(None)
                continue
            b, m, d = hit
            used.add(b.index)
            pr.elastic.append(b.eigenvalue)
            pr.relative_distance.append(abs(b.eigenvalue - pr.constrained) / abs(pr.constrained))
            pr.mac.append(m)
            # normalise like the constrained shape: its largest component 1 at argument 0
            i0 = int(np.argmax(np.abs(pr.constrained_shape)))
            s = b.shape / b.shape[i0] if b.shape[i0] != 0 else b.shape
            pr.shapes.append(s)
        for b in _upper(res):
            if b.index not in used:
                unmatched.append({"stiffness": float(kk), "eigenvalue": [b.eigenvalue.real, b.eigenvalue.imag],
                                  "frequency_hz": b.frequency_hz, "label": b.label, "index": b.index})
    half = len(k) // 2
    upper = [LimitPair(p.constrained, p.label, p.index, p.elastic[half:], p.relative_distance[half:], p.mac[half:])
             for p in pairs]
    return StiffLimit(model=base, connections=names, directions=dirs, stiffness=k, speed=v,
                      constrained=constrained, elastic=elastic, pairs=pairs, unmatched=unmatched,
                      rate=_fit_rate(k, pairs), upper_rate=_fit_rate(k[half:], upper))
