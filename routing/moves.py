"""Executable moves from a plan, and the improved planner's candidate moves.

A :class:`data.types.Move` is what a robot executes: one pick, one place, and the points other
arms hold. :func:`paper_moves` turns the paper's plan into moves in plan order, holding a fixed
point only when the cable between it and the pick is long enough to reach the place point.
:func:`candidate_moves` gives the alternatives the ``lookahead`` planner
(``routing.lookahead.choose_move``) predicts: the plan's second action, a free end dragged to
the goal's end, a whole wrong stretch between two fixed points moved at once, the cable's point
at 1/4, 1/2, 3/4 of its length put on the goal path's point at the same fraction, a free end led
through a tunnel the goal passes and the cable misses, a free end led along the whole goal path
(a *lay*), and near the goal along the goal path from the last matched element (a *finish*).
:func:`lay_step` is the lay routine without a model (an end put in place, then a lay). All
pure: board frame, mm.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Collection, Iterator

import numpy as np
import numpy.typing as npt

from data.board import XY
from data.types import TABU_MM, Encoding, Move, PlaceKey, Plan, RegionGraph
from routing.levenshtein import align
from routing.predict import arc_lengths

FloatArray = npt.NDArray[np.float64]

#: A held point is kept only when the cable between it and the pick is at least this share
#: longer than the straight distance from the held point to the place point.
REACH_MARGIN = 1.05


def arc_position(path: FloatArray, xy: XY, cum: FloatArray | None = None) -> float:
    """Return the arc length (mm) along ``path`` ((N, 2) float64 mm) of the point nearest xy.

    ``cum``: the path's cumulative arc length, when the caller has it.
    """
    a, b = path[:-1], path[1:]
    d = b - a
    ll = np.maximum((d * d).sum(axis=1), 1e-12)
    p = np.asarray(xy, dtype=np.float64)
    t = np.clip(((p - a) * d).sum(axis=1) / ll, 0.0, 1.0)
    q = a + t[:, None] * d
    k = int(np.argmin(np.hypot(*(q - p).T)))
    arc = arc_lengths(path) if cum is None else cum
    return float(arc[k] + t[k] * math.sqrt(ll[k]))


def reachable_holds(path: FloatArray, pick: XY, place: XY,
                    holds: Collection[XY | None], cum: FloatArray | None = None,
                    position: Callable[[XY], float] | None = None) -> tuple[XY, ...]:
    """Return the holds whose cable to the pick (arc length) can reach the place point.

    ``position``: a point's arc position on ``path`` (``arc_position``), when the caller
    memoises it.
    """
    if position is None:
        arc = arc_lengths(path) if cum is None else cum
        position = functools.partial(arc_position, path, cum=arc)
    s_pick = position(pick)
    out = []
    for h in holds:
        if h is None:
            continue
        if abs(position(h) - s_pick) >= REACH_MARGIN * math.dist(h, place):
            out.append(h)
    return tuple(out)


def iter_paper_moves(plan: Plan, current: Encoding,
                     position: Callable[[XY], float] | None = None) -> Iterator[Move]:
    """Yield the plan's actions as moves, in plan order, each with its reachable holds.

    ``position``: as ``reachable_holds``'s.
    """
    for a in plan.actions:
        holds = reachable_holds(current.path_mm, a.pick_mm, a.place_mm,
                                (a.fixed_before_mm, a.fixed_after_mm), current.arc_mm,
                                position)
        yield Move(a.pick_mm, a.place_mm, holds, "paper", a.kind.value)


def paper_moves(plan: Plan, current: Encoding) -> list[Move]:
    """Return the plan's actions as moves, in plan order, each with its reachable holds."""
    return list(iter_paper_moves(plan, current))


def next_paper_move(plan: Plan, current: Encoding,
                    failed: Collection[tuple[int, ...]] = ()) -> Move | None:
    """Return the paper's move: the plan's first action not already seen to change nothing.

    After every plan action failed, the first one without holds; None when the plan is done.
    """
    if not plan.actions:
        return None
    for m in iter_paper_moves(plan, current):  # lazily: usually the first is taken
        if m.key() not in failed:
            return m
    moves = paper_moves(plan, current)
    for m in moves:
        free = Move(m.pick_mm, m.place_mm, (), "free", m.edit)
        if free.key() not in failed:
            return free
    return moves[0]


