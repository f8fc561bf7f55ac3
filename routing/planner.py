"""Plans: the modified-Levenshtein edits turned into pick-and-place actions in board mm."""

from __future__ import annotations

import bisect
import functools
import math

import numpy as np

from data.board import XY
from data.errors import PlanningError
from data.types import (
    OUTSIDE,
    Action,
    Edit,
    EditKind,
    Encoding,
    Plan,
    RegionGraph,
    Sequence,
)
from routing.levenshtein import align, edits_from_alignment

#: How far outside the board (mm) a point standing for the outside vertex is put.
OUTSIDE_OFFSET_MM = 20.0


def plan(graph: RegionGraph, current: Sequence | Encoding, goal: Sequence | Encoding, *,
         bidirectional: bool = True) -> Plan:
    """Plan the edits and actions that turn ``current`` into ``goal``.

    Args:
        graph: the board's spatial graph.
        current, goal: sequences, or encodings (sequence plus the path): with a path, pick
            points lie on the current cable and place points on the goal path; without
            one, at region centroids, entrance points, or just off the board for -1.
        bidirectional: a cable without head and tail also matches the reversed goal.

    Raises:
        PlanningError: for an empty sequence.
    """
    cur_enc = current if isinstance(current, Encoding) else None
    goal_enc = goal if isinstance(goal, Encoding) else None
    cur = current.sequence if isinstance(current, Encoding) else tuple(current)
    gl = goal.sequence if isinstance(goal, Encoding) else tuple(goal)
    if not cur or not gl:
        which = "current" if not cur else "goal"
        raise PlanningError(f"the {which} sequence is empty")
    cost, rev, ops = align(cur, gl, tunnel_min=graph.n_regions, bidirectional=bidirectional)
    edits = edits_from_alignment(ops)
    matched = gl[::-1] if rev else gl
    if goal_enc is not None and rev:
        goal_enc = _reversed(goal_enc)
    matched_i = [int(r[1]) for r in ops.tolist() if r[0] == 0]
    places = _Points(graph, matched, goal_enc)
    picks = _Points(graph, cur, cur_enc)
    actions = tuple(_action(step, e, picks, places, matched_i)
                    for step, e in enumerate(edits))
    return Plan(cur, gl, rev, float(cost), edits, actions)


def _action(step: int, e: Edit, picks: _Points, places: _Points, matched_i: list[int]) -> Action:
    frm: int | None
    to: int | None
    if e.kind is EditKind.REPLACE:
        pick, place = picks.at(e.i), places.at(e.j)
        frm, to = picks.seq[e.i], places.seq[e.j]
    elif e.kind is EditKind.REMOVE:
        pick, place = picks.at(e.i), places.crossing(e.j)
        frm, to = picks.seq[e.i], None
    else:  # insert
        pick, place = picks.crossing(e.i), places.at(e.j)
        frm = picks.seq[e.i] if e.i < len(picks.seq) else None
        to = places.seq[e.j]
    # The nearest matched elements either side of the pick: an insert picks between s_{i-1}
    # and s_i, the other edits at s_i itself.
    k = bisect.bisect_left(matched_i, e.i)
    fb = matched_i[k - 1] if k > 0 else None
    if e.kind is not EditKind.INSERT and k < len(matched_i) and matched_i[k] == e.i:
        k += 1
    fa = matched_i[k] if k < len(matched_i) else None
    return Action(
        step=step, kind=e.kind, i=e.i, j=e.j, cost=e.cost, region_from=frm, region_to=to,
        pick_mm=pick, place_mm=place, fixed_before=fb, fixed_after=fa,
        fixed_before_mm=picks.at(fb) if fb is not None else None,
        fixed_after_mm=picks.at(fa) if fa is not None else None)


def _reversed(enc: Encoding) -> Encoding:
    length = float(np.hypot(*np.diff(enc.path_mm, axis=0).T).sum()) if len(enc.path_mm) > 1 \
        else 0.0
    spans = length - enc.spans_mm[::-1, ::-1]
    return Encoding(enc.sequence[::-1], np.ascontiguousarray(spans), enc.path_mm[::-1].copy())


