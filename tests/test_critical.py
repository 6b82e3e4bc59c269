"""Critical speed against independent results: Hurwitz, dense bisection, finite differences."""


import numpy as np
import pytest
from scipy.optimize import brentq

from railstab import assemble, formulate, load_model
from railstab import critical_speed
from railstab.linear.eigen import eig_lr, eigenvalue_derivatives
from railstab import spectrum

from conftest import build


def wheelset_on_springs(m, inertia, r, s, lam, f11, f22, ky, kpsi):
    return {
        "model": {"name": "2-dof wheelset"},
        "wheelsets": [{"name": "ws", "mass": m, "yaw_inertia": inertia, "spin_inertia": 1.0,
                       "dofs": ["y", "yaw"], "rolling_radius": r, "half_contact_distance": s,
                       "conicity": lam, "creep": {"f11": f11, "f22": f22}}],
        "connections": [{"name": "k", "between": ["ws", "ground"], "stiffness": {"y": ky, "yaw": kpsi}}],
    }


def hurwitz_critical_speed(m, inertia, r, s, lam, f11, f22, ky, kpsi, vmin, vmax):
    """From the equations of motion of the wheelset, written out here:

        m y'' + (2 f22 / V) y' + ky y - 2 f22 psi = 0
        I psi'' + (2 f11 s^2 / V) psi' + kpsi psi + (2 f11 lam s / r) y = 0

    characteristic polynomial a4 p^4 + a3 p^3 + a2 p^2 + a1 p + a0 with
    a4 = m I, a3 = m b + I a, a2 = m kpsi + a b + I ky, a1 = a kpsi + b ky,
    a0 = ky kpsi + 4 f11 f22 lam s / r  (a = 2 f22 / V, b = 2 f11 s^2 / V);
    all coefficients are positive, so by Hurwitz it is stable iff
    H = a3 a2 a1 - a4 a1^2 - a3^2 a0 > 0.
    """
    def h(v):
        a, b = 2 * f22 / v, 2 * f11 * s * s / v
        a4, a3 = m * inertia, m * b + inertia * a
        a2, a1 = m * kpsi + a * b + inertia * ky, a * kpsi + b * ky
        a0 = ky * kpsi + 4 * f11 * f22 * lam * s / r
        return a3 * a2 * a1 - a4 * a1 * a1 - a3 * a3 * a0
    grid = np.geomspace(vmin, vmax, 4000)
    vals = np.array([h(v) for v in grid])
    k = np.flatnonzero((vals[:-1] > 0) & (vals[1:] <= 0))[0]
    return brentq(h, grid[k], grid[k + 1], xtol=1e-14, rtol=1e-14)


PARAMS = [
    # m, I, r, s, lambda, f11, f22, ky, kpsi
    (1022.0, 678.0, 0.425, 0.75, 0.15, 1.3e7, 1.1e7, 3.6e6, 2.8e6),
    (1813.0, 1120.0, 0.46, 0.75, 0.05, 9e6, 8e6, 7.8e6, 6e6),
    (1400.0, 730.0, 0.4785, 0.79, 0.3, 1.5e7, 1.5e7, 2e6, 5e5),
    (500.0, 200.0, 0.3, 0.7, 0.1, 4e6, 3e6, 1e6, 4e6),
]


@pytest.mark.parametrize("params", PARAMS)
@pytest.mark.parametrize("method", ["nullspace", "projector"])
def test_wheelset_critical_speed_against_hurwitz(params, method):
    vmin, vmax = 1.0, 400.0
    expected = hurwitz_critical_speed(*params, vmin, vmax)
    res = critical_speed(build(wheelset_on_springs(*params)), vmin, vmax, tol=1e-8, method=method)
    assert res.status == "ok"
    assert res.critical_speed == pytest.approx(expected, rel=1e-7)
    assert res.critical.kind == "hopf" and res.critical.direction == "destabilising"
    assert abs(res.critical.eigenvalue.real) < 1e-9
    assert res.critical.label == "wheelset sway and hunting"


def test_default_tolerance_is_one_in_a_million_within_twelve_analyses():
    params = PARAMS[0]
    expected = hurwitz_critical_speed(*params, 1.0, 400.0)
    res = critical_speed(build(wheelset_on_springs(*params)), 10.0, 300.0)
    assert abs(res.critical_speed - expected) <= 1e-6 * expected
    assert res.evaluations <= 12


def dense_bisection(form, lo, hi, tol=1e-12):
    """The stability boundary by bisection on max Re p over the physical eigenvalues."""
    g = lambda v: spectrum(form, [v]).max_real[0]  # noqa: E731
    assert g(lo) < 0 < g(hi)
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("name, variant", [("cooperrider", None), ("rigid-bogie", None),
                                           ("rigid-bogie", "rigid-axleboxes"), ("paper-18-100", "SAJ")])
