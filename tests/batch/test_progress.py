"""The progress bar of the long commands."""

from __future__ import annotations

import io

from batch.progress import ProgressBar


def test_bar_counts_and_estimates_time_left() -> None:
    out = io.StringIO()
    bar = ProgressBar(4, "experiments", enabled=True, stream=out)
    bar.update(1)
    bar.update(0, 1)
    line = bar.line()
    assert line.startswith("[" + "#" * 14 + "-" * 14 + "]")  # half done
    assert "2/4 experiments" in line
    assert "1 failed" in line
    assert line.endswith(" left")
    bar.close()
    drawn = out.getvalue()
    assert drawn.count("\r") == 2  # redrawn in place, once per update
    assert drawn.endswith("\n")


def test_unknown_total_and_disabled() -> None:
    out = io.StringIO()
    bar = ProgressBar(None, "frames", enabled=True, stream=out)
    bar.update(3)
    assert bar.line().startswith("3 frames, 0 failed, ")
    assert "left" not in bar.line()
    quiet = io.StringIO()
    off = ProgressBar(10, "frames", enabled=False, stream=quiet)
    off.update(5)
    off.close()
    assert quiet.getvalue() == ""
    assert off.done == 5
