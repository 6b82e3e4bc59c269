"""Model files: TOML in, a validated :class:`Model` out.

A model file is data.  Values are numbers (SI) or strings with units
(``"2 MN/m"``) converted by pint, or the name of an entry of ``[parameters]``.
Nothing in a file is evaluated as code.  Variants (``[variants.NAME]``) and
command-line overrides (``--set``) are key-path assignments applied to the raw
file before validation, so they are checked exactly like the file itself.

The pipeline is ``load_model(path) -> Model``; everything downstream
(:mod:`railstab.assembly`) reads only the validated :class:`Model`.
"""

from __future__ import annotations

import difflib
import fnmatch
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping

from .creep import hertz_contact, kalker_coefficients, shear_modulus
import warnings

from .errors import ModelError, RailstabWarning
from .units import to_si

__all__ = [
    "Body",
    "Wheelset",
    "Connection",
    "Constraint",
    "Model",
    "load_model",
    "model_from_dict",
    "bundled_models",
    "parse_override",
    "GROUND",
    "BODY_DOFS",
    "WHEELSET_DOFS",
]

GROUND = "ground"
BODY_DOFS = ("x", "y", "yaw")
WHEELSET_DOFS = ("x", "y", "spin", "yaw")
DIRECTIONS = ("x", "y", "yaw")

_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_\-+]*$")

_TOP_KEYS = ("model", "parameters", "bodies", "wheelsets", "connections", "constraints", "variants")
_MODEL_KEYS = ("name", "speed", "description", "source", "default_variant")
_BODY_KEYS = ("name", "label", "mass", "yaw_inertia", "dofs", "description")
_WHEELSET_KEYS = (
    "name", "label", "mass", "yaw_inertia", "spin_inertia", "dofs", "rolling_radius",
    "half_contact_distance", "conicity", "creep", "gravitational_stiffness", "description",
)
_CONNECTION_KEYS = ("name", "between", "at", "stiffness", "damping", "rigid", "description")
_CONSTRAINT_KEYS = ("name", "terms", "description")
_VARIANT_KEYS = ("description", "set")
_LISTS = ("bodies", "wheelsets", "connections", "constraints")


# --------------------------------------------------------------------------- data classes
@dataclass(frozen=True)
class Body:
    """A rigid body moving in the horizontal plane.

    Attributes
    ----------
    name : str
    label : str
        Plain words used in mode labels ("side frame", "bolster").
    mass : float
        kg (used by x and y).
    yaw_inertia : float
        Moment of inertia about the vertical axis, kg m^2.
    dofs : tuple of str
        The body's degrees of freedom, in coordinate order.
    dof_labels : dict
        Labels of single degrees of freedom that differ from ``label``.
    """

    name: str
    label: str
    mass: float
    yaw_inertia: float
    dofs: tuple[str, ...]
    dof_labels: Mapping[str, str] = field(default_factory=dict)

    @property
    def is_wheelset(self) -> bool:
        return False

    def label_of(self, dof: str) -> str:
        """The label used for ``dof`` in mode labels."""
        return self.dof_labels.get(dof, self.label)

    def inertia(self, dof: str) -> float:
        """The diagonal entry of M for ``dof`` (kg or kg m^2)."""
        return self.yaw_inertia if dof == "yaw" else self.mass


@dataclass(frozen=True)
class Wheelset(Body):
    """A wheelset rolling on straight track with linear (Kalker) creep forces.

    Attributes
    ----------
    spin_inertia : float
        Moment of inertia about the axle, kg m^2.
    rolling_radius : float
        Nominal rolling radius r, m.
    half_contact_distance : float
        Lateral distance s of each contact point from the track centre line, m.
    conicity : float
        Effective conicity lambda (rolling-radius difference 2 lambda y).
    f11, f22 : float
        Longitudinal and lateral creep coefficients of one wheel, N.
    gravitational_lateral, gravitational_yaw : float
        Gravitational stiffness added to K (N/m and N m/rad); the sign is the
        user's: positive restores.
    creep_origin : str
        How f11, f22 were obtained, for reports.
    """

    spin_inertia: float = 0.0
    rolling_radius: float = 0.0
    half_contact_distance: float = 0.0
    conicity: float = 0.0
    f11: float = 0.0
    f22: float = 0.0
    gravitational_lateral: float = 0.0
    gravitational_yaw: float = 0.0
    creep_origin: str = ""

    @property
    def is_wheelset(self) -> bool:
        return True

    def inertia(self, dof: str) -> float:
        if dof == "spin":
            return self.spin_inertia
        return super().inertia(dof)


