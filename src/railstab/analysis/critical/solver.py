"""The critical speed of a model: its family of state matrices searched (:func:`search`) and labelled.

A model is searched as a stack of one system on the deflated null-space family (by default)
or on the projector's; a design study searches thousands of points with the same functions
(:mod:`railstab.study.evaluate`), so both give identical results at the same point.
"""

from __future__ import annotations

import numpy as np

from ...errors import RequestError
from ...linear.eigen import normalise_shapes
from ...linear.formulation import MAX_SPEED, MIN_SPEED, Formulation, formulate
from ...mechanics.assembly import assemble
from ...model import Model, load_model
from ...units import parse_speed
from ..labels import coordinate_scales, mode_labels
from .result import Crossing, CriticalSpeed, frequency_hz
from .engine import SearchSettings, SystemSearch, search

__all__ = ["CriticalSpeedSolver", "critical_speed", "check_range", "check_verify", "label_results"]


#: Smallest relative tolerance of a critical speed (below it the eigenvalues' round-off decides).
MIN_TOL = 1e-12


def check_range(vmin, vmax, tol) -> tuple[float, float]:
    """The speed range in m/s (strings with units accepted), checked with the tolerance.

    Raises
    ------
    RequestError
        For speeds that are not positive and finite, an empty range, a range outside
        MIN_SPEED to MAX_SPEED, or a tolerance outside (0, 0.1).
    """
    for name, v in (("vmin", vmin), ("vmax", vmax)):
        if isinstance(v, bool) or not isinstance(v, (str, int, float, np.integer, np.floating)) and not (
                isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "if"):
            raise RequestError(f"the speed range needs positive finite speeds (m/s, or strings with units); "
                               f"{name} = {v!r}")
    lo, hi = parse_speed(vmin if isinstance(vmin, str) else float(vmin), "vmin"), \
        parse_speed(vmax if isinstance(vmax, str) else float(vmax), "vmax")
    if not lo < hi:
        raise RequestError(f"the speed range is empty: {lo:g} m/s is not below {hi:g} m/s")
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.integer, np.floating)) or not MIN_TOL <= tol < 0.1:
        raise RequestError(f"the tolerance (--tol) must be from {MIN_TOL:g} to below 0.1 (relative), got {tol!r}"
                           + (": below that, round-off of the eigenvalues decides, not the search" if
                              isinstance(tol, (int, float)) and 0 < tol < MIN_TOL else ""))
    if lo < MIN_SPEED or hi > MAX_SPEED:
        raise RequestError(f"the speed range must lie within {MIN_SPEED:g} to {MAX_SPEED:g} m/s, "
                           f"got {lo:g} to {hi:g}")
    return float(lo), float(hi)


def check_verify(verify, what: str = "verify") -> None:
    """Refuse a verification setting that is neither a number of speeds (0 to 100000) nor "auto"."""
    if verify == "auto":
        return
    if isinstance(verify, bool) or not (isinstance(verify, int) and 0 <= verify <= 100_000):
        raise RequestError(f"{what}: expected 0 to 100000 speeds or 'auto', got {verify!r}")


def label_results(model: Model, family, results: list[SystemSearch], scales: np.ndarray, systems=None) -> list:
    """Labels and shapes of every crossing and unstable low-end eigenvalue of search results.

    Parameters
    ----------
    model : Model
        For the body groups of the labels.
    family
        The family searched (its ``shapes`` map eigenvectors to q).
    results : list of SystemSearch
        One per system of ``systems``.
    scales : ndarray (n,) or (len(results), n)
        :func:`railstab.analysis.labels.coordinate_scales`, shared or one row per result.
    systems : array of int, optional
        The family's systems the results belong to (default: 0, 1, ...).

    Returns
    -------
    list of (list of (label, shape) per crossing, list of (label, shape) per low-end eigenvalue)
    """
    systems = np.arange(len(results)) if systems is None else np.asarray(systems, dtype=int)
    vecs, evs, speeds, owner, where = [], [], [], [], []
    for t, (i, r) in enumerate(zip(systems, results)):
        for j, c in enumerate(r.crossings):
            vecs.append(c.vector), evs.append(c.sample_eigenvalue), speeds.append(c.sample_speed)
            owner.append(i), where.append((t, 0, j))
        for j, (p, v) in enumerate(r.unstable_at_low_end):
            vecs.append(v), evs.append(p), speeds.append(r.low_speed)
            owner.append(i), where.append((t, 1, j))
    rows = np.array([t for t, _, _ in where], dtype=int)
    out = [([None] * len(r.crossings), [None] * len(r.unstable_at_low_end)) for r in results]
    if not vecs:
        return out
    owner = np.array(owner)
    shapes = family.shapes(np.stack(vecs)[:, :, None], np.array(evs, dtype=complex)[:, None], np.array(speeds),
                           owner)[:, :, 0]
    shapes = normalise_shapes(shapes)
    sc = np.asarray(scales)
    labels = mode_labels(model, shapes, sc if sc.ndim == 1 else sc[rows])
    for (t, kind, j), label, shape in zip(where, labels, shapes):
        out[t][kind][j] = (label, shape)
    return out


