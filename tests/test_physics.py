"""The method against analytic solutions and limits, independent of the code under test."""

import math

import numpy as np
import pytest

from railstab import assemble, modes

from conftest import build, free_wheelset, match_eigenvalues, oscillator


def physical(model, speed, method):
    res = modes(model, speed=speed, method=method)
    return np.array([m.eigenvalue for m in res.physical]), res


@pytest.mark.parametrize("method", ["projector", "nullspace"])
@pytest.mark.parametrize("m, k, c", [(10.0, 1000.0, 0.0), (250.0, 4e6, 3e3), (2.0, 50.0, 9.0)])
def test_mass_spring_damper_against_analytic_frequency_and_damping(method, m, k, c):
    model = build(oscillator(mass=m, stiffness=k, damping=c))
    p, res = physical(model, 10.0, method)
    omega = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    expected = [complex(-zeta * omega, omega * math.sqrt(1 - zeta**2)),
                complex(-zeta * omega, -omega * math.sqrt(1 - zeta**2))]
    assert match_eigenvalues(p, expected).max() < 1e-10 * omega
    top = res.physical[0]
    assert top.frequency_hz == pytest.approx(omega * math.sqrt(1 - zeta**2) / (2 * math.pi), rel=1e-10)
    if c:
        assert top.damping_ratio == pytest.approx(zeta, rel=1e-10)


def test_yaw_on_two_longitudinal_springs_uses_the_lever_arm():
    # a point [0, b] moves by x - b psi: two longitudinal springs k at y = +-b give k_yaw = 2 k b^2
    k, b, inertia = 2e6, 0.8, 500.0
    raw = {"model": {"name": "yaw", "speed": 1.0},
           "bodies": [{"name": "f", "mass": 1.0, "yaw_inertia": inertia, "dofs": ["yaw"]}],
           "connections": [{"name": f"s{i}", "between": ["f", "ground"], "at": [[0, sb], [0, sb]],
                            "stiffness": {"x": k}} for i, sb in enumerate((b, -b))]}
    p, _ = physical(build(raw), 1.0, "projector")
    assert sorted(abs(p.imag)) == pytest.approx([math.sqrt(2 * k * b * b / inertia)] * 2, rel=1e-12)


@pytest.mark.parametrize("method", ["projector", "nullspace"])
def test_rigid_pivot_against_hand_reduced_system(method):
    # a bar with y and yaw, pinned laterally to the ground at x = a, a lateral spring k at x = c.
    # Hand-reduced: y = -a psi, so I_pivot = I + m a^2 and k_eff = k (c - a)^2.
    m, inertia, a, c, k = 120.0, 40.0, 0.7, -1.1, 3e5
    raw = {"model": {"name": "pivot", "speed": 1.0},
           "bodies": [{"name": "bar", "mass": m, "yaw_inertia": inertia, "dofs": ["y", "yaw"]}],
           "connections": [
               {"name": "pin", "between": ["bar", "ground"], "at": [[a, 0], [a, 0]], "rigid": ["y"]},
               {"name": "spring", "between": ["bar", "ground"], "at": [[c, 0], [c, 0]], "stiffness": {"y": k}}]}
    p, res = physical(build(raw), 1.0, method)
    omega = math.sqrt(k * (c - a) ** 2 / (inertia + m * a * a))
    assert len(p) == 2
    assert sorted(abs(p.imag)) == pytest.approx([omega, omega], rel=1e-10)
    assert abs(p.real).max() < 1e-9 * omega
    if method == "projector":
        assert res.counts() == {"physical": 2, "zero": 0, "spurious": 2}
        # the shape obeys the constraint y = -a psi
        shape = res.physical[0].shape
        assert shape[0] == pytest.approx(-a * shape[1], rel=1e-9)


@pytest.mark.parametrize("method", ["projector", "nullspace"])
def test_rigid_joint_of_two_masses_is_one_mass(method):
    m1, m2, k1, k2 = 30.0, 70.0, 1e4, 3e4
    raw = {"model": {"name": "two", "speed": 1.0},
           "bodies": [{"name": "a", "mass": m1, "dofs": ["x"]}, {"name": "b", "mass": m2, "dofs": ["x"]}],
           "connections": [
               {"name": "ka", "between": ["a", "ground"], "stiffness": {"x": k1}},
               {"name": "kb", "between": ["b", "ground"], "stiffness": {"x": k2}},
               {"name": "joint", "between": ["a", "b"], "rigid": ["x"], "stiffness": {"x": 123.0}}]}
    p, _ = physical(build(raw), 1.0, method)
    assert sorted(abs(p.imag)) == pytest.approx([math.sqrt((k1 + k2) / (m1 + m2))] * 2, rel=1e-12)


