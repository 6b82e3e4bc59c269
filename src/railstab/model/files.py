"""Model files: reading TOML (a path or a bundled model), key-path overrides and variants.

Variants (``[variants.NAME]``) and command-line overrides (``--set``) are key-path
assignments applied to the raw file before validation (:mod:`railstab.model.schema`),
so they are checked exactly like the file itself.
"""

from __future__ import annotations

import fnmatch
import os
import re
import stat
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from ..errors import ModelError
from .checks import check_keys, suggest

__all__ = ["bundled_models", "bundled_names", "read_source", "read_source_text", "parse_source_text", "parse_override", "apply_override", "apply_variant", "copy_tree",
           "TOP_KEYS", "LISTS", "check_depth", "check_overrides", "MAX_DEPTH"]

TOP_KEYS = ("model", "parameters", "bodies", "wheelsets", "connections", "constraints", "variants")
_VARIANT_KEYS = ("description", "set")
LISTS = ("bodies", "wheelsets", "connections", "constraints")
#: Deepest nesting of tables and arrays a model may have (the model format needs about 6).
MAX_DEPTH = 20
#: Largest model file read (a 32-car train is about 100 kB).
MAX_FILE_BYTES = 16 * 10**6


def _bundled_dir():
    return resources.files("railstab").joinpath("models")


