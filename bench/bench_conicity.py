"""Equivalent conicity (EN 15302) from a Δr table: time per call of each method at 20 amplitudes;
and the contact geometry of S1002 on 60E1 (1:40) over ±15 mm at 0.01 mm steps (3001 shifts).

The table is EN 15302's reference case E1 (tests/data/en15302, 137 points, ±6.8 mm). The floor
in the same run: evaluating the piecewise-linear table at the points a method needs (20 x 4096
np.interp values), which every method must do at least once.

Run:  python bench/bench_conicity.py
"""

from __future__ import annotations

import csv
import timeit
from pathlib import Path

import numpy as np

from railstab.mechanics.contact.conicity import METHODS, RollingRadiusDifference, equivalent_conicity

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    rows = list(csv.DictReader((ROOT / "tests" / "data" / "en15302" / "E1-delta-r.csv").open()))
    d = RollingRadiusDifference([float(r["y"]) for r in rows], [float(r["delta_r"]) for r in rows])
    amps = np.linspace(0.5e-3, 6.5e-3, 20)
    pts = np.linspace(-6.5e-3, 6.5e-3, 20 * 4096)
    floor = min(timeit.repeat(lambda: np.interp(pts, d.y, d.delta_r), number=50, repeat=5)) / 50
    print(f"{'method':<12} {'ms per call (20 amplitudes)':>28}")
    print(f"{'floor':<12} {floor * 1e3:>28.2f}   (np.interp of 20 x 4096 points)")
    for m in METHODS:
        t = min(timeit.repeat(lambda: equivalent_conicity(d, amps, m), number=20, repeat=5)) / 20
        print(f"{m:<12} {t * 1e3:>28.2f}")
    from railstab.mechanics.contact.geometry import contact_geometry
    from railstab.mechanics.contact.profiles import s1002, uic60

    wheel, rail = s1002(), uic60()
    y = np.round(np.arange(-1500, 1501) * 1e-5, 9)
    t = min(timeit.repeat(lambda: contact_geometry(wheel, rail, y=y), number=1, repeat=3))
    shifts = np.linspace(-15e-3, 15e-3, 3001)[:, None]
    one = min(timeit.repeat(lambda: np.interp(shifts + wheel.s[None, :], rail.u, rail.z), number=3, repeat=3)) / 3
    print(f"contact geometry, S1002 on 60E1 1:40, 3001 shifts: {t:.3f} s "
          f"(floor: one evaluation of the rail under every wheel point at every shift, {one:.3f} s)")


if __name__ == "__main__":
    main()
