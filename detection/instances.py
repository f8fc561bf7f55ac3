"""Trace a label map instance by instance (``batch trace --mask`` on instance masks).

In an instance mask each instance is one cable: it is traced on its own, the other instances
being pixels that may hide it (a cable under another is cut in two in its own instance). Its
pieces that lie along a longer one are dropped, and the rest are joined into one path where a
smooth curve from end to end runs over the cable's own or the hiding pixels (the stretch
under another cable), least bending first. Coordinates: (x, y) pixels.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from data.types import Centreline
from detection.image import frame_centreline
from detection.joins import join_pieces, mask_width, route_hidden
from detection.photo import trace_large_mask, work_size
from detection.pieces import SQUARE3
from detection.trace import trace_mask

FloatArray = npt.NDArray[np.float64]


def trace_instances(labels: npt.NDArray[np.integer]) -> list[Centreline]:
    """Trace each instance of a (H, W) label map (0 background) on its own, longest first.

    The other instances (grown by 2 px, their anti-aliased edges) are pixels that may hide
    it; its pieces are joined across them (``joins.join_pieces``) and its stretches under them
    led along their middle (``joins.route_hidden``). One instance or none: the
    mask's cables are traced together (``photo.trace_large_mask``).
    """
    ids = [int(v) for v in np.unique(labels) if v != 0]
    if len(ids) < 2:
        return trace_large_mask(labels != 0)
    # a large map is traced shrunk, as a mask is (``photo.trace_large_mask``)
    size = work_size(labels != 0)
    small = labels if size is None else cv2.resize(
        np.asarray(labels, np.int32), size, interpolation=cv2.INTER_NEAREST)
    cable = small != 0
    paths = []
    for v in ids:
        m = small == v
        if not m.any():
            continue
        others = cv2.dilate((cable & ~m).view(np.uint8), SQUARE3, iterations=2) > 0
        width = mask_width(m)
        pieces = _unrepeated(trace_mask(m, hidden=others), width)
        paths += [route_hidden(p, m, m | others, width)
                  for p in join_pieces(pieces, m | others, width, routes=True)]
    if size is not None:
        paths = [frame_centreline(p, labels.shape[1] / small.shape[1]) for p in paths]
    return sorted(paths, key=lambda p: -p.length_px)


def _unrepeated(paths: list[Centreline], width: float) -> list[Centreline]:
    """Return one cable's paths (longest first) less those lying along a longer one.

    A piece of an instance between two cables over it may come out both in the bridged path
    and on its own: within the cable's width of a longer path everywhere, it is that one.
    """
    kept: list[Centreline] = []
    for p in sorted(paths, key=lambda p: -p.length_px):
        if not any(_within(p.points_px, q.points_px, width) for q in kept):
            kept.append(p)
    return kept


def _within(a: FloatArray, b: FloatArray, tol: float) -> bool:
    """Return whether every (x, y) point of polyline ``a`` lies within ``tol`` of b's."""
    d, _ = cKDTree(b).query(a, distance_upper_bound=tol)
    return bool(np.isfinite(d).all())