def test_free_wheelset_tends_to_klingel_frequency_with_error_inverse_to_creep():
    # Klingel: kinematic hunting at omega = V sqrt(lambda / (r s)) when creep forces dominate inertia
    v, lam, r, s = 30.0, 0.2, 0.45, 0.75
    klingel = v * math.sqrt(lam / (r * s))
    errors, freq_errors = [], []
    coefs = [1e8, 1e9, 1e10]
    for f in coefs:
        p, _ = physical(build(free_wheelset(f=f, conicity=lam, r=r, s=s)), v, "projector")
        osc = p[np.abs(p.imag) > 0]
        near = osc[np.argmin(abs(osc - 1j * klingel))]
        errors.append(abs(near - 1j * klingel) / klingel)   # complex distance: the real part is first order
        freq_errors.append(abs(abs(near.imag) - klingel) / klingel)
    assert errors[-1] < 1e-3
    slope = np.polyfit(np.log(coefs), np.log(errors), 1)[0]
    assert slope == pytest.approx(-1.0, abs=0.05)
    # the frequency itself converges one order faster (second order in 1/f)
    assert np.polyfit(np.log(coefs), np.log(freq_errors), 1)[0] == pytest.approx(-2.0, abs=0.1)


def test_free_wheelset_kinematic_mode_has_klingel_yaw_to_sway_ratio():
    v, lam, r, s = 30.0, 0.2, 0.45, 0.75
    res = modes(build(free_wheelset(f=1e10, conicity=lam, r=r, s=s)), speed=v)
    osc = [m for m in res.physical if m.eigenvalue.imag > 0][0]
    y, psi = osc.shape
    # kinematic: y' = V psi -> |psi| / |y| = omega / V = sqrt(lambda / (r s)), psi leads y by 90 degrees
    assert abs(psi) / abs(y) == pytest.approx(math.sqrt(lam / (r * s)), rel=1e-3)
    assert np.angle(psi / y) == pytest.approx(math.pi / 2, abs=1e-3)


def test_wheelset_on_springs_creep_matrices_are_wickens_form():
    # Wickens' linear wheelset: F[y,y] = 2 f22 / V, F[psi,psi] = 2 f11 s^2 / V,
    # K[y,psi] = -2 f22, K[psi,y] = 2 f11 lambda s / r  (convention of docs/conventions.md)
    raw = free_wheelset(f=1e7, conicity=0.1, r=0.5, s=0.75, dofs=("x", "y", "spin", "yaw"))
    raw["wheelsets"][0]["creep"] = {"f11": 9e6, "f22": 8e6}
    sm = assemble(build(raw))
    ix = {c.split(".")[1]: i for i, c in enumerate(sm.coordinates)}
    f1, k = sm.creep_damping, sm.creep_stiffness
    f11, f22, lam, r, s = 9e6, 8e6, 0.1, 0.5, 0.75
    assert f1[ix["y"], ix["y"]] == pytest.approx(2 * f22)
    assert f1[ix["yaw"], ix["yaw"]] == pytest.approx(2 * f11 * s * s)
    assert f1[ix["x"], ix["x"]] == pytest.approx(2 * f11)
    assert f1[ix["x"], ix["spin"]] == pytest.approx(2 * f11 * r)
    assert f1[ix["spin"], ix["spin"]] == pytest.approx(2 * f11 * r * r)
    assert f1[ix["x"], ix["yaw"]] == 0.0
    assert k[ix["y"], ix["yaw"]] == pytest.approx(-2 * f22)
    assert k[ix["yaw"], ix["y"]] == pytest.approx(2 * f11 * lam * s / r)
    # a wheelset displaced to the left (y > 0) is steered back: negative yaw moment
    assert -(k @ np.eye(4)[ix["y"]])[ix["yaw"]] < 0
    # a wheelset heading left (psi > 0) is pushed left by the lateral creep force
    assert -(k @ np.eye(4)[ix["yaw"]])[ix["y"]] > 0


def test_gravitational_stiffness_adds_to_k():
    raw = free_wheelset()
    raw["wheelsets"][0]["gravitational_stiffness"] = {"lateral": "1 MN/m", "yaw": "-2 kN*m/rad"}
    base = assemble(build(free_wheelset())).creep_stiffness
    with_g = assemble(build(raw)).creep_stiffness
    assert np.allclose(with_g - base, np.diag([1e6, -2e3]))


def test_spin_coordinate_gives_a_zero_eigenvalue():
    # phi enters only through its derivative: one zero eigenvalue per wheelset with spin
    raw = free_wheelset(dofs=("x", "y", "spin", "yaw"))
    raw["connections"] = [{"name": "k", "between": ["ws", "ground"],
                           "stiffness": {"x": 1e6, "y": 1e6, "yaw": 1e6}}]
    res = modes(build(raw), speed=20.0)
    assert res.counts()["zero"] == 1
    assert res.formulation.physical_zeros == 1
