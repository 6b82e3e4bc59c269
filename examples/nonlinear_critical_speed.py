"""The nonlinear critical speed of the bundled Cooperrider bogie (variant ``nonlinear``:
Shen-Hedrick-Elkins saturation, flanges): the branch of periodic orbits continued from the Hopf
point through its fold, against brute force (docs/nonlinear.md, the worked example).

Run: ``python examples/nonlinear_critical_speed.py`` (about 1.5 minutes on two cores; writes
nonlinear-cooperrider.png).  The ``__main__`` guard matters: with ``workers=2`` the monodromy
matrix's flows are shared by spawned processes, which import this file.
"""

import railstab
from railstab.analysis.bifurcation import bifurcation

if __name__ == "__main__":
    model = railstab.load_model("cooperrider", variant="nonlinear")
    res = bifurcation(model, 40.0, 90.0, method="continuation", workers=2)
    print(repr(res))
    print(f"Hopf point {res.hopf.parameter:.4f} m/s, {res.hopf.kind}")
    for f in res.folds:
        print(f"fold at {f.parameter:.4f} m/s, amplitude {f.amplitude * 1e3:.3f} mm")
    brute = bifurcation(model, 55.0, 90.0, method="brute-force")
    print(f"brute force: hunting down to {brute.nonlinear_critical_speed} m/s")
    res.branches += brute.branches               # drawn on the same diagram
    import matplotlib

    matplotlib.use("Agg")
    res.plot().savefig("nonlinear-cooperrider.png", dpi=120)
    print("wrote nonlinear-cooperrider.png")