#: A threading move leads the cable end one of these distances (mm) along the tunnel's axis
#: before the mouth it goes in by (one candidate each), and lays it this far beyond the other
#: mouth. Only the 30 mm next to the grasp are lifted: the cable dragged behind cuts the
#: corner and, led in from the side, meets the tunnel's wall; a longer lead first draws it
#: onto the axis (a cable coming from the side: 15 mm fails, 50 mm threads). Whether 50 or
#: 80 mm is enough turns on millimetres (the tail still 10-40 mm off the axis); a 140 mm lead
#: lowered the cost in the world most often of the leads tried (docs/simulation.md).
THREAD_LEADS_MM = (15.0, 50.0, 80.0, 140.0)
THREAD_BEYOND_MM = 45.0
#: The gripper takes a free end this far (mm) from its tip.
END_GRASP_MM = 5.0


def thread_move(graph: RegionGraph, plan: Plan, current: Encoding,
                lead_mm: float = THREAD_LEADS_MM[0]) -> Move | None:
    """Return a move threading a free end through the first goal tunnel the cable misses.

    The paper's tunnel edit: the end with fewer goal elements between it and the tunnel is
    taken, led to the point ``lead_mm`` before the mouth facing the rest of the goal on the
    tunnel's axis, along the axis through the tunnel, and laid beyond the other mouth (the
    following plans put the freed elements back). None when the cable already runs through
    every tunnel of the goal.
    """
    goal = plan.goal[::-1] if plan.reversed else plan.goal
    have = {graph.tunnel(v).component_id for v in plan.current if graph.is_tunnel(v)}
    path = current.path_mm
    length = float(arc_lengths(path)[-1])
    for j in range(len(goal) - 1):
        a, b = goal[j], goal[j + 1]
        if not (graph.is_tunnel(a) and graph.tunnel(a).twin == b) \
                or graph.tunnel(a).component_id in have:
            continue
        pa, pb = np.asarray(graph.tunnel(a).xy), np.asarray(graph.tunnel(b).xy)
        if j < len(goal) - 2 - j:  # the start end: in by b's mouth, out by a's
            pick, into, out = _point(path, END_GRASP_MM), pb, pa
        else:  # the last end: in by a's mouth, out by b's
            pick, into, out = _point(path, length - END_GRASP_MM), pa, pb
        u = (out - into) / max(float(np.hypot(*(out - into))), 1e-9)
        via = into - u * lead_mm
        place = out + u * THREAD_BEYOND_MM
        return Move(pick, (float(place[0]), float(place[1])), (), "thread", "multi",
                    ((float(via[0]), float(via[1])),))
    return None


#: A lay move's carry passes the goal path's points this far apart (mm).
LAY_STEP_MM = 15.0
#: The other end is held during a lay when it lies this close (mm) to its goal end.
LAY_HOLD_MM = 20.0
#: Cable (mm) left slack between a held end and the lay's leading end.
LAY_SLACK_MM = 10.0


def lay_moves(plan: Plan, current: Encoding, goal: Encoding) -> list[Move]:
    """Return moves that lead a free end along the whole goal path, one per end.

    The end that belongs at the goal's far end is taken to the goal's near end and carried
    along the goal path to the far end, passing its points every ``LAY_STEP_MM``: the cable
    trails after it and wraps around the components on the sides the goal passes them (the
    way a cable is routed by hand through a board's clips). The other end is held when it
    already lies within ``LAY_HOLD_MM`` of its goal end, so that it stays there. The move
    whose trailing end lies nearer its goal end comes first.
    """
    return [m for m, _ in _lays(plan, current, goal)]


def lay_step(plan: Plan, current: Encoding, goal: Encoding,
             tabu: Collection[PlaceKey] = ()) -> Move | None:
    """Return the lay routine's next move, or None when every one is in ``tabu``.

    As a cable is routed by hand: first the trailing end is put at its goal end (label
    ``"lay-start"``), then held there while the other end is led along the goal path (a
    held :func:`lay_moves` move). Ends in the order of :func:`lay_moves`.
    """
    for lay, start in _lays(plan, current, goal):
        move = lay if lay.holds_mm else start
        if move.place_key() not in tabu:
            return move
    return None


