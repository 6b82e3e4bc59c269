"""Eigen-analysis at one speed: modes, their classification and the stability verdict.

Classification of the eigenpairs (p, gamma) of the state matrix A:

``spurious``
    violates the constraints (L gamma != 0).  The projector's A has exactly
    2 rank L of them, a defective cluster at p = 0 (L q'' = 0 makes L q linear in
    time).  The null-space formulation has none.
``zero``
    a constant process (p = 0) that satisfies the constraints, e.g. a free
    wheelset spin; excluded from the criterion as in the paper.  Their number is
    what the null space knows: the algebraic multiplicity of 0 in the reduced
    system (:func:`railstab.formulation.zero_multiplicity`).
``physical``
    every other eigenpair; these alone decide stability.

Round-off perturbs the defective zero cluster to |p| of order sqrt(eps) ||A||
and mixes physical zero modes with constraint modes inside it, so single
eigenvectors there cannot be trusted.  The rule is therefore by count: the
2 rank L + (physical zeros) eigenvalues of smallest modulus form the cluster;
inside it the ones with the smallest constraint residual
||L gamma|| / (||L|| ||gamma||) are ``zero`` and the rest ``spurious``.  Two
checks guard the rule, each reported as a warning, never silently:
the cluster must be separated from the physical eigenvalues (:data:`CLUSTER_GAP`)
and every physical eigenvector must satisfy the constraints to
:data:`RESIDUAL_TOL`.

Verdict (the paper's): stable when every physical eigenvalue has Re p < 0.
An eigenvalue with |Re p| <= :data:`NEUTRAL_TOL` |p| is neutral (round-off
cannot tell its sign); a neutral mode makes the verdict ``marginal``, which is
not ``stable``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..mechanics.assembly import assemble
from ..errors import RailstabWarning, RequestError
from ..linear.formulation import Formulation, formulate
from .labels import coordinate_scales, dominant_coordinates, mode_labels
from ..model import Model, load_model

__all__ = [
    "Mode",
    "ModalAnalysis",
    "modes",
    "analyse",
    "classify",
    "normalise_shape",
    "RESIDUAL_TOL",
    "CLUSTER_GAP",
    "NEUTRAL_TOL",
]

#: Largest constraint residual ||L gamma|| / (||L|| ||gamma||) accepted for a physical mode.
RESIDUAL_TOL = 1e-5
#: The zero cluster must be smaller in modulus than this fraction of the smallest physical eigenvalue.
CLUSTER_GAP = 1e-2
#: |Re p| <= NEUTRAL_TOL |p| counts as neutral (neither stable nor unstable).
NEUTRAL_TOL = 1e-9
#: Larger eigenvalues (1/s) mean values out of any physical range (refused, not reported).
MAX_EIGENVALUE = 1e10


@dataclass
class Mode:
    """One eigenpair of the state matrix.

    Attributes
    ----------
    index : int
        j, 1-based, in the order of :attr:`ModalAnalysis.modes`.
    eigenvalue : complex
        p_j, 1/s.
    kind : str
        ``"physical"``, ``"zero"`` or ``"spurious"``.
    frequency_hz : float
        |Im p| / (2 pi).
    damping_ratio : float
        -Re p / |p| (nan for p = 0).
    constraint_residual : float
        ||L gamma|| / (||L|| ||gamma||).
    label : str
    shape : ndarray of complex
        gamma, the position part of the eigenvector, normalised so that its
        largest component is 1 at argument 0 (the paper's Table 3).
    dominant : list of str
        Coordinates that carry the mode.
    """

    index: int
    eigenvalue: complex
    kind: str
    frequency_hz: float
    damping_ratio: float
    constraint_residual: float
    label: str
    shape: np.ndarray = field(repr=False)
    dominant: list[str] = field(default_factory=list)

    @property
    def is_oscillatory(self) -> bool:
        return self.eigenvalue.imag != 0.0

    def to_dict(self, coordinates: list[str]) -> dict:
        """The JSON record of CONTRACT.md."""
        return {
            "index": self.index,
            "eigenvalue": [float(self.eigenvalue.real), float(self.eigenvalue.imag)],
            "kind": self.kind,
            "frequency_hz": _num(self.frequency_hz),
            "damping_ratio": _num(self.damping_ratio),
            "constraint_residual": float(self.constraint_residual),
            "label": self.label,
            "dominant": list(self.dominant),
            "shape": {c: [float(abs(g)), float(np.angle(g)) if abs(g) > 0 else 0.0]
                      for c, g in zip(coordinates, self.shape)},
        }


def _num(x: float):
    return None if x is None or not math.isfinite(x) else float(x)


def normalise_shape(gamma: np.ndarray) -> np.ndarray:
    """Scale gamma so that its largest component has modulus 1 and argument 0."""
    k = int(np.argmax(np.abs(gamma)))
    g = gamma[k]
    if g == 0:
        return gamma.astype(complex)
    out = gamma / g
    out[np.abs(out) < 1e-12] = 0.0
    return out


def classify(eigenvalues: np.ndarray, residuals: np.ndarray, spurious: int, zeros: int):
    """Kinds of eigenpairs by the count rule of this module.

    Parameters
    ----------
    eigenvalues : ndarray of complex
    residuals : ndarray
        Constraint residual of each eigenvector.
    spurious : int
        2 rank L for the projector, 0 for the null space.
    zeros : int
        Number of physical zero eigenvalues.

    Returns
    -------
    kinds : list of str
    notes : list of str
        Doubts to report (cluster not separated, physical mode off the constraints).
    """
    m = len(eigenvalues)
    cluster = spurious + zeros
    if cluster > m:
        raise RequestError("more zero and constraint modes than eigenvalues: the model is degenerate")
    order = np.argsort(np.abs(eigenvalues), kind="stable")
    inside, outside = order[:cluster], order[cluster:]
    kinds = ["physical"] * m
    by_res = inside[np.argsort(residuals[inside], kind="stable")]
    for i in by_res[:zeros]:
        kinds[i] = "zero"
    for i in by_res[zeros:]:
        kinds[i] = "spurious"
    notes = []
    if cluster and len(outside):
        big = np.abs(eigenvalues[inside]).max()
        small = np.abs(eigenvalues[outside]).min()
        if big > CLUSTER_GAP * small:
            notes.append(
                f"the zero cluster (|p| up to {big:.3g} 1/s) is not well separated from the physical "
                f"eigenvalues (smallest |p| = {small:.3g} 1/s): a physical eigenvalue is near zero")
    if len(outside):
        worst = residuals[outside].max()
        if worst > RESIDUAL_TOL:
            notes.append(f"a physical mode violates the constraints (residual {worst:.3g} > {RESIDUAL_TOL:g})")
    return kinds, notes


@dataclass
class ModalAnalysis:
    """Result of an eigen-analysis at one speed.

    Attributes
    ----------
    model : Model
    speed : float
        m/s.
    method : str
    formulation : Formulation
    modes : list of Mode
        Every eigenvalue of the state matrix: physical modes by increasing |p|
        (a complex pair together, positive imaginary part first), then zero,
        then spurious.
    notes : list of str
        Doubts about the classification (also issued as warnings).
    """

    model: Model
    speed: float
    method: str
    formulation: Formulation
    modes: list[Mode]
    notes: list[str] = field(default_factory=list)

    @property
    def coordinates(self) -> list[str]:
        return self.model.coordinates

    @property
    def eigenvalues(self) -> np.ndarray:
        """All eigenvalues, in the order of :attr:`modes` (1/s)."""
        return np.array([m.eigenvalue for m in self.modes])

    @property
    def physical(self) -> list[Mode]:
        return [m for m in self.modes if m.kind == "physical"]

    @property
    def least_stable(self) -> Mode | None:
        """The physical mode with the largest real part."""
        phys = self.physical
        return max(phys, key=lambda m: (m.eigenvalue.real, m.eigenvalue.imag)) if phys else None

    @property
    def margin(self) -> float | None:
        """-max Re p over the physical modes (1/s): positive when stable."""
        m = self.least_stable
        return None if m is None else -float(m.eigenvalue.real)

    @property
    def verdict(self) -> str:
        """``"unstable"`` when a physical eigenvalue has Re p > NEUTRAL_TOL |p|, else ``"marginal"``
        when one is neutral (|Re p| <= NEUTRAL_TOL |p|), else ``"stable"``."""
        phys = np.array([m.eigenvalue for m in self.physical])
        if phys.size == 0:
            return "stable"
        band = NEUTRAL_TOL * np.abs(phys)
        if np.any(phys.real > band):
            return "unstable"
        if np.any(phys.real >= -band):
            return "marginal"
        return "stable"

    @property
    def least_damped(self) -> Mode | None:
        """The oscillatory physical mode with the smallest damping ratio."""
        osc = [m for m in self.physical if m.eigenvalue.imag > 0]
        return min(osc, key=lambda m: m.damping_ratio) if osc else None

    @property
    def stable(self) -> bool:
        """True when every physical eigenvalue has a negative real part."""
        return self.verdict == "stable"

    def shape(self, j: int) -> dict[str, complex]:
        """Mode shape of mode ``j`` (1-based) as {coordinate: complex amplitude}."""
        return dict(zip(self.coordinates, self.modes[j - 1].shape))

    def counts(self) -> dict[str, int]:
        out = {"physical": 0, "zero": 0, "spurious": 0}
        for m in self.modes:
            out[m.kind] += 1
        return out

    def summary(self) -> str:
        """One-line verdict."""
        worst = self.least_stable
        v = self.speed
        head = f"{self.model.name}" + (f" [{self.model.variant}]" if self.model.variant else "")
        head += f" at {v:.4g} m/s ({v * 3.6:.4g} km/h): {self.verdict.upper()}"
        if worst is None:
            return head + " (no physical modes)"
        p = worst.eigenvalue
        hz = f"{worst.frequency_hz:.4g} Hz" if p.imag else "aperiodic"
        return (head + f"; least stable mode j = {worst.index}: p = {p.real:.4g} {'+-'[p.imag < 0]} "
                f"{abs(p.imag):.4g}i 1/s, {hz}, {worst.label}")

    def to_dict(self) -> dict:
        """The JSON document of CONTRACT.md (``railstab modes --format json``)."""
        f = self.formulation
        worst = self.least_stable
        return {
            "model": self.model.name,
            "variant": self.model.variant,
            "speed": float(self.speed),
            "method": self.method,
            "stable": self.stable,
            "verdict": self.verdict,
            "margin": self.margin,
            "least_stable": None if worst is None else worst.index,
            "coordinates": list(self.coordinates),
            "constraints": {"rows": int(f.matrices.constraints.shape[0]), "rank": int(f.rank),
                            "dropped": list(f.dropped_constraints)},
            "counts": self.counts(),
            "notes": list(self.notes),
            "modes": [m.to_dict(self.coordinates) for m in self.modes],
        }

    def plot(self, ax=None, kinds=("physical",)):
        """Plot the eigenvalues in the complex plane (Im against Re), matplotlib.

        Returns
        -------
        matplotlib.axes.Axes
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 4.5))
        style = {"physical": ("o", "C0"), "zero": ("s", "0.5"), "spurious": ("x", "C3")}
        for kind in kinds:
            ev = np.array([m.eigenvalue for m in self.modes if m.kind == kind])
            if ev.size:
                mk, col = style[kind]
                ax.plot(ev.real, ev.imag, mk, color=col, label=f"{kind} ({ev.size})", linestyle="none")
        bad = [m for m in self.physical if m.eigenvalue.real > 0]
        for m in bad:
            ax.plot([m.eigenvalue.real], [m.eigenvalue.imag], "o", ms=11, mfc="none", mec="C3", mew=2)
            if m.eigenvalue.imag >= 0:
                ax.annotate(f"{m.index}: {m.label}", (m.eigenvalue.real, m.eigenvalue.imag), fontsize=8,
                            textcoords="offset points", xytext=(6, 6), color="C3")
        if self.physical and min(m.eigenvalue.real for m in self.physical) < -200.0:
            ax.set_xscale("symlog", linthresh=10.0)   # fast real modes would squash the interesting ones
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("Re p (1/s)")
        ax.set_ylabel("Im p (1/s)")
        ax.set_title(self.summary().split(";")[0], fontsize=9)
        omitted = [k for k in ("zero", "spurious") if k not in kinds and self.counts()[k]]
        ax.legend(title=("not shown: " + ", ".join(f"{self.counts()[k]} {k}" for k in omitted)) if omitted
                  else None, fontsize=8, title_fontsize=8)
        return ax


