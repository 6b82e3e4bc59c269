"""Eigen-decompositions of state matrices with the pieces the analyses need.

* :func:`eig_lr` -- eigenvalues with right and left eigenvectors of one real matrix (one
  LAPACK ``dgeev``);
* :func:`eig_stack` and :func:`eigvals_stack` -- the same for a stack of matrices, one
  ``dgeev`` per matrix: the single system and a stack of many give bit-identical results
  per matrix, whatever the stack;
* :func:`eigenvalue_derivatives` -- the analytic derivative of simple eigenvalues

      dp/dV = w^H A'(V) v / (w^H v)

  with A'(V) = dA/dV from the family of state matrices
  (:class:`railstab.linear.formulation.InverseSpeedFamily`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.linalg import lapack

__all__ = ["eig_lr", "pick_eigenvectors", "eig_stack", "eig_real_stack", "eigenvector_rows", "eigvals_stack",
           "eigenvalue_derivatives", "eigenvalue_derivative_rows", "normalise_shape", "normalise_shapes"]


@lru_cache(maxsize=64)
def _workspace(size: int, vectors: bool) -> int:
    """LAPACK's optimal workspace of ``dgeev`` for a matrix of this size (its own query, as NumPy
    makes): with less, the back-substitution of the eigenvectors runs unblocked, up to 1.5x slower
    from about 200 states on."""
    if size == 0:
        return 1
    lwork, info = lapack.dgeev_lwork(size, compute_vl=int(vectors), compute_vr=int(vectors))
    return max(int(lwork) if info == 0 else 0, 4 * size, 1)      # 4 n: the minimum with vectors


def pick_eigenvectors(wi: np.ndarray, v: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Complex eigenvectors of the chosen columns only, from LAPACK's real storage.

    A column j with wi[j] > 0 is re + i im of columns (j, j+1); one with wi[j] < 0 is the
    conjugate, re - i im of columns (j-1, j); a real one is itself."""
    cols = np.asarray(columns)
    out = v[:, cols].astype(complex)
    pos = wi[cols] > 0
    neg = wi[cols] < 0
    if pos.any():
        out[:, pos] += 1j * v[:, cols[pos] + 1]
    if neg.any():
        out[:, neg] = v[:, cols[neg] - 1] - 1j * v[:, cols[neg]]
    return out


