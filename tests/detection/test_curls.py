"""Tracing curled cable tips drawn in code: a tip that crosses its own strand near its end."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from detection.trace import PHOTO_MASKS, TraceParams, trace_mask
from tests.detection.test_trace import loop, render, self_crossing

FloatArray = npt.NDArray[np.float64]


def curl_past_crossing(sticks_out: float) -> FloatArray:
    """Return ``loop()`` cut ``sticks_out`` px past its self-crossing, on its second pass."""
    c = loop()
    half = len(c) // 2
    j = half + int(np.argmin(np.hypot(*(c[half:] - self_crossing(c)).T)))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(c, axis=0).T))])
    out: FloatArray = c[: int(np.searchsorted(s, s[j] + sticks_out))]
    return out


@pytest.mark.parametrize("params", [None, PHOTO_MASKS], ids=["masks", "photo_masks"])
@pytest.mark.parametrize(("width", "out"), [(8, 1.1), (8, 1.3), (10, 1.1), (10, 1.3)])
def test_tip_just_past_its_own_crossing_is_reached(params: TraceParams | None, width: int,
                                                  out: float) -> None:
    # The tip sticks out past the strand it crosses by less than the spur limit: its branch
    # is pruned, and the path used to stop in the crossing, 1.2-2 widths short of the tip.
    c = curl_past_crossing(out * width)
    (p,) = trace_mask(render([c], width), params=params)
    tip = c[-1]
    gap = min(float(np.hypot(*(q - tip))) for q in (p.points_px[0], p.points_px[-1]))
    assert gap <= 0.5 * width + 2.0  # the drawn line's round cap reaches a half width on


@pytest.mark.parametrize("width", [6, 10, 14])
def test_tip_ending_in_its_own_crossing_stays_there(width: int) -> None:
    # Nothing sticks out: the path is not run on along the strand the tip lies on.
    c = curl_past_crossing(0.0)
    (p,) = trace_mask(render([c], width))
    tip = c[-1]
    gap = min(float(np.hypot(*(q - tip))) for q in (p.points_px[0], p.points_px[-1]))
    assert gap <= 0.5 * width + 2.0