@dataclass(frozen=True)
class Connection:
    """A linear spring-damper, or rigid joint, between points of two bodies.

    The relative displacement is that of the point on the first body minus that
    of the point on the second: r = D q, with D of shape (3, n) for (x, y, yaw).

    Attributes
    ----------
    name : str
    between : (str, str)
        Body names; ``"ground"`` is fixed.
    at : ((float, float), (float, float))
        Attachment points [x, y] in each body's frame, m.
    stiffness, damping : dict
        Per direction: N/m (x, y) or N m/rad (yaw); N s/m or N m s/rad.
    rigid : tuple of str
        Directions that are constraint rows of L instead of springs.
    """

    name: str
    between: tuple[str, str]
    at: tuple[tuple[float, float], tuple[float, float]]
    stiffness: Mapping[str, float]
    damping: Mapping[str, float]
    rigid: tuple[str, ...]


@dataclass(frozen=True)
class Constraint:
    """A generic linear constraint ``sum(coefficient * coordinate) = 0``."""

    name: str
    terms: Mapping[str, float]


@dataclass
class Model:
    """A validated vehicle model.

    Attributes
    ----------
    name : str
    source : str
        The file (or bundled model) it was read from.
    variant : str or None
        The variant applied, if any.
    speed : float or None
        Default analysis speed, m/s.
    bodies : list of Body
        Bodies then wheelsets, in file order (this is the coordinate order).
    connections : list of Connection
    constraints : list of Constraint
    variants : dict
        Variant name -> description, of the file.
    parameters : dict
        Parameter name -> raw value after overrides.
    """

    name: str
    source: str
    variant: str | None
    speed: float | None
    bodies: list[Body]
    connections: list[Connection]
    constraints: list[Constraint]
    variants: dict[str, str] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    raw: dict = field(default_factory=dict, repr=False)
    #: The overrides applied at load time (``--set``), kept so that :meth:`with_overrides` adds to them.
    overrides: list = field(default_factory=list, repr=False)
    #: Every key resolved to a number -> the parameters its value went through, with their signs.
    references: dict = field(default_factory=dict, repr=False)
    #: The raw data validated (the file with the variant and overrides applied).
    data: dict = field(default_factory=dict, repr=False)

    @property
    def wheelsets(self) -> list[Wheelset]:
        return [b for b in self.bodies if b.is_wheelset]

    @property
    def coordinates(self) -> list[str]:
        """Coordinate names ``BODY.DOF`` in the order of q."""
        return [f"{b.name}.{d}" for b in self.bodies for d in b.dofs]

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)

    def with_overrides(self, overrides: Iterable[tuple[str, Any]] = (), variant: str | None = None) -> "Model":
        """A new model from this one's file with further overrides or another variant."""
        return model_from_dict(self.raw, source=self.source, variant=variant or self.variant or "none",
                               overrides=list(self.overrides) + list(overrides), _pristine=True)


# --------------------------------------------------------------------------- helpers
def _suggest(name: str, choices: Iterable[str]) -> str:
    choices = list(dict.fromkeys(choices))
    close = difflib.get_close_matches(str(name), choices, n=3, cutoff=0.5)
    if close:
        best = difflib.SequenceMatcher(None, str(name), close[0]).ratio()
        ties = [c for c in close if difflib.SequenceMatcher(None, str(name), c).ratio() >= best - 1e-9]
        return "; did you mean " + " or ".join(repr(c) for c in ties) + "?"
    if choices and len(choices) <= 12:
        return "; expected one of " + ", ".join(repr(c) for c in choices)
    return ""


def _check_keys(table: Mapping, allowed: Iterable[str], source: str, where: str) -> None:
    allowed = tuple(allowed)
    for k in table:
        if k not in allowed:
            raise ModelError(f"unknown key {k!r}{_suggest(k, allowed)}", source, where)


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


def _read(source: str | Path) -> tuple[dict, str]:
    path = Path(source)
    if path.suffix != ".toml" and not path.exists():
        names = bundled_models()
        if str(source) in names:
            text = _bundled_dir().joinpath(f"{source}.toml").read_text()
            label = f"{source} (bundled)"
            try:
                return tomllib.loads(text), label
            except tomllib.TOMLDecodeError as exc:  # pragma: no cover - bundled files are tested
                raise ModelError(f"malformed TOML: {exc}", label) from None
        raise ModelError(
            f"no such model file or bundled model{_suggest(str(source), names)}"
            + ("" if _suggest(str(source), names) else "; 'railstab models' lists the bundled ones"),
            str(source),
        )
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelError("no such file", str(source)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(f"cannot be read: {exc}", str(source)) from None
    try:
        return tomllib.loads(text), str(source)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"malformed TOML: {exc}", str(source)) from None


