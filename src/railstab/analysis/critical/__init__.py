"""The critical speed: the lowest speed at which a physical eigenvalue reaches Re p = 0.

:mod:`~railstab.analysis.critical.engine` is the search, for one system or a stack of many;
:mod:`~railstab.analysis.critical.kernels` its numerical pieces (scan, Hermite, pairing);
:mod:`~railstab.analysis.critical.solver` the critical speed of a model, and
:mod:`~railstab.analysis.critical.result` its result objects.
"""

from .result import CriticalSpeed, Crossing
from .engine import SearchSettings, SystemSearch, search
from .solver import CriticalSpeedSolver, check_range, critical_speed

__all__ = ["CriticalSpeed", "CriticalSpeedSolver", "Crossing", "SearchSettings", "SystemSearch", "check_range",
           "critical_speed", "search"]