def _lays(plan: Plan, current: Encoding, goal: Encoding) -> list[tuple[Move, Move]]:
    """Return (lay, move putting its trailing end at its goal end) per end, nearer first."""
    gpath, _ = matched_goal_path(plan, goal)
    cpath = current.path_mm
    c_len, g_len = float(arc_lengths(cpath)[-1]), float(arc_lengths(gpath)[-1])
    out: list[tuple[float, Move, Move]] = []
    for c_end, c_other, g in ((c_len - END_GRASP_MM, END_GRASP_MM, gpath),
                              (END_GRASP_MM, c_len - END_GRASP_MM, gpath[::-1].copy())):
        other = _point(cpath, c_other)
        gap = math.dist(other, _point(g, 0.0))
        held = gap <= LAY_HOLD_MM
        # Stop short by the held end's offset and some slack: a taut cable would pull the
        # held end away (the hold lets go) or drag the trailing end in.
        stop = c_len - 2 * END_GRASP_MM - (gap + LAY_SLACK_MM if held else 0.0)
        stop = min(stop, g_len - END_GRASP_MM)
        # A held end is already at the goal's near end: the lead joins the path beyond it
        # rather than doubling back over the cable.
        first = gap + LAY_STEP_MM if held else 0.0
        via = _points(g, np.arange(first, stop - LAY_STEP_MM, LAY_STEP_MM))
        lay = Move(_point(cpath, c_end), _point(g, stop), (other,) if held else (), "lay",
                   "multi", via)
        out.append((gap, lay, Move(other, _point(g, 0.0), (), "lay-start")))
    out.sort(key=lambda t: t[0])
    return [(lay, start) for _, lay, start in out]


def matched_goal_path(plan: Plan, goal: Encoding) -> tuple[FloatArray, FloatArray]:
    """Return the goal path and element spans in the plan's matched orientation."""
    if not plan.reversed:
        return goal.path_mm, goal.spans_mm
    length = float(arc_lengths(goal.path_mm)[-1])
    return goal.path_mm[::-1].copy(), length - goal.spans_mm[::-1, ::-1]


def _point(path: FloatArray, s: float) -> XY:
    """Return the point at arc length ``s`` (mm, clipped to the path) along ``path``."""
    return _points(path, np.array([s]))[0]


def _points(path: FloatArray, s: FloatArray) -> tuple[XY, ...]:
    """Return the points at arc lengths ``s`` (mm, clipped to the path) along ``path``."""
    cum = arc_lengths(path)
    s = np.clip(s, 0.0, float(cum[-1]))
    return tuple(zip(np.interp(s, cum, path[:, 0]).tolist(),
                     np.interp(s, cum, path[:, 1]).tolist(), strict=True))


def _plan_ops(graph: RegionGraph, plan: Plan) -> list[list[int]]:
    """Return the plan's edit operations (op, i, j, ...) against the goal as matched."""
    _, _, ops = align(plan.current, plan.matched_goal, tunnel_min=graph.n_regions,
                      bidirectional=False)
    rows: list[list[int]] = ops.tolist()
    return rows


