"""Tracing photos without a board: the cables of every colour, and of the table's own hue."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from detection.photo import trace_image
from tests.detection.drawing import BLUE, RED, T, board, curve, draw

FloatArray = npt.NDArray[np.float64]


def test_trace_image_follows_the_cable() -> None:
    img = board()
    c = curve()
    draw(img, c, RED)
    paths = trace_image(img, "auto")
    assert len(paths) == 1
    d, _ = cKDTree(c).query(paths[0].points_px)
    assert float(d.mean()) < 1.5
    assert trace_image(board(), "red") == []


def _table(bgr: tuple[int, int, int], seed: int = 4) -> npt.NDArray[np.uint8]:
    """A plain table in one colour, lit unevenly from the left, with sensor noise."""
    rng = np.random.default_rng(seed)
    light = 0.75 + 0.35 * np.arange(640) / 640
    img = np.full((480, 640, 3), bgr, np.float64) * light[None, :, None]
    return np.clip(img + rng.normal(0, 5, img.shape), 0, 255).astype(np.uint8)


def _covers(paths: list[FloatArray], c: FloatArray) -> bool:
    """Whether one path follows the 12 px wide curve from end to end.

    Within 1.5 px on average and 7 px at most (the drawn line's round caps reach 6 px past
    the curve's ends), and no point of the curve farther than 8 px from it.
    """
    for p in paths:
        d_path, _ = cKDTree(c).query(p)
        d_curve, _ = cKDTree(p).query(c)
        if d_path.mean() < 1.5 and d_path.max() < 7.0 and d_curve.max() < 8.0:
            return True
    return False


def test_trace_image_traces_cables_of_several_colours() -> None:
    # Three cables crossing one another: each colour is traced on its own, and the red one's
    # short stretch between the two crossing over it is kept.
    img = _table((150, 150, 150))
    curves = [np.stack([60 + 520 * T, 240 + 120 * np.sin(6 * T)], axis=1),
              np.stack([320 + 100 * np.sin(5 * T), 30 + 420 * T], axis=1),
              np.stack([80 + 480 * T, 60 + 380 * T ** 2], axis=1)]
    for c, bgr in zip(curves, [RED, BLUE, (40, 160, 40)], strict=True):
        draw(img, c, bgr, width=12)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 3
    assert all(_covers(paths, c) for c in curves)
    assert len(trace_image(img, "blue")) == 1


def test_trace_image_finds_a_cable_of_the_tables_hue() -> None:
    # An orange cable on a brown table: the orange class takes in the whole table, so the
    # cable is found by its colour standing out of the table's.
    img = _table((80, 120, 160))
    c = curve()
    draw(img, c, (0, 120, 255), width=12)
    assert trace_image(img, "orange") == []
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 1
    assert _covers(paths, c)
