"""Quantities with units: strings such as ``"100 km/h"`` converted to SI with a dimension check.

A quantity is read by a strict grammar: one number (digits, an optional decimal point and an
optional exponent), then a unit expression of symbols joined by ``*``, ``/`` or a space, each
with an optional small integer power (``^2``, ``**2``).  Anything else is refused with what
was read, never reinterpreted: digit grouping (``"3 646 000 N/m"``), decimal commas
(``"1022,5 kg"``) and powers of numbers (``"9**9**9 kg"``) are errors.  The common units of
vehicle dynamics (SI with prefixes, tonnes, tonne-force, hours, km/h, ...) are known here;
a symbol outside that table is looked up in pint (imported then, and only then).
"""

from __future__ import annotations

import math
import re
from functools import lru_cache

from .errors import ModelError

__all__ = ["DIMENSIONS", "to_si", "parse_quantity", "parse_value", "parse_number", "parse_request_value",
           "parse_speed", "parse_range", "describe", "dimension_words", "csv_number", "UNITS", "MIN_SPEED", "MAX_SPEED"]

# name -> (dimensionality as {base: exponent}, SI unit shown in messages)
DIMENSIONS: dict[str, tuple[dict[str, int], str]] = {
    "dimensionless": ({}, "1"),
    "length": ({"[length]": 1}, "m"),
    "area": ({"[length]": 2}, "m^2"),
    "mass": ({"[mass]": 1}, "kg"),
    "inertia": ({"[mass]": 1, "[length]": 2}, "kg*m^2"),
    "force": ({"[mass]": 1, "[length]": 1, "[time]": -2}, "N"),
    "pressure": ({"[mass]": 1, "[length]": -1, "[time]": -2}, "Pa"),
    "speed": ({"[length]": 1, "[time]": -1}, "m/s"),
    "acceleration": ({"[length]": 1, "[time]": -2}, "m/s^2"),
    "time": ({"[time]": 1}, "s"),
    "rate": ({"[time]": -1}, "rad/s"),
    "stiffness": ({"[mass]": 1, "[time]": -2}, "N/m"),
    "angular_stiffness": ({"[mass]": 1, "[length]": 2, "[time]": -2}, "N*m/rad"),
    "damping": ({"[mass]": 1, "[time]": -1}, "N*s/m"),
    "angular_damping": ({"[mass]": 1, "[length]": 2, "[time]": -1}, "N*m*s/rad"),
    # after the dimensions of the same dimensionality, so that messages name those
    "moment": ({"[mass]": 1, "[length]": 2, "[time]": -2}, "N*m"),
    "angle": ({}, "rad"),
    "slowness": ({"[time]": 1, "[length]": -1}, "s/m"),
}

_L, _M, _T = "[length]", "[mass]", "[time]"
#: Units read without pint: symbol -> (factor to SI, dimensionality).  SI prefixes apply to the
#: symbols of :data:`_PREFIXED`; the gram's prefixes to ``g``.
UNITS: dict[str, tuple[float, dict[str, int]]] = {
    "m": (1.0, {_L: 1}), "g": (1e-3, {_M: 1}), "s": (1.0, {_T: 1}), "N": (1.0, {_M: 1, _L: 1, _T: -2}),
    "Pa": (1.0, {_M: 1, _L: -1, _T: -2}), "J": (1.0, {_M: 1, _L: 2, _T: -2}), "W": (1.0, {_M: 1, _L: 2, _T: -3}),
    "Hz": (1.0, {_T: -1}), "rad": (1.0, {}), "deg": (math.pi / 180.0, {}), "t": (1e3, {_M: 1}),
    "tonne": (1e3, {_M: 1}), "tf": (9806.65, {_M: 1, _L: 1, _T: -2}), "kgf": (9.80665, {_M: 1, _L: 1, _T: -2}),
    "h": (3600.0, {_T: 1}), "hr": (3600.0, {_T: 1}), "min": (60.0, {_T: 1}), "bar": (1e5, {_M: 1, _L: -1, _T: -2}),
    "kph": (1 / 3.6, {_L: 1, _T: -1}), "mph": (0.44704, {_L: 1, _T: -1}), "inch": (0.0254, {_L: 1}),
    "ft": (0.3048, {_L: 1}), "lb": (0.45359237, {_M: 1}), "percent": (0.01, {}), "%": (0.01, {}),
}
_PREFIXES = {"p": 1e-12, "n": 1e-9, "u": 1e-6, "µ": 1e-6, "m": 1e-3, "c": 1e-2, "d": 1e-1, "k": 1e3, "M": 1e6,
             "G": 1e9, "T": 1e12}