def _order(eigenvalues: np.ndarray, kinds: list[str]) -> list[int]:
    rank = {"physical": 0, "zero": 1, "spurious": 2}
    return sorted(range(len(eigenvalues)), key=lambda i: (
        rank[kinds[i]], round(abs(eigenvalues[i]), 9), -eigenvalues[i].real, -eigenvalues[i].imag))


def analyse(formulation: Formulation, model: Model, speed: float) -> ModalAnalysis:
    """Eigen-analysis of a formulated model at ``speed`` (m/s)."""
    a = formulation.state_matrix(speed)
    if not np.all(np.isfinite(a)):
        raise RequestError(f"the state matrix overflows at {speed:g} m/s: values of the model are out of range")
    try:
        w, v = np.linalg.eig(a)
    except np.linalg.LinAlgError as exc:  # pragma: no cover - QR did not converge
        raise RequestError(f"the eigenvalue computation failed at {speed:g} m/s: {exc}") from None
    if np.abs(w).max(initial=0.0) > MAX_EIGENVALUE:
        raise RequestError(f"eigenvalues up to {np.abs(w).max():.3g} 1/s at {speed:g} m/s: masses, stiffnesses "
                           f"or dimensions of the model are out of any physical range (a railway vehicle's "
                           f"are below {MAX_EIGENVALUE:g} 1/s)")
    gamma = formulation.coordinates_of(v)
    res = formulation.constraint_residual(gamma)
    spurious = 2 * formulation.rank if formulation.method == "projector" else 0
    kinds, notes = classify(w, res, spurious, formulation.physical_zeros)
    if formulation.states - spurious - formulation.physical_zeros == 0:
        notes.append("the constraints leave no degree of freedom with motion: there is no physical mode")
    if formulation.zero_count_doubtful:
        notes.append("the count of zero eigenvalues is doubtful: the stiffness (or damping) matrix has a "
                     "singular value close to the rank tolerance; a very small physical eigenvalue may be "
                     "taken for zero (extreme stiffness ratios?)")
    for note in notes:
        warnings.warn(note, RailstabWarning, stacklevel=3)
    scales = coordinate_scales(model)
    order = _order(w, kinds)
    shapes = {i: normalise_shape(gamma[:, i]) for i in order}
    physical = [i for i in order if kinds[i] == "physical"]
    labels = dict(zip(physical, mode_labels(model, np.array([shapes[i] for i in physical]).reshape(
        len(physical), -1), scales))) if physical else {}
    out = []
    for j, i in enumerate(order, start=1):
        p = complex(w[i])
        shape = shapes[i]
        kind = kinds[i]
        if kind == "physical":
            label = labels[i]
            dom = dominant_coordinates(model, shape, scales)
        elif kind == "zero":
            label, dom = "constant process (p = 0)", []
        else:
            label, dom = "constraint violation (spurious)", []
        mag = abs(p)
        out.append(Mode(index=j, eigenvalue=p, kind=kind, frequency_hz=abs(p.imag) / (2 * math.pi),
                        damping_ratio=(-p.real / mag) if mag > 0 else math.nan,
                        constraint_residual=float(res[i]), label=label, shape=shape, dominant=dom))
    return ModalAnalysis(model=model, speed=float(speed), method=formulation.method, formulation=formulation,
                         modes=out, notes=notes)


