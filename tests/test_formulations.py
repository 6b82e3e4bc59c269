"""Projector against null space (the paper's central claim), classification, redundant constraints."""

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from railstab import RailstabWarning, assemble, formulate, load_model, modes
from railstab.linear.formulation import independent_constraints, zero_multiplicity
from railstab.linear.stability import RESIDUAL_TOL

from conftest import build, match_eigenvalues

# ----------------------------------------------------------------------------- random models
positive = st.floats(min_value=0.2, max_value=5.0)


@st.composite
def random_models(draw):
    """Random planar multibody models: bodies and wheelsets, springs, dampers, rigid joints."""
    nb = draw(st.integers(1, 3))
    nw = draw(st.integers(0, 2))
    bodies, wheelsets, names = [], [], []
    for i in range(nb):
        dofs = draw(st.lists(st.sampled_from(["x", "y", "yaw"]), min_size=1, max_size=3, unique=True))
        bodies.append({"name": f"b{i}", "mass": 1e3 * draw(positive), "yaw_inertia": 1e3 * draw(positive),
                       "dofs": dofs})
        names.append(f"b{i}")
    for i in range(nw):
        dofs = draw(st.sampled_from([["y", "yaw"], ["x", "y", "spin", "yaw"], ["x", "y", "yaw"]]))
        wheelsets.append({"name": f"w{i}", "mass": 1e3 * draw(positive), "yaw_inertia": 5e2 * draw(positive),
                          "spin_inertia": 1e2 * draw(positive), "dofs": dofs,
                          "rolling_radius": 0.3 + 0.1 * draw(positive), "half_contact_distance": 0.75,
                          "conicity": 0.05 * draw(positive),
                          "creep": {"f11": 1e6 * draw(positive), "f22": 1e6 * draw(positive)}})
        names.append(f"w{i}")
    connections = []
    point = st.lists(st.floats(min_value=-1.5, max_value=1.5), min_size=2, max_size=2)
    n_conn = draw(st.integers(len(names), len(names) + 3))
    for k in range(n_conn):
        a = names[k] if k < len(names) else draw(st.sampled_from(names))
        others = [n for n in names if n != a] + ["ground"]
        b = "ground" if k < len(names) and k == 0 else draw(st.sampled_from(others))
        rigid = draw(st.lists(st.sampled_from(["x", "y", "yaw"]), max_size=2, unique=True)) \
            if draw(st.booleans()) else []
        connections.append({
            "name": f"c{k}", "between": [a, b], "at": [draw(point), draw(point)],
            "stiffness": {d: 1e5 * draw(positive) for d in ("x", "y", "yaw")},
            "damping": {d: 1e3 * draw(positive) for d in ("x", "y") if draw(st.booleans())},
            "rigid": rigid})
    raw = {"model": {"name": "random", "speed": 10.0 * draw(positive)}, "bodies": bodies,
           "wheelsets": wheelsets, "connections": connections}
    return raw


def _try_build(raw):
    from railstab import ModelError

    try:
        return build(raw)
    except ModelError:
        return None  # e.g. a rigid direction that names no degree of freedom


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(random_models())
def test_projector_and_nullspace_give_the_same_physical_spectrum(raw):
    model = _try_build(raw)
    assume(model is not None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RailstabWarning)
        sm = assemble(model)
        fp = formulate(sm, "projector")
        assume(fp.rank < sm.n)
        a = modes(model, method="projector")
        b = modes(model, method="nullspace")
    assume(not a.notes and not b.notes)  # well-separated zero cluster
    pa = np.array([m.eigenvalue for m in a.physical])
    pb = np.array([m.eigenvalue for m in b.physical])
    assert len(pa) == len(pb) == 2 * (sm.n - fp.rank) - fp.physical_zeros
    scale = max(np.abs(pb).max(initial=0.0), 1.0)
    assert match_eigenvalues(pa, pb).max(initial=0.0) <= 1e-7 * scale
    counts = a.counts()
    assert counts["spurious"] == 2 * fp.rank
    # the paper's statement: eigenvectors of non-zero eigenvalues satisfy L gamma = 0
    assert max((m.constraint_residual for m in a.physical), default=0.0) < RESIDUAL_TOL


# ----------------------------------------------------------------------------- the paper's model
@pytest.mark.parametrize("variant, rows", [("SF", 0), ("SCX", 2), ("SAJ", 8), ("SAJ+SCX", 10)])
def test_paper_variants_have_exactly_two_rank_l_spurious_modes(variant, rows):
    res = modes("paper-18-100", variant=variant)
    f = res.formulation
    assert f.matrices.constraints.shape[0] == rows
    assert f.rank == rows
    counts = res.counts()
    assert counts["spurious"] == 2 * rows
    assert counts["physical"] + counts["zero"] == 2 * (17 - rows)
    assert len(res.modes) == 34
    assert not res.notes
    # spurious modes never decide the verdict: the least stable mode is physical
    assert res.least_stable.kind == "physical"


