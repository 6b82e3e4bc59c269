"""The stability rule of the paper, in one place: which eigenvalues decide, and the verdict.

An eigenpair (p, gamma) of a state matrix is

``physical``
    non-zero and satisfying the constraints (L gamma = 0): these alone decide stability;
``zero``
    a constant process (p = 0) that satisfies the constraints (a free spin, a free
    longitudinal motion), excluded from the criterion as in the paper;
``spurious``
    violating the constraints: the projector's state matrix has exactly 2 rank L of them,
    a defective cluster at p = 0 (L q'' = 0 makes L q linear in time).

Where the formulation allows it, zeros and spurious eigenvalues are removed by
construction (:func:`railstab.linear.formulation.deflate`: the null space has no spurious
eigenvalue, and the structural zeros, free motions included, are deflated exactly), so
every eigenvalue left is physical.  Where they are not removed (the projector, or the
null-space system listed in full), their number is *counted* from rank decisions on the
matrices of the equations of motion (:func:`railstab.linear.formulation.zero_structure`),
never guessed from the eigenvalues: the ``cluster`` eigenvalues of smallest modulus are
taken as the zero cluster (:func:`cluster_mask`).  That count never splits a complex pair,
and the cluster must lie well inside the physical eigenvalues (:data:`CLUSTER_GAP`); where
either fails the cluster is *ambiguous*: the caller takes the verdict from the deflated
system and reports the doubt (:func:`railstab.analysis.modal.analyse`).

Verdict (the paper's): stable when every physical eigenvalue has Re p < 0.  The margin of
an eigenvalue is ``Re p - NEUTRAL_TOL |p|`` (:func:`margins`): positive exactly when it is
unstable beyond the neutral band |Re p| <= NEUTRAL_TOL |p|, within which round-off cannot
tell its sign (an undamped pair); a neutral eigenvalue makes the verdict ``marginal``, which
is not ``stable``.  A crossing of Re p = 0 is a Hopf crossing when the eigenvalue is a
complex pair (|Im p| > NEUTRAL_TOL |p|), else a divergence (:func:`is_hopf`).

Every function works on arrays of any shape (the last axis runs over the eigenvalues of one
system) and on single numbers.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "NEUTRAL_TOL", "RESIDUAL_TOL", "CLUSTER_GAP", "MAX_EIGENVALUE", "MIN_SPECTRUM", "REAL_TOL", "MIN_MAC",
    "neutral_band", "margins", "is_neutral", "is_unstable", "is_hopf", "verdict", "verdicts", "cluster_mask",
    "Classification", "classify", "mac", "macs", "VERDICTS",
]

#: |Re p| <= NEUTRAL_TOL |p| counts as neutral (neither stable nor unstable).
NEUTRAL_TOL = 1e-9
#: Largest constraint residual ||L gamma|| / (||L|| ||gamma||) accepted for a physical mode.
RESIDUAL_TOL = 1e-5
#: The zero cluster must be smaller in modulus than this fraction of the smallest physical eigenvalue.
CLUSTER_GAP = 1e-2
#: Larger eigenvalues (1/s) mean values out of any physical range (refused, not reported).
MAX_EIGENVALUE = 1e10
#: A spectrum whose largest eigenvalue is smaller than this (1/s: periods of about three months)
#: means values out of any physical range, such as masses of 1e300 kg (refused, not reported).
MIN_SPECTRUM = 1e-6
#: |Im p| <= REAL_TOL |p| is taken as a real eigenvalue when tracking modes over speed (about
#: 1000 sqrt(eps): the round-off splitting of a nearly repeated real eigenvalue).
REAL_TOL = 1e-7
#: Smallest modal assurance criterion for two modes to count as the same mode.
MIN_MAC = 0.5
#: The verdicts, from best to worst.
VERDICTS = ("stable", "marginal", "unstable")


def neutral_band(modulus):
    """NEUTRAL_TOL |p|: the half-width of the neutral band about Re p = 0 at eigenvalues of modulus
    ``modulus`` (1/s); the search's tests at the two ends of an interval give the larger modulus."""
    return NEUTRAL_TOL * np.asarray(modulus)


def margins(eigenvalues):
    """Re p - NEUTRAL_TOL |p|: positive exactly when an eigenvalue is unstable beyond the neutral band."""
    p = np.asarray(eigenvalues)
    return p.real - NEUTRAL_TOL * np.abs(p)