# --------------------------------------------------------------------------- overrides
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
    except tomllib.TOMLDecodeError:
        parsed = value
    return name, parsed


def _apply_override(raw: dict, path: str, value: Any, origin: str) -> list[str]:
    """Assign ``value`` at key path ``path`` in the raw model dict (in place).

    Returns the concrete keys assigned, in the form error messages use
    (``connections[primary-1L].stiffness.x``, ``parameters.ky``).
    """
    params = raw.setdefault("parameters", {})
    if "." not in path:
        if path in params:
            params[path] = value
            return [f"parameters.{path}"]
        hint = _suggest(path, list(params)) if params else ""
        for top in _LISTS:  # a key of the entries, e.g. "conicity" -> "wheelsets.*.conicity"
            if any(isinstance(e, dict) and path in e for e in raw.get(top, [])):
                hint = f"; did you mean {top}.*.{path}?"
                break
        raise ModelError(f"{path!r} is neither a parameter nor a key path{hint}", origin, path)
    segs = path.split(".")
    if segs[0] not in _TOP_KEYS or segs[0] == "variants":
        raise ModelError(f"unknown top-level key {segs[0]!r}{_suggest(segs[0], _TOP_KEYS[:-1])}",
                         origin, path)
    if segs[0] == "parameters" and len(segs) == 2 and segs[1] not in params:
        raise ModelError(f"no parameter {segs[1]!r}{_suggest(segs[1], params)}", origin, path)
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
                    raise ModelError(f"no entry named {seg!r} in {'.'.join(segs[:i])}{_suggest(seg, names)}",
                                     origin, path)
                if last:
                    raise ModelError("a key path must end at a key, not at a named entry", origin, path)
                new_nodes.extend((e, f"{where}[{e.get('name')}]") for e in hits)
            elif isinstance(node, dict):
                here = f"{where}.{seg}" if where else seg
                if last:
                    node[seg] = _copy_tree(value)
                    done.append(here)
                    continue
                if seg not in node:
                    if segs[0] in _LISTS and i == 0:
                        raise ModelError(f"the model has no {seg!r}", origin, path)
                    node[seg] = {}
                new_nodes.append((node[seg], here))
            else:
                raise ModelError(f"{'.'.join(segs[:i])!r} is a value, not a table", origin, path)
        nodes = new_nodes
    return done


def _apply_variant(raw: dict, variant: str, source: str) -> list[tuple[str, str]]:
    variants = raw.get("variants", {})
    if not isinstance(variants, dict):
        raise ModelError("expected a table of variants", source, "variants")
    if variant in variants:
        parts = [variant]
    elif "+" in variant and all(p in variants for p in variant.split("+")):
        parts = variant.split("+")  # composed variants: SAJ+SCX = SAJ then SCX
    else:
        raise ModelError(f"no variant {variant!r}{_suggest(variant, variants)}", source, "--variant")
    origins = []
    for part in parts:
        spec = variants[part]
        where = f"variants.{part}"
        if not isinstance(spec, dict):
            raise ModelError("expected a table with 'set'", source, where)
        _check_keys(spec, _VARIANT_KEYS, source, where)
        sets = spec.get("set", {})
        if not isinstance(sets, dict):
            raise ModelError("expected a table of key paths", source, f"{where}.set")
        for path, value in sets.items():
            origin = f"{source}: {where}.set"
            origins += [(key, f"{origin}: {path}") for key in _apply_override(raw, path, value, origin)]
    return origins


# --------------------------------------------------------------------------- validation
class _Resolver:
    """Turns raw values into SI floats, following parameter names (with cycle detection).

    It remembers, for every key it resolved, the parameters the value went through and
    the sign each one enters with (``"-name"``): ``references[key] = [(name, sign), ...]``.
    Design studies use this to know which fields a parameter sets (:mod:`railstab.parametric`).
    """

    def __init__(self, params: Mapping[str, Any], source: str):
        self.params = dict(params)
        self.source = source
        self.references: dict[str, list[tuple[str, float]]] = {}

    def __call__(self, value: Any, dimension: str, key: str, _chain: tuple[str, ...] = (),
                 _sign: float = 1.0, _field: str | None = None) -> float:
        field_key = key if _field is None else _field
        if _field is None:
            self.references[field_key] = []
        if isinstance(value, str) and value.strip().startswith("-") and value.strip()[1:].strip() in self.params:
            # "-s1": minus a parameter
            return -self(value.strip()[1:].strip(), dimension, key, _chain, -_sign, field_key)
        if isinstance(value, str) and value.strip() in self.params:
            name = value.strip()
            if name in _chain:
                cycle = " -> ".join(_chain + (name,))
                raise ModelError(f"parameter refers to itself ({cycle})", self.source, f"parameters.{_chain[0]}")
            self.references[field_key].append((name, _sign))
            return self(self.params[name], dimension, f"parameters.{name}", _chain + (name,), _sign, field_key)
        if isinstance(value, str):
            try:
                return to_si(value, dimension, source=self.source, key=key)
            except ModelError as exc:
                close = difflib.get_close_matches(value.strip().lstrip("-"), list(self.params), n=1, cutoff=0.6)
                if close and not any(c.isdigit() for c in value):
                    raise ModelError(f"{exc.message}; no parameter is named {value.strip()!r} either; "
                                     f"did you mean {close[0]!r}?", self.source, key) from None
                raise
        return to_si(value, dimension, source=self.source, key=key)


