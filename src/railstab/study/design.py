"""What a study computes at: grid axes and sampled distributions, and their points.

Points are generated before any work starts, from the seed, so the same seed gives the
same points whatever the number of workers.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import RequestError
import math

from ..resources import check_memory
from ..units import dimension_words, parse_request_value

__all__ = ["Axis", "Distribution", "parse_vary", "parse_sample", "grid_points", "sample_points", "saltelli_points"]


@dataclass
class Axis:
    """A grid axis: ``name`` (a parameter or key path) and its values (SI)."""

    name: str
    values: np.ndarray
    unit_text: str | None = None   # a value as written with units, checked against the parameter


@dataclass
class Distribution:
    """A sampled parameter: ``uniform(a, b)``, ``normal(mu, sigma)`` or ``loguniform(a, b)`` (SI)."""

    name: str
    kind: str
    a: float
    b: float
    unit_text: str | None = None

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Map points of the unit interval to the distribution (inverse CDF)."""
        if self.kind == "uniform":
            return self.a + u * (self.b - self.a)
        if self.kind == "loguniform":
            return self.a * (self.b / self.a) ** u
        from scipy.stats import norm

        return norm.ppf(u, loc=self.a, scale=self.b)

    def scipy(self):
        from scipy import stats

        if self.kind == "uniform":
            return stats.uniform(loc=self.a, scale=self.b - self.a)
        if self.kind == "loguniform":
            return stats.loguniform(self.a, self.b)
        return stats.norm(loc=self.a, scale=self.b)


def parse_vary(text: str) -> Axis:
    """``NAME=START:STOP:N[:log]`` -> :class:`Axis`."""
    if "=" not in text:
        raise RequestError(f"--vary: expected NAME=START:STOP:N[:log], got {text!r}")
    name, spec = (s.strip() for s in text.split("=", 1))
    parts = spec.split(":")
    if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3].strip() not in ("log", "lin")):
        raise RequestError(f"--vary {name}: expected START:STOP:N[:log], got {spec!r}")
    start, stop = _ends(parts[0], parts[1], f"--vary {name}")
    if not re.fullmatch(r"[0-9]+", parts[2].strip()):
        raise RequestError(f"--vary {name}: N must be an integer (digits 0-9), got {parts[2]!r}")
    n = int(parts[2])
    if n < 1:
        raise RequestError(f"--vary {name}: N must be at least 1, got {n}")
    _check_size(n, 1, f"--vary {name}: {n} values")
    if len(parts) == 4 and parts[3].strip() == "log":
        if not (start > 0 and stop > 0):
            raise RequestError(f"--vary {name}: a log axis needs positive ends")
        values = np.geomspace(start, stop, n)
    else:
        values = np.linspace(start, stop, n)
    return Axis(name, values, _unit_text(parts[0]) or _unit_text(parts[1]))


def _ends(first: str, second: str, what: str) -> tuple[float, float]:
    """The two numbers of a range or a distribution, finite, in SI; written with units, both
    ends must have the same dimension (a bare number is SI)."""
    (a, da), (b, db) = parse_request_value(first, what), parse_request_value(second, what)
    if da is not None and db is not None and da != db:
        raise RequestError(f"{what}: the two ends have different units: {first.strip()!r} is "
                           f"{dimension_words(da)}, {second.strip()!r} {dimension_words(db)}")
    for text, v in ((first, a), (second, b)):
        if not math.isfinite(v):
            raise RequestError(f"{what}: expected a finite number, got {text.strip()!r}")
    return a, b


def _unit_text(text: str) -> str | None:
    t = text.strip()
    return None if parse_request_value(t, "")[1] is None else t


_SAMPLE_RE = re.compile(r"^\s*([^~\s]+)\s*~\s*(uniform|normal|loguniform)\s*\((.*),(.*)\)\s*$")


