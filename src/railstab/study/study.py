"""Design studies: critical speeds over parameter grids and samples, resumable, in parallel.

A study is a list of points, each a set of parameter values (named parameters or key
paths, as with ``--set``); at every point the critical speed is searched in a speed range,
on the parametric fast path (:mod:`railstab.parametric`: the matrices updated, the search
batched over a chunk of points) where the names allow it, else with the model rebuilt
from the file with the point's values.  Points are processed in chunks, in
process or on a local process pool (or a Dask cluster); each finished chunk is appended
to the output CSV in point order, flushed and synced, so a study killed at any moment
keeps every chunk written and ``resume=True`` completes it without recomputing them.
One bad point (unstable at the low end, a singular sample) is recorded with its status
and never stops the study.

Points are generated before any work starts, from the seed, so the same seed gives the
same points and the same file whatever the number of workers.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ModelError, RailstabError, RequestError

__all__ = ["Axis", "Distribution", "Study", "StudyColumns", "grid_points", "sample_points", "saltelli_points", "sobol_from_outputs",
           "sobol_analysis", "run_study", "parse_vary", "parse_sample", "evaluate_points", "RESULT_COLUMNS"]

RESULT_COLUMNS = ["critical_speed", "frequency_hz", "label", "status", "point"]


# ----------------------------------------------------------------------------- specifications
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


def _number(text: str, where: str) -> float:
    from ..units import parse_quantity

    t = text.strip()
    try:
        return float(t)
    except ValueError:
        pass
    try:
        value, _ = parse_quantity(t)
    except ValueError as exc:
        raise RequestError(f"{where}: expected a number (SI) or a number with units, got {t!r} ({exc})") from None
    return value


def parse_vary(text: str) -> Axis:
    """``NAME=START:STOP:N[:log]`` -> :class:`Axis`."""
    if "=" not in text:
        raise RequestError(f"--vary: expected NAME=START:STOP:N[:log], got {text!r}")
    name, spec = (s.strip() for s in text.split("=", 1))
    parts = spec.split(":")
    if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3].strip() not in ("log", "lin")):
        raise RequestError(f"--vary {name}: expected START:STOP:N[:log], got {spec!r}")
    start, stop = _number(parts[0], f"--vary {name}"), _number(parts[1], f"--vary {name}")
    try:
        n = int(parts[2])
    except ValueError:
        raise RequestError(f"--vary {name}: N must be an integer, got {parts[2]!r}") from None
    if n < 1:
        raise RequestError(f"--vary {name}: N must be at least 1, got {n}")
    if len(parts) == 4 and parts[3].strip() == "log":
        if not (start > 0 and stop > 0):
            raise RequestError(f"--vary {name}: a log axis needs positive ends")
        values = np.geomspace(start, stop, n)
    else:
        values = np.linspace(start, stop, n)
    return Axis(name, values, _unit_text(parts[0]) or _unit_text(parts[1]))


def _unit_text(text: str) -> str | None:
    t = text.strip()
    try:
        float(t)
        return None
    except ValueError:
        return t


_SAMPLE_RE = re.compile(r"^\s*([^~\s]+)\s*~\s*(uniform|normal|loguniform)\s*\((.*),(.*)\)\s*$")


def parse_sample(text: str) -> Distribution:
    """``NAME~uniform(a,b)``, ``NAME~normal(mu,sigma)`` or ``NAME~loguniform(a,b)`` -> :class:`Distribution`."""
    m = _SAMPLE_RE.match(text)
    if not m:
        raise RequestError(f"--sample: expected NAME~uniform(a,b), NAME~normal(mu,sigma) or "
                           f"NAME~loguniform(a,b), got {text!r}")
    name, kind = m.group(1), m.group(2)
    a, b = _number(m.group(3), f"--sample {name}"), _number(m.group(4), f"--sample {name}")
    if kind in ("uniform", "loguniform") and not a < b:
        raise RequestError(f"--sample {name}: expected a < b, got {a:g}, {b:g}")
    if kind == "loguniform" and not a > 0:
        raise RequestError(f"--sample {name}: loguniform needs a > 0")
    if kind == "normal" and not b > 0:
        raise RequestError(f"--sample {name}: sigma must be positive, got {b:g}")
    return Distribution(name, kind, a, b, _unit_text(m.group(3)) or _unit_text(m.group(4)))


def grid_points(axes: list[Axis]) -> np.ndarray:
    """The full grid, shape (points, len(axes)); the last axis varies fastest."""
    mesh = np.meshgrid(*[a.values for a in axes], indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def sample_points(dists: list[Distribution], n: int, design: str = "sobol", seed: int | None = 0) -> np.ndarray:
    """n points from the distributions by a Sobol' (scrambled), Latin hypercube or random design."""
    import warnings

    from scipy.stats import qmc

    d = len(dists)
    if n < 1:
        raise RequestError(f"--samples: expected at least 1, got {n}")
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


