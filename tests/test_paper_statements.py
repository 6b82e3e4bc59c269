"""The paper's statements as tests, on random models and the bundled ones; compare and limit."""

import json
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import HealthCheck, assume, given, settings

from railstab import RailstabWarning, modes
from railstab.analysis.variants import compare, mac
from railstab.analysis.limit import stiff_limit

from conftest import build
from test_formulations import _try_build, random_models


def _eq4_residuals(res):
    """Residual of (4): (M p^2 + (B+F) p + C + K) gamma + L^T l with l = -(L M^-1 L^T)^-1 L M^-1 ((B+F) p + C + K) gamma."""
    f = res.formulation
    sm = f.matrices
    lmat = f.constraints
    d = sm.total_damping(res.speed)
    k = sm.total_stiffness()
    minv_lt = sla.solve(sm.mass, lmat.T)
    s = lmat @ minv_lt
    out = []
    for m in res.physical:
        p, g = m.eigenvalue, m.shape
        force = (d * p + k) @ g
        l_mult = -sla.solve(s, lmat @ sla.solve(sm.mass, force))
        r = (sm.mass * p * p) @ g + force + lmat.T @ l_mult
        scale = np.linalg.norm((sm.mass * abs(p) ** 2) @ g) + np.linalg.norm(force) + 1e-300
        out.append(np.linalg.norm(r) / scale)
    return np.array(out)


@pytest.mark.parametrize("variant", ["SAJ", "SCX", "SAJ+SCX"])
def test_physical_eigenvectors_satisfy_constraints_and_equation_4(variant):
    res = modes("paper-18-100", variant=variant)
    assert max(m.constraint_residual for m in res.physical) < 1e-8
    assert _eq4_residuals(res).max() < 1e-9


def test_the_printed_multiplier_is_zero_for_constraint_satisfying_vectors():
    # the paper prints l_j = -(L M^-1 L^T)^-1 L p^2 gamma_j; with L gamma_j = 0 that is 0, and (4) then
    # fails: the multiplier that satisfies (4) is -(L M^-1 L^T)^-1 L M^-1 ((B+F) p + C + K) gamma_j
    res = modes("paper-18-100", variant="SAJ")
    sm = res.formulation.matrices
    m = res.least_stable
    lmat = res.formulation.constraints
    printed = -sla.solve(lmat @ sla.solve(sm.mass, lmat.T), lmat @ (m.eigenvalue ** 2 * m.shape))
    assert np.linalg.norm(printed) < 1e-8 * abs(m.eigenvalue) ** 2
    p, g = m.eigenvalue, m.shape
    r = (sm.mass * p * p + sm.total_damping(res.speed) * p + sm.total_stiffness()) @ g
    assert np.linalg.norm(r) > 1e3 * np.linalg.norm(lmat.T @ printed + 1e-300)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(random_models())
def test_random_models_satisfy_equation_4(raw):
    model = _try_build(raw)
    assume(model is not None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RailstabWarning)
        res = modes(model)
    assume(res.formulation.rank > 0 and not res.notes and res.physical)
    # eigenvectors of the non-normal projected A of random models are resolved to about 1e-5
    assert _eq4_residuals(res).max() < 1e-4


def _rigid_to_elastic(raw, stiffness):
    """The same model with every rigid direction replaced by a spring of the given stiffness."""
    import copy

    out = copy.deepcopy(raw)
    for c in out["connections"]:
        for d in c.get("rigid", []):
            c.setdefault("stiffness", {})[d] = stiffness * (1.0 if d != "yaw" else 1.0)
        c["rigid"] = []
    return out


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(random_models())
def test_constrained_eigenvalues_are_limits_of_the_elastic_ones(raw):
    model = _try_build(raw)
    assume(model is not None and raw.get("constraints") is None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RailstabWarning)
        cons = modes(model)
        assume(cons.formulation.rank > 0 and not cons.notes and cons.physical)
        assume(not cons.formulation.dropped_constraints)
        # a rigid row with tiny coefficients (a lever of millimetres) turns into a spring of
        # stiffness k times their square: keep the test in the asymptotic regime
        rows = cons.formulation.matrices.constraints
        assume(np.linalg.norm(rows, axis=1).min() > 0.1)
        target = np.array([m.eigenvalue for m in cons.physical])
        errors = []
        for k in (1e10, 1e12):
            el = modes(build(_rigid_to_elastic(raw, k)))
            p = np.array([m.eigenvalue for m in el.physical])
            errors.append((np.abs(target[:, None] - p[None, :]).min(axis=1) / np.maximum(np.abs(target), 1.0)).max())
    # the law holds asymptotically: a heavily creep-damped mode (c^2 / m of the order of the spring) is
    # not there yet at 1e10 N/m (one random model is 14 % off there, and 0.7 % at 1e12)
    assume(errors[0] < 1e-2)
    # 100 times the stiffness, about a hundredth of the distance (distance ~ 1/stiffness)
    assert errors[1] < 0.05 * errors[0] or errors[1] < 1e-9


