"""A model as a function of a few of its parameters, formulated for many points at once.

A design study changes a handful of values (a stiffness, the conicity) at thousands of
points.  Rebuilding and validating the model, assembling and formulating it at every
point costs milliseconds of Python; here it is done once:

* the study's names (parameters or key paths, as with ``--set``) are traced to the fields
  of the model they set (``Model.references``: the resolver records which parameters
  every value went through, with their signs);
* when each of those fields is a scalar that enters the matrices only as a coefficient
  (masses, inertias, stiffnesses and dampings of connections, the conicity, creep
  coefficients given as f11 and f22, gravitational stiffness: see
  :func:`railstab.assembly.assembly_terms`), the matrices at a point are the fixed terms
  plus the varying terms' coefficients at that point times their patterns, for all points
  in one matrix product;
* L does not change, so the null-space basis is shared; the zero count and the deflated
  state matrices (:func:`railstab.formulation.zero_structure`, :func:`~railstab.formulation.deflate`)
  are computed for all points with stacked LAPACK calls.

Names that set other numbers of a body, wheelset or elastic or rigid connection (a radius,
an attachment point, an input of Hertz contact) make those elements *rebuilt*: validated
again per point by the model's own element rules and assembled again (remembered across a
grid); when a rebuilt connection is rigid its rows of L, hence the null-space basis, are
recomputed per point too.  Points this cannot take (a value the model's validation might
refuse, a different number of zero eigenvalues or rank of L, a non-finite matrix) are left
to the one-point path, which reports them exactly as a plain rebuild would.  Names that set
something else (a generic constraint, ``model.speed``) make the whole study use the
one-point path (:class:`NotParametric`).
"""

from __future__ import annotations

import dataclasses
import re
import warnings
from typing import NamedTuple

import numpy as np

from ..mechanics.assembly import MATRICES, _values, assembly_terms, element_key
from ..linear.formulation import ZERO_RANK_TOL, _constraints, _null_basis
from ..mechanics.elements import Connection
from ..model import Model
from ..model.files import apply_override, copy_tree

__all__ = ["ParametricSystem", "NotParametric", "SUPPORTED_FIELDS", "batch_formulation", "critical_speeds"]

#: Key suffixes of the fields a study can vary on the fast path -> the field name of
#: assembly terms, and the condition a valid value meets (the model's own validation
#: refuses nothing that meets it; values that do not are sent to the one-point path).
SUPPORTED_FIELDS = {
    "bodies": {"mass": ("mass", "positive"), "yaw_inertia": ("yaw_inertia", "positive")},
    "wheelsets": {"mass": ("mass", "positive"), "yaw_inertia": ("yaw_inertia", "positive"),
                  "spin_inertia": ("spin_inertia", "positive"), "conicity": ("conicity", "nonnegative"),
                  "creep.f11": ("f11", "positive"), "creep.f22": ("f22", "positive"),
                  "gravitational_stiffness.lateral": ("gravitational_lateral", "any"),
                  "gravitational_stiffness.yaw": ("gravitational_yaw", "any")},
    "connections": {f"{kind}.{d}": (f"{kind}.{d}", "nonnegative")
                    for kind in ("stiffness", "damping") for d in ("x", "y", "yaw")},
}

#: Rebuilt elements remembered per study (a grid reuses them; a sample, never).
CACHE_SIZE = 256

_KEY_RE = re.compile(r"^(bodies|wheelsets|connections)\[([^\]]+)\]\.(.+)$")


class _Rebuild(NamedTuple):
    """The rebuilt elements at one point and what the study needs of them."""

    elements: dict            # element key -> the element validated with the point's values
    terms: list               # (matrix, element key, coefficient, reduced pattern) of the terms reading a
                              # field the study sets as a coefficient
    values: dict              # element key -> its field values
    scales: np.ndarray        # label scales (coordinate_scales) of the model with these elements
    fixed: dict               # matrix -> N^T (the other terms) N
    basis: np.ndarray | None  # the point's own null-space basis N when the constraints move
    patterns: dict | None     # and the coefficient patterns reduced with it


class NotParametric(Exception):
    """The study's names set a field that is not a coefficient of the matrices (the reason)."""


