"""Design studies: grids, samples, determinism, bad points, resume after SIGKILL, Dask, sensitivity."""

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from railstab import load_model
from railstab import critical_speed
from railstab.analysis.sensitivities import sensitivity
from railstab.study import (grid_points, parse_sample, parse_vary, run_study, sample_points,
                            sobol_analysis)


def rows_of(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_grid_matches_single_critical_speeds(tmp_path):
    axis = parse_vary("conicity=0.1:0.3:3")
    st = run_study("cooperrider", [axis.name], grid_points([axis]), 10 / 3.6, 500 / 3.6, axes=[axis],
                   output=tmp_path / "g.csv")
    m = load_model("cooperrider")
    for lam, vc in zip(axis.values, st.critical_speeds):
        ref = critical_speed(m.with_overrides([("conicity", lam)]), 10 / 3.6, 500 / 3.6).critical_speed
        assert vc == pytest.approx(ref, rel=1e-9)
    rows = rows_of(tmp_path / "g.csv")
    assert list(rows[0]) == ["conicity", "critical_speed", "frequency_hz", "label", "status", "point"]
    assert [r["status"] for r in rows] == ["ok"] * 3


def test_parse_specs_with_units():
    a = parse_vary("k1=1 MN/m:3 MN/m:3:log")
    assert a.values == pytest.approx([1e6, np.sqrt(3) * 1e6, 3e6])
    d = parse_sample("k1~normal(1.8 MN/m, 100 kN/m)")
    assert (d.kind, d.a, d.b) == ("normal", 1.8e6, 1e5)
    from railstab import RequestError

    for bad in ("k1", "k1=1:2", "k1=1:2:x", "k1=-1:2:3:log"):
        with pytest.raises(RequestError):
            parse_vary(bad)
    for bad in ("k1~beta(1,2)", "k1~uniform(3,1)", "k1~normal(1,-1)"):
        with pytest.raises(RequestError):
            parse_sample(bad)


def test_bad_points_are_recorded_and_do_not_stop_the_study(tmp_path):
    # a negative conicity is a model error at that point; a very low conicity is stable in range;
    # a range starting inside the unstable window is unstable at the low end
    st = run_study("cooperrider", ["conicity"], np.array([[-0.1], [0.001], [0.15]]), 10 / 3.6, 80.0)
    assert st.statuses[0].startswith("error: ") and "conicity" in st.statuses[0]
    assert st.statuses[1] == "stable-in-range"
    assert st.statuses[2] == "ok"
    st = run_study("cooperrider", ["conicity"], np.array([[0.15]]), 70.0, 80.0)
    assert st.statuses == ["unstable-at-low-end"]


def test_same_seed_same_points_and_file_whatever_the_workers(tmp_path):
    dists = [parse_sample("conicity~uniform(0.1,0.3)"), parse_sample("k1~normal(1.823e6,1e5)")]
    pts = sample_points(dists, 40, "sobol", seed=7)
    assert np.array_equal(pts, sample_points(dists, 40, "sobol", seed=7))
    assert not np.array_equal(pts, sample_points(dists, 40, "sobol", seed=8))
    a = run_study("cooperrider", ["conicity", "k1"], pts, 3.0, 140.0, output=tmp_path / "a.csv", workers=1, chunk=7)
    b = run_study("cooperrider", ["conicity", "k1"], pts, 3.0, 140.0, output=tmp_path / "b.csv", workers=2, chunk=7)
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    assert np.array_equal(a.critical_speeds, b.critical_speeds, equal_nan=True)
    for design in ("lhs", "random"):
        p = sample_points(dists, 16, design, seed=1)
        assert p.shape == (16, 2) and np.all((p[:, 0] >= 0.1) & (p[:, 0] <= 0.3))


N_KILL = 1500   # points: enough that the kill lands midway although the fast path takes about 1 ms a point


def test_sigkill_midway_loses_nothing_and_resume_completes(tmp_path):
    out = tmp_path / "study.csv"
    cmd = [sys.executable, "-m", "railstab", "study", "cooperrider", "--vary", f"conicity=0.1:0.3:{N_KILL}",
           "--range", "10:140", "--output", str(out), "--chunk", "16", "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline:
        if out.exists() and out.read_text().count("\n") >= 41:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = rows_of(out)
    assert 40 <= len(partial) < N_KILL          # killed midway, with finished chunks on disk
    assert all(r["status"] == "ok" for r in partial)
    done_before = {r["point"]: r for r in partial}
    code = subprocess.run(cmd + ["--resume"], capture_output=True, text=True)
    assert code.returncode == 0, code.stderr
    assert f"{N_KILL - len(partial)} computed" in code.stdout
    final = rows_of(out)
    assert sorted(int(r["point"]) for r in final) == list(range(N_KILL))
    for r in final:
        if r["point"] in done_before:
            assert r == done_before[r["point"]]   # finished points were not recomputed or changed
    fresh = tmp_path / "fresh.csv"
    subprocess.run([c if c != str(out) else str(fresh) for c in cmd], check=True, capture_output=True)
    assert sorted(map(tuple, (r.values() for r in rows_of(fresh)))) == sorted(map(tuple, (r.values() for r in final)))


def test_resume_cuts_a_torn_last_line(tmp_path):
    out = tmp_path / "s.csv"
    axis = parse_vary("conicity=0.1:0.3:6")
    run_study("cooperrider", ["conicity"], grid_points([axis]), 3.0, 140.0, output=out, chunk=2)
    text = out.read_text()
    lines = text.splitlines(keepends=True)
    out.write_text("".join(lines[:4]) + lines[4][:10])      # a row cut in the middle
    st = run_study("cooperrider", ["conicity"], grid_points([axis]), 3.0, 140.0, output=out, chunk=2, resume=True)
    assert st.evaluated == 3
    assert sorted(out.read_text().splitlines()) == sorted(text.splitlines())


def test_sobol_indices_of_a_parameter_without_effect():
    # the wheelset's longitudinal suspension does not couple to its lateral hunting: its Sobol' indices
    # are zero, and the conicity explains all the variance of the critical speed
    dists = [parse_sample("wheelsets.ws.conicity~uniform(0.1,0.3)"),
             parse_sample("longitudinal_stiffness~uniform(5e6,1e7)")]
    idx, st = sobol_analysis("wheelset", dists, 32, 10.0, 400.0, seed=3)
    assert len(st.records) == 32 * 4
    assert idx["first_order"]["wheelsets.ws.conicity"] == pytest.approx(1.0, abs=0.1)
    assert idx["total"]["wheelsets.ws.conicity"] == pytest.approx(1.0, abs=0.1)
    assert abs(idx["first_order"]["longitudinal_stiffness"]) < 0.02
    assert abs(idx["total"]["longitudinal_stiffness"]) < 0.02


def test_sensitivity_against_finite_differences():
    res = sensitivity("cooperrider", 10.0, 100.0, parameters=["conicity", "k1", "k2", "D2", "a"])
    m = load_model("cooperrider")
    for name in res.ranked():
        theta = res.values[name]
        h = 1e-4 * abs(theta)
        vp = critical_speed(m.with_overrides([(name, theta + h)]), 10.0, 100.0, tol=1e-12).critical_speed
        vm = critical_speed(m.with_overrides([(name, theta - h)]), 10.0, 100.0, tol=1e-12).critical_speed
        assert res.derivatives[name] == pytest.approx((vp - vm) / (2 * h), rel=1e-4)
    # kinematic scaling: for the paper's undamped bogie V_c ~ sqrt(r / lambda)
    paper = sensitivity("paper-18-100", 1.0, 100.0, parameters=["conicity", "wheel_radius"])
    assert paper.elasticities["conicity"] == pytest.approx(-0.5, abs=0.01)
    assert paper.elasticities["wheel_radius"] == pytest.approx(0.5, abs=0.01)


def test_cli_study_and_sensitivity(cli, tmp_path):
    code, out, err = cli("study", "wheelset", "--vary", "wheelsets.ws.conicity=0.1:0.3:3", "--range", "10:400")
    assert code == 0, err
    assert "3 points over wheelsets.ws.conicity" in out and "V_c (km/h)" in out
    code, out, err = cli("study", "wheelset", "--sample", "wheelsets.ws.conicity~uniform(0.1,0.3)", "--samples", "8",
                         "--range", "10:400", "--format", "json")
    assert code == 0, err
    import json

    doc = json.loads(out)
    assert doc["summary"]["points"] == 8 and len(doc["points"]) == 8
    code, out, err = cli("sensitivity", "wheelset", "--range", "10:400", "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["parameters"][0]["name"] in ("lateral_stiffness", "yaw_stiffness")
    for args, message in [(["--vary", "yaw_stiffness=1:2"], "START:STOP:N"), ([], "either --vary"),
                          (["--vary", "nothing=1:2:2"], "neither a parameter"),
                          (["--vary", "yaw_stiffness=1:2:2", "--resume"], "--resume needs --output"),
                          (["--vary", "yaw_stiffness=1:2:2", "--output", "x.txt"], "expected a .csv or .parquet")]:
        code, _, err = cli("study", "wheelset", *args)
        assert code == 2 and message in err, (args, err)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_study_on_a_local_dask_cluster(tmp_path):
    pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, env=env)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                           "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        from distributed import Client

        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=60)
        axis = parse_vary("conicity=0.1:0.3:24")
        pts = grid_points([axis])
        on_cluster = run_study("cooperrider", ["conicity"], pts, 3.0, 140.0, scheduler=address, chunk=4,
                               output=tmp_path / "dask.csv")
        local = run_study("cooperrider", ["conicity"], pts, 3.0, 140.0, workers=1, chunk=4,
                          output=tmp_path / "local.csv")
        assert (tmp_path / "dask.csv").read_text() == (tmp_path / "local.csv").read_text()
        assert np.array_equal(on_cluster.critical_speeds, local.critical_speeds)
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def test_resume_refuses_a_file_of_another_study(tmp_path):
    from railstab import RequestError

    out = tmp_path / "s.csv"
    dists = [parse_sample("conicity~uniform(0.1,0.3)")]
    run_study("cooperrider", ["conicity"], sample_points(dists, 8, "sobol", seed=1), 3.0, 140.0, output=out)
    with pytest.raises(RequestError, match="written by another study"):
        run_study("cooperrider", ["conicity"], sample_points(dists, 8, "sobol", seed=2), 3.0, 140.0, output=out,
                  resume=True)
    with pytest.raises(RequestError, match="--workers"):
        run_study("cooperrider", ["conicity"], sample_points(dists, 8, "sobol", seed=1), 3.0, 140.0, workers=0)


@pytest.mark.parametrize("change", [{"vmax": 150.0}, {"vmin": 2.0}, {"tol": 1e-5}, {"verify": 20},
                                    {"variant": "none"}, {"overrides": [("conicity", 0.2)]},
                                    {"names": ["wheelsets.*.conicity"]}])
def test_resume_refuses_a_study_with_other_settings(tmp_path, change):
    # the same points, but another range, tolerance, verification, variant, override or name:
    # the file's rows were computed with the others and must not be completed
    from railstab import RequestError

    out = tmp_path / "s.csv"
    pts = sample_points([parse_sample("conicity~uniform(0.1,0.3)")], 6, "sobol", seed=1)
    base = dict(vmin=3.0, vmax=140.0, tol=1e-6, verify=0, variant=None, overrides=[], names=["conicity"])
    run_study("cooperrider", base["names"], pts, base["vmin"], base["vmax"], tol=base["tol"], output=out, chunk=2)
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:3]) + "\n")            # interrupted after two points
    other = {**base, **change}
    with pytest.raises(RequestError, match="written by another study"):
        run_study("cooperrider", other["names"], pts, other["vmin"], other["vmax"], tol=other["tol"],
                  verify=other["verify"], variant=other["variant"], overrides=other["overrides"], output=out,
                  resume=True)
    done = run_study("cooperrider", base["names"], pts, base["vmin"], base["vmax"], tol=base["tol"], output=out,
                     resume=True)
    assert done.evaluated == 4