def is_neutral(eigenvalues):
    """|Re p| <= NEUTRAL_TOL |p|: round-off cannot tell the sign of Re p."""
    p = np.asarray(eigenvalues)
    return np.abs(p.real) <= NEUTRAL_TOL * np.abs(p)


def is_unstable(eigenvalues):
    """Re p > NEUTRAL_TOL |p|."""
    return margins(eigenvalues) > 0


def is_hopf(eigenvalues):
    """A complex pair (|Im p| > NEUTRAL_TOL |p|): its crossing of Re p = 0 is a Hopf crossing,
    a real eigenvalue's a divergence."""
    p = np.asarray(eigenvalues)
    return (p.imag != 0) & (np.abs(p.imag) > NEUTRAL_TOL * np.abs(p))


def verdicts(eigenvalues, physical=None) -> np.ndarray:
    """The verdict code of each system of a stack: 0 stable, 1 marginal, 2 unstable (:data:`VERDICTS`).

    Parameters
    ----------
    eigenvalues : array_like (..., m) complex
    physical : array_like of bool (..., m), optional
        The eigenvalues that decide (default: all).
    """
    p = np.asarray(eigenvalues, dtype=complex)
    band = NEUTRAL_TOL * np.abs(p)
    re = p.real
    unstable, neutral = re > band, re >= -band
    if physical is not None:
        keep = np.asarray(physical, dtype=bool)
        unstable, neutral = unstable & keep, neutral & keep
    # an unstable eigenvalue is neutral too (the band is not negative): 2, 1 or 0 as a sum
    return np.asarray(unstable.any(axis=-1).astype(int) + neutral.any(axis=-1))


def verdict(eigenvalues) -> str:
    """``"unstable"`` when an eigenvalue has Re p > NEUTRAL_TOL |p|, else ``"marginal"`` when one is
    neutral, else ``"stable"`` (no eigenvalue at all is stable)."""
    return VERDICTS[int(verdicts(np.asarray(eigenvalues, dtype=complex).reshape(-1)))]