def _table(value, source, key) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ModelError(f"expected a table, got {value!r}", source, key)
    return value


def _name(entry: Mapping, source: str, where: str) -> str:
    name = entry.get("name")
    if not isinstance(name, str) or not name:
        raise ModelError("every entry needs a 'name' (a non-empty string)", source, where)
    if not _NAME_RE.match(name):
        raise ModelError(f"name {name!r} may use letters, digits, '_', '-' and '+' only", source, where)
    return name


def _positive(res, value, dim, source, key, what) -> float:
    if value is None:
        raise ModelError(f"missing: {what} is needed", source, key)
    v = res(value, dim, key)
    if not v > 0:
        raise ModelError(f"{what} must be positive, got {v:g}", source, key)
    return v


def _dofs(entry, allowed, source, where) -> tuple[str, ...]:
    dofs = entry.get("dofs", list(allowed))
    if not isinstance(dofs, list) or not all(isinstance(d, str) for d in dofs):
        raise ModelError(f"expected a list of degrees of freedom from {list(allowed)}", source, f"{where}.dofs")
    for d in dofs:
        if d not in allowed:
            raise ModelError(f"unknown degree of freedom {d!r}{_suggest(d, allowed)}", source, f"{where}.dofs")
    if len(set(dofs)) != len(dofs):
        raise ModelError("a degree of freedom is listed twice", source, f"{where}.dofs")
    return tuple(d for d in allowed if d in dofs)  # canonical order x, y, spin, yaw


def _body(entry, res, source, where) -> Body:
    _check_keys(entry, _BODY_KEYS, source, where)
    name = _name(entry, source, where)
    dofs = _dofs(entry, BODY_DOFS, source, where)
    mass = _positive(res, entry.get("mass"), "mass", source, f"{where}.mass", "the mass") \
        if ("x" in dofs or "y" in dofs) else float(res(entry.get("mass", 0.0), "mass", f"{where}.mass"))
    yaw = _positive(res, entry.get("yaw_inertia"), "inertia", source, f"{where}.yaw_inertia", "the yaw inertia") \
        if "yaw" in dofs else float(res(entry.get("yaw_inertia", 0.0), "inertia", f"{where}.yaw_inertia"))
    label, dof_labels = _labels(entry, re.sub(r"[\d_\-+]+$", "", name) or name, dofs, source, where)
    return Body(name=name, label=label, mass=mass, yaw_inertia=yaw, dofs=dofs, dof_labels=dof_labels)


def _labels(entry, default: str, dofs, source, where):
    """``label`` is a string, or a table of labels per degree of freedom (e.g. the
    body-with-bolster of the paper: x, y "carbody", yaw "bolster")."""
    label = entry.get("label", default)
    if isinstance(label, str):
        return label, {}
    if isinstance(label, dict):
        for d, v in label.items():
            if d not in dofs:
                raise ModelError(f"unknown degree of freedom {d!r}{_suggest(d, dofs)}", source, f"{where}.label")
            if not isinstance(v, str):
                raise ModelError("expected a string", source, f"{where}.label.{d}")
        return default, dict(label)
    raise ModelError("expected a string or a table of strings per degree of freedom", source, f"{where}.label")


