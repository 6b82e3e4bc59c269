"""The study fast path (railstab.study.parametric and evaluate) against independent results:
the model rebuilt at each point (validation + assembly + formulation: the same numbers, bit for
bit), the one-model API (the same records, exactly), and Hurwitz's criterion for the 2-dof wheelset."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from railstab import CriticalSpeedSolver, load_model
from railstab.analysis.critical import search
from railstab.linear.formulation import InverseSpeedFamily, formulate
from railstab.mechanics.assembly import assemble
from railstab.study import evaluate_points, run_study
from railstab.study.evaluate import CriticalSpeeds, deflated_points
from railstab.study.parametric import NotParametric, ParametricSystem

from conftest import build
from test_critical import PARAMS, hurwitz_critical_speed, wheelset_on_springs

WHEELSET_NAMES = ["wheelsets.ws.mass", "wheelsets.ws.yaw_inertia", "wheelsets.ws.conicity",
                  "wheelsets.ws.creep.f11", "wheelsets.ws.creep.f22", "connections.k.stiffness.y",
                  "connections.k.stiffness.yaw"]


MATRICES = ("mass", "damping", "stiffness", "creep_damping", "creep_stiffness")


def _rebuilt(model, names, point):
    return model.with_overrides(list(zip(names, map(float, point))))


def _assert_matrices_are_the_rebuilt_models(model, names, pts):
    system = ParametricSystem(model, names)
    got = system.matrices(np.asarray(pts, dtype=float))
    assert got.valid.all()
    for i, p in enumerate(pts):
        sm = assemble(_rebuilt(model, names, p))
        for k in MATRICES:
            assert np.array_equal(got.matrices[k][i], getattr(sm, k)), k
        lmat = got.constraints if got.constraints.ndim == 2 else got.constraints[i]
        assert np.array_equal(lmat, sm.constraints)
    return system


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.lists(st.floats(0.3, 3.0), min_size=7, max_size=7), st.integers(0, 3))
def test_matrices_equal_the_rebuilt_model(factors, case):
    """Every varied field, scaled at random: M, B, C, F1, K equal the rebuilt model's, bit for bit."""
    model = build(wheelset_on_springs(*PARAMS[case]))
    base = np.array([PARAMS[case][i] for i in (0, 1, 4, 5, 6, 7, 8)])
    _assert_matrices_are_the_rebuilt_models(model, WHEELSET_NAMES, [base * np.array(factors)])


def test_paper_model_matrices_with_constraints_and_wildcards():
    m = load_model("paper-18-100", variant="SAJ")
    names = ["conicity", "connections.springset-*.stiffness.y", "bodies.carbody.mass"]
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0.02, 0.3, 5), rng.uniform(1e6, 1e7, 5), rng.uniform(5e3, 2e4, 5)])
    _assert_matrices_are_the_rebuilt_models(m, names, pts)


# Test models: masses, inertias, radius, contact distance and springs are those of the bundled
# wheelset model (DTU Cooperrider parameter set, see src/railstab/models/wheelset.toml); the creep
# coefficients f11, f22 are round values of the size of its Kalker coefficients, chosen.
NEGATED = """
[model]
name = "negated"
[parameters]
kg = "2e5 N/m"
[[wheelsets]]
name = "ws"
mass = 1022.0
yaw_inertia = 678.0
spin_inertia = 80.0
dofs = ["y", "yaw"]
rolling_radius = 0.425
half_contact_distance = 0.75
conicity = 0.15
creep = { f11 = 1.3e7, f22 = 1.1e7 }
gravitational_stiffness = { lateral = "-kg" }
[[connections]]
name = "k"
between = ["ws", "ground"]
stiffness = { y = 3.6e6, yaw = 2.8e6 }
"""


