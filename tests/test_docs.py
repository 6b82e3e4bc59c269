"""The examples in docstrings and the README's Python snippet run and give what they say."""

import doctest
import re
from pathlib import Path

import pytest

import importlib

import railstab


@pytest.mark.parametrize("name", ["railstab.model.model", "railstab.analysis.modal", "railstab.analysis.critical.solver"])
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
    assert result.attempted > 0


def test_readme_python_snippet_runs(capsys, tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    text = (Path(__file__).parents[1] / "README.md").read_text()
    monkeypatch.chdir(tmp_path)          # the snippet writes its study to grid.csv
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "UNSTABLE" in out and "critical speed" in out
    assert "parametric fast path" in out and (tmp_path / "grid.csv").exists()


def test_readme_starts_with_the_two_commands():
    text = (Path(__file__).parents[1] / "README.md").read_text()
    blocks = re.findall(r"```sh\n(.*?)```", text, re.S)
    assert "pip install . && railstab modes" in blocks[0]
    assert 'pip install ".[test]" && python -m pytest' in blocks[1]


def test_every_name_in_all_exists():
    for name in railstab.__all__:
        assert hasattr(railstab, name), name