def test_studies_and_sensitivities_keep_the_set_overrides():
    st = run_study("cooperrider", ["conicity"], np.array([[0.15], [0.2]]), 10.0, 100.0, overrides=[("k1", 4e6)])
    m = load_model("cooperrider", overrides=[("k1", 4e6)])
    for lam, vc in zip((0.15, 0.2), st.critical_speeds):
        assert vc == pytest.approx(critical_speed(m.with_overrides([("conicity", lam)]), 10.0, 100.0).critical_speed,
                                   rel=1e-9)
    res = sensitivity(load_model("cooperrider", overrides=[("conicity", 0.3)]), 10.0, 100.0, parameters=["r0"])
    base = load_model("cooperrider", overrides=[("conicity", 0.3)])
    h = 1e-5
    fd = (critical_speed(base.with_overrides([("r0", 0.425 + h)]), 10.0, 100.0, tol=1e-12).critical_speed
          - critical_speed(base.with_overrides([("r0", 0.425 - h)]), 10.0, 100.0, tol=1e-12).critical_speed) / (2 * h)
    assert res.derivatives["r0"] == pytest.approx(fd, rel=1e-4)


def test_one_worker_writes_chunks_as_they_finish(tmp_path):
    out = tmp_path / "s.csv"
    seen = []

    def progress(done, total):
        seen.append(out.read_text().count("\n"))

    run_study("cooperrider", ["conicity"], np.linspace(0.1, 0.3, 12)[:, None], 3.0, 140.0, output=out, chunk=3,
              workers=1, progress=progress)
    assert seen == [4, 7, 10, 13]   # header + 3 rows after the first chunk, and so on


