"""Where a study's chunks run: in process, on a local process pool, or on a Dask cluster.

Each executor is ``(submit(fn, *args) -> future, first_done(futures) -> one finished future,
close(), slots)``; ``slots`` is the number of chunks computed at once.
"""

from __future__ import annotations

import os

from ..errors import RequestError

__all__ = ["executor", "evaluate_chunk"]


def executor(workers: int, scheduler: str | None):
    """The executor of a study: Dask at ``scheduler``, else ``workers`` local processes (in process for 1)."""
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


_BASES: dict = {}


def base_model(source, variant, overrides):
    """The study's base model, loaded once per process (and again when its file changed)."""
    from pathlib import Path

    from ..model import load_model

    path = Path(str(source))
    stamp = path.stat().st_mtime_ns if path.exists() else None   # an edited file is read again
    key = (str(source), stamp, variant, tuple((k, repr(v)) for k, v in overrides))
    hit = _BASES.get(key)      # never read back after clear(): threads of a Dask worker share it
    if hit is None:
        hit = load_model(source, variant=variant, overrides=list(overrides))
        _BASES.clear()
        _BASES[key] = hit
    return hit


def evaluate_chunk(evaluator, source, variant, overrides, names, values, indices, fast=True):
    """One chunk of a study (a picklable function: it runs in workers): the evaluator's records,
    each with its ``point``."""
    base = base_model(source, variant, overrides)
    recs = evaluator.evaluate(base, names, values, use_fast=fast)
    for rec, i in zip(recs, indices):
        rec["point"] = i
    return recs
