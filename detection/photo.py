"""Trace the cables in any photo (``batch trace IMAGE``): no board, every cable-like colour.

A named colour traces that colour's cables. ``auto`` segments and traces each colour class
whose pixels are cable-shaped on its own (a crossing of two colours is then no crossing for
the tracer; a cable under others of other colours is bridged across them, and found even
when they cut it into short pieces), and the cable-shaped pixels elsewhere whose colour
stands out of the background (a cable of the table's own hue, or of no class).
"""

from __future__ import annotations

import cv2
import numpy as np

from data.types import Centreline
from detection.cable import (
    CableColor,
    Colour,
    bgr_image,
    class_pixels,
    colour_candidates,
    hsv_image,
    parse_color,
    with_loose,
)
from detection.contrast import LIT_REACH_PX
from detection.image import WORK_SIDE_PX, frame_centreline, work_frame
from detection.joins import join_pieces, mask_width
from detection.pieces import (
    SQUARE3,
    BoolArray,
    UInt8Array,
    cable_like,
    clean_parts,
    fill_slits,
    grow,
)
from detection.trace import trace_mask

#: ``trace_image`` traces a photo larger than ``WORK_SIDE_PX`` shrunk to it (an 11 MP photo
#: took 4-6 s), unless its cables would be thinner than this there (pixels; thinner ones
#: were lost): then at the size where they are this wide, at most the photo's own.
THIN_PX = 6.0
#: The widest cable ``trace_image`` takes, as a share of the photo's smaller side (the board
#: pipeline's 0.08 is for a cable on a board in view; a photo of cables alone may be a
#: close-up: on bench/trace.py --photo, 640x480 seeds 0-4, 0.08 -> 0.12: 648 -> 738 of 1,602).
MAX_WIDTH_FRAC = 0.12
#: A colour class's loose window (``cable.with_loose``) that takes in more than this many
#: times its strict pixels is the table's colour, not shading (red or yellow on brown wood:
#: bench/trace.py --photo 640x480 seeds 0 / 1, 152 / 140 -> 168 / 153 of 313 / 319 cables).
LOOSE_GAIN = 2.0
#: ... and only its pixels this close (px) to the strict ones: a shaded rim, not a table of a
#: nearby hue.
RIM_REACH_PX = LIT_REACH_PX
#: A photo's cable with at most ``pieces.LOOP_HOLES`` holes is hollow at a hull of this many
#: times its area (``pieces.HULL_RATIO``, 2.0, is for a board with holes; a thick cable in a
#: close-up has a hull of 1.5-2: seeds 0 / 1 with LOOSE_GAIN, 168 / 153 -> 170 / 158).
PHOTO_HULL_RATIO = 1.3
#: ``trace_image`` with ``auto`` traces every colour class whose cable-like pixels come to
#: this share of the best one's (several cables of different colours in one photo).
AUTO_SHARE = 0.25
#: ... and keeps each class's pieces at least this many times as long as wide.
_PIECE_ASPECT = 2.0
#: ... of the classes (and the standing-out pixels) at least this share cable-shaped.
_MIN_SHARE = 0.5
#: ... and in at most this many pieces (wood grain's streaks are cable-shaped too).
_MAX_PIECES = 20
#: A class of short pieces is a cable cut by others when this share of them touch those.
_CUT_TOUCH = 0.8
#: A colour class's pieces are joined across the other classes' cables (``joins``) from ends
#: within this many widths of those (bench/trace.py --photo --mixed, 640x480 seeds 0-4: 1,307
#: -> 1,347 of 1,602; 1.0 the same on seeds 0 / 1).
JOIN_NEAR_WIDTHS = 0.5