def test_newton_equals_dense_bisection(name, variant):
    model = load_model(name, variant=variant)
    res = critical_speed(model, 1.0, 120.0)
    form = formulate(assemble(model), "projector")
    c = res.critical_speed
    expected = dense_bisection(form, c * 0.97, c * 1.03)
    assert c == pytest.approx(expected, rel=1e-6)
    assert res.evaluations <= 14


def test_derivative_equals_finite_difference():
    model = load_model("cooperrider")
    form = formulate(assemble(model), "nullspace")
    v, h = 40.0, 1e-4
    w, vr, vl = eig_lr(form.state_matrix(v))
    d = eigenvalue_derivatives(form.derivative(v), w, vr, vl)
    wp = np.linalg.eigvals(form.state_matrix(v + h))
    wm = np.linalg.eigvals(form.state_matrix(v - h))
    checked = 0
    for p, dp in zip(w, d):
        if abs(p) < 1e-3:
            continue  # the zero cluster
        fp = wp[np.argmin(abs(wp - p))]
        fm = wm[np.argmin(abs(wm - p))]
        fd = (fp - fm) / (2 * h)
        assert dp == pytest.approx(fd, rel=1e-5, abs=1e-8 * abs(p))
        checked += 1
    assert checked >= 10


def test_a_dip_between_scan_points_is_found():
    # cooperrider: unstable from 63.1 to 85.7 m/s and again from 93 m/s; a range of 40-90 m/s is stable at
    # both ends and at the scan point in between (60 m/s): only the Hermite dip test finds the window
    res = critical_speed("cooperrider", 40.0, 90.0, all_crossings=True)
    dirs = [(round(c.speed, 1), c.direction) for c in res.crossings]
    assert dirs == [(63.1, "destabilising"), (85.7, "stabilising")]
    assert res.critical_speed == pytest.approx(63.126, rel=1e-4)


def test_stable_range_and_unstable_low_end():
    res = critical_speed("cooperrider", 10.0, 50.0)
    assert res.status == "stable-in-range" and res.critical_speed is None
    assert "no critical speed" in res.summary()
    res = critical_speed("cooperrider", 70.0, 80.0)
    assert res.status == "unstable-at-low-end" and res.critical_speed is None
    assert "already UNSTABLE" in res.summary()
    assert res.unstable_at_low_end


def test_zero_and_spurious_modes_never_make_a_crossing():
    # the paper's SAJ+SCX has 20 spurious and 4 zero eigenvalues at every speed
    res = critical_speed("paper-18-100", 1.0, 100.0, variant="SAJ+SCX", method="projector", all_crossings=True)
    ref = critical_speed("paper-18-100", 1.0, 100.0, variant="SAJ+SCX", method="nullspace", all_crossings=True)
    assert [round(c.speed, 5) for c in res.crossings] == [round(c.speed, 5) for c in ref.crossings]
    assert all(c.frequency_hz > 0 for c in res.crossings)


def test_bad_ranges_are_refused():
    from railstab import RequestError

    for lo, hi in [(0.0, 10.0), (10.0, 5.0), (-1.0, 3.0), (1.0, float("inf"))]:
        with pytest.raises(RequestError):
            critical_speed("wheelset", lo, hi)


from functools import lru_cache

from hypothesis import given, settings
from hypothesis import strategies as st

from railstab import CriticalSpeedSolver

_SOLVERS = {}


@lru_cache(maxsize=None)
def _first_crossing(name, lo=1.0, hi=120.0):
    """The first loss of stability of a bundled model, by bisection on max Re p over the physical
    eigenvalues of the projector's spectrum (a dense scan for the bracket): no search, no tracking."""
    form = formulate(assemble(load_model(name)), "projector")
    grid = np.geomspace(lo, hi, 600)
    g = spectrum(form, grid).max_real
    k = int(np.flatnonzero(g > 0)[0])
    return dense_bisection(form, grid[k - 1], grid[k])


@settings(max_examples=80, deadline=None, derandomize=True)
@given(st.sampled_from(["cooperrider", "rigid-bogie", "wheelset"]), st.floats(0.01, 0.95), st.floats(1.05, 6.0))
def test_first_crossing_is_found_whatever_the_range(name, lo_frac, hi_frac):
    # cooperrider re-stabilises at 85.7 m/s and loses stability again at 93 m/s: a coarse scan that
    # straddles the first window must not report the second crossing
    expected = _first_crossing(name)
    solver = _SOLVERS.setdefault(name, CriticalSpeedSolver(name))
    res = solver.solve(lo_frac * expected, hi_frac * expected)
    assert res.critical_speed == pytest.approx(expected, rel=2e-6)
    assert res.evaluations <= 20


# ----------------------------------------------------------------------------- review cases
def _uncoupled(extra):
    raw = wheelset_on_springs(*PARAMS[0])
    raw.setdefault("bodies", []).append({"name": "b", "mass": 1000.0, "dofs": ["y"]})
    raw["connections"].append({"name": "kb", "between": ["b", "ground"], "stiffness": {"y": extra[0]},
                               "damping": {"y": extra[1]}})
    return raw


