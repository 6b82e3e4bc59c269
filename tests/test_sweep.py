"""Speed sweeps: tracking through crossings, agreement with the critical speed, the CLI."""

import csv
import io
import json
import math

import numpy as np
import pytest

from railstab import critical_speed
from railstab import sweep

from conftest import build


def wheelset_and_oscillator(k_osc=6.3e4, m_osc=100.0, coupling=0.0):
    """A wheelset on springs (hunting frequency grows with speed) beside a mass on a spring
    (constant frequency): their frequencies cross."""
    raw = {
        "model": {"name": "crossing"},
        "bodies": [{"name": "osc", "label": "oscillator", "mass": m_osc, "dofs": ["y"]}],
        "wheelsets": [{"name": "ws", "mass": 1022.0, "yaw_inertia": 678.0, "spin_inertia": 1.0,
                       "dofs": ["y", "yaw"], "rolling_radius": 0.425, "half_contact_distance": 0.75,
                       "conicity": 0.15, "creep": {"f11": 1.3e7, "f22": 1.1e7}}],
        "connections": [
            {"name": "kw", "between": ["ws", "ground"], "stiffness": {"y": 3.6e6, "yaw": 2.8e6}},
            {"name": "ko", "between": ["osc", "ground"], "stiffness": {"y": k_osc}, "damping": {"y": 50.0}}],
    }
    if coupling:
        raw["connections"].append({"name": "c", "between": ["osc", "ws"], "stiffness": {"y": coupling}})
    return raw


def test_tracking_keeps_identity_through_a_frequency_crossing():
    model = build(wheelset_and_oscillator())
    f_osc = math.sqrt(6.3e4 / 100.0) / (2 * math.pi)   # 4.0 Hz, the hunting frequency near 35 m/s
    res = sweep(model, np.linspace(5.0, 60.0, 400))
    osc = [j for j, lab in enumerate(res.labels) if lab.startswith("oscillator")]
    hunt = [j for j, lab in enumerate(res.labels) if "hunting" in lab and res.frequency_hz[-1, j] > 5]
    assert len(osc) == 1 and hunt
    # the oscillator keeps its constant frequency along its whole track ...
    assert np.allclose(res.frequency_hz[:, osc[0]], f_osc, rtol=1e-3)
    # ... while a hunting mode passes through that frequency
    fh = res.frequency_hz[:, hunt[0]]
    assert fh.min() < f_osc < fh.max()


def test_tracking_through_a_near_crossing_with_weak_coupling():
    model = build(wheelset_and_oscillator(coupling=2e3))
    res = sweep(model, np.linspace(5.0, 60.0, 400))
    osc = [j for j, lab in enumerate(res.labels) if lab.startswith("oscillator")]
    assert len(osc) == 1
    # tracked eigenvalues move continuously (no jump larger than a few grid steps' worth)
    p = res.eigenvalues[:, osc[0]]
    assert np.max(np.abs(np.diff(p))) < 0.05 * np.abs(p).max()


def test_sweep_crossings_agree_with_critical_speed():
    res = sweep("cooperrider", np.linspace(40.0, 100.0, 601))
    exact = critical_speed("cooperrider", 40.0, 100.0, all_crossings=True)
    grid = [c["speed"] for c in res.crossings]
    assert len(grid) == len(exact.crossings) == 3
    for g, e in zip(grid, exact.crossings):
        assert g == pytest.approx(e.speed, abs=0.05)


def test_sweep_projector_and_nullspace_agree():
    v = np.linspace(10, 80, 30)
    a = sweep("rigid-bogie", v, method="projector")
    b = sweep("rigid-bogie", v, method="nullspace")
    ea = np.sort_complex(np.nan_to_num(a.eigenvalues, nan=0.0).ravel())
    eb = np.sort_complex(np.nan_to_num(b.eigenvalues, nan=0.0).ravel())
    assert a.eigenvalues.shape == b.eigenvalues.shape
    assert np.allclose(np.sort(ea.real), np.sort(eb.real), atol=1e-6)


