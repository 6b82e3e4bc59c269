"""The stiff limit: elastic connections made stiffer and stiffer, against the same model with them rigid.

Every physical mode of the constrained system is paired with its elastic counterpart at
each stiffness (relative eigenvalue distance, MAC; :func:`railstab.analysis.variants.pair_modes`),
the convergence rate is fitted (expected: distance ~ 1/stiffness), and the elastic modes with
no counterpart (those that break the constraints, whose frequencies grow like
sqrt(stiffness)) are listed: the paper's Fig. 2.
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import RequestError
from ..mechanics.kinematics import DIRECTIONS
from ..model import Model, load_model
from .modal import ModalAnalysis, modes, resolve_speed
from .variants import pair_modes, upper_modes

__all__ = ["LimitPair", "StiffLimit", "stiff_limit"]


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
        """The JSON document of ``railstab limit --format json`` (docs/output.md)."""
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

    def __repr__(self) -> str:
        from ..display import model_title

        rate = "" if self.rate is None else f", rate {self.rate:.3g}"
        return (f"StiffLimit({model_title(self.model)!r}, {len(self.connections)} connections, directions "
                f"{','.join(self.directions)}, {self.stiffness.size} stiffnesses {self.stiffness.min():.3g}-"
                f"{self.stiffness.max():.3g}, {len(self.pairs)} pairs{rate})")

    def _repr_html_(self) -> str:
        from ..display import html_table

        d = self.to_dict()
        rows = [(k, v) for k, v in d.items() if isinstance(v, (int, float, str)) or v is None]
        return html_table(repr(self), ("key", "value"), rows)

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
    distances at round-off level (< 1e-11) and pairs whose constrained eigenvalue is 0 are left out."""
    xs, ys = [], []
    for pr in pairs:
        if pr.constrained == 0:         # no relative distance to converge (the limit's eigenvalue is 0)
            continue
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
        Speed of the analysis, m/s or with a unit (default: the model's operating speed).
    method : {"projector", "nullspace"}
        Formulation of the constrained equations (see :func:`railstab.linear.formulation.formulate`).
    variant : str, optional
        A variant of the model file's ``[variants]`` (when ``model`` is a file or bundled name).
    overrides : iterable of (str, value)
        Key-path or parameter assignments applied after the variant (``"suspension.kx=1 MN/m"``).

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
        if d not in DIRECTIONS:
            raise RequestError(f"unknown direction {d!r}; expected one of {', '.join(DIRECTIONS)}")
    k = np.asarray(stiffness if stiffness is not None else np.geomspace(1e7, 1e12, 11), dtype=float).ravel()
    if k.size == 0 or np.any(~(k > 0)) or np.any(~np.isfinite(k)):
        raise RequestError("the stiffnesses must be positive finite numbers")
    by_name = {c.name: c for c in base.connections}
    for n in names:
        both = sorted(set(by_name[n].series) & set(dirs))
        if both:
            raise RequestError(f"connections[{n}] has a series spring-damper in {', '.join(both)}: its stiff limit is "
                               "not a rigid joint (the damper stays); choose --directions without it or other "
                               "--connections")
    rigid_on = [(f"connections.{n}.rigid", sorted(set(by_name[n].rigid) | set(dirs))) for n in names]
    rigid_off = [(f"connections.{n}.rigid", [d for d in by_name[n].rigid if d not in dirs]) for n in names]
    prior = list(overrides)
    cons_model = base.with_overrides(prior + rigid_on)
    v = resolve_speed(speed, base)
    constrained = modes(cons_model, speed=v, method=method)
    targets = upper_modes(constrained)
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
            # relative to the constrained eigenvalue; a constrained eigenvalue of exactly 0 (a motion the
            # rigid joints leave free) takes the elastic one's size instead
            size = abs(pr.constrained) or abs(b.eigenvalue)
            pr.relative_distance.append(abs(b.eigenvalue - pr.constrained) / size if size else 0.0)
            pr.mac.append(m)
            # normalise like the constrained shape: its largest component 1 at argument 0
            i0 = int(np.argmax(np.abs(pr.constrained_shape)))
            s = b.shape / b.shape[i0] if b.shape[i0] != 0 else b.shape
            pr.shapes.append(s)
        for b in upper_modes(res):
            if b.index not in used:
                unmatched.append({"stiffness": float(kk), "eigenvalue": [b.eigenvalue.real, b.eigenvalue.imag],
                                  "frequency_hz": b.frequency_hz, "label": b.label, "index": b.index})
    half = len(k) // 2
    upper = [LimitPair(p.constrained, p.label, p.index, p.elastic[half:], p.relative_distance[half:], p.mac[half:])
             for p in pairs]
    return StiffLimit(model=base, connections=names, directions=dirs, stiffness=k, speed=v,
                      constrained=constrained, elastic=elastic, pairs=pairs, unmatched=unmatched,
                      rate=_fit_rate(k, pairs), upper_rate=_fit_rate(k[half:], upper))