@pytest.mark.parametrize("k, c", [(3.844e6, 124.0), (2.5e6, 50.0), (4.9e6, 700.0)])
@pytest.mark.parametrize("lo, hi", [(1.0, 400.0), (10.0, 300.0), (50.0, 120.0), (3.0, 95.0)])
def test_an_uncoupled_mode_near_the_hunting_frequency_does_not_fool_newton(k, c, lo, hi):
    # a separate lightly damped mass on a spring at about the hunting frequency: the wheelset's
    # critical speed must not change (Hurwitz)
    expected = hurwitz_critical_speed(*PARAMS[0], 1.0, 400.0)
    res = critical_speed(build(_uncoupled((k, c))), lo, hi)
    assert res.critical_speed == pytest.approx(expected, rel=2e-6)


def test_two_wheelsets_report_the_lower_critical_speed():
    a = wheelset_on_springs(*PARAMS[0])
    b = wheelset_on_springs(*PARAMS[0][:7], PARAMS[0][7] * 1.1, PARAMS[0][8] * 1.1)
    b["wheelsets"][0]["name"] = "ws2"
    b["connections"][0].update(name="k2", between=["ws2", "ground"])
    raw = {"model": {"name": "two"}, "wheelsets": a["wheelsets"] + b["wheelsets"],
           "connections": a["connections"] + b["connections"]}
    va = hurwitz_critical_speed(*PARAMS[0], 1.0, 400.0)
    vb = hurwitz_critical_speed(*PARAMS[0][:7], PARAMS[0][7] * 1.1, PARAMS[0][8] * 1.1, 1.0, 400.0)
    res = critical_speed(build(raw), 10.0, 300.0)
    assert res.critical_speed == pytest.approx(min(va, vb), rel=2e-6)


def test_every_reported_crossing_has_an_eigenvalue_on_the_axis():
    model = load_model("cooperrider")
    res = critical_speed(model, 0.0001, 10000.0, all_crossings=True)
    form = formulate(assemble(model), "nullspace")
    for c in res.crossings:
        s = spectrum(form, [c.speed])
        phys = s.eigenvalues[0][s.physical[0]]
        assert np.min(np.abs(phys.real) / np.abs(phys)) < 1e-5, c
    assert any(abs(c.speed - 112.403) < 0.01 for c in res.crossings)


def test_a_range_starting_at_the_critical_speed():
    from railstab import CriticalSpeedSolver

    s = CriticalSpeedSolver("wheelset")
    vc = s.solve(1.0, 100.0, tol=1e-12).critical_speed
    res = s.solve(vc, 100.0)
    assert res.status != "stable-in-range"


def test_a_failed_search_leaves_no_stale_state():
    from railstab import RequestError
    from railstab import CriticalSpeedSolver

    s = CriticalSpeedSolver("cooperrider")
    for _ in range(2):
        with pytest.raises(RequestError, match="vmax: the speed must be between 1e-06 and 100000 m/s"):
            s.solve(1.0, 2e5, all_crossings=True)
    assert s.solve(10.0, 100.0).critical_speed == pytest.approx(_first_crossing("cooperrider"), rel=2e-6)


def test_a_solver_from_a_formulation_equals_the_solver_of_the_model():
    from railstab import CriticalSpeedSolver, assemble, formulate, load_model
    from railstab.errors import RequestError

    model = load_model("cooperrider")
    own = CriticalSpeedSolver(model).solve(10.0, 100.0)
    made = CriticalSpeedSolver.from_formulation(model, formulate(assemble(model), "nullspace", deflated=True))
    other = made.solve(10.0, 100.0)
    assert other.critical_speed == own.critical_speed and other.evaluations == own.evaluations
    assert other.critical.label == own.critical.label
    with pytest.raises(RequestError, match="not made from this model"):
        CriticalSpeedSolver.from_formulation(load_model("paper-18-100", variant="SAJ"), made.formulation)


@pytest.mark.parametrize("name, variant, lo, hi", [("cooperrider", None, 10.0, 100.0),
                                                    ("paper-18-100", "SAJ", 1.0, 100.0)])
def test_the_searchs_derivative_at_the_crossing_equals_finite_differences(name, variant, lo, hi):
    # the search forms dp/dV from the family's products on the block where dA/dV is not zero;
    # here: central differences of the crossing eigenvalue of the full (projector) system
    model = load_model(name, variant=variant)
    c = critical_speed(model, lo, hi).critical
    form = formulate(assemble(model), "projector")
    h = 1e-4 * c.speed
    ends = []
    for v in (c.speed - h, c.speed + h):
        w = np.linalg.eigvals(form.state_matrix(v))
        ends.append(w[np.argmin(abs(w - c.eigenvalue))])
    fd = (ends[1] - ends[0]) / (2 * h)
    assert c.derivative == pytest.approx(fd, rel=1e-5)
    assert c.derivative.real > 0        # destabilising
