"""Shared helpers: small models built as dicts, and the CLI run in-process."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from railstab import model_from_dict
from railstab.cli import main


def oscillator(mass=10.0, stiffness=1000.0, damping=0.0, dofs=("x",)):
    """A single body on a spring-damper to the ground."""
    return {
        "model": {"name": "oscillator", "speed": 10.0},
        "bodies": [{"name": "m", "mass": mass, "yaw_inertia": 1.0, "dofs": list(dofs)}],
        "connections": [{"name": "k", "between": ["m", "ground"], "at": [[0, 0], [0, 0]],
                         "stiffness": {"x": stiffness}, "damping": {"x": damping}}],
    }


def free_wheelset(f=1e7, conicity=0.2, r=0.45, s=0.75, dofs=("y", "yaw")):
    return {
        "model": {"name": "free wheelset", "speed": 30.0},
        "wheelsets": [{"name": "ws", "mass": 1500.0, "yaw_inertia": 700.0, "spin_inertia": 100.0,
                       "dofs": list(dofs), "rolling_radius": r, "half_contact_distance": s,
                       "conicity": conicity, "creep": {"f11": f, "f22": f}}],
    }


def build(raw, **kw):
    return model_from_dict(copy.deepcopy(raw), source="test.toml", **kw)


def match_eigenvalues(a, b):
    """Pair two sets of eigenvalues (Hungarian assignment on distance); return the distances."""
    from scipy.optimize import linear_sum_assignment

    a, b = np.asarray(a), np.asarray(b)
    assert len(a) == len(b), (len(a), len(b))
    if len(a) == 0:
        return np.zeros(0)
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    return cost[i, j]


@pytest.fixture
def cli(capsys):
    """Run the CLI in-process: returns (exit code, stdout, stderr)."""
    def run(*argv):
        code = main([str(a) for a in argv])
        out = capsys.readouterr()
        return code, out.out, out.err
    return run