# ----------------------------------------------------------------------------- evaluation
_BASE_CACHE: dict = {}


def _base(source, variant, overrides):
    from ..model import load_model

    path = Path(str(source))
    stamp = path.stat().st_mtime_ns if path.exists() else None   # an edited file is read again
    key = (str(source), stamp, variant, tuple((k, repr(v)) for k, v in overrides))
    hit = _BASE_CACHE.get(key)      # never read back after clear(): threads of a Dask worker share it
    if hit is None:
        hit = load_model(source, variant=variant, overrides=list(overrides))
        _BASE_CACHE.clear()
        _BASE_CACHE[key] = hit
    return hit


_SYSTEM_CACHE: dict = {}


def _system(base, names):
    """(the study's :class:`~railstab.parametric.ParametricSystem`, None) or (None, why not)
    when its names set something no element has (then every point is rebuilt)."""
    from .parametric import NotParametric, ParametricSystem

    key = (id(base), tuple(names))
    hit = _SYSTEM_CACHE.get(key)
    if hit is None or hit[0] is not base:
        try:
            hit = (base, ParametricSystem(base, names), None)
        except NotParametric as exc:
            hit = (base, None, str(exc))
        _SYSTEM_CACHE.clear()
        _SYSTEM_CACHE[key] = hit
    return hit[1], hit[2]


def _path_note(base, names, fast: bool) -> str:
    if not fast:
        return "model rebuilt at every point (fast=False)"
    system, why = _system(base, names)
    if system is None:
        return f"model rebuilt at every point: {why}"
    return "parametric fast path (points the model might refuse are rebuilt)"


def _path_count(note: str, fast_points: int, computed: int) -> str:
    if not note.startswith("parametric") or not computed:
        return note
    if fast_points == computed:
        return "parametric fast path (every point computed)"
    return (f"parametric fast path for {fast_points} of {computed} points computed (the others rebuilt one by "
            "one: values the model might refuse, another number of zero eigenvalues, or a failed batch)")


