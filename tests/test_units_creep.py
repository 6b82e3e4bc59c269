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


@pytest.mark.parametrize("row", _csv_rows())
def test_kalker_reproduces_table_nodes(row):
    # every node, for the three Poisson ratios: at 0.25 and 0.5, C11 and C22 differ, so a swap shows
    c11, c22 = kalker_coefficients(float(row["a_over_b"]), float(row["poisson"]))
    assert c11 == pytest.approx(float(row["C11"]), rel=1e-9)
    assert c22 == pytest.approx(float(row["C22"]), rel=1e-9)


@pytest.mark.parametrize("a_over_b, nu, c11, c22", [
    # Kalker (1990), Table E.3, as quoted in the project's reference data (a circle and a/b = 0.1)
    (1.0, 0.25, 4.12, 3.67), (1.0, 0.5, 5.20, 3.98), (0.1, 0.25, 3.31, 2.52), (0.1, 0.5, 4.85, 2.53)])
def test_kalker_against_published_values(a_over_b, nu, c11, c22):
    assert kalker_coefficients(a_over_b, nu) == pytest.approx((c11, c22), rel=1e-12)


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


def test_a_concave_wheel_whose_curvatures_are_equal_touches_in_a_circle():
    # a hollow (concave, negative transverse radius) wheel tread on a rail crown of smaller radius:
    # with 1/R_t = 1/R_w - 1/R_r the lateral relative curvature (1/R_r + 1/R_t)/2 equals the rolling
    # one 1/(2 R_w), so the contact is a circle of radius (3 N R_w / (4 E*))^(1/3) (Johnson, eq. 4.22)
    n, rw, rr, e, nu = 9e4, 0.46, 0.3, 2.1e11, 0.3
    rt = 1 / (1 / rw - 1 / rr)
    assert rt < 0
    c = hertz_contact(n, rw, rr, e, nu, wheel_transverse_radius=rt)
    expected = (3 * n * rw / (4 * e / (2 * (1 - nu**2)))) ** (1 / 3)
    assert (c.a, c.b) == pytest.approx((expected, expected), rel=1e-9)


@pytest.mark.parametrize("rt", [-1.2, -0.5, 2.0])
def test_a_wheel_of_finite_transverse_radius_satisfies_both_curvature_equations(rt):
    # Johnson (1985) eqs. 4.39 with the lateral relative curvature B = (1/R_r + 1/R_t) / 2: a concave
    # tread (R_t < 0) widens the ellipse laterally, a convex one (R_t > 0) narrows it
    n, rw, rr, e, nu = 80e3, 0.46, 0.3, 2.1e11, 0.3
    c = hertz_contact(n, rw, rr, e, nu, wheel_transverse_radius=rt)
    flat = hertz_contact(n, rw, rr, e, nu)
    e_star = e / (2 * (1 - nu**2))
    big, small = max(c.a, c.b), min(c.a, c.b)
    ecc2 = 1 - (small / big) ** 2
    k, ee = ellipk(ecc2), ellipe(ecc2)
    p0 = 3 * n / (2 * math.pi * c.a * c.b)
    a_curv = p0 * small / (e_star * ecc2 * big**2) * (k - ee)
    b_curv = p0 * small / (e_star * ecc2 * big**2) * ((big / small) ** 2 * ee - k)
    curv_x, curv_y = 0.5 / rw, 0.5 * (1 / rr + 1 / rt)
    assert a_curv == pytest.approx(min(curv_x, curv_y), rel=1e-9)
    assert b_curv == pytest.approx(max(curv_x, curv_y), rel=1e-9)
    assert (c.b > flat.b) == (rt < 0)


def test_the_elliptic_integrals_of_the_hertz_ellipse():
    from railstab.mechanics.contact.creep import complete_elliptic

    for m in (0.0, 1e-9, 0.3, 0.7, 0.95, 0.999999):
        k, e = complete_elliptic(m)
        assert (k, e) == pytest.approx((ellipk(m), ellipe(m)), rel=1e-13)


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


def test_a_degenerate_contact_ellipse_is_refused_not_divided_by():
    # a wheel radius of 1e-208 m: the ellipse collapses to a line in floating point
    with pytest.raises(ValueError, match="degenerate"):
        hertz_contact(60e3, 3.7e-208, 0.3, 2.1e11, 0.3)
