"""Segment a white, grey or black cable on a light board by contrast, with its shadow.

A colour class does not separate a light cable from a light board: the cable is told by its
shading (a lit side, a dark side) and its cast shadow (``detection.cable.segment_cable``
with ``contrast=True`` calls :func:`segment_by_contrast`).
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from data.types import Failure, FailureReason
from detection.pieces import (
    EXTRA_WIDTH,
    SQUARE3,
    BoolArray,
    Parts,
    UInt8Array,
    cable_like,
    clean_parts,
    piece_widths,
    window,
)
from detection.shadows import cast_shadows, shifted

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


def segment_by_contrast(img: UInt8Array, drop: BoolArray, color: str, *, light: bool,
                        min_len: float, min_area: int, min_aspect: float, max_width: float,
                        extra_aspect: float | None, recentre: bool) -> BoolArray | Failure:
    """Return the (H, W) bool mask of the cable standing out of the board, or NO_CABLE.

    ``drop``: pixels left out; ``light``: a white or grey cable (not a black one, whose
    loops its shadow does not fill); the rest as ``segment_cable``'s arguments.
    """
    diff, thr = board_contrast(img, drop, 0.13, 4)
    dark = diff < -thr
    # the lit side of a light cable on a light board may stand out only faintly
    lit = (diff > thr // 2) & ~drop
    # A component's cast shadow merged with the cable would widen it or lead the trace
    # round the component: its dark pixels go before labelling, but for those beside a
    # lit side (a cable lying in the shadow).
    near_lit = cv2.dilate(lit.view(np.uint8), SQUARE3, iterations=LIT_REACH_PX) > 0
    cast, away = cast_shadows(dark, drop)
    raw = ((diff > thr) | (dark & ~(cast & ~near_lit))) & ~drop
    parts = clean_parts(raw, min_area)
    _drop_shadows(parts, lit, drop)
    m, score = cable_like(parts, min_len, min_aspect, max_width, extra_aspect,
                          joint_outline=True)
    if score <= 0:
        return Failure(FailureReason.NO_CABLE, f"no cable-like region of {color!r} "
                                               "standing out of the background")
    if recentre and light and _wide_neighbour(parts, m, min_len):
        # A loop filled by its shadow: the cable's top ridge keeps it a ring, and lies
        # on the cable already. Elsewhere the ridge loses more (ends, faint stretches).
        ridge, r_score = cable_like(
            clean_parts(_ridge_mask(diff, thr, parts, away, min_len) & ~drop, min_area),
            min_len, min_aspect, max_width, extra_aspect, joint_outline=True)
        if r_score > 0:
            return ridge
    # The faint lit side beside the dark one (hysteresis): the cable, not its dark side
    # and shadow, is what the centreline runs down.
    beside = cv2.dilate(m.view(np.uint8), SQUARE3, iterations=LIT_REACH_PX) > 0
    m = m | (lit & beside)
    return _recentre(m, diff > thr, dark) & ~drop if recentre else m


def board_contrast(image_bgr: UInt8Array, exclude: BoolArray | None, min_contrast: float,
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
    diff, thr = board_contrast(image_bgr, exclude, min_contrast, cell_px)
    out: BoolArray = np.abs(diff) > thr
    if exclude is not None:
        out &= ~exclude
    return out


def _drop_shadows(parts: Parts, lit: BoolArray, exclude: BoolArray) -> None:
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
    band = (cv2.dilate(drop, SQUARE3, iterations=_BAND_PX) > 0) & (drop == 0)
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
        beside = cv2.dilate(own, SQUARE3, iterations=r) > 0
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
    box = window(mask.view(np.uint8), 0)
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


def _wide_neighbour(parts: Parts, m: BoolArray, min_len: float) -> bool:
    """Return whether a long piece next to the cable mask ``m`` was left out as too wide.

    A loop whose eye its own shadow fills is a blob, wider than ``EXTRA_WIDTH`` times the
    cable (``m``'s width), beside the cable's other pieces: ``cable_like`` leaves it out.
    """
    box = parts.box
    inside = m[box]
    grown = cv2.dilate(m.view(np.uint8), SQUARE3, iterations=LIT_REACH_PX)[box] > 0
    near = np.zeros(len(parts.kept), np.bool_)
    near[np.unique(parts.labels[grown])] = True
    near[np.unique(parts.labels[inside])] = False
    near &= parts.kept
    if not near.any() or not inside.any():
        return False
    dt = np.asarray(cv2.distanceTransform(parts.closed, cv2.DIST_L2, 3), np.float32)
    ref = 2.0 * float(np.percentile(dt[inside], 95))
    widths = piece_widths(parts, dt)
    wide = near & (widths > EXTRA_WIDTH * ref) & \
        (parts.stats[:, cv2.CC_STAT_AREA] >= min_len * widths)
    return bool(wide.any())


def _ridge_mask(diff: npt.NDArray[np.int16], thr: npt.NDArray[np.int16], parts: Parts,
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
    widths = piece_widths(parts, dt)
    long_ones = parts.kept & (parts.stats[:, cv2.CC_STAT_AREA] >= min_len * widths)
    pieces = np.zeros(g.shape, np.uint8)
    ph, pw = parts.labels.shape
    pieces[by : by + ph, bx : bx + pw] = long_ones[parts.labels]
    near = cv2.dilate(pieces, SQUARE3, iterations=_RIDGE_REACH_PX) > 0
    out[box] = ridge & near
    return out
