"""The stability rule (railstab.linear.stability) and its robustness: the verdict and the number
of physical eigenvalues must not change under round-off, whatever the BLAS kernel.

The round-off of another kernel is emulated here, so that the test does not depend on the
machine's BLAS: relative perturbations of 1e-15 to 1e-13 of every entry of M, B, C, F1 and K,
and random orthogonal similarities of the state matrices (the same eigenvalues in exact
arithmetic, other rounding in LAPACK)."""

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

from railstab import RailstabWarning, assemble, formulate, load_model, modes
from railstab.analysis.critical import search
from railstab.analysis.modal import analyse
from railstab.linear.stability import classify, cluster_mask, verdict, verdicts

from test_formulations import _try_build, random_models

DRAWS = 50


def _perturbed(sm, rng):
    """Every entry of M, B, C, F1, K times (1 + e), |e| from 1e-15 to 1e-13 (symmetric ones stay so)."""
    out = {}
    for name in ("mass", "damping", "stiffness", "creep_damping", "creep_stiffness"):
        x = getattr(sm, name)
        e = rng.uniform(-1, 1, x.shape) * 10.0 ** rng.uniform(-15, -13)
        if name != "creep_stiffness":
            e = 0.5 * (e + e.T)
        out[name] = x * (1.0 + e)
    return dataclasses.replace(sm, **out)


def _orthogonal(size, rng):
    q, r = np.linalg.qr(rng.normal(size=(size, size)))
    return q * np.sign(np.diagonal(r))


class Rotated:
    """A family of state matrices seen in another orthonormal basis: Q^T A(V) Q."""

    def __init__(self, family, q):
        self.family, self.q = family, q
        self.systems, self.states, self.cluster = family.systems, family.states, family.cluster

    def state_matrices(self, speeds, systems=None):
        return self.q.T @ self.family.state_matrices(speeds, systems) @ self.q

    def derivatives(self, speeds, systems=None):
        return self.q.T @ self.family.derivatives(speeds, systems) @ self.q

    def shapes(self, vectors, eigenvalues, speeds, systems=None):
        return self.family.shapes(self.q @ vectors, eigenvalues, speeds, systems)


def _verdict_of_rotated(form, speed, rng):
    """The rule applied to the eigenpairs of Q^T A Q (and of the deflated system, rotated too, where
    the count is ambiguous), as :func:`railstab.analysis.modal.analyse` applies it."""
    q = _orthogonal(form.states, rng)
    w, v = np.linalg.eig(q.T @ form.state_matrix(speed) @ q)
    gamma = form.coordinates_of(q @ v)
    res = form.constraint_residual(gamma)
    cls = classify(w, res, form.spurious, form.physical_zeros)
    if not cls.ambiguous:
        return verdict(w[cls.physical]), int(cls.physical.sum())
    d = form.deflate()
    qd = _orthogonal(d.states, rng)
    ref = np.linalg.eigvals(qd.T @ d.state_matrix(speed) @ qd)
    inside, _ = cluster_mask(ref, d.cluster)
    cls = classify(w, res, form.spurious, form.physical_zeros, reference=ref[~inside])
    return verdict(ref[~inside]), int(cls.physical.sum())


def _stiff(variant, name, stiffness):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RailstabWarning)
        return load_model("paper-18-100", variant=variant,
                          overrides=[(name, stiffness), ("wheelsets.*.gravitational_stiffness.lateral", -1e5)])


STIFF = [(v, name, k) for v, name in (("SF", "axle_box_stiffness"), ("SAJ", "spring_set_longitudinal"),
                                      ("SAJ+SCX", "spring_set_lateral"))
         for k in (1e10, 1e11, 1e12, 1e13, 1e14)]


@pytest.mark.parametrize("variant, name, stiffness", STIFF)
def test_very_stiff_elements_keep_the_verdict_under_round_off(variant, name, stiffness):
    model = _stiff(variant, name, stiffness)
    sm = assemble(model)
    rng = np.random.default_rng(int(stiffness) % 997 + len(variant))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RailstabWarning)
        for method in ("projector", "nullspace"):
            ref = analyse(formulate(sm, method), model, 2.0)
            assert ref.verdict == "unstable"   # the weak negative lateral stiffness: a slow divergence
            physical = ref.counts()["physical"]
            form = formulate(sm, method)
            for _ in range(DRAWS):
                res = analyse(formulate(_perturbed(sm, rng), method), model, 2.0)
                assert res.verdict == "unstable"
                assert res.counts()["physical"] == physical
                assert _verdict_of_rotated(form, 2.0, rng) == ("unstable", physical)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(random_models())