def evaluate_points(source, variant, overrides, names, points, vmin, vmax, tol=1e-6, first_index=0,
                    fast: bool = True, verify: int = 0):
    """Critical speeds at the given points (a picklable function: it runs in workers).

    With ``fast`` (the default), points are computed together on the parametric fast path
    (:mod:`railstab.parametric`) where the study's names allow it; the others, and every
    point without ``fast``, by rebuilding the model and searching one point at a time.

    Returns
    -------
    list of dict
        One record per point: the parameter values, critical_speed (m/s or None),
        frequency_hz, label, status, point (its index in the study); and ``_fast`` (True)
        for points computed on the fast path.
    """
    import warnings

    from ..analysis.critical.search import CriticalSpeedSolver

    base = _base(source, variant, overrides)
    points = np.asarray(points, dtype=float).reshape(len(points), len(names))
    quick: list = [None] * len(points)
    if fast and len(points):
        system, _ = _system(base, names)
        if system is not None:
            from .parametric import critical_speeds

            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    quick = critical_speeds(system, points, vmin, vmax, tol, verify)
            except Exception:  # noqa: BLE001 - the one-point path below computes (and reports) them
                quick = [None] * len(points)
    out = []
    for k, values in enumerate(points):
        rec = {name: float(v) for name, v in zip(names, values)}
        rec.update({"critical_speed": None, "frequency_hz": None, "label": "", "status": "", "point": first_index + k})
        if quick[k] is not None:
            rec.update(quick[k])
            rec["_fast"] = True      # counted by run_study, not written
            out.append(rec)
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model = base.with_overrides([(n, float(v)) for n, v in zip(names, values)])
                res = CriticalSpeedSolver(model).solve(vmin, vmax, tol=tol, verify=verify)
            rec["status"] = "ok" if res.status == "ok" else res.status
            if res.critical is not None:
                rec.update(critical_speed=res.critical.speed, frequency_hz=res.critical.frequency_hz,
                           label=res.critical.label)
            elif res.unstable_at_low_end:
                p, label = max(res.unstable_at_low_end, key=lambda t: t[0].real)
                rec.update(frequency_hz=abs(p.imag) / (2 * math.pi), label=label)
        except RailstabError as exc:
            rec["status"] = f"error: {exc}"
        except Exception as exc:  # noqa: BLE001 - one bad point never stops a study
            rec["status"] = f"error: internal: {type(exc).__name__}: {exc}"
        out.append(rec)
    return out


def _row(rec, names):
    def num(x):
        return "" if x is None else repr(float(x))
    return [num(rec[n]) for n in names] + [num(rec["critical_speed"]), num(rec["frequency_hz"]), rec["label"],
                                           rec["status"], str(rec["point"])]


def _read_done(path: Path, header: list[str]) -> dict[int, dict]:
    """Records already in an output file; a torn last line (a kill mid-write) is cut off."""
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        cut = raw.rfind(b"\n") + 1
        with open(path, "r+b") as fh:
            fh.truncate(cut)
        raw = raw[:cut]
    text = raw.decode("utf-8")
    if not text.strip():
        return {}
    rows = list(csv.reader(io.StringIO(text)))
    if rows[0] != header:
        raise RequestError(f"--resume: {path} has the columns {rows[0]}, this study writes {header}")
    done = {}
    names = header[:-len(RESULT_COLUMNS)]
    for r in rows[1:]:
        if len(r) != len(header):
            continue
        rec = {n: float(v) for n, v in zip(names, r)}
        rec.update(critical_speed=float(r[-5]) if r[-5] else None, frequency_hz=float(r[-4]) if r[-4] else None,
                   label=r[-3], status=r[-2], point=int(r[-1]))
        done[rec["point"]] = rec
    return done


class StudyColumns:
    """The results of a study in arrays, one entry per point: critical_speed and frequency_hz
    (NaN where there is none), label and status as codes into lists of texts.  A million
    points take tens of megabytes (dicts per point would take about a gigabyte)."""

    def __init__(self, size: int):
        self.critical_speed = np.full(size, np.nan)
        self.frequency_hz = np.full(size, np.nan)
        self.label = np.zeros(size, dtype=np.int32)
        self.status = np.zeros(size, dtype=np.int32)
        self.texts: dict[str, list[str]] = {"label": [""], "status": [""]}
        self._codes: dict[str, dict[str, int]] = {"label": {"": 0}, "status": {"": 0}}

    def _code(self, kind: str, text: str) -> int:
        codes = self._codes[kind]
        c = codes.get(text)
        if c is None:
            c = codes[text] = len(self.texts[kind])
            self.texts[kind].append(text)
        return c

    def put(self, i: int, rec: dict) -> None:
        self.critical_speed[i] = np.nan if rec["critical_speed"] is None else rec["critical_speed"]
        self.frequency_hz[i] = np.nan if rec["frequency_hz"] is None else rec["frequency_hz"]
        self.label[i] = self._code("label", rec["label"])
        self.status[i] = self._code("status", rec["status"])

    def labels(self) -> list[str]:
        t = self.texts["label"]
        return [t[c] for c in self.label.tolist()]

    def statuses(self) -> list[str]:
        t = self.texts["status"]
        return [t[c] for c in self.status.tolist()]


