"""Quantities with units: strings such as ``"100 km/h"`` converted to SI with a dimension check.

pint is imported only when a string actually has to be parsed, so a model that
gives plain SI numbers never pays for it.
"""

from __future__ import annotations

import math
from functools import lru_cache

from .errors import ModelError

__all__ = ["DIMENSIONS", "to_si", "parse_quantity", "parse_number", "parse_speed", "parse_range"]

# name -> (pint dimensionality as {base: exponent}, SI unit shown in messages)
DIMENSIONS: dict[str, tuple[dict[str, int], str]] = {
    "dimensionless": ({}, "1"),
    "length": ({"[length]": 1}, "m"),
    "area": ({"[length]": 2}, "m^2"),
    "mass": ({"[mass]": 1}, "kg"),
    "inertia": ({"[mass]": 1, "[length]": 2}, "kg*m^2"),
    "force": ({"[mass]": 1, "[length]": 1, "[time]": -2}, "N"),
    "pressure": ({"[mass]": 1, "[length]": -1, "[time]": -2}, "Pa"),
    "speed": ({"[length]": 1, "[time]": -1}, "m/s"),
    "stiffness": ({"[mass]": 1, "[time]": -2}, "N/m"),
    "angular_stiffness": ({"[mass]": 1, "[length]": 2, "[time]": -2}, "N*m/rad"),
    "damping": ({"[mass]": 1, "[time]": -1}, "N*s/m"),
    "angular_damping": ({"[mass]": 1, "[length]": 2, "[time]": -1}, "N*m*s/rad"),
}


@lru_cache(maxsize=1)
def _registry():
    import pint  # deferred: costs about 0.1 s

    try:  # pint's own cache of its parsed definitions (user cache folder) saves about 0.3 s a run
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # noqa: BLE001 - no writable cache folder: parse the definitions every time
        return pint.UnitRegistry()


@lru_cache(maxsize=4096)
def parse_quantity(text: str) -> tuple[float, tuple[tuple[str, int], ...]]:
    """Parse ``text`` with pint and return (SI magnitude, dimensionality).

    Raises
    ------
    ValueError
        If the text is not a number with known units.
    """
    import pint

    ureg = _registry()
    try:
        q = ureg.Quantity(text)
    except pint.errors.PintError as exc:
        raise ValueError(str(exc)) from None
    except Exception:  # pint's parser raises assorted errors on text that is no quantity
        raise ValueError("not a number with units") from None
    q = q.to_base_units()
    mag = q.magnitude
    if not isinstance(mag, (int, float)):
        raise ValueError("not a single number")
    dims = tuple(sorted((str(k), int(v)) for k, v in q.dimensionality.items()))
    try:
        return float(mag), dims
    except OverflowError:
        raise ValueError("a number too large") from None


def _dimension_name(dims: dict) -> str:
    for name, (d, unit) in DIMENSIONS.items():
        if d == dims:
            return "a number (dimensionless)" if name == "dimensionless" else f"a {name.replace('_', ' ')} ({unit})"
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
    what = "a number (dimensionless)" if dimension == "dimensionless" else f"a {dimension.replace('_', ' ')} ({unit})"
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ModelError(f"expected {what}, got {value!r}", source, key)
    if isinstance(value, str):
        try:
            value = float(value)  # a bare number is SI
        except ValueError:
            pass
    if isinstance(value, str):
        try:
            mag, dims = parse_quantity(value.strip())
        except ValueError as exc:
            raise ModelError(f"expected {what}, got {value!r} ({exc})", source, key) from None
        if dict(dims) != expected:
            raise ModelError(f"expected {what}, got {value!r}, {_dimension_name(dict(dims))}", source, key)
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
    """A request's number: a float, or a string with units (converted to SI; with ``dimension``,
    checked to have it).

    Raises
    ------
    RequestError
        Naming ``what`` (the option or argument) and what was expected.
    """
    from .errors import RequestError

    if isinstance(value, str):
        try:
            return to_si(value.strip(), dimension or "dimensionless") if dimension else float(value)
        except ValueError:
            try:
                mag, _ = parse_quantity(value.strip())
            except ValueError as exc:
                raise RequestError(f"{what}: expected a number (SI) or a number with units, got {value!r} "
                                   f"({exc})") from None
            return mag
        except ModelError as exc:
            raise RequestError(f"{what}: {exc.message}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        raise RequestError(f"{what}: expected a number, got {value!r}")
    return float(value)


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
