"""The catalogue of bad, absurd and hostile input (issue 10): each input with the exit status it
must give and a fragment of its message, then the studies' files under edits, damage, two
writers and signals, on real processes with bounded time.

Exit status 2 is a user's mistake (the message names the file or option, the key and what was
expected); 0 is a result.  No input may be silently reinterpreted, hang, or end as an internal
error (exit 1).
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from railstab import load_model, modes
from railstab.errors import RailstabError, RequestError
from railstab.study import grid_points, parse_vary, run_study

@pytest.fixture(autouse=True)
def two_gigabytes(monkeypatch):
    """A memory budget of 2 GB whatever the machine, so that the refusals by estimate are the same
    on every machine (and a machine with much memory does not start the work)."""
    import railstab.resources

    monkeypatch.setattr(railstab.resources, "memory_budget", lambda: 2 * 10**9)


WHEELSET = (Path(__file__).parents[1] / "src" / "railstab" / "models" / "wheelset.toml").read_text()


def wheelset_file(tmp_path, name="w.toml", replace=(), append=""):
    """The bundled wheelset model as a file, with text replaced (each (old, new) must occur)."""
    text = WHEELSET
    for old, new in replace:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text + append)
    return path


RIGID = """
[model]
name = "fixed body"
speed = "30 m/s"
[[bodies]]
name = "b"
mass = "1000 kg"
yaw_inertia = "100 kg*m^2"
[[connections]]
name = "fix"
between = ["b", "ground"]
at = [[0, 0], [0, 0]]
rigid = ["x", "y", "yaw"]
"""

NO_YAW = """
[model]
name = "no yaw"
speed = "30 m/s"
[[bodies]]
name = "b"
mass = "1000 kg"
yaw_inertia = "100 kg*m^2"
dofs = ["x", "y"]
[[connections]]
name = "k"
between = ["b", "ground"]
at = [[0, 0], [0, 0]]
stiffness = { x = "1 MN/m", y = "1 MN/m", yaw = "1 MN*m/rad" }
"""

LAT = 'lateral_stiffness = "3.646 MN/m"'
MASS = 'mass = "1022 kg"'

# (id, file edits or a file text, command line after the model, exit status, message fragment)
FILE_CASES = [
    ("digit-grouping", [(LAT, 'lateral_stiffness = "3 646 000 N/m"')], ["modes"], 2, "no digit grouping"),
    ("grouping-12-500", [(LAT, 'lateral_stiffness = "12 500 N/m"')], ["modes"], 2, "no digit grouping"),
    ("decimal-comma", [(MASS, 'mass = "1022,5 kg"')], ["modes"], 2, "not a comma"),
    ("conicity-comma", [("conicity = 0.15 ", 'conicity = "0,15" ')], ["modes"], 2, "not a comma"),
    ("leading-zero", [(MASS, 'mass = "022 kg"')], ["modes"], 2, "leading zero"),
    ("underscore-grouping", [(MASS, 'mass = "1_022 kg"')], ["modes"], 2, "no digit grouping"),
    ("power-of-numbers", [(MASS, 'mass = "9**9**9 kg"')], ["modes"], 2, "cannot read '**9**9 kg'"),
    ("huge-unit-power", [(MASS, 'mass = "1 kg^999999"')], ["modes"], 2, "a unit power of 999999"),
    ("overflow", [(MASS, 'mass = "1e400 kg"')], ["modes"], 2, "too large"),
    ("nan-string", [(MASS, 'mass = "nan kg"')], ["modes"], 2, "expected a mass (kg)"),
    ("bare-inf-string", [(MASS, 'mass = "inf"')], ["modes"], 2, "expected a mass (kg)"),
    ("unused-junk-parameter", [("[parameters]\n", '[parameters]\njunk = "abc"\n')], ["modes"], 2,
     "parameters.junk: expected a number, a quantity with units or the name of another parameter"),
    ("unused-bad-unit", [("[parameters]\n", '[parameters]\njunk = "3 furlongs per fortnight squared"\n')], ["modes"],
     2, "parameters.junk"),
    ("self-reference", [("[parameters]\n", '[parameters]\nloop = "loop"\n')], ["modes"], 2, "refers to itself"),
    ("cycle", [("[parameters]\n", '[parameters]\na = "b"\nb = "-a"\n')], ["modes"], 2, "refers to itself"),
    ("deep-nesting", [], ["modes"], 2, "nested too deeply"),
    ("direction-on-no-dof", NO_YAW, ["modes"], 2, "connections[k].stiffness.yaw: a stiffness in direction 'yaw' "
                                                 "acts on no degree of freedom"),
    ("rigid-critical-speed", RIGID, ["critical-speed"], 2, "no degree of freedom with motion"),
    ("rigid-sensitivity", RIGID, ["sensitivity"], 2, "no degree of freedom with motion"),
    ("rigid-sweep", RIGID, ["sweep"], 2, "no degree of freedom with motion"),
    ("rigid-study", RIGID, ["study", "--vary", "bodies.b.mass=1000:2000:2"], 2, "no degree of freedom with motion"),
    ("rigid-modes-is-a-result", RIGID, ["modes"], 0, ""),
    ("set-blamed", [], ["modes", "--set", "lateral_stiffness=-1"], 2,
     "--set lateral_stiffness (in "),
    ("set-grammar", [], ["modes", "--set", "lateral_stiffness=1 N*m/rad"], 2, "an angular stiffness (N*m/rad)"),
    ("set-power", [], ["modes", "--set", "lateral_stiffness=9**9**9 N/m"], 2, "cannot read '**9**9 N/m'"),
    ("set-deep", [], ["modes", "--set", "lateral_stiffness=" + "[" * 40 + "]" * 40], 2, "nested too deeply"),
    ("speed-comma", [], ["modes", "--speed", "27,8 m/s"], 2, "not a comma"),
    ("speed-power", [], ["modes", "--speed", "9**9**9 m/s"], 2, "cannot read"),
    ("speed-nan", [], ["modes", "--speed", "nan"], 2, "--speed"),
    ("sweep-steps-memory", [], ["sweep", "--steps", "10000000"], 2, "of memory"),
    ("vary-mixed-units", [], ["study", "--vary", "lateral_stiffness=1 MN/m:2 kg:3"], 2, "different units"),
    ("vary-wrong-unit", [], ["study", "--vary", "lateral_stiffness=1 kg:2 kg:3"], 2, "expected a stiffness"),
    ("vary-huge-grid", [], ["study", "--vary", "lateral_stiffness=1e6:2e6:100000000000"], 2, "of memory"),
    ("sample-mixed-units", [], ["study", "--sample", "lateral_stiffness~uniform(1 MN/m,2 kg)"], 2, "different units"),
    ("sample-inf-sigma", [], ["study", "--sample", "lateral_stiffness~normal(1e6,inf)"], 2, "--sample"),
    ("sample-nan-mean", [], ["study", "--sample", "lateral_stiffness~normal(nan,1)"], 2, "--sample"),
    ("sample-overflow", [], ["study", "--sample", "lateral_stiffness~uniform(1e6,1e400)"], 2, "--sample"),
    ("sample-too-wide", [], ["study", "--sample", "lateral_stiffness~uniform(-1e308,1e308)"], 2, "too wide"),
    ("seed-negative", [], ["study", "--sample", "lateral_stiffness~uniform(1e6,2e6)", "--samples", "4",
                           "--seed", "-1"], 2, "--seed"),
    ("chunk-zero", [], ["study", "--vary", "lateral_stiffness=1e6:2e6:3", "--chunk", "0"], 2, "--chunk"),
    ("chunk-negative", [], ["study", "--vary", "lateral_stiffness=1e6:2e6:3", "--chunk", "-5"], 2, "--chunk"),
    ("scheduler-malformed", [], ["study", "--vary", "lateral_stiffness=1e6:2e6:3", "--scheduler", "tcp://:::x"], 2,
     "--scheduler"),
    ("scheduler-no-port", [], ["study", "--vary", "lateral_stiffness=1e6:2e6:3", "--scheduler", "nonsense"], 2,
     "--scheduler"),
    ("workers-absurd", [], ["study", "--vary", "lateral_stiffness=1e6:2e6:3", "--workers", "100000"], 2,
     "only slow the study down"),
    ("resume-and-overwrite", [], ["study", "--vary", "lateral_stiffness=1e6:2e6:3", "--output", "x.csv", "--resume",
                                  "--overwrite"], 2, "give one"),
    # second round (a fuzzing pass after the first fixes)
    ("arabic-digits", [(MASS, 'mass = "\u0661\u0660\u0662\u0662 kg"')], ["modes"], 2, "expected a mass (kg)"),
    ("arabic-digits-speed", [], ["modes", "--speed", "\u0661\u0662\u0663"], 2, "--speed"),
    ("fullwidth-digits-steps", [], ["sweep", "--steps", "\uff11\uff10"], 2, "digits 0-9"),
    ("underflow-file", [("conicity = 0.15 ", "conicity = 1e-400 ")], ["modes"], 2, "too small for floating point"),
    ("underflow-set", [], ["modes", "--set", "lateral_stiffness=1e-400"], 2, "too small for floating point"),
    ("underflow-quantity", [], ["modes", "--set", "lateral_stiffness=1e-400 N/m"], 2, "too small for floating point"),
    ("integer-400-digits", [], ["check", "--set", "lateral_stiffness=" + "1" * 400], 2, "a number of 400 digits"),
    ("integer-5000-digits", [], ["check", "--set", "lateral_stiffness=" + "1" * 5000], 2, "parameters.lateral_stiffness"),
    ("integer-5000-digits-file", [(LAT, "lateral_stiffness = " + "1" * 5000)], ["check"], 2, "malformed TOML"),
    ("tol-below-round-off", [], ["critical-speed", "--tol", "1e-16"], 2, "--tol"),
    ("tol-nan", [], ["critical-speed", "--tol", "nan"], 2, "--tol"),
    ("speed-too-high", [], ["modes", "--speed", "1e308"], 2, "--speed: the speed must be between"),
    ("damping-speed-too-high", [], ["study", "--vary", "lateral_stiffness=1e6:2e6:3", "--quantity", "damping",
                                    "--speed", "1e308"], 2, "--speed: the speed must be between"),
    ("check-speed-too-high", [], ["check", "--speed", "1e308"], 2, "--speed: the speed must be between"),
    ("mass-out-of-range", [], ["critical-speed", "--set", "wheelsets.ws.mass=1e300 kg"], 2, "physical range"),
    ("empty-directions", [], ["limit", "--directions", ""], 2, "--directions"),
    ("empty-direction-entry", [], ["limit", "--directions", ","], 2, "--directions"),
    ("empty-variant-entry", [], ["compare", "--variants", "none,"], 2, "--variants"),
    ("repeated-variant", [], ["compare", "--variants", "none,none"], 2, "given twice"),
    ("empty-parameters", [], ["sensitivity", "--parameters", ""], 2, "--parameters"),
    ("empty-variant", [], ["modes", "--variant", ""], 2, "--variant"),
    ("empty-output", [], ["study", "--vary", "lateral_stiffness=1e6:2e6:3", "--output", ""], 2, "--output: empty"),
    ("limit-mode-without-plot", [], ["limit", "--mode", "99"], 2, "--plot"),
    ("vary-a-list", [], ["study", "--vary", "wheelsets.ws.dofs=1:2:3"], 2, "not a number of the model"),
    ("vary-rigid", [], ["study", "--vary", "connections.suspension.rigid=1:2:3"], 2, "not a number of the model"),
    ("vary-a-name", [], ["study", "--vary", "wheelsets.ws.name=1:2:3"], 2, "cannot be set by a key path"),
    ("sample-the-title", [], ["study", "--sample", "model.name~uniform(1,2)"], 2, "not a number of the model"),
    ("vary-unused-parameter", [("[parameters]\n", "[parameters]\nunused = 5\n")], ["study", "--vary", "unused=1:2:2"],
     2, "used nowhere"),
    ("set-a-name", [], ["modes", "--set", "wheelsets.ws.name=ws2"], 2, "cannot be set by a key path"),
    ("set-a-table-as-title", [], ["modes", "--set", "model.name={a=1}"], 2, "expected a text"),
    ("set-parameter-of-another-dimension", [], ["modes", "--set", "lateral_stiffness=yaw_stiffness"], 2,
     "--set lateral_stiffness (in "),
    ("set-unknown-direction", [], ["modes", "--set", "connections.suspension.stiffness.z=1"], 2,
     "--set connections.suspension.stiffness.z (in "),
    ("duplicate-constraints", [("[[connections]]", '[[constraints]]\nname = "c1"\nterms = { "ws.x" = 1.0 }\n'
                                                   '[[constraints]]\nname = "c1"\nterms = { "ws.y" = 1.0 }\n'
                                                   '[[connections]]')], ["modes"], 2, "two constraints are named"),
    ("non-ascii-name", [('name = "ws"', 'name = "k\u00f6rper"'), ('"ws", "ground"', '"k\u00f6rper", "ground"')],
     ["modes"], 2, "ASCII letters"),
]


@pytest.mark.parametrize("edits, argv, status, fragment", [c[1:] for c in FILE_CASES], ids=[c[0] for c in FILE_CASES])
def test_catalogue(tmp_path, cli, monkeypatch, edits, argv, status, fragment):
    monkeypatch.chdir(tmp_path)
    if isinstance(edits, str):
        path = tmp_path / "m.toml"
        path.write_text(edits)
    elif argv == ["modes"] and not edits:        # deep-nesting
        path = wheelset_file(tmp_path, append="\n[extra]\nx = " + "[" * 2000 + "]" * 2000 + "\n")
    else:
        path = wheelset_file(tmp_path, replace=edits)
    if argv[0] == "limit":           # a model with elastic connections to make rigid
        code, out, err = cli(argv[0], "paper-18-100", "--variant", "SF", "--connections", "axlebox-*", *argv[1:])
    else:
        code, out, err = cli(argv[0], path, *argv[1:])
    assert code == status, (code, err)
    assert fragment in err, err
    if status == 2:
        assert "internal error" not in err and "Traceback" not in err
        assert "railstab: error:" in err          # after argparse's usage line, for its own errors


def test_chains_of_any_length_are_followed(tmp_path, cli):
    chain = "".join(f'p{i} = "p{i + 1}"\n' for i in range(600)) + 'p600 = "3.646 MN/m"\n'
    path = wheelset_file(tmp_path, replace=[("[parameters]\n", "[parameters]\n" + chain),
                                            ('y = "lateral_stiffness"', 'y = "p0"')])
    code, out, err = cli("modes", path, "--format", "json")
    assert code == 0, err
    reference = modes(load_model("wheelset"))
    assert np.allclose(modes(load_model(path)).eigenvalues, reference.eigenvalues)


def test_a_bare_number_string_is_si_and_grammar_checked():
    # "1022" and "1022.0" as strings are SI numbers; the same mass as a float gives the same model
    a = load_model("wheelset", overrides=[("wheelsets.ws.mass", "1022")])
    b = load_model("wheelset", overrides=[("wheelsets.ws.mass", 1022.0)])
    assert a.bodies[0].mass == b.bodies[0].mass == 1022.0
    with pytest.raises(RailstabError, match="leading zero"):
        load_model("wheelset", overrides=[("wheelsets.ws.mass", "01022")])


@pytest.mark.parametrize("special", ["/dev/zero", "fifo", "folder"])
def test_non_regular_model_files_are_refused_without_blocking(tmp_path, cli, special):
    if special == "fifo":
        target = tmp_path / "m.toml"
        os.mkfifo(target)
    elif special == "folder":
        target = tmp_path / "m.toml"
        target.mkdir()
    else:
        target = special
    code, _, err = cli("modes", target)
    assert code == 2 and ("not a regular file" in err or "a folder" in err), err


def test_output_that_cannot_be_written(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.csv").mkdir()
    base = ["study", "wheelset", "--vary", "lateral_stiffness=1e6:2e6:2", "--range", "1:60"]
    code, _, err = cli(*base, "--output", "x.csv")
    assert code == 2 and "is a folder" in err, err
    code, _, err = cli(*base, "--output", "missing/x.csv")
    assert code == 2 and "does not exist" in err, err
    if os.geteuid() != 0:            # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        code, _, err = cli(*base, "--output", "ro/x.csv")
        assert code == 2 and "--output" in err and "internal error" not in err, err


def test_workers_beyond_the_cores_are_warned(monkeypatch, recwarn):
    import railstab.study.runner as runner

    monkeypatch.setattr(runner, "cores", lambda: 1)
    pts = grid_points([parse_vary("lateral_stiffness=1e6:2e6:2")])
    run_study("wheelset", ["lateral_stiffness"], pts, 1.0, 60.0, workers=2)
    assert any("the processes share the cores" in str(w.message) for w in recwarn.list)
    with pytest.raises(RequestError, match="only slow the study down"):
        run_study("wheelset", ["lateral_stiffness"], pts, 1.0, 60.0, workers=5)


@pytest.mark.parametrize("chunk", [0, -5, 2.5, True])
def test_run_study_refuses_a_chunk_that_is_not_a_count(chunk):
    pts = grid_points([parse_vary("lateral_stiffness=1e6:2e6:2")])
    with pytest.raises(RequestError, match="--chunk"):
        run_study("wheelset", ["lateral_stiffness"], pts, 1.0, 60.0, chunk=chunk)


@pytest.mark.parametrize("j", [0, -1, 999, "a", 1.0, True])
def test_mode_indices_are_one_based_and_checked(j):
    res = modes("wheelset")
    with pytest.raises(RequestError, match="1-based"):
        res.shape(j)
    assert res.shape(1) == dict(zip(res.coordinates, res.modes[0].shape))
    assert res.shape(len(res.modes)) == dict(zip(res.coordinates, res.modes[-1].shape))


# ----------------------------------------------------------------------------- hostile text
def test_terminal_escapes_in_names_are_printed_escaped(tmp_path, cli):
    path = wheelset_file(tmp_path, replace=[('name = "Single wheelset on lateral and yaw springs"',
                                             'name = "W\\u001b[31mRED\\u001b]0;pwned\\u0007\\u009b2J"')])
    code, out, err = cli("modes", path)
    assert code == 0, err
    assert "\x1b" not in out and "\x07" not in out and "\x9b" not in out
    assert "W\\x1b[31mRED\\x1b]0;pwned\\x07\\x9b2J" in out


def test_csv_cells_a_spreadsheet_would_evaluate_are_quoted_and_read_back(tmp_path):
    out = tmp_path / "s.csv"
    evil = '=HYPERLINK("http://example.invalid")'
    pts = grid_points([parse_vary("conicity=0.1:0.2:3")])
    kw = dict(variant="SAJ", overrides=[("bodies.carbody.label", evil)], output=out, chunk=1)
    first = run_study("paper-18-100", ["conicity"], pts, 1.0, 60.0, **kw)
    cells = [r["label"] for r in csv.DictReader(out.open())]
    assert len(cells) == 3 and all(c.startswith("'=HYPERLINK") for c in cells)
    # a resume reads the rows back: the labels are the texts, exactly
    resumed = run_study("paper-18-100", ["conicity"], pts, 1.0, 60.0, resume=True, **kw)
    assert resumed.evaluated == 0
    labels = [r["label"] for r in resumed.records]
    assert labels == [r["label"] for r in first.records]
    assert all(label.startswith(evil) for label in labels)


# ----------------------------------------------------------------------------- studies and their files
def _study(model, out, n=6, resume=False, **kw):
    pts = grid_points([parse_vary(f"lateral_stiffness=1e6:4e6:{n}")])
    return run_study(str(model), ["lateral_stiffness"], pts, 1.0, 60.0, output=out, resume=resume, chunk=2, **kw)


def _rows(path):
    return list(csv.DictReader(Path(path).open()))


def test_an_edited_model_is_never_resumed(tmp_path):
    model = wheelset_file(tmp_path)
    out = tmp_path / "s.csv"
    _study(model, out)
    model.write_text(model.read_text().replace(MASS, 'mass = "1122 kg"'))
    with pytest.raises(RequestError, match="model file content"):
        _study(model, out, resume=True)
    model.write_text(WHEELSET)                            # the same content again, and at another path: resumable
    moved = tmp_path / "elsewhere.toml"
    moved.write_text(WHEELSET)
    assert _study(moved, out, resume=True).evaluated == 0


@pytest.mark.parametrize("change", [dict(vmax=70.0), dict(tol=1e-7), dict(verify=5),
                                    dict(overrides=[("wheelsets.ws.conicity", 0.2)])])
def test_a_resume_with_other_settings_is_refused(tmp_path, change):
    out = tmp_path / "s.csv"
    pts = grid_points([parse_vary("lateral_stiffness=1e6:4e6:4")])
    run_study("wheelset", ["lateral_stiffness"], pts, 1.0, 60.0, output=out)
    kw = dict(vmin=1.0, vmax=60.0)
    kw.update({k: v for k, v in change.items() if k == "vmax"})
    rest = {k: v for k, v in change.items() if k != "vmax"}
    with pytest.raises(RequestError, match="another study"):
        run_study("wheelset", ["lateral_stiffness"], pts, kw["vmin"], kw["vmax"], output=out, resume=True, **rest)


def test_existing_results_are_kept_unless_overwrite(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = ["study", "wheelset", "--vary", "lateral_stiffness=1e6:2e6:2", "--range", "1:60", "--output", "s.csv"]
    assert cli(*base)[0] == 0
    before = (tmp_path / "s.csv").read_text()
    code, _, err = cli(*base[:2], "--vary", "lateral_stiffness=1e6:3e6:2", "--range", "1:60", "--output", "s.csv")
    assert code == 2 and "--overwrite replaces it" in err, err
    assert (tmp_path / "s.csv").read_text() == before
    code, _, err = cli(*base[:2], "--vary", "lateral_stiffness=1e6:3e6:2", "--range", "1:60", "--output", "s.csv",
                       "--overwrite")
    assert code == 0, err
    assert [float(r["lateral_stiffness"]) for r in _rows(tmp_path / "s.csv")] == [1e6, 3e6]


def test_damaged_rows_are_reported_and_recomputed(tmp_path):
    model = wheelset_file(tmp_path)
    clean = tmp_path / "clean.csv"
    _study(model, clean)
    reference = {r["point"]: r for r in _rows(clean)}
    out = tmp_path / "s.csv"
    _study(model, out)
    lines = out.read_text().splitlines()
    head, body = lines[0], lines[1:]
    edited = list(body)
    edited[5] = edited[5].rsplit(",", 1)[0] + ",-1"                 # the last point's index made -1
    edited[1] = "2.0" + edited[1][edited[1].index(","):]           # a parameter that is not point 1's
    edited[2] = edited[2].rsplit(",", 1)[0] + ",x"                  # an index that does not parse
    edited.append(edited[0])                                         # point 0 twice
    edited.append("garbage,,")                                       # too few fields
    out.write_text("\n".join([head] + edited) + "\n")
    with pytest.warns(Warning, match=r"rows? of .* refused and computed again"):
        st = _study(model, out, resume=True)
    assert st.evaluated == 4                  # points 0 (twice), 1, 2 and 5; 3 and 4 kept
    final = _rows(out)
    assert sorted(r["point"] for r in final) == sorted(reference)     # each point once
    assert {r["point"]: r for r in final} == reference                # and equal to a clean run


# ----------------------------------------------------------------------------- processes: two writers, signals
SLOW = ["study", "cooperrider", "--vary", "model.speed=10:20:20000", "--range", "3:140", "--chunk", "32"]


def _start(out, *extra):
    cmd = [sys.executable, "-m", "railstab", *SLOW, "--output", str(out), *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)


def _wait_for_rows(out, proc, rows=40, timeout=90.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if out.exists() and out.read_text().count("\n") > rows:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.kill()
    pytest.fail("the study wrote no rows in time")


def _children(pid):
    found = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in found]


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"        # a zombie has ended (its parent is gone; init reaps it)


def _check_rows(out):
    rows = _rows(out)
    points = [int(r["point"]) for r in rows]
    assert len(points) == len(set(points))
    assert all(r["status"] == "ok" for r in rows)
    return len(rows)


def test_a_second_study_on_the_same_output_is_refused(tmp_path):
    out = tmp_path / "s.csv"
    first = _start(out, "--workers", "1")
    try:
        _wait_for_rows(out, first)
        second = subprocess.run([sys.executable, "-m", "railstab", *SLOW, "--output", str(out), "--resume"],
                                capture_output=True, text=True, timeout=60)
        assert second.returncode == 2, second.stderr
        assert "another study is writing this file now" in second.stderr
        assert first.poll() is None                  # the first one is untouched
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    _check_rows(out)
    # the killed study's lock went with its process: a resume may take it now
    lock = out.with_name("s.csv.study")
    import fcntl
    with open(lock, "r+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)


@pytest.mark.skipif(not hasattr(os, "killpg"), reason="POSIX signals")
@pytest.mark.parametrize("signals", [("INT", "INT"), ("INT",) * 5, ("TERM",), ("INT", "TERM", "INT")],
                         ids=["ctrl-c-twice", "ctrl-c-five-times", "sigterm", "int-term-int"])
def test_any_sequence_of_interrupts_ends_a_pooled_study_promptly(tmp_path, signals):
    out = tmp_path / "s.csv"
    proc = _start(out, "--workers", "2")
    _wait_for_rows(out, proc)
    children = _children(proc.pid)
    t0 = time.time()
    for name in signals:        # to the whole process group, as a terminal's Ctrl-C
        os.killpg(proc.pid, getattr(signal, f"SIG{name}"))
        time.sleep(0.02)
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("the study did not end within 20 s of the signals")
    assert time.time() - t0 < 20
    assert proc.returncode in (130, 143), err
    assert "what was written is kept" in err.decode()
    assert "Traceback" not in err.decode() and "leaked" not in err.decode(), err.decode()
    deadline = time.time() + 5
    while any(_alive(c) for c in children) and time.time() < deadline:
        time.sleep(0.05)
    assert not any(_alive(c) for c in children), "workers outlived the study"
    kept = _check_rows(out)
    assert kept > 40


# ----------------------------------------------------------------------------- second round: files, streams, API
def test_an_empty_model_argument_or_a_folder_path_is_refused(cli, tmp_path):
    code, _, err = cli("modes", "")
    assert code == 2 and "MODEL: empty" in err, err
    code, _, err = cli("modes", str(wheelset_file(tmp_path)) + "/")
    assert code == 2 and "slash" in err, err
    code, _, err = cli("modes", "paper-18-100", "--variant", "NONE")     # 'none' is exact, as every variant name
    assert code == 2 and "no variant 'NONE'" in err, err


def test_a_huge_model_is_refused_by_its_memory_estimate_before_any_work(tmp_path, cli):
    text = WHEELSET + "".join(f'[[bodies]]\nname = "b{i}"\nmass = 100\nyaw_inertia = 10\n[[connections]]\n'
                              f'name = "c{i}"\nbetween = ["b{i}", "ground"]\n'
                              "stiffness = { x = 1e6, y = 1e6, yaw = 1e6 }\n" for i in range(1000))
    path = tmp_path / "big.toml"
    path.write_text(text)
    code, _, err = cli("check", path)
    assert code == 2 and "a model of 3004 coordinates" in err and "would need about" in err, err


def test_a_device_as_study_output_is_refused(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "full.csv").symlink_to("/dev/null")
    code, _, err = cli("study", "wheelset", "--vary", "lateral_stiffness=1e6:2e6:2", "--range", "1:60",
                       "--output", "full.csv")
    assert code == 2 and "not a regular file" in err, err


def test_a_full_disk_during_a_study_is_an_input_error_and_keeps_the_rows_written(tmp_path, monkeypatch):
    import errno

    import railstab.study.runner as runner

    calls = {"n": 0}
    real = os.fsync

    def fsync(fd):
        calls["n"] += 1
        if calls["n"] > 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(runner.os, "fsync", fsync)
    out = tmp_path / "s.csv"
    pts = grid_points([parse_vary("lateral_stiffness=1e6:4e6:8")])
    with pytest.raises(RequestError, match="cannot be written .No space left on device"):
        run_study("wheelset", ["lateral_stiffness"], pts, 1.0, 60.0, output=out, chunk=2)
    monkeypatch.setattr(runner.os, "fsync", real)
    assert len(_rows(out)) >= 4
    st = run_study("wheelset", ["lateral_stiffness"], pts, 1.0, 60.0, output=out, chunk=2, resume=True)
    assert sorted(int(r["point"]) for r in _rows(out)) == list(range(8)) and st.evaluated <= 4


@pytest.mark.parametrize("redirect", ["> /dev/full", ">&-"], ids=["full", "closed"])
def test_results_that_cannot_reach_standard_output_give_exit_2(redirect):
    proc = subprocess.run(["bash", "-c", f"{sys.executable} -m railstab modes wheelset {redirect}"],
                          capture_output=False, stderr=subprocess.PIPE, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "cannot write the results to standard output" in proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr


API_ERRORS = [
    ("modes-none", lambda: modes(None)),
    ("modes-int", lambda: modes(5)),
    ("load-int", lambda: load_model(5)),
    ("variant-int", lambda: modes("wheelset", variant=5)),
    ("overrides-int", lambda: modes("wheelset", overrides=5)),
    ("overrides-short-pair", lambda: modes("wheelset", overrides=[("a",)])),
    ("overrides-dict", lambda: modes("wheelset", overrides={"lateral_stiffness": 1})),
    ("overrides-text", lambda: modes("wheelset", overrides="ab")),
    ("overrides-name-int", lambda: modes("wheelset", overrides=[(5, 1)])),
    ("speed-huge-int", lambda: modes("wheelset", speed=10**400)),
    ("override-huge-int", lambda: modes("wheelset", overrides=[("lateral_stiffness", 10**400)])),
    ("dict-none", lambda: __import__("railstab").model_from_dict(None)),
    ("dict-int", lambda: __import__("railstab").model_from_dict(5)),
    ("parameter-name-int", lambda: __import__("railstab").model_from_dict(
        {"bodies": [{"name": "b", "mass": 1, "yaw_inertia": 1}], "parameters": {5: 1}})),
    ("study-overrides-int", lambda: run_study("wheelset", ["lateral_stiffness"], [[1e6]], 1, 60, overrides=5)),
    ("study-overrides-text", lambda: run_study("wheelset", ["lateral_stiffness"], [[1e6]], 1, 60, overrides=["a=b"])),
    ("study-tol-text", lambda: run_study("wheelset", ["lateral_stiffness"], [[1e6]], 1, 60, tol="a")),
    ("study-output-int", lambda: run_study("wheelset", ["lateral_stiffness"], [[1e6]], 1, 60, output=5)),
    ("study-name-int", lambda: run_study("wheelset", [5], [[1e6]], 1, 60)),
    ("study-points-text", lambda: run_study("wheelset", ["lateral_stiffness"], [["a"]], 1, 60)),
    ("study-points-3d", lambda: run_study("wheelset", ["lateral_stiffness"], np.ones((2, 1, 1)), 1, 60)),
    ("study-points-complex", lambda: run_study("wheelset", ["lateral_stiffness"], np.array([[1e6 + 1j]]), 1, 60)),
    ("study-progress-int", lambda: run_study("wheelset", ["lateral_stiffness"], [[1e6]], 1, 60, progress=5)),
    ("study-resume-without-output", lambda: run_study("wheelset", ["lateral_stiffness"], [[1e6]], 1, 60, resume=True)),
    ("study-a-loaded-model", lambda: run_study(load_model("wheelset"), ["lateral_stiffness"], [[1e6]], 1, 60)),
    ("sweep-texts", lambda: __import__("railstab").sweep("wheelset", ["a", "b"])),
    ("sweep-complex", lambda: __import__("railstab").sweep("wheelset", [1j, 2j])),
    ("sweep-set", lambda: __import__("railstab").sweep("wheelset", {1, 2})),
    ("sweep-2d", lambda: __import__("railstab").sweep("wheelset", [[1, 2], [3, 4]])),
    ("sweep-progress", lambda: __import__("railstab").sweep("wheelset", [10, 20], progress=5)),
]


@pytest.mark.parametrize("call", [c[1] for c in API_ERRORS], ids=[c[0] for c in API_ERRORS])
def test_api_misuse_raises_railstab_errors(call):
    with pytest.raises(RailstabError):
        call()


def test_sweep_plots_take_checked_one_based_mode_numbers():
    from railstab import sweep

    s = sweep("wheelset", ["10 m/s", "20 m/s", "30 m/s"])          # speeds with units, as elsewhere
    assert np.allclose(s.speeds, [10, 20, 30])
    for bad in ([99], [0], [-1], "a", [1.5]):
        with pytest.raises(RequestError, match="mode numbers"):
            s.plot_real(modes=bad)
    for kw in (dict(count=-1), dict(count=0), dict(limit=float("nan"))):
        with pytest.raises(RequestError):
            s.light_modes(**kw)


def test_run_study_defaults_to_the_command_line_range_and_takes_units():
    a = run_study("wheelset", ["lateral_stiffness"], [[3.646e6]])
    b = run_study("wheelset", ["lateral_stiffness"], [[3.646e6]], "3.6 km/h", "360 km/h")
    assert a.speed_range == pytest.approx((1.0, 100.0)) and b.speed_range == pytest.approx((1.0, 100.0))
    assert a.critical_speeds[0] == b.critical_speeds[0]


def test_numpy_scalars_are_speeds():
    from railstab import critical_speed

    ref = critical_speed("wheelset", 10.0, 100.0).critical_speed
    for lo in (np.int64(10), np.float32(10.0), np.array(10.0)):
        assert critical_speed("wheelset", lo, 100.0).critical_speed == ref


def test_masses_out_of_range_are_refused_alike_on_the_fast_path_and_rebuilt():
    from railstab.study import evaluate_points

    pts = [[1022.0], [1e10]]
    fast = evaluate_points("wheelset", None, (), ["wheelsets.ws.mass"], pts, 1.0, 100.0)
    slow = evaluate_points("wheelset", None, (), ["wheelsets.ws.mass"], pts, 1.0, 100.0, fast=False)
    assert [r["status"] for r in fast] == [r["status"] for r in slow]
    assert fast[0]["status"] == "ok" and "physical range" in fast[1]["status"]


def test_a_sensitivity_at_a_parameter_of_zero_is_one_sided_and_agrees_with_a_small_value():
    from railstab.analysis.sensitivities import sensitivity

    at_zero = sensitivity(load_model("wheelset", overrides=[("lateral_stiffness", 0.0)]), 10.0, 200.0,
                          parameters=["lateral_stiffness"])
    near = sensitivity(load_model("wheelset", overrides=[("lateral_stiffness", 1e3)]), 10.0, 200.0,
                       parameters=["lateral_stiffness"])
    assert not at_zero.skipped
    assert at_zero.derivatives["lateral_stiffness"] == pytest.approx(near.derivatives["lateral_stiffness"], rel=1e-3)


# ----------------------------------------------------------------------------- a review's finds
def test_a_symlink_to_an_output_shares_its_lock(tmp_path):
    import fcntl

    (tmp_path / "a.csv.study").touch()
    (tmp_path / "b.csv").symlink_to(tmp_path / "a.csv")
    fd = os.open(tmp_path / "a.csv.study", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)              # another study holds a.csv
    try:
        pts = grid_points([parse_vary("lateral_stiffness=1e6:2e6:2")])
        for name in ("a.csv", "b.csv"):
            with pytest.raises(RequestError, match="another study is writing this file now"):
                run_study("wheelset", ["lateral_stiffness"], pts, 1.0, 60.0, output=tmp_path / name)
        with pytest.raises(RequestError, match="chunk files of Parquet studies"):
            run_study("wheelset", ["lateral_stiffness"], pts, 1.0, 60.0, output=tmp_path / "x.parquet.partial.csv")
    finally:
        os.close(fd)


@pytest.mark.parametrize("name", ["point", "status", "critical_speed", "label"])
def test_a_parameter_named_like_an_output_column_is_refused(tmp_path, name):
    path = wheelset_file(tmp_path, replace=[("lateral_stiffness = ", f"{name} = "),
                                            ('y = "lateral_stiffness"', f'y = "{name}"')])
    with pytest.raises(RequestError, match="the name of a column of the study's output"):
        run_study(str(path), [name], [[1e6]], 1.0, 60.0)


def test_a_fingerprint_that_cannot_be_written_names_the_output(tmp_path):
    import resource

    proc = subprocess.run([sys.executable, "-m", "railstab", "study", "wheelset", "--vary",
                           "lateral_stiffness=1e6:2e6:2", "--output", str(tmp_path / "f.csv")],
                          capture_output=True, text=True, timeout=60,
                          preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0)))
    assert proc.returncode == 2, proc.stderr
    assert "--output" in proc.stderr and "standard output" not in proc.stderr


def test_data_files_take_strict_numbers_and_a_byte_order_mark(tmp_path, cli):
    path = tmp_path / "dr.csv"
    y = np.linspace(-0.01, 0.01, 21)
    path.write_text("\ufeffy,delta_r\n" + "".join(f"{a!r},{0.3 * a!r}\n" for a in y.tolist()), encoding="utf-8")
    code, out, err = cli("conicity", "--delta-r", path, "--amplitudes", "3 mm", "--format", "json")
    assert code == 0, err
    path.write_text("y,delta_r\n-1_0e-3,-0.003\n0,0\n0.01,0.003\n")
    code, _, err = cli("conicity", "--delta-r", path)
    assert code == 2 and "row 2" in err, err
    code, _, err = cli("study", "wheelset", "--vary", "lateral_stiffness=1e6:2e6:\uff13")
    assert code == 2 and "digits 0-9" in err, err
