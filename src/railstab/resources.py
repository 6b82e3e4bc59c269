"""What the machine offers a run: its cores and a memory budget, checked before work starts.

A request whose results would not fit in memory is refused with an estimate before any work
is done (a sweep of ten million speeds, a grid of 10^12 points), rather than failing after
minutes or pushing the machine into swap.
"""

from __future__ import annotations

import os

from .errors import RequestError

__all__ = ["cores", "memory_budget", "check_memory", "MEMORY_FRACTION"]

#: Share of the machine's physical memory one request may plan to hold.
MEMORY_FRACTION = 0.5


def cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):       # pragma: no cover - macOS, Windows
        return os.cpu_count() or 1


def memory_budget() -> int:
    """Bytes a request may plan to hold: :data:`MEMORY_FRACTION` of the physical memory (4 GB
    where the OS does not tell it)."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):   # pragma: no cover - not POSIX
        total = 8 * 2**30
    return int(MEMORY_FRACTION * total)


def check_memory(estimate: float, what: str, per_unit: float | None = None, unit: str = "") -> None:
    """Refuse a request whose results would take more than :func:`memory_budget`.

    Parameters
    ----------
    estimate : float
        Bytes the request would hold.
    what : str
        The request, named as the user gave it (``"--steps 10000000"``).
    per_unit : float, optional
        Bytes per unit of the request (a speed, a point), to say how many would fit.
    unit : str
        The name of that unit ("speeds", "points").

    Raises
    ------
    RequestError
    """
    budget = memory_budget()
    if estimate <= budget:
        return
    fits = f"; at most about {int(budget // per_unit):,} {unit} fit" if per_unit else ""
    raise RequestError(f"{what}: would need about {_size(estimate)} of memory, more than the "
                       f"{_size(budget)} a request may plan to hold on this machine{fits}")


def _size(b: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= scale:
            return f"{b / scale:.1f} {unit}"
    return f"{b / 1e3:.0f} kB"
