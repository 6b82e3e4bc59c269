"""Benchmark: critical speeds per second of a study, by the kind of parameter it varies.

In process, one worker, paper-18-100 SAJ, 1-100 m/s, tolerance 1e-6; each case against the
same points with the model rebuilt at every point (``fast=False``), in the same run:

* coefficients only (conicity and the lateral spring-set stiffness, sampled), and the same
  with the check of max Re p at 20 speeds below each result (``verify=20``);
* the wheel radius (rolling radius and Hertz contact of both wheelsets: rebuilt elements), sampled;
* the normal load of the Hertz contact (loaded against empty), sampled;
* a 20 x 100 grid of wheel radius x conicity (the rebuilt wheelsets are reused along the grid);
* the semi-wheelbase, which moves the rigid axle boxes (L and its null-space basis change per point).

Run:  OPENBLAS_NUM_THREADS=1 python bench/bench_study_paths.py [--points N]
"""

import argparse
import time

import numpy as np

from railstab.study import grid_points, parse_vary, run_study

MODEL, VARIANT, VMIN, VMAX = "paper-18-100", "SAJ", 1.0, 100.0


def rate(names, pts, fast, verify=0):
    t0 = time.perf_counter()
    st = run_study(MODEL, names, pts, VMIN, VMAX, variant=VARIANT, workers=1, fast=fast, verify=verify)
    return len(pts) / (time.perf_counter() - t0), st


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=2000)
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    n = args.points
    axes = [parse_vary("wheel_radius=0.44:0.5:20"), parse_vary("conicity=0.04:0.2:100")]
    coefficient_points = np.column_stack([rng.uniform(0.04, 0.12, n), rng.uniform(3e6, 8e6, n)])
    cases = [
        ("coefficients (conicity, spring_set_lateral)", ["conicity", "spring_set_lateral"], coefficient_points),
        ("the same, verify=20", ["conicity", "spring_set_lateral"], coefficient_points, 20),
        ("wheel_radius, sampled", ["wheel_radius"], rng.uniform(0.44, 0.5, (n, 1))),
        ("normal load of the Hertz contact, sampled", ["wheelsets.*.creep.hertz.normal_load"],
         rng.uniform(5e4, 1.1e5, (n, 1))),
        ("wheel_radius x conicity grid (20 x 100)", [a.name for a in axes], grid_points(axes)),
        ("semi_wheelbase (rigid axle boxes move)", ["semi_wheelbase"], rng.uniform(0.85, 1.0, (n, 1))),
    ]
    for _, names, pts, *_ in cases:      # warm up: imports, caches of the base model
        rate(names, pts[:8], True)
    print(f"{MODEL} {VARIANT}, {VMIN:g}-{VMAX:g} m/s, in process, one worker")
    print(f"{'study':<46} {'points':>6} {'fast path /s':>12} {'rebuilt /s':>10} {'ratio':>6}  path")
    for label, names, pts, *verify in cases:
        v = verify[0] if verify else 0
        r_fast, st = rate(names, pts, True, v)
        some = pts[: max(len(pts) // 5, 20)]
        r_slow, ref = rate(names, some, False, v)
        assert np.allclose(st.critical_speeds[: len(some)], ref.critical_speeds, rtol=2e-6, equal_nan=True)
        print(f"{label:<46} {len(pts):>6} {r_fast:>12.0f} {r_slow:>10.0f} {r_fast / r_slow:>5.1f}x  {st.path[:48]}")


if __name__ == "__main__":
    main()
