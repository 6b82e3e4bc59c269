"""The nonlinear critical speed against exact answers.

* Normal forms given to the same shooting and continuation as plain ODEs: the supercritical Hopf
  normal form z' = (mu + i w) z - z |z|^2 (cycles of radius sqrt(mu), stable) and the Bautin form
  z' = (mu + i w) z + b z |z|^2 - z |z|^4 (a fold of cycles at mu = -b^2/4, radius sqrt(b/2);
  unstable inside, stable outside; the radial Floquet multiplier exp(T (2 b r^2 - 4 r^4))).
* The first Lyapunov coefficient against the normal form's closed form, 2 Re(c1) / w in the
  normalization q^H q = 1 (the cycle x = 2 Re(w q e^{iwt}) has |w|^2 = -mu / (w l1)), and against
  the amplitude of the computed branch near the Hopf point.
* One Floquet multiplier is 1 to 1e-6 on every orbit.
* On a vehicle: the branch leaves the Hopf point to the side its Lyapunov coefficient says, with
  the amplitude of the sqrt law; brute force finds hunting above the linear critical speed of a
  wheelset whose branch is vertical there, and none below; the command's JSON and refusals.
"""

import json
import math

import numpy as np
import pytest

from railstab import load_model, model_from_dict
from railstab.analysis.bifurcation import (OdeField, VehicleField, bifurcation, continue_branch,
                                           first_lyapunov_coefficient, first_orbit, hopf_point)
from railstab.errors import RequestError

pytest.importorskip("sksundae")

OMEGA = 2.0


def _normal_form(b: float, quintic: bool):
    def rhs(x, mu):
        r2 = x[0] ** 2 + x[1] ** 2
        g = mu + b * r2 - (r2 * r2 if quintic else 0.0)
        return np.array([x[0] * g - OMEGA * x[1], x[1] * g + OMEGA * x[0]])
    return OdeField(rhs, 2)


def _branch(field_, p_range, max_amplitude, start_amplitude=0.05):
    scale = np.ones(2)
    hopf = first_lyapunov_coefficient(field_, hopf_point(field_, 0.0, scale), scale)
    start = first_orbit(field_, hopf, start_amplitude, 0, 1, scale)
    return hopf, continue_branch(field_, start, p_range, 0, 1, scale, ds=0.05, ds_max=0.1, max_amplitude=max_amplitude)


def test_the_supercritical_hopf_normal_form_has_cycles_of_radius_sqrt_mu():
    hopf, branch = _branch(_normal_form(-1.0, quintic=False), (-0.1, 0.6), 0.75)
    assert hopf.kind == "supercritical"
    assert hopf.first_lyapunov_coefficient == pytest.approx(2 * -1.0 / OMEGA, rel=1e-4)
    assert hopf.omega == pytest.approx(OMEGA, rel=1e-9) and hopf.growth_slope == pytest.approx(1.0, rel=1e-6)
    assert len(branch.orbits) > 8 and not branch.folds
    for o in branch.orbits:
        assert o.amplitude == pytest.approx(math.sqrt(o.parameter), rel=1e-6)
        assert o.period == pytest.approx(2 * math.pi / OMEGA, rel=1e-9)
        assert o.stable and o.trivial < 1e-6
        # the radial multiplier exp(T d/dr (r (mu - r^2))) = exp(-2 mu T)
        assert o.max_floquet == pytest.approx(math.exp(-2 * o.parameter * o.period), rel=1e-5)


