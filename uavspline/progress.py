"""A tiny progress bar on stderr: items done / total and the rate.

Used for anything that can take seconds (mission transfers, long smoothing runs). Silent
when stderr is not a terminal or when ``quiet`` is set, so logs, pipes and tests stay clean.

Example
-------
>>> with Progress(total=529, label="upload") as bar:   # doctest: +SKIP
...     for i in range(529):
...         bar.update(i + 1)
"""
from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """A one-line ``label [#####.....] done/total  rate/s`` bar, redrawn in place.

    Parameters
    ----------
    total : int
        Number of items expected (0 is allowed: the bar then shows only the label).
    label : str
        Shown before the bar (e.g. ``"upload"``).
    quiet : bool
        Never draw.
    stream : text stream or None
        Where to draw; ``sys.stderr`` by default. Nothing is drawn unless it is a TTY.
    min_interval_s : float
        Redraw at most this often (the last update is always drawn on close).
    """

    def __init__(self, total: int, label: str = "", quiet: bool = False,
                 stream: TextIO | None = None, min_interval_s: float = 0.1, width: int = 30):
        self.total = max(0, int(total))
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = (not quiet) and bool(isatty and isatty())
        self.min_interval_s = float(min_interval_s)
        self.width = int(width)
        self.done = 0
        self._t0 = time.monotonic()
        self._last_draw = 0.0
        self._drawn = False

    @property
    def rate_per_s(self) -> float:
        """Items per second since the bar was created."""
        dt = time.monotonic() - self._t0
        return self.done / dt if dt > 0 else 0.0

    def render(self) -> str:
        """The bar's text (without the carriage return)."""
        if self.total > 0:
            frac = min(1.0, self.done / self.total)
            fill = int(round(frac * self.width))
            bar = "#" * fill + "." * (self.width - fill)
            return f"{self.label} [{bar}] {self.done}/{self.total}  {self.rate_per_s:.0f}/s"
        return f"{self.label} {self.done}  {self.rate_per_s:.0f}/s"

    def update(self, done: int, total: int | None = None) -> None:
        """Set the number of items done (and optionally a new total); redraw if due."""
        self.done = int(done)
        if total is not None:
            self.total = max(0, int(total))
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last_draw >= self.min_interval_s or self.done >= self.total:
            self._draw()
            self._last_draw = now

    def _draw(self) -> None:
        self.stream.write("\r" + self.render() + "\x1b[K")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Draw the final state and end the line (only if anything was drawn)."""
        if self.enabled:
            self._draw()
            self.stream.write("\n")
            self.stream.flush()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