def parse_sample(text: str) -> Distribution:
    """``NAME~uniform(a,b)``, ``NAME~normal(mu,sigma)`` or ``NAME~loguniform(a,b)`` -> :class:`Distribution`."""
    m = _SAMPLE_RE.match(text)
    if not m:
        raise RequestError(f"--sample: expected NAME~uniform(a,b), NAME~normal(mu,sigma) or "
                           f"NAME~loguniform(a,b), got {text!r}")
    name, kind = m.group(1), m.group(2)
    a, b = _ends(m.group(3), m.group(4), f"--sample {name}")
    if kind in ("uniform", "loguniform") and not a < b:
        raise RequestError(f"--sample {name}: expected a < b, got {a:g}, {b:g}")
    if kind == "loguniform" and not a > 0:
        raise RequestError(f"--sample {name}: loguniform needs a > 0")
    if not math.isfinite(b - a) or (kind == "loguniform" and not math.isfinite(b / a)):
        raise RequestError(f"--sample {name}: the range {a:g} to {b:g} is too wide for floating point")
    if kind == "normal" and not b > 0:
        raise RequestError(f"--sample {name}: sigma must be positive, got {b:g}")
    return Distribution(name, kind, a, b, _unit_text(m.group(3)) or _unit_text(m.group(4)))


#: Bytes a study holds per point beyond its coordinates: result columns, the done mask, a chunk's share.
POINT_BYTES = 64


def _check_size(n: int, d: int, what: str) -> None:
    per = 8 * d + POINT_BYTES
    check_memory(float(n) * per, what, per, "points")


def _check_seed(seed) -> None:
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63):
        raise RequestError(f"--seed: expected an integer from 0 to 2^63 - 1, got {seed!r}")


def grid_points(axes: list[Axis]) -> np.ndarray:
    """The full grid, shape (points, len(axes)); the last axis varies fastest."""
    _check_size(math.prod(a.values.size for a in axes), len(axes),
                "a grid of " + " x ".join(str(a.values.size) for a in axes) + " points")
    mesh = np.meshgrid(*[a.values for a in axes], indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def sample_points(dists: list[Distribution], n: int, design: str = "sobol", seed: int | None = 0) -> np.ndarray:
    """n points from the distributions by a Sobol' (scrambled), Latin hypercube or random design."""
    import warnings

    from scipy.stats import qmc

    d = len(dists)
    if n < 1:
        raise RequestError(f"--samples: expected at least 1, got {n}")
    _check_seed(seed)
    _check_size(n, d, f"--samples {n}")
    if design == "sobol":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # scipy warns when n is not a power of 2
            u = qmc.Sobol(d, scramble=True, seed=seed).random(n)
    elif design == "lhs":
        u = qmc.LatinHypercube(d, seed=seed).random(n)
    elif design == "random":
        u = np.random.default_rng(seed).random((n, d))
    else:
        raise RequestError(f"--design: expected sobol, lhs or random, got {design!r}")
    u = np.clip(u, 1e-12, 1 - 1e-12)
    return np.stack([dist.ppf(u[:, k]) for k, dist in enumerate(dists)], axis=1)


def saltelli_points(dists: list[Distribution], n: int, seed=0) -> np.ndarray:
    """The points of Saltelli's design: A, B and the d matrices AB_i (A with column i of B),
    stacked, shape (n (d + 2), d).  A and B are the two halves of one scrambled Sobol'
    sample of dimension 2d (Saltelli et al. 2010, sec. 5), mapped by the inverse CDFs."""
    import warnings

    from scipy.stats import qmc

    d = len(dists)
    _check_seed(seed)
    _check_size(n * (d + 2), d, f"--samples {n} for the indices ({n} x {d + 2} points)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        u = qmc.Sobol(d=2 * d, scramble=True, seed=seed, bits=64).random(n)
    u = np.clip(u, 1e-12, 1 - 1e-12)
    a = np.stack([dist.ppf(u[:, k]) for k, dist in enumerate(dists)], axis=1)
    b = np.stack([dist.ppf(u[:, d + k]) for k, dist in enumerate(dists)], axis=1)
    ab = []
    for i in range(d):
        m = a.copy()
        m[:, i] = b[:, i]
        ab.append(m)
    return np.vstack([a, b] + ab)
