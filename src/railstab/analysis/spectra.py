"""Eigenvalues over many speeds at once, classified without eigenvectors.

The rule of :mod:`railstab.linear.stability` needs no eigenvector: at every speed the
counted cluster (``formulation.cluster``: 2 rank L spurious plus the zero eigenvalues, or
none at all for the deflated null-space system) is the eigenvalues of smallest modulus, the
rest are physical.  So the verdict at a speed costs one LAPACK eigenvalue call (dgeev
without vectors), and a stack of speeds is one call per speed.  For a verdict that nothing
can flip, give the deflated formulation (``formulation.deflate()``), which has no eigenvalue
to classify.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..linear.formulation import Formulation
from ..linear.stability import cluster_mask, margins, verdicts

__all__ = ["Spectrum", "spectrum", "least_stable_at"]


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
    ambiguous : ndarray (k,) of bool
        Speeds where the counted cluster was not cleanly separated (see
        :func:`railstab.linear.stability.cluster_mask`).
    """

    speeds: np.ndarray
    eigenvalues: np.ndarray
    physical: np.ndarray
    ambiguous: np.ndarray

    @property
    def max_real(self) -> np.ndarray:
        """Largest real part of a physical eigenvalue at each speed (1/s); -inf if none."""
        re = np.where(self.physical, self.eigenvalues.real, -np.inf)
        return re.max(axis=-1)

    @property
    def least_stable(self) -> np.ndarray:
        """The physical eigenvalue of largest real part at each speed (non-negative imaginary part)."""
        re = np.where(self.physical, self.eigenvalues.real, -np.inf)
        re = re + np.where(self.eigenvalues.imag >= 0, 0.0, -1e-300)   # the member of a pair with Im >= 0
        idx = np.argmax(re, axis=-1)
        return np.take_along_axis(self.eigenvalues, idx[:, None], axis=-1)[:, 0]

    @property
    def stable(self) -> np.ndarray:
        """Boolean per speed: the verdict is ``stable`` (every physical Re p < -NEUTRAL_TOL |p|)."""
        return verdicts(self.eigenvalues, self.physical) == 0


def spectrum(formulation: Formulation, speeds) -> Spectrum:
    """Eigenvalues and their classification at every speed of ``speeds`` (m/s)."""
    v = np.asarray(speeds, dtype=float).reshape(-1)
    ev = formulation.eigenvalues(v)
    inside, ambiguous = cluster_mask(ev, formulation.cluster)
    return Spectrum(speeds=v, eigenvalues=ev, physical=~inside, ambiguous=ambiguous)


def least_stable_at(formulation: Formulation, speed: float) -> tuple[complex, bool]:
    """The least stable physical eigenvalue at one speed and whether the motion is stable.

    The fast path of a single-speed verdict: one dgeev call without eigenvectors.

    Returns
    -------
    (complex, bool)
        p with the largest margin Re p - NEUTRAL_TOL |p| among the physical eigenvalues
        (1/s, Im p >= 0), and whether the verdict is ``stable``.
    """
    s = spectrum(formulation, [speed])
    phys = s.eigenvalues[0][s.physical[0]]
    if phys.size == 0:
        return complex("nan"), True
    p = complex(phys[np.argmax(margins(phys))])
    return (p.conjugate() if p.imag < 0 else p), bool(s.stable[0])
