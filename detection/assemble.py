"""Assemble the traced pieces of a cable into its path on the board (board frame, mm).

The cable search covers the board only, and the components are left out of it, so one cable
can come back from the tracer in pieces: cut by a tunnel it runs through, by a stretch the
segmentation missed, or where it leaves the board and comes back. Pieces are joined, closest
first: through a tunnel (one end at each entrance), across a short gap, or through the
outside (both ends leave the board). An end that leaves the board is continued to
``OUTSIDE_MM`` beyond the edge, so the encoding sees the cable go outside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
XY = tuple[float, float]

#: Where a path leaves the board it is extended to this far (mm) outside.
OUTSIDE_MM = 8.0
#: The direction a path runs out is taken over this much (mm) of its end.
TANGENT_MM = 8.0
#: An end is continued along that direction when it meets the board's edge within this (mm).
TANGENT_REACH_MM = 15.0
#: Two piece ends closer than this (mm) are joined (a stretch the segmentation missed).
JOIN_MM = 20.0
#: A piece end this close (mm) to a tunnel entrance is taken to run into that tunnel.
TUNNEL_END_MM = 12.0
#: Two ends leaving the board closer than this (mm) are one cable that left and came back.
REJOIN_MM = 150.0


@dataclass
class Piece:
    """One traced piece: (N, 2) mm points, and whether each end (start, end) leaves the board."""

    mm: FloatArray
    confidence: float
    leaves: list[bool] = field(default_factory=lambda: [False, False])

    @property
    def length(self) -> float:
        """Return the polyline length, mm."""
        return float(np.hypot(*np.diff(self.mm, axis=0).T).sum()) if len(self.mm) > 1 else 0.0


def _end(p: Piece, e: int) -> FloatArray:
    out: FloatArray = p.mm[0] if e == 0 else p.mm[-1]
    return out


def _join(a: Piece, ea: int, b: Piece, eb: int, via: list[FloatArray]) -> Piece:
    """Join piece a at end ``ea`` to piece b at end ``eb`` through the points ``via``."""
    am = a.mm[::-1] if ea == 0 else a.mm  # a now ends at the joint
    bm = b.mm if eb == 0 else b.mm[::-1]  # b now starts at the joint
    a_leaves = a.leaves[1 - ea]
    b_leaves = b.leaves[1 - eb]
    parts = [am] + [v[None, :] for v in via] + [bm]
    return Piece(np.concatenate(parts), min(a.confidence, b.confidence), [a_leaves, b_leaves])


def end_direction(mm: FloatArray, at_start: bool, back_mm: float = TANGENT_MM) -> FloatArray:
    """Return the unit direction (2,) in which the path (N, 2) mm runs out at one end."""
    pts = mm[::-1] if at_start else mm
    seg = np.hypot(*np.diff(pts, axis=0).T)
    back = np.concatenate([[0.0], np.cumsum(seg[::-1])])  # arc length back from the end
    k = int(np.searchsorted(back, back_mm))
    ref = pts[max(0, len(pts) - 1 - min(k, len(pts) - 1))]
    d = pts[-1] - ref
    n = float(np.hypot(*d))
    out: FloatArray = d / n if n > 1e-9 else np.zeros(2)
    return out


def outward(p: FloatArray, size: tuple[float, float],
            direction: FloatArray | None = None) -> FloatArray:
    """Return where the cable is ``OUTSIDE_MM`` beyond the board edge, from its end ``p`` (mm).

    Along ``direction`` (the way the path runs out) when it leaves the board within
    ``TANGENT_REACH_MM``; else straight across the nearest edge.
    """
    w, h = size
    if direction is not None and float(np.hypot(*direction)) > 0.5:
        ts = []
        for axis, lim in ((0, 0.0), (0, w), (1, 0.0), (1, h)):
            if abs(direction[axis]) > 1e-9:
                t = (lim - p[axis]) / direction[axis]
                if t > 0:
                    ts.append(t)
        if ts and min(ts) <= TANGENT_REACH_MM:
            q: FloatArray = p + (min(ts) + OUTSIDE_MM) * direction
            return q
    d = np.array([p[0], w - p[0], p[1], h - p[1]])
    k = int(np.argmin(d))
    q = np.asarray(p, dtype=np.float64).copy()
    q[k // 2] = -OUTSIDE_MM if k % 2 == 0 else (w if k == 1 else h) + OUTSIDE_MM
    return q


def assemble(pieces: list[Piece], size: tuple[float, float],
             tunnels: list[tuple[XY, XY]]) -> list[Piece]:
    """Join the pieces of one cable; return the resulting paths, longest first.

    Args:
        pieces: the traced pieces, mm, with their ``leaves`` flags set.
        size: the board (width, height), mm.
        tunnels: each tunnel's two entrances (x, y) mm.
    """
    pieces = list(pieces)
    while True:
        best: tuple[float, int, int, int, int, list[FloatArray]] | None = None
        for i, a in enumerate(pieces):
            for j in range(i + 1, len(pieces)):
                b = pieces[j]
                for ea in (0, 1):
                    for eb in (0, 1):
                        cand = _joint(a, ea, b, eb, size, tunnels)
                        if cand is not None and (best is None or cand[0] < best[0]):
                            best = (cand[0], i, j, ea, eb, cand[1])
        if best is None:
            break
        _, i, j, ea, eb, via = best
        joined = _join(pieces[i], ea, pieces[j], eb, via)
        pieces = [p for k, p in enumerate(pieces) if k not in (i, j)] + [joined]
    for p in pieces:
        start = [outward(p.mm[0], size, end_direction(p.mm, True))[None, :]] \
            if p.leaves[0] else []
        end = [outward(p.mm[-1], size, end_direction(p.mm, False))[None, :]] \
            if p.leaves[1] else []
        p.mm = np.concatenate([*start, p.mm, *end])
    return sorted(pieces, key=lambda p: -p.length)


def _joint(a: Piece, ea: int, b: Piece, eb: int, size: tuple[float, float],
           tunnels: list[tuple[XY, XY]]) -> tuple[float, list[FloatArray]] | None:
    """Return (cost mm, via points) of joining a's end ``ea`` to b's end ``eb``, or None."""
    pa, pb = _end(a, ea), _end(b, eb)
    gap = float(np.hypot(*(pa - pb)))
    for ent0, ent1 in tunnels:
        for e_a, e_b in ((ent0, ent1), (ent1, ent0)):
            da, db = math.dist(pa, e_a), math.dist(pb, e_b)
            if da <= TUNNEL_END_MM and db <= TUNNEL_END_MM:
                return da + db, [np.asarray(e_a, np.float64), np.asarray(e_b, np.float64)]
    if a.leaves[ea] and b.leaves[eb]:
        if gap <= REJOIN_MM:
            return gap, [outward(pa, size, end_direction(a.mm, ea == 0)),
                         outward(pb, size, end_direction(b.mm, eb == 0))]
        return None
    if a.leaves[ea] or b.leaves[eb]:
        return None  # an end that leaves the board does not join one on it
    if gap <= JOIN_MM:
        return gap, []
    return None