def trace_image(image_bgr: UInt8Array, color: str = "auto") -> list[Centreline]:
    """Segment the cables in a BGR photo and trace them, longest first.

    A named colour traces the cables of that colour. ``auto`` traces each cable-like colour
    class on its own (a crossing of two colours is then no crossing for the tracer), and
    the cable-like pixels away from those that stand out of the background by colour
    (``standout_mask``: a cable of the table's own hue, say orange on wood, or of no
    class). A photo larger than ``WORK_SIDE_PX`` is traced shrunk to it, or less shrunk
    when its cables would be thinner than ``THIN_PX`` there; the paths are in the photo's
    own pixels. Returns an empty list when no cable is found.
    """
    img = bgr_image(np.asarray(image_bgr))
    work, s = work_frame(img)
    paths, width = _trace(work, color)
    if s > 1.0 and (not paths or width < THIN_PX):  # none: maybe thinner than a pixel there
        side = max(img.shape[:2]) if not paths else \
            min(max(img.shape[:2]), round(max(work.shape[:2]) * THIN_PX / width))
        work, s = work_frame(img, side)
        paths, _ = _trace(work, color)
    if s != 1.0:
        paths = [frame_centreline(p, s) for p in paths]
    return sorted(paths, key=lambda p: -p.length_px)


def trace_large_mask(mask: BoolArray, hidden: BoolArray | None = None) -> list[Centreline]:
    """Trace every cable in a (H, W) bool mask of any size, longest first, in its pixels.

    A mask larger than ``WORK_SIDE_PX`` is traced shrunk towards it, no further than keeps
    its cables ``THIN_PX`` wide (their mean width: twice the area over the outline's length).
    ``hidden``: (H, W) bool pixels that may hide a cable (``trace_mask``'s).
    """
    m = np.asarray(mask) != 0
    size = work_size(m)
    if size is None:
        return trace_mask(m, hidden=hidden)
    small = cv2.resize(m.view(np.uint8) * np.uint8(255), size, interpolation=cv2.INTER_AREA) > 127
    hid = None if hidden is None else cv2.resize(
        np.asarray(hidden, np.uint8), size, interpolation=cv2.INTER_AREA) > 0
    s = m.shape[1] / small.shape[1]
    return [frame_centreline(p, s) for p in trace_mask(small, hidden=hid)]


