"""The layout as a rule: each stage imports only from the stages below it, never another module's
private names; the search never imports a sweep, the study's fast path no model internals."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).parents[1] / "src" / "railstab"

#: The pipeline, bottom up: a module may import from its own level and the levels below.
LEVELS = {"errors": 0, "version": 0, "resources": 1, "units": 1, "display": 1, "mechanics": 2, "model": 3, "linear": 3, "analysis": 4, "study": 5,
          "report": 6, "cli": 7, "__main__": 8, "__init__": 8}


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        parts = path.relative_to(SRC).with_suffix("").parts
        yield path, parts


def _imports(path, parts):
    """(the dotted target module inside railstab, the names imported) of every relative import."""
    package = list(parts[:-1])
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
            target = base + (node.module.split(".") if node.module else [])
            yield target, [a.name for a in node.names]


def _level(parts):
    return LEVELS[parts[0] if parts else "__init__"]


@pytest.mark.parametrize("path, parts", list(_modules()), ids=lambda x: "/".join(x) if isinstance(x, tuple) else "")
def test_imports_follow_the_pipeline(path, parts):
    here = _level(parts)
    for target, names in _imports(path, parts):
        assert _level(target) <= here, f"{'.'.join(parts)} imports {'.'.join(target)}, a later stage"
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        assert not private, f"{'.'.join(parts)} imports private names {private} from {'.'.join(target)}"


@pytest.mark.parametrize("package, forbidden", [
    (("analysis", "critical"), [("analysis", "tracking"), ("analysis", "modal"), ("study",)]),
    (("study",), [("model", "model")]),
    (("linear",), [("model",), ("analysis",), ("mechanics", "elements")]),
    (("mechanics",), [("model",), ("linear",), ("analysis",)]),
])
def test_stages_stay_out_of_their_siblings(package, forbidden):
    for path, parts in _modules():
        if parts[:len(package)] != package:
            continue
        for target, _ in _imports(path, parts):
            for bad in forbidden:
                assert tuple(target[:len(bad)]) != bad, f"{'.'.join(parts)} imports {'.'.join(target)}"


def test_no_module_is_shadowed_by_a_function_of_its_name():
    # railstab.modes is the function and railstab.analysis.modal the module: no package exports a
    # name that is also one of its submodules
    import importlib
    import pkgutil

    import railstab

    for info in pkgutil.walk_packages(railstab.__path__, "railstab."):
        if not info.ispkg:
            continue
        pkg = importlib.import_module(info.name)
        subs = {m.name for m in pkgutil.iter_modules(pkg.__path__)}
        clash = subs & set(getattr(pkg, "__all__", []))
        assert not clash, f"{info.name} exports {clash}, which are also its modules"
        for name in subs:
            assert hasattr(importlib.import_module(f"{info.name}.{name}"), "__name__")
    for name in railstab.__all__:
        assert not isinstance(getattr(railstab, name), type(railstab)), name
