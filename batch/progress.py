"""A one-line progress bar for the long commands (``batch run``, ``batch simulate``)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

#: Characters of the bar itself.
BAR_WIDTH = 28


class ProgressBar:
    """Redraw one line on a terminal: bar (when the total is known), counts, rate, time left.

    Nothing is written when not ``enabled`` (output to a file or a pipe: the commands log
    a line per item there instead).

    Args:
        total: items expected, or None when unknown (a bag streamed message by message).
        unit: what an item is, plural ("frames", "experiments").
    """

    def __init__(self, total: int | None, unit: str, *, enabled: bool,
                 stream: TextIO | None = None) -> None:
        self.total, self.unit, self.enabled = total, unit, enabled
        self.stream = sys.stderr if stream is None else stream
        self.done = self.failed = 0
        self.t0 = time.perf_counter()

    def update(self, n_ok: int = 0, n_failed: int = 0) -> None:
        """Count finished items (ok and failed) and redraw."""
        self.done += n_ok + n_failed
        self.failed += n_failed
        if self.enabled:
            self.stream.write("\r" + self.line() + " ")
            self.stream.flush()

    def line(self) -> str:
        """Return the line as drawn now."""
        elapsed = max(time.perf_counter() - self.t0, 1e-9)
        rate = self.done / elapsed
        bar = ""
        if self.total:
            filled = round(BAR_WIDTH * min(self.done, self.total) / self.total)
            bar = "[" + "#" * filled + "-" * (BAR_WIDTH - filled) + "] "
            parts = [f"{self.done}/{self.total} {self.unit}"]
        else:
            parts = [f"{self.done} {self.unit}"]
        parts.append(f"{self.failed} failed")
        parts.append(f"{rate:.1f}/s" if rate >= 1 else f"{elapsed / max(self.done, 1):.1f} s each")
        if self.total and self.done:
            parts.append(f"{_clock(elapsed / self.done * max(self.total - self.done, 0))} left")
        return bar + ", ".join(parts)

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"
