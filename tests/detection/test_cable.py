"""Segmenting rendered colour photos: a coloured cable on a textured board."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
import pytest
from scipy.spatial import cKDTree

from data.errors import InputError
from data.render import cable_shadow, draw_cable
from data.types import Failure, FailureReason
from detection.cable import (
    CableColor,
    parse_color,
    segment_cable,
)
from detection.contrast import board_contrast
from detection.shadows import cast_shadows
from detection.trace import trace_mask
from tests.detection.drawing import BLUE, RED, T, board, curve, draw

FloatArray = npt.NDArray[np.float64]


def iou(a: npt.NDArray[np.bool_], b: npt.NDArray[np.bool_]) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


@pytest.mark.parametrize("color", ["red", "#d22828", "auto"])
def test_cable_on_textured_board(color: str) -> None:
    img = board()
    truth = draw(img, curve(), RED)
    mask = segment_cable(img, color)
    assert not isinstance(mask, Failure), mask
    assert mask.shape == truth.shape
    assert mask.dtype == np.bool_
    assert iou(mask, truth) > 0.75


def test_auto_picks_the_cable_not_the_board() -> None:
    img = board(seed=11)
    cv2.rectangle(img, (0, 0), (639, 60), (200, 90, 30), -1)  # a wide blue band: not a cable
    truth = draw(img, curve(y0=260), RED)
    mask = segment_cable(img, "auto")
    assert not isinstance(mask, Failure)
    assert iou(mask, truth) > 0.75


def test_wrong_colour_is_no_cable() -> None:
    img = board()
    draw(img, curve(), RED)
    out = segment_cable(img, "blue")
    assert isinstance(out, Failure)
    assert out.reason is FailureReason.NO_CABLE
    empty = segment_cable(board(), "auto")
    assert isinstance(empty, Failure)
    assert empty.reason is FailureReason.NO_CABLE


def test_two_cables_are_ambiguous_when_one_is_expected() -> None:
    img = board()
    draw(img, curve(0.0, 170), RED)
    draw(img, curve(0.5, 320), BLUE)
    out = segment_cable(img, "auto")
    assert isinstance(out, Failure)
    assert out.reason is FailureReason.AMBIGUOUS_CABLE
    img2 = board()
    draw(img2, curve(0.0, 150), RED)
    draw(img2, curve(0.0, 340), RED)
    same = segment_cable(img2, "red")
    assert isinstance(same, Failure)
    assert same.reason is FailureReason.AMBIGUOUS_CABLE
    both = segment_cable(img2, "red", max_cables=2)
    assert not isinstance(both, Failure)


def test_exclude_drops_pixels() -> None:
    img = board()
    truth = draw(img, curve(), RED)
    exclude = np.zeros(truth.shape, np.bool_)
    exclude[:, 300:325] = True  # a component lying on the cable
    mask = segment_cable(img, "red", exclude=exclude)
    assert not isinstance(mask, Failure)
    assert not (mask & exclude).any()
    assert iou(mask, truth & ~exclude) > 0.75


def test_colour_names() -> None:
    assert parse_color("auto") is None
    assert parse_color("Red") is CableColor.RED
    assert parse_color("gray") is CableColor.GREY
    assert parse_color("#ff8000") == (0, 128, 255)
    with pytest.raises(InputError, match=r"'mauve'.*red"):
        parse_color("mauve")
    with pytest.raises(InputError, match="shape"):
        segment_cable(np.zeros((10, 10), np.uint8), "red")


def white_board(seed: int = 5) -> npt.NDArray[np.uint8]:
    """A light near-white board with a soft light gradient and dark holes."""
    rng = np.random.default_rng(seed)
    ramp = np.linspace(0.0, 30.0, 640)[None, :, None]
    img = np.full((480, 640, 3), (215, 218, 222), np.float64) - ramp
    img = img + rng.normal(0, 4, img.shape)
    out = np.clip(img, 0, 255).astype(np.uint8)
    for x in range(40, 640, 80):
        for y in range(40, 480, 80):
            cv2.circle(out, (x, y), 3, (70, 70, 70), -1)
    return out


def draw_shaded(img: npt.NDArray[np.uint8], c: FloatArray, bgr: tuple[int, int, int],
                width: int = 11) -> npt.NDArray[np.bool_]:
    """Draw a cylinder-shaded cable with a cast shadow, as a light cable on a light board."""
    pts = np.round(c).astype(np.int32)
    cv2.polylines(img, [pts + np.int32(4)], False, (120, 120, 120), width, cv2.LINE_AA)  # shadow
    dark = tuple(int(0.6 * v) for v in bgr)
    cv2.polylines(img, [pts], False, dark, width, cv2.LINE_AA)  # the shaded side
    cv2.polylines(img, [pts - np.int32(1)], False, bgr, max(1, width // 2), cv2.LINE_AA)  # lit top
    truth = np.zeros(img.shape[:2], np.uint8)
    cv2.polylines(truth, [pts], False, 1, width)
    return truth > 0


def test_white_cable_on_white_board_by_contrast() -> None:
    img = white_board()
    truth = draw_shaded(img, curve(), (240, 240, 238))
    by_colour = segment_cable(img, "white")
    assert isinstance(by_colour, Failure)  # the board is white too
    mask = segment_cable(img, "white", contrast=True)
    assert not isinstance(mask, Failure), mask
    assert (mask & truth).sum() / truth.sum() > 0.7  # the cable (with its shadow) is found
    assert mask.sum() < 2.5 * truth.sum()  # not the board
    assert isinstance(segment_cable(white_board(), "white", contrast=True), Failure)


def test_curled_end_is_kept() -> None:
    img = board()
    truth = draw(img, curve(), RED)
    t = np.linspace(0.0, 4.0 * np.pi, 400)
    r = 12.0 + 2.6 * t  # a tight spiral of the cable's own width, cut off by a component
    spiral = np.stack([560 + r * np.cos(t), 100 + r * np.sin(t)], axis=1)
    curl = draw(img, spiral, RED)
    strict = segment_cable(img, "red", min_length_px=20, min_aspect=1.2, max_cables=None)
    assert not isinstance(strict, Failure)
    assert (strict & curl).sum() / curl.sum() > 0.8
    assert (strict & truth).sum() / truth.sum() > 0.9


def test_shaded_stretch_grows_from_the_cable() -> None:
    img = board()
    truth = draw(img, curve(), RED)
    shaded = truth.copy()
    shaded[:, :260] = False
    img[shaded] = (30, 30, 95)  # dark red: below the strict saturation / value window
    mask = segment_cable(img, "red")
    assert not isinstance(mask, Failure)
    assert (mask & shaded).sum() / shaded.sum() > 0.8


def test_two_colours_checked_without_tracing() -> None:
    img = board()
    draw(img, curve(0.0, 170), RED)
    draw(img, curve(0.5, 320), BLUE)
    out = segment_cable(img, "auto", count_paths=False)
    assert isinstance(out, Failure)
    assert out.reason is FailureReason.AMBIGUOUS_CABLE


def test_component_shadow_is_not_cable() -> None:
    # A clip (left out) casting a bar of shadow along its side, as wide as the cable: dark
    # only, along the component; the cable beside it has a lit side.
    img = white_board()
    exclude = np.zeros(img.shape[:2], np.bool_)
    exclude[300:340, 120:300] = True  # the clip, grown
    img[300:340, 120:300] = (60, 60, 64)
    shadow = np.zeros(img.shape[:2], np.uint8)
    shadow[340:347, 122:298] = 1
    soft = cv2.GaussianBlur(shadow.astype(np.float64), (0, 0), 1.5)
    img[:] = np.clip(img * (1.0 - 0.35 * soft)[..., None], 0, 255).astype(np.uint8)
    truth = draw_shaded(img, curve(y0=150.0), (240, 240, 238))
    mask = segment_cable(img, "white", contrast=True, exclude=exclude, max_cables=None,
                         min_length_px=20, extra_aspect=2.5)
    assert not isinstance(mask, Failure), mask
    assert (mask & truth).sum() / truth.sum() > 0.7
    assert (mask & (shadow > 0)).sum() < 0.05 * shadow.sum()


def test_contrast_cable_centre_is_between_its_sides() -> None:
    # The dark side and the cast shadow stand out of the board more than the lit side: the
    # mask must take the lit side too, or the centre is pulled towards the shadow.
    rng = np.random.default_rng(7)
    img = np.clip(np.full((480, 640, 3), 205.0) + rng.normal(0, 3, (480, 640, 3)), 0, 255
                  ).astype(np.uint8)
    c = curve()
    pts = np.round(c).astype(np.int32)
    cv2.polylines(img, [pts + np.int32(4)], False, (150, 150, 150), 11, cv2.LINE_AA)  # shadow
    cv2.polylines(img, [pts], False, (130, 130, 130), 11, cv2.LINE_AA)  # the shaded side
    cv2.polylines(img, [pts - np.int32(2)], False, (222, 222, 222), 5, cv2.LINE_AA)  # lit top
    mask = segment_cable(img, "white", contrast=True)
    assert not isinstance(mask, Failure), mask
    paths = trace_mask(mask)
    assert paths
    offset = cKDTree(c).query(paths[0].points_px)[0]
    assert float(np.median(offset)) < 3.0  # 6 px with the dark side and shadow alone


def test_cast_shadows_are_cut_off_the_cable() -> None:
    # Components (left out) cast soft shadows downwards, all the same way (one light); a
    # white cable runs through a clip whose shadow band joins the cable's two ends beside
    # it: the band must go (the trace would run round the clip through it), the cable stay.
    img = white_board()
    exclude = np.zeros(img.shape[:2], np.bool_)
    shadow = np.zeros(img.shape[:2], np.float64)
    pegs = [(x, y) for x in (80, 560) for y in (80, 220, 400)] + [(320, 420)]
    for x, y in pegs:
        cv2.circle(img, (x, y), 14, (60, 60, 64), -1)
        cv2.circle(exclude.view(np.uint8), (x, y), 18, 1, -1)
        cv2.rectangle(shadow, (x - 14, y), (x + 14, y + 30), 1.0, -1)
        cv2.circle(shadow, (x, y + 30), 14, 1.0, -1)
    img[300:320, 200:400] = (60, 60, 64)  # the clip, the cable runs through it
    exclude[296:324, 196:404] = True
    shadow[300:334, 200:400] = 1.0
    soft = cv2.GaussianBlur(shadow, (0, 0), 1.5)
    img[:] = np.clip(img * (1.0 - 0.4 * soft)[..., None], 0, 255).astype(np.uint8)
    left = np.stack([np.linspace(60, 200, 200), np.full(200, 310.0)], axis=1)
    right = np.stack([np.linspace(400, 520, 200), 310 - 60 * np.linspace(0, 1, 200) ** 2],
                     axis=1)
    truth = draw_shaded(img, left, (240, 240, 238)) | draw_shaded(img, right, (240, 240, 238))
    dark, _ = board_contrast(img, exclude, 0.13, 4)
    cast, _ = cast_shadows(dark < -20, exclude)
    band = np.zeros(img.shape[:2], np.bool_)
    band[326:334, 220:380] = True  # the clip's shadow beyond the grown clip, off the cable
    assert cast[band].mean() > 0.8
    for x, y in pegs:
        assert cast[y + 20:y + 30, x - 8:x + 8].mean() > 0.5  # a peg's shadow, past its rim
        assert not cast[y - 30:y - 19, x - 14:x + 14].any()  # nothing towards the light
    mask = segment_cable(img, "white", contrast=True, exclude=exclude, max_cables=None,
                         min_length_px=20, extra_aspect=2.5)
    assert not isinstance(mask, Failure), mask
    assert (mask & truth).sum() / truth.sum() > 0.7
    assert (mask & band).sum() < 0.05 * band.sum()


def test_short_contrast_cable_across_the_light_is_kept() -> None:
    # A short, nearly straight white cable lying across the light: its own cast shadow
    # widens it so much that neither its bounding box (length / width < 6) nor its hull (not
    # hollow) alone says cable; both together do.
    img = white_board()
    t = np.linspace(0.0, 1.0, 300)
    c = np.stack([200 + 110 * t + 4 * np.sin(2 * np.pi * t),
                  300 - 110 * t + 4 * np.sin(2 * np.pi * t)], axis=1)
    truth = draw_shaded(img, c, (240, 240, 238))
    mask = segment_cable(img, "white", contrast=True)
    assert not isinstance(mask, Failure), mask
    assert (mask & truth).sum() / truth.sum() > 0.7
    assert mask.sum() < 2.5 * truth.sum()


def test_contrast_cable_moved_off_its_shadow_onto_the_cable() -> None:
    # A white cylinder lit from one side at 60 degrees up: its lit top is no brighter than
    # the board, so the contrast mask is its dark side and cast shadow, off to one side
    # of the cable; the mask is moved back towards the light (where its highlights are).
    rng = np.random.default_rng(5)
    img = np.full((480, 640, 3), 224.0, np.float32) + rng.normal(0, 2, (480, 640, 3))
    c = curve()
    radius = np.full(len(c), 5.0)
    light = np.array([-0.6, -0.8])  # towards the light, image plane
    cable_shadow(img, c, radius, -7.0 * light, 0.4)
    draw_cable(img, c, radius, (232, 232, 228), light, np.radians(60.0), rng)
    photo = np.clip(img, 0, 255).astype(np.uint8)
    mask = segment_cable(photo, "white", contrast=True)
    assert not isinstance(mask, Failure), mask
    paths = trace_mask(mask)
    assert paths
    offset = cKDTree(c).query(paths[0].points_px)[0]
    assert float(np.median(offset)) < 4.0  # 6 px where it is not moved


def test_a_black_cable_in_bright_light_is_found_beyond_a_component() -> None:
    # Dark grey (V 70, in the loose black class only) but for a shaded stretch (V 30) on the
    # left; a component across it at x 250-270 parts the two: the grey stretch touches no
    # strict pixel, and is cable-shaped on its own.
    img = board()
    c = np.stack([60 + 520 * T, 200 + 80 * T**2], axis=1)
    truth = draw(img, c, (70, 70, 70))
    shaded = truth.copy()
    shaded[:, 200:] = False
    img[shaded] = (30, 30, 30)
    exclude = np.zeros(truth.shape, np.bool_)
    exclude[:, 250:270] = True
    mask = segment_cable(img, "black", exclude=exclude, max_cables=None)
    assert not isinstance(mask, Failure)
    grey = truth & ~exclude
    grey[:, :270] = False
    assert (mask & grey).sum() / grey.sum() > 0.9
    assert (mask & ~truth).sum() < 0.05 * truth.sum()  # not the board's dark holes