def _creep(creep, res, source, where) -> tuple[float, float, str]:
    key = f"{where}.creep"
    if not isinstance(creep, dict) or not creep:
        raise ModelError("expected a table: {f11, f22}, {G, a, b, poisson}, {G, ab, c11, c22} or {hertz = {...}}",
                         source, key)
    keys = set(creep)
    forms = {
        "direct": {"f11", "f22"},
        "table": {"G", "a", "b", "poisson"},
        "given": {"G", "ab", "c11", "c22"},
    }
    for form, need in forms.items():
        if keys == need:
            break
    else:
        if "hertz" in keys and keys <= {"hertz", "c11", "c22"}:
            form = "hertz"
        else:
            allowed = sorted(set().union(*forms.values()) | {"hertz"})
            for k in keys:
                if k not in allowed:
                    raise ModelError(f"unknown key {k!r}{_suggest(k, allowed)}", source, f"{key}.{k}")
            raise ModelError(
                f"incomplete creep coefficients {sorted(keys)}: give f11 and f22; or G, a, b and poisson; "
                "or G, ab, c11 and c22; or hertz = {normal_load, wheel_radius, rail_crown_radius, E, poisson}",
                source, key)
    if form == "direct":
        f11 = _positive(res, creep["f11"], "force", source, f"{key}.f11", "f11")
        f22 = _positive(res, creep["f22"], "force", source, f"{key}.f22", "f22")
        return f11, f22, "given"
    if form == "given":
        g = _positive(res, creep["G"], "pressure", source, f"{key}.G", "G")
        ab = _positive(res, creep["ab"], "area", source, f"{key}.ab", "ab")
        c11 = _positive(res, creep["c11"], "dimensionless", source, f"{key}.c11", "c11")
        c22 = _positive(res, creep["c22"], "dimensionless", source, f"{key}.c22", "c22")
        return g * ab * c11, g * ab * c22, f"G*ab*C with C11={c11:.4g}, C22={c22:.4g}"
    if form == "table":
        g = _positive(res, creep["G"], "pressure", source, f"{key}.G", "G")
        a = _positive(res, creep["a"], "length", source, f"{key}.a", "a")
        b = _positive(res, creep["b"], "length", source, f"{key}.b", "b")
        nu = res(creep["poisson"], "dimensionless", f"{key}.poisson")
        try:
            c11, c22 = kalker_coefficients(a / b, nu)
        except ValueError as exc:
            raise ModelError(str(exc), source, key) from None
        return g * a * b * c11, g * a * b * c22, f"Kalker's table, a/b={a / b:.4g}: C11={c11:.4g}, C22={c22:.4g}"
    # hertz
    h = creep["hertz"]
    hk = f"{key}.hertz"
    if not isinstance(h, dict):
        raise ModelError("expected a table {normal_load, wheel_radius, rail_crown_radius, E, poisson}", source, hk)
    allowed = ("normal_load", "wheel_radius", "rail_crown_radius", "E", "poisson", "wheel_transverse_radius")
    _check_keys(h, allowed, source, hk)
    for k in allowed[:5]:
        if k not in h:
            raise ModelError(f"missing key {k!r}", source, hk)
    load = _positive(res, h["normal_load"], "force", source, f"{hk}.normal_load", "the normal load")
    rw = _positive(res, h["wheel_radius"], "length", source, f"{hk}.wheel_radius", "the wheel radius")
    rr = _positive(res, h["rail_crown_radius"], "length", source, f"{hk}.rail_crown_radius", "the crown radius")
    e = _positive(res, h["E"], "pressure", source, f"{hk}.E", "E")
    nu = res(h["poisson"], "dimensionless", f"{hk}.poisson")
    if not 0 <= nu < 0.5:
        raise ModelError(f"poisson must be within 0 to 0.5, got {nu:g}", source, f"{hk}.poisson")
    rt = res(h.get("wheel_transverse_radius", math.inf), "length", f"{hk}.wheel_transverse_radius") \
        if "wheel_transverse_radius" in h else math.inf
    try:
        contact = hertz_contact(load, rw, rr, e, nu, rt)
    except ValueError as exc:
        raise ModelError(str(exc), source, hk) from None
    g = shear_modulus(e, nu)
    ab = contact.a * contact.b
    if "c11" in creep or "c22" in creep:
        if not {"c11", "c22"} <= keys:
            raise ModelError("give both c11 and c22, or neither", source, key)
        c11 = _positive(res, creep["c11"], "dimensionless", source, f"{key}.c11", "c11")
        c22 = _positive(res, creep["c22"], "dimensionless", source, f"{key}.c22", "c22")
        how = "given"
    else:
        try:
            c11, c22 = kalker_coefficients(contact.a / contact.b, nu)
        except ValueError as exc:
            raise ModelError(str(exc), source, hk) from None
        how = "Kalker's table"
    origin = (f"Hertz a={contact.a * 1e3:.3f} mm, b={contact.b * 1e3:.3f} mm, G={g:.4g} Pa; "
              f"{how} C11={c11:.4g}, C22={c22:.4g}")
    return g * ab * c11, g * ab * c22, origin


