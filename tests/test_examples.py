"""The examples stay true: the model file's critical speeds are the README's, and the first-steps
script runs to its end."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).parents[1] / "examples"


def test_the_example_model_has_the_readmes_critical_speeds():
    import railstab

    model = railstab.load_model(EXAMPLES / "wheelset-on-springs.toml")
    assert railstab.critical_speed(model, "10 km/h", "600 km/h").critical_speed * 3.6 == pytest.approx(331.7, abs=0.05)
    stiff = model.with_overrides(variant="stiff")
    assert railstab.critical_speed(stiff, "10 km/h", "600 km/h").critical_speed * 3.6 == pytest.approx(454.9, abs=0.05)
    readme = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    assert "# 331.7 km/h" in readme and "# 454.9 km/h" in readme


def test_the_first_steps_run(tmp_path, monkeypatch, capsys):
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(EXAMPLES / "first_steps.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "UNSTABLE" in out and "331.7 km/h" in out and "454.9 km/h" in out
    assert (tmp_path / "first-steps-report.html").stat().st_size > 100_000


def test_the_readmes_python_snippet_runs(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    readme = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    snippet = readme.split("## From Python", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    for _ in range(2):                                  # twice: the second run meets the first's files
        exec(compile(snippet, "README.md", "exec"), {"__name__": "__main__"})
    assert (tmp_path / "grid.csv").is_file() and (tmp_path / "cooperrider.html").is_file()
