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
from typing import Any, Callable, Mapping

import numpy as np

from ..errors import ModelError
from .elements import Connection, Vehicle
from .kinematics import GROUND

__all__ = ["SystemMatrices", "Term", "assemble", "assembly_terms", "body_terms", "connection_terms",
           "wheelset_terms", "element_key", "point_jacobian", "MATRICES"]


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


@dataclass(frozen=True)
class Term:
    """One term ``coefficient(fields) * pattern`` of an assembled matrix.

    Attributes
    ----------
    matrix : str
        ``"mass"``, ``"damping"``, ``"stiffness"``, ``"creep_damping"`` or ``"creep_stiffness"``.
    element : str
        The element whose fields the coefficient reads (:func:`element_key`).
    fields : tuple of str
        Those fields: ``mass``, ``yaw_inertia``, ``spin_inertia``, ``conicity``, ``f11``,
        ``f22``, ``gravitational_lateral``, ``gravitational_yaw``, ``stiffness.DIR``, ``damping.DIR``.
    coefficient : callable
        Mapping of field values -> the coefficient (works on arrays of values as well).
    pattern : ndarray (n, n)
        The constant matrix multiplied by the coefficient.
    """

    matrix: str
    element: str
    fields: tuple[str, ...]
    coefficient: Callable[[Mapping[str, Any]], Any]
    pattern: np.ndarray = field(repr=False)


