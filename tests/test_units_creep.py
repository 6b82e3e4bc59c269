"""Units, Kalker's table and Hertz's contact ellipse against independent values."""

import math

import pytest
from scipy.special import ellipe, ellipk

from railstab.mechanics.contact.creep import hertz_contact, kalker_coefficients, shear_modulus
from railstab.errors import ModelError
from railstab.units import to_si


@pytest.mark.parametrize("text, dim, value", [
    ("100 km/h", "speed", 100 / 3.6),
    ("2 MN/m", "stiffness", 2e6),
    ("42 t", "mass", 42000.0),
    ("7 mm", "length", 0.007),
    ("11.75 tf", "force", 11750 * 9.80665),
    ("1 kN*m/rad", "angular_stiffness", 1000.0),
    ("210 GPa", "pressure", 2.1e11),
    (3.5, "mass", 3.5),
])
def test_units_convert_to_si(text, dim, value):
    assert to_si(text, dim) == pytest.approx(value, rel=1e-12)


@pytest.mark.parametrize("text, dim", [("3 kg", "stiffness"), ("fast", "speed"), ("1 m", "mass"),
                                       (float("nan"), "mass"), (float("inf"), "length"), ("nan kg", "mass"),
                                       (True, "mass"), ([1], "mass")])
def test_units_reject_wrong_dimension_and_non_numbers(text, dim):
    with pytest.raises(ModelError):
        to_si(text, dim, source="f.toml", key="k")


def _csv_rows():
    import csv
    from pathlib import Path

    path = Path(__file__).parents[1] / "src" / "railstab" / "data" / "kalker-table-e3.csv"
    return list(csv.DictReader(path.read_text().splitlines()))


@pytest.mark.parametrize("row", _csv_rows()[::3])
def test_kalker_reproduces_table_nodes(row):
    c11, c22 = kalker_coefficients(float(row["a_over_b"]), float(row["poisson"]))
    assert c11 == pytest.approx(float(row["C11"]), rel=1e-9)
    assert c22 == pytest.approx(float(row["C22"]), rel=1e-9)


def test_kalker_between_nodes_is_bracketed_and_continuous_at_circle():
    # between two tabulated ratios the value lies between the node values
    lo, hi = kalker_coefficients(0.4, 0.25), kalker_coefficients(0.5, 0.25)
    mid = kalker_coefficients(0.45, 0.25)
    assert min(lo[0], hi[0]) < mid[0] < max(lo[0], hi[0])
    # the two branches (a <= b, a > b) meet at a = b
    below, above = kalker_coefficients(1 - 1e-9, 0.3), kalker_coefficients(1 + 1e-9, 0.3)
    assert below == pytest.approx(above, rel=1e-7)
    # for nu = 0 Kalker's theory gives C11 = C22 (the table shows it at every node)
    for g in (0.15, 0.55, 0.95, 1.7, 7.0):
        c11, c22 = kalker_coefficients(g, 0.0)
        assert c11 == pytest.approx(c22, rel=1e-12)


@pytest.mark.parametrize("ratio, nu", [(0.05, 0.3), (20.0, 0.3), (1.0, 0.6), (1.0, -0.1), (-1.0, 0.3)])
def test_kalker_out_of_table_is_refused(ratio, nu):
    with pytest.raises(ValueError):
        kalker_coefficients(ratio, nu)


def test_hertz_sphere_limit_is_exact():
    # crossed cylinders of equal radius R (wheel rolling radius = crown radius) touch like a sphere of
    # radius R on a plane: a circle, a^3 = 3 N R / (4 E*) (Johnson 1985, eq. 4.22)
    n, r, e, nu = 1e5, 0.5, 2.1e11, 0.3
    c = hertz_contact(n, wheel_radius=r, rail_crown_radius=r, youngs_modulus=e, poisson=nu)
    e_star = e / (2 * (1 - nu**2))
    expected = (3 * n * r / (4 * e_star)) ** (1 / 3)
    assert c.a == pytest.approx(expected, rel=1e-12)
    assert c.b == pytest.approx(expected, rel=1e-12)
    assert c.max_pressure == pytest.approx(3 * n / (2 * math.pi * expected**2), rel=1e-12)


def test_hertz_ellipse_satisfies_both_curvature_equations():
    # Johnson (1985) eqs. 4.39: for a > b (a across the smaller curvature A)
    # A = p0 b /(E* e^2 a^2) (K - E),  B = p0 b /(E* e^2 a^2) ((a/b)^2 E - K),  N = 2/3 pi a b p0
    n, rw, rr, e, nu = 115e3, 0.4785, 0.3, 2.1e11, 0.3
    c = hertz_contact(n, rw, rr, e, nu)
    e_star = e / (2 * (1 - nu**2))
    big, small = max(c.a, c.b), min(c.a, c.b)
    ecc2 = 1 - (small / big) ** 2
    k, ee = ellipk(ecc2), ellipe(ecc2)
    p0 = 3 * n / (2 * math.pi * c.a * c.b)
    a_curv = p0 * small / (e_star * ecc2 * big**2) * (k - ee)
    b_curv = p0 * small / (e_star * ecc2 * big**2) * ((big / small) ** 2 * ee - k)
    curv_x, curv_y = 0.5 / rw, 0.5 / rr
    assert a_curv == pytest.approx(min(curv_x, curv_y), rel=1e-9)
    assert b_curv == pytest.approx(max(curv_x, curv_y), rel=1e-9)
    # the larger curvature (rail crown, lateral) gives the shorter semi-axis
    assert c.b < c.a


def test_hertz_close_to_greenwood_approximation():
    # Greenwood's approximation: sqrt(ab) ~ (3 N Re / (4 E*))^(1/3), Re = 1/(2 sqrt(AB)),
    # and b/a ~ (A/B)^(2/3) for a rolling direction of smaller curvature; within a few per cent
    n, rw, rr, e, nu = 60e3, 0.46, 0.3, 2.1e11, 0.3
    c = hertz_contact(n, rw, rr, e, nu)
    e_star = e / (2 * (1 - nu**2))
    a_c, b_c = 0.5 / rw, 0.5 / rr
    re = 1 / (2 * math.sqrt(a_c * b_c))
    assert math.sqrt(c.a * c.b) == pytest.approx((3 * n * re / (4 * e_star)) ** (1 / 3), rel=0.02)
    assert c.b / c.a == pytest.approx((a_c / b_c) ** (2 / 3), rel=0.05)


def test_shear_modulus():
    assert shear_modulus(2.6e11, 0.3) == pytest.approx(1e11)