def _wheelset(entry, res, source, where) -> Wheelset:
    _check_keys(entry, _WHEELSET_KEYS, source, where)
    name = _name(entry, source, where)
    dofs = _dofs(entry, WHEELSET_DOFS, source, where)
    mass = _positive(res, entry.get("mass"), "mass", source, f"{where}.mass", "the mass") \
        if ("x" in dofs or "y" in dofs) else res(entry.get("mass", 0.0), "mass", f"{where}.mass")
    yaw = _positive(res, entry.get("yaw_inertia"), "inertia", source, f"{where}.yaw_inertia", "the yaw inertia") \
        if "yaw" in dofs else res(entry.get("yaw_inertia", 0.0), "inertia", f"{where}.yaw_inertia")
    spin = _positive(res, entry.get("spin_inertia"), "inertia", source, f"{where}.spin_inertia",
                     "the spin inertia") if "spin" in dofs else \
        res(entry.get("spin_inertia", 0.0), "inertia", f"{where}.spin_inertia")
    r = _positive(res, entry.get("rolling_radius"), "length", source, f"{where}.rolling_radius", "the rolling radius")
    s = _positive(res, entry.get("half_contact_distance"), "length", source, f"{where}.half_contact_distance",
                  "the half contact distance")
    if entry.get("conicity") is None:
        raise ModelError("missing: the conicity is needed", source, f"{where}.conicity")
    lam = res(entry["conicity"], "dimensionless", f"{where}.conicity")
    if lam < 0:
        raise ModelError(f"the conicity must not be negative, got {lam:g}", source, f"{where}.conicity")
    if "creep" not in entry:
        raise ModelError("missing: creep coefficients are needed", source, f"{where}.creep")
    f11, f22, origin = _creep(entry["creep"], res, source, where)
    grav = _table(entry.get("gravitational_stiffness"), source, f"{where}.gravitational_stiffness")
    _check_keys(grav, ("lateral", "yaw"), source, f"{where}.gravitational_stiffness")
    g_lat = res(grav.get("lateral", 0.0), "stiffness", f"{where}.gravitational_stiffness.lateral")
    g_yaw = res(grav.get("yaw", 0.0), "angular_stiffness", f"{where}.gravitational_stiffness.yaw")
    label, dof_labels = _labels(entry, "wheelset", dofs, source, where)
    return Wheelset(name=name, label=label, mass=mass, yaw_inertia=yaw, dofs=dofs, dof_labels=dof_labels,
                    spin_inertia=spin,
                    rolling_radius=r, half_contact_distance=s, conicity=lam, f11=f11, f22=f22,
                    gravitational_lateral=g_lat, gravitational_yaw=g_yaw, creep_origin=origin)


def _point(value, res, source, key) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ModelError(f"expected a point [x, y] of two numbers (m), got {value!r}", source, key)
    return (res(value[0], "length", f"{key}[0]"), res(value[1], "length", f"{key}[1]"))


def _connection(entry, res, bodies: Mapping[str, Body], source, where) -> Connection:
    _check_keys(entry, _CONNECTION_KEYS, source, where)
    name = _name(entry, source, where)
    between = entry.get("between")
    if not isinstance(between, list) or len(between) != 2 or not all(isinstance(b, str) for b in between):
        raise ModelError(f"expected two body names, got {between!r}", source, f"{where}.between")
    known = list(bodies) + [GROUND]
    for b in between:
        if b not in known:
            raise ModelError(f"unknown body {b!r}{_suggest(b, known)}", source, f"{where}.between")
    if between[0] == between[1]:
        raise ModelError(f"connects {between[0]!r} to itself", source, f"{where}.between")
    at = entry.get("at", [[0.0, 0.0], [0.0, 0.0]])
    if not isinstance(at, list) or len(at) != 2:
        raise ModelError(f"expected two points [[x1, y1], [x2, y2]] (m), got {at!r}", source, f"{where}.at")
    pts = (_point(at[0], res, source, f"{where}.at[0]"), _point(at[1], res, source, f"{where}.at[1]"))
    k_raw = _table(entry.get("stiffness"), source, f"{where}.stiffness")
    c_raw = _table(entry.get("damping"), source, f"{where}.damping")
    _check_keys(k_raw, DIRECTIONS, source, f"{where}.stiffness")
    _check_keys(c_raw, DIRECTIONS, source, f"{where}.damping")
    stiff = {d: res(v, "angular_stiffness" if d == "yaw" else "stiffness", f"{where}.stiffness.{d}")
             for d, v in k_raw.items()}
    damp = {d: res(v, "angular_damping" if d == "yaw" else "damping", f"{where}.damping.{d}")
            for d, v in c_raw.items()}
    for table, what in ((stiff, "stiffness"), (damp, "damping")):
        for d, v in table.items():
            if v < 0:
                raise ModelError(f"a {what} must not be negative, got {v:g}", source, f"{where}.{what}.{d}")
    rigid = entry.get("rigid", [])
    if not isinstance(rigid, list) or not all(isinstance(d, str) for d in rigid):
        raise ModelError(f"expected a list of directions from {list(DIRECTIONS)}", source, f"{where}.rigid")
    for d in rigid:
        if d not in DIRECTIONS:
            raise ModelError(f"unknown direction {d!r}{_suggest(d, DIRECTIONS)}", source, f"{where}.rigid")
    if len(set(rigid)) != len(rigid):
        raise ModelError("a direction is listed twice", source, f"{where}.rigid")
    # a rigid direction must involve a degree of freedom of one of the two bodies
    for d in rigid:
        involved = False
        for bname, (px, py) in zip(between, pts):
            if bname == GROUND:
                continue
            dofs = bodies[bname].dofs
            if d == "x":
                involved |= "x" in dofs or ("yaw" in dofs and py != 0.0)
            elif d == "y":
                involved |= "y" in dofs or ("yaw" in dofs and px != 0.0)
            else:
                involved |= "yaw" in dofs
        if not involved:
            raise ModelError(f"rigid direction {d!r} names no degree of freedom of {between[0]!r} or "
                             f"{between[1]!r}", source, f"{where}.rigid")
    return Connection(name=name, between=(between[0], between[1]), at=pts, stiffness=stiff, damping=damp,
                      rigid=tuple(d for d in DIRECTIONS if d in rigid))


