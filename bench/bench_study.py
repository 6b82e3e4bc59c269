"""Benchmark: critical speeds per second in a design study of paper-18-100 (SAJ).

In the same run, on the same sampled points (Sobol', conicity and the lateral spring-set
stiffness):

* a plain loop over the one-call API: ``critical_speed(load_model(..., overrides=...))``;
* ``run_study`` in process rebuilding the model at every point (``fast=False``);
* ``run_study`` on the parametric fast path in process (one worker), on the local process
  pool (two workers), and on a local Dask cluster of one and of two workers (scheduler and
  workers started here on loopback, as a user would with Dask's own commands).

Run:  python bench/bench_study.py [--points N]   (default 20 000; process start-up is timed too)
"""

import argparse
import os
import socket
import subprocess
import sys
import time

import numpy as np

import railstab
from railstab import critical_speed
from railstab.study import parse_sample, run_study, sample_points

MODEL, VARIANT, VMIN, VMAX = "paper-18-100", "SAJ", 1.0, 100.0
CHUNK = 256


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_cluster(workers):
    port = free_port()
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, env=env)]
    address = f"tcp://127.0.0.1:{port}"
    for _ in range(workers):
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers",
                                       "1", "--nthreads", "1", "--no-dashboard"], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, env=env))
    from distributed import Client

    with Client(address, timeout=60) as c:
        c.wait_for_workers(workers, timeout=60)
    return address, procs


def stop(procs):
    for p in procs[::-1]:
        p.terminate()
    for p in procs:
        p.wait(timeout=20)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=20000,
                    help="points of the fast-path runs (the slow baselines take a twentieth of them)")
    args = ap.parse_args()
    dists = [parse_sample("conicity~uniform(0.04,0.12)"), parse_sample("spring_set_lateral~uniform(3e6,8e6)")]
    names = [d.name for d in dists]
    pts = sample_points(dists, args.points, "sobol", seed=1)
    rows = []

    n_loop = max(args.points // 20, 20)   # the slow paths: rates per point do not depend on the count
    t0 = time.perf_counter()
    loop = [critical_speed(railstab.load_model(MODEL, variant=VARIANT, overrides=list(zip(names, map(float, p)))),
                           VMIN, VMAX).critical_speed for p in pts[:n_loop]]
    t_loop = (time.perf_counter() - t0) / n_loop
    rows.append(("plain loop over critical_speed(load_model(...))", 1, 1 / t_loop))

    ref = None
    for label, kw, workers in [("run_study in process, model rebuilt per point", {"workers": 1, "fast": False}, 1),
                               ("run_study in process (fast path)", {"workers": 1}, 1),
                               ("run_study on the local process pool (fast path)", {"workers": 2}, 2)]:
        some = pts[:n_loop] if kw.get("fast") is False else pts
        t0 = time.perf_counter()
        st = run_study(MODEL, names, some, VMIN, VMAX, variant=VARIANT, chunk=CHUNK, **kw)
        dt = time.perf_counter() - t0
        rows.append((label, workers, len(some) / dt))
        vc = st.critical_speeds
        # every path locates a sign change of max Re p within the tolerance (1e-6)
        assert np.allclose(vc[:n_loop], loop, rtol=2e-6, equal_nan=True)
        if ref is None or ref.size < vc.size:
            ref = vc
        assert np.allclose(vc, ref[:vc.size], rtol=2e-6, equal_nan=True)
    try:
        import distributed  # noqa: F401
    except ImportError:
        distributed = None
    if distributed is not None:
        for workers in (1, 2):
            address, procs = start_cluster(workers)
            try:
                run_study(MODEL, names, pts[:8], VMIN, VMAX, variant=VARIANT, scheduler=address, chunk=4)  # warm up
                t0 = time.perf_counter()
                st = run_study(MODEL, names, pts, VMIN, VMAX, variant=VARIANT, scheduler=address, chunk=CHUNK)
                dt = time.perf_counter() - t0
            finally:
                stop(procs)
            assert np.allclose(st.critical_speeds, ref, rtol=2e-6, equal_nan=True)
            rows.append(("run_study on a local Dask cluster (fast path)", workers, len(pts) / dt))
    print(f"{args.points} critical speeds of {MODEL} {VARIANT} ({VMIN:g}-{VMAX:g} m/s, tol 1e-6), "
          f"{os.cpu_count()} cores")
    print(f"{'execution':<52} {'workers':>7} {'per second':>11} {'100 000 in':>11}")
    for label, w, rate in rows:
        print(f"{label:<52} {w:>7d} {rate:>11.0f} {1e5 / rate:>9.0f} s")


if __name__ == "__main__":
    main()
