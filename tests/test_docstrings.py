"""Docstrings that say what the code does: every parameter a public function documents is one of
its parameters (numpydoc sections), as python-control checks its own."""

import importlib
import inspect
import pkgutil
import re

import pytest

import railstab


def _public():
    for info in pkgutil.walk_packages(railstab.__path__, "railstab."):
        if info.name.endswith("__main__"):
            continue        # importing it runs the command line
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name, None)
            if obj is not None and (inspect.isfunction(obj) or inspect.isclass(obj)) \
                    and obj.__module__ == module.__name__:
                yield f"{info.name}.{name}", obj


def _documented(doc: str) -> list[str]:
    m = re.search(r"\nParameters\n\s*-{5,}\n(.*?)(\n\s*\n\s*(Returns|Raises|Yields|Attributes|Examples|Notes|"
                  r"See Also)\n\s*-{3,}|\Z)", doc, re.S)
    if not m:
        return []
    names = []
    for line in m.group(1).splitlines():
        # numpydoc: a parameter's line starts at the margin, ``name : type`` or ``name``; its
        # description is indented below it.
        head = re.fullmatch(r"([A-Za-z_*][\w, *]*?)\s*(:.*)?", line)
        if head:
            names += [n.strip().lstrip("*") for n in head.group(1).split(",") if n.strip()]
    return names


CASES = sorted(_public())


@pytest.mark.parametrize("name, obj", CASES, ids=[c[0] for c in CASES])
def test_documented_parameters_exist(name, obj):
    doc = inspect.getdoc(obj) or ""
    target = obj.__init__ if inspect.isclass(obj) else obj
    try:
        params = set(inspect.signature(target).parameters)
    except (TypeError, ValueError):
        return
    if inspect.isclass(obj) and "Attributes" in doc and "Parameters" not in doc:
        return      # dataclasses document their fields as attributes
    missing = [n for n in _documented(doc) if n not in params and n not in ("args", "kwargs")]
    assert not missing, f"{name} documents {missing}, which are not among its parameters {sorted(params)}"


@pytest.mark.parametrize("name, obj", CASES, ids=[c[0] for c in CASES])
def test_a_parameters_section_names_every_parameter(name, obj):
    doc = inspect.getdoc(obj) or ""
    documented = _documented(doc)
    if not documented:
        return
    target = obj.__init__ if inspect.isclass(obj) else obj
    try:
        params = inspect.signature(target).parameters
    except (TypeError, ValueError):
        return
    undocumented = [n for n, p in params.items() if n != "self" and not n.startswith("_")
                    and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) and n not in documented]
    assert not undocumented, f"{name} has a Parameters section without {undocumented}"


def test_the_docs_the_code_cites_exist():
    from pathlib import Path

    root = Path(__file__).parents[1]
    cited = set()
    for path in (root / "src" / "railstab").rglob("*.py"):
        text = path.read_text()
        assert "CONTRACT.md" not in text, f"{path.name} cites CONTRACT.md, which is not part of the project"
        cited |= set(re.findall(r"docs/[\w./-]+\.md", text))
    assert cited, "no docstring cites the project's docs"
    missing = sorted(c for c in cited if not (root / c).is_file())
    assert not missing, f"cited but missing: {missing}"
