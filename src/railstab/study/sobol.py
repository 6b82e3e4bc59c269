"""Sobol' indices of a study's main quantity: one resumable study over Saltelli's points."""

from __future__ import annotations

import numpy as np

from ..errors import RequestError
from .design import Distribution, saltelli_points

__all__ = ["sobol_analysis", "sobol_from_outputs"]


def sobol_analysis(source, dists: list[Distribution], n: int, vmin: float | None = None, vmax: float | None = None,
                   *, seed=0, **kw):
    """First-order and total Sobol' indices of a study's main quantity (scipy.stats.sobol_indices on
    precomputed outputs, Saltelli 2010 / Jansen estimators; n(d + 2) evaluations, n a power of 2).

    The n(d + 2) points (:func:`saltelli_points`) are one study: written chunk by chunk to
    ``output`` and resumable with ``resume=True`` like any other.  Of the critical speed,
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
    from .runner import run_study

    study = run_study(source, names, saltelli_points(dists, n, seed), vmin, vmax, distributions=dists, **kw)
    bad = [s for s in study.statuses if s != "ok" and s not in ("stable-in-range", "unstable-at-low-end")]
    if bad:
        raise RequestError(f"{len(bad)} sampled points failed (e.g. {bad[0]}); Sobol' indices need a value "
                           "at every point: narrow the distributions")
    values = study.censored_speeds() if study.quantity == "critical_speed" else study.values
    first, total = sobol_from_outputs(values, n, d)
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