@pytest.mark.parametrize("b", [1.0, 0.6])
def test_the_bautin_form_folds_at_minus_b_squared_over_four(b):
    hopf, branch = _branch(_normal_form(b, quintic=True), (-1.0, 0.3), 1.1)
    assert hopf.kind == "subcritical"
    assert hopf.first_lyapunov_coefficient == pytest.approx(2 * b / OMEGA, rel=1e-4)
    assert len(branch.folds) == 1
    fold = branch.folds[0]
    assert fold.parameter == pytest.approx(-b * b / 4, abs=1e-6)
    assert fold.amplitude == pytest.approx(math.sqrt(b / 2), rel=1e-6)
    for o in branch.orbits:
        r, mu = o.amplitude, o.parameter
        assert mu == pytest.approx(r ** 4 - b * r * r, abs=1e-8)          # on the cycle: mu + b r^2 - r^4 = 0
        assert o.trivial < 1e-6
        radial = math.exp(o.period * (2 * b * r * r - 4 * r ** 4))
        assert o.max_floquet == pytest.approx(radial, rel=1e-5)
        if abs(r - math.sqrt(b / 2)) > 0.02:
            assert o.stable == (r > math.sqrt(b / 2))                       # unstable inside the fold, stable out
    # the sqrt law of the Hopf point against the computed small cycles
    small = [o for o in branch.orbits if o.amplitude < 0.12]
    for o in small:
        assert hopf.amplitude_near(o.parameter, 0) == pytest.approx(o.amplitude, rel=0.02 + o.amplitude ** 2 * 2)


def test_the_first_lyapunov_coefficient_is_invariant_under_a_quadratic_change_of_coordinates():
    # y = x + Q(x) of the normal form's x: the field in y has quadratic terms (B != 0, and C changes),
    # its first Lyapunov coefficient is the normal form's (the formula's every term is exercised)
    b = -0.7
    base = _normal_form(b, quintic=False)

    def q_map(x):
        return np.array([0.8 * x[0] ** 2 - 0.5 * x[0] * x[1], 0.3 * x[1] ** 2 + 0.9 * x[0] * x[1]])

    def dq(x):
        return np.array([[1.6 * x[0] - 0.5 * x[1], -0.5 * x[0]], [0.9 * x[1], 0.6 * x[1] + 0.9 * x[0]]])

    def rhs(y, mu):
        x = np.array(y, dtype=float)
        for _ in range(60):                      # x = y - Q(x), a contraction near 0
            x = y - q_map(x)
        return (np.eye(2) + dq(x)) @ base.rhs(x, mu)

    field_ = OdeField(rhs, 2)
    scale = np.ones(2)
    hopf = first_lyapunov_coefficient(field_, hopf_point(field_, 0.0, scale), scale)
    assert hopf.first_lyapunov_coefficient == pytest.approx(2 * b / OMEGA, rel=1e-3)


def test_the_first_lyapunov_coefficient_needs_a_smooth_field():
    field_ = VehicleField(load_model("wheelset", variant="nonlinear"))
    assert not field_.smooth and "Shen-Hedrick-Elkins" in field_.rough
    hopf = hopf_point(field_, 90.508, np.ones(field_.size))
    with pytest.raises(RequestError, match="smooth field"):
        first_lyapunov_coefficient(field_, hopf, np.ones(field_.size))


def _polach_wheelset():
    raw = dict(load_model("wheelset").raw)
    ws = dict(raw["wheelsets"][0], saturation={"law": "polach", "friction": 0.15, "normal_load": "66661 N"})
    return model_from_dict(dict(raw, wheelsets=[ws]), source="polach.toml")


def test_a_vehicle_branch_leaves_its_hopf_point_as_its_lyapunov_coefficient_says():
    from railstab.analysis.critical.solver import critical_speed

    model = _polach_wheelset()
    field_ = VehicleField(model)
    assert field_.smooth
    vc = critical_speed(model, 60, 120).critical.speed
    k, phase = field_.names.index("ws.y"), field_.names.index("ws.y'")
    hopf = hopf_point(field_, vc, np.ones(field_.size))
    q = np.abs(hopf.eigenvector)
    scale = np.maximum(q / q[k], 0.05) * 1e-3
    hopf = first_lyapunov_coefficient(field_, hopf, scale)
    assert hopf.kind == "subcritical"             # Polach's law saturates: the cycle exists below vc
    # the coefficient does not depend on the differences' step
    again = first_lyapunov_coefficient(field_, hopf_point(field_, vc, np.ones(field_.size)), scale, step=5e-3)
    assert again.first_lyapunov_coefficient == pytest.approx(hopf.first_lyapunov_coefficient, rel=1e-4)
    for amplitude in (1e-3, 2e-3):
        orbit = first_orbit(field_, hopf, amplitude, k, phase, scale)
        assert orbit.parameter < vc and orbit.trivial < 1e-3
        predicted = hopf.amplitude_near(orbit.parameter, k)
        assert predicted == pytest.approx(orbit.amplitude, rel=0.1)


