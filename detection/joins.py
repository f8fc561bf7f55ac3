"""Join the pieces of one cable across what hides it (instance masks, colour classes).

A cable lying under another is cut in two in its own mask. Where the cubic from one piece's
end, leaving along its direction, into another's runs over the cable's own pixels or the
hiding ones, the two are one cable: joined least bending first (``join_pieces``). A stretch
of a path that runs hidden is then led along the middle of what hides it
(``route_hidden``): the cable lies somewhere under it, and a curve fitted to the ends either
side cuts across. Coordinates: (x, y) pixels.
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import numpy.typing as npt
from scipy.cluster.hierarchy import DisjointSet
from skimage.graph import route_through_array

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
#: A joint through the cover (``join_pieces(routes=True)``) is at most this many times as long
#: as the distance between the ends (bench/trace.py --instances, 640x480 seeds 0 / 1: 295 /
#: 307 -> 296 / 308 of 313 / 319 cables, stray paths 13 / 9 -> 0 / 0; 2.0 the same).
JOIN_ROUTE_STRETCH = 1.3
#: A hidden stretch is rerouted when this share of it lies on the hiding pixels (not a gap the
#: tracer bridged across the background; 0.9 lost 3 cables on route_hidden's seeds) ...
ROUTE_ON_COVER = 0.5
#: ... and it is at least this many cable widths long (a cable crossing under another at a
#: good angle is hidden for about a width, and goes straight on; route_hidden's seeds: 0
#: widths 296 / 308, 1.5 294 / 300, 2 291 / 296) ...
ROUTE_MIN_WIDTHS = 1.0
#: ... and the route is at most this many times as long as the stretch.
ROUTE_MAX_STRETCH = 2.0
#: The route's cost per pixel off the cover (on it: 1 / (1 + distance to its edge)^2).
ROUTE_OFF_COST = 100.0


def mask_width(mask: BoolArray) -> float:
    """Return a mask's cable width (px): twice its 95th-percentile distance to the edge."""
    dt = cv2.distanceTransform(mask.view(np.uint8), cv2.DIST_L2, 3)
    return 2.0 * float(np.percentile(dt[dt > 0], 95)) if dt.any() else 1.0


