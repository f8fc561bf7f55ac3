"""Tracing photos without a board: the cables of every colour, and of the table's own hue."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from detection.photo import trace_image, trace_large_mask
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


def _big_photo(scale: int, width: int) -> tuple[npt.NDArray[np.uint8], list[FloatArray]]:
    """Three cables crossing on a grey table, drawn ``scale`` times the 640 x 480 size."""
    img = _table((150, 150, 150))
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    curves = [scale * np.stack([60 + 520 * T, 240 + 120 * np.sin(6 * T)], axis=1),
              scale * np.stack([320 + 100 * np.sin(5 * T), 30 + 420 * T], axis=1),
              scale * np.stack([80 + 480 * T, 60 + 380 * T ** 2], axis=1)]
    for c, bgr in zip(curves, [RED, BLUE, (40, 160, 40)], strict=True):
        draw(img, c, bgr, width=width)
    return img, curves


def test_a_large_photo_is_traced_at_the_working_size_in_its_own_pixels() -> None:
    # 3840 x 2880 (11 MP, 4-6 s at full size) is traced at 1280 x 960; the paths are in the
    # photo's pixels, within a pixel of the 30 px wide cables on average (0.93 px, with
    # pixel centres mapped as the resize puts them; scaled only by the size, 1.19 px).
    img, curves = _big_photo(6, 30)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 3
    errors = [min(float(cKDTree(c).query(p)[0].mean()) for p in paths) for c in curves]
    assert np.mean(errors) < 1.0
    assert max(errors) < 1.5
    for c in curves:
        assert min(float(cKDTree(p).query(c)[0].max()) for p in paths) < 4.0


def test_cables_too_thin_at_the_working_size_are_traced_at_the_photos_own() -> None:
    # 3 px wide in a 2560 x 1920 photo: 1.5 px at the working size, where no cable is found.
    img, curves = _big_photo(4, 3)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 3
    assert all(_covers(paths, c) for c in curves)


def test_a_large_mask_is_traced_shrunk_in_its_own_pixels() -> None:
    # A 3840 x 2880 mask of three crossing 30 px cables (1.2 s at full size here) is traced
    # at 1280 x 960: one path per cable, within a pixel of it in the mask's own pixels.
    img, curves = _big_photo(6, 30)
    mask = np.zeros(img.shape[:2], np.uint8)
    for c in curves:
        cv2.polylines(mask, [np.round(c).astype(np.int32)], False, 1, 30)
    paths = [p.points_px for p in trace_large_mask(mask > 0)]
    assert len(paths) == 3
    for c in curves:
        assert min(float(cKDTree(c).query(p)[0].mean()) for p in paths) < 1.0
        assert min(float(cKDTree(p).query(c)[0].max()) for p in paths) < 4.0