def _constraint(entry, res, coords: list[str], source, where) -> Constraint:
    _check_keys(entry, _CONSTRAINT_KEYS, source, where)
    name = _name(entry, source, where)
    terms = entry.get("terms")
    if not isinstance(terms, dict) or not terms:
        raise ModelError('expected a table of coefficients, e.g. { "ws1.x" = 1.0, "frame.x" = -1.0 }',
                         source, f"{where}.terms")
    out = {}
    for c, v in terms.items():
        if c not in coords:
            raise ModelError(f"unknown coordinate {c!r}{_suggest(c, coords)}", source, f"{where}.terms")
        out[c] = res(v, "dimensionless", f"{where}.terms.{c}")
    if all(v == 0 for v in out.values()):
        raise ModelError("all coefficients are zero", source, f"{where}.terms")
    return Constraint(name=name, terms=out)


def model_from_dict(raw: Mapping, source: str = "<model>", variant: str | None = None,
                    overrides: Iterable[tuple[str, Any]] = (), _pristine: bool = False) -> Model:
    """Validate a raw model (as read from TOML) and return a :class:`Model`.

    Parameters
    ----------
    raw : mapping
        The TOML document as a dict.
    source : str
        Name used in error messages.
    variant : str, optional
        A variant of ``[variants]`` to apply (``"A+B"`` applies A then B).
    overrides : iterable of (str, value)
        Key-path or parameter assignments applied after the variant.

    Raises
    ------
    ModelError
        With the file, the key and what was expected.
    """
    # the file as read is kept in the model (for with_overrides); a model's own raw is never
    # changed, so rebuilding from it needs no second copy
    original = raw if _pristine else _copy_tree(dict(raw))
    data = _copy_tree(dict(raw))
    _check_keys(data, _TOP_KEYS, source, "")
    for k in _LISTS:
        if k in data and (not isinstance(data[k], list) or not all(isinstance(e, dict) for e in data[k])):
            raise ModelError(f"expected an array of tables [[{k}]]", source, k)
    for k in ("model", "parameters", "variants"):
        if k in data and not isinstance(data[k], dict):
            raise ModelError("expected a table", source, k)
    if variant is None:
        dv = data.get("model", {}).get("default_variant")
        if dv is not None and not isinstance(dv, str):
            raise ModelError("expected the name of a variant", source, "model.default_variant")
        variant = dv
    origins: list[tuple[str, str]] = []   # (key assigned, who assigned it), for error messages
    if variant and variant.lower() != "none":
        origins += _apply_variant(data, variant, source)
    elif variant:
        variant = None
    for path, value in overrides:
        origins += [(key, f"--set {path}") for key in _apply_override(data, path, value, "--set")]
    try:
        model = _validate(data, original, source, variant, origins)
        model.overrides = list(overrides)
        return model
    except ModelError as exc:
        if exc.key and exc.source == source:
            for key, origin in reversed(origins):
                if exc.key == key or exc.key.startswith((key + ".", key + "[")):
                    raise ModelError(exc.message, f"{origin} (in {source})", exc.key) from None
        raise


