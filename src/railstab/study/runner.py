"""Running a study: points in chunks, in process or in parallel, written as they finish, resumable.

Points are processed in chunks; each finished chunk is appended to the output in point
order (:mod:`railstab.study.store`), so a study killed at any moment keeps every chunk
written and ``resume=True`` completes it without recomputing them.  One bad point (unstable
at the low end, a value the model refuses) is recorded with its status and never stops the
study.  A few chunks per worker are in flight at a time, so memory stays bounded for studies
of millions of points.
"""

from __future__ import annotations

import contextlib
import csv
import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import ModelError, RailstabWarning, RequestError
from ..model.files import check_overrides
from ..resources import cores
from ..units import parameter_unit
from .evaluate import CriticalSpeeds, Evaluator, path_note
from .execute import ModelSource, base_model, evaluate_chunk, executor
from .result import Study
from .store import (OutputLock, StudyColumns, fingerprint, header, parquet_to_csv, read_done, rewrite_rows, row,
                    write_parquet)

__all__ = ["run_study"]


class _Output:
    """The output file of a study: locked while the study runs, its fingerprint beside it, the
    rows already there (checked), the writer."""

    def __init__(self, output, resume: bool, overwrite: bool, head, names, evaluator: Evaluator, stamp: str,
                 points: np.ndarray):
        self.names, self.ev, self.head = names, evaluator, head
        self.path = Path(output) if output else None
        self.parquet = None
        self.lock = None
        self.done: dict[int, dict] = {}
        self.fh = self.writer = None
        if self.path is None:
            return
        if self.path.name.lower().endswith(".partial.csv"):
            raise RequestError(f"--output: {str(self.path)!r}: names ending in .partial.csv are the chunk files of "
                               "Parquet studies; choose another name")
        kind = self.path.suffix.lower()          # of the name given (a symlink may point anywhere)
        if kind not in (".csv", ".parquet"):
            raise RequestError(f"--output: expected a .csv or .parquet file, got {str(self.path)!r}")
        # the lock and the fingerprint belong to the file itself, not to one of its names (a symlink)
        self.path = self.path.resolve() if self.path.exists() or self.path.is_symlink() else \
            self.path.parent.resolve() / self.path.name
        if self.path.is_dir():
            raise RequestError(f"--output: {str(self.path)!r} is a folder; give a file name (.csv or .parquet)")
        if not self.path.parent.exists():
            raise RequestError(f"--output: the folder {str(self.path.parent)!r} does not exist")
        if kind == ".parquet":
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise RequestError("Parquet output needs pyarrow: pip install pyarrow (or write a .csv)") from None
            # chunks go to a CSV beside it as they finish (resumable); the Parquet file is written when
            # every point is done
            self.parquet, self.path = self.path, self.path.with_name(self.path.name + ".partial.csv")
        final = self.parquet or self.path
        for f in (final, self.path):
            if f.exists() and not f.is_file():     # a FIFO would block, a device never holds the results
                raise RequestError(f"--output: {str(f)!r} is not a regular file (a device, FIFO or socket)")
        self.lock = OutputLock(final.with_name(final.name + ".study"), final)
        try:
            self._prepare(resume, overwrite, stamp, points, final)
        except BaseException:
            self.lock.release()
            raise

    def _prepare(self, resume, overwrite, stamp, points, final) -> None:
        cols = (self.names, self.ev.columns, self.ev.floats)
        earlier = self.lock.read()
        present = [f for f in (self.parquet, self.path) if f is not None and f.exists() and f.stat().st_size > 0]
        if present and not resume:
            if not overwrite:
                raise RequestError(f"--output {final} already holds results of a study: --resume continues it, "
                                   "--overwrite replaces it (resume=True, overwrite=True from Python; nothing was "
                                   "changed)")
            for f in present:
                f.unlink()
            present = []
        if resume and present and earlier != stamp:
            raise RequestError(f"--resume: {final} was written by another study (other points, seed, design, range, "
                               "tolerance, settings, variant, --set overrides, railstab version or model file content); remove it, "
                               "choose another --output, or drop --resume")
        if self.parquet is not None and resume and self.parquet in present and not self.path.exists():
            parquet_to_csv(self.parquet, self.path, self.head, *cols)   # a finished study: nothing left to compute
        if resume and self.path.exists():
            self.done, refused = read_done(self.path, self.head, *cols, points)
            if refused:
                shown = "; ".join(f"line {line}: {why}" for line, why in refused[:5])
                more = f" (and {len(refused) - 5} more)" if len(refused) > 5 else ""
                warnings.warn(f"--resume: {len(refused)} row{'s' * (len(refused) != 1)} of {self.path} "
                              f"refused and computed again: {shown}{more}", RailstabWarning, stacklevel=4)
                rewrite_rows(self.path, self.head, [self.done[p] for p in sorted(self.done)], *cols)
        self.lock.write(stamp)

    def open(self) -> None:
        if self.path is None:
            return
        new = not self.path.exists() or self.path.stat().st_size == 0
        try:
            self.fh = open(self.path, "a", newline="", encoding="utf-8")
        except OSError as exc:
            raise RequestError(f"--output {self.path}: cannot be written ({exc.strerror})") from None
        self.writer = csv.writer(self.fh, lineterminator="\n")
        if new:
            self.writer.writerow(self.head)
            self.fh.flush()

    def write(self, recs) -> None:
        if self.fh is None:
            return
        try:
            for rec in recs:
                self.writer.writerow(row(rec, self.names, self.ev.columns, self.ev.floats))
            self.fh.flush()
            os.fsync(self.fh.fileno())
        except OSError as exc:
            raise RequestError(f"--output {self.path}: cannot be written ({exc.strerror}); the rows written "
                               "before are kept, --resume continues once there is room") from None

    def close(self) -> None:
        if self.fh is not None:
            fh, self.fh = self.fh, None
            try:
                fh.close()
            except OSError as exc:
                raise RequestError(f"--output {self.path}: cannot be written ({exc.strerror})") from None

    def finish(self, study: Study) -> None:
        if self.parquet is not None:
            try:
                write_parquet(self.parquet, study.names, study.points, study.columns, self.ev.columns)
            except OSError as exc:
                raise RequestError(f"--output {self.parquet}: cannot be written ({exc.strerror}); every point is "
                                   f"in {self.path.name}, --resume writes the Parquet file from it") from None
            self.path.unlink(missing_ok=True)

    def release(self) -> None:
        self.close()
        if self.lock is not None:
            self.lock.release()