def _none(x: float):
    return None if x != x else x


@dataclass
class Study:
    """Result of :func:`run_study`: parameter values and critical speeds at every point.

    Attributes
    ----------
    names : list of str
    points : ndarray (P, d)
    columns : StudyColumns
        The results in arrays; :attr:`records` gives them as one dict per point.
    axes : list of Axis or None
        For grid studies.
    speed_range : (float, float)
    """

    names: list[str]
    points: np.ndarray
    columns: StudyColumns
    speed_range: tuple[float, float]
    axes: list | None = None
    distributions: list | None = None
    model_name: str = ""
    operating_speed: float | None = None
    evaluated: int = 0
    indices: dict | None = field(default=None)
    #: How the points were computed: the parametric fast path, or why the model was rebuilt at every point.
    path: str = ""

    @property
    def records(self) -> list[dict]:
        """One dict per point, in point order: the parameter values, critical_speed (m/s or
        None), frequency_hz, label, status, point."""
        col = self.columns
        labels, statuses = col.labels(), col.statuses()
        vc, fq = col.critical_speed.tolist(), col.frequency_hz.tolist()
        out = []
        for i, values in enumerate(self.points.tolist()):
            rec = dict(zip(self.names, values))
            rec.update(critical_speed=_none(vc[i]), frequency_hz=_none(fq[i]), label=labels[i], status=statuses[i],
                       point=i)
            out.append(rec)
        return out

    @property
    def critical_speeds(self) -> np.ndarray:
        """m/s; NaN where there is none (stable in range, unstable at the low end, error)."""
        return self.columns.critical_speed.copy()

    @property
    def statuses(self) -> list[str]:
        return self.columns.statuses()

    def censored_speeds(self) -> np.ndarray:
        """Critical speeds with 'stable-in-range' as VMAX and 'unstable-at-low-end' as VMIN (m/s)."""
        vc = self.critical_speeds.copy()
        for i, s in enumerate(self.statuses):
            if s == "stable-in-range":
                vc[i] = self.speed_range[1]
            elif s == "unstable-at-low-end":
                vc[i] = self.speed_range[0]
        return vc

    def summary(self) -> dict:
        vc = self.critical_speeds
        ok = vc[np.isfinite(vc)]
        counts: dict[str, int] = {}
        texts = self.columns.texts["status"]
        codes, number = np.unique(self.columns.status, return_counts=True)
        for c, k in zip(codes.tolist(), number.tolist()):
            key = "error" if texts[c].startswith("error") else texts[c]
            counts[key] = counts.get(key, 0) + k
        q = {f"q{int(p * 100):02d}": float(np.quantile(ok, p)) for p in (0.05, 0.25, 0.5, 0.75, 0.95)} if ok.size else {}
        return {"points": int(self.points.shape[0]), "status": counts,
                "critical_speed": {"min": float(ok.min()) if ok.size else None,
                                   "max": float(ok.max()) if ok.size else None,
                                   "mean": float(ok.mean()) if ok.size else None, **q}}

    def plot(self, fig=None):
        """V_c against one parameter; a contour map over two (operating speed marked); histogram and CDF."""
        import matplotlib.pyplot as plt

        vc = self.critical_speeds * 3.6
        if self.axes and len(self.axes) == 1:
            fig = fig or plt.figure(figsize=(7, 4.5))
            ax = fig.add_subplot()
            ax.plot(self.axes[0].values, vc, "o-")
            ax.set_xlabel(self.names[0])
            ax.set_ylabel("critical speed (km/h)")
            if self.operating_speed:
                ax.axhline(self.operating_speed * 3.6, color="C3", ls="--", label="operating speed")
                ax.legend()
        elif self.axes and len(self.axes) == 2 and min(len(a.values) for a in self.axes) >= 2:
            fig = fig or plt.figure(figsize=(7, 5.5))
            ax = fig.add_subplot()
            a0, a1 = self.axes
            z = vc.reshape(len(a0.values), len(a1.values))
            cs = ax.contourf(a1.values, a0.values, z, levels=15, cmap="viridis")
            fig.colorbar(cs, ax=ax, label="critical speed (km/h)")
            if self.operating_speed and np.nanmin(z) < self.operating_speed * 3.6 < np.nanmax(z):
                c = ax.contour(a1.values, a0.values, z, levels=[self.operating_speed * 3.6], colors="C3",
                               linewidths=2)
                ax.clabel(c, fmt=lambda v: f"operating {v:.0f} km/h")
            ax.set_xlabel(a1.name)
            ax.set_ylabel(a0.name)
        else:
            fig = fig or plt.figure(figsize=(11, 4.5))
            ax1, ax2 = fig.subplots(1, 2)
            ok = vc[np.isfinite(vc)]
            ax1.hist(ok, bins=max(10, int(np.sqrt(max(ok.size, 1)))), color="C0", alpha=0.8)
            ax1.set_xlabel("critical speed (km/h)")
            ax1.set_ylabel("points")
            xs = np.sort(ok)
            ax2.plot(xs, np.arange(1, xs.size + 1) / max(xs.size, 1), color="C0")
            ax2.set_xlabel("critical speed (km/h)")
            ax2.set_ylabel("cumulative probability")
            if self.operating_speed:
                for a in (ax1, ax2):
                    a.axvline(self.operating_speed * 3.6, color="C3", ls="--")
        fig.suptitle(f"{self.model_name}: critical speed over {', '.join(self.names)}")
        return fig