def _fields_of(model: Model, name: str) -> list[tuple[str, float]]:
    """The field keys a study name sets, each with the sign the value enters with."""
    try:
        keys = apply_override(copy_tree(model.raw), name, 0.0, "study")
    except Exception as exc:  # noqa: BLE001 - the one-point path reports it
        raise NotParametric(f"{name}: {exc}") from None
    out: list[tuple[str, float]] = []
    for key in keys:
        if key.startswith("parameters."):
            pname = key.split(".", 1)[1]
            for field_key, refs in model.references.items():
                for ref, sign in refs:
                    if ref == pname:
                        out.append((field_key, sign))
                        break
        elif key in model.references:
            out.append((key, 1.0))
        else:
            raise NotParametric(f"{name} sets {key}, which the model does not read as a number")
    return out


class ParametricSystem:
    """The matrices of ``model`` as functions of the values of ``names``.

    A name that sets only coefficient fields (:data:`SUPPORTED_FIELDS`) changes the
    coefficients of those fields' terms; a name that sets any other numeric field of a
    body, wheelset or elastic connection (a geometry, an input of Hertz contact) makes that
    element *rebuilt*: at every point its entry is validated again with the point's values
    (the model's own element validation) and its terms assembled again.

    Parameters
    ----------
    model : Model
        The study's base model (variant and ``--set`` applied).
    names : list of str
        Parameter names or key paths.

    Raises
    ------
    NotParametric
        When a name sets something that is not a field of a body, wheelset or connection (a
        generic constraint's coefficient, ``model.speed``).
    """

    def __init__(self, model: Model, names):
        self.model, self.names = model, list(names)
        elements = {element_key(e): e for e in list(model.bodies) + list(model.connections)}
        self.elements = elements
        # (element key, field, sign, name index, rule) of every coefficient field the study sets
        settings: list[tuple[str, str, float, int, str]] = []
        rebuilt: dict[str, str] = {}       # element key -> the first name that makes it rebuilt
        seen: dict[str, str] = {}
        assigned: list[list[tuple[str, str, str]]] = []    # per name: (key, element key, field suffix)
        for i, name in enumerate(self.names):
            fields = _fields_of(model, name)
            here = []
            for key, sign in fields:
                if key in seen:
                    raise NotParametric(f"{key} is set by both {seen[key]} and {name}")
                seen[key] = name
                m = _KEY_RE.match(key)
                ekey = f"{m.group(1)}[{m.group(2)}]" if m else None
                if ekey not in elements:
                    raise NotParametric(f"{name} sets {key}, which is not a field of a body, wheelset or connection")
                kind = SUPPORTED_FIELDS[m.group(1)].get(m.group(3))
                if kind is None:
                    rebuilt.setdefault(ekey, name)
                else:
                    settings.append((ekey, kind[0], sign, i, kind[1]))
                here.append((key, ekey, kind))
            assigned.append(here)
        self.rebuilt = list(rebuilt)
        #: Rebuilt rigid connections: their rows of L, hence the null-space basis, change with the point.
        self.moving = [ekey for ekey in rebuilt if getattr(elements[ekey], "rigid", ())]
        # a "structural" name sets a field that is no coefficient; its values reach the rebuilt
        # elements through the rebuild, the others' as coefficients (also of rebuilt elements)
        structural = [any(kind is None for _, _, kind in here) for here in assigned]
        self._touches = [structural[i] and any(ekey in rebuilt for _, ekey, _ in here)
                         for i, here in enumerate(assigned)]
        self.settings = [st for st in settings if not (st[0] in rebuilt and self._touches[st[3]])]
        self._cache: dict = {}
        terms, lmat, lnames = assembly_terms(model)
        varied = {(e, f) for e, f, _, _, _ in self.settings}
        self.base_values = {k: _values(e) for k, e in elements.items()}
        n = len(model.coordinates)
        self.index = {c: k for k, c in enumerate(model.coordinates)}
        fixed = {mname: np.zeros((n, n)) for mname in MATRICES}
        self.terms = []
        for t in terms:
            if t.element in rebuilt:
                continue
            if any((t.element, f) in varied for f in t.fields):
                self.terms.append(t)
            else:
                fixed[t.matrix] += t.coefficient(self.base_values[t.element]) * t.pattern
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kept, _, _ = _constraints(_Constraints(lmat, lnames))
        self.constraints, self.constraint_names = lmat, list(lnames)
        self.basis = _null_basis(kept, n)
        self.fixed_full = fixed
        nb = self.basis
        self.fixed = {mname: nb.T @ x @ nb for mname, x in fixed.items()}
        self.patterns = {mname: np.array([nb.T @ t.pattern @ nb for t in self.terms if t.matrix == mname])
                         for mname in MATRICES}
        self._scales = None
        self._entries = {}
        for top in ("bodies", "wheelsets", "connections"):
            for e in model.data.get(top, []):
                key = f"{top}[{e.get('name')}]"
                if key in rebuilt:
                    self._entries[key] = (top, e)

    def _field_values(self, points: np.ndarray) -> tuple[dict, np.ndarray]:
        """Per element, its field values at every point (arrays for the varied fields), and
        the points whose values the model's validation certainly accepts."""
        values = {k: dict(v) for k, v in self.base_values.items()}
        ok = np.all(np.isfinite(points), axis=1)
        for ekey, fname, sign, i, rule in self.settings:
            x = sign * points[:, i]
            values[ekey][fname] = x
            if rule == "positive":
                ok &= x > 0
            elif rule == "nonnegative":
                ok &= x >= 0
        return values, ok

    def rebuilt_elements(self, point) -> dict:
        """The rebuilt elements at one point, validated by the model's own rules.

        Raises
        ------
        ModelError
            When the model refuses the point's values (the study rebuilds it whole to report it).
        """
        from ..model.schema import Resolver, validate_body, validate_connection, validate_wheelset

        mini: dict = {"parameters": dict(self.model.data.get("parameters", {}))}
        for top, e in self._entries.values():
            mini.setdefault(top, []).append(copy_tree(e))
        for name, value, touches in zip(self.names, point, self._touches):
            if touches:   # the others reach no rebuilt element
                apply_override(mini, name, float(value), "study")
        res = Resolver(mini["parameters"], self.model.source)
        bodies = {b.name: b for b in self.model.bodies}
        out = {}
        for top in ("bodies", "wheelsets", "connections"):
            for e in mini.get(top, []):
                where = f"{top}[{e.get('name')}]"
                if top == "bodies":
                    out[where] = validate_body(e, res, self.model.source, where)
                elif top == "wheelsets":
                    out[where] = validate_wheelset(e, res, self.model.source, where)
                else:
                    out[where] = validate_connection(e, res, bodies, self.model.source, where)
        return out

    def _rebuilt_at(self, point) -> _Rebuild | None:
        """The rebuilt elements at one point, remembered by the values of the structural names
        (grids repeat them); None where the model refuses the point."""
        from ..errors import ModelError

        key = tuple(float(v) for v, t in zip(point, self._touches) if t)
        if key in self._cache:
            return self._cache[key]
        try:
            hit = self._hit(point, self.rebuilt_elements(point))
        except (ModelError, ArithmeticError, ValueError, np.linalg.LinAlgError):
            hit = None      # the full rebuild reports it in its own words
        if len(self._cache) >= CACHE_SIZE:     # sampled studies repeat no values: keep memory bounded
            self._cache.clear()
        self._cache[key] = hit
        return hit

    def _hit(self, point, elems) -> _Rebuild | None:
        from ..mechanics.assembly import body_terms, connection_terms, wheelset_terms
        from ..analysis.labels import coordinate_scales

        n = len(self.index)
        element_terms, rows_of = {}, {}
        for ekey, e in elems.items():
            if isinstance(e, Connection):
                element_terms[ekey], rows, names = connection_terms(self.model, e, self.index)
                rows_of.update(zip(names, rows))
            else:
                element_terms[ekey] = body_terms(e, self.index) + (wheelset_terms(e, self.index)
                                                                   if e.is_wheelset else [])
        nb = self.basis
        if self.moving:
            # the rows of L of the rebuilt rigid connections, at this point; the same rank is needed to
            # stack the point with the others (else the full rebuild takes it)
            lmat = self.constraints.copy()
            for r, name in enumerate(self.constraint_names):
                if name in rows_of:
                    lmat[r] = rows_of[name]
            if not np.all(np.isfinite(lmat)):
                return None
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                kept, _, _ = _constraints(_Constraints(lmat, self.constraint_names))
            if n - kept.shape[0] != self.basis.shape[1]:
                return None
            nb = _null_basis(kept, n)
        values = {ekey: _values(e) for ekey, e in elems.items()}
        set_here = {(ekey, fname) for ekey, fname, _, _, _ in self.settings if ekey in elems}
        fixed = {mname: np.zeros((n, n)) for mname in MATRICES}
        terms = []
        for ekey, ts in element_terms.items():
            for t in ts:
                if any((ekey, f) in set_here for f in t.fields):
                    terms.append((t.matrix, t.element, t.coefficient, nb.T @ t.pattern @ nb))
                else:
                    fixed[t.matrix] += t.coefficient(values[ekey]) * t.pattern
        patterns = None
        if self.moving:       # this point's basis: the model's fixed terms and coefficient patterns too
            for m in MATRICES:
                fixed[m] += self.fixed_full[m]
            patterns = {m: np.array([nb.T @ t.pattern @ nb for t in self.terms if t.matrix == m])
                        for m in MATRICES}
        with np.errstate(all="ignore"):
            fixed = {m: nb.T @ x @ nb for m, x in fixed.items()}
        scales = coordinate_scales(self.model_at(point, elems, coefficients=False))
        return _Rebuild(elems, terms, values, scales, fixed, nb if self.moving else None, patterns)

    def _rebuilt_matrices(self, points, ok):
        """N^T X N of the rebuilt elements' terms at every point (P, k, k), with the
        coefficient settings of the point applied, and per point the rebuilt elements and label
        scales (None where the model refuses the point)."""
        npts, k = points.shape[0], self.basis.shape[1]
        out = {mname: np.zeros((npts, k, k)) for mname in MATRICES}
        per_point: list = [None] * npts
        groups: dict[int, list[int]] = {}
        for p in np.flatnonzero(ok):
            hit = self._rebuilt_at(points[p])
            if hit is None:
                ok[p] = False
                continue
            per_point[p] = hit
            groups.setdefault(id(hit), []).append(int(p))
        for members in groups.values():
            hit = per_point[members[0]]
            rows = np.array(members)
            for mname in MATRICES:
                out[mname][rows] += hit.fixed[mname]
            if not hit.terms:
                continue
            values = {ekey: dict(v) for ekey, v in hit.values.items()}
            for ekey, fname, sign, i, _ in self.settings:
                if ekey in values:
                    values[ekey][fname] = sign * points[rows, i]
            for matrix, element, coefficient, reduced in hit.terms:
                coef = np.broadcast_to(np.asarray(coefficient(values[element]), dtype=float), (rows.size,))
                with np.errstate(all="ignore"):
                    out[matrix][rows] += coef[:, None, None] * reduced
        return out, per_point

    def bases(self, per_point) -> np.ndarray | None:
        """The null-space basis N of each point (P, n, k) when the constraints move, else None."""
        if not self.moving:
            return None
        return np.array([self.basis if h is None else h.basis for h in per_point])

    def reduced_matrices(self, points) -> tuple[dict, np.ndarray]:
        """N^T X N of M, B, C, F1, K at every point, shape (P, k, k) each, and the valid points."""
        red, ok, _ = self._reduced(points)
        return red, ok

    def _reduced(self, points):
        points = np.atleast_2d(np.asarray(points, dtype=float))
        values, ok = self._field_values(points)
        npts = points.shape[0]
        extra, per_point = self._rebuilt_matrices(points, ok) if self.rebuilt else (None, None)
        out = {}
        for mname in MATRICES:
            coefs = [np.broadcast_to(np.asarray(t.coefficient(values[t.element]), dtype=float), (npts,))
                     for t in self.terms if t.matrix == mname]
            with np.errstate(all="ignore"):
                if self.moving:
                    # each point's own basis: the fixed part is in extra, the coefficient patterns per point
                    base = np.zeros_like(extra[mname])
                    if coefs:
                        c = np.stack(coefs, axis=1)
                        for p in np.flatnonzero(ok):
                            base[p] = np.tensordot(c[p], per_point[p].patterns[mname], axes=1)
                    out[mname] = base + extra[mname]
                    continue
                base = np.broadcast_to(self.fixed[mname], (npts,) + self.fixed[mname].shape)
                if coefs:
                    base = base + np.einsum("pt,tij->pij", np.stack(coefs, axis=1), self.patterns[mname])
                out[mname] = base + extra[mname] if extra is not None else base
        with np.errstate(all="ignore"):
            ok &= np.all(np.isfinite(np.stack([out[m] for m in MATRICES], axis=1)), axis=(1, 2, 3))
        return out, ok, per_point

    def model_at(self, point, rebuilt: dict | None = None, coefficients: bool = True) -> Model:
        """The model at one point, its elements replaced (for labels); ``rebuilt`` as from
        :meth:`rebuilt_elements`; ``coefficients=False`` leaves the coefficient fields as they are."""
        changed: dict[str, dict] = {}
        for ekey, fname, sign, i, _ in self.settings if coefficients else ():
            changed.setdefault(ekey, {})[fname] = sign * float(point[i])
        rebuilt = rebuilt if rebuilt is not None else (self.rebuilt_elements(point) if self.rebuilt else {})

        def new(e):
            key = element_key(e)
            if key in rebuilt:
                e = rebuilt[key]
            ch = changed.get(key)
            if not ch:
                return e
            if isinstance(e, Connection):
                kw = {"stiffness": dict(e.stiffness), "damping": dict(e.damping)}
                for f, v in ch.items():
                    kind, d = f.split(".")
                    kw[kind][d] = v
                return dataclasses.replace(e, **kw)
            return dataclasses.replace(e, **ch)

        return dataclasses.replace(self.model, bodies=[new(b) for b in self.model.bodies],
                                   connections=[new(c) for c in self.model.connections])

    def coordinate_scales(self, points, rebuilt=None) -> np.ndarray:
        """The lengths of :func:`railstab.labels.coordinate_scales` at every point, (P, n);
        ``rebuilt``: the per-point entries of the rebuilt elements, when known."""
        from ..analysis.labels import coordinate_scales, wheelset_yaw_scale

        points = np.atleast_2d(np.asarray(points, dtype=float))
        hits = None
        if self.rebuilt:
            hits = rebuilt if rebuilt is not None else [self._rebuilt_at(p) for p in points]
            n = len(self.index)
            out = np.full((points.shape[0], n), np.nan)      # NaN where the model refuses the point
            for k, h in enumerate(hits):
                if h is not None:
                    out[k] = h.scales
        else:
            if self._scales is None:
                self._scales = coordinate_scales(self.model)
            out = np.tile(self._scales, (points.shape[0], 1))
        for ekey, fname, sign, i, _ in self.settings:
            w = self.elements[ekey]
            if fname == "conicity" and f"{w.name}.yaw" in self.index:
                if hits is not None and ekey in self.rebuilt:     # its radius and contact distance at each point
                    r = np.array([np.nan if h is None else h.elements[ekey].rolling_radius for h in hits])
                    d = np.array([np.nan if h is None else h.elements[ekey].half_contact_distance for h in hits])
                else:
                    r, d = w.rolling_radius, w.half_contact_distance
                out[:, self.index[f"{w.name}.yaw"]] = wheelset_yaw_scale(r, d, sign * points[:, i])
        return out