def multi_moves(graph: RegionGraph, plan: Plan, current: Encoding,
                goal: Encoding) -> list[Move]:
    """Return the multi-edit candidates: end drags and whole-stretch moves."""
    matched = [(int(i), int(j)) for op, i, j, _ in _plan_ops(graph, plan) if op == 0]
    gpath, gspans = matched_goal_path(plan, goal)
    cpath, cspans = current.path_mm, current.spans_mm
    c_len, g_len = float(arc_lengths(cpath)[-1]), float(arc_lengths(gpath)[-1])
    out: list[Move] = []

    def mid(spans: FloatArray, k: int) -> float:
        return 0.5 * float(spans[k, 0] + spans[k, 1])

    def add(pick: XY, place: XY, holds: tuple[XY | None, ...], label: str) -> None:
        out.append(Move(pick, place, reachable_holds(cpath, pick, place, holds), label))
        out.append(Move(pick, place, (), label))

    if not matched:
        add(_point(cpath, 0.0), _point(gpath, 0.0), (), "end")
        add(_point(cpath, c_len), _point(gpath, g_len), (), "end")
        add(_point(cpath, 0.5 * c_len), _point(gpath, 0.5 * g_len), (), "stretch")
        return out
    (i0, j0), (i1, j1) = matched[0], matched[-1]
    if i0 > 0 or j0 > 0:  # edits before the first match: drag the head end
        add(_point(cpath, 0.0), _point(gpath, 0.0), (_point(cpath, mid(cspans, i0)),), "end")
    if i1 < len(plan.current) - 1 or j1 < len(plan.goal) - 1:
        add(_point(cpath, c_len), _point(gpath, g_len), (_point(cpath, mid(cspans, i1)),),
            "end")
    for (ia, ja), (ib, jb) in itertools.pairwise(matched):
        if ib - ia == 1 and jb - ja == 1:
            continue
        s_c = 0.5 * (float(cspans[ia, 1]) + float(cspans[ib, 0]))
        s_g = 0.5 * (float(gspans[ja, 1]) + float(gspans[jb, 0]))
        if jb - ja > 1:  # the goal has elements between: aim at their middle
            s_g = 0.5 * (float(gspans[ja + 1, 0]) + float(gspans[jb - 1, 1]))
        add(_point(cpath, s_c), _point(gpath, s_g),
            (_point(cpath, mid(cspans, ia)), _point(cpath, mid(cspans, ib))), "stretch")
    return out


#: At or below this plan cost, :func:`finish_moves` are offered (near the goal: a wrong end
#: dragged straight to its goal end cuts across the components its goal part wraps).
FINISH_COST = 5.0


def finish_moves(graph: RegionGraph, plan: Plan, current: Encoding,
                 goal: Encoding) -> list[Move]:
    """Return moves that lay a wrong end again from its last matched element.

    When the edits lie beyond an unbroken run of matches from one end, the cable's end beyond
    them is led along the goal path from that run's last element to the goal's end (a lay of
    the wrong part only), with the cable held at that element or not.
    """
    rows = _plan_ops(graph, plan)
    wrong = [k for k, r in enumerate(rows) if r[0] != 0]
    if not wrong:
        return []
    gpath, gspans = matched_goal_path(plan, goal)
    cpath, cspans = current.path_mm, current.spans_mm
    c_len, g_len = float(arc_lengths(cpath)[-1]), float(arc_lengths(gpath)[-1])
    out: list[Move] = []
    # per side: the cable and goal paths from the good end, the cable's arc span of the good
    # run's last element and the goal's arc of its middle
    sides = []
    if wrong[0] > 0:  # a good head: re-lay the tail end
        _, i, j, _ = rows[wrong[0] - 1]
        sides.append((cpath, gpath, (float(cspans[i, 0]), float(cspans[i, 1])),
                      float(gspans[j].mean())))
    if wrong[-1] < len(rows) - 1:  # a good tail: re-lay the head end
        _, i, j, _ = rows[wrong[-1] + 1]
        sides.append((cpath[::-1].copy(), gpath[::-1].copy(),
                      (c_len - float(cspans[i, 1]), c_len - float(cspans[i, 0])),
                      g_len - float(gspans[j].mean())))
    for cp, gp, (lo, hi), s_g in sides:
        # held where the goal has the element's middle, if the cable's element is there:
        # the cable beyond the hold is then as long as the goal's part it is laid along
        s_c = min(max(s_g, lo), hi)
        hold = _point(cp, s_c)
        pick = _point(cp, c_len - END_GRASP_MM)
        stop = min(g_len - END_GRASP_MM, s_g + (c_len - s_c) - LAY_SLACK_MM)
        via = _points(gp, np.arange(s_g + LAY_STEP_MM, stop - LAY_STEP_MM, LAY_STEP_MM))
        place = _point(gp, stop)
        out.append(Move(pick, place, (hold,), "finish", "multi", via))
        out.append(Move(pick, place, (), "finish", "multi", via))
    return out


