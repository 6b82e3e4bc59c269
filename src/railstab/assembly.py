"""Assembly of the linear equations of motion, as the paper does it.

    M q'' + (B + F) q' + (C + K) q + L^T lambda = 0,     L q = 0

* Every connection has a matrix D (3 x n) of the relative displacement
  (x, y, yaw) of its two attachment points; a point [a, b] of a body moves by
  (x - b psi, y + a psi, psi).  Then C = sum D^T C1 D, B = sum D^T B1 D, and each
  rigid direction adds the matching row of D to L (the paper's 8-row L for SAJ).
* Wheel-rail forces by Kalker's linear theory, spin neglected: for wheel
  J = +1 (left, y = +s) and J = -1 (right) of a wheelset, creepages

      eps_x = (x' + r phi' - J s psi') / V - J lambda y / r
      eps_y = y' / V - psi

  and creep forces -f11 eps_x, -f22 eps_y on the wheelset at the contact point.
  Their virtual work gives F = F1 / V and K (see ``docs/conventions.md``).

The speed-independent parts are kept apart: F1 is F at V = 1 m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ModelError
from .model import GROUND, Model

__all__ = ["SystemMatrices", "assemble", "point_jacobian"]


@dataclass
class SystemMatrices:
    """The matrices of the linearized equations of motion.

    Attributes
    ----------
    coordinates : list of str
        Names of the entries of q, ``BODY.DOF``.
    mass : ndarray (n, n)
        M, kg or kg m^2 (diagonal: coordinates are at the centres of mass).
    damping : ndarray (n, n)
        B from the dampers, N s/m.
    stiffness : ndarray (n, n)
        C from the springs, N/m.
    creep_damping : ndarray (n, n)
        F1, the creep matrix F times the speed (F = F1 / V), N.
    creep_stiffness : ndarray (n, n)
        K from the creep forces (and gravitational stiffness), N/m.
    constraints : ndarray (m, n)
        L, one row per rigid direction or generic constraint.
    constraint_names : list of str
        ``CONNECTION.DIRECTION`` or the constraint's name, per row of L.
    """

    coordinates: list[str]
    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    creep_damping: np.ndarray
    creep_stiffness: np.ndarray
    constraints: np.ndarray
    constraint_names: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        """Number of coordinates."""
        return len(self.coordinates)

    def total_damping(self, speed: float) -> np.ndarray:
        """B + F at ``speed`` (m/s)."""
        return self.damping + self.creep_damping / speed

    def total_stiffness(self) -> np.ndarray:
        """C + K (speed-independent)."""
        return self.stiffness + self.creep_stiffness


def point_jacobian(model: Model, body: str, point: tuple[float, float],
                   index: dict[str, int] | None = None) -> np.ndarray:
    """The 3 x n matrix mapping q to the (x, y, yaw) displacement of a body point.

    A point [a, b] of a body moves by (x - b psi, y + a psi, psi) for small psi.
    The ground, and absent degrees of freedom, contribute nothing.
    """
    if index is None:
        index = {c: i for i, c in enumerate(model.coordinates)}
    d = np.zeros((3, len(index)))
    if body == GROUND:
        return d
    a, b = point
    name = body
    for dof in model.body(name).dofs:
        j = index[f"{name}.{dof}"]
        if dof == "x":
            d[0, j] = 1.0
        elif dof == "y":
            d[1, j] = 1.0
        elif dof == "yaw":
            d[0, j] = -b
            d[1, j] = a
            d[2, j] = 1.0
        # spin moves no point of the plane
    return d


def assemble(model: Model) -> SystemMatrices:
    """Assemble M, B, C, F1, K and L of a validated model.

    Parameters
    ----------
    model : Model

    Returns
    -------
    SystemMatrices
    """
    coords = model.coordinates
    index = {c: i for i, c in enumerate(coords)}
    n = len(coords)
    mass = np.zeros((n, n))
    for b in model.bodies:
        for dof in b.dofs:
            j = index[f"{b.name}.{dof}"]
            mass[j, j] = b.inertia(dof)

    stiffness = np.zeros((n, n))
    damping = np.zeros((n, n))
    rows: list[np.ndarray] = []
    names: list[str] = []
    axis = {"x": 0, "y": 1, "yaw": 2}
    for c in model.connections:
        d = (point_jacobian(model, c.between[0], c.at[0], index)
             - point_jacobian(model, c.between[1], c.at[1], index))
        for direction, k in axis.items():
            row = d[k]
            if direction in c.rigid:
                rows.append(row.copy())
                names.append(f"{c.name}.{direction}")
                continue
            kk = c.stiffness.get(direction, 0.0)
            cc = c.damping.get(direction, 0.0)
            if kk:
                stiffness += kk * np.outer(row, row)
            if cc:
                damping += cc * np.outer(row, row)
    for con in model.constraints:
        row = np.zeros(n)
        for coord, coef in con.terms.items():
            row[index[coord]] += coef
        rows.append(row)
        names.append(con.name)

    creep_damping = np.zeros((n, n))
    creep_stiffness = np.zeros((n, n))
    for w in model.wheelsets:
        r, s, lam = w.rolling_radius, w.half_contact_distance, w.conicity

        def col(dof, _w=w):
            return index.get(f"{_w.name}.{dof}")

        jx, jy, jphi, jpsi = col("x"), col("y"), col("spin"), col("yaw")
        for sign in (+1.0, -1.0):  # J = +1 left wheel (y = +s), J = -1 right wheel
            # velocity part of eps_x times V, and the virtual displacement of the contact point
            gx = np.zeros(n)
            if jx is not None:
                gx[jx] = 1.0
            if jphi is not None:
                gx[jphi] = r
            if jpsi is not None:
                gx[jpsi] = -sign * s
            gy = np.zeros(n)
            if jy is not None:
                gy[jy] = 1.0
            # generalized force Q = -gx f11 eps_x - gy f22 eps_y, moved to the left-hand side
            creep_damping += w.f11 * np.outer(gx, gx) + w.f22 * np.outer(gy, gy)
            if jy is not None:
                creep_stiffness[:, jy] += -w.f11 * sign * lam / r * gx
            if jpsi is not None:
                creep_stiffness[:, jpsi] += -w.f22 * gy
        if jy is not None:
            creep_stiffness[jy, jy] += w.gravitational_lateral
        if jpsi is not None:
            creep_stiffness[jpsi, jpsi] += w.gravitational_yaw

    constraints = np.array(rows) if rows else np.zeros((0, n))
    for label, mat in (("M", mass), ("C", stiffness), ("B", damping), ("F", creep_damping),
                       ("K", creep_stiffness), ("L", constraints)):
        if not np.all(np.isfinite(mat)):
            raise ModelError(f"the matrix {label} overflows: a value of the model is out of any physical range",
                             model.source)
    return SystemMatrices(coordinates=coords, mass=mass, damping=damping, stiffness=stiffness,
                          creep_damping=creep_damping, creep_stiffness=creep_stiffness,
                          constraints=constraints, constraint_names=names)