def test_a_parameter_entering_with_a_minus_sign(tmp_path):
    path = tmp_path / "negated.toml"
    path.write_text(NEGATED)
    m = load_model(str(path))
    system = _assert_matrices_are_the_rebuilt_models(m, ["kg"], [[5e5]])
    assert [(s.element, s.field, s.sign) for s in system.settings] == [("wheelsets[ws]", "gravitational_lateral", -1.0)]
    assert assemble(m.with_overrides([("kg", 5e5)])).creep_stiffness[0, 0] == -5e5


@pytest.mark.parametrize("names, why", [
    (["conicity", "wheelsets.*.conicity"], "both"),  # one field set twice
    (["connections.springset-L.between"], "number"),
    (["model.speed"], "not a field"),
])
def test_names_that_set_no_element_field_or_one_field_twice_are_refused(names, why):
    with pytest.raises(NotParametric, match=why):
        ParametricSystem(load_model("paper-18-100", variant="SAJ"), names)


@pytest.mark.parametrize("name, variant, names, values", [
    # Hertz contact and rolling radius of both wheelsets (loaded against empty: the normal load)
    ("paper-18-100", "SAJ", ["wheel_radius", "conicity"], [[0.45, 0.05], [0.5, 0.1], [0.4785, 0.2]]),
    # a grid: the rebuilt wheelsets are reused, the conicity applied as a coefficient on top
    ("paper-18-100", "SAJ", ["conicity", "wheel_radius"], [[0.05, 0.45], [0.1, 0.45], [0.2, 0.45], [0.1, 0.5]]),
    ("paper-18-100", "SAJ", ["wheelsets.*.creep.hertz.normal_load", "spring_set_lateral"],
     [[5e4, 4e6], [1.1e5, 6e6], [8e4, 5.4e6]]),
    # geometry of elastic connections (SF: the axle boxes are springs)
    ("paper-18-100", "SF", ["semi_wheelbase", "journal_half_spacing"], [[0.8, 1.0], [1.0, 1.1], [0.925, 1.018]]),
    ("cooperrider", None, ["a", "conicity"], [[1.0, 0.1], [1.5, 0.2], [1.2, 0.15]]),
    ("cooperrider", None, ["u2", "s1", "k1"], [[1.0, 0.5, 2e6], [1.3, 0.8, 1e6], [1.074, 0.62, 1.823e6]]),
])
def test_rebuilt_elements_give_the_rebuilt_model(name, variant, names, values):
    m = load_model(name, variant=variant)
    if names[0] not in m.parameters and "." not in names[0]:
        pytest.skip(f"{name} has no parameter {names[0]}")
    system = _assert_matrices_are_the_rebuilt_models(m, names, values)
    assert system.rebuilt
    assert _compare_with_solver(m, names, np.array(values), 1.0, 100.0) <= {"ok", "stable-in-range",
                                                                             "unstable-at-low-end"}


def test_a_value_the_model_refuses_in_a_rebuilt_element_is_left_to_the_rebuild():
    names = ["wheel_radius"]
    pts = [[0.45], [-0.1], [0.5]]
    fast = evaluate_points("paper-18-100", "SAJ", (), names, pts, 1.0, 100.0)
    slow = evaluate_points("paper-18-100", "SAJ", (), names, pts, 1.0, 100.0, fast=False)
    assert [r["status"] for r in fast] == [r["status"] for r in slow]
    assert fast[1]["status"].startswith("error") and not fast[1].get("_fast")
    assert fast[0].get("_fast") and fast[2].get("_fast")
    for a, b in zip(fast, slow):
        if b["critical_speed"] is not None:
            assert a["critical_speed"] == pytest.approx(b["critical_speed"], rel=2e-6)
            assert a["label"] == b["label"]