def resolve_speed(speed, model: Model) -> float:
    """A speed argument as m/s: a number (m/s), a string with units ("100 km/h"), or None for
    the model's own speed (any speed, 1 m/s, for a model without wheelsets, where it does not enter)."""
    from ..units import to_si

    if speed is None:
        speed = model.speed
    if speed is None:
        if not model.wheelsets:
            return 1.0
        raise RequestError(f"{model.source}: model.speed: no speed: give one (--speed) or set model.speed "
                           "in the file")
    if isinstance(speed, str):
        from ..errors import ModelError

        try:
            speed = to_si(speed, "speed")
        except ModelError as exc:
            raise RequestError(f"speed: {exc.message}") from None
    if isinstance(speed, bool) or not (isinstance(speed, (int, float, np.floating)) and math.isfinite(speed)
                                       and speed > 0):
        raise RequestError(f"the speed must be a positive number of m/s, got {speed!r}")
    return float(speed)


def modes(model: Model | str, speed: float | None = None, method: str = "projector",
          variant: str | None = None, overrides=()) -> ModalAnalysis:
    """Eigenvalues, mode shapes and the stability verdict of a model at one speed.

    Parameters
    ----------
    model : Model or str
        A validated model, or a model file / bundled model name.
    speed : float or str, optional
        m/s, or a string with units (``"100 km/h"``); default the model's ``speed``.
    method : {"projector", "nullspace"}
    variant : str, optional
        Applied when ``model`` is a file or name.
    overrides : iterable of (str, value)
        Applied when ``model`` is a file or name.

    Returns
    -------
    ModalAnalysis

    Examples
    --------
    >>> from railstab import modes
    >>> result = modes("paper-18-100", variant="SAJ")
    >>> result.counts()["spurious"]
    16
    """
    if not isinstance(model, Model):
        model = load_model(model, variant=variant, overrides=overrides)
    speed = resolve_speed(speed, model)
    sm = assemble(model)
    f = formulate(sm, method)
    return analyse(f, model, float(speed))