def _run_chunks(chunks, points, evaluator, args, workers, scheduler, results, out, progress, done_count) -> int:
    """Submit the chunks (a few per worker in flight), write them in study order as they finish;
    the number of points computed on the fast path."""
    source, variant, overrides, names, fast, profiles = args
    submit, first_done, close, slots = executor(workers, scheduler)
    fast_points = 0
    finished_ok = False
    try:
        window = max(4 * slots, 2)
        inflight: dict = {}
        submitted = finished = next_chunk = 0
        pending: dict[int, list] = {}
        while submitted < len(chunks) or inflight:
            while submitted < len(chunks) and len(inflight) < window:
                c = chunks[submitted]
                fut = submit(evaluate_chunk, evaluator, source, variant, list(overrides), list(names),
                             points[c].tolist(), c.tolist(), fast, profiles)
                inflight[fut] = submitted
                submitted += 1
            fut = first_done(list(inflight))
            k = inflight.pop(fut)
            pending[k] = fut.result()
            while next_chunk in pending:     # in study order, as soon as all before them are written
                recs = pending.pop(next_chunk)
                for rec in recs:
                    fast_points += bool(rec.pop("_fast", False))
                    results.put(rec["point"], rec)
                out.write(recs)
                next_chunk += 1
            finished += len(chunks[k])
            if progress is not None:
                progress(done_count + finished, points.shape[0])
        finished_ok = True
    finally:
        if finished_ok:
            close()
        else:       # an interrupt or an error: stop the workers now; further Ctrl-C cannot cut this short
            with _signals_held():
                close(abort=True)
                _keep_finished(pending, out, results)
        out.close()
    return fast_points


def _keep_finished(pending: dict, out, results) -> None:
    """Write the chunks that finished ahead of an earlier one still running when the study was
    stopped (out of study order: a resume takes rows in any order), so no finished point is lost."""
    for k in sorted(pending):
        recs = pending.pop(k)
        for rec in recs:
            rec.pop("_fast", None)
            results.put(rec["point"], rec)
        try:
            out.write(recs)
        except (OSError, RequestError):      # the error that stopped the study may be the disk's
            return


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM ignored for the duration (in the main thread; elsewhere a no-op)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _path_count(note: str, fast_points: int, computed: int) -> str:
    if not note.startswith("parametric") or not computed:
        return note
    if fast_points == computed:
        return "parametric fast path (every point computed)"
    return (f"parametric fast path for {fast_points} of {computed} points computed (the others rebuilt one by "
            "one: values the model might refuse, another rank of L, or a failed batch)")


