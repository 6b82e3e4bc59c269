"""Benchmark: trains of 1 to 32 identical cars (bench/trains.py), time and peak memory per stage.

For each train (25 coordinates a car): building the model from its data (validation), the
assembly, the deflated null-space formulation, the critical-speed search in 10-100 m/s and the
search with the command line's verification (``verify="auto"``), with the time LAPACK spends
in the search's eigen-analyses (one dgeev per analysis) measured in the same run, and the peak
of traced memory (tracemalloc: NumPy's arrays included).  The exponent of each stage's time
against the number of coordinates is fitted over the trains of 4 cars and more.

Run:  python bench/bench_train.py [--cars 1,2,4,8,16,32]
"""

import argparse
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

import railstab.analysis.critical.engine as engine  # noqa: E402
from railstab import CriticalSpeedSolver, assemble, formulate, model_from_dict  # noqa: E402
from trains import train  # noqa: E402

LAPACK = [0.0]


def timed(fn):
    def wrapper(*args, **kw):
        t0 = time.perf_counter()
        out = fn(*args, **kw)
        LAPACK[0] += time.perf_counter() - t0
        return out
    return wrapper


engine.eig_real_stack = timed(engine.eig_real_stack)
engine.eigvals_stack = timed(engine.eigvals_stack)


def stage(fn):
    tracemalloc.start()
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, dt, peak / 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cars", default="1,2,4,8,16,32")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    rows = []
    print(f"{'cars':>4} {'coords':>6} {'states':>6} {'load s':>7} {'assemble s':>10} {'formulate s':>11} "
          f"{'search s':>9} {'LAPACK s':>9} {'ratio':>5} {'+verify s':>9} {'N':>4} {'peak MB':>8}")
    for cars in (int(c) for c in args.cars.split(",")):
        raw = train(cars)
        model, t_load, m0 = stage(lambda: model_from_dict(raw))
        sm, t_asm, m1 = stage(lambda: assemble(model))
        form, t_form, m2 = stage(lambda: formulate(sm, "nullspace", deflated=True))
        solver = CriticalSpeedSolver.from_formulation(model, form)
        LAPACK[0] = 0.0
        res, t_search, m3 = stage(lambda: solver.solve(10.0, 100.0))
        lapack = LAPACK[0]
        full, t_verify, m4 = stage(lambda: solver.solve(10.0, 100.0, verify="auto"))
        peak = max(m0, m1, m2, m3, m4)
        rows.append((sm.n, t_load, t_asm, t_form, t_search, t_verify))
        print(f"{cars:>4} {sm.n:>6} {form.states:>6} {t_load:>7.3f} {t_asm:>10.3f} {t_form:>11.3f} {t_search:>9.2f} "
              f"{lapack:>9.2f} {t_search / lapack:>5.2f} {t_verify:>9.2f} {full.verification:>4} {peak:>8.0f}   "
              f"V_c {res.critical_speed:.4f} m/s, {res.evaluations} analyses")
    big = [r for r in rows if r[0] >= 100]
    if len(big) >= 2:
        n = np.log([r[0] for r in big])
        fits = {name: np.polyfit(n, np.log([r[k] for r in big]), 1)[0]
                for k, name in ((1, "load"), (2, "assemble"), (3, "formulate"), (4, "search"), (5, "search+verify"))}
        print("fitted exponent of time against coordinates (4 cars and more): "
              + ", ".join(f"{k} {v:.2f}" for k, v in fits.items()))


if __name__ == "__main__":
    main()
