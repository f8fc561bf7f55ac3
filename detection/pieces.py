"""A binary mask as labelled pieces, and which of them are cable-like (long, thin, not a blob).

Shared by the colour (``detection.cable``) and the contrast (``detection.contrast``)
segmentations and by photo tracing (``detection.photo``).
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt
from scipy import ndimage

BoolArray = npt.NDArray[np.bool_]
UInt8Array = npt.NDArray[np.uint8]

#: A piece is kept whatever its outline when its width is at most this times the width of
#: the main cable (a curled end, a hook, a spiral: thin but neither long nor hollow).
EXTRA_WIDTH = 1.5
#: A component is hollow (a curved cable, not a filled blob or a board with holes) when its
#: convex hull is this many times its area.
HULL_RATIO = 2.0
#: ... or, with a lower ``min_hull_ratio``, at most this many holes: the eyes of its loops (the
#: white board of the sample photos, hull 1.34-1.49, has 47-84).
LOOP_HOLES = 3
#: A pixel's 4-neighbourhood (the rim of a component: its pixels with a background one).
_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
#: A pixel's 8-neighbourhood (dilations by a pixel a step).
SQUARE3 = np.ones((3, 3), np.uint8)


def window(mask: UInt8Array, margin: int) -> tuple[slice, slice] | None:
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


class Parts(NamedTuple):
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


def clean_parts(mask: BoolArray, min_area_px: int) -> Parts:
    """Close small breaks, drop specks (components below ``min_area_px``)."""
    shape = (int(mask.shape[0]), int(mask.shape[1]))
    # The opening and closing reach 1 + 2 px: in a box 5 px wider than the pixels, the
    # image border (which erosion treats as set) is where the mask is empty either way.
    box = window(mask.view(np.uint8), 5)
    if box is None:
        return Parts(shape, (slice(0, 0), slice(0, 0)), np.zeros((0, 0), np.uint8),
                      np.zeros((0, 0), np.int32), np.zeros((1, 5), np.int32),
                      np.zeros(1, np.bool_))
    m0 = np.ascontiguousarray(mask[box], np.uint8)
    m1 = cv2.morphologyEx(m0, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    m = np.asarray(cv2.morphologyEx(m1, cv2.MORPH_CLOSE,
                                    cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))), np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    kept = np.zeros(n, np.bool_)
    kept[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area_px
    return Parts(shape, box, m, np.asarray(labels, np.int32), np.asarray(stats, np.int32), kept)


def cable_like(
    parts: Parts, min_length_px: float, min_aspect: float, max_width_px: float,
    extra_aspect: float | None = None, joint_outline: bool = False,
    extra_length_px: float | None = None, min_hull_ratio: float = HULL_RATIO,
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
    hollow nor narrow enough alone (a board with holes is neither by far). Hollow: a hull at
    least ``HULL_RATIO`` times the component's area, or ``min_hull_ratio`` (below it: a thick
    cable in a close-up) with at most ``LOOP_HOLES`` holes (a board's are many).

    Once a cable-like component is found, any other component at most ``EXTRA_WIDTH`` times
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
    dt = np.asarray(cv2.distanceTransform(parts.closed, cv2.DIST_L2, 3), np.float32)
    widths = piece_widths(parts, dt)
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
        hollow = hull_ratio >= HULL_RATIO or (
            hull_ratio >= min_hull_ratio and _holes(s8) <= LOOP_HOLES)
        if hollow or rect_aspect >= min_aspect or \
                (joint_outline and hull_ratio * rect_aspect >= min_aspect):
            keep[k] = True
    if keep.any():
        ref = widths[int(np.argmax(np.where(keep, lengths, -1.0)))]
        lo_aspect = min_aspect if extra_aspect is None else extra_aspect
        keep |= parts.kept & (widths <= min(max_width_px, EXTRA_WIDTH * ref)) & \
            (lengths >= (min_length_px if extra_length_px is None else extra_length_px)) & \
            (lengths >= lo_aspect * widths)
    return parts.mask(keep), float(lengths[keep].sum())


def _holes(piece: UInt8Array) -> int:
    """Return the number of holes of a (H, W) uint8 0/1 piece (its inner outlines)."""
    _, hier = cv2.findContours(piece, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    return 0 if hier is None else int(np.count_nonzero(hier[0][:, 3] >= 0))


def grow(strict: BoolArray, loose: BoolArray) -> BoolArray:
    """Return ``strict`` plus the connected pieces of ``loose`` that touch it (hysteresis)."""
    both = (loose | strict).view(np.uint8)
    win = window(both, 0)
    if win is None:
        return strict
    n, labels = cv2.connectedComponents(np.ascontiguousarray(both[win]), connectivity=8)
    hit = np.zeros(n, np.bool_)
    hit[np.unique(labels[strict[win]])] = True
    hit[0] = False
    out = strict.copy()
    out[win] |= hit[labels]
    return out


def piece_widths(parts: Parts, dt: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
    """Return the (n,) widths of a mask's pieces: twice their distance transform's 95th
    percentile, at least 2 px; 0 for the specks and the background."""
    widths = np.zeros(len(parts.kept))
    for k in np.flatnonzero(parts.kept).tolist():
        x, y, bw, bh, _ = (int(v) for v in parts.stats[k])
        sub = parts.labels[y : y + bh, x : x + bw] == k
        widths[k] = 2.0 * max(1.0, float(np.percentile(dt[y : y + bh, x : x + bw][sub], 95)))
    return widths


#: ``fill_slits``: a hole is a highlight's slit when at most this share of the cable's
#: width wide ...
SLIT_WIDTH = 0.5
#: ... and the cable filled across it at most this many times as wide as elsewhere (two
#: cables or strands side by side, with the table between them, are twice as wide).
SLIT_SPAN = 1.3


def fill_slits(mask: BoolArray) -> BoolArray:
    """Return a (H, W) bool cable mask with the slits of specular highlights filled.

    A shiny cable's highlight runs along it and is left out of its colour, so its mask is
    two strips with a slit or a row of holes between them. A hole is filled when it is
    narrow (at most ``SLIT_WIDTH`` of the cable's width) and the cable filled across it is
    about as wide as elsewhere (``SLIT_SPAN``): the eye of a loop is wide, and the table
    between two cables lying side by side spans two widths.
    """
    m = np.ascontiguousarray(mask, np.uint8)
    box = window(m, 1)
    if box is None:
        return mask
    sub = np.pad(m[box], 1)
    n, holes = cv2.connectedComponents(1 - sub, connectivity=4)
    if n <= 2:  # the background alone
        return mask
    filled = sub.copy()
    filled[holes != holes[0, 0]] = 1
    dt = cv2.distanceTransform(filled, cv2.DIST_L2, 3)
    ridge = (dt >= cv2.dilate(dt, SQUARE3)) & (dt > 1.0)
    if not ridge.any():
        return mask
    width = 2.0 * float(np.median(dt[ridge]))
    hole_dt = cv2.distanceTransform((holes != holes[0, 0]).view(np.uint8) & (1 - sub),
                                    cv2.DIST_L2, 3)
    index = np.arange(n)
    span = np.asarray(ndimage.maximum(dt, holes, index))  # the filled cable's half-width
    thick = np.asarray(ndimage.maximum(hole_dt, holes, index))  # the hole's half-width
    slit = (2.0 * thick <= SLIT_WIDTH * width) & (2.0 * span <= SLIT_SPAN * width)
    slit[[0, holes[0, 0]]] = False
    out = mask.copy()
    out[box] |= slit[holes[1:-1, 1:-1]]
    return out