#: Arc-length fractions at which the cable is moved onto the goal path's same fraction.
CORRESPONDENCE = (0.25, 0.5, 0.75)
#: Plan actions offered as alternatives (the first ones, after the next).
PLAN_CANDIDATES = 2


def correspondence_moves(plan: Plan, current: Encoding, goal: Encoding) -> list[Move]:
    """Return moves that put a cable point on the goal path's point at the same arc fraction.

    Holds: the nearest matched elements either side that can reach (as the plan's actions).
    """
    gpath, _ = matched_goal_path(plan, goal)
    cpath = current.path_mm
    c_len, g_len = float(arc_lengths(cpath)[-1]), float(arc_lengths(gpath)[-1])
    holds = [(a.fixed_before_mm, a.fixed_after_mm) for a in plan.actions[:1]]
    out = []
    for f in CORRESPONDENCE:
        pick, place = _point(cpath, f * c_len), _point(gpath, f * g_len)
        out.append(Move(pick, place, (), "match"))
        for h in holds:
            kept = reachable_holds(cpath, pick, place, h)
            if kept:
                out.append(Move(pick, place, kept, "match"))
    return out


def candidate_moves(graph: RegionGraph, plan: Plan, current: Encoding,
                    goal: Encoding) -> list[Move]:
    """Return the alternatives to the plan's next action.

    Plan actions 2 to ``PLAN_CANDIDATES`` (with reachable holds), :func:`thread_move` with
    each lead of ``THREAD_LEADS_MM``, the
    end drags and stretch moves of :func:`multi_moves`, :func:`lay_moves`,
    :func:`correspondence_moves` without holds, and at a plan cost of at most
    ``FINISH_COST`` :func:`finish_moves`.
    """
    cands = paper_moves(plan, current)[1:PLAN_CANDIDATES]
    for lead in THREAD_LEADS_MM:
        thread = thread_move(graph, plan, current, lead)
        cands += [thread] if thread is not None else []
    cands += multi_moves(graph, plan, current, goal)
    cands += lay_moves(plan, current, goal)
    cands += [m for m in correspondence_moves(plan, current, goal) if not m.holds_mm]
    if plan.cost <= FINISH_COST:
        cands += finish_moves(graph, plan, current, goal)
    return cands


#: At or below this plan cost, every move is offered also with the cable held inside the goal
#: tunnels it already runs through (:func:`tunnel_anchors`): near the goal the long runs
#: start with a move that pulls the cable out of a goal tunnel (cost +15-25), which the
#: model does not foresee.
ANCHOR_COST = 8.0
#: Most points held during one move.
MAX_HOLDS = 2


def tunnel_anchors(graph: RegionGraph, current: Encoding, goal: Encoding) -> tuple[XY, ...]:
    """Return the cable's points (mm) midway through each goal tunnel it runs through."""
    want = {graph.tunnel(v).component_id for v in goal.sequence if graph.is_tunnel(v)}
    seq, spans = current.sequence, current.spans_mm
    out = []
    for k in range(len(seq) - 1):
        a, b = seq[k], seq[k + 1]
        if graph.is_tunnel(a) and graph.tunnel(a).twin == b \
                and graph.tunnel(a).component_id in want:
            out.append(current.point_at(0.5 * (float(spans[k, 0]) + float(spans[k + 1, 1]))))
    return tuple(out)


def anchored(move: Move, anchors: tuple[XY, ...], current: Encoding,
             position: Callable[[XY], float] | None = None) -> Move | None:
    """Return ``move`` with the reachable ``anchors`` held too (None when none is added).

    ``position``: as ``reachable_holds``'s.
    """
    free = [a for a in anchors if all(math.dist(a, h) > TABU_MM for h in move.holds_mm)]
    add = reachable_holds(current.path_mm, move.pick_mm, move.place_mm, free, current.arc_mm,
                          position)
    add = add[:MAX_HOLDS - len(move.holds_mm)]
    if not add or math.dist(move.pick_mm, add[0]) < TABU_MM:
        return None
    return Move(move.pick_mm, move.place_mm, (*move.holds_mm, *add), move.label, move.edit,
                move.via_mm)