def _assert_families_are_the_rebuilt_models(m, names, pts):
    system = ParametricSystem(m, names)
    groups, ok, _ = deflated_points(system, np.asarray(pts, dtype=float))
    assert ok.all()
    for points, group in groups:
        for t, i in enumerate(points):
            form = formulate(assemble(_rebuilt(m, names, pts[i])), "nullspace").deflate()
            assert group.family.cluster == form.family.cluster
            assert np.array_equal(group.family.constant[t], form.family.constant[0])
            assert np.array_equal(group.family.inverse_speed[t], form.family.inverse_speed[0])
    return system


@pytest.mark.parametrize("name, variant", [("paper-18-100", "SAJ"), ("paper-18-100", "SF"),
                                           ("cooperrider", None), ("wheelset", None)])
def test_stacked_formulation_is_the_deflated_formulation_of_each_point(name, variant):
    m = load_model(name, variant=variant)
    names = [n for n in ("conicity", "spring_set_lateral", "lateral_stiffness") if n in m.parameters]
    rng = np.random.default_rng(7)
    pts = np.array([[rng.uniform(0.03, 0.3) if n == "conicity" else rng.uniform(1e6, 8e6) for n in names]
                    for _ in range(4)])
    _assert_families_are_the_rebuilt_models(m, names, pts)


def test_batched_critical_speeds_against_hurwitz():
    rng = np.random.default_rng(11)
    base = np.array(PARAMS[0])
    pts, expected = [], []
    for _ in range(24):
        p = base.copy()
        p[[0, 1, 4, 5, 6, 7, 8]] *= rng.uniform(0.5, 2.0, 7)
        pts.append(p[[0, 1, 4, 5, 6, 7, 8]])
        expected.append(hurwitz_critical_speed(*p, 1.0, 400.0))
    model = build(wheelset_on_springs(*PARAMS[0]))
    recs = CriticalSpeeds(1.0, 400.0, tol=1e-8).fast(model, ParametricSystem(model, WHEELSET_NAMES), np.array(pts))
    for rec, vc in zip(recs, expected):
        assert rec["status"] == "ok"
        assert rec["critical_speed"] == pytest.approx(vc, rel=1e-7)
        assert rec["label"] == "wheelset sway and hunting"


def _compare_with_solver(model, names, pts, vmin, vmax, tol=1e-6, verify=0):
    """The fast path's records are the one-model solver's at each point: identical, not close."""
    pts = np.asarray(pts, dtype=float)
    recs = CriticalSpeeds(vmin, vmax, tol, verify).fast(model, ParametricSystem(model, names), pts)
    seen = set()
    for rec, p in zip(recs, pts):
        res = CriticalSpeedSolver(_rebuilt(model, names, p)).solve(vmin, vmax, tol, verify=verify)
        assert rec is not None
        assert rec["status"] == res.status
        seen.add(res.status)
        if res.status == "ok":
            assert rec["critical_speed"] == res.critical.speed
            assert rec["frequency_hz"] == res.critical.frequency_hz
            assert rec["label"] == res.critical.label
        elif res.status == "unstable-at-low-end":
            p0, label = res.unstable_at_low_end[0]
            assert rec["frequency_hz"] == abs(p0.imag) / (2 * np.pi)
            assert rec["label"] == label
    return seen


def test_batched_search_equals_the_solver_on_the_paper_model():
    m = load_model("paper-18-100", variant="SAJ")
    rng = np.random.default_rng(5)
    pts = np.column_stack([rng.uniform(0.01, 0.4, 40), rng.uniform(5e5, 2e7, 40)])
    assert _compare_with_solver(m, ["conicity", "spring_set_lateral"], pts, 1.0, 100.0) == {"ok"}


def test_batched_search_equals_the_solver_across_statuses():
    # cooperrider over a wide range of conicity and yaw stiffness: stable in range, a critical
    # speed, and unstable at the low end all occur
    m = load_model("cooperrider")
    rng = np.random.default_rng(2)
    names = ["conicity", "connections.*.stiffness.x"]
    pts = np.column_stack([rng.uniform(0.01, 0.6, 60), rng.uniform(1e5, 2e7, 60)])
    seen = _compare_with_solver(m, names, pts, 20.0, 120.0)
    assert {"ok", "stable-in-range"} <= seen


