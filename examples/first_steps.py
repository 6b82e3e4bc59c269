"""First steps from Python: the verdict, the critical speed, a sweep, a damping criterion and the
report, on the bundled models and on examples/wheelset-on-springs.toml.

Run from the repository: ``python examples/first_steps.py`` (writes first-steps-report.html).
"""

from pathlib import Path

import numpy as np

import railstab
from railstab.analysis.damping import damping_limit
from railstab.report.html import build_report

here = Path(__file__).parent

# the paper's half car at 100 km/h: unstable, as in the paper
result = railstab.modes("paper-18-100", variant="SAJ", speed="100 km/h")
print(result.summary())
print(repr(result))

# the critical speed of the Cooperrider bogie, and every crossing in the range
crit = railstab.critical_speed("cooperrider", "10 km/h", "400 km/h", all_crossings=True)
print(crit.summary())
for x in crit.crossings:
    print(f"  {x.speed * 3.6:8.2f} km/h  {x.direction:13s}  {x.frequency_hz:.3g} Hz  {x.label}")

# your own model, and its variant
own = railstab.load_model(here / "wheelset-on-springs.toml")
for variant in (None, "stiff"):
    model = own if variant is None else own.with_overrides(variant=variant)
    vc = railstab.critical_speed(model, "10 km/h", "600 km/h").critical_speed
    print(f"{model.name} [{variant or 'as written'}]: critical speed {vc * 3.6:.1f} km/h")

# the speed below which every mode keeps 5 % damping
print(damping_limit(railstab.load_model("cooperrider"), 1.0, 100.0, "5%").summary())

# a sweep: tracked modes, their least damping
sw = railstab.sweep("cooperrider", np.linspace(10, 100, 200))
print(repr(sw))

# the engineer's report in one file
report = build_report(railstab.load_model("cooperrider"), min_damping="5%")
print("wrote", report.save("first-steps-report.html"))
