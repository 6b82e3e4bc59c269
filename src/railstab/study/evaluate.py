"""What a study computes at its points: evaluators, each with its record columns.

An evaluator computes one record per point.  Points are taken together where the study's
names allow it (:class:`~railstab.study.parametric.ParametricSystem`: the matrices of every
point summed at once), formulated with the stacked functions of
:mod:`railstab.linear.formulation` (zero structure and deflation, grouped by structure) and
analysed as stacks; a point the fast path cannot take (a value the model's validation might
refuse, a different rank of L) is computed on the model rebuilt at that point, with the same
functions.  Either way a point's record is exactly the one-model API's at that point:
``critical_speed(model)`` for :class:`CriticalSpeeds`.

* :class:`CriticalSpeeds` -- the critical speed in a speed range (``critical_speed``,
  ``frequency_hz``, ``label``, ``status``);
* :class:`LeastDamping` -- the least damping ratio of the oscillatory physical modes at one
  speed (``damping_ratio``, ``frequency_hz``, ``label``, ``status``);
* :class:`DampingCriterion` -- the speed below which every physical mode keeps a damping ratio
  (:func:`railstab.analysis.damping.damping_limit`: ``damping_limit_speed``,
  ``least_damping``, ``frequency_hz``, ``label``, ``status``);
* :class:`NonlinearCriticalSpeeds` -- the nonlinear critical speed v1 by a method of
  :func:`railstab.analysis.bifurcation.bifurcation` (``nonlinear_critical_speed``,
  ``linear_critical_speed``, ``fold_speed``, ``fold_amplitude``, ``frequency_hz``, ``hopf_kind``,
  ``label``, ``status``): seconds to minutes a point, the rebuilt model at every point (no fast
  path), which is where a study's worker processes or Dask cluster pay.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..analysis.critical import CriticalSpeedSolver, SearchSettings, check_range, search
from ..analysis.critical.solver import check_verify, label_results
from ..analysis.labels import coordinate_scales, mode_labels
from ..errors import RailstabError
from ..linear.eigen import eig_stack, normalise_shapes
from ..linear.formulation import deflate_stack, null_basis, reduce_stack, split_constraints, zero_structure
from ..linear.stability import cluster_mask, is_hopf
from ..mechanics.assembly import assemble
from ..linear.formulation import formulate
from ..model import Model
from ..units import parse_speed
from .parametric import NotParametric, ParametricSystem

__all__ = ["Evaluator", "CriticalSpeeds", "LeastDamping", "DampingCriterion", "NonlinearCriticalSpeeds", "deflated_points", "parametric_system", "path_note"]

_SYSTEMS: dict = {}


def parametric_system(base: Model, names) -> tuple[ParametricSystem | None, str | None]:
    """(the study's :class:`ParametricSystem`, None), or (None, why not) when its names set
    something no element has (then every point is rebuilt); remembered for the base model."""
    key = (id(base), tuple(names))
    hit = _SYSTEMS.get(key)
    if hit is None or hit[0] is not base:
        try:
            hit = (base, ParametricSystem(base, names), None)
        except NotParametric as exc:
            hit = (base, None, str(exc))
        _SYSTEMS.clear()
        _SYSTEMS[key] = hit
    return hit[1], hit[2]


def path_note(base: Model, names, fast: bool) -> str:
    """How a study's points are computed, in words."""
    if not fast:
        return "model rebuilt at every point (fast=False)"
    system, why = parametric_system(base, names)
    if system is None:
        return f"model rebuilt at every point: {why}"
    return "parametric fast path (points the model might refuse are rebuilt)"


def deflated_points(system: ParametricSystem, points: np.ndarray):
    """The deflated null-space families of many points, grouped by their zero structure.

    Returns
    -------
    groups : list of (ndarray of point indices, DeflatedGroup)
    ok : ndarray of bool (P,)
        The points computed here (the others are left to the model rebuilt at the point).
    rebuilds : list
        Per point its :class:`~railstab.study.parametric.Rebuild` (or None).
    """
    st = system.matrices(points)
    ok = st.valid.copy()
    idx = np.flatnonzero(ok)
    mats = st.matrices
    if not idx.size:
        return [], ok, st.rebuilds
    # the null-space basis: shared, or per point when rigid connections move (the same rank needed)
    if st.constraints.ndim == 2:
        kept, _, _ = split_constraints(st.constraints, system.constraint_names, warn=False)
        basis = null_basis(kept, system.n)
    else:
        ref = split_constraints(system.constraints, system.constraint_names, warn=False)[0].shape[0]
        bases = {}
        per = np.zeros((idx.size, system.n, system.n - ref))
        for t, p in enumerate(idx):
            key = st.constraints[p].tobytes()
            if key not in bases:
                kept, _, _ = split_constraints(st.constraints[p], system.constraint_names, warn=False)
                bases[key] = null_basis(kept, system.n) if kept.shape[0] == ref else None
            if bases[key] is None:
                ok[p] = False
            else:
                per[t] = bases[key]
        keep = ok[idx]
        idx, basis = idx[keep], per[keep]
        if not idx.size:
            return [], ok, st.rebuilds
    sub = lambda m: mats[m][idx]  # noqa: E731
    red = [reduce_stack(basis, x) for x in (sub("mass"), sub("damping"), sub("creep_damping"),
                                            sub("stiffness") + sub("creep_stiffness"))]
    diag_ok = np.all(np.diagonal(sub("mass"), axis1=1, axis2=2) > 0, axis=1)
    zs = zero_structure(*red, valid=diag_ok)
    groups = []
    for g in deflate_stack(*red, basis=basis, structure=zs):
        fam = g.family
        good = np.all(np.isfinite(fam.constant), axis=(1, 2)) & np.all(np.isfinite(fam.inverse_speed), axis=(1, 2))
        if not good.all():
            keep = np.flatnonzero(good)
            g.family = fam.take(keep)
            g.systems = g.systems[keep]
            g.doubtful = g.doubtful[keep]
        groups.append((idx[g.systems], g))
    ok[idx] = False
    for pts, _ in groups:
        ok[pts] = True
    return groups, ok, st.rebuilds


@dataclass
class Evaluator:
    """What a study computes at a point (the base class of the evaluators).

    Subclasses set :attr:`columns` (the record's fields after the parameters: floats in
    :attr:`floats`, the rest texts) and implement :meth:`fast` (many points of a parametric
    system at once: a record per point, None where a point is left to :meth:`one`) and
    :meth:`one` (a record of one rebuilt model; errors of the request become its ``status``).
    """

    columns: ClassVar[tuple] = ("status",)
    floats: ClassVar[tuple] = ()

    def fingerprint(self) -> list:
        """The settings that fix the results (for resuming a study)."""
        return [type(self).__name__]

    def check(self) -> None:
        """Refuse settings that cannot be served (RequestError)."""

    def check_model(self, base: Model) -> None:
        """Refuse a base model the study cannot analyse (ModelError): one whose constraints leave
        no motion."""
        from ..linear.formulation import formulate
        from ..mechanics.assembly import assemble

        formulate(assemble(base), "nullspace").require_motion("a study", base.source)

    def empty(self) -> dict:
        return {c: (None if c in self.floats else "") for c in self.columns}

    def fast(self, base: Model, system: ParametricSystem, points: np.ndarray) -> list:
        return [None] * len(points)

    def one(self, model: Model) -> dict:
        raise NotImplementedError

    def evaluate(self, base: Model, names, points, use_fast: bool = True) -> list[dict]:
        """One record per point: the parameter values and :attr:`columns`; ``_fast`` (True) where the
        point was computed on the fast path."""
        points = np.asarray(points, dtype=float).reshape(len(points), len(names))
        quick: list = [None] * len(points)
        if use_fast and len(points):
            system, _ = parametric_system(base, names)
            if system is not None:
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        quick = self.fast(base, system, points)
                except Exception:  # noqa: BLE001 - the rebuilt model computes (and reports) them
                    quick = [None] * len(points)
        out = []
        for k, values in enumerate(points):
            rec = {name: float(v) for name, v in zip(names, values)}
            if quick[k] is not None:
                rec.update(quick[k])
                rec["_fast"] = True      # counted by the runner, not written
                out.append(rec)
                continue
            rec.update(self.empty())
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    model = base.with_overrides([(n, float(v)) for n, v in zip(names, values)])
                    rec.update(self.one(model))
            except RailstabError as exc:
                rec["status"] = f"error: {exc}"
            except Exception as exc:  # noqa: BLE001 - one bad point never stops a study
                rec["status"] = f"error: internal: {type(exc).__name__}: {exc}"
            out.append(rec)
        return out


@dataclass
class CriticalSpeeds(Evaluator):
    """The critical speed in [vmin, vmax] at every point (:func:`railstab.critical_speed`).

    Parameters
    ----------
    vmin, vmax : float
        m/s.
    tol : float
        Relative tolerance on the critical speed.
    verify : int or "auto"
        Speeds of the eigenvalue-only check below each result.
    """

    vmin: float = 1.0
    vmax: float = 100.0
    tol: float = 1e-6
    verify: int | str = 0

    columns = ("critical_speed", "frequency_hz", "label", "status")
    floats = ("critical_speed", "frequency_hz")

    def check(self) -> None:
        check_verify(self.verify, "--verify")
        self.vmin, self.vmax = check_range(self.vmin, self.vmax, self.tol)
        self.tol = float(self.tol)

    def fingerprint(self) -> list:
        return ["critical_speed", self.vmin, self.vmax, self.tol, self.verify]

    def _record(self, r, labelled) -> dict:
        rec = self.empty()
        rec["status"] = r.status
        if r.status == "ok":
            c = r.critical
            label, _ = labelled[0][r.crossings.index(c)]
            rec.update(critical_speed=c.speed, frequency_hz=abs(c.eigenvalue.imag) / (2 * math.pi), label=label)
        elif r.status == "unstable-at-low-end":
            p = r.unstable_at_low_end[0][0]
            rec.update(frequency_hz=abs(p.imag) / (2 * math.pi), label=labelled[1][0][0])
        return rec

    def fast(self, base, system, points) -> list:
        out: list = [None] * len(points)
        groups, ok, rebuilds = deflated_points(system, points)
        settings = SearchSettings(tol=self.tol, verify=self.verify)
        for pts, g in groups:
            results = search(g.family, self.vmin, self.vmax, settings)
            need = [t for t, r in enumerate(results) if r.crossings or r.unstable_at_low_end]
            labelled = {}
            if need:
                scales = system.coordinate_scales(points[pts[need]], [rebuilds[pts[t]] for t in need])
                labelled = dict(zip(need, label_results(base, g.family, [results[t] for t in need], scales,
                                                        systems=need)))
            for t, (p, r) in enumerate(zip(pts, results)):
                if r.status.startswith("error"):
                    continue     # the rebuilt model reports it in its own words
                out[p] = self._record(r, labelled.get(t, ([], [])))
        return out

    def one(self, model) -> dict:
        res = CriticalSpeedSolver(model).solve(self.vmin, self.vmax, tol=self.tol, verify=self.verify)
        rec = self.empty()
        rec["status"] = res.status
        if res.critical is not None:
            rec.update(critical_speed=res.critical.speed, frequency_hz=res.critical.frequency_hz,
                       label=res.critical.label)
        elif res.unstable_at_low_end:
            p, label = res.unstable_at_low_end[0]
            rec.update(frequency_hz=abs(p.imag) / (2 * math.pi), label=label)
        return rec


@dataclass
class LeastDamping(Evaluator):
    """The least damping ratio -Re p / |p| of the oscillatory physical modes at one speed.

    Parameters
    ----------
    speed : float or str
        m/s, or with units.
    """

    speed: float = 27.7778

    columns = ("damping_ratio", "frequency_hz", "label", "status")
    floats = ("damping_ratio", "frequency_hz")

    def check(self) -> None:
        self.speed = parse_speed(self.speed, "--speed")

    def fingerprint(self) -> list:
        return ["least_damping", self.speed]

    def _records(self, model, family, scales, systems=None) -> list[dict]:
        k = family.systems
        idx = np.arange(k)
        v = np.full(k, self.speed)
        w, vr, _ = eig_stack(family.state_matrices(v, idx), left=False)
        phys = np.ones(w.shape, dtype=bool)
        if family.cluster:
            inside, _ = cluster_mask(w, family.cluster)
            phys = ~inside
        osc = phys & is_hopf(w) & (w.imag > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            zeta = np.where(osc, -w.real / np.abs(w), np.inf)
        j = np.argmin(zeta, axis=1)
        has = np.isfinite(zeta[idx, j])
        recs = [dict(self.empty(), status="ok") for _ in range(k)]
        sel = np.flatnonzero(has)
        if sel.size:
            vec = vr[sel, :, j[sel]][:, :, None]
            shapes = family.shapes(vec, w[sel, j[sel]][:, None], v[sel], sel)[:, :, 0]
            shapes = normalise_shapes(shapes)
            sc = np.asarray(scales)
            labels = mode_labels(model, shapes, sc if sc.ndim == 1 else sc[sel])
            for t, i in enumerate(sel):
                p = w[i, j[i]]
                recs[i].update(damping_ratio=float(zeta[i, j[i]]), frequency_hz=abs(p.imag) / (2 * math.pi),
                               label=labels[t])
        for i in np.flatnonzero(~has):
            recs[i]["status"] = "no oscillatory mode"
        return recs

    def fast(self, base, system, points) -> list:
        out: list = [None] * len(points)
        groups, ok, rebuilds = deflated_points(system, points)
        for pts, g in groups:
            scales = system.coordinate_scales(points[pts], [rebuilds[p] for p in pts])
            for p, rec in zip(pts, self._records(base, g.family, scales)):
                out[p] = rec
        return out

    def one(self, model) -> dict:
        form = formulate(assemble(model), "nullspace", deflated=True)
        return self._records(model, form.family, coordinate_scales(model))[0]


@dataclass
class NonlinearCriticalSpeeds(Evaluator):
    """The nonlinear critical speed v1 in [vmin, vmax] at every point
    (:func:`railstab.analysis.bifurcation.bifurcation` with one method).

    Parameters
    ----------
    vmin, vmax : float
        m/s.
    method : {"continuation", "brute-force", "ramp", "quasi-linear"}
    coordinate : str, optional
        The amplitude's coordinate (default: the first wheelset's y).
    max_amplitude : float
        The continuation stops beyond this peak, m.
    brute_step, disturbance, ramp_rate : float
        Brute force's speed step (m/s), the initial displacement of brute force and ramps (m), the
        ramp's deceleration (m/s^2).

    Notes
    -----
    ``status``: ``ok`` (v1 found), ``stable-in-range`` and ``unstable-at-low-end`` (the linear
    analysis', no Hopf point to start from), ``no orbit`` (a Hopf point but no estimate: the
    method's note follows), or the error.  ``fold_speed`` and ``fold_amplitude`` are the lowest
    fold of the continued branch (m/s, m; empty for the other methods or a branch without one).
    """

    vmin: float = 1.0
    vmax: float = 100.0
    method: str = "continuation"
    coordinate: str | None = None
    max_amplitude: float = 0.02
    brute_step: float = 1.0
    disturbance: float = 0.006
    ramp_rate: float = 0.5

    columns = ("nonlinear_critical_speed", "linear_critical_speed", "fold_speed", "fold_amplitude", "frequency_hz",
               "hopf_kind", "label", "status")
    floats = ("nonlinear_critical_speed", "linear_critical_speed", "fold_speed", "fold_amplitude", "frequency_hz")

    def check(self) -> None:
        from ..analysis.bifurcation.diagram import METHODS
        from ..errors import RequestError

        if self.method not in METHODS:
            raise RequestError(f"--method: expected one of {', '.join(METHODS)}, got {self.method!r}")
        self.vmin, self.vmax = check_range(self.vmin, self.vmax, 1e-6)
        if not 1e-4 <= self.max_amplitude <= 0.1:
            raise RequestError(f"--max-amplitude {self.max_amplitude:g} m: expected 0.1 mm to 100 mm")
        for name, value in (("brute_step", self.brute_step), ("disturbance", self.disturbance),
                            ("ramp_rate", self.ramp_rate)):
            if not (math.isfinite(value) and value > 0):
                raise RequestError(f"{name}: expected a positive value, got {value!r}")

    def check_model(self, base) -> None:
        """Refuse an amplitude coordinate the base model does not have, or one that is not a displacement."""
        from ..errors import RequestError
        from ..model.checks import suggest

        super().check_model(base)
        if self.coordinate is None:
            return
        if self.coordinate not in base.coordinates:
            raise RequestError(f"--coordinate: unknown coordinate {self.coordinate!r}"
                               f"{suggest(self.coordinate, base.coordinates)}")
        if self.coordinate.rsplit(".", 1)[1] not in ("x", "y", "z"):
            raise RequestError(f"--coordinate {self.coordinate}: expected a displacement (x, y or z; the amplitude "
                               "is a length)")

    def fingerprint(self) -> list:
        return ["nonlinear_critical_speed", self.vmin, self.vmax, self.method, self.coordinate, self.max_amplitude,
                self.brute_step, self.disturbance, self.ramp_rate]

    def one(self, model) -> dict:
        from ..analysis.bifurcation import bifurcation

        res = bifurcation(model, self.vmin, self.vmax, method=self.method, coordinate=self.coordinate,
                          max_amplitude=self.max_amplitude, brute_step=self.brute_step,
                          disturbance=self.disturbance, ramp_rate=self.ramp_rate)
        rec = self.empty()
        rec.update(linear_critical_speed=res.linear_critical_speed, label=res.critical_mode,
                   frequency_hz=res.critical_frequency_hz)
        if res.hopf is not None:
            rec.update(frequency_hz=res.hopf.omega / (2 * math.pi), hopf_kind=res.hopf.kind or "")
        if res.folds:
            low = min(res.folds, key=lambda f: f.parameter)
            rec.update(fold_speed=low.parameter, fold_amplitude=low.amplitude)
        v1 = res.estimates.get(self.method)
        if v1 is not None:
            rec.update(nonlinear_critical_speed=v1, status="ok")
        elif res.linear_status in ("stable-in-range", "unstable-at-low-end"):
            rec["status"] = res.linear_status
        else:
            why = next((n for n in res.notes if n.startswith(self.method)), "")
            rec["status"] = "no orbit" + (f" ({why})" if why else "")
        return rec


@dataclass
class DampingCriterion(Evaluator):
    """The speed in [vmin, vmax] below which every physical mode keeps the damping ratio
    ``threshold`` (:func:`railstab.analysis.damping.damping_limit`), at every point (the
    model rebuilt there).

    Parameters
    ----------
    vmin, vmax : float
        m/s.
    threshold : float or str
        zeta_min (0.05 or "5%").

    Notes
    -----
    ``status`` is the criterion's (``ok``, ``above-in-range``, ``below-at-low-end``: some mode is
    already below the threshold at the low end; ``damping_limit_speed`` is then where one of the
    others falls below it, ``label`` that mode).
    """

    vmin: float = 1.0
    vmax: float = 100.0
    threshold: float | str = 0.05

    columns = ("damping_limit_speed", "least_damping", "frequency_hz", "label", "status")
    floats = ("damping_limit_speed", "least_damping", "frequency_hz")

    def check(self) -> None:
        from ..analysis.damping import parse_damping

        self.threshold = parse_damping(self.threshold)
        self.vmin, self.vmax = check_range(self.vmin, self.vmax, 1e-6)

    def fingerprint(self) -> list:
        return ["damping_criterion", self.vmin, self.vmax, self.threshold]

    def one(self, model) -> dict:
        from ..analysis.damping import damping_limit

        res = damping_limit(model, self.vmin, self.vmax, self.threshold)
        rec = self.empty()
        rec.update(damping_limit_speed=res.speed, status=res.status, label=res.label,
                   least_damping=res.least_damping if math.isfinite(res.least_damping) else None)
        if res.speed is not None:
            rec["frequency_hz"] = res.frequency_hz
        return rec
