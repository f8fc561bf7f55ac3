"""Segment a cable by colour in a BGR photo, and trace it.

A colour is a name (``CableColor``), a hex ``"#rrggbb"``, or ``"auto"``: the colour class
whose pixels form the most elongated, thin components (a cable is long and narrow; the board,
the background and the components are not).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from enum import StrEnum
from functools import cache
from itertools import product
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from data.errors import InputError
from data.types import Failure, FailureReason
from detection.shadows import cast_shadows, shifted
from detection.trace import PHOTO_MASKS, trace_mask

BoolArray = npt.NDArray[np.bool_]
UInt8Array = npt.NDArray[np.uint8]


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
#: A piece is kept whatever its outline when its width is at most this times the width of
#: the main cable (a curled end, a hook, a spiral: thin but neither long nor hollow).
_EXTRA_WIDTH = 1.5
#: The loose window is looked at in the strict mask's bounding box grown by this (px).
_GROW_MARGIN_PX = 64
#: A pixel's 4-neighbourhood (the rim of a component: its pixels with a background one).
_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
_SQUARE3 = np.ones((3, 3), np.uint8)
#: A dark contrast piece along a component's edge for this share of its length or more,
#: with fewer lit pixels next to it than this share of its length, is its cast shadow.
_SHADOW_HUG = 0.5
#: ... the band along the edge, px.
_BAND_PX = 2
#: The lit side of a contrast cable is looked for this far (px) beside its dark side.
LIT_REACH_PX = 6
#: A contrast cable's mask is moved towards the light (``_recentre``): the directions tried,
#: how far (px) its bright pixels are moved to tell the light, and the move as a share of
#: the mask's half-width (its dark side and shadow make it wider than the cable).
_RECENTRE_DIRS = 16
_RECENTRE_PROBE_PX = 3
_RECENTRE_GAIN = 0.5
#: A loop's eye filled by its shadow (``_ridge_mask``): the bright ridge's scale (px), its
#: least strength (share of the contrast threshold), the most gradient away from the light
#: (share of the ridge's curvature times the scale: a shadow's outer shoulder has more), and
#: how far (px) beside the contrast pieces it is looked for.
_RIDGE_SIGMA_PX = 2.0
_RIDGE_MIN = 0.075
_RIDGE_SHOULDER = 0.5
_RIDGE_REACH_PX = 3
_HEX = re.compile(r"^#[0-9a-fA-F]{6}$")


@dataclass(frozen=True)
class _Candidate:
    cls: CableColor | tuple[int, int, int]
    mask: BoolArray
    score: float  # estimated length of the cable-like components, px
    share: float  # the cable-like components' share of the class's pixels


def parse_color(color: str) -> CableColor | tuple[int, int, int] | None:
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


def color_mask(hsv: UInt8Array, color: CableColor | tuple[int, int, int], *,
               loose: bool = False) -> BoolArray:
    """Return the (H, W) bool pixels of a (H, W, 3) uint8 OpenCV HSV image in a colour class.

    ``loose`` widens the window (hue by ``_LOOSE_HUE`` each side, lower saturation and
    value): shaded and glossy stretches of a cable, to be kept only where they touch the
    strict mask (hysteresis).
    """
    out: BoolArray = class_mask(hsv, color, loose) > 0
    return out


def class_mask(hsv: UInt8Array, color: CableColor | tuple[int, int, int],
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
def _class_boxes(color: CableColor | tuple[int, int, int], loose: bool) -> tuple[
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


def _channel_tests(color: CableColor | tuple[int, int, int], loose: bool) -> tuple[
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


def _window(mask: UInt8Array, margin: int) -> tuple[slice, slice] | None:
    """Return the bounding box of a (H, W) uint8 mask's nonzero pixels grown by ``margin``.

    The box is clipped to the mask; None when the mask is empty. The masks are sparse: the
    cleaning and the shape filters run in this box, not in the whole window.
    """
    x, y, bw, bh = cv2.boundingRect(mask)
    if bw == 0 or bh == 0:
        return None
    hgt, wid = mask.shape
    return (slice(max(0, y - margin), min(hgt, y + bh + margin)),
            slice(max(0, x - margin), min(wid, x + bw + margin)))


class _Parts(NamedTuple):
    """A cleaned mask as its labelled components, in the box of a (H, W) window holding them."""

    shape: tuple[int, int]  # (H, W) of the window
    box: tuple[slice, slice]  # the pixels' box in the window
    closed: UInt8Array  # (h, w) the opened and closed mask in the box, 0 / 1
    labels: npt.NDArray[np.int32]  # (h, w) 8-connected component labels, 0 the background
    stats: npt.NDArray[np.int32]  # (n, 5) OpenCV component stats, box coordinates
    kept: BoolArray  # (n,) the components that are not specks; False for the background

    def mask(self, keep: BoolArray | None = None) -> BoolArray:
        """Return the (H, W) bool mask of the kept components (or of those ``keep`` says)."""
        out = np.zeros(self.shape, np.bool_)
        out[self.box] = (self.kept if keep is None else keep)[self.labels]
        return out


def clean_parts(mask: BoolArray, min_area_px: int) -> _Parts:
    """Close small breaks, drop specks (components below ``min_area_px``)."""
    shape = (int(mask.shape[0]), int(mask.shape[1]))
    # The opening and closing reach 1 + 2 px: in a box 5 px wider than the pixels, the
    # image border (which erosion treats as set) is where the mask is empty either way.
    box = _window(mask.view(np.uint8), 5)
    if box is None:
        return _Parts(shape, (slice(0, 0), slice(0, 0)), np.zeros((0, 0), np.uint8),
                      np.zeros((0, 0), np.int32), np.zeros((1, 5), np.int32),
                      np.zeros(1, np.bool_))
    m0 = np.ascontiguousarray(mask[box], np.uint8)
    m1 = cv2.morphologyEx(m0, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    m = np.asarray(cv2.morphologyEx(m1, cv2.MORPH_CLOSE,
                                    cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))), np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    kept = np.zeros(n, np.bool_)
    kept[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area_px
    return _Parts(shape, box, m, np.asarray(labels, np.int32), np.asarray(stats, np.int32), kept)


def cable_like(
    parts: _Parts, min_length_px: float, min_aspect: float, max_width_px: float,
    extra_aspect: float | None = None, joint_outline: bool = False,
    extra_length_px: float | None = None,
) -> tuple[BoolArray, float]:
    """Keep the elongated components of a mask; return them and their estimated total length.

    A component's width is estimated as twice the 95th percentile of its distance transform
    and its length as area / width. It is cable-like when it is thin (width at most
    ``max_width_px``), long (length / width at least ``min_aspect``) and not a filled blob: its
    convex hull is much larger than itself (a curved cable) or its rotated bounding box is
    long and narrow (a straight one). A board with holes passes the first tests, not the last.
    ``joint_outline`` also takes a component whose hull ratio times bounding-box aspect is at
    least ``min_aspect``: a light cable found by contrast is widened by its own cast shadow,
    most when it lies across the light, and a short, gently curved one is then neither
    hollow nor narrow enough alone (a board with holes is neither by far).

    Once a cable-like component is found, any other component at most ``_EXTRA_WIDTH`` times
    as wide as the longest one, at least ``extra_length_px`` (default ``min_length_px``) long
    and with length / width at least ``extra_aspect`` (default ``min_aspect``) is kept too,
    whatever its outline: a curled end beyond a tunnel (a hook, a spiral) is thin but neither
    hollow nor straight.
    """
    n = len(parts.kept)
    keep = np.zeros(n, np.bool_)
    if not parts.kept.any():
        return parts.mask(keep), 0.0
    # A pixel's nearest background pixel is never beyond its component's ring of background:
    # the box holds it, and the specks left in do not change it.
    widths = _piece_widths(parts, np.asarray(cv2.distanceTransform(parts.closed, cv2.DIST_L2, 3),
                                             np.float32))
    lengths = np.zeros(n)
    for k in np.flatnonzero(parts.kept).tolist():
        x, y, bw, bh, area = (int(v) for v in parts.stats[k])
        sub = parts.labels[y : y + bh, x : x + bw] == k
        width = float(widths[k])
        length = area / width
        lengths[k] = length
        if width > max_width_px or length < min_length_px or length / width < min_aspect:
            continue
        # Every vertex of the pixels' hull has a background 4-neighbour: the outline tests
        # take only those pixels (in np.argwhere's row-major order, which the hull follows).
        s8 = sub.view(np.uint8)
        rim = s8 > cv2.erode(s8, _CROSS, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        pts = np.argwhere(rim)[:, ::-1].astype(np.float32)
        hull_ratio = float(cv2.contourArea(cv2.convexHull(pts))) / area
        (_, (rw, rh), _) = cv2.minAreaRect(pts)
        rect_aspect = max(rw, rh) / max(1.0, min(rw, rh))
        if hull_ratio >= 2.0 or rect_aspect >= min_aspect or \
                (joint_outline and hull_ratio * rect_aspect >= min_aspect):
            keep[k] = True
    if keep.any():
        ref = widths[int(np.argmax(np.where(keep, lengths, -1.0)))]
        lo_aspect = min_aspect if extra_aspect is None else extra_aspect
        keep |= parts.kept & (widths <= min(max_width_px, _EXTRA_WIDTH * ref)) & \
            (lengths >= (min_length_px if extra_length_px is None else extra_length_px)) & \
            (lengths >= lo_aspect * widths)
    return parts.mask(keep), float(lengths[keep].sum())


def _grow(strict: BoolArray, loose: BoolArray) -> BoolArray:
    """Return ``strict`` plus the connected pieces of ``loose`` that touch it (hysteresis)."""
    both = (loose | strict).view(np.uint8)
    win = _window(both, 0)
    if win is None:
        return strict
    n, labels = cv2.connectedComponents(np.ascontiguousarray(both[win]), connectivity=8)
    hit = np.zeros(n, np.bool_)
    hit[np.unique(labels[strict[win]])] = True
    hit[0] = False
    out = strict.copy()
    out[win] |= hit[labels]
    return out


def _board_contrast(image_bgr: UInt8Array, exclude: BoolArray | None, min_contrast: float,
                    cell_px: int) -> tuple[npt.NDArray[np.int16], npt.NDArray[np.int16]]:
    """Return (H, W) int16 grey level minus the board's, and the threshold of standing out.

    The board's grey level is median-filtered at 1 / ``cell_px`` scale over a window wider
    than a cable and its shadow (the excluded pixels set to the board's median first).
    """
    grey = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    hgt, wid = grey.shape
    fill = grey.copy()
    if exclude is not None and exclude.any() and not exclude.all():
        fill[exclude] = np.uint8(np.median(grey[~exclude]))
    small = cv2.resize(fill, (max(1, wid // cell_px), max(1, hgt // cell_px)),
                       interpolation=cv2.INTER_AREA)
    k = max(3, (int(0.06 * min(hgt, wid)) // cell_px) | 1)
    bg_small = cv2.medianBlur(small, min(k, 255))
    bg = cv2.resize(bg_small, (wid, hgt), interpolation=cv2.INTER_LINEAR).astype(np.int16)
    diff = grey.astype(np.int16) - bg
    return diff, np.maximum(12, (min_contrast * bg).astype(np.int16))


def contrast_mask(image_bgr: UInt8Array, exclude: BoolArray | None = None, *,
                  min_contrast: float = 0.13, cell_px: int = 4) -> BoolArray:
    """Return the (H, W) bool pixels that stand out of the board's own appearance.

    For a white, grey or black cable on a light board a colour class does not separate the
    two: the cable is told by its shading (a lit side, a dark side) and its cast shadow. The
    background is the board's grey level, median-filtered at 1 / ``cell_px`` scale over a
    window wider than a cable and its shadow (the excluded pixels set to the board's median
    first); a pixel differing from it by more than ``min_contrast`` of it is kept.

    Args:
        image_bgr: (H, W, 3) uint8 BGR.
        exclude: (H, W) bool, pixels that are not the board (off the board, components).
    """
    diff, thr = _board_contrast(image_bgr, exclude, min_contrast, cell_px)
    out: BoolArray = np.abs(diff) > thr
    if exclude is not None:
        out &= ~exclude
    return out


def _drop_shadows(parts: _Parts, lit: BoolArray, exclude: BoolArray) -> None:
    """Unkeep, in place, the components that are a component's cast shadow.

    A cast shadow is darker than the board, never brighter, and lies along the component
    that casts it: a piece running along the edge of ``exclude`` (window-sized) for at least
    ``_SHADOW_HUG`` of its length, with hardly any lit pixel (``lit``) next to it, is one.
    A cable has a lit side next to its dark side, and meets a component end on.
    """
    if not parts.kept.any():
        return
    box = parts.box
    drop = exclude[box].view(np.uint8)
    band = (cv2.dilate(drop, _SQUARE3, iterations=_BAND_PX) > 0) & (drop == 0)
    lit_box = lit[box]
    n = len(parts.kept)
    contact = np.bincount(parts.labels.ravel(), weights=band.ravel(), minlength=n) / _BAND_PX
    dt = cv2.distanceTransform(parts.closed, cv2.DIST_L2, 3)
    hgt, wid = parts.labels.shape
    r = LIT_REACH_PX
    for k in np.flatnonzero(parts.kept & (contact > 0)).tolist():
        x, y, bw, bh, area = (int(v) for v in parts.stats[k])
        sub = parts.labels[y : y + bh, x : x + bw] == k
        half = float(np.percentile(dt[y : y + bh, x : x + bw][sub], 95))
        length = area / (2.0 * max(1.0, half))
        if contact[k] < _SHADOW_HUG * length:
            continue
        # the lit pixels within reach of the piece (its box grown by the reach)
        ys = slice(max(0, y - r), min(hgt, y + bh + r))
        xs = slice(max(0, x - r), min(wid, x + bw + r))
        own = (parts.labels[ys, xs] == k).view(np.uint8)
        beside = cv2.dilate(own, _SQUARE3, iterations=r) > 0
        if int(np.count_nonzero(beside & lit_box[ys, xs])) < _SHADOW_HUG * length:
            parts.kept[k] = False


def _recentre(mask: BoolArray, bright: BoolArray, dark: BoolArray) -> BoolArray:
    """Move a contrast cable's (H, W) bool mask towards the light, onto the cable.

    A light cable stands out by its dark side and its cast shadow, both on the side away
    from the light, and by its highlights (``bright``) on the side towards it: its mask's
    middle lies off the cable. The light is the direction (of ``_RECENTRE_DIRS``) against
    which the mask's bright pixels, moved ``_RECENTRE_PROBE_PX``, fall on its most dark ones
    (at least twice as many as the other way); the mask is moved that way by
    ``_RECENTRE_GAIN`` of its half-width. Unsure, it is left where it is.
    """
    box = _window(mask.view(np.uint8), 0)
    if box is None:
        return mask
    m = np.ascontiguousarray(mask[box])
    d = dark[box] & m
    ys, xs = np.nonzero(bright[box] & m)
    hgt, wid = m.shape
    scores = []
    for k in range(_RECENTRE_DIRS):
        ang = 2 * np.pi * k / _RECENTRE_DIRS
        yy = ys + round(_RECENTRE_PROBE_PX * np.sin(ang))
        xx = xs + round(_RECENTRE_PROBE_PX * np.cos(ang))
        inside = (yy >= 0) & (yy < hgt) & (xx >= 0) & (xx < wid)
        scores.append(int(np.count_nonzero(d[yy[inside], xx[inside]])))
    k = int(np.argmax(scores))
    if scores[k] < max(20, 2 * scores[(k + _RECENTRE_DIRS // 2) % _RECENTRE_DIRS]):
        return mask
    dt = cv2.distanceTransform(m.view(np.uint8), cv2.DIST_L2, 3)
    s = _RECENTRE_GAIN * float(np.percentile(dt[m], 95))
    ang = 2 * np.pi * k / _RECENTRE_DIRS
    return shifted(mask, -round(s * np.cos(ang)), -round(s * np.sin(ang)))


def _piece_widths(parts: _Parts, dt: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
    """Return the (n,) widths of a mask's pieces: twice their distance transform's 95th
    percentile, at least 2 px; 0 for the specks and the background."""
    widths = np.zeros(len(parts.kept))
    for k in np.flatnonzero(parts.kept).tolist():
        x, y, bw, bh, _ = (int(v) for v in parts.stats[k])
        sub = parts.labels[y : y + bh, x : x + bw] == k
        widths[k] = 2.0 * max(1.0, float(np.percentile(dt[y : y + bh, x : x + bw][sub], 95)))
    return widths


def _wide_neighbour(parts: _Parts, m: BoolArray, min_len: float) -> bool:
    """Return whether a long piece next to the cable mask ``m`` was left out as too wide.

    A loop whose eye its own shadow fills is a blob, wider than ``_EXTRA_WIDTH`` times the
    cable (``m``'s width), beside the cable's other pieces: ``cable_like`` leaves it out.
    """
    box = parts.box
    inside = m[box]
    grown = cv2.dilate(m.view(np.uint8), _SQUARE3, iterations=LIT_REACH_PX)[box] > 0
    near = np.zeros(len(parts.kept), np.bool_)
    near[np.unique(parts.labels[grown])] = True
    near[np.unique(parts.labels[inside])] = False
    near &= parts.kept
    if not near.any() or not inside.any():
        return False
    dt = np.asarray(cv2.distanceTransform(parts.closed, cv2.DIST_L2, 3), np.float32)
    ref = 2.0 * float(np.percentile(dt[inside], 95))
    widths = _piece_widths(parts, dt)
    wide = near & (widths > _EXTRA_WIDTH * ref) & \
        (parts.stats[:, cv2.CC_STAT_AREA] >= min_len * widths)
    return bool(wide.any())


def _ridge_mask(diff: npt.NDArray[np.int16], thr: npt.NDArray[np.int16], parts: _Parts,
                away: tuple[float, float] | None, min_len: float) -> BoolArray:
    """Return the (H, W) bool bright ridge along a contrast cable's top, next to its pieces.

    A light cable's top is brighter than its dark side, and than its lit rim, so its
    middle is a bright ridge (Hessian of the board contrast ``diff`` at
    ``_RIDGE_SIGMA_PX``), and its shadow, which fills a small loop's eye, is none: a loop
    comes out as a ring. A shadow's outer shoulder (the board beyond it) is a ridge too, but
    rising away from the light (``away``, the unit (x, y) direction of the cast shadows).
    Only the ridge within ``_RIDGE_REACH_PX`` of the long contrast pieces is kept (the
    rims of holes and pegs are ridges too).
    """
    sig = _RIDGE_SIGMA_PX
    out = np.zeros(parts.shape, np.bool_)
    if not parts.kept.any():
        return out
    # the pieces' box grown by the blur's reach: where the pieces are, in it
    pad = int(3 * sig) + _RIDGE_REACH_PX
    (ys, xs), (hgt, wid) = parts.box, parts.shape
    box = (slice(max(0, ys.start - pad), min(hgt, ys.stop + pad)),
           slice(max(0, xs.start - pad), min(wid, xs.stop + pad)))
    by, bx = ys.start - box[0].start, xs.start - box[1].start
    g = cv2.GaussianBlur(diff[box].astype(np.float32), (0, 0), sig)
    dxx = cv2.Sobel(g, cv2.CV_32F, 2, 0, ksize=3)
    dyy = cv2.Sobel(g, cv2.CV_32F, 0, 2, ksize=3)
    dxy = cv2.Sobel(g, cv2.CV_32F, 1, 1, ksize=3)
    disc = np.sqrt((dxx - dyy) ** 2 + 4 * dxy ** 2)
    across = 0.5 * (dxx + dyy - disc)  # the curvature across a bright ridge, < 0
    along = 0.5 * (dxx + dyy + disc)
    # Sobel 3x3 gives 4x the second and 8x the first derivative
    ridge = np.maximum(0, -across - np.abs(along)) * (sig * sig / 4) > _RIDGE_MIN * thr[box]
    if away is not None:
        gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
        ridge &= (gx * away[0] + gy * away[1]) / 8 < \
            _RIDGE_SHOULDER * sig * np.maximum(0, -across) / 4
    dt = np.asarray(cv2.distanceTransform(parts.closed, cv2.DIST_L2, 3), np.float32)
    widths = _piece_widths(parts, dt)
    long_ones = parts.kept & (parts.stats[:, cv2.CC_STAT_AREA] >= min_len * widths)
    pieces = np.zeros(g.shape, np.uint8)
    ph, pw = parts.labels.shape
    pieces[by : by + ph, bx : bx + pw] = long_ones[parts.labels]
    near = cv2.dilate(pieces, _SQUARE3, iterations=_RIDGE_REACH_PX) > 0
    out[box] = ridge & near
    return out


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
    out of the background (``contrast_mask``) instead of a colour class: for a white, grey or
    black cable on a light board. A light one with a piece beside it too wide for a cable
    (a loop its shadow fills, ``_wide_neighbour``) is its top's bright ridge instead
    (``_ridge_mask``), which keeps the loop a ring.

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
            the light, onto the cable (``_recentre``); False leaves it where it is found.

    Returns:
        The mask, or a Failure: NO_CABLE when nothing cable-like is there, AMBIGUOUS_CABLE.

    Raises:
        InputError: for a bad image or colour.
    """
    img = np.asarray(image_bgr)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        msg = f"image must be (H, W, 3) uint8 BGR, got shape {img.shape!r} dtype {img.dtype!s}"
        raise InputError(msg)
    target = parse_color(color)
    hgt, wid = img.shape[:2]
    min_len = 0.1 * min(hgt, wid) if min_length_px is None else min_length_px
    min_area = max(15, int(2e-5 * hgt * wid))
    max_width = max_width_frac * min(hgt, wid)
    drop = np.zeros((hgt, wid), np.bool_) if exclude is None else np.asarray(exclude, np.bool_)
    if contrast:
        diff, thr = _board_contrast(img, drop, 0.13, 4)
        dark = diff < -thr
        # the lit side of a light cable on a light board may stand out only faintly
        lit = (diff > thr // 2) & ~drop
        # A component's cast shadow merged with the cable would widen it or lead the trace
        # round the component: its dark pixels go before labelling, but for those beside a
        # lit side (a cable lying in the shadow).
        near_lit = cv2.dilate(lit.view(np.uint8), _SQUARE3, iterations=LIT_REACH_PX) > 0
        cast, away = cast_shadows(dark, drop)
        raw = ((diff > thr) | (dark & ~(cast & ~near_lit))) & ~drop
        parts = clean_parts(raw, min_area)
        _drop_shadows(parts, lit, drop)
        m, score = cable_like(parts, min_len, min_aspect, max_width, extra_aspect,
                               joint_outline=True)
        if score <= 0:
            return Failure(FailureReason.NO_CABLE, f"no cable-like region of {color!r} "
                                                   "standing out of the background")
        if recentre and target is not CableColor.BLACK and _wide_neighbour(parts, m, min_len):
            # A loop filled by its shadow: the cable's top ridge keeps it a ring, and lies
            # on the cable already. Elsewhere the ridge loses more (ends, faint stretches).
            ridge, r_score = cable_like(
                clean_parts(_ridge_mask(diff, thr, parts, away, min_len) & ~drop, min_area),
                min_len, min_aspect, max_width, extra_aspect, joint_outline=True)
            if r_score > 0:
                return ridge
        # The faint lit side beside the dark one (hysteresis): the cable, not its dark side
        # and shadow, is what the centreline runs down.
        beside = cv2.dilate(m.view(np.uint8), _SQUARE3, iterations=LIT_REACH_PX) > 0
        m = m | (lit & beside)
        return _recentre(m, diff > thr, dark) & ~drop if recentre else m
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


def hsv_image(img: UInt8Array) -> UInt8Array:
    """Return the (H, W, 3) uint8 HSV of a BGR image, median-blurred (sensor noise) first."""
    return np.asarray(cv2.cvtColor(cv2.medianBlur(img, 3), cv2.COLOR_BGR2HSV), np.uint8)


def colour_candidates(hsv: UInt8Array, allowed: UInt8Array,
                       target: CableColor | tuple[int, int, int] | None, min_area: int,
                       min_len: float, min_aspect: float, max_width: float,
                       extra_aspect: float | None) -> list[_Candidate]:
    """Return the colour classes with cable-like pixels (``target`` only, if given), best first.

    Grey is where shadows and component edges fall: it ranks at half its score, so it is the
    cable only when no colour comes within half of it.
    """
    classes = list(CableColor) if target is None else [target]
    cands = []
    for cls in classes:
        raw = cv2.bitwise_and(class_mask(hsv, cls, False), allowed).view(np.bool_)
        m, score = cable_like(clean_parts(raw, min_area), min_len, min_aspect, max_width,
                               extra_aspect)
        if score > 0:
            cands.append(_Candidate(cls, m, score,
                                    int(np.count_nonzero(m)) / max(1, int(np.count_nonzero(raw)))))
    cands.sort(key=lambda c: -c.score * (0.5 if c.cls is CableColor.GREY else 1.0))
    return cands


def with_loose(hsv: UInt8Array, allowed: UInt8Array, cls: CableColor | tuple[int, int, int],
                mask: BoolArray, min_area: int) -> BoolArray:
    """Return a class's mask grown by its loose window (shaded, glossy stretches).

    The loose pieces are kept where they touch the strict mask, looked for in its bounding
    box grown by ``_GROW_MARGIN_PX`` only. White and grey are not grown: the board is of those.
    """
    if cls in (CableColor.WHITE, CableColor.GREY):
        return mask
    win = _window(mask.view(np.uint8), _GROW_MARGIN_PX)
    if win is None:
        return mask
    loose = clean_parts(cv2.bitwise_and(class_mask(hsv[win], cls, True),
                                   allowed[win]).view(np.bool_), min_area).mask()
    mask = mask.copy()
    mask[win] = _grow(mask[win], loose)
    return mask


def _name(cls: CableColor | tuple[int, int, int]) -> str:
    if isinstance(cls, CableColor):
        return cls.value
    b, g, r = cls
    return f"#{r:02x}{g:02x}{b:02x}"
