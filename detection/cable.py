"""Segment a cable by colour in a BGR photo.

A colour is a name (``CableColor``), a hex ``"#rrggbb"``, or ``"auto"``: the colour class
whose pixels form the most elongated, thin components (a cable is long and narrow; the board,
the background and the components are not). A white, grey or black cable on a light board
is found by contrast instead (``detection.contrast``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from enum import StrEnum
from functools import cache
from itertools import product

import cv2
import numpy as np

from data.errors import InputError
from data.types import Failure, FailureReason
from detection.contrast import segment_by_contrast
from detection.pieces import (
    HULL_RATIO,
    SQUARE3,
    BoolArray,
    Parts,
    UInt8Array,
    cable_like,
    clean_parts,
    grow,
    window,
)
from detection.trace import PHOTO_MASKS, trace_mask


class CableColor(StrEnum):
    """The named cable colours (OpenCV HSV classes)."""

    RED = "red"
    ORANGE = "orange"
    YELLOW = "yellow"
    GREEN = "green"
    CYAN = "cyan"
    BLUE = "blue"
    PURPLE = "purple"
    PINK = "pink"
    BLACK = "black"
    WHITE = "white"
    GREY = "grey"


#: A colour class: a named one or a (b, g, r) triple (``parse_color``).
Colour = CableColor | tuple[int, int, int]

#: Hue windows (OpenCV hue, 0..180) of the saturated colours; red wraps around 0.
_HUES: dict[CableColor, tuple[tuple[int, int], ...]] = {
    CableColor.RED: ((0, 8), (170, 180)),
    CableColor.ORANGE: ((8, 20),),
    CableColor.YELLOW: ((20, 35),),
    CableColor.GREEN: ((35, 85),),
    CableColor.CYAN: ((85, 100),),
    CableColor.BLUE: ((100, 130),),
    CableColor.PURPLE: ((130, 150),),
    CableColor.PINK: ((150, 170),),
}
_MIN_SAT = 90
_MIN_VAL = 50
#: The loose window (hysteresis): hue widened by this each side, lower saturation and value.
_LOOSE_HUE = 6
_LOOSE_SAT = 55
_LOOSE_VAL = 30
#: The loose window is looked at in the strict mask's bounding box grown by this (px).
_GROW_MARGIN_PX = 64
_HEX = re.compile(r"^#[0-9a-fA-F]{6}$")


@dataclass(frozen=True)
class _Candidate:
    cls: Colour
    mask: BoolArray
    score: float  # estimated length of the cable-like components, px
    share: float  # the cable-like components' share of the class's pixels
    parts: Parts  # the class's cleaned pieces, for filtering again by other rules


def parse_color(color: str) -> Colour | None:
    """Return a named colour, a (b, g, r) triple for ``"#rrggbb"``, or None for ``"auto"``.

    Raises:
        InputError: for anything else; the message lists the valid names.
    """
    c = color.strip().lower()
    if c == "auto":
        return None
    if c == "gray":
        return CableColor.GREY
    if _HEX.match(c):
        return (int(c[5:7], 16), int(c[3:5], 16), int(c[1:3], 16))
    try:
        return CableColor(c)
    except ValueError:
        names = ", ".join(m.value for m in CableColor)
        msg = f"unknown cable colour {color!r}: use auto, #rrggbb or one of {names}"
        raise InputError(msg) from None


def color_mask(hsv: UInt8Array, color: Colour, *,
               loose: bool = False) -> BoolArray:
    """Return the (H, W) bool pixels of a (H, W, 3) uint8 OpenCV HSV image in a colour class.

    ``loose`` widens the window (hue by ``_LOOSE_HUE`` each side, lower saturation and
    value): shaded and glossy stretches of a cable, to be kept only where they touch the
    strict mask (hysteresis).
    """
    out: BoolArray = class_mask(hsv, color, loose) > 0
    return out


def class_mask(hsv: UInt8Array, color: Colour,
                loose: bool) -> UInt8Array:
    """Return ``color_mask`` as (H, W) uint8, 255 in the class: one ``inRange`` per box."""
    img = np.asarray(hsv, np.uint8)
    boxes = _class_boxes(color, loose)
    if not boxes:
        return np.zeros(img.shape[:2], np.uint8)
    out = np.asarray(cv2.inRange(img, *boxes[0]), np.uint8)
    for lo, hi in boxes[1:]:
        out |= np.asarray(cv2.inRange(img, lo, hi), np.uint8)
    return out


@cache
def _class_boxes(color: Colour, loose: bool) -> tuple[
        tuple[tuple[int, int, int], tuple[int, int, int]], ...]:
    """Return a colour class as the union of boxes (low, high) in H, S, V, bounds included.

    Every class tests each channel alone (``_channel_tests``): its runs of passing values,
    over all uint8 values, give the boxes exactly.
    """
    h_runs, s_runs, v_runs = (_runs(t) for t in _channel_tests(color, loose))
    return tuple(((h0, s0, v0), (h1, s1, v1))
                 for (h0, h1), (s0, s1), (v0, v1) in product(h_runs, s_runs, v_runs))


def _runs(ok: BoolArray) -> list[tuple[int, int]]:
    """Return the runs (first, last) of True in a (256,) bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _channel_tests(color: Colour, loose: bool) -> tuple[
        BoolArray, BoolArray, BoolArray]:
    """Return the (256,) bool tests of a colour class on the hue, saturation and value."""
    h = s = v = np.arange(256, dtype=np.int16)
    every = np.ones(256, np.bool_)
    if isinstance(color, tuple):
        px = np.array([[color]], np.uint8)
        h0, s0, v0 = (int(x) for x in cv2.cvtColor(px, cv2.COLOR_BGR2HSV)[0, 0])
        if s0 >= 60 and v0 >= 40:
            dh = np.abs(h - h0)
            dh = np.minimum(dh, 180 - dh)
            if loose:
                return dh <= 10 + _LOOSE_HUE, s >= max(40, s0 // 3), v >= max(20, v0 // 5)
            return dh <= 10, s >= max(50, s0 // 2), v >= max(30, v0 // 3)
        return every, s <= 70, np.abs(v - v0) <= 50
    if color is CableColor.BLACK:
        return every, every, v < (85 if loose else 60)
    if color is CableColor.WHITE:
        return every, s < 40, v > 190
    if color is CableColor.GREY:
        return every, s < 40, (v >= 80) & (v <= 190)
    if loose:
        s_ok, v_ok, grow = s >= _LOOSE_SAT, v >= _LOOSE_VAL, _LOOSE_HUE
    else:
        s_ok, v_ok, grow = s >= _MIN_SAT, v >= _MIN_VAL, 0
    hue = np.zeros(256, np.bool_)
    for lo, hi in _HUES[color]:
        hue |= (h >= lo - grow) & (h < hi + grow)
        if lo - grow < 0:  # the window wraps around hue 0
            hue |= h >= 180 + lo - grow
        if hi + grow > 180:
            hue |= h < hi + grow - 180
    return hue, s_ok, v_ok


def segment_cable(
    image_bgr: UInt8Array,
    color: str = "auto",
    *,
    exclude: BoolArray | None = None,
    max_cables: int | None = 1,
    min_length_px: float | None = None,
    min_aspect: float = 6.0,
    max_width_frac: float = 0.08,
    extra_aspect: float | None = None,
    contrast: bool = False,
    count_paths: bool = True,
    recentre: bool = True,
) -> BoolArray | Failure:
    """Return the (H, W) bool mask of the cable of a colour in a (H, W, 3) uint8 BGR image.

    The colour class's pixels (``color_mask``) are cleaned and filtered by shape
    (``cable_like``); the loose window's pieces touching what is kept are added
    (hysteresis: shaded and glossy stretches). ``contrast=True`` takes the pixels that stand
    out of the background instead of a colour class (``detection.contrast``): for a white,
    grey or black cable on a light board.

    Args:
        color: a ``CableColor`` name, ``"#rrggbb"``, or ``"auto"`` (the most cable-like
            colour class).
        exclude: (H, W) bool pixels to drop (e.g. the board's components).
        max_cables: how many cables are expected; more (two cable-like colour classes for
            ``auto``, or more long traced paths than this) is AMBIGUOUS_CABLE. None: no check.
        min_length_px: the shortest cable, px (default 10 % of the image's smaller side).
        min_aspect: the least length / width of a cable component.
        max_width_frac: the widest cable, as a fraction of the image's smaller side.
        extra_aspect: the least length / width of the pieces kept by width alone
            (default ``min_aspect``).
        contrast: segment by contrast to the background, not by colour.
        count_paths: with ``max_cables``, also trace the mask and count the long paths (a
            second 10-20 ms); False checks the colour classes only.
        recentre: with ``contrast``, move the mask (the cable's dark side and shadow) towards
            the light, onto the cable (``contrast._recentre``); False leaves it where it is
            found.

    Returns:
        The mask, or a Failure: NO_CABLE when nothing cable-like is there, AMBIGUOUS_CABLE.

    Raises:
        InputError: for a bad image or colour.
    """
    img = bgr_image(image_bgr)
    target = parse_color(color)
    hgt, wid = img.shape[:2]
    min_len = 0.1 * min(hgt, wid) if min_length_px is None else min_length_px
    min_area = max(15, int(2e-5 * hgt * wid))
    max_width = max_width_frac * min(hgt, wid)
    drop = np.zeros((hgt, wid), np.bool_) if exclude is None else np.asarray(exclude, np.bool_)
    if contrast:
        return segment_by_contrast(img, drop, color, light=target is not CableColor.BLACK,
                                   min_len=min_len, min_area=min_area, min_aspect=min_aspect,
                                   max_width=max_width, extra_aspect=extra_aspect,
                                   recentre=recentre)
    hsv = hsv_image(img)
    # 1 where the cable may be: and-ed with a class's 0 / 255 mask it gives a 0 / 1 bool one
    allowed = np.logical_not(drop).view(np.uint8)
    cands = colour_candidates(hsv, allowed, target, min_area, min_len, min_aspect, max_width,
                              extra_aspect)
    if not cands:
        what = "any colour" if target is None else repr(color)
        return Failure(FailureReason.NO_CABLE, f"no cable-like region of {what}")
    best = cands[0]
    rivals = [c for c in cands[1:] if c.cls is not CableColor.GREY]
    if max_cables == 1 and rivals and rivals[0].score >= 0.5 * best.score:
        return Failure(FailureReason.AMBIGUOUS_CABLE,
                       f"two cable-like colours: {_name(best.cls)} and {_name(rivals[0].cls)}")
    mask = with_loose(hsv, allowed, best.cls, best.mask, min_area)
    if target is CableColor.BLACK:
        # A black cable in bright light is dark grey: the strict class keeps only its shaded
        # stretches, and where a component cuts it the rest touches none of them. Its loose
        # pieces that are cable-shaped on their own are the cable too (bench/detection.py:
        # seed 2026 +1 scene of 200, seed 11 +1 of 100, seed 7 the same; a black cable's
        # loose window on the light board is its own and the components' shadows).
        loose = clean_parts(cv2.bitwise_and(class_mask(hsv, best.cls, True), allowed)
                            .view(np.bool_), min_area)
        mask = mask | cable_like(loose, min_len, 6.0, max_width)[0]
    if max_cables is not None and count_paths:
        # A gap (the cable under a component) is likelier than a second cable: bridge wide.
        paths = trace_mask(mask, params=replace(PHOTO_MASKS,
                                                max_gap_px=max(40.0, 0.15 * min(hgt, wid))))
        if paths:
            long_ones = [p for p in paths if p.length_px >= 0.25 * paths[0].length_px]
            if len(long_ones) > max_cables:
                return Failure(FailureReason.AMBIGUOUS_CABLE,
                               f"{len(long_ones)} cables of colour {_name(best.cls)}, "
                               f"expected at most {max_cables}")
    return mask


def bgr_image(image: UInt8Array) -> UInt8Array:
    """Return the image as an array, checked to be (H, W, 3) uint8 BGR.

    Raises:
        InputError: naming the shape and dtype it has instead.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        msg = f"image must be (H, W, 3) uint8 BGR, got shape {img.shape!r} dtype {img.dtype!s}"
        raise InputError(msg)
    return img


def hsv_image(img: UInt8Array) -> UInt8Array:
    """Return the (H, W, 3) uint8 HSV of a BGR image, median-blurred (sensor noise) first."""
    return np.asarray(cv2.cvtColor(cv2.medianBlur(img, 3), cv2.COLOR_BGR2HSV), np.uint8)


def class_pixels(hsv: UInt8Array, allowed: UInt8Array, cls: Colour) -> BoolArray:
    """Return the (H, W) bool pixels of a colour class's strict window where ``allowed`` is 1."""
    out: BoolArray = cv2.bitwise_and(class_mask(hsv, cls, False), allowed).view(np.bool_)
    return out


def colour_candidates(hsv: UInt8Array, allowed: UInt8Array,
                       target: Colour | None, min_area: int,
                       min_len: float, min_aspect: float, max_width: float,
                       extra_aspect: float | None, min_hull_ratio: float = HULL_RATIO
                       ) -> list[_Candidate]:
    """Return the colour classes with cable-like pixels (``target`` only, if given), best first.

    Grey is where shadows and component edges fall: it ranks at half its score, so it is the
    cable only when no colour comes within half of it. ``min_hull_ratio``: as ``cable_like``.
    """
    classes = list(CableColor) if target is None else [target]
    cands = []
    for cls in classes:
        raw = class_pixels(hsv, allowed, cls)
        parts = clean_parts(raw, min_area)
        m, score = cable_like(parts, min_len, min_aspect, max_width, extra_aspect,
                              min_hull_ratio=min_hull_ratio)
        if score > 0:
            share = int(np.count_nonzero(m)) / max(1, int(np.count_nonzero(raw)))
            cands.append(_Candidate(cls, m, score, share, parts))
    cands.sort(key=lambda c: -c.score * (0.5 if c.cls is CableColor.GREY else 1.0))
    return cands


def with_loose(hsv: UInt8Array, allowed: UInt8Array, cls: Colour,
               mask: BoolArray, min_area: int, max_gain: float | None = None,
               reach_px: int = 0) -> BoolArray:
    """Return a class's mask grown by its loose window (shaded, glossy stretches).

    The loose pieces are kept where they touch the strict mask, looked for in its bounding
    box grown by ``_GROW_MARGIN_PX`` only. White and grey are not grown: the board is of those.
    A growth to more than ``max_gain`` times the mask is the background's colour, not
    shading: then the mask as it is (None: any growth). ``reach_px`` > 0: only loose pixels
    this close to the mask are taken (a cable's shaded rim, not a table of a nearby hue).
    """
    if cls in (CableColor.WHITE, CableColor.GREY):
        return mask
    win = window(mask.view(np.uint8), _GROW_MARGIN_PX)
    if win is None:
        return mask
    loose = clean_parts(cv2.bitwise_and(class_mask(hsv[win], cls, True),
                                        allowed[win]).view(np.bool_), min_area).mask()
    if reach_px > 0:
        loose &= cv2.dilate(mask[win].view(np.uint8), SQUARE3, iterations=reach_px) > 0
    out = mask.copy()
    out[win] = grow(mask[win], loose)
    if max_gain is not None and np.count_nonzero(out) > max_gain * np.count_nonzero(mask):
        return mask
    return out


def _name(cls: Colour) -> str:
    if isinstance(cls, CableColor):
        return cls.value
    b, g, r = cls
    return f"#{r:02x}{g:02x}{b:02x}"
