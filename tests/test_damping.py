"""The damping criterion (--min-damping): the speed below which every physical mode keeps a damping ratio."""

from __future__ import annotations

import json

import numpy as np
import pytest

from railstab import load_model, modes
from railstab.analysis.damping import damping_limit, parse_damping
from railstab.errors import RequestError


@pytest.mark.parametrize("name, threshold", [("cooperrider", 0.05), ("cooperrider", 0.10), ("rigid-bogie", 0.05),
                                             ("manchester-3d", 0.10)])
def test_the_damping_criterion_speed_is_where_a_mode_falls_below_it_in_a_second_formulation(name, threshold):
    # located on tracked null-space sweeps; checked with the projector formulation (modes): the
    # mode nearest the eigenvalue found has its damping above the threshold just below the speed
    # and below it just above
    model = load_model(name)
    res = damping_limit(model, 1.0, 100.0, threshold)
    assert res.speed is not None and 1.0 < res.speed < 100.0
    for factor, above in ((1 - 1e-4, True), (1 + 1e-4, False)):
        found = modes(model, speed=res.speed * factor).physical
        near = min(found, key=lambda m: abs(m.eigenvalue - res.eigenvalue))
        assert abs(near.eigenvalue - res.eigenvalue) < 1e-2 * abs(res.eigenvalue)
        assert (near.damping_ratio > threshold) == above
    # below the speed, no more modes are under the threshold than were at the low end (the counted
    # ones keep it), in the projector formulation too
    for v in np.geomspace(1.0, res.speed * (1 - 1e-3), 12):
        under = [m for m in modes(model, speed=v).physical
                 if abs(m.eigenvalue) > 1e-3 and m.eigenvalue.imag >= 0 and m.damping_ratio < threshold]
        assert len(under) <= len(res.below_at_low_end), (v, under)


def test_the_modes_below_the_threshold_at_the_low_end_are_named_and_the_status_says_so():
    res = damping_limit(load_model("cooperrider"), 1.0, 100.0, "5%")
    assert res.status == "below-at-low-end" and res.below_at_low_end
    assert all(z < 0.05 for _, z in res.below_at_low_end) and "already below 5 % at 1 m/s" in res.summary()
    # the wheelset in lateral and yaw only (no longitudinal mode): every mode keeps 5 % up to 20 m/s,
    # and from 1 m/s, all are counted: the status is ok where one falls below
    from railstab import model_from_dict

    raw = dict(load_model("wheelset").raw)
    cons = [dict(c, stiffness={k: v for k, v in c["stiffness"].items() if k != "x"}) for c in raw["connections"]]
    planar = model_from_dict(dict(raw, wheelsets=[dict(raw["wheelsets"][0], dofs=["y", "yaw"])], connections=cons),
                             source="planar.toml")
    res = damping_limit(planar, 1.0, 20.0, "5%")
    assert res.status == "above-in-range" and res.speed is None and res.least_damping >= 0.05
    res = damping_limit(planar, 1.0, 100.0, "5%")
    assert res.status == "ok" and res.below_at_low_end == [] and 20.0 < res.speed < 100.0


def test_parse_damping_reads_percent_and_ratio_and_refuses_the_rest():
    assert parse_damping("5%") == pytest.approx(0.05) and parse_damping("0.1") == 0.1 and parse_damping(" 7.5 % ") == 0.075
    for bad in ("5", "0", "100%", "-1%", "five", "nan"):
        with pytest.raises(RequestError, match="--min-damping"):
            parse_damping(bad)


def test_min_damping_and_fail_on_unstable_on_the_command_line(cli, tmp_path):
    code, text, err = cli("critical-speed", "cooperrider", "--min-damping", "5%", "--format", "json")
    doc = json.loads(text)
    assert code == 0 and doc["damping_criterion"]["threshold"] == 0.05
    assert doc["critical_speed"] is not None                       # the contract's keys are kept
    speed = doc["damping_criterion"]["speed"]
    code, text, _ = cli("sweep", "cooperrider", "--min-damping", "5%", "--format", "json", "--plot", tmp_path / "s.png")
    assert code == 0 and json.loads(text)["damping_criterion"]["speed"] == pytest.approx(speed, rel=1e-12)
    code, text, _ = cli("study", "cooperrider", "--vary", "conicity=0.15:0.15:1", "--min-damping", "5%", "--format",
                        "json")
    rec = json.loads(text)["points"][0]
    assert code == 0 and rec["damping_limit_speed"] == pytest.approx(speed, rel=1e-12)
    # --fail-on-unstable: exit 3 as a gate, 0 otherwise
    assert cli("modes", "paper-18-100", "--fail-on-unstable")[0] == 3
    assert cli("modes", "paper-18-100")[0] == 0
    assert cli("modes", "cooperrider", "--speed", "50", "--fail-on-unstable")[0] == 0
    assert cli("critical-speed", "cooperrider", "--fail-on-unstable")[0] == 3
    assert cli("critical-speed", "cooperrider", "--fail-on-unstable", "--fail-below", "200 km/h")[0] == 0
    assert cli("critical-speed", "cooperrider", "--fail-on-unstable", "--fail-below", "250 km/h")[0] == 3
    assert cli("critical-speed", "cooperrider", "--range", "10:50", "--fail-on-unstable")[0] == 0
    code, _, err = cli("critical-speed", "cooperrider", "--fail-below", "3")
    assert code == 2 and "--fail-on-unstable" in err
    code, _, err = cli("study", "cooperrider", "--vary", "conicity=0.1:0.2:2", "--min-damping", "5%", "--quantity",
                       "damping")
    assert code == 2 and "--min-damping" in err


def test_the_damping_criterion_does_not_depend_on_the_order_of_the_elements_or_round_off():
    # the connections and wheelsets written in the reverse order, and every stiffness perturbed by
    # 1e-12 relative: the same speed to 1e-7, the same modes left out
    from railstab import model_from_dict

    raw = dict(load_model("cooperrider").raw)
    base = damping_limit(load_model("cooperrider"), 1.0, 100.0, "5%")
    other = model_from_dict(dict(raw, connections=list(reversed(raw["connections"])),
                                 wheelsets=list(reversed(raw["wheelsets"]))), source="reordered.toml")
    other = other.with_overrides([(k, v * (1 + 1e-12)) for k, v in (("k1", 1823000.0), ("k2", 3646000.0),
                                                                   ("k4", 182300.0), ("k6", 903350.0))])
    res = damping_limit(other, 1.0, 100.0, "5%")
    assert res.status == base.status and len(res.below_at_low_end) == len(base.below_at_low_end)
    assert res.speed == pytest.approx(base.speed, rel=1e-7)