def test_brute_force_brackets_the_speed_where_hunting_ends():
    # the saturated wheelset's branch rises nearly vertically from its Hopf point (90.51 m/s) to the
    # flanges, where it turns stable and goes on to higher speeds: hunting persists above, not below
    res = bifurcation("wheelset", 86.0, 96.0, variant="nonlinear", method="brute-force", brute_step=2.0)
    assert res.linear_critical_speed == pytest.approx(90.508, abs=1e-2)
    v1 = res.estimates["brute-force"]
    assert v1 is not None and res.linear_critical_speed <= v1 <= res.linear_critical_speed + 2.0
    branch = res.branches[0]
    assert branch["method"] == "brute-force" and all(a > 9.1e-3 for a in branch["amplitude"])   # in the flanges


def test_the_bifurcation_command(cli, tmp_path):
    code, out, err = cli("bifurcation", "wheelset", "--variant", "nonlinear", "--range", "88:94", "--method",
                         "brute-force", "--step", "3 m/s", "--format", "json", "--plot", tmp_path / "d.png")
    assert code == 0, err
    d = json.loads(out)
    for key in ("model", "variant", "linear_critical_speed", "hopf", "nonlinear_critical_speed", "method", "branches",
                "folds", "evaluations", "notes"):
        assert key in d
    assert d["method"] == "brute-force" and d["nonlinear_critical_speed"] == d["estimates"]["brute-force"]
    assert (tmp_path / "d.png").stat().st_size > 1000
    for argv, message in ((("--range", "94:88"), "--range"), (("--range", "80:90", "--coordinate", "ws.q"),
                                                              "unknown coordinate"),
                          (("--range", "80:90", "--step", "0"), "positive"),
                          (("--range", "80:90", "--disturbance", "1 m"), "beyond a disturbance"),
                          (("--range", "80:95", "--coordinate", "ws.spin"), "expected a displacement"),
                          (("--range", "80:95", "--variant", "nonlinear", "--coordinate", "ws.x"), "hardly moves"),
                          (("--range", "90:90.1", "--method", "ramp"), "at least 1 s"),
                          (("--range", "80:95", "--max-amplitude", "1e-9 m"), "0.1 mm to 100 mm")):
        code, out, err = cli("bifurcation", "wheelset", *argv)
        assert code == 2 and message in err and "Traceback" not in err, err
    code, out, err = cli("bifurcation", "cooperrider", "--range", "40:90")
    assert code == 2 and "forces are linear" in err and "Traceback" not in err


def test_period_doubling_and_torus_points_are_found_where_multipliers_leave_the_circle():
    from railstab.analysis.bifurcation.continuation import Branch
    from railstab.analysis.bifurcation.periodic import PeriodicOrbit

    def orbit(p, amp, *mults):
        return PeriodicOrbit(np.zeros(3), 1.0, p, amp, np.array((1.0,) + mults, dtype=complex))

    # a real multiplier from -0.9 to -1.1 between p = 10 and 11 (crossing at 10.5); a complex pair of
    # modulus 0.97 -> 1.05 between 12 and 13 (crossing at 12.375); a real positive one 0.995 -> 1.004 (noise
    # within the margin: no event)
    def pair(r):
        return r * np.exp(1j), r * np.exp(-1j)

    branch = Branch(orbits=[orbit(10, 1e-3, -0.9, *pair(0.9), 0.5), orbit(11, 2e-3, -1.1, *pair(0.95), 0.5),
                            orbit(12, 3e-3, -1.2, *pair(0.97), 0.5), orbit(13, 4e-3, -1.3, *pair(1.05), 0.5),
                            orbit(14, 5e-3, -1.3, *pair(1.05), 0.995), orbit(15, 6e-3, -1.3, *pair(1.05), 1.004)])
    events = branch.find_events()
    kinds = [(e["kind"], round(e["speed"], 6)) for e in events]
    assert ("period-doubling", 10.5) in kinds and ("torus", 12.375) in kinds and len(events) == 2