_PREFIXED = ("m", "g", "s", "N", "Pa", "J", "W", "Hz", "rad")
#: Largest power a unit may be raised to.
MAX_POWER = 4

#: ASCII digits only: other scripts' digits ("١٢٣", full-width "１２３") are refused, not read as 123.
_NUMBER = re.compile(r"[ \t]*([+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)")
_FACTOR = re.compile(r"([A-Za-zµ%]+)(?:(?:\^|\*\*)([+-]?[0-9]+))?")
#: Slowest and fastest speeds an analysis takes, m/s.
MIN_SPEED, MAX_SPEED = 1e-6, 1e5


def _unit(symbol: str):
    if symbol in UNITS:
        return UNITS[symbol]
    for prefix, scale in _PREFIXES.items():
        rest = symbol[len(prefix):]
        if symbol.startswith(prefix) and rest in _PREFIXED:
            f, dims = UNITS[rest]
            return f * scale, dims
    return None


def _grammar(text: str):
    """(magnitude, [(symbol, power)]) of a quantity written by the strict grammar; ValueError else."""
    m = _NUMBER.match(text)
    if not m:
        raise ValueError("expected a number first")
    digits = m.group(1).lstrip("+-")
    if len(digits) > 1 and digits[0] == "0" and digits[1].isdigit():
        raise ValueError(f"a leading zero in {m.group(1)!r}: write {m.group(1).lstrip('+-').lstrip('0') or '0'} "
                         "or use a decimal point (0.22), nothing is read as octal or grouped")
    value = float(m.group(1))
    mantissa = re.split("[eE]", m.group(1))[0]
    if value == 0.0 and re.search("[1-9]", mantissa):
        raise ValueError(f"{m.group(1)} is too small for floating point (it would be read as 0)")
    rest = text[m.end():].strip()
    factors: list[tuple[str, int]] = []
    sign = 1
    while rest:
        f = _FACTOR.match(rest)
        if not f:
            hint = ""
            if re.match(r"[\d,._']", rest):
                hint = "; write one number: no digit grouping and a decimal point, not a comma (e.g. 3646000 or 3.646e6)"
            raise ValueError(f"cannot read {rest!r} after the number {m.group(1)}{hint}")
        power = int(f.group(2)) if f.group(2) else 1
        if abs(power) > MAX_POWER:
            raise ValueError(f"a unit power of {power} (at most {MAX_POWER})")
        factors.append((f.group(1), sign * power))
        rest = rest[f.end():].lstrip()
        if not rest:
            break
        op = rest[0]
        if op == "*" and not rest.startswith("**"):
            sign, rest = 1, rest[1:].lstrip()
        elif op == "/":
            sign, rest = -1, rest[1:].lstrip()
        elif _FACTOR.match(rest):
            sign = 1                                  # "N m": a product
        else:
            raise ValueError(f"cannot read {rest!r} in the unit")
        if not rest:
            raise ValueError("a unit expression ends with an operator")
    return value, factors


@lru_cache(maxsize=1)
def _registry():
    import sys

    hidden = "dask" not in sys.modules
    if hidden:           # pint looks for dask when it is installed (0.1 s): railstab needs none of it
        sys.modules["dask"] = None
    try:
        import pint
    finally:
        if hidden:
            sys.modules.pop("dask", None)
    try:  # pint's own cache of its parsed definitions (user cache folder) saves about 0.3 s a run
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # noqa: BLE001 - no writable cache folder: parse the definitions every time
        return pint.UnitRegistry()


def _pint_unit(symbol: str):
    import pint

    try:
        q = _registry().Quantity(1.0, symbol).to_base_units()
    except (pint.errors.PintError, AttributeError, TypeError, ValueError):
        return None
    return float(q.magnitude), {str(k): int(v) for k, v in q.dimensionality.items()}


def parse_quantity(text: str) -> tuple[float, tuple[tuple[str, int], ...]]:
    """Parse ``text`` by the strict grammar of this module; return (SI magnitude, dimensionality).

    Raises
    ------
    ValueError
        If the text is not one number followed by a known unit expression.
    """
    value, dims = parse_value(text)
    return value, (dims or ())


