"""Reliability: any mutation of a valid model gives a valid model or a RailstabError, never a crash."""

import copy
import warnings

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from railstab import RailstabError, load_model, model_from_dict, modes

BASE = load_model("rigid-bogie").raw

values = st.one_of(
    st.none(), st.booleans(), st.integers(-10, 10**9),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["3 kg", "2 MN/m", "100 km/h", "ground", "frame", "ws1", "x", "yaw", "-1 m", "0", "kx"]),
    st.lists(st.one_of(st.floats(-2, 2), st.text(max_size=3), st.sampled_from(["x", "y", "yaw"])), max_size=3),
    st.dictionaries(st.sampled_from(["x", "y", "yaw", "f11", "G", "hertz", "lateral"]),
                    st.one_of(st.floats(-1e7, 1e7), st.text(max_size=4)), max_size=3),
)


def paths(node, prefix=()):
    """Every place in the raw model a value can be put."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += paths(v, prefix + (i,))
    return out


ALL_PATHS = paths(BASE)


def put(raw, path, value):
    node = raw
    for k in path[:-1]:
        node = node[k]
    if value is None and isinstance(node, dict):
        node.pop(path[-1], None)   # a missing key
    elif value is None:
        node[path[-1]] = {}
    else:
        node[path[-1]] = value


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(ALL_PATHS), values), min_size=1, max_size=3))
def test_mutated_models_fail_cleanly(mutations):
    raw = copy.deepcopy(BASE)
    for path, value in mutations:
        try:
            put(raw, path, value)
        except (KeyError, IndexError, TypeError):
            return  # an earlier mutation removed the place
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            model = model_from_dict(raw, source="fuzz.toml")
            modes(model, speed=30.0)
        except RailstabError:
            pass
