"""Eigen-decompositions of A(V) with the pieces the analyses need.

* :func:`eig_lr` — eigenvalues with right and left eigenvectors (one LAPACK dgeev),
  for the analytic eigenvalue derivative
  dp/dV = w^H A'(V) v / (w^H v),   A'(V) = -A1 / V^2   (A = A0 + A1 / V).
* :func:`eigenvalue_derivatives` — that formula for every eigenvalue at once.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

__all__ = ["eig_lr", "pick_eigenvectors", "eigenvalue_derivatives"]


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


def eigenvalue_derivatives(inverse_speed: np.ndarray, speed: float, w, vr, vl) -> np.ndarray:
    """dp/dV of every eigenvalue of A(V) = A0 + A1 / V (simple eigenvalues), 1/s per m/s."""
    da = -inverse_speed / (speed * speed)
    num = np.einsum("ij,ij->j", vl.conj(), da @ vr)
    den = np.einsum("ij,ij->j", vl.conj(), vr)
    with np.errstate(divide="ignore", invalid="ignore"):
        return num / den
