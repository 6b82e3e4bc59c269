"""Kalker's linear creep coefficients and Hertz's contact ellipse.

Creep coefficients (Kalker's linear theory, spin neglected)::

    f11 = G a b C11,    f22 = G a b C22

with ``a`` the contact semi-axis in the rolling direction, ``b`` the lateral one,
``G`` the shear modulus and ``C11``, ``C22`` from Kalker's Table E.3
(Kalker 1990, *Three-Dimensional Elastic Bodies in Rolling Contact*; values as
published in Vollebregt's CONTACT program), bundled as ``data/kalker-table-e3.csv``.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

__all__ = [
    "kalker_coefficients",
    "hertz_contact",
    "HertzContact",
    "shear_modulus",
    "complete_elliptic",
    "TABLE_G_MIN",
]

#: Smallest ratio g = min(a/b, b/a) in Kalker's table; below it the table gives no value.
TABLE_G_MIN = 0.1
_POISSON_NODES = (0.0, 0.25, 0.5)


@lru_cache(maxsize=1)
def _table():
    """Return {poisson: (g_a_le_b, C[a<=b], g_a_gt_b, C[a>b])} with C of shape (k, 2) = (C11, C22)."""
    text = resources.files("railstab").joinpath("data/kalker-table-e3.csv").read_text()
    rows = list(csv.DictReader(text.splitlines()))
    out = {}
    for nu in _POISSON_NODES:
        sel = [r for r in rows if abs(float(r["poisson"]) - nu) < 1e-12]
        ab = np.array([float(r["a_over_b"]) for r in sel])
        c = np.array([[float(r["C11"]), float(r["C22"])] for r in sel])
        le = ab <= 1.0 + 1e-9
        gt = ~le
        g_le, c_le = ab[le], c[le]
        g_gt, c_gt = 1.0 / ab[gt], c[gt]
        # the a/b = 1 row belongs to both branches
        one = c[np.argmin(abs(ab - 1.0))]
        g_gt = np.append(g_gt, 1.0)
        c_gt = np.vstack([c_gt, one])
        o1, o2 = np.argsort(g_le), np.argsort(g_gt)
        out[nu] = (g_le[o1], c_le[o1], g_gt[o2], c_gt[o2])
    return out


def kalker_coefficients(a_over_b: float, poisson: float) -> tuple[float, float]:
    """Kalker's creep coefficients C11, C22 for a contact ellipse.

    Interpolated as CONTACT does: linearly in g = min(a/b, b/a) on the branch
    (a <= b or a > b) that the ratio lies on, then quadratically in 1/C through
    the three tabulated Poisson ratios 0, 0.25, 0.5.

    Parameters
    ----------
    a_over_b : float
        Semi-axis in the rolling direction over the lateral semi-axis, 0.1 to 10.
    poisson : float
        Poisson's ratio, 0 to 0.5.

    Returns
    -------
    (float, float)
        C11 and C22 (dimensionless).

    Raises
    ------
    ValueError
        Outside the table (g < 0.1, or Poisson's ratio outside [0, 0.5]).
    """
    if not (a_over_b > 0 and math.isfinite(a_over_b)):
        raise ValueError(f"a/b must be a positive number, got {a_over_b!r}")
    if not (0.0 <= poisson <= 0.5):
        raise ValueError(f"Poisson's ratio must be within 0 to 0.5 for Kalker's table, got {poisson!r}")
    g = min(a_over_b, 1.0 / a_over_b)
    if g < TABLE_G_MIN - 1e-12:
        raise ValueError(
            f"a/b = {a_over_b:.4g} is outside Kalker's table (0.1 <= a/b <= 10); "
            "give f11 and f22 directly"
        )
    inv = []
    for nu in _POISSON_NODES:
        g_le, c_le, g_gt, c_gt = _table()[nu]
        gs, cs = (g_le, c_le) if a_over_b <= 1.0 else (g_gt, c_gt)
        c = [np.interp(g, gs, cs[:, k]) for k in (0, 1)]
        inv.append([1.0 / c[0], 1.0 / c[1]])
    inv = np.array(inv)  # (3 nodes, 2 coefficients)
    # Lagrange quadratic through the three Poisson nodes
    x0, x1, x2 = _POISSON_NODES
    w = np.array([
        (poisson - x1) * (poisson - x2) / ((x0 - x1) * (x0 - x2)),
        (poisson - x0) * (poisson - x2) / ((x1 - x0) * (x1 - x2)),
        (poisson - x0) * (poisson - x1) / ((x2 - x0) * (x2 - x1)),
    ])
    c11, c22 = 1.0 / (w @ inv)
    return float(c11), float(c22)


def shear_modulus(youngs_modulus: float, poisson: float) -> float:
    """Shear modulus G = E / (2 (1 + nu)), Pa."""
    return youngs_modulus / (2.0 * (1.0 + poisson))


@dataclass(frozen=True)
class HertzContact:
    """Semi-axes of a Hertzian contact ellipse.

    Attributes
    ----------
    a : float
        Semi-axis in the rolling direction, m.
    b : float
        Lateral semi-axis, m.
    max_pressure : float
        Peak contact pressure p0, Pa.
    """

    a: float
    b: float
    max_pressure: float


def complete_elliptic(m: float) -> tuple[float, float]:
    """The complete elliptic integrals K(m) and E(m) of the parameter m = e^2 (0 <= m < 1), by the
    arithmetic-geometric mean (Abramowitz & Stegun 17.6):

        a0 = 1, b0 = sqrt(1 - m), c0 = sqrt(m);  a' = (a + b) / 2, b' = sqrt(a b), c' = (a - b) / 2
        K = pi / (2 a_N),  E = K (1 - sum_n 2^(n - 1) c_n^2)

    (quadratic convergence; plain floats, so Hertz's ellipse needs no special-function library)."""
    a, b, c = 1.0, math.sqrt(1.0 - m), math.sqrt(m)
    total, weight = 0.5 * c * c, 0.5
    for _ in range(60):
        if abs(c) <= 1e-17 * a:
            break
        a, b, c = 0.5 * (a + b), math.sqrt(a * b), 0.5 * (a - b)
        weight *= 2.0
        total += weight * c * c
    k = math.pi / (2.0 * a)
    return k, k * (1.0 - total)


def _bisect(f, lo: float, hi: float) -> float:
    """Root of a function decreasing from > 0 at ``lo`` to < 0 at ``hi``, by bisection to round-off.

    (scipy.optimize would cost half a second of import time for one root.)"""
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if f(mid) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@lru_cache(maxsize=256)
def hertz_contact(
    normal_load: float,
    wheel_radius: float,
    rail_crown_radius: float,
    youngs_modulus: float,
    poisson: float,
    wheel_transverse_radius: float = math.inf,
) -> HertzContact:
    """Hertz's contact ellipse of a wheel on a rail of the same material.

    The relative curvatures are A = 1/(2 R_wheel) in the rolling direction and
    B = (1/R_crown + 1/R_wheel,transverse)/2 laterally (a conical tread has
    R_wheel,transverse = inf).  With e the eccentricity of the ellipse, K and E
    the complete elliptic integrals of the first and second kind (modulus e),
    and E* = E / (2 (1 - nu^2)) (Johnson, *Contact Mechanics*, 1985, sec. 4.2)::

        A_small / A_large = (K - E) / (E / (1 - e^2) - K)
        a_major^3 = 3 N (K - E) / (2 pi E* e^2 A_small),   a_minor = a_major sqrt(1 - e^2)

    where the major semi-axis lies across the smaller relative curvature A_small.

    Parameters
    ----------
    normal_load : float
        Wheel load N, newtons (> 0).
    wheel_radius : float
        Rolling radius of the wheel, m (> 0).
    rail_crown_radius : float
        Transverse radius of the rail head, m (> 0).
    youngs_modulus : float
        E of wheel and rail, Pa.
    poisson : float
        Poisson's ratio of wheel and rail.
    wheel_transverse_radius : float, optional
        Transverse radius of the wheel profile (inf for a cone), m.

    Returns
    -------
    HertzContact
    """
    for name, v in (("normal_load", normal_load), ("wheel_radius", wheel_radius),
                    ("rail_crown_radius", rail_crown_radius), ("E", youngs_modulus)):
        if not (v > 0 and math.isfinite(v)):
            raise ValueError(f"{name} must be a positive finite number, got {v!r}")
    if not (0.0 <= poisson < 0.5 + 1e-12):
        raise ValueError(f"poisson must be within 0 to 0.5, got {poisson!r}")
    if wheel_transverse_radius == 0 or math.isnan(wheel_transverse_radius):
        raise ValueError("wheel_transverse_radius must be non-zero (inf for a conical tread, negative for a "
                         "concave profile)")
    curv_x = 0.5 / wheel_radius
    curv_y = 0.5 * (1.0 / rail_crown_radius + (0.0 if math.isinf(wheel_transverse_radius)
                                               else 1.0 / wheel_transverse_radius))
    if curv_y <= 0:
        raise ValueError("the lateral relative curvature must be positive")
    e_star = youngs_modulus / (2.0 * (1.0 - poisson**2))
    small, large = min(curv_x, curv_y), max(curv_x, curv_y)
    ratio = small / large  # in (0, 1]
    if abs(ratio - 1.0) < 1e-12:
        major = (3.0 * normal_load / (8.0 * small * e_star)) ** (1.0 / 3.0)
        minor = major
    else:
        def f(e2):  # small/large as a function of e^2
            k, e = complete_elliptic(e2)
            return (k - e) / (e / (1.0 - e2) - k) - ratio

        e2 = _bisect(f, 0.0, 1.0)
        k, e = complete_elliptic(e2)
        major = (3.0 * normal_load * (k - e) / (2.0 * math.pi * e_star * e2 * small)) ** (1.0 / 3.0)
        minor = major * math.sqrt(1.0 - e2)
    # the major semi-axis lies across the smaller curvature
    a, b = (major, minor) if curv_x <= curv_y else (minor, major)
    if not (a > 0 and b > 0 and math.isfinite(a * b) and a * b > 0):
        raise ValueError(f"the contact ellipse is degenerate (semi-axes {a:.3g} m and {b:.3g} m from relative "
                         f"curvatures {curv_x:.3g} and {curv_y:.3g} 1/m): check the radii")
    p0 = 3.0 * normal_load / (2.0 * math.pi * a * b)
    return HertzContact(a=a, b=b, max_pressure=p0)
