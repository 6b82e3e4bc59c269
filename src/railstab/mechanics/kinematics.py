"""Kinematics of the bodies: which coordinates a body has and how its points move.

This module is the only place that knows the planar convention of railstab
(``docs/conventions.md``): every body moves in the horizontal plane with the
coordinates ``x`` (forward), ``y`` (to the left) and ``yaw`` (counter-clockwise seen
from above); a wheelset has also ``spin``, the small angle phi such that -phi' is the
deviation of its spin rate from V / r.  A point [a, b] of a body (in the body's frame)
is displaced, for a finite yaw angle psi, by

    (x + a cos psi - b sin psi - a,  y + a sin psi + b cos psi - b,  psi)

and, linearized (small rotations), by (x - b psi, y + a psi, psi): the lever arms of
:func:`point_jacobian`.  Three-dimensional bodies will add their coordinates here.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["GROUND", "BODY_DOFS", "WHEELSET_DOFS", "DIRECTIONS", "INERTIA_FIELDS", "point_jacobian",
           "relative_jacobian", "point_displacement", "point_jacobian_at", "involves", "direction_dimension"]

#: The fixed body.
GROUND = "ground"
#: Coordinates a body may have, in coordinate order.
BODY_DOFS = ("x", "y", "yaw")
#: Coordinates a wheelset may have, in coordinate order (the paper's Table 1).
WHEELSET_DOFS = ("x", "y", "spin", "yaw")
#: Directions of a connection's relative displacement (at its points) and rotation.
DIRECTIONS = ("x", "y", "yaw")
#: The field of a body that is the diagonal entry of M for each coordinate.
INERTIA_FIELDS = {"x": "mass", "y": "mass", "yaw": "yaw_inertia", "spin": "spin_inertia"}


def point_jacobian(dofs, point) -> np.ndarray:
    """The linearized displacement of a body point: a 3 x len(dofs) matrix mapping the body's
    coordinates (in the order of ``dofs``) to the (x, y, yaw) displacement of ``point`` = [a, b].

    A point [a, b] moves by (x - b psi, y + a psi, psi) for a small yaw psi; spin moves no
    point of the plane.
    """
    out = np.zeros((3, len(dofs)))
    _fill_jacobian(out, 0, dofs, point, 1.0)
    return out


def relative_jacobian(first, second) -> np.ndarray:
    """The linearized displacement of a point of one body relative to a point of another.

    Parameters
    ----------
    first, second : tuple (dofs, point) or None
        The two bodies' coordinates and points (None: the ground, no coordinates).

    Returns
    -------
    ndarray (3, n1 + n2)
        [J1, -J2], J the :func:`point_jacobian` of each point: the same numbers as
        ``np.concatenate([J1, -J2], axis=1)`` (the zeros of -J2 negative), made in one array.
    """
    n1 = 0 if first is None else len(first[0])
    out = np.zeros((3, n1 + (0 if second is None else len(second[0]))))
    if first is not None:
        _fill_jacobian(out, 0, first[0], first[1], 1.0)
    if second is not None:
        out[:, n1:] = -0.0
        _fill_jacobian(out, n1, second[0], second[1], -1.0)
    return out


def _fill_jacobian(out, start, dofs, point, sign) -> None:
    """Columns ``start:`` of ``out`` (zeros) set to ``sign`` times the point's jacobian."""
    a, b = point
    for k, dof in enumerate(dofs, start):
        if dof == "x":
            out[0, k] = sign
        elif dof == "y":
            out[1, k] = sign
        elif dof == "yaw":
            out[0, k], out[1, k], out[2, k] = -b * sign, a * sign, sign


def point_displacement(dofs, point, values) -> np.ndarray:
    """The exact (finite-rotation) displacement (x, y, yaw) of a body point [a, b] for the
    coordinate values ``values`` (in the order of ``dofs``); its derivative at zero is
    :func:`point_jacobian`."""
    q = dict(zip(dofs, values))
    a, b = point
    psi = q.get("yaw", 0.0)
    c, s = math.cos(psi), math.sin(psi)
    return np.array([q.get("x", 0.0) + a * c - b * s - a, q.get("y", 0.0) + a * s + b * c - b, psi])


def point_jacobian_at(dofs, point, values) -> np.ndarray:
    """The exact derivative (3 x len(dofs)) of :func:`point_displacement` at ``values``: the
    velocity of a body point per unit rate of each coordinate."""
    q = dict(zip(dofs, values))
    a, b = point
    psi = q.get("yaw", 0.0)
    c, s = math.cos(psi), math.sin(psi)
    out = np.zeros((3, len(dofs)))
    for k, dof in enumerate(dofs):
        if dof == "x":
            out[0, k] = 1.0
        elif dof == "y":
            out[1, k] = 1.0
        elif dof == "yaw":
            out[0, k], out[1, k], out[2, k] = -a * s - b * c, a * c - b * s, 1.0
    return out


def involves(dofs, point, direction: str) -> bool:
    """Whether the displacement of ``point`` in ``direction`` depends on a coordinate of ``dofs``."""
    row = point_jacobian(dofs, point)[DIRECTIONS.index(direction)]
    return bool(np.any(row != 0.0))


def direction_dimension(direction: str, kind: str) -> str:
    """The unit dimension of a connection's ``kind`` (``"stiffness"`` or ``"damping"``) in ``direction``."""
    return ("angular_" if direction == "yaw" else "") + kind