def to_result(model: Model, method: str, vmin: float, vmax: float, tol: float, r: SystemSearch, labelled
              ) -> CriticalSpeed:
    """A :class:`CriticalSpeed` from one system's search result and its labels."""
    if r.status.startswith("error"):
        raise RequestError(r.status[len("error: "):])
    crossings = []
    for c, (label, shape) in zip(r.crossings, labelled[0]):
        crossings.append(Crossing(speed=c.speed, eigenvalue=c.eigenvalue, kind=c.kind, direction=c.direction,
                                  frequency_hz=frequency_hz(c.eigenvalue), label=label, derivative=c.derivative,
                                  shape=shape))
    critical = next((c for c in crossings if c.direction == "destabilising"), None) if r.status == "ok" else None
    low = [(p, label) for (p, _), (label, _) in zip(r.unstable_at_low_end, labelled[1])]
    notes = ["the count of zero eigenvalues was ambiguous at a sample (an eigenvalue near zero)"] \
        if r.doubtful else []
    return CriticalSpeed(model=model, speed_range=(vmin, vmax), method=method, tol=tol, status=r.status,
                         critical=critical, crossings=crossings, unstable_at_low_end=low, evaluations=r.evaluations,
                         verification=r.verification, notes=notes)


class CriticalSpeedSolver:
    """A model formulated once for many critical-speed searches.

    Parameters
    ----------
    model : Model or str
    method : {"nullspace", "projector"}
        ``nullspace`` searches the deflated null-space system (no eigenvalue to classify).
    variant : str, optional
        Applied when ``model`` is a file or name.
    overrides : iterable of (str, value)
        Applied when ``model`` is a file or name.

    Examples
    --------
    >>> solver = CriticalSpeedSolver("cooperrider")
    >>> [round(solver.solve(v0, 100.0).critical_speed, 2) for v0 in (10.0, 20.0)]
    [63.13, 63.13]
    """

    def __init__(self, model: Model | str, method: str = "nullspace", variant: str | None = None, overrides=()):
        if not isinstance(model, Model):
            model = load_model(model, variant=variant, overrides=overrides)
        self.model = model
        self.method = method
        self.formulation: Formulation = formulate(assemble(model), method, deflated=method == "nullspace")
        self._scales = None

    @classmethod
    def from_formulation(cls, model: Model, formulation: Formulation) -> "CriticalSpeedSolver":
        """A solver on a formulation already built (``formulate(assemble(model), method, ...)``), for
        timing the stages apart or searching a formulation made otherwise.

        Parameters
        ----------
        model : Model
            The model the formulation was made from (for the labels of the modes).
        formulation : Formulation
        """
        if not isinstance(model, Model) or not isinstance(formulation, Formulation):
            raise RequestError("from_formulation needs a Model and the Formulation made from it")
        if list(formulation.matrices.coordinates) != list(model.coordinates):
            raise RequestError("the formulation was not made from this model (its coordinates differ)")
        solver = cls.__new__(cls)
        solver.model, solver.method, solver.formulation, solver._scales = model, formulation.method, formulation, None
        return solver

    def solve(self, vmin, vmax, tol: float = 1e-6, all_crossings: bool = False, verify: int | str = 0
              ) -> CriticalSpeed:
        """The critical speed in [vmin, vmax] (m/s, or strings with units); see :func:`critical_speed`."""
        vmin, vmax = check_range(vmin, vmax, tol)
        check_verify(verify)
        self.formulation.require_motion("a critical-speed search", self.model.source)
        family = self.formulation.family
        r = search(family, vmin, vmax, SearchSettings(tol=tol, all_crossings=all_crossings, verify=verify))[0]
        if self._scales is None:
            self._scales = coordinate_scales(self.model)
        labelled = label_results(self.model, family, [r], self._scales)[0]
        res = to_result(self.model, self.method, vmin, vmax, tol, r, labelled)
        if res.status == "stable-in-range":
            res.margin_at_top = margin_at_top(self.formulation, vmax)
            res.notes.extend(res.margin_at_top.pop("notes"))
        return res