def test_the_quasi_linear_branch_follows_the_continued_one_on_the_bogie():
    # the nonlinear Cooperrider bogie: a supercritical branch whose cycles grow with the speed (the
    # creep saturating); its quasi-linearization (Shen-Hedrick-Elkins' describing function at each
    # amplitude) is an independent estimate of it, without time integration
    from railstab.analysis.bifurcation.quasilinear import describing_function, quasi_linear_branch
    from railstab.mechanics.contact.wheelrail import ShenHedrickElkins

    law = ShenHedrickElkins(8e6, 7e6, 0.15, 6e4)
    assert describing_function(law, 1e-6) == pytest.approx(1.0, abs=1e-6)
    assert describing_function(law, 30.0) == pytest.approx(4 / (math.pi * 30.0), rel=2e-2)   # Coulomb's 4/(pi u)
    res = bifurcation("cooperrider", 40.0, 90.0, variant="nonlinear", method="continuation", max_amplitude=1.3e-3)
    assert res.hopf.kind == "supercritical" and res.nonlinear_critical_speed == pytest.approx(res.linear_critical_speed)
    branch = res.branches[0]
    model = load_model("cooperrider", variant="nonlinear")
    amplitudes = np.array([0.5e-3, 1.0e-3])
    ql = quasi_linear_branch(model, 40.0, 90.0, "ws1.y", amplitudes)
    for a, v in zip(amplitudes, ql["speed"]):
        v_cont = np.interp(a, branch["amplitude"], branch["speed"])
        assert v == pytest.approx(v_cont, rel=1e-2)


def test_the_branch_does_not_depend_on_the_number_of_workers():
    # the monodromy's flows shared by two processes: the same code on the same inputs, the same branch
    kw = dict(variant="nonlinear", method="continuation", max_amplitude=0.6e-3)
    one = bifurcation("cooperrider", 40.0, 90.0, workers=1, **kw)
    two = bifurcation("cooperrider", 40.0, 90.0, workers=2, **kw)
    assert one.branches[0] == two.branches[0] and one.evaluations == two.evaluations


def test_quasi_linearization_of_a_model_with_a_default_variant():
    # paper-18-100 applies its default variant SAJ; the quasi-linear models are built from the variant applied
    res = bifurcation("paper-18-100", 1.0, 40.0, variant="nonlinear", method="quasi-linear", max_amplitude=5e-3)
    assert res.estimates["quasi-linear"] is not None


def _split_frame_bogie():
    """The nonlinear Cooperrider bogie with its frame cut in two halves joined by a rigid joint (y
    and yaw): the same vehicle, written with constraints."""
    raw = load_model("cooperrider").raw
    bodies = [dict(b) for b in raw["bodies"]]
    frame = next(b for b in bodies if b["name"] == "frame")
    half = dict(frame, name="frame-b", label="the frame's other half", mass="1459.45 kg", yaw_inertia="3390 kg*m^2")
    frame.update(mass="1459.45 kg", yaw_inertia="3390 kg*m^2")
    joint = {"name": "frame-joint", "between": ["frame", "frame-b"], "rigid": ["y", "yaw"]}
    return model_from_dict(dict(raw, bodies=bodies + [half], connections=list(raw["connections"]) + [joint]),
                           source="split-frame.toml", variant="nonlinear")