def _executor(workers: int, scheduler: str | None):
    """(submit(fn, *args) -> future, first_done(futures) -> one finished future, close, slots) for
    in-process, process-pool or Dask execution; slots is the number of chunks computed at once."""
    if scheduler:
        try:
            from distributed import Client, wait
        except ImportError:
            raise RequestError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
        try:
            client = Client(scheduler, timeout=20)
        except (OSError, TimeoutError) as exc:
            raise RequestError(f"--scheduler: cannot reach {scheduler}: {exc}") from None
        slots = max(1, sum(client.nthreads().values()))
        return client.submit, _first(wait), client.close, slots
    if workers <= 1:
        class _Lazy:   # computed when its result is asked for: chunks run one by one, in order
            def __init__(self, fn, args):
                self.fn, self.args = fn, args

            def result(self):
                return self.fn(*self.args)

        return (lambda fn, *args: _Lazy(fn, args)), (lambda fs: fs[0]), (lambda: None), 1
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, wait

    # workers start fresh ("spawn") with single-threaded BLAS: two busy processes on two cores
    # must not each spin up BLAS threads
    old = {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    for k in old:
        os.environ[k] = "1"
    try:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                   initializer=_watch_parent, initargs=(os.getpid(),))
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return pool.submit, _first(wait), lambda: pool.shutdown(cancel_futures=True), workers


def _first(wait):
    def first_done(fs):   # the finished one that comes first in the study (fs are in study order)
        done = wait(fs, return_when="FIRST_COMPLETED").done
        return next(f for f in fs if f in done)
    return first_done


