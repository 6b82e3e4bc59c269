"""Trains of identical cars as model files: the scale benchmark's models (bench/bench_train.py).

Each car is a car body (x, y, yaw) on two two-axle bogies: bogie frames (x, y, yaw) and
wheelsets (x, y, spin, yaw) of the Cooperrider parameter set (DTU DYTSI input, see
``src/railstab/models/cooperrider.toml``: masses, inertias, radius, contact distance, primary
and secondary springs and dampers, creep coefficients); neighbouring car bodies are coupled
by springs.  Chosen here (not from a source): the car body's yaw inertia 44388 kg x (20 m)^2 / 12,
the bogie centres at +-9.5 m, the car length 20 m, the couplers 10 MN/m longitudinally and
0.1 MN/m laterally.  25 coordinates a car.
"""

from __future__ import annotations

import json
import sys

G, AB, C11, C22 = 79.2e9, 39.599e-6, 4.1246, 3.5631     # creep: G ab C11, G ab C22 (cooperrider.toml)


def train(cars: int, speed: float = 50.0) -> dict:
    """The raw model (a dict, as read from TOML) of a train of ``cars`` cars."""
    bodies, wheelsets, connections = [], [], []
    for c in range(cars):
        body = f"car{c}"
        bodies.append({"name": body, "label": "car body", "mass": 44388.0, "yaw_inertia": 44388.0 * 400 / 12,
                       "dofs": ["x", "y", "yaw"]})
        for b, xb in enumerate((9.5, -9.5)):
            frame = f"car{c}-frame{b}"
            bodies.append({"name": frame, "label": "bogie frame", "mass": 2918.9, "yaw_inertia": 6780.0,
                           "dofs": ["x", "y", "yaw"]})
            for side in (1.5, -1.5):
                connections.append({"name": f"{frame}-secondary{'L' if side > 0 else 'R'}", "between": [frame, body],
                                    "at": [[0.0, side], [xb, side]], "stiffness": {"x": 903350.0, "y": 182300.0},
                                    "damping": {"x": 166669.0, "y": 29200.0}})
            for w, xw in enumerate((1.074, -1.074)):
                ws = f"car{c}-ws{2 * b + w}"
                wheelsets.append({"name": ws, "label": "wheelset", "mass": 1022.0, "yaw_inertia": 678.0,
                                  "spin_inertia": 80.0, "rolling_radius": 0.425, "half_contact_distance": 0.75,
                                  "conicity": 0.15, "creep": {"f11": G * AB * C11, "f22": G * AB * C22}})
                for side in (0.62, -0.62):
                    connections.append({"name": f"{ws}-primary{'L' if side > 0 else 'R'}", "between": [frame, ws],
                                        "at": [[xw, side], [0.0, side]],
                                        "stiffness": {"x": 3646000.0, "y": 1823000.0}})
        if c:
            connections.append({"name": f"coupler{c}", "between": [f"car{c - 1}", body],
                                "at": [[-10.0, 0.0], [10.0, 0.0]], "stiffness": {"x": 1e7, "y": 1e5}})
    return {"model": {"name": f"train of {cars} cars", "speed": speed}, "bodies": bodies, "wheelsets": wheelsets,
            "connections": connections}


def _value(x) -> str:
    """A TOML value: numbers, strings (JSON's quoting is TOML's for these names), arrays, inline tables."""
    if isinstance(x, dict):
        return "{ " + ", ".join(f"{k} = {_value(v)}" for k, v in x.items()) + " }"
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in x) + "]"
    if isinstance(x, str):
        return json.dumps(x)
    return repr(float(x)) if isinstance(x, float) else str(x)


def to_toml(raw: dict) -> str:
    """The model file of a raw model of :func:`train` (tables, then arrays of tables)."""
    lines = []
    for key, item in raw.items():
        if isinstance(item, dict):
            lines += [f"[{key}]"] + [f"{k} = {_value(v)}" for k, v in item.items()] + [""]
        else:
            for entry in item:
                lines += [f"[[{key}]]"] + [f"{k} = {_value(v)}" for k, v in entry.items()] + [""]
    return "\n".join(lines)


if __name__ == "__main__":      # python bench/trains.py CARS > train.toml
    print(to_toml(train(int(sys.argv[1]) if len(sys.argv) > 1 else 1)), end="")