@lru_cache(maxsize=4096)
def parse_value(text: str) -> tuple[float, tuple[tuple[str, int], ...] | None]:
    """Parse ``text`` by the strict grammar of this module: (SI magnitude, dimensionality), the
    dimensionality None for a bare number (taken as SI wherever it is used).

    Raises
    ------
    ValueError
        If the text is not one finite number, optionally followed by a known unit expression.
    """
    value, factors = _grammar(text)
    if not math.isfinite(value):
        raise ValueError("a number too large")
    if not factors:
        return value, None
    dims: dict[str, int] = {}
    for symbol, power in factors:
        unit = _unit(symbol) or _pint_unit(symbol)
        if unit is None:
            raise ValueError(f"unknown unit {symbol!r}")
        factor, d = unit
        value *= factor ** power
        for k, e in d.items():
            dims[k] = dims.get(k, 0) + e * power
    if not math.isfinite(value):
        raise ValueError("a number too large")
    if value == 0.0 and re.search("[1-9]", re.split("[eE]", text.strip())[0].split()[0] if text.strip() else ""):
        raise ValueError(f"{text.strip()!r} is too small for floating point in SI units (it would be read as 0)")
    return float(value), tuple(sorted((k, v) for k, v in dims.items() if v))


def describe(dimension: str) -> str:
    """``dimension`` (a key of :data:`DIMENSIONS`) in words with its SI unit: "an angular stiffness (N*m/rad)"."""
    if dimension == "dimensionless":
        return "a number (dimensionless)"
    words = dimension.replace("_", " ")
    return f"{'an' if words[0] in 'aeiou' else 'a'} {words} ({DIMENSIONS[dimension][1]})"


def _dimension_name(dims: dict) -> str:
    for name, (d, unit) in DIMENSIONS.items():
        if d == dims:
            return describe(name)
    parts = [f"{k.strip('[]')}^{v}" if v != 1 else k.strip("[]") for k, v in sorted(dims.items())]
    return "of dimension " + " ".join(parts)


def to_si(value, dimension: str, *, source: str | None = None, key: str | None = None) -> float:
    """Convert a model value to a float in SI units.

    Parameters
    ----------
    value : int, float or str
        A number (taken as SI) or a string with units such as ``"2 MN/m"``.
    dimension : str
        One of :data:`DIMENSIONS` (``"stiffness"``, ``"mass"``, ...).
    source, key : str, optional
        Where the value came from, for the error message.

    Returns
    -------
    float
        The value in SI units (radians count as 1).

    Raises
    ------
    ModelError
        If the value is not a finite number of the expected dimension.
    """
    expected, unit = DIMENSIONS[dimension]
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ModelError(f"expected {describe(dimension)}, got {value!r}", source, key)
    if isinstance(value, str):
        try:
            mag, dims = parse_value(value.strip())
        except ValueError as exc:
            raise ModelError(f"expected {describe(dimension)}, got {value!r} ({exc})", source, key) from None
        if dims is not None and dict(dims) != expected:    # a bare number is SI
            raise ModelError(f"expected {describe(dimension)}, got {value!r}, {_dimension_name(dict(dims))}",
                             source, key)
        value = mag
    try:
        value = float(value)
    except OverflowError:
        raise ModelError(f"expected a finite {dimension.replace('_', ' ')}, got a number too large", source,
                         key) from None
    if not math.isfinite(value):
        raise ModelError(f"expected a finite {dimension.replace('_', ' ')}, got {value!r}", source, key)
    return value


def parse_number(value, what: str, dimension: str | None = None) -> float:
    """A request's number: a float, or a string by the strict grammar (converted to SI; with
    ``dimension``, checked to have it).

    Raises
    ------
    RequestError
        Naming ``what`` (the option or argument) and what was expected.
    """
    return parse_request_value(value, what, dimension)[0]