def test_study_requests_that_are_refused(cli, tmp_path):
    for args, message in [
        (["--vary", "k2=1 kg:2 kg:2"], "expected a stiffness"),
        (["--vary", "conicity=0.1:0.2:2", "--vary", "conicity=0.3:0.4:2"], "varied twice"),
        (["--vary", "conicity=0.1:0.2:2", "--tol", "0"], "tolerance"),
        (["--vary", "conicity=0.1:0.2:2", "--output", str(tmp_path / "no" / "x.csv")], "does not exist"),
        (["--sample", "conicity~uniform(0.1,0.2)", "--samples", "8", "--indices"], "at least two"),
        (["--sample", "r0~uniform(-0.2,0.5)", "conicity~uniform(0.1,0.2)", "--samples", "8", "--indices"],
         "points failed"),
    ]:
        code, _, err = cli("study", "cooperrider", "--range", "10:100", *args)
        assert code == 2 and message in err, (args, err)


def test_parquet_output_and_resume(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "s.parquet"
    axis = parse_vary("conicity=0.1:0.3:6")
    st = run_study("cooperrider", ["conicity"], grid_points([axis]), 3.0, 140.0, output=out, chunk=2)
    table = pq.read_table(out).to_pylist()
    assert [r["point"] for r in table] == list(range(6))
    assert list(table[0]) == ["conicity", "critical_speed", "frequency_hz", "label", "status", "point"]
    assert [r["critical_speed"] for r in table] == pytest.approx(list(st.critical_speeds))
    assert not (tmp_path / "s.parquet.partial.csv").exists()
    again = run_study("cooperrider", ["conicity"], grid_points([axis]), 3.0, 140.0, output=out, chunk=2, resume=True)
    assert again.evaluated == 0
    assert np.allclose(again.critical_speeds, st.critical_speeds)


def test_sobol_indices_of_the_ishigami_function():
    # Y = sin X1 + 7 sin^2 X2 + 0.1 X3^4 sin X1, X_i ~ U(-pi, pi): S = (0.3139, 0.4424, 0),
    # S_T = (0.5576, 0.4424, 0.2437) (Ishigami & Homma 1990; Saltelli et al. 2010)
    from railstab.study import saltelli_points, sobol_from_outputs

    dists = [parse_sample(f"x{i}~uniform(-3.141592653589793,3.141592653589793)") for i in range(3)]
    n = 2 ** 13
    x = saltelli_points(dists, n, seed=1)
    y = np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])
    first, total = sobol_from_outputs(y, n, 3)
    assert first == pytest.approx([0.3139, 0.4424, 0.0], abs=0.02)
    assert total == pytest.approx([0.5576, 0.4424, 0.2437], abs=0.02)


