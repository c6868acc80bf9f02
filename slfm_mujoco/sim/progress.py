"""A dependency-free progress bar on stderr, shown only once a job has run for a second."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress(total, "simulate") as bar: bar.update(k)``.

    On a terminal the bar redraws in place at most 10 times a second; otherwise it prints a
    line at each quarter. Nothing is shown for jobs that finish within ``delay`` seconds.
    """

    def __init__(self, total: int, label: str, enabled: bool = True, delay: float = 1.0) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.enabled = enabled
        self.delay = delay
        self.stream = sys.stderr
        self._tty = self.stream.isatty()
        self._start = time.perf_counter()
        self._last = 0.0
        self._quarter = 0
        self._shown = False

    def __enter__(self) -> Progress:
        return self

    def update(self, done: int) -> None:
        """Report that ``done`` of ``total`` units are finished."""
        if not self.enabled:
            return
        now = time.perf_counter()
        elapsed = now - self._start
        if elapsed < self.delay:
            return
        frac = min(done / self.total, 1.0)
        if self._tty:
            if now - self._last < 0.1 and done < self.total:
                return
            self._last = now
            filled = int(30 * frac)
            eta = elapsed * (1 - frac) / frac if frac > 0 else 0.0
            self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] "
                              f"{100 * frac:5.1f}%  {elapsed:5.1f}s elapsed, {eta:5.1f}s left")
            self.stream.flush()
            self._shown = True
        elif int(4 * frac) > self._quarter:
            self._quarter = int(4 * frac)
            self.stream.write(f"{self.label}: {100 * frac:.0f}% ({elapsed:.1f}s)\n")
            self.stream.flush()

    def __exit__(self, *exc) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
