"""The command line against CONTRACT.md: commands, JSON keys, formats."""

import csv
import io
import json
import math

import pytest


def test_modes_json_has_the_contract_keys(cli):
    code, out, err = cli("modes", "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    for key in ("model", "variant", "speed", "method", "stable", "coordinates", "constraints", "modes"):
        assert key in doc
    assert doc["variant"] == "SAJ" and doc["method"] == "projector"
    assert doc["speed"] == pytest.approx(100 / 3.6)
    assert doc["constraints"] == {"rows": 8, "rank": 8, "dropped": []}
    assert len(doc["modes"]) == 34 and len(doc["coordinates"]) == 17
    for mode in doc["modes"]:
        for key in ("eigenvalue", "kind", "frequency_hz", "damping_ratio", "constraint_residual", "label", "shape"):
            assert key in mode
        assert mode["kind"] in ("physical", "zero", "spurious")
        assert set(mode["shape"]) == set(doc["coordinates"])
        if mode["kind"] == "physical":
            mods = [v[0] for v in mode["shape"].values()]
            assert max(mods) == pytest.approx(1.0)
            top = max(mode["shape"].values(), key=lambda v: v[0])
            assert top[1] == pytest.approx(0.0, abs=1e-12)
    assert doc["stable"] is False
    phys = [m for m in doc["modes"] if m["kind"] == "physical"]
    assert doc["stable"] == all(m["eigenvalue"][0] < 0 for m in phys)


def test_both_members_of_a_complex_pair_are_listed(cli):
    _, out, _ = cli("modes", "wheelset", "--format", "json")
    ev = [complex(*m["eigenvalue"]) for m in json.loads(out)["modes"]]
    for p in ev:
        if p.imag:
            assert any(abs(q - p.conjugate()) < 1e-9 * abs(p) for q in ev)


def test_nullspace_method_json(cli):
    code, out, _ = cli("modes", "paper-18-100", "--variant", "SAJ", "--method", "nullspace", "--format", "json")
    doc = json.loads(out)
    assert code == 0 and doc["method"] == "nullspace"
    assert len(doc["modes"]) == 18
    assert not [m for m in doc["modes"] if m["kind"] == "spurious"]


def test_speed_with_units_and_set(cli):
    _, out, _ = cli("modes", "wheelset", "--speed", "72 km/h", "--set", "wheelsets.ws.conicity=0.3", "--format", "json")
    doc = json.loads(out)
    assert doc["speed"] == pytest.approx(20.0)


def test_table_reads_like_the_paper(cli):
    code, out, _ = cli("modes", "--shapes", "2,8")
    assert code == 0
    assert "p_j (1/s)" in out and "spurious (16)" in out and "zero (4)" in out
    assert "±" in out and "verdict: UNSTABLE" in out
    assert "j=2 |γ|" in out and "arg γ" in out and "ws1.yaw" in out


def test_csv_format(cli):
    code, out, _ = cli("modes", "cooperrider", "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert code == 0 and rows
    assert set(rows[0]) == {"j", "re", "im", "frequency_hz", "damping_ratio", "kind", "label", "constraint_residual"}
    p = complex(float(rows[0]["re"]), float(rows[0]["im"]))
    assert float(rows[0]["frequency_hz"]) == pytest.approx(abs(p.imag) / (2 * math.pi), rel=1e-8)


def test_check_and_models(cli):
    code, out, _ = cli("check", "paper-18-100", "--variant", "SAJ+SCX", "--format", "json")
    doc = json.loads(out)
    assert code == 0 and doc["valid"] and doc["constraints"]["rank"] == 10
    assert doc["states"] == {"projector": 34, "nullspace": 14}
    code, out, _ = cli("check", "rigid-bogie")
    assert code == 0 and "OK: the model is valid" in out
    code, out, _ = cli("check", "wheelset", "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert code == 0 and [r["coordinate"] for r in rows] == ["ws.x", "ws.y", "ws.spin", "ws.yaw"]
    code, out, _ = cli("models")
    assert code == 0 and "paper-18-100" in out and "cooperrider" in out
    code, out, _ = cli("models", "--format", "json")
    assert "SAJ+SCX" in json.loads(out)["paper-18-100"]["variants"]


def test_no_command_prints_help_and_the_default_verdict(cli):
    code, out, _ = cli()
    assert code == 0
    assert "usage: railstab" in out and "UNSTABLE" in out and "[SAJ]" in out


def test_plot_writes_a_file(cli, tmp_path):
    pytest.importorskip("matplotlib")
    target = tmp_path / "eig.png"
    code, _, err = cli("modes", "wheelset", "--plot", target)
    assert code == 0, err
    assert target.stat().st_size > 1000
    code, _, err = cli("modes", "wheelset", "--plot", tmp_path / "eig.bmp")
    assert code == 2 and "expected a .png, .svg or .pdf" in err


def test_redundant_constraint_warning_reaches_stderr(cli):
    code, _, err = cli("check", "rigid-bogie", "--set", 'connections.primary-1R.rigid=["x", "y"]',
                       "--set", 'connections.primary-1L.rigid=["x", "y"]')
    assert code == 0
    assert "railstab: warning: redundant constraints" in err and "primary-1R.y" in err


def test_output_on_a_terminal_without_unicode():
    # LANG=C and an ASCII encoding: the tables' symbols are written in ASCII words, never an error
    import os
    import subprocess
    import sys

    env = {**os.environ, "LANG": "C", "LC_ALL": "C", "PYTHONIOENCODING": "ascii"}
    out = subprocess.run([sys.executable, "-m", "railstab", "modes", "--shapes", "2"], capture_output=True,
                         env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    text = out.stdout.decode("ascii")
    assert "j=2 |gamma|" in text and "+-" in text and "verdict: UNSTABLE" in text


def test_threads_option(cli):
    code, out, _ = cli("critical-speed", "wheelset", "--threads", "2", "--format", "json")
    assert code == 0 and json.loads(out)["status"] == "ok"
    code, _, err = cli("critical-speed", "wheelset", "--threads", "0")
    assert code == 2 and "--threads: expected 1 or more" in err


def test_verify_auto_scales_with_the_search(cli):
    code, out, _ = cli("critical-speed", "cooperrider", "--format", "json")
    doc = json.loads(out)
    search = doc["evaluations"] - doc["verification_speeds"]
    from railstab.analysis.critical.engine import VERIFY_MAX, VERIFY_MIN, VERIFY_PER_ANALYSIS

    assert VERIFY_PER_ANALYSIS <= 2.5       # an eigenvalue-only dgeev costs 0.4 to 0.6 of the search's
    assert code == 0 and doc["verification_speeds"] == max(VERIFY_MIN, min(VERIFY_MAX, round(VERIFY_PER_ANALYSIS
                                                                                             * search)))
    assert doc["verification_speeds"] > VERIFY_MIN     # cooperrider's search takes enough analyses to scale
    code, out, _ = cli("critical-speed", "cooperrider", "--verify", "0", "--format", "json")
    assert json.loads(out)["verification_speeds"] == 0
    code, _, err = cli("critical-speed", "cooperrider", "--verify", "many")
    assert code == 2 and "expected a number of speeds or 'auto'" in err