def join_pieces(pieces: list[Centreline], cover: BoolArray, width: float,
                ends_at: BoolArray | None = None, *, routes: bool = False) -> list[Centreline]:
    """Join the pieces of one cable into as few paths as smooth gaps over ``cover`` allow.

    Each gap is the cubic from one piece's end, leaving along its direction, into another's
    (or the straight line, turning at both ends, where that runs less off ``cover``); it is a
    joint when at most ``JOIN_OFF_WIDTHS`` cable widths of it lie off ``cover`` (the (H, W)
    bool pixels of the cable and of what may hide it) and it bends at most ``JOIN_MAX_BEND``.
    Joints are taken least bending first, each end once, no cycle.
    ``ends_at``: (H, W) bool; only ends lying on it may join (several cables of one colour:
    the ends cut by a cable over them, not two cables' own ends side by side). ``routes``:
    the pieces are one cable (an instance), and two ends no cubic or line joins may still be
    joined along the cheapest way through ``cover`` (``route_hidden``'s), at most
    ``JOIN_ROUTE_STRETCH`` times as long as the distance between them, after the others (a
    cable lying under another along a curve).
    """
    if len(pieces) < 2:
        return pieces
    ends = [_end(p.points_px, at_start, width) for p in pieces for at_start in (True, False)]
    free = [True] * len(ends) if ends_at is None else \
        _on(ends_at, np.array([e[0] for e in ends])).tolist()
    cands = []
    rough: list[tuple[float, int, int]] = []  # (distance, end, end) no smooth gap joins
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
        elif routes:
            rough.append((float(np.hypot(*(pb - pa))), a, b))
    cands.sort(key=lambda c: c[0])
    chains = DisjointSet(range(len(pieces)))
    link: dict[int, tuple[int, FloatArray]] = {}  # end -> (the end it joins, the gap to it)
    for _, a, b, gap in cands:
        if a in link or b in link or chains.connected(a // 2, b // 2):
            continue
        chains.merge(a // 2, b // 2)
        link[a], link[b] = (b, gap), (a, gap[::-1])
    for chord, a, b in sorted(rough):  # after every smooth joint, the nearest ends first
        if a in link or b in link or chains.connected(a // 2, b // 2):
            continue
        r = _route(cover, ends[a][0], ends[b][0], width)
        if r is None or not _on(cover, r).all() or float(arclen(np.vstack(
                [ends[a][0], r, ends[b][0]]))[-1]) > JOIN_ROUTE_STRETCH * chord + width:
            continue
        chains.merge(a // 2, b // 2)
        link[a], link[b] = (b, r), (a, r[::-1])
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


def route_hidden(path: Centreline, own: BoolArray, cover: BoolArray,
                 width: float) -> Centreline:
    """Return ``path`` with each stretch hidden under another cable led along its middle.

    A stretch is a run of points off ``own`` (the cable's (H, W) bool pixels) between two on it,
    at least ``ROUTE_ON_COVER`` on ``cover`` (its pixels and the hiding ones) and
    ``ROUTE_MIN_WIDTHS`` long. It is replaced by the cheapest route through ``cover`` between
    its neighbours, cheapest along the middle of the hiding cable
    (``skimage.graph.route_through_array``), smoothed over a cable width, when that stays on
    ``cover`` and is at most ``ROUTE_MAX_STRETCH`` times as long (bench/trace.py --instances,
    640x480 seeds 0 / 1: 284 / 288 -> 295 / 307 of 313 / 319 cables: the bridge's cubic across a
    long hidden stretch left the cable by over half a width). Not used on photos: with several
    colours it lost as many as it won (seeds 0-2, 817 -> 813 with the 1.5-width minimum), their
    masks' rims blurring where a cable is hidden.
    """
    xy = path.points_px
    on, covered = _on(own, xy), _on(cover, xy)
    s = arclen(xy)
    parts, start, changed = [], 0, False
    k, n = 0, len(xy)
    while k < n:
        if on[k]:
            k += 1
            continue
        j = k
        while j < n and not on[j]:
            j += 1
        if k > 0 and j < n and covered[k:j].mean() >= ROUTE_ON_COVER and \
                float(s[j] - s[k - 1]) >= ROUTE_MIN_WIDTHS * width:
            r = _route(cover, xy[k - 1], xy[j], width)
            if r is not None and len(r) and _on(cover, r).all() and \
                    float(arclen(np.vstack([xy[k - 1], r, xy[j]]))[-1]) \
                    <= ROUTE_MAX_STRETCH * float(s[j] - s[k - 1]) + width:
                parts += [xy[start:k], r]
                start, changed = j, True
        k = j
    if not changed:
        return path
    parts.append(xy[start:])
    new = np.concatenate(parts)
    return Centreline(new, None, float(arclen(new)[-1]), None, path.confidence)


def _route(cover: BoolArray, pa: FloatArray, pb: FloatArray, width: float) -> FloatArray | None:
    """Return the interior (K, 2) (x, y) points of the cheapest way from ``pa`` to ``pb``
    through ``cover`` (cheapest along its middle), smoothed over a cable width."""
    m = int(2 * width) + 2
    h, w = cover.shape
    x0, y0 = max(0, int(min(pa[0], pb[0])) - m), max(0, int(min(pa[1], pb[1])) - m)
    x1 = min(w, int(max(pa[0], pb[0])) + m + 1)
    y1 = min(h, int(max(pa[1], pb[1])) + m + 1)
    win = cover[y0:y1, x0:x1]
    dt = cv2.distanceTransform(win.view(np.uint8), cv2.DIST_L2, 3)
    cost = np.where(win, 1.0 / (1.0 + dt) ** 2, ROUTE_OFF_COST)
    rc = [(int(np.clip(round(float(p[1])) - y0, 0, y1 - y0 - 1)),
           int(np.clip(round(float(p[0])) - x0, 0, x1 - x0 - 1))) for p in (pa, pb)]
    steps, _ = route_through_array(  # type: ignore[no-untyped-call]  # skimage is untyped
        cost, rc[0], rc[1], fully_connected=True, geometric=True)
    xy = np.asarray(steps, np.float64)[:, ::-1] + [x0, y0]
    k = max(1, int(width / 2))
    if len(xy) > 2 * k + 2:
        box = np.ones(2 * k + 1) / (2 * k + 1)
        xy = np.stack([np.convolve(np.pad(xy[:, i], k, mode="edge"), box, mode="valid")
                       for i in (0, 1)], axis=1)
    return xy[1:-1] if len(xy) > 2 else None