def parse_request_value(value, what: str, dimension: str | None = None):
    """(SI magnitude, dimensionality or None for a bare number) of a request's number
    (:func:`parse_number`), so that callers can check that two ends of a range agree.

    Raises
    ------
    RequestError
        Naming ``what`` (the option or argument) and what was expected.
    """
    from .errors import RequestError

    if isinstance(value, str):
        if dimension:
            try:
                v = to_si(value.strip(), dimension)
            except ModelError as exc:
                raise RequestError(f"{what}: {exc.message}") from None
            return v, (None if parse_value(value.strip())[1] is None else DIMENSIONS[dimension][0])
        try:
            return parse_value(value.strip())
        except ValueError as exc:
            raise RequestError(f"{what}: expected a number (SI) or a number with units, got {value!r} "
                               f"({exc})") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        raise RequestError(f"{what}: expected a number, got {value!r}")
    try:
        return float(value), None
    except (OverflowError, TypeError, ValueError):
        raise RequestError(f"{what}: expected a finite number, got one too large or not a real number") from None


def csv_number(cell: str) -> float:
    """A number in a data file's cell: one number by the strict grammar, no unit (SI).

    Raises
    ------
    ValueError
        For anything else (digit grouping, other scripts' digits, nan, a unit).
    """
    value, dims = parse_value(cell.strip())
    if dims is not None:
        raise ValueError(f"a unit in {cell.strip()!r}: the file's numbers are SI")
    return value


#: The SI unit of a key path's last keys (for the axes of plots over key paths).
KEY_UNITS = {"mass": "kg", "yaw_inertia": "kg*m^2", "roll_inertia": "kg*m^2", "pitch_inertia": "kg*m^2",
             "spin_inertia": "kg*m^2", "rolling_radius": "m", "half_contact_distance": "m", "conicity": "1",
             "friction": "1", "normal_load": "N", "f11": "N", "f22": "N", "clearance": "m", "position": "m"}


def si_unit(value) -> str | None:
    """The SI unit of a written value ("1823 kN/m" -> "N/m"; "0.15" -> None: a bare number)."""
    if not isinstance(value, str):
        return None
    try:
        _, dims = parse_value(value)
    except ValueError:
        return None
    if dims is None:
        return None
    d = dict(dims)
    for name, (want, unit) in DIMENSIONS.items():
        if want == d:
            return unit
    return None


def parameter_unit(model, name: str) -> str:
    """The SI unit of a study's parameter or key path ("" when unknown or dimensionless): from the
    value written in the file, or the key path's last keys."""
    raw = (getattr(model, "parameters", None) or {}).get(name)
    unit = si_unit(raw)
    if unit:
        return unit
    parts = name.split(".")
    if len(parts) >= 2 and parts[-2] in ("stiffness", "damping"):
        rotation = parts[-1] in ("roll", "pitch", "yaw")
        if parts[-2] == "stiffness":
            return "N*m/rad" if rotation else "N/m"
        return "N*m*s/rad" if rotation else "N*s/m"
    unit = KEY_UNITS.get(parts[-1], "")
    return "" if unit == "1" else unit


def dimension_words(dims) -> str:
    """A dimensionality (as :func:`parse_value` gives it) in words: "a stiffness (N/m)"."""
    return _dimension_name(dict(dims or ()))


def parse_speed(value, what: str = "speed") -> float:
    """A speed as m/s: a number (m/s) or a string with units ("100 km/h"), positive and finite.

    Raises
    ------
    RequestError
        Naming ``what`` (``--speed``, ``vmin``, ...) and what was expected.
    """
    from .errors import RequestError

    v = parse_number(value, what, "speed")
    if not (math.isfinite(v) and v > 0):
        raise RequestError(f"{what}: the speed must be positive (a number of m/s or a speed with units), got {value!r}")
    if not MIN_SPEED <= v <= MAX_SPEED:
        raise RequestError(f"{what}: the speed must be between {MIN_SPEED:g} and {MAX_SPEED:g} m/s, got {v:g} m/s")
    return v


def parse_range(text: str, what: str = "--range") -> tuple[float, float]:
    """``VMIN:VMAX`` (each m/s or with units) as a pair of speeds in m/s, 0 < VMIN < VMAX."""
    from .errors import RequestError

    parts = str(text).split(":")
    if len(parts) != 2:
        raise RequestError(f"{what}: expected VMIN:VMAX, e.g. '10 km/h:300 km/h', got {text!r}")
    lo, hi = (parse_number(part, what, "speed") for part in parts)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise RequestError(f"{what}: expected 0 < VMIN < VMAX, got {text!r}")
    return lo, hi