def test_sobol_indices_are_resumable(tmp_path):
    dists = [parse_sample("wheelsets.ws.conicity~uniform(0.1,0.3)"),
             parse_sample("longitudinal_stiffness~uniform(5e6,1e7)")]
    out = tmp_path / "sobol.csv"
    idx, st = sobol_analysis("wheelset", dists, 16, 10.0, 400.0, seed=3, output=out, chunk=8)
    lines = out.read_text().splitlines()
    assert len(lines) == 1 + 16 * 4
    out.write_text("\n".join(lines[:30]) + "\n")          # as if killed after a few chunks
    again, st2 = sobol_analysis("wheelset", dists, 16, 10.0, 400.0, seed=3, output=out, chunk=8, resume=True)
    assert st2.evaluated == 16 * 4 - 29
    assert again == idx
    assert sorted(out.read_text().splitlines()) == sorted(lines)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return not any(line.startswith("State:") and "Z" in line.split()[1] for line in fh)
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux /proc")
def test_pool_workers_exit_when_the_study_is_killed(tmp_path):
    out = tmp_path / "study.csv"
    cmd = [sys.executable, "-m", "railstab", "study", "cooperrider", "--vary", "conicity=0.1:0.3:200000",
           "--range", "10:140", "--output", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    children: set[int] = set()
    deadline = time.time() + 60
    while time.time() < deadline and not (out.exists() and out.read_text().count("\n") > 300):
        try:
            with open(f"/proc/{proc.pid}/task/{proc.pid}/children") as fh:
                children |= {int(x) for x in fh.read().split()}
        except FileNotFoundError:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert children
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(c) for c in children):
        time.sleep(0.1)
    assert not any(_alive(c) for c in children)