def test_random_constrained_models_keep_the_verdict_under_round_off(raw):
    model = _try_build(raw)
    assume(model is not None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RailstabWarning)
        sm = assemble(model)
        form = formulate(sm, "projector")
        assume(form.rank > 0 and form.states > form.cluster)
        ref = analyse(form, model, model.speed)
        rng = np.random.default_rng(7)
        for _ in range(DRAWS):
            res = analyse(formulate(_perturbed(sm, rng), "projector"), model, model.speed)
            assert (res.verdict, res.counts()) == (ref.verdict, ref.counts())
            assert _verdict_of_rotated(form, model.speed, rng) == (ref.verdict, ref.counts()["physical"])


@pytest.mark.parametrize("variant, name, stiffness", [("SF", "axle_box_stiffness", 1e8),
                                                      ("SF", "axle_box_stiffness", 1e13),
                                                      ("SAJ+SCX", "spring_set_lateral", 1e14)])
def test_the_search_finds_the_same_crossing_in_any_basis(variant, name, stiffness):
    # the deflated family rotated at random: the crossing is the same one, and its speed moves by
    # no more than round-off allows, eps ||A|| / |d Re p / dV| (a rotation undoes LAPACK's balancing)
    model = load_model("paper-18-100", variant=variant, overrides=[(name, stiffness)])
    family = formulate(assemble(model), "nullspace", deflated=True).family
    ref = search(family, 1.0, 100.0)[0]
    c = ref.critical
    bound = 100 * np.finfo(float).eps * np.linalg.norm(family.state_matrices([c.speed])[0], 2) / abs(c.derivative.real)
    rng = np.random.default_rng(3)
    for _ in range(5):
        res = search(Rotated(family, _orthogonal(family.states, rng)), 1.0, 100.0)[0]
        assert res.status == ref.status == "ok"
        assert abs(res.critical.speed - c.speed) <= max(bound, 2e-6 * c.speed)
        assert res.critical.eigenvalue.imag == pytest.approx(c.eigenvalue.imag, rel=1e-3)


def test_the_very_stiff_case_of_the_report_is_unstable_with_four_zeros():
    # the case that a BLAS kernel flipped to "marginal": a real eigenvalue of +5e-4 1/s among a
    # defective zero cluster of |p| ~ 1e-3 (the projector's count could take it for a zero)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RailstabWarning)
        res = modes(_stiff("SF", "axle_box_stiffness", 1e13), speed=2.0)
    assert res.verdict == "unstable" and res.counts()["zero"] == 4
    p = max(res.reference, key=lambda z: z.real)
    assert p.imag == 0 and 4e-4 < p.real < 6e-4


def test_the_cluster_never_splits_a_complex_pair():
    p = np.array([1e-9 + 2e-3j, 1e-9 - 2e-3j, 1e-12, -0.5 + 3j, -0.5 - 3j])
    inside, ambiguous = cluster_mask(p, 2)       # the count would take 1e-12 and one member of the pair
    assert inside.tolist() == [False, False, True, False, False] and ambiguous
    inside, ambiguous = cluster_mask(p, 3)
    assert inside.tolist() == [True, True, True, False, False] and not ambiguous
    inside, ambiguous = cluster_mask(p, 2, exact=True)
    assert inside.sum() == 2 and ambiguous


def test_a_cluster_too_close_to_the_physical_eigenvalues_is_ambiguous():
    p = np.array([1e-3, -1e-4, -0.05 + 1j, -0.05 - 1j])
    _, ambiguous = cluster_mask(p, 1)
    assert ambiguous                              # 1e-4 is the cluster; 1e-3 is not 100 times larger
    _, ambiguous = cluster_mask(np.array([1e-8, -0.05 + 1j, -0.05 - 1j]), 1)
    assert not ambiguous


def test_the_verdicts_and_the_neutral_band():
    assert verdict([-1 + 2j, -1 - 2j]) == "stable"
    assert verdict([1e-12 + 1j, 1e-12 - 1j, -3]) == "marginal"     # |Re p| <= 1e-9 |p|
    assert verdict([1e-6 + 1j, -3]) == "unstable"
    assert verdict([]) == "stable"
    codes = verdicts(np.array([[-1, -2], [0.5j, -1], [1e-3, -1]]), np.array([[True, True], [True, True],
                                                                          [False, True]]))
    assert codes.tolist() == [0, 1, 0]              # a masked unstable eigenvalue does not count


def test_an_undamped_oscillator_is_marginal_not_stable():
    from conftest import build, oscillator

    res = modes(build(oscillator(damping=0.0)))
    assert res.verdict == "marginal" and not res.stable
