"""Benchmark: one eigen-analysis of paper-18-100 (SAJ) at a new speed.

Compares, in the same run:

* baseline: a plain reimplementation (bench/naive.py) that reassembles every
  matrix and calls scipy.linalg.eig at every speed;
* railstab projector and nullspace, one speed at a time: A(V) = A0 + A1/V from the
  speed-independent parts, LAPACK eigenvalues, classification by the count rule;
* the same batched over 1000 speeds (one NumPy call);
* the full single-speed analysis with eigenvectors, shapes and labels (railstab.modes).

Run:  python bench/bench_eigen.py [--repeat N]
"""

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

import railstab  # noqa: E402
from naive import naive_eig  # noqa: E402
from railstab.analysis.spectra import least_stable_at, spectrum  # noqa: E402


def per_call(fn, repeat, inner=1):
    """Best-of-5 mean time of fn() in seconds (each sample runs `repeat` calls)."""
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        best = min(best, (time.perf_counter() - t0) / (repeat * inner))
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=300)
    ap.add_argument("--variant", default="SAJ")
    args = ap.parse_args()
    model = railstab.load_model("paper-18-100", variant=args.variant)
    sm = railstab.assemble(model)
    forms = {m: railstab.formulate(sm, m) for m in ("projector", "nullspace")}
    rng = np.random.default_rng(0)
    speeds = iter(rng.uniform(10, 60, size=10_000_000))

    # same answer first: the baseline's physical eigenvalues equal both formulations'
    v = 27.7778
    w_naive, _ = naive_eig(model, v)
    cluster = forms["projector"].spurious + forms["projector"].physical_zeros
    w_naive = w_naive[np.argsort(np.abs(w_naive))][cluster:]
    for name, f in forms.items():
        s = spectrum(f, [v])
        phys = s.eigenvalues[0][s.physical[0]]
        d = np.abs(np.sort_complex(phys) - np.sort_complex(w_naive)).max()
        assert d < 1e-6 * np.abs(w_naive).max(), (name, d)

    rows = []
    t_base = per_call(lambda: naive_eig(model, next(speeds)), max(args.repeat // 5, 20))
    rows.append(("baseline: reassemble + scipy.linalg.eig", 2 * sm.n, t_base))
    for name, f in forms.items():
        t = per_call(lambda f=f: least_stable_at(f, next(speeds)), args.repeat)
        rows.append((f"railstab {name}, one speed", f.states, t))
    grid = np.linspace(10, 60, 1000)
    for name, f in forms.items():
        t = per_call(lambda f=f: spectrum(f, grid).stable, 2, inner=len(grid))
        rows.append((f"railstab {name}, 1000 speeds batched", f.states, t))
    from railstab.analysis.modal import analyse

    for name, f in forms.items():
        t = per_call(lambda f=f: analyse(f, model, next(speeds)), 20)
        rows.append((f"full analysis (vectors, shapes, labels), {name}", f.states, t))
    t = per_call(lambda: railstab.modes(model, speed=next(speeds)), 20)
    rows.append(("railstab.modes from the model (assembly, formulation, analysis)", 34, t))

    print(f"paper-18-100 {args.variant}: n = {sm.n} coordinates, rank L = {forms['projector'].rank}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    print(f"{'case':<58} {'states':>6} {'us/speed':>10} {'speed-up':>9}")
    for label, states, t in rows:
        print(f"{label:<58} {states:>6} {t * 1e6:>10.1f} {t_base / t:>8.1f}x")


if __name__ == "__main__":
    main()