def work_size(mask: BoolArray) -> tuple[int, int] | None:
    """Return the (width, height) px a mask is traced at (``trace_large_mask``), or None for its
    own."""
    side = max(mask.shape)
    if side <= WORK_SIDE_PX or not mask.any():
        return None
    outline = cv2.findContours(mask.view(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)[0]
    width = 2.0 * np.count_nonzero(mask) / max(1.0, sum(len(c) for c in outline))
    k = min(1.0, max(WORK_SIDE_PX / side, THIN_PX / width))
    return None if k > 0.99 else (round(mask.shape[1] * k), round(mask.shape[0] * k))


def _trace(img: UInt8Array, color: str) -> tuple[list[Centreline], float]:
    """Return the cables traced in a photo, and their mean width (pixels: area / length)."""
    target = parse_color(color)
    standout = standout_mask(img)
    masks = _auto_masks(img, standout) if target is None else _class_masks(img, target)
    masks = [fill_slits(m) for m in masks]
    # What stands out of the background and is no cable's (a clip, a tunnel, a component)
    # may lie over a cable: a gap across it does not count.
    objects = standout & ~_rims(masks) if masks else standout
    # The mask tracer's own settings: the board pipeline's (``PHOTO_MASKS``: smoothed edges,
    # more holes filled) closed the gaps between close cables (bench/trace.py --photo,
    # 640x480 seeds 0-4: 806 -> 914 of 1,602; smoothing -29 and hole filling -31 of it on
    # seeds 0 and 1). A cable of one colour under one of another is cut in two in its
    # colour's mask: the others' cables (and their rims) may hide it.
    paths = []
    for i, m in enumerate(masks):
        if len(masks) < 2:
            paths += trace_mask(m, hidden=objects)
            continue
        hidden = _rims(masks[:i] + masks[i + 1:])
        # A cable left in pieces under others is joined across them, from ends next to them.
        width = mask_width(m)
        k = 2 * max(1, round(JOIN_NEAR_WIDTHS * width)) + 1
        near = cv2.dilate(hidden.view(np.uint8), np.ones((k, k), np.uint8)) > 0
        paths += join_pieces(trace_mask(m, hidden=hidden | objects), m | hidden, width,
                             ends_at=near)
    area = sum(int(np.count_nonzero(m)) for m in masks)
    return paths, area / max(1e-9, sum(p.length_px for p in paths))


def _grown(hsv: UInt8Array, allowed: UInt8Array, cls: Colour, mask: BoolArray,
           min_area: int) -> BoolArray:
    """Return a class's mask grown by its loose window only where that is the cable's rim.

    Only loose pixels within ``RIM_REACH_PX`` of the mask (a shaded rim, not a table of a
    nearby hue), and not at all when the growth takes in more than ``LOOSE_GAIN`` times it.
    """
    return with_loose(hsv, allowed, cls, mask, min_area, LOOSE_GAIN, RIM_REACH_PX)


def _rims(masks: list[BoolArray]) -> BoolArray:
    """Return the pixels of one or more masks grown by their rims."""
    union = np.logical_or.reduce(masks).view(np.uint8)
    out: BoolArray = cv2.dilate(union, SQUARE3, iterations=LIT_REACH_PX) > 0
    return out


def _class_masks(img: UInt8Array, target: Colour) -> list[BoolArray]:
    """Return the mask of a named colour's cables in a photo (none or one)."""
    hsv, allowed, min_area, min_len, max_width = _setting(img)
    cands = colour_candidates(hsv, allowed, target, min_area, min_len, 6.0, max_width, None,
                              PHOTO_HULL_RATIO)
    return [_grown(hsv, allowed, c.cls, c.mask, min_area) for c in cands[:1]]


def _auto_masks(img: UInt8Array, standout: BoolArray) -> list[BoolArray]:
    """Return one mask per cable-like colour class of a photo, and one of the other cables.

    The last holds the cable-like pixels that stand out of the background
    (``standout_mask``) away from the colour classes' cables: a cable of the table's own hue
    (orange on wood: the class takes in the table) or of no class.
    """
    hsv, allowed, min_area, min_len, max_width = _setting(img)
    cands = colour_candidates(hsv, allowed, None, min_area, min_len, 6.0, max_width, None,
                              PHOTO_HULL_RATIO)
    # A class whose pixels are mostly not cable-shaped, or in many pieces, is a texture's
    cands = [c for c in cands if c.share >= _MIN_SHARE and _pieces(c.mask) <= _MAX_PIECES]
    colours = [c for c in cands if c.cls is not CableColor.GREY] or cands[:1]
    kept: list[tuple[Colour, BoolArray, BoolArray]] = []  # class, long pieces, short ones
    for c in colours:
        if c.score < AUTO_SHARE * colours[0].score:
            continue
        # A cable's stretch between two cables crossing over it is a short piece of its
        # own: once the class is a cable's, its pieces as wide and at least
        # ``_PIECE_ASPECT`` times as long are kept where they end at another class's cable
        # or at anything else standing out of the background (not a block of the cable's
        # colour lying on its own: a clip, a component).
        m, _ = cable_like(c.parts, min_len, 6.0, max_width, _PIECE_ASPECT,
                          extra_length_px=0.0, min_hull_ratio=PHOTO_HULL_RATIO)
        kept.append((c.cls, c.mask, m & ~c.mask))
    out: list[BoolArray] = []
    for i, (cls, long, short) in enumerate(kept):
        near = standout & ~_rims([long | short])
        others = [lo | sh for j, (_, lo, sh) in enumerate(kept) if j != i]
        if others:
            near |= _rims(others)
        # (the rims are left out of ``near``: a piece meets it this close)
        near = cv2.dilate(near.view(np.uint8), SQUARE3, iterations=LIT_REACH_PX + 1) > 0
        out.append(_grown(hsv, allowed, cls, long | grow(short & near, short), min_area))
    taken = {cls for cls, _, _ in kept}
    out += [_grown(hsv, allowed, cls, m, min_area)
            for cls, m in _cut_classes(hsv, allowed, taken, out, min_area, min_len, max_width)]
    rest = standout.copy()
    if out:
        rest &= ~_rims(out)  # the found cables' pixels, their anti-aliased rims and shadows
    m, score = cable_like(clean_parts(rest, min_area), min_len, 6.0, max_width,
                          min_hull_ratio=PHOTO_HULL_RATIO)
    share = int(np.count_nonzero(m)) / max(1, int(np.count_nonzero(rest)))
    return [*out, m] if score > 0 and share >= _MIN_SHARE and _pieces(m) <= _MAX_PIECES \
        else out


def _cut_classes(hsv: UInt8Array, allowed: UInt8Array, taken: set[Colour],
                 found: list[BoolArray], min_area: int, min_len: float, max_width: float
                 ) -> list[tuple[CableColor, BoolArray]]:
    """Return the colour classes of cables cut into short pieces by the ``found`` ones.

    A cable under several others of other colours is, in its class, a row of pieces a few
    widths long: none is long enough alone. A class not ``taken`` counts when its pieces at
    least ``_PIECE_ASPECT`` times as long as wide hold most of its pixels (``_MIN_SHARE``),
    come to ``min_len`` in all, and nearly all (``_CUT_TOUCH``) end at a found cable.
    """
    if not found:
        return []
    near = cv2.dilate(np.logical_or.reduce(found).view(np.uint8), SQUARE3,
                      iterations=LIT_REACH_PX)
    out: list[tuple[CableColor, BoolArray]] = []
    for cls in CableColor:
        if cls in taken or cls is CableColor.GREY:
            continue
        raw = class_pixels(hsv, allowed, cls)
        m, score = cable_like(clean_parts(raw, min_area), min_len, _PIECE_ASPECT, max_width,
                              extra_length_px=0.0, min_hull_ratio=PHOTO_HULL_RATIO)
        if score < min_len or np.count_nonzero(m) < _MIN_SHARE * np.count_nonzero(raw):
            continue
        n, labels = cv2.connectedComponents(m.view(np.uint8), connectivity=8)
        touching = np.unique(labels[(near > 0) & m])
        if n - 1 <= _MAX_PIECES and np.count_nonzero(touching) >= _CUT_TOUCH * (n - 1):
            out.append((cls, m))
    return out


def _setting(img: UInt8Array) -> tuple[UInt8Array, UInt8Array, int, float, float]:
    """Return a photo's HSV, the all-allowed (H, W) uint8 ones, and its least piece area,
    least cable length and widest cable (px)."""
    hgt, wid = img.shape[:2]
    min_area = max(15, int(2e-5 * hgt * wid))
    return (hsv_image(img), np.ones((hgt, wid), np.uint8), min_area, 0.1 * min(hgt, wid),
            MAX_WIDTH_FRAC * min(hgt, wid))


def _pieces(mask: BoolArray) -> int:
    """Return the number of 8-connected components of a (H, W) bool mask."""
    return int(cv2.connectedComponents(mask.view(np.uint8), connectivity=8)[0]) - 1


def standout_mask(image_bgr: UInt8Array, *, cell_px: int = 4,
                  min_distance: float = 20.0) -> BoolArray:
    """Return the (H, W) bool pixels of a BGR photo whose colour stands out of the background.

    The background is the CIELAB image median-filtered at 1 / ``cell_px`` scale over a
    window of 15 % of the image's smaller side (much wider than a cable, so cables crossing
    in it do not become the background); a pixel is kept when its Lab distance to it passes
    Otsu's threshold of those distances and ``min_distance``.
    """
    hgt, wid = image_bgr.shape[:2]
    lab = cv2.cvtColor(cv2.medianBlur(image_bgr, 3), cv2.COLOR_BGR2LAB)
    small = cv2.resize(lab, (max(1, wid // cell_px), max(1, hgt // cell_px)),
                       interpolation=cv2.INTER_AREA)
    k = max(3, int(0.15 * min(hgt, wid) / cell_px) | 1)
    bg = cv2.resize(cv2.medianBlur(small, min(k, 255)), (wid, hgt),
                    interpolation=cv2.INTER_LINEAR)
    diff = cv2.absdiff(lab, bg).astype(np.float32)
    dist = cv2.sqrt(cv2.transform(diff * diff, np.ones((1, 3), np.float32)))
    d8 = np.clip(dist, 0, 255).astype(np.uint8)
    otsu, _ = cv2.threshold(d8, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    out: BoolArray = d8 > max(otsu, min_distance)
    return out