#: A margin at the top of the range is small when the least stable mode's damping ratio there is
#: below this (the 5 % of many operators' linear design criterion).
SMALL_MARGIN = 0.05


def margin_at_top(formulation, vmax: float) -> dict:
    """How close the motion came to losing stability at the top of a range searched without a
    crossing: max Re p of the physical eigenvalues at ``vmax`` (1/s), the damping ratio of that
    eigenvalue, and the trend d(max Re p)/dV there (1/s per m/s, by a 1 % step below), with a note
    when the margin is still shrinking (the trend positive; "small" too when that mode's damping is
    below :data:`SMALL_MARGIN`).  A margin that grows with the speed gets no note, however small:
    the least stable mode is then often a lightly damped structural mode that the speed does not
    destabilise (the wheelsets' longitudinal and spin modes of the bundled models)."""
    from ...linear.eigen import eigvals_stack
    from ...linear.stability import cluster_mask

    speeds = np.array([0.99 * vmax, vmax])
    w = eigvals_stack(formulation.state_matrices(speeds))
    phys = np.ones(w.shape, dtype=bool)
    if formulation.family.cluster:
        inside, _ = cluster_mask(w, formulation.family.cluster)
        phys = ~inside
    re = np.where(phys, w.real, -np.inf)
    k = np.argmax(re, axis=1)
    top = w[1, k[1]]
    trend = float((re[1, k[1]] - re[0, k[0]]) / (speeds[1] - speeds[0]))
    zeta = float(-top.real / abs(top)) if abs(top) > 0 else float("nan")
    notes = []
    if trend > 0:           # the margin shrinks at the top: the crossing may be just beyond
        small = " and small" if zeta < SMALL_MARGIN else ""
        notes.append(f"no crossing up to {vmax:.4g} m/s ({vmax * 3.6:.4g} km/h), but the margin is still shrinking{small} "
                     f"there: the largest Re p is rising ({top.real:.3g} 1/s, d/dV {trend:.3g} 1/s per m/s; the least "
                     f"stable mode's damping {100 * zeta:.3g} %): the critical speed may lie just above the range (a "
                     "wider --range shows it)")
    return {"speed": float(vmax), "max_real": float(top.real), "eigenvalue": [float(top.real), float(top.imag)],
            "damping_ratio": zeta, "trend": trend, "notes": notes}


def critical_speed(model: Model | str, vmin, vmax, tol: float = 1e-6,
                   method: str = "nullspace", all_crossings: bool = False, variant: str | None = None,
                   overrides=(), verify: int | str = 0) -> CriticalSpeed:
    """The lowest speed in [vmin, vmax] at which the motion loses stability.

    Parameters
    ----------
    model : Model or str
        A validated model or a model file / bundled model name.
    vmin, vmax : float or str
        The speed range, m/s or strings with units ("10 km/h"), 0 < vmin < vmax.
    tol : float
        Relative tolerance on the critical speed.
    method : {"nullspace", "projector"}
        Formulation used; the (deflated) null space is the cheaper one and has no eigenvalue
        to classify.
    all_crossings : bool
        Locate every crossing in the range (a second mode, re-stabilisation),
        not only the first loss of stability.
    variant : str, optional
        Applied when ``model`` is a file or name.
    overrides : iterable of (str, value)
        Applied when ``model`` is a file or name.
    verify : int or "auto"
        Also check max Re p on this many speeds (geometric grid, eigenvalues only) below the
        result, and restart from any instability found there: a guard against windows of
        instability too narrow or shallow for the Hermite dip test (they are rare).  ``"auto"``
        (the command line's default) takes a speed per eigen-analysis of the search (8 to
        200), so the check costs less than the search, whatever the model's size (``docs/performance.md``).  Counted in
        ``evaluations``.

    Returns
    -------
    CriticalSpeed

    Examples
    --------
    >>> from railstab import critical_speed
    >>> r = critical_speed("wheelset", 1.0, 100.0)
    >>> round(r.critical_speed, 3)
    90.508
    """
    return CriticalSpeedSolver(model, method, variant, overrides).solve(vmin, vmax, tol, all_crossings, verify)
