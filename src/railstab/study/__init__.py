"""Design studies: a quantity (the critical speed, the least damping) over parameter grids and samples.

The pipeline of a study, one module each: :mod:`~railstab.study.design` (grid axes, sampled
distributions and their points) -> :mod:`~railstab.study.parametric` (the model's matrices
as functions of the varied values) -> :mod:`~railstab.study.evaluate` (what a point computes:
evaluators) -> :mod:`~railstab.study.execute` (in process, a process pool, Dask) ->
:mod:`~railstab.study.store` (CSV/Parquet, resume, fingerprint) -> :mod:`~railstab.study.runner`
(:func:`run_study`) -> :mod:`~railstab.study.result` (:class:`Study`); Sobol' indices in
:mod:`~railstab.study.sobol`.
"""

from .design import Axis, Distribution, grid_points, parse_sample, parse_vary, saltelli_points, sample_points
from .evaluate import CriticalSpeeds, DampingCriterion, Evaluator, LeastDamping, NonlinearCriticalSpeeds
from .result import Study
from .runner import run_study
from .sobol import sobol_analysis, sobol_from_outputs
from .store import StudyColumns

__all__ = ["Axis", "CriticalSpeeds", "DampingCriterion", "Distribution", "Evaluator", "LeastDamping", "NonlinearCriticalSpeeds", "Study", "StudyColumns",
           "evaluate_points", "grid_points", "parse_sample", "parse_vary", "run_study", "saltelli_points",
           "sample_points", "sobol_analysis", "sobol_from_outputs"]


def evaluate_points(source, variant, overrides, names, points, vmin, vmax, tol=1e-6, first_index=0,
                    fast: bool = True, verify: int = 0):
    """Critical speeds at the given points: one record per point with the parameter values,
    critical_speed (m/s or None), frequency_hz, label, status, point (its index in the study),
    and ``_fast`` (True) where it was computed on the fast path."""
    from .execute import base_model

    ev = CriticalSpeeds(vmin, vmax, tol, verify)
    ev.check()
    recs = ev.evaluate(base_model(source, variant, overrides), names, points, use_fast=fast)
    for k, rec in enumerate(recs):
        rec["point"] = first_index + k
    return recs
