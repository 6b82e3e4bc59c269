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

import numpy as np
from scipy.linalg import lapack

__all__ = ["eig_lr", "pick_eigenvectors", "eig_stack", "eig_real_stack", "eigenvector_rows", "eigvals_stack",
           "eigenvalue_derivatives", "eigenvalue_derivative_rows", "normalise_shape"]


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
    wr, wi, vl, vr, info = lapack.dgeev(a, compute_vl=1, compute_vr=1)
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
    for i in range(k):
        r, im, lv, rv, info = lapack.dgeev(a[i], compute_vl=int(left), compute_vr=1)
        if info != 0:  # pragma: no cover - QR did not converge
            r = im = np.full(s, np.nan)
            rv = lv = np.full((s, s), np.nan)
        wr[i], wi[i], vr[i] = r, im, rv
        if left:
            vl[i] = lv
    return wr + 1j * wi, _complex_vectors(wi, vr), (_complex_vectors(wi, vl) if left else None)


def eig_real_stack(a: np.ndarray):
    """LAPACK's real storage of the eigen-decomposition of each matrix of a stack (K, S, S):
    (wr, wi, v) with v (K, 2, S, S) the right (v[:, 0]) and left (v[:, 1]) eigenvectors, one
    ``dgeev`` with both per matrix (NaN where it fails)."""
    k, s = a.shape[0], a.shape[-1]
    wr, wi = np.empty((k, s)), np.empty((k, s))
    v = np.empty((k, 2, s, s))
    for i in range(k):
        r, im, lv, rv, info = lapack.dgeev(a[i], compute_vl=1, compute_vr=1)
        if info != 0:  # pragma: no cover - QR did not converge
            r = im = np.full(s, np.nan)
            rv = lv = np.full((s, s), np.nan)
        wr[i], wi[i], v[i, 0], v[i, 1] = r, im, rv, lv
    return wr, wi, v


def eigenvector_rows(wi: np.ndarray, v: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Complex eigenvectors (K, m, S), one per row, of the chosen columns (K, m) of LAPACK's real
    storage v (K, S, S), with ``wi`` (K, m) the imaginary parts of their eigenvalues; each chosen
    column is a real eigenvalue's or the first member (wi > 0) of a pair's, re + i im of columns
    (j, j+1)."""
    vt = v.transpose(0, 2, 1)
    rows = np.arange(v.shape[0])[:, None]
    pair = wi > 0
    return vt[rows, columns] + 1j * (vt[rows, columns + pair] * pair[..., None])


def eigenvalue_derivative_rows(derivative: np.ndarray, vr_rows: np.ndarray, vl_rows: np.ndarray) -> np.ndarray:
    """dp/dV = w^H A'(V) v / (w^H v) of eigenvectors given as rows (K, m, S), 1/s per m/s.

    Products are taken per matrix and sums along contiguous rows, so each system's derivatives
    are the same whatever the stack it is in."""
    x = vr_rows @ derivative.transpose(0, 2, 1)          # row j: (A' v_j)^T
    wc = vl_rows.conj()
    num = (wc * x).sum(axis=-1)
    den = (wc * vr_rows).sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return num / den


def eigvals_stack(a: np.ndarray) -> np.ndarray:
    """Eigenvalues of each matrix of a stack (K, S, S), one ``dgeev`` without vectors per matrix."""
    k, s = a.shape[0], a.shape[-1]
    out = np.empty((k, s), dtype=complex)
    for i in range(k):
        wr, wi, _, _, info = lapack.dgeev(a[i], compute_vl=0, compute_vr=0)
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
    k = int(np.argmax(np.abs(gamma)))
    g = gamma[k]
    if g == 0:
        return gamma.astype(complex)
    out = gamma / g
    out[np.abs(out) < 1e-12] = 0.0
    return out
