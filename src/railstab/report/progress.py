"""A small progress bar on standard error, drawn only when it is a terminal."""

from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar"]


class ProgressBar:
    """``bar(done, total)`` redraws ``label [#####.....] 45% 450/1000 1.2 s``; silent when not a TTY.

    Parameters
    ----------
    label : str
    stream : file, optional
        Default ``sys.stderr``.
    enabled : bool, optional
        Default: whether ``stream`` is a terminal.
    width : int
        Characters of the bar.
    """

    def __init__(self, label: str, stream=None, enabled: bool | None = None, width: int = 30):
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.width = width
        self.start = time.perf_counter()
        self._shown = False

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        frac = min(max(done / total, 0.0), 1.0)
        fill = int(round(frac * self.width))
        elapsed = time.perf_counter() - self.start
        write = getattr(self.stream, "write_control", self.stream.write)   # the carriage return as it is
        write(f"\r{self.label} [{'#' * fill}{'.' * (self.width - fill)}] {frac:4.0%} "
                          f"{done}/{total} {elapsed:.1f} s")
        self.stream.flush()
        self._shown = True

    def close(self) -> None:
        if self.enabled and self._shown:
            self.stream.write("\n")
            self.stream.flush()
