"""Join the pieces of one cable across what hides it (instance masks, colour classes).

A cable lying under another is cut in two in its own mask. Where the cubic from one piece's
end, leaving along its direction, into another's runs over the cable's own pixels or the
hiding ones, the two are one cable: joined least bending first (``join_pieces``). Coordinates:
(x, y) pixels.
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import numpy.typing as npt

from data.types import Centreline
from detection.bending import arclen, fit_direction, hermite, turn_cost
from detection.pieces import BoolArray

FloatArray = npt.NDArray[np.float64]

#: A join may run over at most this many cable widths of background (off the instance and
#: the others): a cable under another is hidden by it, not by the background.
JOIN_OFF_WIDTHS = 1.0
#: ... and bend at most this much (rad^2, ``bending.turn_cost``: an S turning 94 degrees at
#: each end, an arc 160: a cable turns under another; bench/trace.py --instances, 640x480
#: seeds 0 / 1: 4.0 gave 279 / 284 of 313 / 319 cables, 8.0 283 / 286, no limit the same).
JOIN_MAX_BEND = 8.0


def mask_width(mask: BoolArray) -> float:
    """Return a mask's cable width (px): twice its 95th-percentile distance to the edge."""
    dt = cv2.distanceTransform(mask.view(np.uint8), cv2.DIST_L2, 3)
    return 2.0 * float(np.percentile(dt[dt > 0], 95)) if dt.any() else 1.0


def join_pieces(pieces: list[Centreline], cover: BoolArray, width: float,
                ends_at: BoolArray | None = None) -> list[Centreline]:
    """Join the pieces of one cable into as few paths as smooth gaps over ``cover`` allow.

    Each gap is the cubic from one piece's end, leaving along its direction, into another's
    (or the straight line, turning at both ends, where that runs less off ``cover``); it is a
    joint when at most ``JOIN_OFF_WIDTHS`` cable widths of it lie off ``cover`` (the (H, W)
    bool pixels of the cable and of what may hide it) and it bends at most ``JOIN_MAX_BEND``.
    Joints are taken least bending first, each end once, no cycle.
    ``ends_at``: (H, W) bool; only ends lying on it may join (several cables of one colour:
    the ends cut by a cable over them, not two cables' own ends side by side).
    """
    if len(pieces) < 2:
        return pieces
    ends = [_end(p.points_px, at_start, width) for p in pieces for at_start in (True, False)]
    free = [True] * len(ends) if ends_at is None else \
        _on(ends_at, np.array([e[0] for e in ends])).tolist()
    cands = []
    for a, b in itertools.combinations(range(len(ends)), 2):
        if a // 2 == b // 2 or not (free[a] and free[b]):
            continue
        (pa, da), (pb, db) = ends[a], ends[b]
        gap = hermite(pa, da, pb, -db)
        off = float(np.count_nonzero(~_on(cover, gap))) if len(gap) else 0.0
        bend = turn_cost(pa, da, pb, -db)
        if off > JOIN_OFF_WIDTHS * width:  # the straight line, if it keeps to the cover
            n = max(2, int(np.ceil(np.hypot(*(pb - pa)))))
            line = pa + np.linspace(0.0, 1.0, n + 1)[1:-1, None] * (pb - pa)
            loff = float(np.count_nonzero(~_on(cover, line)))
            if loff < off:
                gap, off = line, loff
                bend = turn_cost(pa, da, pb, -db, cubic=False)
        if off <= JOIN_OFF_WIDTHS * width and bend <= JOIN_MAX_BEND:
            cands.append((bend + off / width, a, b, gap))
    cands.sort(key=lambda c: c[0])
    parent = list(range(len(pieces)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    link: dict[int, tuple[int, FloatArray]] = {}  # end -> (the end it joins, the gap to it)
    for _, a, b, gap in cands:
        if a in link or b in link or root(a // 2) == root(b // 2):
            continue
        parent[root(a // 2)] = root(b // 2)
        link[a], link[b] = (b, gap), (a, gap[::-1])
    out = []
    done: set[int] = set()
    for start in range(len(ends)):
        if start // 2 in done or start in link:
            continue  # a chain is walked from a free end
        parts, conf, end = [], [], start
        while True:
            k = end // 2
            done.add(k)
            pts = pieces[k].points_px
            parts.append(pts if end % 2 == 0 else pts[::-1])
            conf.append(pieces[k].confidence)
            far = end ^ 1
            if far not in link:
                break
            end, gap = link[far]
            parts.append(gap)
        xy = np.concatenate(parts)
        out.append(Centreline(xy, None, float(arclen(xy)[-1]), None, min(conf)))
    return out


def _end(points: FloatArray, at_start: bool, width: float) -> tuple[FloatArray, FloatArray]:
    """Return a path's end point and its direction out of the path there.

    The direction is fitted over two widths beyond the last half width (a skeleton cut by an
    occluder curls towards a corner).
    """
    pts = points if at_start else points[::-1]
    s = arclen(pts)
    i = min(int(np.searchsorted(s, 0.5 * width)), len(pts) - 1)
    seg = pts[(s >= s[i]) & (s <= s[i] + max(2.0 * width, 6.0))]
    if len(seg) < 2:
        seg = pts[:2]
    return pts[0], -fit_direction(seg)


def _on(mask: BoolArray, xy: FloatArray) -> npt.NDArray[np.bool_]:
    """Return whether each (x, y) point lies on ``mask`` (points outside the image: off)."""
    c, r = np.rint(xy[:, 0]).astype(np.int64), np.rint(xy[:, 1]).astype(np.int64)
    inside = (r >= 0) & (r < mask.shape[0]) & (c >= 0) & (c < mask.shape[1])
    out = np.zeros(len(xy), np.bool_)
    out[inside] = mask[r[inside], c[inside]]
    return out
