"""The top view of a vehicle: where each body sits and its outline, for drawing mode shapes.

A model gives each body's attachment points in the body's own frame, not where the body is
in the vehicle.  The bodies are placed so that the two points of every connection coincide
at the reference state (least squares over all connections: X_A + p_A = X_B + p_B, the
ground at 0), with a wheelset's ``position`` where it is given.  A body's outline is the
rectangle of its attachment points (at least 0.2 m by 0.2 m); a wheelset is drawn as its axle
between the contact points (+-s) with a wheel at each end.  The layout is for the picture
only: no analysis uses it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BodyOutline", "vehicle_layout"]

#: The smallest half-length and half-width of a body's outline, m.
MIN_HALF = 0.1


@dataclass
class BodyOutline:
    """A body in the top view (m, in the vehicle's frame: x forward, y to the left)."""

    name: str
    label: str
    wheelset: bool
    x: float
    y: float
    half_length: float
    half_width: float
    #: A wheelset's contact half-distance s and rolling radius r (0 for a body).
    contact: float = 0.0
    radius: float = 0.0

    def to_dict(self) -> dict:
        return {"name": self.name, "label": self.label, "wheelset": self.wheelset, "x": self.x, "y": self.y,
                "half_length": self.half_length, "half_width": self.half_width, "contact": self.contact,
                "radius": self.radius}


def vehicle_layout(model) -> list[BodyOutline]:
    """Each body's place and outline in the top view (the module)."""
    bodies = list(model.bodies)
    index = {b.name: k for k, b in enumerate(bodies)}
    k = len(bodies)
    rows, rhs = [], []
    points = {b.name: [] for b in bodies}

    def equation(coeffs, value, weight=1.0):
        row = np.zeros(2 * k)
        for j, c in coeffs:
            row[j] = c * weight
        rows.append(row)
        rhs.append(value * weight)

    for c in model.connections:
        (a, b), (pa, pb) = c.between, c.at
        for name, p in ((a, pa), (b, pb)):
            if name in points:
                points[name].append(p[:2])
        for axis in (0, 1):
            coeffs = [(2 * index[a] + axis, 1.0)] if a in index else []
            coeffs += [(2 * index[b] + axis, -1.0)] if b in index else []
            if coeffs:
                equation(coeffs, pb[axis] - pa[axis])
    for b in bodies:
        pos = getattr(b, "position", None)
        if pos is not None:
            equation([(2 * index[b.name], 1.0)], float(pos), 10.0)
            equation([(2 * index[b.name] + 1, 1.0)], 0.0, 10.0)
        for axis in (0, 1):            # a weak pull to 0 fixes what the connections leave free
            equation([(2 * index[b.name] + axis, 1.0)], 0.0, 1e-6)
    where = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0] if rows else np.zeros(2 * k)
    out = []
    for j, b in enumerate(bodies):
        pts = np.array(points[b.name]) if points[b.name] else np.zeros((1, 2))
        wheelset = bool(getattr(b, "is_wheelset", False))
        s = float(getattr(b, "half_contact_distance", 0.0) or 0.0)
        r = float(getattr(b, "rolling_radius", 0.0) or 0.0)
        if wheelset:
            half_length, half_width = max(r, MIN_HALF), max(s, MIN_HALF)
        else:
            half_length = max(float(np.abs(pts[:, 0]).max()), MIN_HALF)
            half_width = max(float(np.abs(pts[:, 1]).max()), MIN_HALF)
        out.append(BodyOutline(b.name, b.label, wheelset, float(where[2 * j]), float(where[2 * j + 1]),
                               half_length, half_width, s, r))
    return out