def test_a_dip_between_scan_points_is_found_by_the_batch_too():
    # test_critical's case: cooperrider in 40-90 m/s is stable at both ends and at the scan point
    # between; only the Hermite dip test finds the window from 63.1 m/s
    m = load_model("cooperrider")
    recs = CriticalSpeeds(40.0, 90.0).fast(m, ParametricSystem(m, ["conicity"]), np.array([[m.wheelsets[0].conicity]]))
    assert recs[0]["critical_speed"] == pytest.approx(63.126, rel=1e-4)


def test_points_the_fast_path_cannot_take_are_rebuilt():
    # a negative stiffness (refused by validation), a zero stiffness (a free mechanism: another zero
    # count) and ordinary points, in one chunk: same records as rebuilding every point
    names = ["spring_set_lateral", "conicity"]
    pts = [[5.4e6, 0.08], [-1.0, 0.08], [0.0, 0.08], [3e6, 0.0], [7e6, 0.12]]
    fast = evaluate_points("paper-18-100", "SAJ", (), names, pts, 1.0, 100.0)
    slow = evaluate_points("paper-18-100", "SAJ", (), names, pts, 1.0, 100.0, fast=False)
    for a, b in zip(fast, slow):
        a.pop("_fast", None)
        assert a == b
    assert slow[1]["status"].startswith("error")


def test_a_study_gives_the_same_file_fast_or_rebuilt(tmp_path):
    names = ["conicity", "connections.springset-*.stiffness.yaw"]
    pts = np.column_stack([np.linspace(0.03, 0.3, 12), np.geomspace(1e4, 1e6, 12)])
    a = run_study("paper-18-100", names, pts, 1.0, 100.0, variant="SAJ", workers=1, output=tmp_path / "a.csv")
    b = run_study("paper-18-100", names, pts, 1.0, 100.0, variant="SAJ", workers=1, fast=False,
                  output=tmp_path / "b.csv")
    assert a.records == b.records
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_an_empty_stack_and_a_stack_unstable_at_the_low_end():
    assert search(InverseSpeedFamily(np.zeros((0, 4, 4)), np.zeros((0, 4, 4))), 1.0, 10.0) == []
    # an oscillator with negative damping: unstable everywhere, p = 0.1 +- i sqrt(4 - 0.01)
    a0 = np.array([[[0.2, -4.0], [1.0, 0.0]]])
    res = search(InverseSpeedFamily(a0, np.zeros_like(a0)), 1.0, 10.0)[0]
    assert res.status == "unstable-at-low-end"
    p, _ = res.unstable_at_low_end[0]
    assert p == pytest.approx(complex(0.1, np.sqrt(4.0 - 0.01)))


def test_a_bad_speed_range_is_refused_once():
    from railstab.errors import RequestError

    with pytest.raises(RequestError, match="empty"):
        run_study("wheelset", ["conicity"], np.array([[0.1], [0.2]]), 50.0, 10.0)
    with pytest.raises(RequestError, match="positive"):
        CriticalSpeeds(-1.0, 10.0).check()


def test_a_system_without_physical_eigenvalues():
    # every eigenvalue in the counted cluster: nothing can cross
    res = search(InverseSpeedFamily(np.zeros((2, 2, 2)), np.zeros((2, 2, 2)), cluster=2), 1.0, 10.0)
    assert [r.status for r in res] == ["stable-in-range"] * 2


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(0, 2 ** 31), st.sampled_from(["paper-18-100", "cooperrider", "rigid-bogie"]),
       st.floats(0.0, 1.0))