def _check_points(names, points):
    """The names (texts) and the points as a (P, d) float array, one column per name."""
    if isinstance(names, str) or not hasattr(names, "__iter__"):
        raise RequestError(f"names: expected a list of parameter names or key paths, got {names!r}")
    names = list(names)
    if not names or not all(isinstance(n, str) and n.strip() for n in names):
        raise RequestError(f"names: expected non-empty texts, got {names!r}")
    try:
        arr = np.asarray(points)
    except (TypeError, ValueError):
        raise RequestError("points: expected an array of numbers, one row per point") from None
    if arr.dtype.kind not in "iuf" or arr.ndim > 2:
        raise RequestError(f"points: expected real numbers in rows (points x {len(names)}), got an array of type "
                           f"{arr.dtype} and shape {arr.shape}")
    arr = np.atleast_2d(arr.astype(float))
    if arr.shape[1] != len(names):
        raise RequestError(f"points: each point needs one value per name ({len(names)}), got {arr.shape[1]}")
    if not np.isfinite(arr).all():
        raise RequestError("points: every value must be finite")
    return names, arr


#: More local processes than this many per core are refused (each point would wait for a core).
MAX_WORKERS_PER_CORE = 4


def _check_workers(workers, scheduler) -> None:
    """Local processes: at least 1; beyond the cores a warning (they share the cores and each
    spawns its own interpreter), beyond :data:`MAX_WORKERS_PER_CORE` per core a refusal."""
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise RequestError(f"--workers: expected 1 or more, got {workers!r}")
    if scheduler:
        return
    n = cores()
    if workers > MAX_WORKERS_PER_CORE * n:
        raise RequestError(f"--workers {workers}: this machine has {n} core{'s' * (n != 1)}; more than "
                           f"{MAX_WORKERS_PER_CORE * n} processes only slow the study down (give at most {n})")
    if workers > n:
        warnings.warn(f"--workers {workers} on {n} core{'s' * (n != 1)}: the processes share the cores, "
                      f"the study is not faster than with {n}", RailstabWarning, stacklevel=3)


#: Keys of a model file that are not numbers (a study cannot vary them).
_TEXT_KEYS = frozenset({"name", "dofs", "rigid", "between", "label", "description", "source", "default_variant"})


def _check_names(base, names, unit_texts=()) -> None:
    """Every name must be a parameter or a key path of the model (a bad value is a point's error,
    a bad name is the request's); a value given with units must have the parameter's dimension."""
    from ..model.files import apply_override, copy_tree

    for n in names:
        apply_override(copy_tree(base.raw), n, 0.0, "--vary/--sample")
        last = n.rsplit(".", 1)[-1]
        if "." in n and last in _TEXT_KEYS:
            raise RequestError(f"--vary/--sample {n}: {last!r} is not a number of the model (a study varies numbers: "
                               "masses, stiffnesses, dimensions, parameters)")
        if "." not in n and not base.fields_set_by(n):
            raise RequestError(f"--vary/--sample {n}: the parameter is used nowhere in the model, so varying it "
                               "changes nothing")
    for n, text in zip(names, unit_texts):
        if text:
            try:
                base.with_overrides([(n, text)])
            except ModelError as exc:
                if "dimension" in exc.message or "expected a" in exc.message:
                    raise RequestError(f"--vary/--sample {n}: {text!r}: {exc.message}") from None