def test_a_constrained_model_is_shot_in_independent_coordinates_that_meet_its_constraints():
    field_ = VehicleField(_split_frame_bogie(), independent=["ws1.y"])
    assert field_.dependent.size == 2 and "ws1.y" in field_.names and "ws1.y'" in field_.names
    rng = np.random.default_rng(3)
    x = 1e-3 * rng.standard_normal(field_.size)
    q, v, u = field_.split(x)
    assert np.abs(field_.dae.constraints(q)).max() < 1e-14
    assert np.abs(field_.dae.constraint_jacobian(q) @ v).max() < 1e-14
    assert np.array_equal(field_.state(q, v, u), x)        # the chart's inverse reads x back exactly
    # a coordinate the constraints fix cannot be the amplitude coordinate
    raw = load_model("wheelset").raw
    held = model_from_dict(dict(raw, constraints=[{"name": "held", "terms": {"ws.y": 1.0}}]), source="held.toml")
    with pytest.raises(RequestError, match="the constraints fix ws.y"):
        VehicleField(held, independent=["ws.y"])


@pytest.mark.parametrize("name, speed", [("paper-18-100", 27.78), ("manchester-3d", 40.0)])
def test_the_field_of_a_constrained_model_has_the_linear_analysis_eigenvalues(name, speed):
    # the field's Jacobian (finite differences of the accelerations in independent coordinates)
    # against the linear analysis (the projector formulation on all coordinates with L): every
    # non-zero eigenvalue of one is an eigenvalue of the other; the zero ones (the spins, the
    # translation along the track, the rolling) are the symmetries the field pins
    from railstab.analysis.bifurcation.hopf import _jacobian
    from railstab.analysis.modal import modes

    model = load_model(name)
    field_ = VehicleField(model, independent=["ws1.y"])
    field_eig = np.linalg.eigvals(_jacobian(field_, np.zeros(field_.size), speed, np.ones(field_.size)))
    linear = np.array([m.eigenvalue for m in modes(model, speed=speed).modes])
    linear = linear[np.abs(linear) > 1e-3]
    assert field_eig.size == linear.size
    for lam in linear:
        assert np.abs(field_eig - lam).min() < 1e-4 * abs(lam)
    assert np.abs(field_eig).min() > 1e-3                     # no neutral direction left


def test_the_same_bogie_with_and_without_constraints_has_the_same_periodic_orbits():
    # a second formulation: the split frame's orbit of 1 mm (the chart, the constrained DAE) is the
    # one-piece frame's
    from railstab.analysis.critical.solver import critical_speed

    out = []
    for model in (load_model("cooperrider", variant="nonlinear"), _split_frame_bogie()):
        field_ = VehicleField(model, independent=["ws1.y"])
        k, phase = field_.names.index("ws1.y"), field_.names.index("ws1.y'")
        hopf = hopf_point(field_, critical_speed(model, 40, 90).critical.speed, np.ones(field_.size))
        q = np.abs(hopf.eigenvector)
        orbit = first_orbit(field_, hopf, 1e-3, k, phase, np.maximum(q / q[k], 0.05) * 1e-3)
        assert orbit.trivial < 1e-4 and orbit.residual < 1e-6
        out.append(orbit)
    one, split = out
    assert split.parameter == pytest.approx(one.parameter, rel=1e-6)
    assert split.period == pytest.approx(one.period, rel=1e-6)
    assert split.max_floquet == pytest.approx(one.max_floquet, abs=2e-3)