@pytest.mark.parametrize("variant", ["SF", "SAJ", "SAJ+SCX"])
def test_paper_model_is_unstable_at_100_kmh_in_a_wheelset_hunting_mode(variant):
    res = modes("paper-18-100", variant=variant)
    assert res.verdict == "unstable"
    worst = res.least_stable
    assert "wheelset sway and hunting" in worst.label
    assert 1.0 < worst.frequency_hz < 3.0   # the paper: 11.9 rad/s = 1.9 Hz


def test_constraint_cluster_is_tiny_and_physical_eigenvectors_obey_constraints():
    res = modes("paper-18-100", variant="SAJ+SCX")
    cluster = [m for m in res.modes if m.kind != "physical"]
    assert max(abs(m.eigenvalue) for m in cluster) < 1e-3
    assert max(m.constraint_residual for m in res.physical) < 1e-8
    # spurious modes violate the constraints far more than physical ones
    assert min(m.constraint_residual for m in res.modes if m.kind == "spurious") > 1e-4


def test_stiff_axle_boxes_converge_to_hinged_axle_boxes_with_error_inverse_to_stiffness():
    saj = modes("paper-18-100", variant="SAJ")
    target = np.array([m.eigenvalue for m in saj.physical])
    stiffness = [1e10, 1e11, 1e12]
    errors = []
    for k in stiffness:
        sf = modes("paper-18-100", variant="SF", overrides=[("axle_box_stiffness", k)])
        p = np.array([m.eigenvalue for m in sf.physical])
        # every SAJ eigenvalue is the limit of one SF eigenvalue
        d = np.abs(target[:, None] - p[None, :]).min(axis=1) / np.abs(target)
        errors.append(d.max())
    assert errors[-1] < 1e-3   # the slow real mode converges last (error 5e-4 at 1e12 N/m)
    slope = np.polyfit(np.log(stiffness), np.log(errors), 1)[0]
    assert slope == pytest.approx(-1.0, abs=0.1)


def test_methods_agree_on_every_bundled_model():
    from railstab import bundled_models

    for name, info in bundled_models().items():
        for variant in [None] + info["variants"]:
            a = modes(name, variant=variant, method="projector")
            b = modes(name, variant=variant, method="nullspace")
            pa = np.array([m.eigenvalue for m in a.physical])
            pb = np.array([m.eigenvalue for m in b.physical])
            assert match_eigenvalues(pa, pb).max() <= 1e-8 * np.abs(pb).max(), (name, variant)
            assert a.verdict == b.verdict


# ----------------------------------------------------------------------------- redundant constraints
def _bogie_with_redundant_joint():
    raw = load_model("rigid-bogie").raw
    for c in raw["connections"]:
        if c["name"].startswith("primary-1"):
            c["rigid"] = ["x", "y"]   # both boxes of ws1 rigid in x and y: 4 rows, rank 3
    return raw


def test_redundant_constraints_are_detected_named_and_dropped():
    raw = _bogie_with_redundant_joint()
    with pytest.warns(RailstabWarning, match=r"rank L = 3 < 4 rows; dropped .*primary-1R\.y"):
        res = modes(build(raw))
    f = res.formulation
    assert f.rank == 3 and f.dropped_constraints == ["primary-1R.y"]
    assert res.counts()["spurious"] == 6
    # same physical spectrum as the model written without the redundant row
    clean = modes("rigid-bogie", overrides=[("connections.primary-1L.rigid", ["x", "y"]),
                                            ("connections.primary-1R.rigid", ["x"])])
    pa = np.array([m.eigenvalue for m in res.physical])
    pb = np.array([m.eigenvalue for m in clean.physical])
    assert match_eigenvalues(pa, pb).max() < 1e-8 * np.abs(pb).max()


def test_independent_constraints_keeps_rows_in_order():
    rows = np.array([[1.0, 0, 0], [0, 1.0, 0], [2.0, 2.0, 0], [0, 0, 1.0], [0, 0, 0]])
    kept, names, dropped = independent_constraints(rows, list("abcde"))
    assert names == ["a", "b", "d"] and dropped == ["c", "e"]


# ----------------------------------------------------------------------------- zero multiplicity
def test_zero_multiplicity_counts_jordan_chains():
    rng = np.random.default_rng(1)
    # J = diag(Jordan block of size 2 at 0, simple 0, 3 non-zero), hidden by a similarity
    j = np.zeros((6, 6))
    j[0, 1] = 1.0
    j[3, 3], j[4, 4], j[5, 5] = -2.0, 5.0, -0.01
    s = rng.normal(size=(6, 6))
    a = s @ j @ np.linalg.inv(s)
    assert zero_multiplicity(a) == 3
    assert zero_multiplicity(np.diag([1.0, 2.0])) == 0


def test_free_longitudinal_motion_is_a_double_zero():
    # the paper's SF: x of everything with phi = -x / r is free (no stiffness, no creep) -> p = 0 twice,
    # plus one zero per wheelset spin: 4 zeros (the paper's Table 2, SF: j = 1, 2, 32, 33)
    res = modes("paper-18-100", variant="SF")
    assert res.formulation.physical_zeros == 4
