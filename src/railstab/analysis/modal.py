"""Eigen-analysis at one speed: modes, their classification and the stability verdict.

Every eigenvalue of the method's state matrix is listed and classified as ``physical``,
``zero`` or ``spurious`` by the rule of :mod:`railstab.linear.stability` (the cluster of
zero and spurious eigenvalues *counted* from the matrices, never split across a complex
pair).  Where that cluster is ambiguous (round-off mixes a very small physical eigenvalue
into it, as with very stiff elements), the physical eigenvalues are those of the deflated
null-space system, which has no eigenvalue to classify, and so is the verdict; the doubt is
reported in :attr:`ModalAnalysis.notes` and as a warning.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import RailstabWarning, RequestError
from ..linear.eigen import normalise_shapes
from ..linear.formulation import Formulation, formulate
from ..linear.stability import MAX_EIGENVALUE, MIN_SPECTRUM, VERDICTS, classify, verdicts
from ..mechanics.assembly import assemble
from ..model import Model, load_model
from ..units import parse_speed
from .labels import coordinate_scales, dominant_coordinate_lists, mode_labels

__all__ = ["Mode", "ModalAnalysis", "modes", "analyse", "resolve_speed"]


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
        """The JSON record of one mode (docs/output.md, ``railstab modes --format json``)."""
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
    #: The eigenvalues of the deflated null-space system, where the verdict was taken from it.
    reference: np.ndarray | None = field(default=None, repr=False)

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
        when one is neutral (|Re p| <= NEUTRAL_TOL |p|), else ``"stable"``
        (:func:`railstab.linear.stability.verdicts`); taken from the deflated null-space system
        when the cluster was ambiguous (:attr:`reference`)."""
        phys = self.reference if self.reference is not None else np.array([m.eigenvalue for m in self.physical])
        return VERDICTS[int(verdicts(np.asarray(phys, dtype=complex).reshape(-1)))]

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
        """Mode shape of mode ``j`` (1-based, as in the tables) as {coordinate: complex amplitude}.

        Raises
        ------
        RequestError
            When ``j`` is not an integer from 1 to the number of modes.
        """
        return dict(zip(self.coordinates, self.mode(j).shape))

    def mode(self, j: int):
        """Mode ``j`` (1-based, as in the tables).

        Raises
        ------
        RequestError
            When ``j`` is not an integer from 1 to the number of modes (0 and negative indices are
            refused, never counted from the end).
        """
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 1 <= j <= len(self.modes):
            raise RequestError(f"mode index: expected an integer from 1 to {len(self.modes)} (1-based, as in the "
                               f"table), got {j!r}")
        return self.modes[int(j) - 1]

    def counts(self) -> dict[str, int]:
        out = {"physical": 0, "zero": 0, "spurious": 0}
        for m in self.modes:
            out[m.kind] += 1
        return out

    def __repr__(self) -> str:
        from ..display import model_title

        c = self.counts()
        worst = self.least_stable
        p = "" if worst is None else (f", least stable j={worst.index} p={worst.eigenvalue.real:.4g}"
                                      f"{'+-'[worst.eigenvalue.imag < 0]}{abs(worst.eigenvalue.imag):.4g}i 1/s")
        return (f"ModalAnalysis({model_title(self.model)!r}, V={self.speed:.4g} m/s, {self.verdict}, "
                f"{c['physical']} physical of {len(self.modes)} eigenvalues{p})")

    def _repr_html_(self) -> str:
        from ..display import html_table

        rows = [(m.index, f"{m.eigenvalue.real:.4g} {'+-'[m.eigenvalue.imag < 0]} {abs(m.eigenvalue.imag):.4g}i",
                 f"{m.frequency_hz:.4g}" if m.eigenvalue.imag else "—", f"{100 * m.damping_ratio:.2f}", m.label)
                for m in self.physical if m.eigenvalue.imag >= 0]
        return html_table(self.summary(), ("j", "p (1/s)", "f_d (Hz)", "ζ (%)", "mode"), rows)

    def to_frame(self):
        """A pandas DataFrame: one row per eigenvalue (j, re, im, frequency_hz, damping_ratio, kind, label)."""
        from ..display import frame

        return frame([{"j": m.index, "re": m.eigenvalue.real, "im": m.eigenvalue.imag, "frequency_hz": m.frequency_hz,
                       "damping_ratio": m.damping_ratio, "kind": m.kind, "label": m.label} for m in self.modes])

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
        """The JSON document of docs/output.md (```railstab modes --format json```)."""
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
            **({"static": self.static_loads()} if self.static_loads() else {}),
            "modes": [m.to_dict(self.coordinates) for m in self.modes],
        }

    def static_loads(self) -> dict | None:
        """The static equilibrium under the weights, when the model has weight: ``weight_n`` (N) and
        ``normal_forces_n`` (the wheel-rail normal forces of wheelsets with z and roll, N, by
        ``WHEELSET.left`` / ``.right``)."""
        st = getattr(self.formulation.matrices, "statics", None)
        if st is None:
            return None
        return {"weight_n": float(st.weight), "normal_forces_n": st.normal_forces()}

    def plot(self, ax=None, kinds=("physical",)):
        """Plot the eigenvalues in the complex plane (Im against Re), matplotlib.

        Returns
        -------
        matplotlib.figure.Figure
            The figure (of ``ax`` when given): every result's ``.plot()`` returns one.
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
        return ax.figure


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
    if w.size and formulation.moving_states > 0 and np.abs(w).max() < MIN_SPECTRUM:
        raise RequestError(f"every eigenvalue is below {MIN_SPECTRUM:g} 1/s at {speed:g} m/s (the largest "
                           f"{np.abs(w).max():.3g}): masses, inertias or stiffnesses of the model are out of any "
                           "physical range")
    gamma = formulation.coordinates_of(v)
    res = formulation.constraint_residual(gamma)
    cls = classify(w, res, formulation.spurious, formulation.physical_zeros)
    reference = None
    if cls.ambiguous:
        # the count cannot separate the cluster: the deflated system, with no eigenvalue to classify, decides
        deflated = formulation.deflate()
        reference = deflated.eigenvalues_at(speed)
        if deflated.cluster:   # zeros left by the deflation (semi-simple, well apart): counted out
            from ..linear.stability import cluster_mask

            inside, _ = cluster_mask(reference, deflated.cluster)
            reference = reference[~inside]
        cls = classify(w, res, formulation.spurious, formulation.physical_zeros, reference=reference)
    kinds, notes = cls.kinds, list(cls.notes)
    if formulation.states - formulation.cluster == 0:
        notes.append("the constraints leave no degree of freedom with motion: there is no physical mode")
    if formulation.zero_count_doubtful:
        notes.append("the count of zero eigenvalues is doubtful: the stiffness (or damping) matrix has a "
                     "singular value close to the rank tolerance; a very small physical eigenvalue may be "
                     "taken for zero (extreme stiffness ratios?)")
    for note in notes:
        warnings.warn(note, RailstabWarning, stacklevel=3)
    scales = coordinate_scales(model)
    order = _order(w, kinds)
    shapes = dict(zip(order, normalise_shapes(gamma.T[order])))
    physical = [i for i in order if kinds[i] == "physical"]
    if physical:
        both = np.array([shapes[i] for i in physical]).reshape(len(physical), -1)
        labels = dict(zip(physical, mode_labels(model, both, scales)))
        dominant = dict(zip(physical, dominant_coordinate_lists(model, both, scales)))
    out = []
    for j, i in enumerate(order, start=1):
        p = complex(w[i])
        shape = shapes[i]
        kind = kinds[i]
        if kind == "physical":
            label, dom = labels[i], dominant[i]
        elif kind == "zero":
            label, dom = "constant process (p = 0)", []
        else:
            label, dom = "constraint violation (spurious)", []
        mag = abs(p)
        out.append(Mode(index=j, eigenvalue=p, kind=kind, frequency_hz=abs(p.imag) / (2 * math.pi),
                        damping_ratio=(-p.real / mag) if mag > 0 else math.nan,
                        constraint_residual=float(res[i]), label=label, shape=shape, dominant=dom))
    return ModalAnalysis(model=model, speed=float(speed), method=formulation.method, formulation=formulation,
                         modes=out, notes=notes, reference=reference)


def resolve_speed(speed, model: Model) -> float:
    """A speed argument as m/s: a number (m/s), a string with units ("100 km/h"), or None for
    the model's own speed (any speed, 1 m/s, for a model without wheelsets, where it does not enter)."""
    if speed is None:
        speed = model.speed
    if speed is None:
        if not model.wheelsets:
            return 1.0
        raise RequestError(f"{model.source}: model.speed: no speed: give one (--speed) or set model.speed "
                           "in the file")
    return parse_speed(speed, "speed")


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
