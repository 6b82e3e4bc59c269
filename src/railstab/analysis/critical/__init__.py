"""The critical speed: the lowest speed at which a physical eigenvalue reaches Re p = 0."""

from .search import CriticalSpeed, CriticalSpeedSolver, Crossing, critical_speed

__all__ = ["CriticalSpeed", "CriticalSpeedSolver", "Crossing", "critical_speed"]
