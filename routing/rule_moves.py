"""Moves of the rules planner: pull a cable out of a tunnel, thread on, relay; lays.

:func:`unthread_moves` pull the cable out of a tunnel the goal does not pass (a lay cannot:
the stretch under a tunnel is never lifted); :func:`thread_on` continues a
``routing.moves.thread_move`` beyond the tunnel along the goal path to the goal's end;
:func:`relay_moves` lay a wrong side again from a goal tunnel the cable runs through, held
there; :func:`lay_moves` is ``routing.moves.lay_moves`` with its arc lengths cached. All
pure: board frame, mm.
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import numpy.typing as npt

from data.board import XY
from data.types import Encoding, Move, Plan, RegionGraph, Sequence
from routing.levenshtein import align
from routing.moves import (
    END_GRASP_MM,
    LAY_HOLD_MM,
    LAY_SLACK_MM,
    LAY_STEP_MM,
    THREAD_BEYOND_MM,
)
from routing.predict import arc_lengths

FloatArray = npt.NDArray[np.float64]

#: An unthread pulls the short side's end this far (mm) beyond the tunnel's far mouth.
UNTHREAD_MARGIN_MM = 30.0
#: It picks the cable this far (mm) outside the far mouth (the stretch under a tunnel is
#: never lifted).
UNTHREAD_PICK_MM = 8.0
#: A thread-on leaves the tunnel along its axis for this far (mm) before joining the goal path.
THREAD_OUT_MM = 20.0


def passages(graph: RegionGraph, seq: Sequence) -> list[tuple[int, str]]:
    """Return ``(k, component)`` for each tunnel ``seq`` runs through, from ``seq[k]`` on.

    >>> from data.board import load_board
    >>> from routing.graph import build_graph
    >>> g = build_graph(load_board("nist-atb3"))  # C01's entrances are 27 and 28
    >>> passages(g, (11, 6, 27, 28, 8, 27))
    [(2, 'C01')]
    """
    n = graph.n_regions
    return [(k, graph.tunnel(a).component_id) for k, (a, b) in enumerate(itertools.pairwise(seq))
            if a >= n and graph.tunnel(a).twin == b]


class _Path:
    """A polyline with its cumulative arc length, for points at arc lengths (mm)."""

    def __init__(self, path: FloatArray, cum: FloatArray | None = None) -> None:
        self.path = path
        self.cum = arc_lengths(path) if cum is None else cum
        self.length = float(self.cum[-1])

    def points(self, s: FloatArray) -> tuple[XY, ...]:
        s = np.clip(s, 0.0, self.length)
        return tuple(zip(np.interp(s, self.cum, self.path[:, 0]).tolist(),
                         np.interp(s, self.cum, self.path[:, 1]).tolist(), strict=True))

    def point(self, s: float) -> XY:
        return self.points(np.array([s]))[0]

    def reversed(self) -> _Path:
        return _Path(self.path[::-1].copy(), self.length - self.cum[::-1])


@functools.lru_cache(maxsize=4)
def _goal_side(goal: Encoding, reverse: bool) -> tuple[_Path, FloatArray]:
    """Return the goal path and element spans in the plan's orientation (cached per goal)."""
    length = float(goal.arc_mm[-1])
    if not reverse:
        return _Path(goal.path_mm, goal.arc_mm), goal.spans_mm
    return _Path(goal.path_mm[::-1].copy(), length - goal.arc_mm[::-1]), \
        length - goal.spans_mm[::-1, ::-1]


def lay_moves(plan: Plan, current: Encoding, goal: Encoding) -> list[Move]:
    """Return ``routing.moves.lay_moves`` (the same moves), its paths' arc lengths cached.

    That one spends about 0.2 ms on arc lengths of the same paths; here the goal's come
    once per goal and the cable's from its encoding.
    """
    c = _Path(current.path_mm, current.arc_mm)
    out: list[tuple[float, Move]] = []
    for c_end, c_other, rev in ((c.length - END_GRASP_MM, END_GRASP_MM, plan.reversed),
                                (END_GRASP_MM, c.length - END_GRASP_MM, not plan.reversed)):
        g = _goal_side(goal, rev)[0]
        other = c.point(c_other)
        gap = math.dist(other, g.point(0.0))
        held = gap <= LAY_HOLD_MM
        stop = c.length - 2 * END_GRASP_MM - (gap + LAY_SLACK_MM if held else 0.0)
        stop = min(stop, g.length - END_GRASP_MM)
        first = gap + LAY_STEP_MM if held else 0.0
        via = g.points(np.arange(first, stop - LAY_STEP_MM, LAY_STEP_MM))
        out.append((gap, Move(c.point(c_end), g.point(stop), (other,) if held else (), "lay",
                              "multi", via)))
    out.sort(key=lambda t: t[0])
    return [m for _, m in out]


