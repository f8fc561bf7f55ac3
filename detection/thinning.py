"""Clean a cable mask and thin it to a one-pixel-wide skeleton, component by component.

Cleaning drops specks, fills drop-out holes (keeping, when asked, the eyes of small loops)
and may smooth ragged edges. Masks are (H, W) bool, True on the cable; distance transforms
(H, W) float32, px. Each connected component is worked on in its own window, so the cost
follows the cable's area, not the frame's. ``detection.skeleton`` builds the skeleton's graph.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
from skimage.morphology import skeletonize

BoolArray = npt.NDArray[np.bool_]

#: A hole smaller than this many widths squared is never a loop's eye (a pore of the mask).
EYE_MIN_AREA = 0.25


def clean_mask(mask: BoolArray, *, min_area_px: int) -> tuple[BoolArray, npt.NDArray[np.float32]]:
    """Fill small holes and drop specks, per connected component.

    Args:
        mask: (H, W) bool, True on the cable.
        min_area_px: components smaller than this are dropped.

    Returns:
        The cleaned (H, W) bool mask and its (H, W) float32 distance transform, px.
    """
    clean, dt, _ = _clean(mask, min_area_px=min_area_px, skeleton=False)
    return clean, dt


def clean_and_skeletonise(mask: BoolArray, *, min_area_px: int, hole_factor: float = 0.5,
                          smooth_factor: float = 0.0, eye_factor: float = 0.0) -> tuple[
        BoolArray, npt.NDArray[np.float32], BoolArray]:
    """Clean a mask as ``clean_mask`` does and skeletonise it, in one pass over its components.

    ``hole_factor``: holes up to this many cable widths squared are filled, except, with
    ``eye_factor`` > 0, the eyes of small loops: holes whose centre lies deeper than
    ``eye_factor`` half widths inside the filled mask (``_eyes``);
    ``smooth_factor``: the edge is blurred and thresholded with sigma this many half widths
    (0: not smoothed; below 0.8 px it is not either).

    Returns:
        The cleaned (H, W) bool mask, its (H, W) float32 distance transform (px) and its
        (H, W) bool one-pixel-wide skeleton.
    """
    return _clean(mask, min_area_px=min_area_px, skeleton=True, hole_factor=hole_factor,
                  smooth_factor=smooth_factor, eye_factor=eye_factor)


def _clean(mask: BoolArray, *, min_area_px: int, skeleton: bool, hole_factor: float = 0.5,
           smooth_factor: float = 0.0, eye_factor: float = 0.0) -> tuple[
        BoolArray, npt.NDArray[np.float32], BoolArray]:
    given = np.ascontiguousarray(mask)
    m: npt.NDArray[np.uint8] = given.view(np.uint8) if given.dtype == np.bool_ else \
        given.astype(np.uint8, copy=False)
    out = np.zeros(mask.shape, np.bool_)
    skel = np.zeros(mask.shape, np.bool_)
    dt_full = np.zeros(mask.shape, np.float32)
    h, w = mask.shape
    pad = 4
    # The mask is sparse: work in its pixels' box grown by pad + 1. Each component's window
    # (its box grown by pad) lies in it, and the cleaned mask keeps a background ring there,
    # so the distance transform is the whole mask's.
    x0, y0, w0, h0 = cv2.boundingRect(m)
    if w0 == 0 or h0 == 0:
        return out, dt_full, skel
    box = (slice(max(0, y0 - pad - 1), min(h, y0 + h0 + pad + 1)),
           slice(max(0, x0 - pad - 1), min(w, x0 + w0 + pad + 1)))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(np.ascontiguousarray(m[box]),
                                                           connectivity=8)
    box_out, box_skel = out[box], skel[box]
    hb, wb = labels.shape
    for k in range(1, n):
        x, y, bw, bh, area = (int(v) for v in stats[k])
        if area < min_area_px:
            continue
        r0, r1 = max(0, y - pad), min(hb, y + bh + pad)
        c0, c1 = max(0, x - pad), min(wb, x + bw + pad)
        comp = labels[r0:r1, c0:c1] == k
        dt = _distance(comp.astype(np.uint8))
        halfwidth = float(np.percentile(dt[comp], 95))
        # Holes well below a cable's area are segmentation drop-outs: fill the 4-connected
        # background pieces up to hole_factor widths squared (skimage's
        # remove_small_holes). The gap between two cables that cross twice or run close is
        # larger: filled, it joins them into one band whose skeleton runs between them.
        max_hole = max(4, int(hole_factor * (2 * halfwidth) ** 2))
        _, holes, hole_stats, _ = cv2.connectedComponentsWithStats(
            np.logical_not(comp).view(np.uint8), connectivity=4)
        small = hole_stats[:, cv2.CC_STAT_AREA] <= max_hole
        small[0] = False  # the component itself
        # Specks of background (a ragged blob's pores) are no eye, however deep.
        cand = small & (hole_stats[:, cv2.CC_STAT_AREA] >= EYE_MIN_AREA * (2 * halfwidth) ** 2)
        if eye_factor > 0 and cand.any():
            small &= ~_eyes(comp, holes, small, cand, hole_stats, eye_factor * halfwidth)
        comp |= small[holes]
        sigma = smooth_factor * halfwidth
        if sigma >= 0.8:  # smooth ragged boundaries of thick cables; thin ones stay as drawn
            blurred = cv2.GaussianBlur(comp.astype(np.float32), (0, 0), sigma)
            # Where the cable is thin (a tapered part), the blur would erase it: keep it.
            r = int(np.ceil(2 * sigma))
            ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            thin = cv2.dilate(dt, ker) < 2.5 * sigma
            comp = (blurred >= 0.5) | (comp & thin)
        box_out[r0:r1, c0:c1] |= comp
        if skeleton:
            box_skel[r0:r1, c0:c1] |= skeletonize(comp)  # type: ignore[no-untyped-call]
    dt_full[box] = _distance(box_out.astype(np.uint8))
    if skeleton:
        box_skel &= box_out
    return out, dt_full, skel


def _eyes(comp: BoolArray, holes: npt.NDArray[np.int32], small: BoolArray, cand: BoolArray,
          stats: npt.NDArray[np.int32], ring_px: float) -> BoolArray:
    """Return which holes are the eye of a loop: ringed by cable deeper than ``ring_px``.

    A drop-out lies inside one cable's band: with it filled, no pixel of it is farther from
    the background than about a half width (a little more in a crossing). The eye of a
    small loop is ringed by the whole cable: its centre lies a full width beyond its rim.
    Only the ``cand`` holes are judged (``stats``: their boxes, as OpenCV gives them).
    """
    idx = np.flatnonzero(cand)
    x0, y0 = stats[idx, 0].min(), stats[idx, 1].min()
    x1 = (stats[idx, 0] + stats[idx, 2]).max()
    y1 = (stats[idx, 1] + stats[idx, 3]).max()
    # Deeper than ring_px is judged right when the window reaches that far round the holes.
    m = int(np.ceil(ring_px)) + 2
    win = (slice(max(0, y0 - m), y1 + m), slice(max(0, x0 - m), x1 + m))
    lab = holes[win]
    filled = comp[win] | small[lab]
    fdt = _distance(np.ascontiguousarray(filled).view(np.uint8))
    inside = cand[lab]
    depth = np.zeros(len(small), np.float64)
    np.maximum.at(depth, lab[inside], fdt[inside])
    out: BoolArray = cand & (depth >= ring_px)
    return out


def _distance(m: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
    """Return the L2 distance transform of a (H, W) 0/1 mask.

    A mask with no background pixel (a cable filling its window, an all-white mask) would
    get distances of about 1e20, and everything sized from them explode: its outside is
    taken as the background then.
    """
    if m.all():
        ring = cv2.copyMakeBorder(m, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
        return np.asarray(cv2.distanceTransform(ring, cv2.DIST_L2, 3), np.float32)[1:-1, 1:-1]
    return np.asarray(cv2.distanceTransform(m, cv2.DIST_L2, 3), np.float32)


def skeletonise(mask: BoolArray) -> BoolArray:
    """Return the one-pixel-wide (H, W) bool skeleton of a (H, W) bool mask.

    Each connected component is skeletonised in its own bounding box (plus a margin), so the
    cost follows the cable's area, not the frame's.
    """
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    out = np.zeros(mask.shape, np.bool_)
    h, w = mask.shape
    for k in range(1, n):
        x, y, bw, bh, _ = (int(v) for v in stats[k])
        r0, r1 = max(0, y - 1), min(h, y + bh + 1)
        c0, c1 = max(0, x - 1), min(w, x + bw + 1)
        comp = labels[r0:r1, c0:c1] == k
        out[r0:r1, c0:c1] |= skeletonize(comp)  # type: ignore[no-untyped-call]
    return out