def test_labels_of_many_shapes_equal_the_one_shape_labels(seed, name, sparsity):
    from railstab.analysis.labels import coordinate_scales, mode_label, mode_labels

    m = load_model(name)
    rng = np.random.default_rng(seed)
    n = len(m.coordinates)
    shapes = rng.normal(size=(30, n)) + 1j * rng.normal(size=(30, n))
    shapes[rng.random((30, n)) < sparsity] = 0.0          # zeros: ties and empty groups
    shapes[0] = 0.0                                       # no motion
    shapes[1] = np.abs(shapes[1].real)                    # equal amplitudes in a group
    shapes[2, :] = 1.0
    scales = coordinate_scales(m)
    expected = [_label_by_loops(m, s, scales) for s in shapes]
    assert mode_labels(m, shapes, scales) == expected
    assert [mode_label(m, s, scales) for s in shapes] == expected


def _label_by_loops(model, shape, scales):
    """The label rule written out independently with plain loops over bodies and dofs."""
    import math

    from railstab.analysis.labels import MAX_GROUPS, SHARE, TIE

    words = {True: {"x": "longitudinal", "y": "sway", "spin": "spin", "yaw": "hunting"},
             False: {"x": "longitudinal", "y": "sway", "yaw": "yaw"}}
    order = {"y": 0, "yaw": 1, "x": 2, "spin": 3}
    amp = np.abs(shape) * scales
    top = float(amp.max())
    if top == 0.0 or not math.isfinite(top):
        return "no motion"
    groups, wheelset, i = {}, {}, 0
    for b in model.bodies:
        for d in b.dofs:
            g = groups.setdefault(b.label_of(d), {})
            g[d] = max(g.get(d, 0.0), amp[i])
            wheelset[b.label_of(d)] = b.is_wheelset
            i += 1
    ranked = sorted(groups.items(), key=lambda kv: -math.floor(max(kv[1].values()) / top / TIE))
    parts = []
    for label, dofs in ranked[:MAX_GROUPS]:
        big = sorted((d for d, a in dofs.items() if a >= SHARE * top), key=order.get)
        if big:
            parts.append(f"{label} " + " and ".join(words[wheelset[label]][d] for d in big))
    return ", ".join(parts)


SYMMETRIC = """[model]
name = "two identical decoupled wheelsets"
[parameters]
ky = "3.646 MN/m"
kpsi = "2.803 MN*m/rad"
kx = "7.292 MN/m"
lam = 0.15
kc = "1e4 N/m"
[[wheelsets]]
name = "ws1"
label = "front wheelset"
mass = "1022 kg"
yaw_inertia = "678 kg*m^2"
spin_inertia = "80 kg*m^2"
rolling_radius = "0.425 m"
half_contact_distance = "0.75 m"
conicity = "lam"
creep = { f11 = 1.0e7, f22 = 0.9e7 }
[[wheelsets]]
name = "ws2"
label = "rear wheelset"
mass = "1022 kg"
yaw_inertia = "678 kg*m^2"
spin_inertia = "80 kg*m^2"
rolling_radius = "0.425 m"
half_contact_distance = "0.75 m"
conicity = "lam"
creep = { f11 = 1.0e7, f22 = 0.9e7 }
[[connections]]
name = "s1"
between = ["ws1", "ground"]
stiffness = { x = "kx", y = "ky", yaw = "kpsi" }
[[connections]]
name = "s2"
between = ["ws2", "ground"]
stiffness = { x = "kx", y = "ky", yaw = "kpsi" }
[[connections]]
name = "tie"
between = ["ws1", "ws2"]
stiffness = { y = "kc" }
"""


def test_a_symmetric_mode_gets_one_label_on_both_paths(tmp_path):
    # two identical wheelsets tied by a weak spring: their amplitudes in the hunting mode are equal
    # up to rounding, and the label must not depend on which rounding (file order decides)
    path = tmp_path / "symmetric.toml"
    path.write_text(SYMMETRIC)
    names = ["lam", "ky", "kpsi"]
    pts = np.column_stack([np.linspace(0.1, 0.3, 12), np.full(12, 3.646e6), np.full(12, 2.803e6)])
    fast = evaluate_points(str(path), None, (), names, pts, 1.0, 300.0)
    slow = evaluate_points(str(path), None, (), names, pts, 1.0, 300.0, fast=False)
    assert [r["label"] for r in fast] == [r["label"] for r in slow]
    assert all(r["label"].startswith("front wheelset") for r in fast)


