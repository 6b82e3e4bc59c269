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

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from ..mechanics.assembly import SystemMatrices
from ..errors import RailstabWarning, RequestError

__all__ = [
    "Formulation",
    "deflate",
    "zero_structure",
    "formulate",
    "independent_constraints",
    "zero_multiplicity",
    "RANK_TOL",
    "METHODS",
]

#: Relative tolerance of the rank decision on L: a row (scaled to unit length) is
#: dependent when its distance from the span of the rows kept before it is below this.
RANK_TOL = 1e-7

#: Condition number of L M^-1 L^T above which the projector's result is doubtful (a warning
#: recommends the null-space method).
CONDITION_WARN = 1e8

#: Relative tolerance of the rank decisions that count zero eigenvalues
#: (:func:`zero_structure`): about 1000 times n eps.  Singular values within a factor
#: :data:`ZERO_DOUBT` above it make the count doubtful, which is reported.
ZERO_RANK_TOL = 1e-12
ZERO_DOUBT = 1e3

METHODS = ("projector", "nullspace")

#: Accepted speeds, m/s (creep terms scale with 1/V).
MIN_SPEED, MAX_SPEED = 1e-6, 1e5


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
        big = np.abs(row).max() if row.size else 0.0
        if big == 0.0:
            dropped.append(name)
            continue
        norm = big * np.linalg.norm(row / big)   # no overflow for huge coefficients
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
    """Algebraic multiplicity of the eigenvalue 0 of a matrix, from the dimensions of ker a^j.

    The matrix is balanced (a diagonal similarity, which keeps its Jordan
    structure), then ker a^j is grown by the staircase ker a^j = {x : a x in ker a^(j-1)}
    with SVD rank decisions relative to the largest singular value (``tol``).
    A general-purpose check; the formulations count zeros from the second-order
    matrices instead (:func:`zero_structure`), which is better scaled.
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


def zero_structure(mass, damping, creep, stiffness, tol: float = ZERO_RANK_TOL,
                   speeds=(1.0, 100.0)) -> tuple[int, np.ndarray, bool]:
    """Number of zero eigenvalues of M p^2 + (B + F1/V) p + K, and an orthonormal basis of ker K.

    With the mass-scaled matrices K~ = L^-1 K L^-T, D~ = L^-1 D L^-T (M = L L^T):
    d = dim ker K~ (SVD, singular values <= ``tol`` times the largest), and with U0, W0
    the right and left null bases, T = W0^H D~ U0.  Writing the pencil in bases that
    split ker K off shows det P(p) = p^d det(K11) det(T + O(p)); a singular T adds one
    more zero per dimension of ker T (a Jordan chain of length 2: a free rigid-body
    motion without damping, as the paper's longitudinal motion with phi = -x/r).  So

        zeros = d + dim ker T,

    with the rank of T decided relative to ||D~|| and taken as the largest over
    ``speeds`` (its generic rank; T depends on V through F1/V).  Chains longer than
    two (a singular second-level block) are not counted; they do not occur in
    mechanical systems with a positive definite mass matrix.  The count uses only
    stiffness-scale and damping-scale rank decisions, so a small physical eigenvalue
    (a weak negative stiffness, say) is not mistaken for a zero.
    """
    k = mass.shape[0]
    if k == 0:
        return 0, np.zeros((0, 0)), False
    lm = np.linalg.cholesky(mass)

    def scaled(x):   # L^-1 x L^-T by two solves (numpy's: less call overhead for these small matrices)
        return np.linalg.solve(lm, np.linalg.solve(lm, x).T).T

    kt = scaled(stiffness)
    u, sv, vh = np.linalg.svd(kt)
    smax = sv[0] if sv.size else 0.0
    null = sv <= tol * smax if smax > 0 else np.ones(k, dtype=bool)
    doubt = bool(np.any((sv > tol * smax) & (sv <= ZERO_DOUBT * tol * smax)))
    d = int(null.sum())
    if d == 0:
        return 0, np.zeros((k, 0)), doubt
    u0 = vh[null].conj().T        # right null vectors of K~
    w0 = u[:, null]               # left null vectors of K~
    rank_t = 0
    for v in speeds:
        dt = scaled(damping + creep / v)
        t = w0.conj().T @ dt @ u0
        scale = np.linalg.norm(dt, 2)
        if scale > 0:
            st = np.linalg.svd(t, compute_uv=False)
            rank_t = max(rank_t, int(np.sum(st > tol * scale)))
            doubt |= bool(np.any((st > tol * scale) & (st <= ZERO_DOUBT * tol * scale)))
    # ker K in the unscaled coordinates: K (L^-T u0) = 0, orthonormalised
    ker_k, _ = np.linalg.qr(np.linalg.solve(lm.T, u0))
    return d + (d - rank_t), ker_k, doubt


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
    #: Orthonormal basis of ker K_r in the reduced coordinates (see :func:`zero_structure`).
    stiffness_null: np.ndarray | None = field(default=None, repr=False)
    #: True when a rank decision of the zero count was close to its tolerance.
    zero_count_doubtful: bool = False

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
        if not MIN_SPEED <= speed <= MAX_SPEED:
            raise RequestError(f"the speed must be between {MIN_SPEED:g} and {MAX_SPEED:g} m/s, got {speed!r}")
        return self.constant + self.inverse_speed * (1.0 / speed)

    def state_matrices(self, speeds) -> np.ndarray:
        """A stacked over ``speeds`` (m/s), shape (len(speeds), states, states)."""
        v = np.asarray(speeds, dtype=float).reshape(-1)
        if not np.all((v >= MIN_SPEED) & (v <= MAX_SPEED)):
            raise RequestError(f"every speed must be between {MIN_SPEED:g} and {MAX_SPEED:g} m/s")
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
    if k == 0 or form.stiffness_null is None or form.stiffness_null.shape[1] == 0:
        return form
    # W1: orthonormal complement of ker K_r
    q, _ = np.linalg.qr(np.hstack([form.stiffness_null, np.eye(k)]))
    w1 = q[:, form.stiffness_null.shape[1]:k]
    rank = w1.shape[1]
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
    out.zero_count_doubtful = form.zero_count_doubtful
    return out


_CONSTRAINT_CACHE: dict = {}


def _constraints(sm: SystemMatrices):
    # design studies rebuild the same constraint rows thousands of times: remember the split
    key = (sm.constraints.shape, sm.constraints.tobytes(), tuple(sm.constraint_names))
    hit = _CONSTRAINT_CACHE.get(key)
    if hit is None:
        hit = independent_constraints(sm.constraints, sm.constraint_names)
        if len(_CONSTRAINT_CACHE) > 64:
            _CONSTRAINT_CACHE.clear()
        _CONSTRAINT_CACHE[key] = hit
    kept, names, dropped = hit
    if dropped:
        warnings.warn(
            f"redundant constraints: rank L = {kept.shape[0]} < {sm.constraints.shape[0]} rows; "
            f"dropped the dependent row(s) {', '.join(dropped)}",
            RailstabWarning, stacklevel=3)
    return kept, names, dropped


_BASIS_CACHE: dict = {}


def _null_basis(lmat: np.ndarray, n: int) -> np.ndarray:
    if lmat.shape[0] == 0:
        return np.eye(n)
    key = (lmat.shape, lmat.tobytes())
    hit = _BASIS_CACHE.get(key)
    if hit is None:
        _, _, vh = np.linalg.svd(lmat)
        hit = vh[lmat.shape[0]:].T.copy()
        hit.setflags(write=False)
        if len(_BASIS_CACHE) > 64:
            _BASIS_CACHE.clear()
        _BASIS_CACHE[key] = hit
    return hit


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


def _check_finite(*mats) -> None:
    if not all(np.all(np.isfinite(m)) for m in mats):
        raise RequestError("the state matrix overflows: masses, stiffnesses or dimensions of the model are "
                           "out of any physical range")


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
    nt = basis.T   # the reduced matrices N^T X N, for the zero count and the null-space system
    reduced = [nt @ x @ basis for x in (sm.mass, sm.damping, sm.creep_damping, sm.total_stiffness())]
    zeros, ker_k, doubt = zero_structure(*reduced)
    if method == "nullspace":
        r0, r1 = _second_order(*reduced)
        _check_finite(r0, r1)
        out = Formulation("nullspace", sm, r0, r1, lmat, names, dropped, basis, zeros)
        out.stiffness_null, out.zero_count_doubtful = ker_k, doubt
        return out
    cho = sla.cho_factor(sm.mass)
    rhs = np.hstack([sm.damping, sm.creep_damping, sm.total_stiffness()])
    sol = sla.cho_solve(cho, rhs)                      # M^-1 [B, F1, C + K]
    if lmat.shape[0]:
        x = sla.cho_solve(cho, lmat.T)                 # X = M^-1 L^T
        s_mat = lmat @ x                               # S = L M^-1 L^T
        cond = np.linalg.cond(s_mat)
        if not cond < CONDITION_WARN:
            warnings.warn(f"nearly dependent constraints: cond(L M^-1 L^T) = {cond:.2g}; the projector's "
                          "spurious eigenvalues may leak into the physical ones, use --method nullspace",
                          RailstabWarning, stacklevel=3)
        s_cho = sla.cho_factor(s_mat)
        sol = sol - x @ sla.cho_solve(s_cho, lmat @ sol)   # Q M^-1 [...] = (I - X S^-1 L) M^-1 [...]
    a0 = np.zeros((2 * n, 2 * n))
    a1 = np.zeros((2 * n, 2 * n))
    a0[:n, :n] = -sol[:, :n]
    a1[:n, :n] = -sol[:, n:2 * n]
    a0[:n, n:] = -sol[:, 2 * n:]
    a0[n:, :n] = np.eye(n)
    _check_finite(a0, a1)
    out = Formulation("projector", sm, a0, a1, lmat, names, dropped, np.eye(n), zeros)
    out.stiffness_null, out.zero_count_doubtful = ker_k, doubt
    return out