def test_stiff_limit_of_the_paper_model():
    lim = stiff_limit("paper-18-100", "axlebox-*", ("x", "y"), np.geomspace(1e9, 1e12, 7))
    assert lim.rate == pytest.approx(-1.0, abs=0.05)
    assert len(lim.pairs) == len([m for m in lim.constrained.physical if m.eigenvalue.imag >= 0])
    for pr in lim.pairs:
        assert pr.relative_distance[-1] < 2e-3 and pr.mac[-1] > 0.999
    # the modes that break the constraints: 2 per constraint row (8 rows: 8 pairs + ... with Im >= 0);
    # their frequencies grow like sqrt(stiffness)
    last = [u for u in lim.unmatched if u["stiffness"] == lim.stiffness[-1]]
    prev = [u for u in lim.unmatched if u["stiffness"] == lim.stiffness[-2]]
    assert len(last) == len(prev) == 8
    growth = np.log(np.median([u["frequency_hz"] for u in last]) / np.median([u["frequency_hz"] for u in prev])) \
        / np.log(lim.stiffness[-1] / lim.stiffness[-2])
    assert growth == pytest.approx(0.5, abs=0.02)


def test_scx_on_top_of_saj_removes_the_longitudinal_spring_set_modes():
    # the paper: adding SCX to SAJ removes the oscillations that deform the spring sets longitudinally
    # (bolster yaw, bogie longitudinal), adds zero eigenvalues violating the constraints, and leaves the
    # other eigenvalues almost unchanged
    cmp = compare("paper-18-100", ["SAJ", "SAJ+SCX"])
    saj, both = cmp.results["SAJ"], cmp.results["SAJ+SCX"]
    assert both.counts()["physical"] == saj.counts()["physical"] - 4
    assert both.counts()["spurious"] == saj.counts()["spurious"] + 4
    gone = [m for m in saj.physical if m.eigenvalue.imag >= 0 and cmp.counterpart("SAJ+SCX", m.index) is None]
    labels = " ".join(m.label for m in gone)
    assert "bolster yaw" in labels and "longitudinal" in labels
    # the oscillatory modes that remain (body sway, the unstable wheelset mode) hardly change
    kept = [(m, cmp.counterpart("SAJ+SCX", m.index)) for m in saj.physical if m.eigenvalue.imag > 0]
    kept = [(m, c) for m, c in kept if c is not None and c[1] > 0.999]
    assert len(kept) >= 2
    for m, (other, mac_value, dist) in kept:
        assert dist < 1e-3


def test_mac_is_scale_invariant():
    a = np.array([1.0, 2.0 + 1j, 0.5])
    assert mac(a, (3 - 2j) * a) == pytest.approx(1.0)
    assert mac(a, np.array([0.0, 0.0, 0.0])) == 0.0


def test_cli_compare_and_limit(cli, tmp_path):
    code, out, err = cli("compare", "--variants", "SF,SAJ,SAJ+SCX", "--shapes", "2")
    assert code == 0, err
    assert "no counterpart" in out and "SAJ+SCX j" in out and "Mode shapes of SF j = 2" in out
    code, out, err = cli("limit", "--connections", "axlebox-*", "--stiffness", "1e9:1e12", "--steps", "4",
                         "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) >= {"stiffness", "rate", "pairs", "unmatched"}
    assert len(doc["stiffness"]) == 4 and doc["rate"] == pytest.approx(-1.0, abs=0.05)
    pr = doc["pairs"][0]
    assert set(pr) >= {"constrained", "elastic", "relative_distance", "mac", "label"}
    assert len(pr["elastic"]) == 4
    assert set(doc["unmatched"][0]) >= {"stiffness", "eigenvalue", "label"}
    pytest.importorskip("matplotlib")
    png = tmp_path / "fig2.png"
    code, _, err = cli("limit", "--connections", "axlebox-*", "--steps", "4", "--plot", png)
    assert code == 0 and png.stat().st_size > 10_000
    code, _, err = cli("limit", "--connections", "nothing-*")
    assert code == 2 and "no connection matches" in err
    code, _, err = cli("compare", "--variants", "SF,XYZ")
    assert code == 2 and "no variant 'XYZ'" in err


def test_the_reproduction_document_is_regenerated_by_its_script(tmp_path):
    pytest.importorskip("matplotlib")
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "docs" / "reproduce_paper.py"
    proc = subprocess.run([sys.executable, str(script), "--out", str(tmp_path)], capture_output=True, text=True,
                          env={**__import__("os").environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stderr
    text = (tmp_path / "paper.md").read_text()
    assert (tmp_path / "fig2.png").stat().st_size > 20_000
    for heading in ("## Table 2", "## Table 3", "## The stiff limit", "## Critical speeds", "## What agrees"):
        assert heading in text
    # the shapes of the paper's Table 3 are found among railstab's modes
    macs = [float(m) for m in __import__("re").findall(r"MAC = ([0-9.]+)", text)]
    assert len(macs) == 5 and min(macs) > 0.9
    # the committed document is the script's output (numbers compared to their printed precision)
    import re

    committed = (Path(__file__).parents[1] / "docs" / "paper.md").read_text()
    number = r"-?\d+\.?\d*(?:e[+-]?\d+)?"
    assert re.sub(number, "#", committed) == re.sub(number, "#", text)
    for a, b in zip(re.findall(number, committed), re.findall(number, text)):
        assert float(a) == pytest.approx(float(b), rel=2e-2, abs=2e-2), (a, b)