class _Constraints:   # what formulation._constraints reads of SystemMatrices
    def __init__(self, constraints, names):
        self.constraints, self.constraint_names = constraints, names


def batch_formulation(mass, damping, creep, stiffness, valid=None, tol: float = ZERO_RANK_TOL):
    """Deflated null-space state matrices of many reduced systems at once.

    The zero count of :func:`railstab.formulation.zero_structure` (d = dim ker K~, plus
    d - rank T) and the deflation of :func:`railstab.formulation.deflate`, with stacked
    Cholesky, SVD and QR calls.  The systems must share one structure to be stacked: the
    most common (d, zeros) among the valid ones is taken, the others are marked not valid.

    Parameters
    ----------
    mass, damping, creep, stiffness : ndarray (P, k, k)
        Reduced M_r, B_r, F1_r and C_r + K_r.
    valid : ndarray of bool (P,), optional

    Returns
    -------
    constant, inverse_speed : ndarray (P, S, S)
        A0 and A1 (meaningful where ``valid``).
    cluster : int
        Zero eigenvalues left in A (the same for every valid system).
    valid : ndarray of bool (P,)
    doubtful : ndarray of bool (P,)
        A rank decision of the zero count was close to its tolerance.
    """
    npts, k = mass.shape[0], mass.shape[1]
    valid = np.ones(npts, dtype=bool) if valid is None else valid.copy()
    eye = np.eye(k)
    safe = np.where(valid[:, None, None], mass, eye)    # invalid points get a harmless mass
    try:
        lm = np.linalg.cholesky(safe)
    except np.linalg.LinAlgError:
        # some mass matrix is not positive definite: find which, one by one (rare)
        for i in np.flatnonzero(valid):
            try:
                np.linalg.cholesky(mass[i])
            except np.linalg.LinAlgError:
                valid[i] = False
        safe = np.where(valid[:, None, None], mass, eye)
        lm = np.linalg.cholesky(safe)
    sub = lambda x: np.where(valid[:, None, None], x, 0.0)  # noqa: E731

    def scaled(x, lower):      # L^-1 x L^-T, M = L L^T, as zero_structure
        return np.linalg.solve(lower, np.linalg.solve(lower, x).transpose(0, 2, 1)).transpose(0, 2, 1)

    from ..linear.formulation import ZERO_DOUBT

    kt = scaled(sub(stiffness), lm)
    u, sv, vh = np.linalg.svd(kt)
    smax = sv[:, 0]
    thresh = tol * smax
    null = np.where(smax[:, None] > 0, sv <= thresh[:, None], True)
    doubt = np.any((sv > thresh[:, None]) & (sv <= ZERO_DOUBT * thresh[:, None]), axis=1)
    d_all = null.sum(axis=1)
    rank_t = np.zeros(npts, dtype=int)
    # T = W0^H D~ U0 per point, for each distinct d (usually one)
    for d in np.unique(d_all[valid]):
        sel = np.flatnonzero(valid & (d_all == d))
        if d == 0 or not sel.size:
            continue
        u0 = vh[sel, k - d:, :].transpose(0, 2, 1)
        w0 = u[sel, :, k - d:]
        for v in (1.0, 100.0):
            dt = scaled(damping[sel] + creep[sel] / v, lm[sel])
            t = w0.transpose(0, 2, 1) @ dt @ u0
            scale = np.linalg.norm(dt, 2, axis=(1, 2))
            st = np.linalg.svd(t, compute_uv=False)
            big = st > (tol * scale)[:, None]
            rank_t[sel] = np.maximum(rank_t[sel], np.where(scale > 0, big.sum(axis=1), 0))
            doubt[sel] |= np.any(big & (st <= (ZERO_DOUBT * tol * scale)[:, None]), axis=1)
    zeros_all = 2 * d_all - rank_t
    if not valid.any():
        return np.zeros((npts, 0, 0)), np.zeros((npts, 0, 0)), 0, valid, doubt
    pairs, counts = np.unique(np.stack([d_all[valid], zeros_all[valid]], axis=1), axis=0, return_counts=True)
    d_ref, zeros_ref = (int(x) for x in pairs[np.argmax(counts)])
    valid &= (d_all == d_ref) & (zeros_all == zeros_ref)
    safe = np.where(valid[:, None, None], mass, eye)
    rhs = np.concatenate([sub(damping), sub(creep), sub(stiffness)], axis=2)
    sol = np.linalg.solve(safe, rhs)
    size = 2 * k - d_ref
    a0 = np.zeros((npts, size, size))
    a1 = np.zeros((npts, size, size))
    a0[:, :k, :k] = -sol[:, :, :k]
    a1[:, :k, :k] = -sol[:, :, k:2 * k]
    if d_ref:
        u0 = vh[:, k - d_ref:, :].transpose(0, 2, 1)
        ker, _ = np.linalg.qr(np.linalg.solve(lm.transpose(0, 2, 1), u0))
        q, _ = np.linalg.qr(np.concatenate([ker, np.broadcast_to(eye, (npts, k, k))], axis=2))
        w1 = q[:, :, d_ref:k]
        a0[:, :k, k:] = -sol[:, :, 2 * k:] @ w1
        a0[:, k:, :k] = w1.transpose(0, 2, 1)
    else:
        a0[:, :k, k:] = -sol[:, :, 2 * k:]
        a0[:, k:, :k] = eye
    valid &= np.all(np.isfinite(a0), axis=(1, 2)) & np.all(np.isfinite(a1), axis=(1, 2))
    return a0, a1, zeros_ref - d_ref, valid, doubt