def cluster_mask(eigenvalues, cluster: int, exact: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The zero cluster of each system by count: the ``cluster`` eigenvalues of smallest modulus.

    A complex pair is never split: when the count would take one member of a pair and leave
    the other, both are left out (a physical eigenvalue is never taken for a zero) and the
    system is marked ambiguous; so is a cluster that does not lie well inside the other
    eigenvalues (its largest modulus above :data:`CLUSTER_GAP` times their smallest).

    Parameters
    ----------
    eigenvalues : array_like (..., m) complex
    cluster : int
        The number of zero (and spurious) eigenvalues, counted from the matrices.
    exact : bool
        Keep exactly ``cluster`` members even where that splits a pair (still marked
        ambiguous): for callers that need the same number of physical eigenvalues at every
        speed (tracking a sweep).

    Returns
    -------
    in_cluster : ndarray of bool (..., m)
    ambiguous : ndarray of bool (...)
    """
    p = np.asarray(eigenvalues, dtype=complex)
    lead = p.shape[:-1]
    m = p.shape[-1]
    if cluster <= 0 or m == 0:
        return np.zeros(p.shape, dtype=bool), np.zeros(lead, dtype=bool)
    flat = p.reshape(-1, m)
    mod = np.abs(flat)
    order = np.argsort(mod, axis=-1, kind="stable")
    k = min(cluster, m)
    inside = order.argsort(axis=-1) < k          # the first k in the order (their ranks)
    # a pair is split when its members with Im > 0 and Im < 0 inside are not as many
    imag = flat.imag
    split = (inside & (imag > 0)).sum(axis=-1) != (inside & (imag < 0)).sum(axis=-1)
    for r in (np.flatnonzero(split) if not exact and split.any() else ()):
        # leave out every member taken whose conjugate was not taken (LAPACK's pairs are exact conjugates;
        # leaving one out never changes another's verdict: its conjugate was not taken)
        row = flat[r]
        members = np.flatnonzero(inside[r] & (imag[r] != 0))
        partnered = ((row == np.conj(row[members])[:, None]) & inside[r]).any(axis=1)
        inside[r, members[~partnered]] = False
    ambiguous = split
    if k < m:
        big = np.where(inside, mod, 0.0).max(axis=-1)
        small = np.where(inside, np.inf, mod).min(axis=-1)
        ambiguous = split | (big > CLUSTER_GAP * small)
    return inside.reshape(p.shape), ambiguous.reshape(lead)


class Classification:
    """Kinds of the eigenpairs of one state matrix (:func:`classify`).

    Attributes
    ----------
    kinds : list of str
        ``"physical"``, ``"zero"`` or ``"spurious"``, per eigenvalue.
    ambiguous : bool
        The count could not separate the cluster cleanly (a pair split, or no gap).
    notes : list of str
        Doubts to report.
    """

    __slots__ = ("kinds", "ambiguous", "notes")

    def __init__(self, kinds, ambiguous, notes):
        self.kinds, self.ambiguous, self.notes = kinds, ambiguous, notes

    @property
    def physical(self) -> np.ndarray:
        return np.array([k == "physical" for k in self.kinds], dtype=bool)


def classify(eigenvalues, residuals, spurious: int, zeros: int, reference=None) -> Classification:
    """Kinds of the eigenpairs of one state matrix by the counted cluster.

    Parameters
    ----------
    eigenvalues : ndarray (m,) complex
    residuals : ndarray (m,)
        Constraint residual ||L gamma|| / (||L|| ||gamma||) of each eigenvector.
    spurious : int
        2 rank L for the projector, 0 for the null space.
    zeros : int
        Number of zero eigenvalues of the constrained system.
    reference : ndarray of complex, optional
        The eigenvalues of the deflated null-space system (zeros removed).  When the count
        is ambiguous, the physical eigenvalues are those nearest to these (one each), and the
        rest form the cluster.

    Returns
    -------
    Classification
        Inside the cluster, the eigenpairs with the smallest constraint residual are ``zero``,
        the rest ``spurious``.
    """
    p = np.asarray(eigenvalues, dtype=complex)
    res = np.asarray(residuals, dtype=float)
    m = p.size
    cluster = spurious + zeros
    if cluster > m:
        from ..errors import RequestError

        raise RequestError("more zero and constraint modes than eigenvalues: the model is degenerate")
    inside, ambiguous = cluster_mask(p, cluster)
    ambiguous = bool(ambiguous)
    notes = []
    if ambiguous and reference is not None:
        inside = ~_nearest(p, np.asarray(reference, dtype=complex), m - cluster)
    kinds = np.array(["physical"] * m, dtype=object)
    members = np.flatnonzero(inside)
    by_res = members[np.argsort(res[members], kind="stable")]
    kinds[by_res[:zeros]] = "zero"
    kinds[by_res[zeros:]] = "spurious"
    outside = np.flatnonzero(~inside)
    if ambiguous:
        big = float(np.abs(p[inside]).max(initial=0.0))
        small = float(np.abs(p[outside]).min(initial=np.inf))
        notes.append(
            f"the zero cluster (|p| up to {big:.3g} 1/s) is not well separated from the physical eigenvalues "
            f"(smallest |p| = {small:.3g} 1/s): a physical eigenvalue is near zero"
            + ("; the physical eigenvalues and the verdict are those of the deflated null-space system"
               if reference is not None else ""))
    if outside.size:
        worst = float(res[outside].max())
        if worst > RESIDUAL_TOL:
            notes.append(f"a physical mode violates the constraints (residual {worst:.3g} > {RESIDUAL_TOL:g})")
    return Classification(list(kinds), ambiguous, notes)


def _nearest(p: np.ndarray, reference: np.ndarray, count: int) -> np.ndarray:
    """Mask of the ``count`` eigenvalues of p paired one to one with the nearest of ``reference``
    (greedy on the relative distance, conjugates kept together)."""
    chosen = np.zeros(p.size, dtype=bool)
    ref = reference[np.argsort(-np.abs(reference), kind="stable")]     # large ones first: they are sure
    scale = np.maximum(np.abs(p)[:, None], np.abs(ref)[None, :]) + 1e-300
    cost = np.abs(p[:, None] - ref[None, :]) / scale
    for j in range(min(count, ref.size)):
        col = np.where(chosen, np.inf, cost[:, j])
        chosen[int(np.argmin(col))] = True
    return chosen


def macs(a, b) -> np.ndarray:
    """Modal assurance criteria |a^H b|^2 / (|a|^2 |b|^2) of shapes a (..., n) and b (..., n)
    (broadcast over the leading axes; 0 where a shape is zero)."""
    a, b = np.asarray(a), np.asarray(b)
    num = np.abs(np.sum(a.conj() * b, axis=-1)) ** 2
    den = np.sum(np.abs(a) ** 2, axis=-1) * np.sum(np.abs(b) ** 2, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


def mac(a, b) -> float:
    """The modal assurance criterion |a^H b|^2 / (|a|^2 |b|^2) of two shapes (0 when one is zero)."""
    return float(macs(np.ravel(a), np.ravel(b)))