def unthread_moves(graph: RegionGraph, current: Encoding, goal: Encoding) -> list[Move]:
    """Return moves that pull the cable out of each tunnel the goal does not pass.

    Lays cannot do it: the stretch under a tunnel is never lifted, a lay loops round it. The
    cable is picked just outside the mouth on the side of its longer part and pulled along
    the tunnel's axis, away from it, until the short part's end has come through.
    """
    have = passages(graph, current.sequence)
    if not have:
        return []
    want = {c for _, c in passages(graph, goal.sequence)}
    seq, spans = current.sequence, current.spans_mm
    length = float(current.arc_mm[-1])
    out = []
    for k, comp in have:
        if comp in want:
            continue
        a, b = seq[k], seq[k + 1]
        s_a, s_b = float(spans[k].mean()), float(spans[k + 1].mean())
        pa, pb = np.asarray(graph.tunnel(a).xy), np.asarray(graph.tunnel(b).xy)
        if s_a <= length - s_b:  # the head's side is shorter: pull towards b's side
            near, far, s_far, short, sign = pa, pb, s_b, s_b, 1.0
        else:
            near, far, s_far, short, sign = pb, pa, s_a, length - s_a, -1.0
        u = (far - near) / max(float(np.hypot(*(far - near))), 1e-9)
        pick = current.point_at(s_far + sign * UNTHREAD_PICK_MM)
        place = far + u * (short + UNTHREAD_MARGIN_MM)
        out.append(Move(pick, (float(place[0]), float(place[1])), (), "unthread", "multi"))
    return out


#: A loop ``x ... x`` of at most this many elements between is a wrap round a component.
LOOP_MAX = 4
#: An unwrap pulls the short side's end this far (mm) beyond the loop.
UNWRAP_MARGIN_MM = 30.0


def loops(graph: RegionGraph, seq: Sequence) -> list[tuple[int, int]]:
    """Return ``(i, j)`` for each region ``seq[i] == seq[j]`` with 2 to ``LOOP_MAX`` between.

    Slack (``x y x``) is reduced by the encoder; what is left goes round a component.

    >>> from data.board import load_board
    >>> from routing.graph import build_graph
    >>> loops(build_graph(load_board("nist-atb3")), (12, 11, 15, 9, 11, 12))
    [(0, 5), (1, 4)]
    """
    n = graph.n_regions
    out = []
    for i, v in enumerate(seq):
        if not 0 <= v < n:
            continue
        for j in range(i + 3, min(len(seq), i + LOOP_MAX + 2)):
            if seq[j] == v:
                out.append((i, j))
                break
    return out


def unwrap_moves(graph: RegionGraph, current: Encoding, goal: Encoding) -> list[Move]:
    """Return moves that pull the cable off each component it is wrapped round and the goal is not.

    A loop ``x a b x`` the goal does not have: the cable is picked just beyond the loop on the
    side of its longer part and pulled away from the loop, until the short part's end has
    come round the (frictionless) component and off it, as :func:`unthread_moves` does
    for a tunnel. Lays cannot: the cable trailing a lay keeps the wraps it had.
    """
    seq = current.sequence
    found = loops(graph, seq)
    if not found:
        return []
    g = goal.sequence
    spans, path, length = current.spans_mm, current.path_mm, float(current.arc_mm[-1])
    out = []
    for i, j in found:
        part = seq[i:j + 1]
        if any(g[k:k + len(part)] in (part, part[::-1]) for k in range(len(g))):
            continue
        s_i, s_j = float(spans[i, 1]), float(spans[j, 0])
        inside = (current.arc_mm >= s_i) & (current.arc_mm <= s_j)
        if not inside.any():
            continue
        centre = path[inside].mean(axis=0)
        if s_j <= length - s_i:  # the head's side is shorter: pull on the tail's side
            s_pick, short = min(length, float(spans[j].mean()) + UNTHREAD_PICK_MM), s_j
        else:
            s_pick, short = max(0.0, float(spans[i].mean()) - UNTHREAD_PICK_MM), length - s_i
        pick = np.asarray(current.point_at(s_pick))
        u = (pick - centre) / max(float(np.hypot(*(pick - centre))), 1e-9)
        place = pick + u * (short + UNWRAP_MARGIN_MM)
        out.append(Move((float(pick[0]), float(pick[1])), (float(place[0]), float(place[1])),
                        (), "unwrap", "multi"))
    return out


