"""Assemble the traced pieces of a cable into its path on the board (board frame, mm).

The cable search covers the board only, and the components are left out of it, so one cable
can come back from the tracer in pieces: cut by a tunnel it runs through, by a stretch the
segmentation missed, a crossing the tracer split, or where it leaves the board and comes back.
The pieces are joined by one global choice: the chain (a subset of the pieces, their order and
orientations) that maximises the length it covers minus the cost of its gaps. A gap costs its
length across open board, a tenth of that under a component or off the board, almost nothing
through a tunnel (one end at each entrance) or through the outside (both ends leave the
board), plus a bend term; a gap that bends back or runs far across open board is not a joint
at all; one too long or too bent may still run from an end at one tunnel mouth through the
tunnel, the rest of it judged from the other mouth on. An end that leaves the board is
continued to ``OUTSIDE_MM`` beyond the edge, so the encoding sees the cable go outside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import shapely

FloatArray = npt.NDArray[np.float64]
XY = tuple[float, float]

#: Where a path leaves the board it is extended to this far (mm) outside.
OUTSIDE_MM = 8.0
#: The direction a path runs out is taken over this much (mm) of its end.
TANGENT_MM = 8.0
#: An end is continued along that direction when it meets the board's edge within this (mm).
TANGENT_REACH_MM = 15.0
#: A gap may run at most this far (mm) across open board (a stretch the segmentation or the
#: tracer lost, e.g. a loop at a crossing); under components and off the board it may be
#: longer. A scene holds one cable, so pieces are far more often one cable than two.
JOIN_MM = 60.0
#: The longest gap (mm) between two pieces on the board, whatever it runs under.
MAX_GAP_MM = 90.0
#: Cost per mm of a gap under a component or off the board, against 1 across open board.
COVERED_COST = 0.1
#: Cost (mm) of a full reversal at one joint: ``BEND_MM * (1 - cos angle)`` per end.
BEND_MM = 15.0
#: No joint bends more than this (degrees) at either end (gaps shorter than
#: ``SHORT_GAP_MM`` are judged by the two ends' directions alone) ...
MAX_BEND_DEG = 100.0
#: ... unless the gap is long enough for a cable bent at this radius (mm) to turn that far.
BEND_RADIUS_MM = 15.0
SHORT_GAP_MM = 4.0
#: Cost per mm of a gap through the outside.
OUTSIDE_COST = 0.05
#: Components are taken to hide the cable this far (mm) beyond their outline (the search
#: leaves them out grown by 2.5 mm, and a traced end stops half a cable width short).
COVER_GROW_MM = 4.5
#: Pieces taken into the global choice (the longest ones); states kept per chain length.
MAX_PIECES = 40
BEAM = 300
#: A piece end this close (mm) to a tunnel entrance is taken to run into that tunnel.
TUNNEL_END_MM = 12.0
#: Two ends leaving the board closer than this (mm) are one cable that left and came back.
REJOIN_MM = 250.0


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


def open_board(size: tuple[float, float], outlines: list[FloatArray]) -> shapely.Geometry:
    """Return the board area (mm) where a cable would be seen: on the board, off the components.

    Args:
        size: the board (width, height), mm.
        outlines: each component's outline, (N, 2) float64 board frame mm.
    """
    inset = COVER_GROW_MM - 1.5
    board = shapely.box(inset, inset, size[0] - inset, size[1] - inset)
    if not outlines:
        return board
    comps = shapely.union_all([shapely.Polygon(o).buffer(COVER_GROW_MM) for o in outlines])
    out = board.difference(comps)
    shapely.prepare(out)
    return out


def assemble(pieces: list[Piece], size: tuple[float, float], tunnels: list[tuple[XY, XY]],
             open_area: shapely.Geometry | None = None) -> list[Piece]:
    """Join the pieces of one cable; return the resulting paths, the best chain first.

    The first path is the best chain of all pieces; the next ones are the best chains of the
    pieces left, in turn (a second cable, or pieces that cannot be part of the first).

    Args:
        pieces: the traced pieces, mm, with their ``leaves`` flags set.
        size: the board (width, height), mm.
        tunnels: each tunnel's two entrances (x, y) mm.
        open_area: where a cable would be seen (``open_board``); None: the whole board.
    """
    if open_area is None:
        open_area = open_board(size, [])
    pieces = sorted(pieces, key=lambda p: -p.length)
    links = _links(pieces, size, tunnels, open_area)
    left = list(range(len(pieces)))
    out = []
    while left:
        order = _best_chain(pieces, left[:MAX_PIECES], links)
        out.append(_build(pieces, order, size, tunnels, open_area))
        used = {i for i, _ in order}
        left = [k for k in left if k not in used]
    for p in out:
        start = [outward(p.mm[0], size, end_direction(p.mm, True))[None, :]] \
            if p.leaves[0] else []
        end = [outward(p.mm[-1], size, end_direction(p.mm, False))[None, :]] \
            if p.leaves[1] else []
        p.mm = np.concatenate([*start, p.mm, *end])
    return out


#: A chain: (piece index, the end it is entered by) in order.
_Chain = list[tuple[int, int]]


#: Feasible joints: (piece, end) -> [(other piece, its end, gap cost)].
_Links = dict[tuple[int, int], list[tuple[int, int, float]]]


def _links(pieces: list[Piece], size: tuple[float, float], tunnels: list[tuple[XY, XY]],
           open_area: shapely.Geometry) -> _Links:
    """Return every feasible joint between the ends of ``pieces`` and its cost."""
    ends = np.array([[p.mm[0], p.mm[-1]] for p in pieces], np.float64).reshape(-1, 2, 2)
    # a gap through a tunnel adds the tunnel and an end's distance to its mouth
    longest = max((math.dist(e0, e1) for e0, e1 in tunnels), default=0.0)
    reach = max(MAX_GAP_MM + longest + TUNNEL_END_MM, REJOIN_MM)
    links: _Links = {(i, e): [] for i in range(len(pieces)) for e in (0, 1)}
    for i in range(len(pieces)):
        for j in range(i + 1, len(pieces)):
            for ea in (0, 1):
                for eb in (0, 1):
                    if math.dist(ends[i, ea], ends[j, eb]) > reach:
                        continue
                    c = _joint(pieces[i], ea, pieces[j], eb, size, tunnels, open_area)
                    if c is not None:
                        links[i, ea].append((j, eb, c[0]))
                        links[j, eb].append((i, ea, c[0]))
    return links


def _best_chain(pieces: list[Piece], avail: list[int], links: _Links) -> _Chain:
    """Return the chain of the pieces ``avail`` with the most length less gap cost (beam
    search over the feasible joints ``links``)."""
    ok = set(avail)
    length = [p.length for p in pieces]
    # state: (used pieces, tail piece, its free end) -> (score, chain)
    layer: dict[tuple[frozenset[int], int, int], tuple[float, _Chain]] = {
        (frozenset([i]), i, 1 - e): (length[i], [(i, e)]) for i in avail for e in (0, 1)}
    best = max(layer.values(), key=lambda v: v[0])
    while layer:
        nxt: dict[tuple[frozenset[int], int, int], tuple[float, _Chain]] = {}
        for (used, t, et), (score, chain) in layer.items():
            for k, ek, gap_cost in links[t, et]:
                if k in used or k not in ok:
                    continue
                key = (used | {k}, k, 1 - ek)
                s = score + length[k] - gap_cost
                if key not in nxt or nxt[key][0] < s:
                    nxt[key] = (s, [*chain, (k, ek)])
        layer = dict(sorted(nxt.items(), key=lambda kv: -kv[1][0])[:BEAM])
        if layer:
            top = max(layer.values(), key=lambda v: v[0])
            if top[0] > best[0]:
                best = top
    return best[1]


def _build(pieces: list[Piece], order: _Chain, size: tuple[float, float],
           tunnels: list[tuple[XY, XY]], open_area: shapely.Geometry) -> Piece:
    """Join the chain ``order`` of ``pieces`` into one piece."""
    i0, e0 = order[0]
    first = pieces[i0]
    # orient the first piece so that it ends at its free end (entered by e0)
    acc = Piece(first.mm if e0 == 0 else first.mm[::-1], first.confidence,
                [first.leaves[e0], first.leaves[1 - e0]])
    for k, ek in order[1:]:
        got = _joint(acc, 1, pieces[k], ek, size, tunnels, open_area)
        via = [] if got is None else got[1]
        acc = _join(acc, 1, pieces[k], ek, via)
    return acc


def _angle(u: FloatArray, v: FloatArray) -> float:
    """Return the angle (radians) between unit vectors ``u`` and ``v``; 0 if either is 0."""
    if float(np.hypot(*u)) < 0.5 or float(np.hypot(*v)) < 0.5:
        return 0.0
    return math.acos(max(-1.0, min(1.0, float(np.dot(u, v)))))


def _joint(a: Piece, ea: int, b: Piece, eb: int, size: tuple[float, float],
           tunnels: list[tuple[XY, XY]], open_area: shapely.Geometry
           ) -> tuple[float, list[FloatArray]] | None:
    """Return (cost mm, via points) of joining a's end ``ea`` to b's end ``eb``, or None.

    A gap too long or too bent to cross straight may still run from an end at one tunnel
    mouth through that tunnel: the cable is hidden from that mouth to the other, and the gap
    is judged from the other mouth on, leaving it along the tunnel's axis (a stretch the
    tracer lost beyond the far mouth).
    """
    pa, pb = _end(a, ea), _end(b, eb)
    gap = float(np.hypot(*(pa - pb)))
    for ent0, ent1 in tunnels:
        for e_a, e_b in ((ent0, ent1), (ent1, ent0)):
            da, db = math.dist(pa, e_a), math.dist(pb, e_b)
            if da <= TUNNEL_END_MM and db <= TUNNEL_END_MM:
                return 0.1 * (da + db), [np.asarray(e_a, np.float64),
                                         np.asarray(e_b, np.float64)]
    if a.leaves[ea] and b.leaves[eb]:
        if gap <= REJOIN_MM:
            return OUTSIDE_COST * gap, [outward(pa, size, end_direction(a.mm, ea == 0)),
                                        outward(pb, size, end_direction(b.mm, eb == 0))]
        return None
    if a.leaves[ea] or b.leaves[eb]:
        return None  # an end that leaves the board does not join one on it
    da_out = end_direction(a.mm, ea == 0)
    db_in = -end_direction(b.mm, eb == 0)
    c = _gap_cost(pa, da_out, pb, db_in, open_area)
    if c is not None:
        return c, []
    best: tuple[float, list[FloatArray]] | None = None
    bend_max = math.radians(MAX_BEND_DEG)
    for ent0, ent1 in tunnels:
        for near, far in ((ent0, ent1), (ent1, ent0)):
            m0, m1 = np.asarray(near, np.float64), np.asarray(far, np.float64)
            axis = (m1 - m0) / max(1e-9, float(np.hypot(*(m1 - m0))))
            d = math.dist(pa, near)
            if d <= TUNNEL_END_MM and _angle(da_out, axis) <= bend_max:
                # a runs in at ``near``, out at ``far`` along the axis, on to b
                c = _gap_cost(m1, axis, pb, db_in, open_area, strict_out=True)
                if c is not None and (best is None or 0.1 * d + c < best[0]):
                    best = (0.1 * d + c, [m0, m1])
            d = math.dist(pb, near)
            if d <= TUNNEL_END_MM and _angle(-axis, db_in) <= bend_max:
                # a runs on to ``far``, through, out at ``near`` into b
                c = _gap_cost(pa, da_out, m1, -axis, open_area, strict_in=True)
                if c is not None and (best is None or 0.1 * d + c < best[0]):
                    best = (0.1 * d + c, [m1, m0])
    return best


def _gap_cost(pa: FloatArray, da_out: FloatArray, pb: FloatArray, db_in: FloatArray,
              open_area: shapely.Geometry, *, strict_out: bool = False,
              strict_in: bool = False) -> float | None:
    """Return the cost (mm) of a straight gap from ``pa`` (left along ``da_out``) to ``pb``
    (entered along ``db_in``), or None where it is no joint.

    ``strict_out`` / ``strict_in``: that end is a tunnel mouth, whose axis is the cable's
    direction there: its bend is held to ``MAX_BEND_DEG`` however long the gap (a loop the
    tracer lost bends the gap's ends, not a mouth's).
    """
    gap = float(np.hypot(*(pa - pb)))
    if gap > MAX_GAP_MM:
        return None
    loose = max(math.radians(MAX_BEND_DEG), gap / BEND_RADIUS_MM)
    strict = math.radians(MAX_BEND_DEG)
    if gap < SHORT_GAP_MM:  # (``loose`` is ``strict`` here)
        bends = [_angle(da_out, db_in)]
        limits = [loose]
    else:
        u = (pb - pa) / gap
        bends = [_angle(da_out, u), _angle(u, db_in)]
        limits = [strict if strict_out else loose, strict if strict_in else loose]
    if any(b > lim for b, lim in zip(bends, limits, strict=True)):
        return None
    seen = 0.0
    if gap > 1e-9:
        seen = float(shapely.intersection(shapely.LineString([pa, pb]), open_area).length)
    if seen > JOIN_MM:
        return None
    bend = BEND_MM * sum(1.0 - math.cos(t) for t in bends)
    return seen + COVERED_COST * (gap - seen) + bend