def run_study(source, names: list[str], points: np.ndarray, vmin: float, vmax: float, *, variant=None,
              overrides=(), tol: float = 1e-6, output: str | Path | None = None, resume: bool = False,
              workers: int | None = None, scheduler: str | None = None, chunk: int = 256, progress=None,
              axes=None, distributions=None, fast: bool = True, verify: int = 0) -> Study:
    """Critical speeds at every point of a study, in chunks, appended to ``output`` as they finish.

    Parameters
    ----------
    source : str or path
        Model file or bundled model name (workers load it themselves).
    names : list of str
        Parameters or key paths, one per column of ``points``.
    points : ndarray (P, d)
        SI values.
    vmin, vmax : float
        Speed range, m/s.
    output : path, optional
        CSV file: the parameters, then critical_speed, frequency_hz, label, status, point.
    resume : bool
        Keep the points already in ``output`` and compute only the others.
    workers : int, optional
        Local processes (default: 1 for small studies, else the number of cores).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``).
    progress : callable, optional
        ``progress(done, total)``.
    fast : bool
        Use the parametric fast path where the names allow it (:mod:`railstab.parametric`);
        False rebuilds the model at every point (the reference the fast path is tested against).
    verify : int
        Also check max Re p at this many speeds below each point's result (eigenvalues only,
        as ``critical_speed(..., verify=N)``): a guard against windows of instability too
        narrow for the dip test, at about N x 0.05 ms a point.
    """
    from ..analysis.critical.search import check_range

    points = np.atleast_2d(np.asarray(points, dtype=float))
    if points.shape[1] != len(names):
        raise RequestError("each point needs one value per parameter")
    if not 0 < tol < 0.1:
        raise RequestError(f"--tol: expected a tolerance between 0 and 0.1, got {tol!r}")
    if not (isinstance(verify, int) and 0 <= verify <= 100_000):
        raise RequestError(f"--verify: expected 0 to 100000 speeds, got {verify!r}")
    vmin, vmax = check_range(float(vmin), float(vmax), tol)
    base = _base(source, variant, overrides)   # validates the base model early (shared with in-process work)
    specs = list(axes or []) + list(distributions or [])
    _check_names(base, names, [getattr(sp, "unit_text", None) for sp in specs] if len(specs) == len(names) else ())
    path = _path_note(base, names, fast)
    header = list(names) + RESULT_COLUMNS
    done: dict[int, dict] = {}
    out_path = Path(output) if output else None
    parquet = None
    if out_path is not None and out_path.suffix.lower() == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise RequestError("Parquet output needs pyarrow: pip install pyarrow (or write a .csv)") from None
        # chunks go to a CSV beside it as they finish (resumable); the Parquet file is written
        # when every point is done
        parquet, out_path = out_path, out_path.with_name(out_path.name + ".partial.csv")
    if workers is not None and workers < 1:
        raise RequestError(f"--workers: expected 1 or more, got {workers}")
    if len(set(names)) != len(names):
        raise RequestError(f"a parameter is varied twice: {', '.join(names)}")
    if output and not Path(output).parent.exists():
        raise RequestError(f"--output: the folder {str(Path(output).parent)!r} does not exist")
    if out_path is not None:
        if out_path.suffix.lower() != ".csv":
            raise RequestError(f"--output: expected a .csv or .parquet file, got {str(out_path)!r}")
        # a fingerprint of the study (points, range, tolerance, model) beside the output, so that
        # --resume never completes a file with the points of another study
        import hashlib
        import json

        stamp = hashlib.sha256(np.ascontiguousarray(points).tobytes() + json.dumps(
            [str(source), variant, [list(map(str, o)) for o in overrides], list(names), vmin, vmax, tol]
            + ([verify] if verify else [])).encode()
        ).hexdigest()
        side = (parquet or out_path).with_name((parquet or out_path).name + ".study")
        if parquet is not None and resume and parquet.exists() and not out_path.exists():
            if not side.exists() or side.read_text().strip() != stamp:
                raise RequestError(f"--resume: {parquet} was written by another study; remove it or drop --resume")
            _parquet_to_csv(parquet, out_path, header)   # a finished study: nothing left to compute
        if resume and out_path.exists():
            if not side.exists() or side.read_text().strip() != stamp:
                raise RequestError(f"--resume: {out_path} was written by another study (other points, seed, "
                                   "design, range, tolerance or model); remove it or drop --resume")
            done = _read_done(out_path, header)
        elif out_path.exists() and not resume:
            out_path.unlink()
        side.write_text(stamp + "\n")
    mask = np.ones(points.shape[0], dtype=bool)
    mask[list(done)] = False
    todo = np.flatnonzero(mask)
    # a chunk is a run of consecutive indices, or a scattered set on resume
    chunks = [todo[i:i + chunk] for i in range(0, len(todo), chunk)]
    if workers is None:
        # in process while that takes about a second: a pool costs about that to start
        small = 1024 if path.startswith("parametric") else 128
        workers = 1 if len(todo) <= small else (os.cpu_count() or 1)
    fh = None
    if out_path is not None:
        new = not out_path.exists() or out_path.stat().st_size == 0
        fh = open(out_path, "a", newline="", encoding="utf-8")
        writer = csv.writer(fh, lineterminator="\n")
        if new:
            writer.writerow(header)
            fh.flush()
    results = StudyColumns(points.shape[0])
    for i, rec in done.items():
        results.put(i, rec)
    fast_points = 0
    submit, first_done, close, slots = _executor(workers, scheduler)
    src = str(source)
    try:
        # a few chunks per worker in flight, submitted as others finish: memory stays bounded for
        # studies of millions of points
        window = max(4 * slots, 2)
        inflight: dict = {}
        submitted = finished = next_chunk = 0
        pending: dict[int, list] = {}
        while submitted < len(chunks) or inflight:
            while submitted < len(chunks) and len(inflight) < window:
                c = chunks[submitted]
                fut = submit(_evaluate_indexed, src, variant, list(overrides), list(names), points[c].tolist(),
                             c.tolist(), vmin, vmax, tol, fast, verify)
                inflight[fut] = submitted
                submitted += 1
            fut = first_done(list(inflight))
            k = inflight.pop(fut)
            pending[k] = fut.result()
            # write the chunks in study order, as soon as all before them are written
            while next_chunk in pending:
                for rec in pending.pop(next_chunk):
                    fast_points += bool(rec.pop("_fast", False))
                    results.put(rec["point"], rec)
                    if fh is not None:
                        writer.writerow(_row(rec, names))
                if fh is not None:
                    fh.flush()
                    os.fsync(fh.fileno())
                next_chunk += 1
            finished += len(chunks[k])
            if progress is not None:
                progress(len(done) + finished, points.shape[0])
    finally:
        close()
        if fh is not None:
            fh.close()
    study = Study(names=list(names), points=points, columns=results, speed_range=(vmin, vmax), axes=axes,
                 distributions=distributions, model_name=base.name, operating_speed=base.speed,
                  evaluated=len(todo), path=_path_count(path, fast_points, len(todo)))
    if parquet is not None:
        _write_parquet(parquet, study)
        out_path.unlink(missing_ok=True)
    return study