class _Points:
    """Where a sequence's elements and the crossings between them are, in mm."""

    def __init__(self, graph: RegionGraph, seq: Sequence, enc: Encoding | None) -> None:
        self.graph, self.seq, self.enc = graph, seq, enc
        if enc is not None and len(enc.path_mm) > 1:
            # enc.element_point for every element at once
            cum, path = enc.arc_mm, enc.path_mm
            s = np.clip(0.5 * (enc.spans_mm[:, 0] + enc.spans_mm[:, 1]), 0.0, float(cum[-1]))
            self._at = list(zip(np.interp(s, cum, path[:, 0]).tolist(),
                                np.interp(s, cum, path[:, 1]).tolist(), strict=True))
        elif enc is not None:
            self._at = [enc.element_point(k) for k in range(len(seq))]
        else:
            self._at = [_vertex_point(graph, seq, k) for k in range(len(seq))]

    def at(self, k: int) -> XY:
        """Return where the cable passes element ``k``."""
        return self._at[k]

    def crossing(self, k: int) -> XY:
        """Return where the cable crosses from element ``k - 1`` into ``k`` (ends: the end)."""
        n = len(self.seq)
        if self.enc is not None:
            if k >= n:
                return self.enc.point_at(float(self.enc.spans_mm[-1, 1]))
            return self.enc.entry_point(k)
        if k <= 0:
            return self._at[0]
        if k >= n:
            return self._at[n - 1]
        shared = _shared_side_midpoint(self.graph, self.seq[k - 1], self.seq[k])
        if shared is not None:
            return shared
        (ax, ay), (bx, by) = self._at[k - 1], self._at[k]
        return ((ax + bx) / 2, (ay + by) / 2)


def _vertex_point(graph: RegionGraph, seq: Sequence, k: int) -> XY:
    p = graph.point(seq[k])
    if p is not None:
        return p
    # The outside vertex: just off the board, beside the neighbouring region.
    for nb in (k - 1, k + 1):
        if 0 <= nb < len(seq) and seq[nb] != OUTSIDE:
            return _outside_point(graph, seq[nb])
    return (-OUTSIDE_OFFSET_MM, graph.board.height_mm / 2)


@functools.lru_cache(maxsize=65536)
def _shared_side_midpoint(graph: RegionGraph, a: int, b: int) -> XY | None:
    if a == OUTSIDE or b == OUTSIDE or graph.is_tunnel(a) or graph.is_tunnel(b):
        return None
    pa = {(round(float(x), 6), round(float(y), 6)) for x, y in graph.regions[a].polygon}
    common = [q for q in ((round(float(x), 6), round(float(y), 6))
                          for x, y in graph.regions[b].polygon) if q in pa]
    if len(common) < 2:
        return None
    xs, ys = zip(*common[:2], strict=True)
    return (sum(xs) / 2, sum(ys) / 2)


@functools.lru_cache(maxsize=65536)
def _outside_point(graph: RegionGraph, v: int) -> XY:
    board = graph.board
    if graph.is_tunnel(v):
        x, y = graph.tunnel(v).xy
    else:
        poly = graph.regions[v].polygon
        w, h = board.width_mm, board.height_mm
        best: XY | None = None
        best_len = -1.0
        for (x0, y0), (x1, y1) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            on = (abs(x0) < 1e-6 and abs(x1) < 1e-6) or (abs(y0) < 1e-6 and abs(y1) < 1e-6) \
                or (abs(x0 - w) < 1e-6 and abs(x1 - w) < 1e-6) \
                or (abs(y0 - h) < 1e-6 and abs(y1 - h) < 1e-6)
            seg = math.hypot(x1 - x0, y1 - y0)
            if on and seg > best_len:
                best, best_len = ((x0 + x1) / 2, (y0 + y1) / 2), seg
        x, y = best if best is not None else graph.regions[v].centroid
    # Push to the nearest border, then past it.
    d = {"left": x, "right": board.width_mm - x, "bottom": y, "top": board.height_mm - y}
    side = min(d, key=lambda k: d[k])
    off = OUTSIDE_OFFSET_MM
    if side == "left":
        return (-off, float(y))
    if side == "right":
        return (board.width_mm + off, float(y))
    if side == "bottom":
        return (float(x), -off)
    return (float(x), board.height_mm + off)
