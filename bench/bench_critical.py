"""Benchmark: critical speed and tracked sweeps.

In the same run, for paper-18-100 (SAJ) and cooperrider:

* railstab.critical_speed (null space, tol 1e-6): wall time and eigen-analyses,
  from the model (assembly and formulation included) and with the model
  formulated once (CriticalSpeedSolver, as design studies use it);
* a naive baseline: a 1 km/h scan over the range, then bisection to the same
  tolerance, reassembling everything and calling scipy.linalg.eig at every
  speed (bench/naive.py);
* a 1000-speed sweep with mode tracking;
* `railstab critical-speed` as a whole process (best of 5).

Run:  python bench/bench_critical.py
"""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

import railstab  # noqa: E402
from naive import naive_eig  # noqa: E402
from railstab import CriticalSpeedSolver, critical_speed  # noqa: E402
from railstab.analysis.tracking import sweep  # noqa: E402

CASES = [  # name, variant, range (m/s)
    ("paper-18-100", "SAJ", 5 / 3.6, 300 / 3.6), ("cooperrider", None, 10 / 3.6, 400 / 3.6)]
TOL = 1e-6


def best(fn, n=5):
    out, t = None, np.inf
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        t = min(t, time.perf_counter() - t0)
    return out, t


def naive_critical(model, vmin, vmax, cluster):
    count = 0

    def unstable(v):
        nonlocal count
        count += 1
        w, _ = naive_eig(model, v)
        w = w[np.argsort(np.abs(w))][cluster:]
        return bool(np.any(w.real > 1e-9 * np.abs(w)))

    grid = np.arange(vmin, vmax + 1e-9, 1 / 3.6)
    prev = grid[0]
    if unstable(prev):
        return prev, count
    for v in grid[1:]:
        if unstable(v):
            lo, hi = prev, v
            while hi - lo > TOL * hi:
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
            return 0.5 * (lo + hi), count
        prev = v
    return None, count


def main():
    print(f"{'model':<22} {'method':<34} {'V_c (km/h)':>12} {'analyses':>9} {'time':>10}")
    for name, variant, vmin, vmax in CASES:
        model = railstab.load_model(name, variant=variant)
        form = railstab.formulate(railstab.assemble(model), "projector")
        cluster = form.cluster
        res, t_cold = best(lambda: critical_speed(model, vmin, vmax, tol=TOL))
        label = name + (f" {variant}" if variant else "")
        print(f"{label:<22} {'critical_speed (incl. formulation)':<34} {res.critical_speed * 3.6:>12.6f} "
              f"{res.evaluations:>9d} {t_cold * 1e3:>8.2f} ms")
        solver = CriticalSpeedSolver(model)
        res, t = best(lambda: solver.solve(vmin, vmax, tol=TOL), n=50)
        print(f"{'':<22} {'CriticalSpeedSolver.solve':<34} {res.critical_speed * 3.6:>12.6f} "
              f"{res.evaluations:>9d} {t * 1e3:>8.2f} ms")
        (vc, count), tn = best(lambda: naive_critical(model, vmin, vmax, cluster), n=1)
        print(f"{'':<22} {'naive: 1 km/h scan + bisection':<34} {vc * 3.6:>12.6f} {count:>9d} "
              f"{tn * 1e3:>8.1f} ms   ({tn / t:.0f}x slower)")
        assert abs(vc - res.critical_speed) <= 2e-6 * vc
        speeds = np.linspace(vmin, vmax, 1000)
        s, ts = best(lambda: sweep(model, speeds))
        print(f"{'':<22} {'sweep, 1000 speeds, tracked':<34} {'':>12} {1000:>9d} {ts * 1e3:>8.1f} ms")
    cmd = [sys.executable, "-m", "railstab", "critical-speed", "--range", "5 km/h:300 km/h"]
    subprocess.run(cmd, capture_output=True, check=True)
    _, tp = best(lambda: subprocess.run(cmd, capture_output=True, check=True))
    print(f"{'paper-18-100 SAJ':<22} {'railstab critical-speed (process)':<34} {'':>12} {'':>9} {tp * 1e3:>8.0f} ms")


if __name__ == "__main__":
    main()