def _write_parquet(path: Path, study: "Study") -> None:
    """The study as a Parquet table with the CSV's columns (nulls where there is no value)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    col = study.columns
    cols = {n: pa.array(study.points[:, k], pa.float64()) for k, n in enumerate(study.names)}
    for name in ("critical_speed", "frequency_hz"):
        values = getattr(col, name)
        cols[name] = pa.array(values, pa.float64(), mask=np.isnan(values))
    cols["label"] = pa.array(col.labels(), pa.string())
    cols["status"] = pa.array(col.statuses(), pa.string())
    cols["point"] = pa.array(np.arange(study.points.shape[0]), pa.int64())
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(pa.table(cols), tmp)
    os.replace(tmp, path)   # never a half-written Parquet file


def _parquet_to_csv(path: Path, csv_path: Path, header: list[str]) -> None:
    import pyarrow.parquet as pq

    table = pq.read_table(path).to_pylist()
    names = header[:-len(RESULT_COLUMNS)]
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        for rec in table:
            w.writerow(_row(rec, names))


def _check_names(base, names, unit_texts=()) -> None:
    """Every name must be a parameter or a key path of the model (a bad value is a point's error,
    a bad name is the request's); a value given with units must have the parameter's dimension."""
    import copy

    from ..model.files import apply_override

    for n in names:
        apply_override(copy.deepcopy(base.raw), n, 0.0, "--vary/--sample")
    for n, text in zip(names, unit_texts):
        if text:
            try:
                base.with_overrides([(n, text)])
            except ModelError as exc:
                if "dimension" in exc.message or "expected a" in exc.message:
                    raise RequestError(f"--vary/--sample {n}: {text!r}: {exc.message}") from None


def _watch_parent(parent: int) -> None:
    """Pool-worker initializer: exit as soon as the study's process is gone (killed with SIGKILL,
    say), instead of computing chunks nobody will write."""
    import threading
    import time

    def watch():
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()


def _evaluate_indexed(source, variant, overrides, names, values, indices, vmin, vmax, tol, fast=True, verify=0):
    recs = evaluate_points(source, variant, overrides, names, values, vmin, vmax, tol, fast=fast, verify=verify)
    for rec, i in zip(recs, indices):
        rec["point"] = i
    return recs


def saltelli_points(dists: list[Distribution], n: int, seed=0) -> np.ndarray:
    """The points of Saltelli's design: A, B and the d matrices AB_i (A with column i of B),
    stacked, shape (n (d + 2), d).  A and B are the two halves of one scrambled Sobol'
    sample of dimension 2d (Saltelli et al. 2010, sec. 5), mapped by the inverse CDFs."""
    import warnings

    from scipy.stats import qmc

    d = len(dists)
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


def sobol_analysis(source, dists: list[Distribution], n: int, vmin: float, vmax: float, *, seed=0, **kw):
    """First-order and total Sobol' indices of the critical speed (scipy.stats.sobol_indices on
    precomputed outputs, Saltelli 2010 / Jansen estimators; n(d + 2) evaluations, n a power of 2).

    The n(d + 2) points (:func:`saltelli_points`) are one study: written chunk by chunk to
    ``output`` and resumable with ``resume=True`` like any other.
    'stable-in-range' counts as VMAX and 'unstable-at-low-end' as VMIN (censored critical speed).

    Returns
    -------
    (dict, Study)
        {"first_order": {name: S_i}, "total": {name: S_Ti}} and the study of all evaluated points.
    """
    if n < 2 or n & (n - 1):
        raise RequestError(f"--samples for Sobol' indices must be a power of 2, got {n}")
    if len(dists) < 2:
        raise RequestError("Sobol' indices need at least two sampled parameters")
    names = [d.name for d in dists]
    d = len(dists)
    kw.pop("distributions", None)
    study = run_study(source, names, saltelli_points(dists, n, seed), vmin, vmax, distributions=dists, **kw)
    bad = [s for s in study.statuses if s.startswith("error")]
    if bad:
        raise RequestError(f"{len(bad)} sampled points failed (e.g. {bad[0]}); Sobol' indices need a critical "
                           "speed at every point: narrow the distributions")
    first, total = sobol_from_outputs(study.censored_speeds(), n, d)
    study.indices = {"first_order": dict(zip(names, map(float, first))), "total": dict(zip(names, map(float, total)))}
    return study.indices, study


def sobol_from_outputs(values: np.ndarray, n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """First-order and total Sobol' indices from the outputs at :func:`saltelli_points`
    (scipy.stats.sobol_indices with precomputed f_A, f_B, f_AB)."""
    from scipy.stats import sobol_indices

    values = np.asarray(values, dtype=float)
    res = sobol_indices(func={"f_A": values[:n][None, :], "f_B": values[n:2 * n][None, :],
                              "f_AB": values[2 * n:].reshape(d, 1, n)}, n=n)
    return np.atleast_1d(np.asarray(res.first_order)).ravel(), np.atleast_1d(np.asarray(res.total_order)).ravel()
