"""Running a study: points in chunks, in process or in parallel, written as they finish, resumable.

Points are processed in chunks; each finished chunk is appended to the output in point
order (:mod:`railstab.study.store`), so a study killed at any moment keeps every chunk
written and ``resume=True`` completes it without recomputing them.  One bad point (unstable
at the low end, a value the model refuses) is recorded with its status and never stops the
study.  A few chunks per worker are in flight at a time, so memory stays bounded for studies
of millions of points.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from ..errors import ModelError, RequestError
from .evaluate import CriticalSpeeds, Evaluator, path_note
from .execute import base_model, evaluate_chunk, executor
from .result import Study
from .store import StudyColumns, fingerprint, header, parquet_to_csv, read_done, row, write_parquet

__all__ = ["run_study"]


class _Output:
    """The output file of a study: the fingerprint beside it, the rows already there, the writer."""

    def __init__(self, output, resume: bool, head, names, evaluator: Evaluator, stamp: str):
        self.names, self.ev, self.head = names, evaluator, head
        self.path = Path(output) if output else None
        self.parquet = None
        self.done: dict[int, dict] = {}
        self.fh = self.writer = None
        if self.path is None:
            return
        if not self.path.parent.exists():
            raise RequestError(f"--output: the folder {str(self.path.parent)!r} does not exist")
        if self.path.suffix.lower() == ".parquet":
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise RequestError("Parquet output needs pyarrow: pip install pyarrow (or write a .csv)") from None
            # chunks go to a CSV beside it as they finish (resumable); the Parquet file is written when
            # every point is done
            self.parquet, self.path = self.path, self.path.with_name(self.path.name + ".partial.csv")
        elif self.path.suffix.lower() != ".csv":
            raise RequestError(f"--output: expected a .csv or .parquet file, got {str(self.path)!r}")
        final = self.parquet or self.path
        side = final.with_name(final.name + ".study")
        cols = (names, evaluator.columns, evaluator.floats)
        if self.parquet is not None and resume and self.parquet.exists() and not self.path.exists():
            if not side.exists() or side.read_text().strip() != stamp:
                raise RequestError(f"--resume: {self.parquet} was written by another study; remove it or drop "
                                   "--resume")
            parquet_to_csv(self.parquet, self.path, head, *cols)   # a finished study: nothing left to compute
        if resume and self.path.exists():
            if not side.exists() or side.read_text().strip() != stamp:
                raise RequestError(f"--resume: {self.path} was written by another study (other points, seed, "
                                   "design, range, tolerance, settings or model); remove it or drop --resume")
            self.done = read_done(self.path, head, *cols)
        elif self.path.exists() and not resume:
            self.path.unlink()
        side.write_text(stamp + "\n")

    def open(self) -> None:
        if self.path is None:
            return
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.fh = open(self.path, "a", newline="", encoding="utf-8")
        self.writer = csv.writer(self.fh, lineterminator="\n")
        if new:
            self.writer.writerow(self.head)
            self.fh.flush()

    def write(self, recs) -> None:
        if self.fh is None:
            return
        for rec in recs:
            self.writer.writerow(row(rec, self.names, self.ev.columns, self.ev.floats))
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()

    def finish(self, study: Study) -> None:
        if self.parquet is not None:
            write_parquet(self.parquet, study.names, study.points, study.columns, self.ev.columns)
            self.path.unlink(missing_ok=True)


def _run_chunks(chunks, points, evaluator, args, workers, scheduler, results, out, progress, done_count) -> int:
    """Submit the chunks (a few per worker in flight), write them in study order as they finish;
    the number of points computed on the fast path."""
    source, variant, overrides, names, fast = args
    submit, first_done, close, slots = executor(workers, scheduler)
    fast_points = 0
    try:
        window = max(4 * slots, 2)
        inflight: dict = {}
        submitted = finished = next_chunk = 0
        pending: dict[int, list] = {}
        while submitted < len(chunks) or inflight:
            while submitted < len(chunks) and len(inflight) < window:
                c = chunks[submitted]
                fut = submit(evaluate_chunk, evaluator, source, variant, list(overrides), list(names),
                             points[c].tolist(), c.tolist(), fast)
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
    finally:
        close()
        out.close()
    return fast_points


def _path_count(note: str, fast_points: int, computed: int) -> str:
    if not note.startswith("parametric") or not computed:
        return note
    if fast_points == computed:
        return "parametric fast path (every point computed)"
    return (f"parametric fast path for {fast_points} of {computed} points computed (the others rebuilt one by "
            "one: values the model might refuse, another rank of L, or a failed batch)")


def _check_names(base, names, unit_texts=()) -> None:
    """Every name must be a parameter or a key path of the model (a bad value is a point's error,
    a bad name is the request's); a value given with units must have the parameter's dimension."""
    from ..model.files import apply_override, copy_tree

    for n in names:
        apply_override(copy_tree(base.raw), n, 0.0, "--vary/--sample")
    for n, text in zip(names, unit_texts):
        if text:
            try:
                base.with_overrides([(n, text)])
            except ModelError as exc:
                if "dimension" in exc.message or "expected a" in exc.message:
                    raise RequestError(f"--vary/--sample {n}: {text!r}: {exc.message}") from None


def run_study(source, names: list[str], points: np.ndarray, vmin: float | None = None, vmax: float | None = None,
              *, variant=None, overrides=(), tol: float = 1e-6, output: str | Path | None = None,
              resume: bool = False, workers: int | None = None, scheduler: str | None = None, chunk: int = 256,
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
    vmin, vmax : float
        Speed range of the critical-speed search, m/s (the default evaluator).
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
        Keep the points already in ``output`` and compute only the others.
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
    ev = evaluator if evaluator is not None else CriticalSpeeds(vmin, vmax, tol, verify)
    ev.check()
    points = np.atleast_2d(np.asarray(points, dtype=float))
    if points.shape[1] != len(names):
        raise RequestError("each point needs one value per parameter")
    if workers is not None and workers < 1:
        raise RequestError(f"--workers: expected 1 or more, got {workers}")
    if len(set(names)) != len(names):
        raise RequestError(f"a parameter is varied twice: {', '.join(names)}")
    base = base_model(source, variant, overrides)   # validates the base model early (shared with in-process work)
    specs = list(axes or []) + list(distributions or [])
    _check_names(base, names, [getattr(sp, "unit_text", None) for sp in specs] if len(specs) == len(names) else ())
    path = path_note(base, names, fast)
    head = header(names, ev.columns)
    stamp = fingerprint(points, source, variant, overrides, names, ev.fingerprint())
    out = _Output(output, resume, head, names, ev, stamp)
    mask = np.ones(points.shape[0], dtype=bool)
    mask[list(out.done)] = False
    todo = np.flatnonzero(mask)
    chunks = [todo[i:i + chunk] for i in range(0, len(todo), chunk)]   # consecutive, or scattered on resume
    if workers is None:
        # in process while that takes about a second: a pool costs about that to start
        small = 1024 if path.startswith("parametric") else 128
        workers = 1 if len(todo) <= small else (os.cpu_count() or 1)
    results = StudyColumns(points.shape[0], ev.floats, [c for c in ev.columns if c not in ev.floats])
    for i, rec in out.done.items():
        results.put(i, rec)
    out.open()
    fast_points = _run_chunks(chunks, points, ev, (str(source), variant, overrides, names, fast), workers, scheduler,
                              results, out, progress, len(out.done))
    quantity = ev.columns[0]
    study = Study(names=list(names), points=points, columns=results,
                  speed_range=(ev.vmin, ev.vmax) if isinstance(ev, CriticalSpeeds) else None, axes=axes,
                  distributions=distributions, model_name=base.name, operating_speed=base.speed,
                  evaluated=len(todo), path=_path_count(path, fast_points, len(todo)), quantity=quantity,
                  order=tuple(ev.columns))
    out.finish(study)
    return study