def test_records_and_arrays():
    res = sweep("wheelset", np.linspace(10, 50, 5))
    rec = res.to_records()
    assert set(rec[0]) == {"speed", "mode", "re", "im", "frequency_hz", "damping_ratio", "label"}
    arr = res.to_arrays()
    assert arr["re"].shape == (5, len(res.labels))


def test_cli_critical_speed_json(cli):
    code, out, err = cli("critical-speed", "wheelset", "--range", "10 km/h:400 km/h", "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    for key in ("model", "variant", "range", "critical_speed", "frequency_hz", "label", "eigenvalue", "evaluations"):
        assert key in doc
    assert doc["range"] == pytest.approx([10 / 3.6, 400 / 3.6])
    assert doc["critical_speed"] == pytest.approx(90.5079, rel=1e-5)
    assert doc["critical_speed_kmh"] == pytest.approx(doc["critical_speed"] * 3.6)
    assert doc["eigenvalue"][0] == pytest.approx(0.0, abs=1e-8)
    assert doc["method"] == "nullspace" and doc["status"] == "ok"


def test_cli_critical_speed_table_and_states(cli):
    code, out, _ = cli("critical-speed", "cooperrider", "--range", "10:60")
    assert code == 0 and "stable over the whole range" in out
    code, out, _ = cli("critical-speed", "cooperrider", "--range", "70:80", "--format", "json")
    doc = json.loads(out)
    assert doc["critical_speed"] is None and doc["status"] == "unstable-at-low-end"
    code, out, _ = cli("critical-speed", "cooperrider", "--range", "70:80")
    assert "ALREADY UNSTABLE" in out
    code, out, _ = cli("critical-speed", "cooperrider", "--all")
    assert code == 0 and "stabilising" in out and "km/h" in out


@pytest.mark.parametrize("args, message", [
    (["--range", "10"], "expected VMIN:VMAX"),
    (["--range", "80:10"], "expected 0 < VMIN < VMAX"),
    (["--range", "0:10"], "expected 0 < VMIN < VMAX"),
    (["--range", "10 kg:20"], "expected a speed"),
    (["--tol", "0"], "tolerance"),
])
def test_cli_critical_speed_bad_requests(cli, args, message):
    code, _, err = cli("critical-speed", "wheelset", *args)
    assert code == 2 and message in err


def test_cli_sweep_csv_and_plot(cli, tmp_path):
    code, out, err = cli("sweep", "wheelset", "--range", "10:60", "--steps", "20", "--format", "csv")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    assert list(rows[0]) == ["speed", "mode", "re", "im", "frequency_hz", "damping_ratio", "label"]
    assert len({r["speed"] for r in rows}) == 20
    assert err == ""   # no progress bar when not on a terminal
    pytest.importorskip("matplotlib")
    png = tmp_path / "rl.png"
    code, out, err = cli("sweep", "cooperrider", "--steps", "50", "--plot", png)
    assert code == 0 and png.stat().st_size > 10_000 and "Re p = 0 crossings" in out
    png2 = tmp_path / "cs.svg"
    code, _, _ = cli("critical-speed", "cooperrider", "--plot", png2)
    assert code == 0 and png2.stat().st_size > 10_000


def test_progress_bar_draws_on_a_terminal():
    from railstab.report.progress import ProgressBar

    buf = io.StringIO()
    bar = ProgressBar("sweep", stream=buf, enabled=True)
    bar(50, 100)
    bar(100, 100)
    bar.close()
    assert "100%" in buf.getvalue() and "100/100" in buf.getvalue()
    silent = io.StringIO()
    ProgressBar("x", stream=silent)(1, 2)   # StringIO is not a terminal
    assert silent.getvalue() == ""


def test_undamped_modes_make_no_false_crossings():
    res = sweep("paper-18-100", np.linspace(1.0, 40.0, 40), variant="SF")
    assert [round(c["speed"], 1) for c in res.crossings] == [4.8]


def test_nearly_repeated_real_eigenvalues_keep_their_tracks():
    res = sweep("rigid-bogie", np.linspace(0.05, 5.0, 500))
    counts = np.isfinite(res.eigenvalues).sum(axis=0)
    assert np.all(counts == 500), counts