def _complex_vectors(wi: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Every complex eigenvector of a stack (K, S, S) from LAPACK's real storage (wi: (K, S))."""
    out = v.astype(complex)
    if not np.any(wi):
        return out
    nxt = np.empty_like(v)
    nxt[..., :-1] = v[..., 1:]
    nxt[..., -1] = 0.0
    prv = np.empty_like(v)
    prv[..., 1:] = v[..., :-1]
    prv[..., 0] = 0.0
    pos = (wi > 0)[:, None, :]
    neg = (wi < 0)[:, None, :]
    out = np.where(pos, v + 1j * nxt, out)
    return np.where(neg, prv - 1j * v, out)


def eig_lr(a: np.ndarray, raw: bool = False):
    """Eigenvalues, right and left eigenvectors of a real matrix (one dgeev call).

    Returns
    -------
    w : ndarray (k,) complex
    vr : ndarray (k, k) complex
        A vr[:, j] = w[j] vr[:, j].
    vl : ndarray (k, k) complex
        vl[:, j]^H A = w[j] vl[:, j]^H.
    """
    wr, wi, vl, vr, info = lapack.dgeev(a, compute_vl=1, compute_vr=1, lwork=_workspace(a.shape[0], True))
    if info != 0:  # pragma: no cover - QR did not converge
        raise np.linalg.LinAlgError(f"dgeev failed (info = {info})")
    if raw:  # (w, wi, vr, vl) with LAPACK's real storage, for pick_eigenvectors
        return wr + 1j * wi, wi, vr, vl
    every = np.arange(wr.size)
    return wr + 1j * wi, pick_eigenvectors(wi, vr, every), pick_eigenvectors(wi, vl, every)


def eig_stack(a: np.ndarray, left: bool = True):
    """Eigenvalues and right (and left) eigenvectors of each matrix of a stack (K, S, S).

    One ``dgeev`` per matrix.  A matrix whose QR iteration fails gets NaN.

    Returns
    -------
    w : ndarray (K, S) complex
    vr : ndarray (K, S, S) complex
    vl : ndarray (K, S, S) complex, or None without ``left``
    """
    k, s = a.shape[0], a.shape[-1]
    wr = np.empty((k, s))
    wi = np.empty((k, s))
    vr = np.empty((k, s, s))
    vl = np.empty((k, s, s)) if left else None
    lwork = _workspace(s, True)
    for i in range(k if s else 0):          # a 0 x 0 matrix has no eigenvalues (LAPACK refuses it)
        r, im, lv, rv, info = lapack.dgeev(a[i], compute_vl=int(left), compute_vr=1, lwork=lwork)
        if info != 0:  # pragma: no cover - QR did not converge
            r = im = np.full(s, np.nan)
            rv = lv = np.full((s, s), np.nan)
        wr[i], wi[i], vr[i] = r, im, rv
        if left:
            vl[i] = lv
    return wr + 1j * wi, _complex_vectors(wi, vr), (_complex_vectors(wi, vl) if left else None)


def eig_real_stack(a: np.ndarray):
    """LAPACK's real storage of the eigen-decomposition of each matrix of a stack (K, S, S),
    transposed: (wr, wi, rows) with rows (K, 2, S, S) the right (rows[:, 0]) and left (rows[:, 1])
    eigenvectors, LAPACK's column j as row j; one ``dgeev`` with both per matrix (NaN where it fails)."""
    k, s = a.shape[0], a.shape[-1]
    wr, wi = np.empty((k, s)), np.empty((k, s))
    rows = np.empty((k, 2, s, s))
    lwork = _workspace(s, True)
    for i in range(k if s else 0):          # a 0 x 0 matrix has no eigenvalues (LAPACK refuses it)
        r, im, lv, rv, info = lapack.dgeev(a[i], compute_vl=1, compute_vr=1, lwork=lwork)
        if info != 0:  # pragma: no cover - QR did not converge
            r = im = np.full(s, np.nan)
            rv = lv = np.full((s, s), np.nan)
        wr[i], wi[i], rows[i, 0], rows[i, 1] = r, im, rv.T, lv.T    # LAPACK's columns are contiguous
    return wr, wi, rows


def eigenvector_rows(wi: np.ndarray, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Complex right and left eigenvectors (K, 2, m, S), one per row, of the chosen columns (K, m)
    of LAPACK's real storage as rows (K, 2, S, S) (:func:`eig_real_stack`), with ``wi`` (K, m) the
    imaginary parts of their eigenvalues; each chosen column is a real eigenvalue's or the first
    member (wi > 0) of a pair's, re + i im of columns (j, j+1)."""
    k, _, s, _ = rows.shape
    flat = rows.reshape(2 * k * s, s)                 # one take from the flat rows: cheaper than 3-D indexing
    at = (np.arange(2 * k) * s).reshape(k, 2, 1) + columns[:, None, :]
    pair = wi > 0
    im = flat.take(at + pair[:, None, :], axis=0)
    im *= pair[:, None, :, None]
    return flat.take(at, axis=0) + 1j * im


def eigenvalue_derivative_rows(derivative, vr_rows: np.ndarray, vl_rows: np.ndarray, products=None) -> np.ndarray:
    """dp/dV = w^H A'(V) v / (w^H v) of eigenvectors given as rows (K, m, S), 1/s per m/s.

    Products are taken per matrix and sums along contiguous rows, so each system's derivatives
    are the same whatever the stack it is in; inf or NaN where w^H v = 0.

    Parameters
    ----------
    derivative : ndarray (K, S, S) or None
        A'(V) = dA/dV of each system (None when ``products`` is given).
    vr_rows, vl_rows : ndarray (K, m, S)
        Right and left eigenvectors, one per row.
    products : callable, optional
        ``products(w_conj, vr_rows)``: the numerators w^H A'(V) v (K, m) from the conjugated left
        rows, for a family that forms them more cheaply than from A'(V)
        (:meth:`railstab.linear.formulation.InverseSpeedFamily.derivative_products`).
    """
    wc = vl_rows.conj()
    if products is not None:
        num = products(wc, vr_rows)
    else:
        num = (wc * (vr_rows @ derivative.transpose(0, 2, 1))).sum(axis=-1)      # row j: (A' v_j)^T
    den = (wc * vr_rows).sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return num / den


def eigvals_stack(a: np.ndarray) -> np.ndarray:
    """Eigenvalues of each matrix of a stack (K, S, S), one ``dgeev`` without vectors per matrix."""
    k, s = a.shape[0], a.shape[-1]
    out = np.empty((k, s), dtype=complex)
    lwork = _workspace(s, False)
    for i in range(k if s else 0):          # a 0 x 0 matrix has no eigenvalues (LAPACK refuses it)
        wr, wi, _, _, info = lapack.dgeev(a[i], compute_vl=0, compute_vr=0, lwork=lwork)
        out[i] = wr + 1j * wi if info == 0 else np.nan
    return out


def eigenvalue_derivatives(derivative: np.ndarray, w, vr, vl) -> np.ndarray:
    """dp/dV = w^H A'(V) v / (w^H v) of every eigenvalue (simple eigenvalues), 1/s per m/s.

    Parameters
    ----------
    derivative : ndarray (S, S) or (K, S, S)
        A'(V) = dA/dV at the speed of the decomposition.
    w : ndarray
        Eigenvalues (unused; for the signature's symmetry with the decompositions).
    vr, vl : ndarray (S, S) or (K, S, S)
        Right and left eigenvectors (columns).
    """
    one = np.ndim(vr) == 2
    da, r, l_ = (x[None] if one else x for x in (np.asarray(derivative), np.asarray(vr), np.asarray(vl)))
    out = eigenvalue_derivative_rows(da, np.swapaxes(r, 1, 2), np.swapaxes(l_, 1, 2))
    return out[0] if one else out


def normalise_shape(gamma: np.ndarray) -> np.ndarray:
    """Scale a mode shape gamma so that its largest component has modulus 1 and argument 0
    (the paper's Table 3); components below 1e-12 of it are set to 0."""
    return normalise_shapes(np.asarray(gamma)[None])[0]


def normalise_shapes(gammas: np.ndarray) -> np.ndarray:
    """:func:`normalise_shape` of every row of ``gammas`` (P, n) at once (a row without motion is
    left as it is, as complex numbers)."""
    gammas = np.asarray(gammas)
    top = gammas[np.arange(gammas.shape[0]), np.argmax(np.abs(gammas), axis=1)]
    moving = top != 0
    if moving.all():
        out = gammas / top[:, None]
        out[np.abs(out) < 1e-12] = 0.0
        return out
    out = gammas.astype(complex)
    scaled = gammas[moving] / top[moving, None]
    scaled[np.abs(scaled) < 1e-12] = 0.0
    out[moving] = scaled
    return out
