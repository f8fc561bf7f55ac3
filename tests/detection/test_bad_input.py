"""Every bad input gives its typed failure, never a crash."""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt
import pytest

from data.board import BoardSpec, load_board
from data.camera import Camera, look_at_camera
from data.render import CABLE_COLOURS, Light, board_textures, draw_cable, table_texture, tex_from_mm
from data.types import Failure, FailureReason, FrameDetection
from detection.board import find_board
from detection.image import MAX_PIXELS, check_image
from detection.pipeline import Detector

U8 = npt.NDArray[np.uint8]
SIZE = (1280, 720)


@pytest.fixture(scope="module")
def board() -> BoardSpec:
    return load_board("nist-atb3")


def _camera(board: BoardSpec) -> Camera:
    return look_at_camera(board, SIZE, tilt_deg=12.0, tilt_azimuth_deg=40.0, roll_deg=20.0,
                          hfov_deg=60.0, fill=0.6)


def _photo(board: BoardSpec, cables: list[tuple[npt.NDArray[np.float64], str]], seed: int = 0,
           with_board: bool = True) -> U8:
    """Paint a table, optionally the board, and cables given as (path mm, colour name)."""
    rng = np.random.default_rng(seed)
    cam = _camera(board)
    img = table_texture(rng, SIZE).astype(np.float32)
    light = Light(0.8, math.radians(60.0))
    if with_board:
        s = 2.0
        base, over = board_textures(board, rng, s, light)
        M = cam.H_mm_to_px @ np.linalg.inv(tex_from_mm(board, s))
        for tex in (base, over):
            warped = cv2.warpPerspective(tex, M, SIZE, flags=cv2.INTER_LINEAR)
            a = warped[..., 3:4].astype(np.float32) / 255.0
            img = img * (1 - a) + warped[..., :3].astype(np.float32) * a
    for path_mm, colour in cables:
        px = cam.project(path_mm)
        draw_cable(img, px, np.full(len(px), 4.0), CABLE_COLOURS[colour], np.array([0.6, -0.8]),
                   light.elevation, rng)
    return np.clip(img, 0, 255).astype(np.uint8)


def _wave(y0: float, x0: float = 20.0, x1: float = 360.0) -> npt.NDArray[np.float64]:
    """A gently waving cable path (N, 2) mm from x0 to x1 around height y0."""
    x = np.linspace(x0, x1, 120)
    return np.stack([x, y0 + 8.0 * np.sin(x / 40.0)], axis=1)


# --- check_image ----------------------------------------------------------------------------


def _reason(res: object) -> FailureReason | None:
    return res.reason if isinstance(res, Failure) else None


def _textured(h: int = 120, w: int = 160) -> U8:
    rng = np.random.default_rng(1)
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_accepts_bgr_as_is() -> None:
    img = _textured()
    out = check_image(img)
    assert isinstance(out, np.ndarray)
    assert out is img


def test_grayscale_becomes_three_equal_channels() -> None:
    gray = _textured()[:, :, 0]
    out = check_image(gray)
    assert isinstance(out, np.ndarray)
    assert out.shape == (*gray.shape, 3)
    assert out.dtype == np.uint8
    assert np.array_equal(out[:, :, 0], gray)
    assert np.array_equal(out[:, :, 2], gray)
    one = check_image(gray[:, :, None])
    assert isinstance(one, np.ndarray)
    assert np.array_equal(one, out)


def test_sixteen_bit_is_scaled_down() -> None:
    img = _textured()
    out = check_image(img.astype(np.uint16) * 257)
    assert isinstance(out, np.ndarray)
    assert out.dtype == np.uint8
    assert np.array_equal(out, img)


def test_alpha_is_composited_over_black() -> None:
    img = _textured()
    alpha = np.full((*img.shape[:2], 1), 255, np.uint8)
    alpha[:, :40] = 0
    out = check_image(np.concatenate([img, alpha], axis=2))
    assert isinstance(out, np.ndarray)
    assert out.shape == img.shape
    assert np.array_equal(out[:, 40:], img[:, 40:])
    assert not out[:, :40].any()


def test_float_images_in_unit_and_byte_ranges() -> None:
    img = _textured()
    unit = check_image(img.astype(np.float32) / 255.0)
    byte = check_image(img.astype(np.float64))
    assert isinstance(unit, np.ndarray)
    assert isinstance(byte, np.ndarray)
    assert np.abs(unit.astype(int) - img).max() <= 1
    assert np.array_equal(byte, img)
    nan = img.astype(np.float32)
    nan[0, 0, 0] = np.nan
    assert _reason(check_image(nan)) is FailureReason.BAD_IMAGE


