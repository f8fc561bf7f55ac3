"""Tracing instance masks: one path per instance, its pieces joined under the others."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
import pytest
from scipy.spatial import cKDTree

from data.types import Centreline
from detection.instances import _unrepeated, trace_instances
from detection.joins import join_pieces
from tests.detection.drawing import dense

FloatArray = npt.NDArray[np.float64]

# Two thick cables crossing twice at shallow angles, the first mostly under the second
# (bench/trace.py --instances, 640x480 seed 0, the 2-3 group's mask 28, simplified to 1 px):
# (width px, (x, y) points).
UNDER = (39, [[226, 62], [238, 88], [269, 142], [279, 167], [283, 183], [285, 199], [285, 215],
              [282, 231], [271, 258], [253, 282], [232, 300], [173, 344], [157, 361], [144, 377],
              [132, 398], [125, 421], [121, 447], [120, 479]])
OVER = (34, [[104, 478], [133, 448], [159, 410], [182, 366], [199, 316], [209, 272], [215, 227],
             [217, 187], [218, 104], [221, 68], [228, 32], [241, 1]])


def _follows(path: FloatArray, cable: FloatArray, tol: float) -> bool:
    """Whether the path covers the cable end to end (97 % of each within ``tol`` of the other,
    bench/trace.py's test)."""
    there = np.mean(cKDTree(cable).query(path)[0] <= tol)
    back = np.mean(cKDTree(path).query(cable)[0] <= tol)
    return bool(there >= 0.97 and back >= 0.97)


def test_a_cable_under_another_comes_back_as_one_path() -> None:
    labels = np.zeros((480, 640), np.int32)
    for k, (width, pts) in enumerate((UNDER, OVER)):
        cv2.polylines(labels, [np.asarray(pts, np.int32)], False, k + 1, width)
    paths = trace_instances(labels)
    assert len(paths) == 2  # three before: the lower cable in two pieces
    for width, pts in (UNDER, OVER):
        cable = dense(pts)
        cable = cable[(cable[:, 0] < 640) & (cable[:, 1] < 480)]
        assert any(_follows(p.points_px, cable, width / 2) for p in paths)


@pytest.mark.parametrize("scale", [1, 3])
def test_a_cable_lying_under_another_along_a_curve_is_followed_under_it(scale: int) -> None:
    # The lower cable runs under the upper one (a wave) for 300 px: it is led along the
    # upper one's middle, not by a curve from its visible ends cutting across. At 1920 x 1440
    # the map is traced shrunk, the paths in its own pixels.
    x = np.arange(0.0, 640.0)
    wave = np.stack([x, 240 + 80 * np.sin(2 * np.pi * x / 640)], axis=1)
    lead_in = np.stack([np.linspace(30, 150, 120), np.linspace(wave[150, 1] - 200,
                                                              wave[150, 1], 120)], axis=1)
    lead_out = np.stack([np.linspace(450, 550, 100), np.linspace(wave[450, 1],
                                                                wave[450, 1] + 200, 100)], axis=1)
    under = scale * np.concatenate([lead_in, wave[150:451], lead_out])
    labels = np.zeros((480 * scale, 640 * scale), np.int32)
    cv2.polylines(labels, [np.round(under).astype(np.int32)], False, 1, 20 * scale)
    cv2.polylines(labels, [np.round(scale * wave).astype(np.int32)], False, 2, 30 * scale)
    paths = trace_instances(labels)
    assert len(paths) == 2
    assert any(_follows(p.points_px, under, 10.0 * scale) for p in paths)  # not before


def _piece(x0: float, x1: float, y: float) -> Centreline:
    pts = np.stack([np.linspace(x0, x1, 60), np.full(60, y)], axis=1)
    return Centreline(pts, None, abs(x1 - x0), None, 0.9)


def test_pieces_are_joined_over_what_hides_them_not_across_the_background() -> None:
    cover = np.zeros((200, 400), bool)
    cover[90:111, 20:150] = True  # the cable, 20 px wide, on the left
    cover[90:111, 250:380] = True  # and on the right
    left, right = _piece(30, 140, 100), _piece(380 - 10, 260, 100)  # the right one reversed
    assert len(join_pieces([left, right], cover, 20.0)) == 2  # 110 px of background between
    cover[40:160, 150:250] = True  # another cable over the gap
    near = np.zeros_like(cover)
    near[:, 120:280] = True  # where ends may join: the left piece's end only
    assert len(join_pieces([left, right], cover, 20.0, ends_at=near & (np.arange(400) < 200))) == 2
    joined = join_pieces([left, right], cover, 20.0, ends_at=near)
    assert len(joined) == 1
    xy = joined[0].points_px
    assert xy[0, 0] == 30.0
    assert xy[-1, 0] == 370.0
    assert np.all(np.diff(xy[:, 0]) > 0)  # straight on through, the right piece turned round
    assert np.abs(xy[:, 1] - 100).max() < 1.0
    assert joined[0].length_px == 340.0


def test_an_instances_piece_along_its_longer_path_is_dropped() -> None:
    long, along, apart = _piece(10, 290, 50), _piece(100, 140, 53), _piece(100, 140, 80)
    kept = _unrepeated([along, long, apart], 10.0)
    assert len(kept) == 2
    assert kept[0] is long
    assert kept[1] is apart
