"""Formulations: from the matrices of the equations of motion to a state matrix A(V).

Two formulations that must give the same physical spectrum:

``projector`` (the paper's)
    Q = I - M^-1 L^T (L M^-1 L^T)^-1 L and, with the state (q', q),

        A = [[-Q M^-1 (B + F), -Q M^-1 (C + K)],
             [ I,               0             ]]      (2n states)

    Q M^-1 = M^-1 - X S^-1 X^T with X = M^-1 L^T, S = L X is formed with
    Cholesky solves, never with an explicit inverse.

``nullspace``
    q = N z with N an orthonormal basis of ker L (SVD), and the reduced system
    N^T M N z'' + N^T (B + F) N z' + N^T (C + K) N z = 0 of 2 (n - rank L) states.

Both split A(V) = A0 + A1 / V once, so that forming A at another speed is one
scaled matrix addition.

Redundant constraints (rank L below its row count) are detected with a
relative tolerance (:data:`RANK_TOL`, on rows scaled to unit length), named, and
dropped with a :class:`~railstab.errors.RailstabWarning`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from .assembly import SystemMatrices
from .errors import RailstabWarning, RequestError

__all__ = [
    "Formulation",
    "ProjectorFormulation",
    "NullspaceFormulation",
    "formulate",
    "independent_constraints",
    "zero_multiplicity",
    "RANK_TOL",
    "METHODS",
]

#: Relative tolerance of the rank decision on L: a row (scaled to unit length) is
#: dependent when its distance from the span of the rows kept before it is below this.
RANK_TOL = 1e-9

#: Relative tolerance of the rank decisions of :func:`zero_multiplicity`, against the
#: largest singular value of the balanced state matrix.
ZERO_RANK_TOL = 1e-10

METHODS = ("projector", "nullspace")


def independent_constraints(constraints: np.ndarray, names: list[str], tol: float = RANK_TOL):
    """Split the rows of L into independent ones and dependent (redundant) ones.

    Rows are taken in order; a row is kept when, scaled to unit length, its
    distance from the span of the rows kept so far exceeds ``tol``.

    Returns
    -------
    kept : ndarray (r, n)
        Independent rows of L (r = rank L), each scaled to unit length (scaling a
        row changes neither the constraint nor Q, and keeps L M^-1 L^T well scaled).
    kept_names, dropped_names : list of str
    """
    basis: list[np.ndarray] = []
    kept, kept_names, dropped = [], [], []
    for row, name in zip(constraints, names):
        norm = np.linalg.norm(row)
        if norm == 0.0:
            dropped.append(name)
            continue
        u = row / norm
        for b in basis:
            u = u - (b @ u) * b
        for b in basis:  # second pass for orthogonality
            u = u - (b @ u) * b
        res = np.linalg.norm(u)
        if res > tol:
            basis.append(u / res)
            kept.append(row / norm)
            kept_names.append(name)
        else:
            dropped.append(name)
    n = constraints.shape[1]
    return (np.array(kept) if kept else np.zeros((0, n))), kept_names, dropped


def zero_multiplicity(a: np.ndarray, tol: float = ZERO_RANK_TOL) -> int:
    """Algebraic multiplicity of the eigenvalue 0 of ``a``, from the dimensions of ker a^j.

    The matrix is balanced (a diagonal similarity, which keeps its Jordan
    structure), then ker a^j is grown by the staircase
    ker a^j = {x : a x in ker a^(j-1)} with SVD rank decisions relative to the
    largest singular value (``tol``).  This is what the null space knows: the
    number of physical zero eigenvalues, without looking at the cluster of
    perturbed eigenvalues around zero.
    """
    ab, _ = sla.matrix_balance(a, permute=False)
    size = ab.shape[0]
    smax = np.linalg.norm(ab, 2)
    if smax == 0.0:
        return size
    z = np.zeros((size, 0))
    while True:
        proj = ab - z @ (z.conj().T @ ab)
        _, s, vh = np.linalg.svd(proj)
        null = vh[s <= tol * smax].conj().T
        if null.shape[1] <= z.shape[1] or null.shape[1] == size:
            return max(null.shape[1], z.shape[1])
        z = null


@dataclass
class Formulation:
    """A state matrix A(V) = A0 + A1 / V and how its eigenvectors map to q.

    Attributes
    ----------
    method : str
        ``"projector"`` or ``"nullspace"``.
    matrices : SystemMatrices
    constant : ndarray
        A0, the speed-independent part of A.
    inverse_speed : ndarray
        A1, the part of A proportional to 1/V (creep damping).
    constraints : ndarray (r, n)
        The independent rows of L.
    constraint_names, dropped_constraints : list of str
    basis : ndarray (n, k)
        For ``nullspace``, N (q = N z); for ``projector``, the identity.
    physical_zeros : int
        Algebraic multiplicity of p = 0 in the constrained (reduced) system.
    """

    method: str
    matrices: SystemMatrices
    constant: np.ndarray
    inverse_speed: np.ndarray
    constraints: np.ndarray
    constraint_names: list[str]
    dropped_constraints: list[str]
    basis: np.ndarray
    physical_zeros: int = 0
    _reduced_constant: np.ndarray | None = field(default=None, repr=False)
    _reduced_inverse_speed: np.ndarray | None = field(default=None, repr=False)
    _lwork: int | None = field(default=None, repr=False)

    @property
    def rank(self) -> int:
        """rank L."""
        return self.constraints.shape[0]

    @property
    def states(self) -> int:
        """Size of A."""
        return self.constant.shape[0]

    #: For a deflated system (:func:`deflate`): number of position states kept, else None.
    deflated_positions: int | None = None

    @property
    def positions(self) -> int:
        """Index where the position states start (= number of velocity states)."""
        if self.deflated_positions is not None:
            return self.states - self.deflated_positions
        return self.states // 2

    def shapes_of(self, vectors: np.ndarray) -> np.ndarray:
        """Mode shapes in all n coordinates, up to scale, from eigenvectors of A.

        The position part for full systems; the velocity part (p gamma, the same
        shape for p != 0) for deflated ones, whose position part is incomplete.
        """
        if self.deflated_positions is not None:
            return self.basis @ vectors[..., :self.positions, :]
        if self.method == "nullspace":
            return self.basis @ vectors[..., self.positions:, :]
        return vectors[..., self.positions:, :]

    def state_matrix(self, speed: float) -> np.ndarray:
        """A at ``speed`` (m/s)."""
        if not 0 < speed < math.inf or not math.isfinite(1.0 / speed):
            raise RequestError(f"the speed must be a positive finite number of m/s, got {speed!r}")
        return self.constant + self.inverse_speed * (1.0 / speed)

    def state_matrices(self, speeds) -> np.ndarray:
        """A stacked over ``speeds`` (m/s), shape (len(speeds), states, states)."""
        v = np.asarray(speeds, dtype=float).reshape(-1)
        if np.any(~(v > 0)) or not np.all(np.isfinite(1.0 / v)) or not np.all(np.isfinite(v)):
            raise RequestError("every speed must be a positive finite number of m/s")
        return self.constant[None] + self.inverse_speed[None] * (1.0 / v)[:, None, None]

    def eigenvalues(self, speeds) -> np.ndarray:
        """Eigenvalues of A at each speed, shape (len(speeds), states); one LAPACK call
        (dgeev, no eigenvectors) per speed, looped in C over the stack."""
        v = np.asarray(speeds, dtype=float).reshape(-1)
        if v.size == 1:
            return self.eigenvalues_at(float(v[0]))[None]
        return np.linalg.eigvals(self.state_matrices(v))

    def eigenvalues_at(self, speed: float) -> np.ndarray:
        """Eigenvalues of A at one speed: LAPACK dgeev called directly, workspace size cached.

        dgeev is handed A^T, a Fortran-ordered view of the C-ordered A (same
        eigenvalues), so nothing is copied.
        """
        a = self.state_matrix(speed)
        if self._lwork is None:
            self._lwork = int(lapack.dgeev_lwork(a.shape[0], compute_vl=0, compute_vr=0)[0])
        wr, wi, _, _, info = lapack.dgeev(a.T, compute_vl=0, compute_vr=0, lwork=self._lwork, overwrite_a=1)
        if info != 0:  # pragma: no cover - QR failed to converge
            return np.linalg.eigvals(self.state_matrix(speed))
        return wr + 1j * wi

    @property
    def spurious(self) -> int:
        """Number of spurious (constraint) eigenvalues: 2 rank L for the projector, 0 for the null space."""
        return 2 * self.rank if self.method == "projector" else 0

    def coordinates_of(self, vectors: np.ndarray) -> np.ndarray:
        """Position part of eigenvectors of A, in all n coordinates (gamma)."""
        pos = vectors[self.positions:]
        return self.basis @ pos if self.method == "nullspace" else pos

    def constraint_residual(self, gamma: np.ndarray) -> np.ndarray:
        """||L gamma|| / (||L|| ||gamma||) per column of gamma (0 when unconstrained)."""
        if self.rank == 0:
            return np.zeros(gamma.shape[1])
        num = np.linalg.norm(self.constraints @ gamma, axis=0)
        den = np.linalg.norm(self.constraints, 2) * np.linalg.norm(gamma, axis=0)
        return num / np.where(den > 0, den, 1.0)


def deflate(form: Formulation) -> Formulation:
    """The null-space system with its structural zero eigenvalues removed (fewer states, same
    non-zero eigenvalues), for sweeps and critical speeds.

    With G = -M_r^-1 K_r the position block of A and W = [W1, W0] an orthonormal basis
    (SVD of G) in which W0 spans ker K_r, the position states along W0 feed nothing
    back; dropping them leaves

        A' = [[-M_r^-1 D_r, G W1], [W1^T, 0]]      (2k - dim ker K_r states)

    whose eigenvalues are those of A minus dim ker K_r zeros.  Eigenvectors keep the
    velocity part z' = p N^T gamma, so mode shapes are taken from it (``basis`` maps it to q).
    """
    if form.method != "nullspace":
        raise ValueError("deflate() takes a null-space formulation")
    k = form.positions
    g = form.constant[:k, k:]
    if k == 0:
        return form
    _, sv, vh = np.linalg.svd(g)
    tol = ZERO_RANK_TOL * (sv[0] if sv.size and sv[0] > 0 else 1.0)
    rank = int(np.sum(sv > tol))
    w1 = vh[:rank].T
    size = k + rank
    a0 = np.zeros((size, size))
    a1 = np.zeros((size, size))
    a0[:k, :k] = form.constant[:k, :k]
    a0[:k, k:] = g @ w1
    a0[k:, :k] = w1.T
    a1[:k, :k] = form.inverse_speed[:k, :k]
    out = Formulation("nullspace", form.matrices, a0, a1, form.constraints, form.constraint_names,
                      form.dropped_constraints, form.basis, form.physical_zeros - (k - rank))
    out.deflated_positions = rank
    return out


def _constraints(sm: SystemMatrices):
    kept, names, dropped = independent_constraints(sm.constraints, sm.constraint_names)
    if dropped:
        warnings.warn(
            f"redundant constraints: rank L = {kept.shape[0]} < {sm.constraints.shape[0]} rows; "
            f"dropped the dependent row(s) {', '.join(dropped)}",
            RailstabWarning, stacklevel=3)
    return kept, names, dropped


def _null_basis(lmat: np.ndarray, n: int) -> np.ndarray:
    if lmat.shape[0] == 0:
        return np.eye(n)
    _, _, vh = np.linalg.svd(lmat)
    return vh[lmat.shape[0]:].T.copy()


def _second_order(mass, damping, creep, stiffness):
    """A0, A1 of [[-M^-1 D, -M^-1 K], [I, 0]] with D = damping + creep / V."""
    k = mass.shape[0]
    cho = sla.cho_factor(mass)
    rhs = np.hstack([damping, creep, stiffness])
    sol = sla.cho_solve(cho, rhs)
    a0 = np.zeros((2 * k, 2 * k))
    a1 = np.zeros((2 * k, 2 * k))
    a0[:k, :k] = -sol[:, :k]
    a1[:k, :k] = -sol[:, k:2 * k]
    a0[:k, k:] = -sol[:, 2 * k:]
    a0[k:, :k] = np.eye(k)
    return a0, a1


def _reduced(sm: SystemMatrices, basis: np.ndarray):
    n_ = basis
    return _second_order(n_.T @ sm.mass @ n_, n_.T @ sm.damping @ n_,
                         n_.T @ sm.creep_damping @ n_, n_.T @ sm.total_stiffness() @ n_)


def _check_mass(sm: SystemMatrices) -> None:
    d = np.diag(sm.mass)
    if np.any(~(d > 0)):
        bad = [c for c, v in zip(sm.coordinates, d) if not v > 0]
        raise RequestError(f"the mass matrix is not positive definite (coordinates {', '.join(bad)})")


def formulate(sm: SystemMatrices, method: str = "projector") -> Formulation:
    """Build the state matrix of a system by the chosen method (see :func:`_formulate`).

    Raises
    ------
    RequestError
        For an unknown method, or matrices that cannot be factored (a mass matrix
        that is not positive definite, constraints that make L M^-1 L^T singular).
    """
    try:
        return _formulate(sm, method)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RequestError(f"the equations of motion cannot be formulated ({exc}); "
                           "check masses, inertias and constraints for extreme values") from None


def _formulate(sm: SystemMatrices, method: str = "projector") -> Formulation:
    """Build the state matrix of a system by the chosen method.

    Parameters
    ----------
    sm : SystemMatrices
    method : {"projector", "nullspace"}

    Returns
    -------
    Formulation
    """
    if method not in METHODS:
        raise RequestError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    _check_mass(sm)
    lmat, names, dropped = _constraints(sm)
    n = sm.n
    basis = _null_basis(lmat, n)
    r0, r1 = _reduced(sm, basis)
    zeros = zero_multiplicity(r0 + r1)  # at V = 1 m/s; the zero structure does not depend on V > 0
    if method == "nullspace":
        return Formulation("nullspace", sm, r0, r1, lmat, names, dropped, basis, zeros, r0, r1)
    cho = sla.cho_factor(sm.mass)
    rhs = np.hstack([sm.damping, sm.creep_damping, sm.total_stiffness()])
    sol = sla.cho_solve(cho, rhs)                      # M^-1 [B, F1, C + K]
    if lmat.shape[0]:
        x = sla.cho_solve(cho, lmat.T)                 # X = M^-1 L^T
        s_cho = sla.cho_factor(lmat @ x)               # S = L M^-1 L^T
        sol = sol - x @ sla.cho_solve(s_cho, lmat @ sol)   # Q M^-1 [...] = (I - X S^-1 L) M^-1 [...]
    a0 = np.zeros((2 * n, 2 * n))
    a1 = np.zeros((2 * n, 2 * n))
    a0[:n, :n] = -sol[:, :n]
    a1[:n, :n] = -sol[:, n:2 * n]
    a0[:n, n:] = -sol[:, 2 * n:]
    a0[n:, :n] = np.eye(n)
    return Formulation("projector", sm, a0, a1, lmat, names, dropped, np.eye(n), zeros, r0, r1)
