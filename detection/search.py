"""Where the cable is searched for on a board, and how its traced pieces leave the board.

The search covers the board, inset from its edge and with its components left out; the pieces
traced there are mapped to the board frame (mm), cut where the tracer bridged a gap, and their
ends flagged when they leave the board (``detection.assemble`` continues those outside).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from data.board import BoardSpec, shape_outline
from data.types import BoardPose, Centreline
from detection.assemble import Piece, end_direction
from detection.board import grow_shape

FloatArray = npt.NDArray[np.float64]
U8Image = npt.NDArray[np.uint8]

#: Components are left out of the cable search grown by this (mm).
EXCLUDE_GROW_MM = 2.5
#: The cable is searched for on the board, this far (mm) inside its edge (the dark rim and
#: the board's shadow on the table look like cables to a colour segmentation).
EDGE_INSET_MM = 1.5
#: A path end leaves the board when the cable mask reaches the board's edge within this
#: distance (mm) of it.
LEAVE_MM = 10.0
#: ... and its traced end is at most this far (mm) inside the board edge (the skeleton of a
#: cable cut by the searched edge ends about half a cable width inside it; one that ends
#: near the edge, or runs along it, ends further in).
LEAVE_EDGE_MM = 3.2
#: ... or at most this far (mm) when it runs out towards the edge: the cosine between its
#: direction over its last ``LEAVE_RUN_MM`` and the edge's outward normal is at least
#: ``LEAVE_COS`` (a wide cable cut by the edge ends up to about half its width further in; a
#: cable that ends near the edge or runs along it does not head out).
LEAVE_EDGE_FAR_MM = 4.7
LEAVE_RUN_MM = 16.0
LEAVE_COS = 0.5
#: Width (px) of the band along the inset board edge that tells a cable leaving the board.
EDGE_BAND_PX = 3
#: A cable seen only between these distances (mm) outside the board is CABLE_OFF_BOARD.
RING_MM = (12.0, 80.0)
#: A traced path is cut where it runs this far (px) off the cable mask between two stretches
#: on it (a gap the tracer bridged).
BRIDGE_PX = 6.0


@dataclass(frozen=True, eq=False)
class SearchMasks:
    """Where the cable is searched for, in a window of the frame.

    Attributes:
        roi: (x0, y0, x1, y1) px, the board's window.
        exclude: (y1 - y0, x1 - x0) bool, left out of the cable search (off the board,
            components).
        edge: the same shape, the band along the inside of the searched board's edge.
        ring_roi, ring: the window and left-out mask of the off-board search.
    """

    roi: tuple[int, int, int, int]
    exclude: npt.NDArray[np.bool_]
    edge: npt.NDArray[np.bool_]
    ring_roi: tuple[int, int, int, int]
    ring: npt.NDArray[np.bool_]


def search_masks(shape: tuple[int, ...], pose: BoardPose, size_mm: tuple[float, float],
                 board: BoardSpec | None) -> SearchMasks:
    """Return the cable search window and masks on a board of ``size_mm``, and the off-board
    (ring) ones.

    The cable search covers the board's bounding box and leaves out everything but the
    board (inset by ``EDGE_INSET_MM``) and its components (grown by
    ``EXCLUDE_GROW_MM``); the off-board search covers the ring ``RING_MM`` only.
    """
    h, w = int(shape[0]), int(shape[1])
    bw, bh = size_mm

    def box(m: float) -> FloatArray:
        return densify_px(pose, np.array([[-m, -m], [bw + m, -m], [bw + m, bh + m],
                                           [-m, bh + m]]))

    def window(poly: FloatArray) -> tuple[int, int, int, int]:
        x0 = max(0, math.floor(float(poly[:, 0].min())) - 2)
        y0 = max(0, math.floor(float(poly[:, 1].min())) - 2)
        x1 = min(w, math.ceil(float(poly[:, 0].max())) + 3)
        y1 = min(h, math.ceil(float(poly[:, 1].max())) + 3)
        return (x0, y0, x1, y1) if x1 - x0 >= 8 and y1 - y0 >= 8 else (0, 0, w, h)

    def fill(mask: U8Image, win: tuple[int, int, int, int], poly_px: FloatArray,
             value: int) -> None:
        off = np.array(win[:2], np.float64)
        cv2.fillPoly(mask, [np.round((poly_px - off) * 16).astype(np.int32)], value,
                     cv2.LINE_8, shift=4)

    board_px = box(-EDGE_INSET_MM)
    roi = window(board_px)
    keep = np.zeros((roi[3] - roi[1], roi[2] - roi[0]), np.uint8)
    fill(keep, roi, board_px, 255)
    inner = cv2.erode(keep, np.ones((2 * EDGE_BAND_PX + 1, 2 * EDGE_BAND_PX + 1), np.uint8))
    edge = (keep > 0) & (inner == 0)
    for comp in board.components if board is not None else ():
        outline = shape_outline(grow_shape(comp.shape, EXCLUDE_GROW_MM), sides=32)
        fill(keep, roi, pose.mm_to_px(outline), 0)
    outer = box(RING_MM[1])
    ring_roi = window(outer)
    ring = np.zeros((ring_roi[3] - ring_roi[1], ring_roi[2] - ring_roi[0]), np.uint8)
    fill(ring, ring_roi, outer, 255)
    fill(ring, ring_roi, box(RING_MM[0]), 0)
    return SearchMasks(roi, keep == 0, edge, ring_roi, ring == 0)


def board_pieces(paths: list[Centreline], mask: npt.NDArray[np.bool_], masks: SearchMasks,
                 pose: BoardPose, size: tuple[float, float]) -> list[Piece]:
    """Return the traced paths (full-frame px) as pieces in mm, cut where the tracer bridged a
    gap (``split_at_bridges``), each end flagged when it leaves the board.

    An end leaves the board when the cable mask (``mask``, of the window ``masks.roi``)
    reaches the searched board's edge within ``LEAVE_MM`` of it and the traced end is within
    ``LEAVE_EDGE_MM`` of the edge (``heads_out``).
    """
    x0, y0 = masks.roi[0], masks.roi[1]
    touch = np.argwhere(mask & masks.edge)[:, ::-1] + np.array([x0, y0], np.float64)
    scale = px_per_mm(pose, size)
    pieces = []
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    for p in [q for path in paths for q in split_at_bridges(path, grown, (x0, y0))]:
        leaves = [False, False]
        if len(touch):
            for k, end in enumerate((p.points_px[0], p.points_px[-1])):
                d = np.hypot(*(touch - end).T).min()
                leaves[k] = bool(d <= LEAVE_MM * scale)
        mm = pose.px_to_mm(p.points_px)
        for k in (0, 1):
            leaves[k] = leaves[k] and heads_out(mm, k == 0, size)
        pieces.append(Piece(mm, p.confidence, leaves))
    return pieces


def heads_out(mm: FloatArray, at_start: bool, size: tuple[float, float]) -> bool:
    """Return whether a path (N, 2) mm whose cable mask reaches the board edge near one end
    leaves the board there: that end is within ``LEAVE_EDGE_MM`` of the edge, or within
    ``LEAVE_EDGE_FAR_MM`` and heading out across it."""
    end = mm[0] if at_start else mm[-1]
    gaps = np.array([end[0], size[0] - end[0], end[1], size[1] - end[1]])
    k = int(np.argmin(gaps))
    if float(gaps[k]) <= LEAVE_EDGE_MM:
        return True
    if float(gaps[k]) > LEAVE_EDGE_FAR_MM:
        return False
    normal = np.zeros(2)
    normal[k // 2] = -1.0 if k % 2 == 0 else 1.0
    return float(end_direction(mm, at_start, LEAVE_RUN_MM) @ normal) >= LEAVE_COS


def split_at_bridges(path: Centreline, mask: npt.NDArray[np.bool_], off: tuple[int, int]
                      ) -> list[Centreline]:
    """Cut a traced path where it runs off ``mask`` (the cable mask grown by 1 px, of the
    window at ``off`` px) between two stretches on it.

    The tracer bridges aligned ends across gaps one joint at a time, by shape alone; the
    assembly, which knows the tunnels, the components and the board's edge, decides those
    joints again in its global choice.
    """
    pts = path.points_px
    h, w = mask.shape
    xy = np.round(pts - np.array(off, np.float64)).astype(np.int64)
    inside = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
    on = np.zeros(len(pts), np.bool_)
    on[inside] = mask[xy[inside, 1], xy[inside, 0]]
    if not on.any():
        return [path]
    # the runs of points off the mask between two points on it; the ends stay (a path is
    # continued past the mask's edge where the cable leaves the image)
    idx = np.flatnonzero(on)
    cuts = []
    for k, j in itertools.pairwise(idx):
        if j - k > 1 and float(np.hypot(*np.diff(pts[k:j + 1], axis=0).T).sum()) >= BRIDGE_PX:
            cuts.append((k + 1, j))
    if not cuts:
        return [path]
    bounds = [0] + [c for cut in cuts for c in cut] + [len(pts)]
    out = [pts[bounds[i]:bounds[i + 1]] for i in range(0, len(bounds), 2)]
    return [Centreline(q, None, float(np.hypot(*np.diff(q, axis=0).T).sum()), None,
                       path.confidence) for q in out if len(q) >= 2]


def px_per_mm(pose: BoardPose, size: tuple[float, float]) -> float:
    """Return the mean image scale over the board, px per mm."""
    w, h = size
    c = pose.corners_px
    sides = np.hypot(*(c - np.roll(c, -1, axis=0)).T)
    return float(sides.sum() / (2 * (w + h)))


def densify_px(pose: BoardPose, ring_mm: FloatArray, n: int = 8) -> FloatArray:
    """Map a closed mm polygon (K, 2) to px with ``n`` points per side (lines stay lines under
    a homography, but points behind the camera would not; dense sampling keeps the bbox sane).
    """
    pts = []
    k = len(ring_mm)
    for i in range(k):
        a, b = ring_mm[i], ring_mm[(i + 1) % k]
        for t in np.linspace(0, 1, n, endpoint=False):
            pts.append(a + t * (b - a))
    out: FloatArray = pose.mm_to_px(np.array(pts))
    return out