def critical_speeds(system: ParametricSystem, points, vmin: float, vmax: float, tol: float = 1e-6,
                    verify: int = 0) -> list:
    """Critical speeds at many points of a parametric system (the study fast path).

    With ``verify``, max Re p is also checked at that many speeds below each result
    (geometric grid, eigenvalues only, as ``critical_speed(..., verify=N)``); a point where
    it finds an instability is left to the one-point path, which restarts from it.

    Returns
    -------
    list
        Per point, a dict with ``critical_speed`` (m/s or None), ``frequency_hz``, ``label``
        and ``status``; or None where the point needs the one-point path (see the module).
    """
    import math

    from ..analysis.critical.search import check_range
    from ..analysis.critical.batch import batch_critical_speeds
    from ..analysis.labels import mode_labels

    vmin, vmax = check_range(vmin, vmax, tol)
    points = np.atleast_2d(np.asarray(points, dtype=float))
    red, ok, per_point = system._reduced(points)
    a0, a1, cluster, ok, doubt = batch_formulation(red["mass"], red["damping"], red["creep_damping"],
                                                   red["stiffness"] + red["creep_stiffness"], ok)
    ok &= ~doubt
    idx = np.flatnonzero(ok)
    out: list = [None] * points.shape[0]
    if not idx.size:
        return out
    res = batch_critical_speeds(a0[idx], a1[idx], cluster, vmin, vmax, tol)
    suspect = _verify(a0[idx], a1[idx], cluster, res, vmin, vmax, verify) if verify else np.zeros(idx.size, bool)
    k = system.basis.shape[1]
    shaped = [t for t, st in enumerate(res.status) if st in ("ok", "unstable-at-low-end")]
    labels = {}
    if shaped:
        rebuilt = None if per_point is None else [per_point[idx[t]] for t in shaped]
        if system.moving:       # each point's own null-space basis maps its eigenvectors to q
            shapes = np.einsum("pnk,pk->pn", system.bases(rebuilt), res.vector[shaped, :k])
        else:
            shapes = res.vector[shaped, :k] @ system.basis.T
        scales = system.coordinate_scales(points[idx[shaped]], rebuilt)
        labels = dict(zip(shaped, mode_labels(system.model, shapes, scales)))
    for t, i in enumerate(idx):
        st = res.status[t]
        rec = {"critical_speed": None, "frequency_hz": None, "label": "", "status": st}
        if t in labels:
            rec["label"] = labels[t]
            rec["frequency_hz"] = abs(res.eigenvalue[t].imag) / (2 * math.pi)
            if st == "ok":
                rec["critical_speed"] = float(res.speed[t])
        elif st.startswith("error"):
            continue     # left to the one-point path, which reports it in its own words
        if suspect[t]:
            continue     # an instability below the result: the one-point path restarts from it
        out[i] = rec
    return out


def _verify(a0, a1, cluster, res, vmin, vmax, n, block: int = 4096) -> np.ndarray:
    """Points (of a batch result) where max Re p > 0 somewhere on n speeds below the result."""
    from ..analysis.critical.search import _margins

    suspect = np.zeros(len(res.status), dtype=bool)
    todo = [t for t, st in enumerate(res.status) if st in ("ok", "stable-in-range")]
    per = max(1, block // n)
    for start in range(0, len(todo), per):
        rows = np.array(todo[start:start + per])
        tops = np.where(np.isnan(res.speed[rows]), vmax, res.speed[rows])
        grid = np.array([np.geomspace(vmin, top, n + 2)[1:-1] for top in tops])        # (R, n)
        mats = a0[rows][:, None] + a1[rows][:, None] * (1.0 / grid)[:, :, None, None]
        w = np.linalg.eigvals(mats.reshape((-1,) + a0.shape[1:])).astype(complex)
        w = np.take_along_axis(w, np.argsort(np.abs(w), axis=1, kind="stable")[:, cluster:], axis=1)
        g = _margins(w).max(axis=1, initial=-np.inf).reshape(rows.size, n)
        suspect[rows] = (g > 0).any(axis=1)
    return suspect