def relay_moves(graph: RegionGraph, plan: Plan, current: Encoding,
                goal: Encoding) -> list[Move]:
    """Return moves that lay each wrong side again from a goal tunnel the cable runs through.

    A finish (``routing.moves.finish_moves``) from the tunnel rather than from an end's run of
    matches: the cable is held midway through the tunnel and the end on a side with edits is
    led along the goal path from the tunnel to the goal's end on that side; a lay of the
    whole cable would pull it out of the tunnel. Sides with more edits first.
    """
    if not passages(graph, plan.current):
        return []
    _, _, ops = align(plan.current, plan.matched_goal, tunnel_min=graph.n_regions,
                      bidirectional=False)
    rows: list[list[int]] = ops.tolist()
    g, gspans = _goal_side(goal, plan.reversed)
    c = _Path(current.path_mm, current.arc_mm)
    cspans = current.spans_mm
    seq = plan.current
    out: list[tuple[int, Move]] = []
    for r, (row, nxt) in enumerate(itertools.pairwise(rows)):
        i, j = row[1], row[2]
        if row[0] != 0 or nxt[0] != 0 or seq[i] < graph.n_regions \
                or graph.tunnel(seq[i]).twin != seq[nxt[1]]:
            continue
        s_c = 0.5 * (float(cspans[i].mean()) + float(cspans[nxt[1]].mean()))
        s_g = 0.5 * (float(gspans[j].mean()) + float(gspans[nxt[2]].mean()))
        before = sum(x[3] for x in rows[:r])
        after = sum(x[3] for x in rows[r + 2:])
        for edits, cp, gp, sc, sg in ((after, c, g, s_c, s_g),
                                      (before, c.reversed(), g.reversed(),
                                       c.length - s_c, g.length - s_g)):
            if edits <= 0:
                continue
            stop = min(g.length - END_GRASP_MM, sg + (c.length - sc) - LAY_SLACK_MM)
            via = gp.points(np.arange(sg + LAY_STEP_MM, stop - LAY_STEP_MM, LAY_STEP_MM))
            out.append((edits, Move(cp.point(c.length - END_GRASP_MM), gp.point(stop),
                                    (cp.point(sc),), "relay", "multi", via)))
    out.sort(key=lambda t: -t[0])
    return [m for _, m in out]


def thread_on(graph: RegionGraph, plan: Plan, goal: Encoding, thread: Move) -> Move:
    """Return ``thread`` continued beyond the tunnel along the goal path to the goal's end.

    ``routing.moves.thread_move`` lays the end 45 mm beyond the far mouth: the next move on
    the rest of the cable often pulled that short stretch back out (the closed loop cycled
    between the threaded state and the unthreaded one). Led on to the goal's end (the
    threaded end is the one with fewer goal elements beyond the tunnel), the stretch beyond
    the tunnel lies in place and is longer.
    """
    gs = plan.matched_goal
    g, gspans = _goal_side(goal, plan.reversed)
    have = {graph.tunnel(v).component_id for v in plan.current if v >= graph.n_regions}
    for j, comp in passages(graph, gs):
        if comp in have:
            continue
        if j < len(gs) - 2 - j:  # out by the first entrance, on towards the goal's start
            s0 = float(gspans[j, 0]) - THREAD_OUT_MM
            s = np.arange(s0, END_GRASP_MM + LAY_STEP_MM, -LAY_STEP_MM)
            end = END_GRASP_MM
        else:
            s0 = float(gspans[j + 1, 1]) + THREAD_OUT_MM
            s = np.arange(s0, g.length - END_GRASP_MM - LAY_STEP_MM, LAY_STEP_MM)
            end = g.length - END_GRASP_MM
        lead, beyond = np.asarray(thread.via_mm[-1]), np.asarray(thread.place_mm)
        u = (beyond - lead) / max(float(np.hypot(*(beyond - lead))), 1e-9)
        axis = beyond - u * (THREAD_BEYOND_MM - THREAD_OUT_MM)  # on the axis past the mouth
        via = (*thread.via_mm, (float(axis[0]), float(axis[1])), *g.points(s))
        return Move(thread.pick_mm, g.point(end), (), "thread", "multi", via)
    return thread