def bundled_models() -> dict[str, dict]:
    """The bundled models: name -> {"title", "variants", "default_variant"}."""
    out = {}
    for entry in sorted(_bundled_dir().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            meta = data.get("model", {})
            out[entry.name[:-5]] = {"title": str(meta.get("name", "")),
                                    "variants": list(data.get("variants", {})),
                                    "default_variant": meta.get("default_variant")}
    return out


def bundled_names() -> list[str]:
    """The names of the bundled models (without reading them)."""
    return sorted(e.name[:-5] for e in _bundled_dir().iterdir() if e.name.endswith(".toml"))


def read_source(source: str | Path) -> tuple[dict, str]:
    """The raw model of a file or bundled model, and the label its messages use."""
    text, label = read_source_text(source)
    return parse_source_text(text, label), label


def read_source_text(source: str | Path) -> tuple[str, str]:
    """The text of a model file or bundled model, and the label its messages use (a study reads
    it once and hashes it, so that its workers and its fingerprint see the same content)."""
    if not isinstance(source, (str, os.PathLike)) or not str(source).strip():
        raise ModelError(f"expected a model file or a bundled model's name, got {source!r}", "model")
    if str(source).endswith(("/", os.sep)):
        raise ModelError("a model file's name does not end with a slash (this names a folder)", str(source))
    path = Path(source)
    if path.suffix != ".toml" and not path.exists():
        names = bundled_names()
        if str(source) in names:
            return _bundled_dir().joinpath(f"{source}.toml").read_text(encoding="utf-8"), f"{source} (bundled)"
        raise ModelError(
            f"no such model file or bundled model{suggest(str(source), names)}"
            + ("" if suggest(str(source), names) else "; 'railstab models' lists the bundled ones"),
            str(source),
        )
    try:
        info = path.stat()
    except FileNotFoundError:
        raise ModelError("no such file", str(source)) from None
    except OSError as exc:
        raise ModelError(f"cannot be read: {exc}", str(source)) from None
    if not stat.S_ISREG(info.st_mode):     # a FIFO or a device would block or never end
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file (a FIFO, a device or a socket)"
        raise ModelError(f"expected a model file (TOML), but this is {kind}", str(source))
    if info.st_size > MAX_FILE_BYTES:
        raise ModelError(f"a model file of {info.st_size / 1e6:.0f} MB: at most {MAX_FILE_BYTES // 10**6} MB "
                         "are read", str(source))
    try:
        return path.read_text(encoding="utf-8"), str(source)
    except FileNotFoundError:
        raise ModelError("no such file", str(source)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(f"cannot be read: {exc}", str(source)) from None


def parse_source_text(text: str, label: str) -> dict:
    """The raw model (TOML data) of a model file's text; ``label`` names it in messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"malformed TOML: {exc}", label) from None
    except RecursionError:
        raise ModelError(f"tables or arrays nested too deeply (at most {MAX_DEPTH} levels)", label) from None
    except ValueError as exc:     # e.g. an integer of thousands of digits
        raise ModelError(f"malformed TOML: {exc}", label) from None
    _check_underflow(text, label)
    return data                         # (its depth is checked by model_from_dict, which reads it)


#: A decimal number with an exponent (TOML reads one below about 1e-324 as 0 without a word).
_TINY_EXPONENT = re.compile(r"[eE]-[0_]*[1-9][0-9_]{2,}")
_EXPONENT_NUMBER = re.compile(r"(?<![\w.])[+-]?([0-9][0-9_]*(?:\.[0-9_]*)?)[eE]([+-]?[0-9_]+)")


def _check_underflow(text: str, label: str) -> None:
    """Refuse a number that is not zero but too small for floating point (read as 0 otherwise)."""
    if not _TINY_EXPONENT.search(text):     # one scan in C: no exponent of -300 or below anywhere
        return
    for line_no, line in enumerate(text.splitlines(), start=1):
        code = line.split("#", 1)[0]
        for m in _EXPONENT_NUMBER.finditer(code):
            mantissa = m.group(1).replace("_", "")
            if re.search("[1-9]", mantissa) and float(m.group(0).replace("_", "")) == 0.0:
                raise ModelError(f"{m.group(0)} (line {line_no}) is too small for floating point: it would be read "
                                 "as 0", label)


def check_depth(data, source: str) -> None:
    """Refuse data nested deeper than :data:`MAX_DEPTH` (checked by a loop, before any recursion)."""
    level = [data]
    for depth in range(MAX_DEPTH + 1):
        nxt = []
        for node in level:
            if isinstance(node, dict):
                nxt.extend(node.values())
            elif isinstance(node, list):
                nxt.extend(node)
        if not nxt:
            return
        level = nxt
    raise ModelError(f"tables or arrays nested too deeply (at most {MAX_DEPTH} levels)", source)


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``NAME=VALUE`` from the command line; VALUE is read as a TOML value
    when it is one (``4e6``, ``["x", "y"]``, ``true``) and as a string otherwise
    (``4 MN/m``)."""
    if "=" not in text:
        raise ModelError(f"expected NAME=VALUE, got {text!r}", "--set")
    name, value = text.split("=", 1)
    name, value = name.strip(), value.strip()
    if not name:
        raise ModelError(f"expected NAME=VALUE, got {text!r}", "--set")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except (tomllib.TOMLDecodeError, ValueError):    # not TOML (or an integer of thousands of digits): a string
        parsed = value
    except RecursionError:
        raise ModelError(f"{name}: a value nested too deeply (at most {MAX_DEPTH} levels)", "--set") from None
    if isinstance(parsed, float) and parsed == 0.0 and re.search("[1-9]", re.split("[eE]", value)[0]):
        raise ModelError(f"{name}: {value} is too small for floating point (it would be read as 0)", "--set")
    check_depth(parsed, f"--set {name}")
    return name, parsed


def check_overrides(overrides) -> list[tuple[str, Any]]:
    """Overrides as a list of (name, value) pairs, each name a non-empty text.

    Raises
    ------
    ModelError
        For anything else (a bare string, a dict, pairs of another length, a name that is not text).
    """
    if isinstance(overrides, (str, bytes, dict)) or not hasattr(overrides, "__iter__"):
        raise ModelError(f"overrides: expected a list of (name, value) pairs, got {overrides!r}", "--set")
    out = []
    for item in overrides:
        if isinstance(item, (str, bytes)) or not hasattr(item, "__len__") or len(item) != 2:
            raise ModelError(f"overrides: expected (name, value) pairs, got {item!r} (use parse_override for "
                             "'NAME=VALUE' texts)", "--set")
        name, value = item
        if not isinstance(name, str) or not name.strip():
            raise ModelError(f"overrides: a name must be a non-empty text, got {name!r}", "--set")
        out.append((name, value))
    return out


def apply_override(raw: dict, path: str, value: Any, origin: str) -> list[str]:
    """Assign ``value`` at key path ``path`` in the raw model dict (in place).

    Returns the concrete keys assigned, in the form error messages use
    (``connections[primary-1L].stiffness.x``, ``parameters.ky``).
    """
    params = raw.setdefault("parameters", {})
    if "." not in path:
        if path in params:
            params[path] = value
            return [f"parameters.{path}"]
        hint = suggest(path, list(params)) if params else ""
        for top in LISTS:  # a key of the entries, e.g. "conicity" -> "wheelsets.*.conicity"
            if any(isinstance(e, dict) and path in e for e in raw.get(top, [])):
                hint = f"; did you mean {top}.*.{path}?"
                break
        raise ModelError(f"{path!r} is neither a parameter nor a key path{hint}", origin, path)
    segs = path.split(".")
    if segs[0] not in TOP_KEYS or segs[0] == "variants":
        raise ModelError(f"unknown top-level key {segs[0]!r}{suggest(segs[0], TOP_KEYS[:-1])}",
                         origin, path)
    if segs[0] == "parameters" and len(segs) == 2 and segs[1] not in params:
        raise ModelError(f"no parameter {segs[1]!r}{suggest(segs[1], params)}", origin, path)
    if segs[:2] == ["model", "default_variant"]:
        raise ModelError("the default variant cannot be overridden; choose one with --variant", origin, path)
    nodes = [(raw, "")]
    done: list[str] = []
    for i, seg in enumerate(segs):
        last = i == len(segs) - 1
        new_nodes = []
        for node, where in nodes:
            if isinstance(node, list):
                names = [str(e.get("name", "")) for e in node if isinstance(e, dict)]
                hits = [e for e in node if isinstance(e, dict) and fnmatch.fnmatchcase(str(e.get("name", "")), seg)]
                if not hits:
                    raise ModelError(f"no entry named {seg!r} in {'.'.join(segs[:i])}{suggest(seg, names)}",
                                     origin, path)
                if last:
                    raise ModelError("a key path must end at a key, not at a named entry", origin, path)
                if i + 1 == len(segs) - 1 and segs[-1] == "name":
                    raise ModelError("the name of an entry identifies it and cannot be set by a key path", origin,
                                     path)
                new_nodes.extend((e, f"{where}[{e.get('name')}]") for e in hits)
            elif isinstance(node, dict):
                here = f"{where}.{seg}" if where else seg
                if last:
                    node[seg] = copy_tree(value)
                    done.append(here)
                    continue
                if seg not in node:
                    if segs[0] in LISTS and i == 0:
                        raise ModelError(f"the model has no {seg!r}", origin, path)
                    node[seg] = {}
                new_nodes.append((node[seg], here))
            else:
                raise ModelError(f"{'.'.join(segs[:i])!r} is a value, not a table", origin, path)
        nodes = new_nodes
    return done


def apply_variant(raw: dict, variant: str, source: str) -> list[tuple[str, str]]:
    variants = raw.get("variants", {})
    if not isinstance(variants, dict):
        raise ModelError("expected a table of variants", source, "variants")
    if variant in variants:
        parts = [variant]
    elif "+" in variant and all(p in variants for p in variant.split("+")):
        parts = variant.split("+")  # composed variants: SAJ+SCX = SAJ then SCX
    else:
        raise ModelError(f"no variant {variant!r}{suggest(variant, variants)}", source, "--variant")
    origins = []
    for part in parts:
        spec = variants[part]
        where = f"variants.{part}"
        if not isinstance(spec, dict):
            raise ModelError("expected a table with 'set'", source, where)
        check_keys(spec, _VARIANT_KEYS, source, where)
        sets = spec.get("set", {})
        if not isinstance(sets, dict):
            raise ModelError("expected a table of key paths", source, f"{where}.set")
        for path, value in sets.items():
            origin = f"{source}: {where}.set"
            origins += [(key, f"{origin}: {path}") for key in apply_override(raw, path, value, origin)]
    return origins


def copy_tree(node):
    """A copy of TOML data (dicts, lists, scalars): what copy.deepcopy does, several times faster."""
    if isinstance(node, dict):
        return {k: copy_tree(v) for k, v in node.items()}
    if isinstance(node, list):
        return [copy_tree(v) for v in node]
    return node
