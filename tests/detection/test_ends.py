"""Tracing a cable's cut ends: the path ends in the middle of the cut, not at a corner."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from detection.trace import PHOTO_MASKS, trace_mask

FloatArray = npt.NDArray[np.float64]


def band(start: FloatArray, angle_deg: float, length: float, halfwidth: float
         ) -> tuple[npt.NDArray[np.bool_], FloatArray]:
    """Return a (300, 300) bool mask of a straight band cut square at both ends, and its ends.

    The ends are (2, 2) float64 pixel (x, y), the middles of the two cuts.
    """
    d = np.array([np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))])
    yy, xx = np.mgrid[0:300, 0:300].astype(np.float64)
    along = (xx - start[0]) * d[0] + (yy - start[1]) * d[1]
    across = -(xx - start[0]) * d[1] + (yy - start[1]) * d[0]
    mask = (np.abs(across) <= halfwidth) & (along >= 0.0) & (along <= length)
    return mask, np.stack([start, start + length * d])


# A square cut's skeleton forks to its corners and one fork survives pruning: traced along
# it, the path ended 1.6 to 3.7 px off the cut's middle at these angles.
@pytest.mark.parametrize("angle_deg", [10.0, 37.0, 60.0])
def test_square_cut_ends_in_its_middle(angle_deg: float) -> None:
    mask, ends = band(np.array([60.3, 60.6]), angle_deg, 150.0, 3.7)
    paths = trace_mask(mask, params=PHOTO_MASKS)
    assert len(paths) == 1
    pts = paths[0].points_px
    if np.hypot(*(pts[0] - ends[0])) > np.hypot(*(pts[-1] - ends[0])):
        pts = pts[::-1]
    err = np.hypot(*(pts[[0, -1]] - ends).T)
    assert err.max() <= 1.25, f"end errors {err.round(2)!r} px at {angle_deg} deg"