def _validate(data: dict, original: dict, source: str, variant: str | None, origins) -> Model:
    """Validation proper of a raw model with its variant and overrides applied."""

    meta = data.get("model", {})
    _check_keys(meta, _MODEL_KEYS, source, "model")
    params = data.get("parameters", {})
    for k in params:
        if not _NAME_RE.match(k):
            raise ModelError(f"parameter name {k!r} may use letters, digits, '_', '-' and '+' only",
                             source, f"parameters.{k}")
    res = _Resolver(params, source)
    # resolve each parameter once so that cycles and bad values are reported even if unused
    for k in params:
        _cycle_check(params, k, source)

    bodies: list[Body] = []
    for i, e in enumerate(data.get("bodies", [])):
        bodies.append(_body(e, res, source, f"bodies[{e.get('name', i)}]"))
    for i, e in enumerate(data.get("wheelsets", [])):
        bodies.append(_wheelset(e, res, source, f"wheelsets[{e.get('name', i)}]"))
    if not bodies:
        raise ModelError("the model has no bodies and no wheelsets", source, "bodies")
    names = [b.name for b in bodies]
    for n in names:
        if n == GROUND:
            raise ModelError("'ground' is the fixed body and cannot be defined", source, "bodies")
        if names.count(n) > 1:
            raise ModelError(f"two bodies are named {n!r}", source, "bodies")
    if not any(b.dofs for b in bodies):
        raise ModelError("the model has no degrees of freedom", source, "bodies")
    by_name = {b.name: b for b in bodies}
    connections = [_connection(e, res, by_name, source, f"connections[{e.get('name', i)}]")
                   for i, e in enumerate(data.get("connections", []))]
    cnames = [c.name for c in connections]
    for n in cnames:
        if cnames.count(n) > 1:
            raise ModelError(f"two connections are named {n!r}", source, "connections")
    coords = [f"{b.name}.{d}" for b in bodies for d in b.dofs]
    constraints = [_constraint(e, res, coords, source, f"constraints[{e.get('name', i)}]")
                   for i, e in enumerate(data.get("constraints", []))]
    linked = {b for c in connections for b in c.between}
    linked |= {t.split(".")[0] for c in constraints for t in c.terms}
    for b in bodies:
        if b.dofs and b.name not in linked and not b.is_wheelset:
            warnings.warn(f"{source}: body {b.name!r} is connected to nothing: its motion is free "
                          "(zero eigenvalues)", RailstabWarning, stacklevel=3)
    speed = None
    if meta.get("speed") is not None:
        speed = res(meta["speed"], "speed", "model.speed")
        if not speed > 0:
            raise ModelError(f"the speed must be positive, got {speed:g} m/s", source, "model.speed")
    name = meta.get("name", Path(source).stem)
    variants = {k: str(v.get("description", "")) if isinstance(v, dict) else ""
                for k, v in data.get("variants", {}).items()}
    return Model(name=str(name), source=source, variant=variant, speed=speed, bodies=bodies,
                 connections=connections, constraints=constraints, variants=variants,
                 parameters=dict(params), description=str(meta.get("description", "")), raw=original,
                 references=res.references, data=data)


def _copy_tree(node):
    """A copy of TOML data (dicts, lists, scalars): what copy.deepcopy does, several times faster."""
    if isinstance(node, dict):
        return {k: _copy_tree(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_copy_tree(v) for v in node]
    return node


def _cycle_check(params: Mapping[str, Any], start: str, source: str) -> None:
    chain = [start]
    v = params[start]
    while isinstance(v, str) and v.strip() in params:
        nxt = v.strip()
        if nxt in chain:
            raise ModelError(f"parameter refers to itself ({' -> '.join(chain + [nxt])})", source,
                             f"parameters.{start}")
        chain.append(nxt)
        v = params[nxt]


def load_model(source: str | Path, variant: str | None = None,
               overrides: Iterable[tuple[str, Any]] = ()) -> Model:
    """Read and validate a model file or bundled model.

    Parameters
    ----------
    source : str or path
        A TOML file, or the name of a bundled model (see :func:`bundled_models`).
    variant : str, optional
        A variant of the file's ``[variants]``.
    overrides : iterable of (str, value), optional
        ``(name, value)`` pairs: a parameter name or a key path such as
        ``"connections.primary-*.stiffness.x"``, values as in the file.

    Returns
    -------
    Model

    Examples
    --------
    >>> from railstab import load_model
    >>> m = load_model("wheelset")
    >>> m.coordinates[:2]
    ['ws.x', 'ws.y']
    """
    raw, label = _read(source)
    return model_from_dict(raw, source=label, variant=variant, overrides=list(overrides))