def run_study(source, names: list[str], points: np.ndarray, vmin: float | None = None, vmax: float | None = None,
              *, variant=None, overrides=(), tol: float = 1e-6, output: str | Path | None = None,
              resume: bool = False, overwrite: bool = False, workers: int | None = None, scheduler: str | None = None, chunk: int = 256,
              progress=None, axes=None, distributions=None, fast: bool = True, verify: int = 0,
              evaluator: Evaluator | None = None) -> Study:
    """A study's results at every point, in chunks, appended to ``output`` as they finish.

    Parameters
    ----------
    source : str or path
        Model file or bundled model name (workers load it themselves).
    names : list of str
        Parameters or key paths, one per column of ``points``.
    points : ndarray (P, d)
        SI values.
    vmin, vmax : float or str
        Speed range of the critical-speed search, m/s or texts with units (the default
        evaluator; default 1 and 100 m/s, as on the command line).
    variant : str, optional
        A variant of the model file's ``[variants]`` (when workers load ``source``).
    overrides : iterable of (str, value)
        Key-path or parameter assignments applied after the variant (``"suspension.kx=1 MN/m"``).
    tol : float
        Relative tolerance of the critical speed (the default evaluator).
    output : path, optional
        CSV file: the parameters, then the evaluator's columns (critical_speed, frequency_hz,
        label, status), then point; or ``.parquet``.
    resume : bool
        Keep the points already in ``output`` and compute only the others.  Refused when the
        output was written by another study (its fingerprint: the points, the model file's
        content, variant, overrides, settings and railstab version); rows that are damaged or do
        not match the study's points are reported and computed again.
    overwrite : bool
        Replace an output that already holds results (without it, and without ``resume``, such an
        output is refused).
    chunk : int
        Points per chunk: the unit of work sent to a worker and appended to ``output``.
    workers : int, optional
        Local processes (default: 1 for small studies, else the number of cores).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``).
    progress : callable, optional
        ``progress(done, total)``.
    axes, distributions : list, optional
        The grid axes and sampled distributions that made ``points`` (kept in the result for its
        plots and summary; their units check the names).
    fast : bool
        Compute points together on the parametric fast path where the names allow it
        (:mod:`railstab.study.evaluate`); False rebuilds the model at every point.  Both give the
        same records.
    verify : int
        Also check max Re p at this many speeds below each point's result (eigenvalues only,
        as ``critical_speed(..., verify=N)``).
    evaluator : Evaluator, optional
        What to compute at each point (default: :class:`~railstab.study.evaluate.CriticalSpeeds`
        over [vmin, vmax] with ``tol`` and ``verify``; also
        :class:`~railstab.study.evaluate.LeastDamping` at a speed).

    Returns
    -------
    Study
    """
    if evaluator is not None and not isinstance(evaluator, Evaluator):
        raise RequestError(f"evaluator: expected an Evaluator (CriticalSpeeds, LeastDamping, ...), got {evaluator!r}")
    ev = evaluator if evaluator is not None else CriticalSpeeds(1.0 if vmin is None else vmin,
                                                                100.0 if vmax is None else vmax, tol, verify)
    ev.check()
    names, points = _check_points(names, points)
    taken = [n for n in names if n in ev.columns or n == "point"]
    if taken:
        raise RequestError(f"--vary/--sample {taken[0]}: the name of a column of the study's output "
                           f"({', '.join(ev.columns)}, point); rename the parameter")
    overrides = check_overrides(overrides)
    if progress is not None and not callable(progress):
        raise RequestError(f"progress: expected a callable progress(done, total), got {progress!r}")
    if output is not None and not isinstance(output, (str, os.PathLike)):
        raise RequestError(f"output: expected a file name (.csv or .parquet), got {output!r}")
    if resume and output is None:
        raise RequestError("resume needs an output file (--output) to continue")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise RequestError(f"--chunk: expected a number of points, 1 or more, got {chunk!r}")
    if workers is not None:
        _check_workers(workers, scheduler)
    if len(set(names)) != len(names):
        raise RequestError(f"a parameter is varied twice: {', '.join(names)}")
    source = ModelSource.read(source)    # read once: the workers and the fingerprint see this text
    base = base_model(source, variant, overrides)   # validates the base model early (shared with in-process work)
    ev.check_model(base)
    specs = list(axes or []) + list(distributions or [])
    _check_names(base, names, [getattr(sp, "unit_text", None) for sp in specs] if len(specs) == len(names) else ())
    path = path_note(base, names, fast) if type(ev).fast is not Evaluator.fast else \
        f"model rebuilt at every point ({type(ev).__name__} has no batched path)"
    head = header(names, ev.columns)
    # the model file's content, and that of the profile files its wheelsets read
    files = [digest for w in base.wheelsets for _, digest in w.profile_digests]
    stamp = fingerprint(points, source.digest, variant, overrides, names, ev.fingerprint() + [files])
    out = _Output(output, resume, overwrite, head, names, ev, stamp, points)
    try:
        return _run(out, source, names, points, ev, variant, overrides, fast, workers, scheduler, chunk, progress,
                    axes, distributions, base, path)
    finally:
        out.release()


def _run(out, source, names, points, ev, variant, overrides, fast, workers, scheduler, chunk, progress, axes,
         distributions, base, path) -> Study:
    """The body of :func:`run_study` once its output is locked and checked."""
    mask = np.ones(points.shape[0], dtype=bool)
    mask[list(out.done)] = False
    todo = np.flatnonzero(mask)
    chunks = [todo[i:i + chunk] for i in range(0, len(todo), chunk)]   # consecutive, or scattered on resume
    if workers is None:
        # in process while that takes about a second: a pool costs about that to start
        small = 1024 if path.startswith("parametric") else 128
        workers = 1 if len(todo) <= small else cores()
    results = StudyColumns(points.shape[0], ev.floats, [c for c in ev.columns if c not in ev.floats])
    for i, rec in out.done.items():
        results.put(i, rec)
    out.open()
    profiles = tuple(pair for w in base.wheelsets for pair in w.profile_digests)
    fast_points = _run_chunks(chunks, points, ev, (source, variant, overrides, names, fast, profiles), workers, scheduler,
                              results, out, progress, len(out.done))
    quantity = ev.columns[0]
    study = Study(names=list(names), points=points, columns=results,
                  speed_range=(ev.vmin, ev.vmax) if hasattr(ev, "vmax") else None, axes=axes,
                  distributions=distributions, model_name=base.name, operating_speed=base.speed,
                  evaluated=len(todo), computed_by=_path_count(path, fast_points, len(todo)), quantity=quantity,
                  order=tuple(ev.columns), units={n: parameter_unit(base, n) for n in names})
    out.finish(study)
    return study