def test_eigenvalues_out_of_any_physical_range_are_refused_on_both_paths():
    pts = [[1e-8], [80.0]]           # 1e-8 kg*m^2: within the accepted range of inertias, but absurd
    fast = evaluate_points("wheelset", None, (), ["wheelsets.ws.spin_inertia"], pts, 1.0, 100.0)
    slow = evaluate_points("wheelset", None, (), ["wheelsets.ws.spin_inertia"], pts, 1.0, 100.0, fast=False)
    for a, b in zip(fast, slow):
        assert a["status"] == b["status"]
    assert fast[0]["status"].startswith("error: eigenvalues up to")
    assert fast[1]["status"] == "ok" and fast[1].get("_fast")
    with pytest.raises(Exception, match="range starts too low"):
        CriticalSpeedSolver("wheelset").solve(1e-6, 100.0)


def test_the_summary_says_how_many_points_took_the_fast_path():
    st = run_study("paper-18-100", ["spring_set_lateral"], np.array([[5e6], [-1.0], [6e6]]), 1.0, 100.0,
                   variant="SAJ", workers=1)
    assert st.computed_by.startswith("parametric fast path for 2 of 3 points")
    st = run_study("paper-18-100", ["spring_set_lateral"], np.array([[5e6], [6e6]]), 1.0, 100.0,
                   variant="SAJ", workers=1)
    assert st.computed_by == "parametric fast path (every point computed)"
    st = run_study("paper-18-100", ["model.speed"], np.array([[20.0]]), 1.0, 100.0, variant="SAJ", workers=1)
    assert st.computed_by.startswith("model rebuilt at every point: model.speed sets")


def test_a_chunk_stable_throughout_with_rebuilt_elements_stays_on_the_fast_path():
    # no point has a mode to label: nothing is asked of the label scales
    recs = evaluate_points("cooperrider", None, (), ["r0", "conicity"], [[0.40, 0.1], [0.425, 0.15], [0.45, 0.2]],
                           1.0, 3.0)
    assert [r["status"] for r in recs] == ["stable-in-range"] * 3
    assert all(r.get("_fast") for r in recs)


def test_model_at_and_scales_of_rebuilt_elements():
    from railstab.analysis.labels import coordinate_scales

    s = ParametricSystem(load_model("cooperrider"), ["r0", "conicity"])
    m = s.model_at([0.45, 0.3])
    ref = load_model("cooperrider").with_overrides([("r0", 0.45), ("conicity", 0.3)])
    assert m.body("ws1").conicity == ref.body("ws1").conicity == 0.3
    assert m.body("ws1").rolling_radius == ref.body("ws1").rolling_radius
    scales = s.coordinate_scales(np.array([[0.45, 0.3], [-0.1, 0.3]]))
    assert np.allclose(scales[0], coordinate_scales(ref))
    assert np.isnan(scales[1]).all()           # the model refuses a negative radius


def test_verify_finds_a_window_the_scan_missed(monkeypatch):
    # without the dip test the scan of cooperrider over 40-90 m/s misses the window of instability
    # from 63.1 m/s (stable at both ends and at the scan point between); --verify finds it
    import railstab.analysis.critical.engine as critical

    monkeypatch.setattr(critical, "MAX_SPLITS", 0)
    m = load_model("cooperrider")
    pts = [[m.wheelsets[0].conicity]]
    blind = evaluate_points("cooperrider", None, (), ["conicity"], pts, 40.0, 90.0)
    assert blind[0]["status"] == "stable-in-range"
    seen = evaluate_points("cooperrider", None, (), ["conicity"], pts, 40.0, 90.0, verify=50)
    assert seen[0]["critical_speed"] == pytest.approx(63.126, rel=1e-4)
    assert seen[0].get("_fast")            # the search resumes from the instability found, on the fast path too
    st = run_study("cooperrider", ["conicity"], np.array(pts), 40.0, 90.0, workers=1, verify=50)
    assert st.critical_speeds[0] == pytest.approx(63.126, rel=1e-4)


