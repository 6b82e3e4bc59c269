"""Design studies: critical speeds over parameter grids and samples, resumable, in parallel."""

from .study import (RESULT_COLUMNS, Axis, Distribution, Study, StudyColumns, evaluate_points, grid_points,
                    parse_sample, parse_vary, run_study, saltelli_points, sample_points, sobol_analysis,
                    sobol_from_outputs)

__all__ = ["RESULT_COLUMNS", "Axis", "Distribution", "Study", "StudyColumns", "evaluate_points", "grid_points",
           "parse_sample", "parse_vary", "run_study", "saltelli_points", "sample_points", "sobol_analysis",
           "sobol_from_outputs"]