def test_the_flows_and_the_field_hold_the_rolling_speed_alike():
    # the 18-100 can roll faster along the track with no force: the drive that holds its speed acts
    # in the IDA flows (the DAE with the drive's multiplier) as in the field's right-hand side (the
    # accelerations' saddle system with it): a flow equals the integral of the right-hand side
    # (Radau), where taking the drift out at the period's end only was off by 8.5e-6 after 0.5 s
    from scipy.integrate import solve_ivp

    field_ = VehicleField(load_model("paper-18-100"), independent=["ws1.y"])
    assert field_.held and field_.drive is not None
    x0 = np.zeros(field_.size)
    x0[field_.names.index("ws1.y")], x0[field_.names.index("ws2.y")] = 4e-3, -2e-3
    # the drive holds the car body's x rate (free, it drifts: the vehicle rolls faster or slower)
    from railstab.analysis.simulation.solvers import IDAIntegrator

    k = field_.drive[0]
    for drive, held in ((field_.drive, True), (None, False)):
        rates = []
        IDAIntegrator(field_.dae, 6.0, rtol=1e-9, atol=1e-12, drive=drive).run(
            np.linspace(0.0, 0.5, 6), *field_.split(x0), lambda i, t, q, v, u, lam: rates.append(v[k]))
        assert (np.abs(rates).max() < 1e-9) == held and (np.abs(rates).max() > 1e-6) != held
    end = field_.flow(x0, 0.5, 6.0)
    ref = solve_ivp(lambda t, x: field_.rhs(x, 6.0), (0.0, 0.5), x0, method="Radau", rtol=1e-8, atol=1e-11).y[:, -1]
    assert np.abs(end - ref).max() < 3e-6 * np.abs(ref).max()


def test_deflating_the_trivial_multiplier_resolves_a_fold_multiplier_near_one():
    # M = S J S^-1 with the trivial multiplier 1 and a fold's 1 + 3e-4 in a near-Jordan pair, and
    # errors of 1e-6 (a finite-difference monodromy): the fold's multiplier, known by construction,
    # from M's eigenvalues is off by about sqrt(1e-6); deflated with the exact flow direction it is
    # off by about 1e-6, and it decides the stability (outside the circle) every time
    from railstab.analysis.bifurcation.periodic import nontrivial_multipliers

    rng = np.random.default_rng(0)
    n, delta, eps = 8, 3e-4, 1e-6
    jordan = np.diag(np.r_[1.0, 1.0 + delta, rng.uniform(0.2, 0.8, n - 2)])
    jordan[0, 1] = 1.0
    s = rng.standard_normal((n, n))
    mono = s @ jordan @ np.linalg.inv(s)
    plain, deflated = [], []
    for _ in range(100):
        noisy = mono + eps * np.abs(mono).max() * rng.standard_normal((n, n))
        w = np.linalg.eigvals(noisy)
        w = np.delete(w, int(np.argmin(np.abs(w - 1.0))))
        plain.append(np.abs(w - (1 + delta)).min())
        others = nontrivial_multipliers(noisy, s[:, 0], np.ones(n))
        deflated.append(np.abs(others - (1 + delta)).min())
        assert np.abs(others).max() > 1.0
    assert np.median(plain) > 1e-3 and np.median(deflated) < 5e-5


def test_a_turn_where_no_multiplier_crosses_one_is_not_a_fold():
    # the orbits two steps before and after a fold have one multiplier more (or less) outside the
    # circle; at a corner of a non-smooth law (a flange) the branch can turn with both sides stable
    from railstab.analysis.bifurcation.continuation import Fold, _crossed
    from railstab.analysis.bifurcation.periodic import PeriodicOrbit

    def orbit(p, mu):
        return PeriodicOrbit(np.zeros(2), 1.0, p, 1.0, np.array([1.0, mu], dtype=complex),
                             others=np.array([mu], dtype=complex))

    orbits = [orbit(1.0, 1.2), orbit(0.9, 1.1), orbit(0.85, 1.01), orbit(0.86, 0.99), orbit(0.9, 0.9), orbit(1.0, 0.8),
              orbit(1.1, 0.7), orbit(1.2, 0.8), orbit(1.15, 0.8), orbit(1.1, 0.7)]
    real, corner = Fold(0.85, 1.0, 1.0, index=3), Fold(1.2, 1.0, 1.0, index=8)
    assert _crossed([real, corner], orbits) == [real]