def test_verify_leaves_correct_points_on_the_fast_path():
    rng = np.random.default_rng(4)
    pts = np.column_stack([rng.uniform(0.04, 0.12, 16), rng.uniform(3e6, 8e6, 16)])
    a = evaluate_points("paper-18-100", "SAJ", (), ["conicity", "spring_set_lateral"], pts, 1.0, 100.0, verify=40)
    b = evaluate_points("paper-18-100", "SAJ", (), ["conicity", "spring_set_lateral"], pts, 1.0, 100.0)
    assert all(r.get("_fast") for r in a)
    assert [r["critical_speed"] for r in a] == [r["critical_speed"] for r in b]



@pytest.mark.parametrize("variant, names, values", [
    # the rigid axle boxes of SAJ move with the semi-wheelbase and the journal spacing: L changes
    ("SAJ", ["semi_wheelbase", "journal_half_spacing"], [[0.85, 1.0], [1.0, 1.1], [0.925, 1.018], [0.85, 1.1]]),
    ("SAJ+SCX", ["semi_wheelbase", "conicity"], [[0.85, 0.05], [0.85, 0.1], [1.0, 0.2]]),
])
def test_moving_constraints_give_the_rebuilt_model(variant, names, values):
    m = load_model("paper-18-100", variant=variant)
    system = _assert_matrices_are_the_rebuilt_models(m, names, values)
    assert system.moving
    _assert_families_are_the_rebuilt_models(m, names, np.array(values))
    assert _compare_with_solver(m, names, values, 1.0, 100.0) == {"ok"}


RANK_CHANGE = """
[model]
name = "two rigid longitudinal links"
[parameters]
b1 = 0.5
b2 = -0.5
[[wheelsets]]
name = "ws"
mass = 1022.0
yaw_inertia = 678.0
spin_inertia = 80.0
dofs = ["x", "y", "yaw"]
rolling_radius = 0.425
half_contact_distance = 0.75
conicity = 0.15
creep = { f11 = 1.0e7, f22 = 0.9e7 }
[[connections]]
name = "k"
between = ["ws", "ground"]
stiffness = { y = 3.6e6, yaw = 2.8e6 }
[[connections]]
name = "link1"
between = ["ws", "ground"]
at = [[0, "b1"], [0, "b1"]]
rigid = ["x"]
[[connections]]
name = "link2"
between = ["ws", "ground"]
at = [[0, "b2"], [0, "b2"]]
rigid = ["x"]
"""


def test_moving_constraints_that_change_the_rank_are_left_to_the_rebuild(tmp_path):
    path = tmp_path / "links.toml"
    path.write_text(RANK_CHANGE)
    pts = [[0.5, -0.5], [0.5, 0.5], [0.3, -0.6]]        # the second makes the two rows of L equal
    fast = evaluate_points(str(path), None, (), ["b1", "b2"], pts, 1.0, 100.0)
    slow = evaluate_points(str(path), None, (), ["b1", "b2"], pts, 1.0, 100.0, fast=False)
    assert [r["status"] for r in fast] == [r["status"] for r in slow]
    assert [bool(r.get("_fast")) for r in fast] == [True, False, True]
    for a, b in zip(fast, slow):
        if b["critical_speed"] is not None:
            assert a["critical_speed"] == pytest.approx(b["critical_speed"], rel=2e-6)
