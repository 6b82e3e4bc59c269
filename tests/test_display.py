"""Results in a shell and a notebook: one-line reprs, HTML tables, DataFrames, Figures from .plot()."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from railstab import critical_speed, load_model, modes


@pytest.fixture(scope="module")
def results():
    from railstab.analysis.bifurcation import bifurcation
    from railstab.analysis.damping import damping_limit
    from railstab.analysis.limit import stiff_limit
    from railstab.analysis.sensitivities import sensitivity
    from railstab.analysis.simulation import simulate
    from railstab.analysis.tracking import sweep
    from railstab.analysis.variants import compare
    from railstab.study import run_study

    warnings.simplefilter("ignore")
    m = load_model("cooperrider")
    return {"modes": modes(m), "critical": critical_speed(m, 10, 100), "sweep": sweep(m, np.linspace(10, 100, 8)),
            "limit": stiff_limit(load_model("paper-18-100")), "sensitivity": sensitivity(m, 10, 100, parameters=["k1"]),
            "compare": compare("paper-18-100", ["SF", "SAJ"]), "simulation": simulate(m, 50, 0.1),
            "study": run_study("cooperrider", ["conicity"], np.array([[0.1], [0.2]]), 10, 100),
            "damping": damping_limit(m, 1, 100, 0.05),
            "bifurcation": bifurcation("cooperrider", 40, 90, variant="nonlinear", method="quasi-linear")}


def test_every_result_has_a_short_repr_and_an_html_table(results):
    for name, res in results.items():
        text = repr(res)
        assert len(text) < 300 and "\n" not in text, (name, len(text))
        assert text.startswith(type(res).__name__ + "("), name
        page = res._repr_html_()
        assert page.startswith("<div>") and page.endswith("</div>"), name
    # the numbers that matter are in the repr
    assert "critical_speed=63.1262 m/s" in repr(results["critical"])
    assert "stable" in repr(results["modes"]) and "V=50 m/s" in repr(results["modes"])


def test_to_frame_holds_the_results_rows(results):
    pytest.importorskip("pandas")
    df = results["modes"].to_frame()
    assert len(df) == len(results["modes"].modes)
    assert df["re"].tolist() == [m.eigenvalue.real for m in results["modes"].modes]
    sw = results["sweep"]
    assert len(sw.to_frame()) == len(sw.to_records())
    cr = results["critical"].to_frame()
    assert cr["speed"].tolist() == [x.speed for x in results["critical"].crossings]
    st = results["study"].to_frame()
    assert st["critical_speed"].tolist() == results["study"].critical_speeds.tolist()
    sim = results["simulation"].to_frame()
    assert sim.shape == (results["simulation"].t.size, 1 + len(results["simulation"].coordinates))
    assert len(results["bifurcation"].to_frame()) == sum(len(b["speed"]) for b in results["bifurcation"].branches)


def test_to_frame_without_pandas_says_what_to_install(results, monkeypatch):
    import builtins

    from railstab.errors import RequestError

    real = builtins.__import__

    def fake(name, *args, **kw):
        if name == "pandas":
            raise ImportError("no pandas")
        return real(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(RequestError, match="pip install pandas"):
        results["modes"].to_frame()


def test_every_plot_returns_a_figure(results):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    for name in ("modes", "critical", "sweep", "sensitivity", "simulation", "study", "bifurcation"):
        fig = results[name].plot()
        assert isinstance(fig, Figure), name
        plt.close(fig)


def test_the_same_kind_of_thing_is_accessed_the_same_way(results):
    # crossings are a list on both the sweep and the critical-speed search
    assert isinstance(results["sweep"].crossings, list) and isinstance(results["critical"].crossings, list)
    assert results["study"].computed_by.startswith("parametric")          # how, not the output file