@pytest.mark.parametrize("shape", [(63, 500, 3), (500, 63), (10, 10, 3)])
def test_tiny_images(shape: tuple[int, ...]) -> None:
    assert _reason(check_image(np.zeros(shape, np.uint8))) is FailureReason.IMAGE_TOO_SMALL


def test_huge_image_is_rejected() -> None:
    huge = np.zeros((7000, 8000), np.uint8)  # 56 MP
    assert huge.size > MAX_PIXELS
    assert _reason(check_image(huge)) is FailureReason.IMAGE_TOO_LARGE
    # A broadcast view: the check looks at the shape only, and never touches 50 MP of data.
    view = np.broadcast_to(np.uint8(7), (9000, 9000, 3))
    assert _reason(check_image(view)) is FailureReason.IMAGE_TOO_LARGE


@pytest.mark.parametrize("value", [0, 255, 128])
def test_constant_frames_are_blank(value: int) -> None:
    assert _reason(check_image(np.full((480, 640, 3), value, np.uint8))) is \
        FailureReason.BLANK_IMAGE


@pytest.mark.parametrize("bad", [np.zeros((100, 100, 2), np.uint8),
                                 np.zeros((4, 100, 100, 3), np.uint8),
                                 np.zeros(100, np.uint8),
                                 np.zeros((100, 100, 3), np.complex64),
                                 [[1, 2], [3, 4]],
                                 "image.png"])
def test_wrong_dims_and_dtypes(bad: object) -> None:
    assert _reason(check_image(bad)) is FailureReason.BAD_IMAGE


# --- frames the detector cannot use ------------------------------------------------------------


def test_bad_frames_through_the_detector(board: BoardSpec) -> None:
    det = Detector(board)
    assert _reason(det.detect(np.zeros((720, 1280, 3), np.uint8))) is FailureReason.BLANK_IMAGE
    assert _reason(det.detect(np.full((720, 1280, 3), 255, np.uint8))) is \
        FailureReason.BLANK_IMAGE
    assert _reason(det.detect(np.zeros((32, 32, 3), np.uint8))) is \
        FailureReason.IMAGE_TOO_SMALL
    assert _reason(det.detect(np.zeros((7000, 8000), np.uint8))) is \
        FailureReason.IMAGE_TOO_LARGE


def test_table_only_is_no_board(board: BoardSpec) -> None:
    for seed in range(3):
        img = _photo(board, [], seed=seed, with_board=False)
        assert _reason(find_board(img, board)) is FailureReason.NO_BOARD
        assert _reason(Detector(board).detect(img)) is FailureReason.NO_BOARD


def test_no_cable(board: BoardSpec) -> None:
    img = _photo(board, [])
    assert _reason(Detector(board).detect(img)) is FailureReason.NO_CABLE


def test_one_cable_is_found(board: BoardSpec) -> None:
    """The control for the failures below: the same photo with one cable works."""
    res = Detector(board).detect(_photo(board, [(_wave(190.0), "red")]))
    assert isinstance(res, FrameDetection), res
    assert res.cable.points_mm is not None
    assert res.cable.length_mm is not None
    assert res.cable.length_mm > 250


def test_two_cables_are_ambiguous(board: BoardSpec) -> None:
    img = _photo(board, [(_wave(100.0), "red"), (_wave(270.0), "red")])
    assert _reason(Detector(board).detect(img)) is FailureReason.AMBIGUOUS_CABLE


def test_cable_entirely_off_the_board(board: BoardSpec) -> None:
    path = np.stack([np.full(80, -30.0), np.linspace(40.0, 340.0, 80)], axis=1)
    img = _photo(board, [(path, "red")])
    assert _reason(Detector(board).detect(img)) is FailureReason.CABLE_OFF_BOARD


def test_wrong_colour_hint(board: BoardSpec) -> None:
    img = _photo(board, [(_wave(190.0), "red")])
    assert _reason(Detector(board, color="green").detect(img)) is FailureReason.NO_CABLE


@pytest.mark.parametrize("kind", ["gray", "uint16", "bgra", "float"])
def test_converted_frames_never_crash(board: BoardSpec, kind: str) -> None:
    img = _photo(board, [(_wave(190.0), "red")])
    frame: npt.NDArray[np.generic]
    if kind == "gray":
        frame = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif kind == "uint16":
        frame = img.astype(np.uint16) * 257
    elif kind == "bgra":
        frame = cv2.cvtColor(img, cv2.COLOR_BGR2BGRA)
    else:
        frame = img.astype(np.float32) / 255.0
    res = Detector(board).detect(frame)
    if kind == "gray":  # no colour: the board is found, the red cable may not be
        assert isinstance(res, FrameDetection) or res.reason in (
            FailureReason.NO_CABLE, FailureReason.AMBIGUOUS_CABLE)
    else:
        assert isinstance(res, FrameDetection), res
