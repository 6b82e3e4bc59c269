"""The numbers and plots the way engineers read them: units, margins at the range's top, palettes,
study plots that hide no point, compare --plot."""

from __future__ import annotations

import json

import numpy as np
import pytest

from railstab import modes


def test_units_km_h_in_the_tables_and_a_units_object_in_the_json(cli):
    code, text, _ = cli("critical-speed", "cooperrider", "--units", "km/h")
    assert code == 0 and "critical speed: 227.2545 km/h" in text and "m/s (" not in text.split("\n")[1]
    code, text, _ = cli("critical-speed", "cooperrider", "--units", "m/s")
    assert "critical speed: 63.12624 m/s" in text and "km/h" not in text.split("\n")[1]
    code, text, _ = cli("critical-speed", "cooperrider", "--format", "json")
    doc = json.loads(text)
    assert doc["critical_speed"] == pytest.approx(63.1262, abs=1e-4)          # the contract's key, in m/s
    assert doc["units"]["critical_speed"] == "m/s" and doc["units"]["frequency_hz"] == "Hz"
    code, text, _ = cli("study", "cooperrider", "--vary", "conicity=0.15:0.2:2", "--units", "m/s")
    assert "V_c (m/s)" in text and "63.126" in text
    code, _, err = cli("modes", "--units", "mph")
    assert code == 2 and "--units" in err


def test_a_range_without_a_crossing_says_how_close_it_came(cli):
    # checked against the projector formulation at the range's top and 1 % below
    from railstab import critical_speed

    res = critical_speed("cooperrider", 10.0, 60.0)
    top = res.margin_at_top
    assert res.status == "stable-in-range" and top is not None
    at = [max(m.eigenvalue.real for m in modes("cooperrider", speed=v).physical) for v in (59.4, 60.0)]
    assert top["max_real"] == pytest.approx(at[1], rel=1e-6)
    assert top["trend"] == pytest.approx((at[1] - at[0]) / 0.6, rel=1e-3) and top["trend"] > 0
    assert any("still shrinking" in n for n in res.notes)
    code, text, _ = cli("critical-speed", "cooperrider", "--range", "10:60")
    assert "still shrinking" in text and "margin shrinking" in text
    # a margin that grows with the speed gets no note, however lightly damped the least stable mode
    # (the wheelsets' longitudinal and spin mode, 0.4 % at 20 m/s)
    low = critical_speed("cooperrider", 1.0, 20.0)
    assert low.margin_at_top["trend"] < 0 and low.margin_at_top["damping_ratio"] < 0.05 and low.notes == []
    doc = json.loads(cli("critical-speed", "cooperrider", "--range", "10:60", "--format", "json")[1])
    assert doc["margin_at_top"]["trend"] > 0 and doc["critical_speed"] is None


def test_neighbouring_modes_get_distinct_colours_and_line_styles_after_ten():
    from railstab.analysis.tracking import Sweep

    styles = Sweep._styles(list(range(25)))
    colours = [styles[j][0] for j in range(10)]
    assert len(set(colours)) == 10
    assert styles[10][0] == styles[0][0] and styles[10][1] != styles[0][1]
    assert all(styles[j] != styles[j + 1] for j in range(24))


def test_a_study_plot_shows_the_points_without_a_value_and_units_on_its_axes(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from railstab.study import grid_points, parse_vary, run_study

    axes = [parse_vary("conicity=0.02:0.2:5")]
    st = run_study("cooperrider", ["conicity"], grid_points(axes), 10.0, 100.0, axes=axes)
    stable = st.statuses.count("stable-in-range")
    assert stable >= 1
    fig = st.plot()
    ax = fig.axes[0]
    names = ax.get_legend_handles_labels()[1]
    assert f"stable up to the range's top ({stable})" in names
    assert not any("operating" in n for n in names)                  # nothing drawn that was not asked for
    assert ax.get_xlabel() == "conicity (dimensionless)"
    plt.close(fig)
    axes = [parse_vary("conicity=0.05:0.4:4"), parse_vary("k1=1e6:4e6:3")]
    st = run_study("cooperrider", ["conicity", "k1"], grid_points(axes), 10.0, 100.0, axes=axes)
    fig = st.plot(operating_speed=True)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "k1 (N/m)" and ax.get_ylabel() == "conicity (dimensionless)"
    labels = np.array([r["label"] for r in st.records]).reshape(4, 3)
    changes = (labels[:, 1:] != labels[:, :-1]).any() or (labels[1:] != labels[:-1]).any()
    assert ("the critical mode changes" in ax.get_legend_handles_labels()[1]) == bool(changes)
    plt.close(fig)


def test_compare_draws_its_variants(cli, tmp_path):
    out = tmp_path / "cmp.png"
    code, _, err = cli("compare", "--variants", "SF,SAJ", "--plot", out)
    assert code == 0 and out.stat().st_size > 5000, err


def test_the_stiff_limit_of_a_model_whose_rigid_joints_leave_a_zero_eigenvalue(cli):
    # all the Cooperrider bogie's connections rigid in x and y leave a physical eigenvalue 0: its
    # relative distance is taken against the elastic one's size (it was a division by zero), and
    # it stays out of the fitted rate, which is the asymptotic -1 of the upper half
    from railstab.analysis.limit import stiff_limit

    lim = stiff_limit("cooperrider")
    zero = [p for p in lim.pairs if p.constrained == 0]
    assert zero and all(d is None or d >= 0 for p in zero for d in p.relative_distance)
    assert lim.upper_rate == pytest.approx(-1.0, abs=0.05)
    assert cli("limit", "cooperrider")[0] == 0 and cli("report", "cooperrider", "--limit", "--format", "json")[0] == 0