def point_jacobian(model: Vehicle, body: str, point: tuple[float, float],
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


def _values(element) -> dict:
    """The scalar fields of a body, wheelset or connection, by the names terms use."""
    if isinstance(element, Connection):
        out = {f"stiffness.{d}": v for d, v in element.stiffness.items()}
        out.update({f"damping.{d}": v for d, v in element.damping.items()})
        return out
    out = {"mass": element.mass, "yaw_inertia": element.yaw_inertia}
    if element.is_wheelset:
        out.update(spin_inertia=element.spin_inertia, conicity=element.conicity, f11=element.f11,
                   f22=element.f22, gravitational_lateral=element.gravitational_lateral,
                   gravitational_yaw=element.gravitational_yaw)
    return out


def element_key(element) -> str:
    """``bodies[NAME]``, ``wheelsets[NAME]`` or ``connections[NAME]``: the prefix of the element's keys."""
    if isinstance(element, Connection):
        return f"connections[{element.name}]"
    return f"{'wheelsets' if element.is_wheelset else 'bodies'}[{element.name}]"


def _get(name):
    return lambda v: v[name]


def _unit(n: int, j: int) -> np.ndarray:
    e = np.zeros(n)
    e[j] = 1.0
    return e


def body_terms(body, index: dict[str, int]) -> list[Term]:
    """The mass terms of a body or wheelset (one per inertia it uses)."""
    n = len(index)
    key = element_key(body)
    by_attr: dict[str, np.ndarray] = {}
    for dof in body.dofs:
        j = index[f"{body.name}.{dof}"]
        attr = {"x": "mass", "y": "mass", "yaw": "yaw_inertia", "spin": "spin_inertia"}[dof]
        if attr not in by_attr:
            by_attr[attr] = np.zeros((n, n))
        by_attr[attr][j, j] = 1.0
    return [Term("mass", key, (attr,), _get(attr), pattern) for attr, pattern in by_attr.items()]


def connection_terms(model: Vehicle, c: Connection, index: dict[str, int]
                     ) -> tuple[list[Term], list[np.ndarray], list[str]]:
    """The stiffness and damping terms of a connection, and its rigid rows of L."""
    key = element_key(c)
    terms: list[Term] = []
    rows: list[np.ndarray] = []
    names: list[str] = []
    d = (point_jacobian(model, c.between[0], c.at[0], index)
         - point_jacobian(model, c.between[1], c.at[1], index))
    for direction, k in (("x", 0), ("y", 1), ("yaw", 2)):
        row = d[k]
        if direction in c.rigid:
            rows.append(row.copy())
            names.append(f"{c.name}.{direction}")
            continue
        pattern = None
        for table, matrix in ((c.stiffness, "stiffness"), (c.damping, "damping")):
            if direction in table:
                if pattern is None:
                    pattern = np.outer(row, row)
                name = f"{matrix}.{direction}"
                terms.append(Term(matrix, key, (name,), _get(name), pattern))
    return terms, rows, names


def wheelset_terms(w, index: dict[str, int]) -> list[Term]:
    """The creep terms (F1 and K) and gravitational stiffness terms of a wheelset."""
    n = len(index)
    key = element_key(w)
    r, s = w.rolling_radius, w.half_contact_distance
    jx, jy, jphi, jpsi = (index.get(f"{w.name}.{dof}") for dof in ("x", "y", "spin", "yaw"))
    f11_damping, f22_damping = np.zeros((n, n)), np.zeros((n, n))
    lateral_creep, yaw_creep = np.zeros((n, n)), np.zeros((n, n))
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
        f11_damping += np.outer(gx, gx)
        f22_damping += np.outer(gy, gy)
        if jy is not None:          # eps_x = ... - J lambda y / r: f11 lambda / r times this
            lateral_creep[:, jy] += -sign * gx
        if jpsi is not None:        # eps_y = ... - psi: f22 times this
            yaw_creep[:, jpsi] += -gy
    terms = [Term("creep_damping", key, ("f11",), _get("f11"), f11_damping),
             Term("creep_damping", key, ("f22",), _get("f22"), f22_damping)]
    if jy is not None:
        terms.append(Term("creep_stiffness", key, ("f11", "conicity"),
                          lambda v, _r=r: v["f11"] * v["conicity"] / _r, lateral_creep))
        terms.append(Term("creep_stiffness", key, ("gravitational_lateral",), _get("gravitational_lateral"),
                          np.outer(_unit(n, jy), _unit(n, jy))))
    if jpsi is not None:
        terms.append(Term("creep_stiffness", key, ("f22",), _get("f22"), yaw_creep))
        terms.append(Term("creep_stiffness", key, ("gravitational_yaw",), _get("gravitational_yaw"),
                          np.outer(_unit(n, jpsi), _unit(n, jpsi))))
    return terms


def assembly_terms(model: Vehicle) -> tuple[list[Term], np.ndarray, list[str]]:
    """The matrices of a model as sums of terms, and its constraint rows.

    Every entry of M, B, C, F1 and K is a sum of ``coefficient(fields) * pattern`` over
    the :class:`Term` list: the coefficients read scalar fields of one element (masses,
    stiffnesses, dampings, creep coefficients, conicity, gravitational stiffness), the
    patterns only its geometry (attachment points, rolling radius, contact distance).
    :func:`assemble` sums them; a design study re-evaluates only the coefficients of the
    fields it varies, or the terms of the elements it changes (:mod:`railstab.parametric`).

    Returns
    -------
    terms : list of Term
    constraints : ndarray (m, n)
        L, the rigid rows of the connections' D and the generic constraints.
    constraint_names : list of str
    """
    coords = model.coordinates
    index = {c: i for i, c in enumerate(coords)}
    n = len(coords)
    terms: list[Term] = []
    for b in model.bodies:
        terms += body_terms(b, index)
    rows: list[np.ndarray] = []
    names: list[str] = []
    for c in model.connections:
        t, r, nm = connection_terms(model, c, index)
        terms += t
        rows += r
        names += nm
    for con in model.constraints:
        row = np.zeros(n)
        for coord, coef in con.terms.items():
            row[index[coord]] += coef
        rows.append(row)
        names.append(con.name)
    for w in model.wheelsets:
        terms += wheelset_terms(w, index)
    constraints = np.array(rows) if rows else np.zeros((0, n))
    return terms, constraints, names


#: The matrices that terms add to, in SystemMatrices' order.
MATRICES = ("mass", "damping", "stiffness", "creep_damping", "creep_stiffness")


def assemble(model: Vehicle) -> SystemMatrices:
    """Assemble M, B, C, F1, K and L of a validated model (the sum of :func:`assembly_terms`).

    Parameters
    ----------
    model : Model

    Returns
    -------
    SystemMatrices
    """
    coords = model.coordinates
    n = len(coords)
    terms, constraints, names = assembly_terms(model)
    values = {element_key(e): _values(e) for e in list(model.bodies) + list(model.connections)}
    mats = {m: np.zeros((n, n)) for m in MATRICES}
    for t in terms:
        mats[t.matrix] += t.coefficient(values[t.element]) * t.pattern
    labels = {"mass": "M", "stiffness": "C", "damping": "B", "creep_damping": "F", "creep_stiffness": "K"}
    for m in MATRICES:
        if not np.all(np.isfinite(mats[m])):
            raise ModelError(f"the matrix {labels[m]} overflows: a value of the model is out of any physical range",
                             model.source)
    if not np.all(np.isfinite(constraints)):
        raise ModelError("the matrix L overflows: a value of the model is out of any physical range", model.source)
    return SystemMatrices(coordinates=coords, constraints=constraints, constraint_names=names, **mats)
