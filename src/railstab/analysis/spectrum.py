"""Eigenvalues over many speeds at once, classified without eigenvectors.

The count rule of :mod:`railstab.modes` needs no eigenvector: at every speed the
``2 rank L + (physical zeros)`` eigenvalues of smallest modulus are the zero
cluster, the rest are physical.  So the verdict at a speed costs one LAPACK
eigenvalue call (dgeev without vectors) on A(V) = A0 + A1 / V, and a stack of
speeds is one NumPy call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..linear.formulation import Formulation
from .modal import NEUTRAL_TOL

__all__ = ["Spectrum", "spectrum", "physical_mask", "least_stable_at"]


def physical_mask(eigenvalues: np.ndarray, cluster: int) -> np.ndarray:
    """True for the eigenvalues outside the zero cluster (the ``cluster`` smallest in modulus, per row)."""
    ev = np.atleast_2d(eigenvalues)
    mask = np.ones(ev.shape, dtype=bool)
    if cluster:
        order = np.argsort(np.abs(ev), axis=-1, kind="stable")[:, :cluster]
        if ev.shape[0] == 1:
            mask[0, order[0]] = False
        else:
            np.put_along_axis(mask, order, False, axis=-1)
    return mask


@dataclass
class Spectrum:
    """Eigenvalues of A(V) over a speed grid.

    Attributes
    ----------
    speeds : ndarray (k,)
        m/s.
    eigenvalues : ndarray (k, states) of complex
        1/s, in LAPACK's order at each speed.
    physical : ndarray (k, states) of bool
        Mask of the physical eigenvalues.
    """

    speeds: np.ndarray
    eigenvalues: np.ndarray
    physical: np.ndarray

    @property
    def max_real(self) -> np.ndarray:
        """Largest real part of a physical eigenvalue at each speed (1/s); -inf if none."""
        re = np.where(self.physical, self.eigenvalues.real, -np.inf)
        return re.max(axis=-1)

    @property
    def least_stable(self) -> np.ndarray:
        """The physical eigenvalue of largest real part at each speed (non-negative imaginary part)."""
        re = np.where(self.physical, self.eigenvalues.real, -np.inf)
        # prefer the member of a pair with Im >= 0
        re = re + np.where(self.eigenvalues.imag >= 0, 0.0, -1e-300)
        idx = np.argmax(re, axis=-1)
        return np.take_along_axis(self.eigenvalues, idx[:, None], axis=-1)[:, 0]

    @property
    def stable(self) -> np.ndarray:
        """Boolean per speed: every physical eigenvalue has Re p < -NEUTRAL_TOL |p|."""
        ev = self.eigenvalues
        ok = (ev.real < -NEUTRAL_TOL * np.abs(ev)) | ~self.physical
        return ok.all(axis=-1)


def spectrum(formulation: Formulation, speeds) -> Spectrum:
    """Eigenvalues and their classification at every speed of ``speeds`` (m/s)."""
    v = np.asarray(speeds, dtype=float).reshape(-1)
    ev = formulation.eigenvalues(v)
    mask = physical_mask(ev, formulation.spurious + formulation.physical_zeros)
    return Spectrum(speeds=v, eigenvalues=ev, physical=mask)


def least_stable_at(formulation: Formulation, speed: float) -> tuple[complex, bool]:
    """The least stable physical eigenvalue at one speed and whether the motion is stable.

    The fast path of a single-speed verdict: one dgeev call without eigenvectors
    and a sort of the moduli.

    Returns
    -------
    (complex, bool)
        p with the largest real part among the physical eigenvalues (1/s), and
        ``Re p < -NEUTRAL_TOL |p|``.
    """
    ev = formulation.eigenvalues_at(speed)
    cluster = formulation.spurious + formulation.physical_zeros
    phys = ev[np.argsort(np.abs(ev))[cluster:]] if cluster else ev
    if phys.size == 0:
        return complex("nan"), True
    p = complex(phys[np.argmax(phys.real)])
    if p.imag < 0:
        p = p.conjugate()
    return p, p.real < -NEUTRAL_TOL * abs(p)