def test_a_study_of_the_least_damping_against_the_modes_at_each_point(tmp_path):
    # the evaluator of the least damping ratio at a speed (deflated null-space family, stacked) against
    # railstab.modes (the projector, one model at a time) at every point
    from railstab import modes
    from railstab.study import LeastDamping

    axis = parse_vary("conicity=0.05:0.3:6")
    st = run_study("cooperrider", [axis.name], grid_points([axis]), evaluator=LeastDamping("150 km/h"),
                   output=tmp_path / "d.csv")
    assert st.quantity == "damping_ratio"
    for rec in st.records:
        ref = modes(load_model("cooperrider", overrides=[("conicity", rec["conicity"])]), speed=150 / 3.6).least_damped
        assert rec["damping_ratio"] == pytest.approx(ref.damping_ratio, rel=1e-8)
        assert rec["frequency_hz"] == pytest.approx(ref.frequency_hz, rel=1e-8)
        assert rec["label"] == ref.label
    header = (tmp_path / "d.csv").read_text().splitlines()[0]
    assert header == "conicity,damping_ratio,frequency_hz,label,status,point"


def test_cli_study_of_the_damping(cli):
    code, out, _ = cli("study", "cooperrider", "--quantity", "damping", "--speed", "150 km/h", "--vary",
                       "conicity=0.1:0.3:3", "--format", "json")
    doc = json.loads(out)
    assert code == 0 and doc["quantity"] == "damping_ratio" and len(doc["points"]) == 3
    assert doc["points"][-1]["damping_ratio"] < 0 < doc["points"][0]["damping_ratio"]
    code, _, err = cli("study", "cooperrider", "--speed", "150 km/h", "--vary", "conicity=0.1:0.3:3")
    assert code == 2 and "--speed is for --quantity damping" in err


def test_a_study_of_the_nonlinear_critical_speed_records_each_points_bifurcation(tmp_path, cli):
    # each record is the one-model bifurcation at its point; the study resumes, and refuses to
    # complete a file computed by another method
    from railstab import RequestError
    from railstab.analysis.bifurcation import bifurcation
    from railstab.study import NonlinearCriticalSpeeds

    out = tmp_path / "nl.csv"
    pts = np.array([[0.12], [0.15], [0.2]])
    names = ["wheelsets.*.saturation.friction"]
    ev = NonlinearCriticalSpeeds(40.0, 90.0, method="quasi-linear", max_amplitude=5e-3)
    st = run_study("cooperrider", names, pts, 40.0, 90.0, variant="nonlinear", evaluator=ev, output=out, chunk=1)
    assert st.quantity == "nonlinear_critical_speed" and st.statuses == ["ok"] * 3
    for (mu,), rec in zip(pts, st.records):
        model = load_model("cooperrider", variant="nonlinear", overrides=[(names[0], mu)])
        one = bifurcation(model, 40.0, 90.0, method="quasi-linear", max_amplitude=5e-3)
        assert rec["nonlinear_critical_speed"] == one.estimates["quasi-linear"]
        assert rec["linear_critical_speed"] == pytest.approx(63.126, abs=2e-3) and rec["label"]
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:2]) + "\n")            # interrupted after one point
    with pytest.raises(RequestError, match="written by another study"):
        run_study("cooperrider", names, pts, 40.0, 90.0, variant="nonlinear", output=out, resume=True,
                  evaluator=NonlinearCriticalSpeeds(40.0, 90.0, method="brute-force", max_amplitude=5e-3))
    again = run_study("cooperrider", names, pts, 40.0, 90.0, variant="nonlinear", evaluator=ev, output=out,
                      resume=True)
    assert again.evaluated == 2 and again.records == st.records
    code, text, err = cli("study", "cooperrider", "--variant", "nonlinear", "--vary", f"{names[0]}=0.12:0.15:2",
                          "--range", "40:90", "--quantity", "nonlinear-critical-speed", "--method", "quasi-linear",
                          "--max-amplitude", "5 mm")
    assert code == 0 and "v1 (km/h)" in text and "nonlinear critical speed" in text, err
    code, _, err = cli("study", "cooperrider", "--vary", "conicity=0.1:0.2:2", "--method", "ramp")
    assert code == 2 and "--quantity nonlinear-critical-speed" in err
