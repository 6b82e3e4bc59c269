"""Equivalent conicity (EN 15302) against independent results: a cone, closed forms of a cubic Δr
(elliptic integral, Fourier coefficient, least squares), two cones of different angle, the
standard's own reference cases E1 and E5 (Annex E) within its tolerances (Annex F), noise."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from railstab.errors import RequestError
from railstab.mechanics.contact.conicity import METHODS, RollingRadiusDifference, equivalent_conicity
from railstab.mechanics.contact.creep import complete_elliptic

DATA = Path(__file__).parent / "data" / "en15302"


def _table(case):
    rows = list(csv.DictReader((DATA / f"{case}-delta-r.csv").open()))
    return RollingRadiusDifference([float(r["y"]) for r in rows], [float(r["delta_r"]) for r in rows], source=case)


def _reference(case):
    rows = list(csv.DictReader((DATA / f"{case}-reference.csv").open()))
    return [(float(r["amplitude_mm"]) * 1e-3, float(r["equivalent_conicity"]), float(r["lower"]), float(r["upper"]))
            for r in rows]


@pytest.mark.parametrize("method", METHODS)
def test_a_cone_on_a_knife_edge_rail_has_its_own_conicity_at_every_amplitude(method):
    lam = 0.2
    y = np.linspace(-0.012, 0.012, 241)
    res = equivalent_conicity(RollingRadiusDifference(y, 2 * lam * y), [1e-6, 0.5e-3, 3e-3, 10e-3], method,
                              contact_distance=1.5, rolling_radius=0.46)
    assert res.equivalent_conicity == pytest.approx(lam, rel=1e-8)          # 1 um too: no lost digits
    # Klingel's wavelength 2 pi sqrt(e0 r0 / tan gamma)
    assert res.wavelength == pytest.approx(2 * math.pi * math.sqrt(0.75 * 0.46 / lam), rel=1e-8)


def test_a_cubic_delta_r_against_closed_forms():
    # delta r = 2 lam y + 2 kap y^3: y'' + (lam y + kap y^3) / (e0 r0) = 0 is Duffing's oscillator, of
    # period 4 K(m) / sqrt(a + b A^2), m = b A^2 / (2 (a + b A^2)); so tan ge = pi^2 (lam + kap A^2) / (4 K^2).
    # The harmonic method's Fourier coefficient is lam + 3/4 kap A^2; the least-squares slope / 2 over
    # [-A, A] is lam + 3/5 kap A^2.
    lam, kap = 0.1, 2000.0
    y = np.linspace(-0.012, 0.012, 12001)
    d = RollingRadiusDifference(y, 2 * lam * y + 2 * kap * y ** 3)
    amp = np.array([1e-3, 3e-3, 6e-3, 10e-3])
    m = kap * amp ** 2 / (2 * (lam + kap * amp ** 2))
    k = np.array([complete_elliptic(float(x))[0] for x in m])
    exact = math.pi ** 2 * (lam + kap * amp ** 2) / (4 * k ** 2)
    assert equivalent_conicity(d, amp, "integration").equivalent_conicity == pytest.approx(exact, rel=1e-7)
    assert equivalent_conicity(d, amp, "harmonic").equivalent_conicity == pytest.approx(lam + 0.75 * kap * amp ** 2,
                                                                                      rel=1e-6)
    assert equivalent_conicity(d, amp, "regression").equivalent_conicity == pytest.approx(lam + 0.6 * kap * amp ** 2,
                                                                                        rel=1e-6)


def test_two_cones_of_different_angle_give_the_mean_of_their_wavelengths():
    # slope 2 lam1 left of the equilibrium, 2 lam2 right of it: two half-waves of the two cones,
    # L = pi sqrt(e0 r0) (1/sqrt(lam1) + 1/sqrt(lam2)), whatever the amplitude; and an offset equilibrium
    lam1, lam2, y0 = 0.1, 0.4, -1.3e-3
    y = np.linspace(-0.012, 0.012, 2401)
    dr = np.where(y < y0, 2 * lam1 * (y - y0), 2 * lam2 * (y - y0))
    d = RollingRadiusDifference(y, dr)
    assert d.equilibrium == pytest.approx(y0, abs=1e-15)
    res = equivalent_conicity(d, [1e-3, 4e-3, 7e-3])
    assert res.equivalent_conicity == pytest.approx(4 / (1 / math.sqrt(lam1) + 1 / math.sqrt(lam2)) ** 2, rel=1e-7)
    y1, y2 = d.turning_points([4e-3])
    assert y2[0] - y1[0] == pytest.approx(8e-3, rel=1e-12)
    assert lam1 * (y1[0] - y0) ** 2 == pytest.approx(lam2 * (y2[0] - y0) ** 2, rel=1e-9)     # S(y1) = S(y2)


@pytest.mark.parametrize("case", ["E1", "E5"])
def test_the_standards_reference_cases_within_its_tolerances(case):
    d = _table(case)
    ref = [r for r in _reference(case) if r[0] <= d.reach("integration")]
    assert len(ref) >= 9
    got = equivalent_conicity(d, [r[0] for r in ref]).equivalent_conicity
    for (amp, tan, lower, upper), g in zip(ref, got):
        assert lower <= g <= upper, (amp, g, tan)
        # closer than the tolerance: E1 to its three published digits, E5 (steps in its table) to 0.007
        assert abs(g - tan) <= (0.0015 if case == "E1" else 0.007), (amp, g, tan)


def test_a_symmetric_case_gives_the_same_at_both_signs_and_noise_is_smoothed():
    d = _table("E1")
    assert d.equilibrium == 0.0
    flipped = RollingRadiusDifference(-d.y[::-1], -d.delta_r[::-1])       # the wheelset seen from the other side
    a = [1e-3, 3e-3, 5e-3]
    assert equivalent_conicity(flipped, a).equivalent_conicity == pytest.approx(
        equivalent_conicity(d, a).equivalent_conicity, rel=1e-9)
    rng = np.random.default_rng(1)
    lam = 0.15
    y = np.arange(-100, 101) * 1e-4                                           # 0.1 mm steps, +-10 mm
    noisy = RollingRadiusDifference(y, 2 * lam * y + rng.normal(0, 2e-6, y.size))     # 2 um of noise
    res = equivalent_conicity(noisy, np.arange(1, 9) * 1e-3)
    assert np.abs(res.equivalent_conicity - lam).max() < 0.01
    assert np.abs(np.diff(res.equivalent_conicity)).max() < 0.005


@pytest.mark.parametrize("y, dr, fragment", [
    ([0, 1, 1, 2], [-1, 0, 1, 2], "must increase strictly"),
    ([0, 2, 1, 3], [-1, 0, 1, 2], "must increase strictly"),
    ([0, 1, 2], [1, 2, 3], "does not change sign"),
    ([0, 1, 2], [1, 0, -1], "rise through zero once"),
    ([0, 1, 2, 3, 4], [-1, 1, -1, 1, 2], "changes sign 3 time"),
    ([0, 1, float("nan")], [-1, 0, 1], "finite"),
    ([0, 1], [-1, 1], "at least three points"),
])
def test_bad_tables_are_refused(y, dr, fragment):
    with pytest.raises(RequestError, match=fragment):
        RollingRadiusDifference(np.array(y) * 1e-3, np.array(dr) * 1e-3)


def test_amplitudes_beyond_the_table_are_refused_not_extrapolated():
    d = _table("E5")
    with pytest.raises(RequestError, match="leaves the table"):
        equivalent_conicity(d, [6e-3])
    with pytest.raises(RequestError, match="leaves the table for the harmonic method"):
        equivalent_conicity(d, [5e-3], "harmonic")
    with pytest.raises(RequestError, match="positive amplitudes"):
        equivalent_conicity(d, [0.0])
    with pytest.raises(RequestError, match="--method"):
        equivalent_conicity(d, [1e-3], "klingel")


def test_the_command_line(cli, tmp_path):
    path = DATA / "E1-delta-r.csv"
    code, out, err = cli("conicity", "--delta-r", path, "--amplitudes", "1,2,3 mm", "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["method"] == "integration"
    assert doc["amplitudes"] == pytest.approx([1e-3, 2e-3, 3e-3])
    assert len(doc["equivalent_conicity"]) == len(doc["wavelength"]) == 3
    assert doc["equivalent_conicity"][2] == pytest.approx(0.188, abs=0.0015)           # EN 15302 E1 at 3 mm
    code, out, err = cli("conicity", "--delta-r", path)
    assert code == 0 and "at 3 mm: integration 0.18" in out and "the defaults (1 to 10 mm)" in out, err
    code, out, err = cli("conicity", "--delta-r", path, "--amplitudes", "0.001,0.002", "--format", "csv")
    assert code == 0 and out.splitlines()[0] == "amplitude,equivalent_conicity,wavelength" and len(out.splitlines()) == 3
    bad = tmp_path / "bad.csv"
    bad.write_text("y,dr\n0,1\n")
    for argv, fragment in [
        (["--delta-r", bad], "expected the header 'y,delta_r'"),
        (["--delta-r", tmp_path / "missing.csv"], "cannot be read"),
        (["--delta-r", path, "--amplitudes", "1 mm,2"], "give the unit once at the end"),
        (["--delta-r", path, "--amplitudes", "1,2,3 kg"], "expected a length"),
        (["--delta-r", path, "--amplitudes", "1,,3 mm"], "--amplitudes"),
        (["--delta-r", path, "--amplitudes", "9 mm"], "leaves the table"),
        (["--delta-r", path, "--rolling-radius", "0 mm"], "--rolling-radius"),
    ]:
        code, _, err = cli("conicity", *argv)
        assert code == 2 and fragment in err, (argv, err)
    bad.write_text("y,delta_r\n0,-1e-3\n1e-3,x\n")
    code, _, err = cli("conicity", "--delta-r", bad)
    assert code == 2 and "row 3" in err, err


def test_a_plateau_of_zero_delta_r_is_free_play():
    # delta r = 0 for |y| <= 2 mm, a 0.2 cone beyond: no restoring force within the plateau (no
    # oscillation, tan ge = 0); beyond it, two straight runs of 2 mm each and two half-waves of the
    # cone: L = 2 sqrt(e0 r0) (2 * 2 w / sqrt(2 lam (A - w) ...)) -- checked against the kinematic
    # motion integrated step by step instead
    lam, w = 0.2, 2e-3
    y = np.linspace(-0.01, 0.01, 2001)
    dr = np.where(np.abs(y) <= w, 0.0, 2 * lam * (y - np.sign(y) * w))
    d = RollingRadiusDifference(y, dr)
    assert d.free_play() == pytest.approx(w)
    res = equivalent_conicity(d, [0.5e-3, 1.9e-3, 3e-3, 6e-3])
    assert list(res.equivalent_conicity[:2]) == [0.0, 0.0] and np.isinf(res.wavelength[:2]).all()
    y1, y2 = d.turning_points([0.5e-3, 3e-3])
    assert y2 - y1 == pytest.approx([1e-3, 6e-3])
    # beyond the plateau: the straight run 2w at slope psi_max = sqrt(lam (A - w)^2 / (e0 r0)) and the
    # cone's half-wave pi sqrt(e0 r0 / lam) on each side: I = 2 w / sqrt(lam (A - w)^2) + pi / sqrt(lam)
    for amp, tan in zip((3e-3, 6e-3), res.equivalent_conicity[2:]):
        i = 2 * w / math.sqrt(lam * (amp - w) ** 2) + math.pi / math.sqrt(lam)
        assert tan == pytest.approx(math.pi ** 2 / i ** 2, rel=1e-6)
