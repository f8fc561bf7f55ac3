"""A model-free planner: the lookahead's move kinds ranked by rules, switched by memory.

No physics and no prediction: :func:`choose_rule_move` offers, in a fixed order that depends
on the plan (its cost, whether the edits lie at one end, whether the goal has a tunnel the
cable misses), the moves of ``routing.moves`` and takes the first one that the closed loop
has not seen fail from the same sequence (``tabu``: made from it and did not lower the
cost; ``failed``: changed nothing). So one lay moves a far cable onto the goal path, a
finish lays a wrong end again, a thread leads an end through a missed tunnel, and when one
kind fails from a state the next kind is tried.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from collections import Counter
from collections.abc import Callable, Collection, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from data.board import XY
from data.types import TABU_MM, Encoding, Move, Plan, RegionGraph
from routing.levenshtein import align
from routing.moves import (
    ANCHOR_COST,
    END_GRASP_MM,
    LAY_SLACK_MM,
    LAY_STEP_MM,
    MAX_HOLDS,
    REACH_MARGIN,
    THREAD_BEYOND_MM,
    _point,
    _points,
    arc_position,
    finish_moves,
    lay_moves,
    matched_goal_path,
    multi_moves,
    next_paper_move,
    thread_move,
    tunnel_anchors,
)
from routing.predict import arc_lengths

CFG: dict[str, Any] = {"lay_cost": 5.0, "kind_fail": 2, "similar_mm": 25.0,
                       "plain_far": "lay,paper,finish,end", "plain_near": "paper,finish,end,lay",
                       "held_far": "paper,end,finish,lay", "held_near": "paper,finish,end,lay",
                       "missing": "thread,lay", "rotate": True, "thread_on": True,
                       "anchor_first": True, "max_candidates": 99}
CFG.update(json.loads(os.environ.get("RULES_CFG", "{}")))

#: An unthread pulls the short side's end this far (mm) beyond the tunnel's far mouth.
UNTHREAD_MARGIN_MM = 30.0
#: It picks the cable this far (mm) outside the far mouth (the stretch under a tunnel is
#: never lifted).
UNTHREAD_PICK_MM = 8.0


def unthread_moves(graph: RegionGraph, current: Encoding, goal: Encoding) -> list[Move]:
    """Return moves that pull the cable out of each tunnel the goal does not pass.

    Lays cannot do it: the stretch under a tunnel is never lifted, a lay loops round it. The
    cable is picked just outside the mouth on the side of its longer part and pulled along
    the tunnel's axis, away from it, until the short part's end has come through.
    """
    want = {graph.tunnel(v).component_id for v in goal.sequence if graph.is_tunnel(v)}
    seq, spans = current.sequence, current.spans_mm
    length = float(current.arc_mm[-1])
    out = []
    for k in range(len(seq) - 1):
        a, b = seq[k], seq[k + 1]
        if not (graph.is_tunnel(a) and graph.tunnel(a).twin == b) \
                or graph.tunnel(a).component_id in want:
            continue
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


def relay_moves(graph: RegionGraph, plan: Plan, current: Encoding,
                goal: Encoding) -> list[Move]:
    """Return moves that lay each wrong side again from a goal tunnel the cable runs through.

    A finish (``routing.moves.finish_moves``) from the tunnel rather than from an end's run of
    matches: the cable is held midway through the tunnel and the end on a side with edits is
    led along the goal path from the tunnel to the goal's end on that side; a lay of the
    whole cable would pull it out of the tunnel. Sides with more edits first.
    """
    _, _, ops = align(plan.current, plan.matched_goal, tunnel_min=graph.n_regions,
                      bidirectional=False)
    rows: list[list[int]] = ops.tolist()
    gpath, gspans = matched_goal_path(plan, goal)
    cpath, cspans = current.path_mm, current.spans_mm
    c_len, g_len = float(current.arc_mm[-1]), float(arc_lengths(gpath)[-1])
    seq = plan.current
    out: list[tuple[int, Move]] = []
    for r, (row, nxt) in enumerate(itertools.pairwise(rows)):
        i, j = row[1], row[2]
        if row[0] != 0 or nxt[0] != 0 or not graph.is_tunnel(seq[i]) \
                or graph.tunnel(seq[i]).twin != seq[nxt[1]]:
            continue
        s_c = 0.5 * (float(cspans[i].mean()) + float(cspans[nxt[1]].mean()))
        s_g = 0.5 * (float(gspans[j].mean()) + float(gspans[nxt[2]].mean()))
        before = sum(x[3] for x in rows[:r])
        after = sum(x[3] for x in rows[r + 2:])
        for edits, cp, gp, sc, sg in ((after, cpath, gpath, s_c, s_g),
                                      (before, cpath[::-1].copy(), gpath[::-1].copy(),
                                       c_len - s_c, g_len - s_g)):
            if edits <= 0:
                continue
            stop = min(g_len - END_GRASP_MM, sg + (c_len - sc) - LAY_SLACK_MM)
            via = _points(gp, np.arange(sg + LAY_STEP_MM, stop - LAY_STEP_MM, LAY_STEP_MM))
            out.append((edits, Move(_point(cp, c_len - END_GRASP_MM), _point(gp, stop),
                                    (_point(cp, sc),), "relay", "multi", via)))
    out.sort(key=lambda t: -t[0])
    return [m for _, m in out]


#: A thread-on leaves the tunnel along its axis for this far (mm) before joining the goal path.
THREAD_OUT_MM = 20.0


def thread_on(graph: RegionGraph, plan: Plan, goal: Encoding, thread: Move) -> Move:
    """Return ``thread`` continued beyond the tunnel along the goal path to the goal's end.

    ``routing.moves.thread_move`` lays the end 45 mm beyond the far mouth: the next move on
    the rest of the cable often pulls that short stretch back out. Led on to the end of
    the goal (the threaded end is the one with fewer goal elements beyond the tunnel), the
    stretch beyond the tunnel is in place and long.
    """
    g = plan.matched_goal
    gpath, gspans = matched_goal_path(plan, goal)
    g_len = float(arc_lengths(gpath)[-1])
    have = {graph.tunnel(v).component_id for v in plan.current if graph.is_tunnel(v)}
    for j in range(len(g) - 1):
        a, b = g[j], g[j + 1]
        if not (graph.is_tunnel(a) and graph.tunnel(a).twin == b) \
                or graph.tunnel(a).component_id in have:
            continue
        if j < len(g) - 2 - j:  # out by a's mouth, on towards the goal's start
            s0 = float(gspans[j, 0]) - THREAD_OUT_MM
            s = np.arange(s0, END_GRASP_MM + LAY_STEP_MM, -LAY_STEP_MM)
            end = END_GRASP_MM
        else:
            s0 = float(gspans[j + 1, 1]) + THREAD_OUT_MM
            s = np.arange(s0, g_len - END_GRASP_MM - LAY_STEP_MM, LAY_STEP_MM)
            end = g_len - END_GRASP_MM
        lead, beyond = np.asarray(thread.via_mm[-1]), np.asarray(thread.place_mm)
        u = (beyond - lead) / max(float(np.hypot(*(beyond - lead))), 1e-9)
        axis = beyond - u * (THREAD_BEYOND_MM - THREAD_OUT_MM)  # on the axis past the mouth
        out = (*thread.via_mm, (float(axis[0]), float(axis[1])), *_points(gpath, s))
        return Move(thread.pick_mm, _point(gpath, end), (), "thread", "multi", out)
    return thread


#: Thread leads (mm) in the order tried: 140 mm lowered the world's cost most often.
RULE_LEADS_MM = (140.0, 80.0, 50.0, 15.0)
#: Moves that lead a free end along a path: the same move when they pick the same end.
_LEADS = frozenset({"lay", "relay", "finish", "thread"})
#: Kinds of move, for the memory (plan actions with and without holds are one kind).
_KIND = {"free": "paper", "stretch": "end", "lay-start": "lay"}


def _kind(label: str) -> str:
    return _KIND.get(label, label)


def _similar(a: Move, b: Move) -> bool:
    """Return whether two moves from one sequence are the same move (cable moved a little)."""
    if a.label != b.label or len(a.holds_mm) != len(b.holds_mm):
        return False
    near = float(CFG["similar_mm"])
    if math.dist(a.place_mm, b.place_mm) <= near:
        return True
    return a.label in _LEADS and math.dist(a.pick_mm, b.pick_mm) <= near


@dataclass
class RuleMemory:
    """What the closed loop saw: per sequence, the moves made from it that did not help.

    ``record`` after each executed move; a move is not offered again from a sequence where a
    similar one (same label and holds, place or picked end within ``similar_mm``) did not
    lower the cost, and a kind that failed ``kind_fail`` times goes after the others.
    """

    failures: dict[tuple[int, ...], list[Move]] = field(default_factory=dict)
    kind_failures: Counter[str] = field(default_factory=Counter)
    moves: int = 0

    def record(self, sequence: tuple[int, ...], move: Move, cost_before: float,
               cost_after: float) -> None:
        """Remember that ``move``, made from ``sequence``, took the cost to ``cost_after``."""
        self.moves += 1
        if cost_after >= cost_before:
            self.failures.setdefault(sequence, []).append(move)
            self.kind_failures[_kind(move.label)] += 1

    def failed(self, sequence: tuple[int, ...], move: Move) -> bool:
        """Return whether a move like ``move`` did not lower the cost from ``sequence``."""
        return any(_similar(m, move) for m in self.failures.get(sequence, ()))


def _tunnels(graph: RegionGraph, seq: tuple[int, ...]) -> set[str]:
    """Return the components of the tunnels ``seq`` passes through (entrance to entrance)."""
    return {graph.tunnel(a).component_id for a, b in itertools.pairwise(seq)
            if graph.is_tunnel(a) and graph.tunnel(a).twin == b}


class _Reach:
    """The holds a move can keep on one cable, its points' arc positions memoised.

    The same as ``routing.moves.reachable_holds`` and ``anchored``: a plan's actions share
    their fixed points, and an arc position costs tens of microseconds.
    """

    def __init__(self, current: Encoding) -> None:
        self.current = current
        self.memo: dict[XY, float] = {}

    def arc(self, xy: XY) -> float:
        s = self.memo.get(xy)
        if s is None:
            s = self.memo[xy] = arc_position(self.current.path_mm, xy, self.current.arc_mm)
        return s

    def holds(self, pick: XY, place: XY, holds: Iterable[XY | None]) -> tuple[XY, ...]:
        s_pick = self.arc(pick)
        return tuple(h for h in holds if h is not None
                     and abs(self.arc(h) - s_pick) >= REACH_MARGIN * math.dist(h, place))

    def anchored(self, move: Move, anchors: tuple[XY, ...]) -> Move | None:
        free = [a for a in anchors if all(math.dist(a, h) > TABU_MM for h in move.holds_mm)]
        add = self.holds(move.pick_mm, move.place_mm, free)[:MAX_HOLDS - len(move.holds_mm)]
        if not add or math.dist(move.pick_mm, add[0]) < TABU_MM:
            return None
        return Move(move.pick_mm, move.place_mm, (*move.holds_mm, *add), move.label,
                    move.edit, move.via_mm)

    def paper(self, plan: Plan) -> Iterator[Move]:
        for a in plan.actions:
            yield Move(a.pick_mm, a.place_mm,
                       self.holds(a.pick_mm, a.place_mm, (a.fixed_before_mm, a.fixed_after_mm)),
                       "paper", a.kind.value)


def rule_moves(graph: RegionGraph, plan: Plan, current: Encoding, goal: Encoding,
               memory: RuleMemory) -> Iterator[Move]:
    """Yield the candidate moves in the order the rules rank them (lazily)."""
    anchors_all = tunnel_anchors(graph, current, goal)
    reach = _Reach(current)
    anchors = anchors_all if plan.cost <= ANCHOR_COST else ()

    def with_anchors(moves: Iterable[Move]) -> Iterator[Move]:
        for m in moves:
            a = reach.anchored(m, anchors_all if m.label == "relay" else anchors)
            if not CFG["anchor_first"]:
                yield m
            if a is not None:
                yield a
            if CFG["anchor_first"]:
                yield m

    def threads() -> Iterator[Move]:
        k = memory.kind_failures["thread"] % len(RULE_LEADS_MM) if CFG["rotate"] else 0
        for lead in RULE_LEADS_MM[k:] + RULE_LEADS_MM[:k]:
            t = thread_move(graph, plan, current, lead)
            if t is None:
                return
            yield thread_on(graph, plan, goal, t) if CFG["thread_on"] else t

    kinds: dict[str, Callable[[], Iterator[Move]]] = {
        "unthread": lambda: iter(unthread_moves(graph, current, goal)),
        "thread": threads,
        "relay": lambda: with_anchors(relay_moves(graph, plan, current, goal)),
        "lay": lambda: iter(lay_moves(plan, current, goal)),
        "finish": lambda: with_anchors(finish_moves(graph, plan, current, goal)),
        "paper": lambda: with_anchors(reach.paper(plan)),
        "end": lambda: with_anchors(multi_moves(graph, plan, current, goal)),
    }
    far = plan.cost > float(CFG["lay_cost"]) or memory.moves == 0
    missing = bool(_tunnels(graph, plan.goal) - _tunnels(graph, plan.current))
    if anchors_all:
        order = str(CFG["held_far"] if far else CFG["held_near"]).split(",")
    else:
        order = str(CFG["plain_far"] if far else CFG["plain_near"]).split(",")
    if missing:
        order = str(CFG["missing"]).split(",") + order
    order = ["unthread", *dict.fromkeys(order)]
    order += [k for k in kinds if k not in order]
    limit = int(CFG["kind_fail"])
    order.sort(key=lambda k: memory.kind_failures[k] >= limit)
    for k in order:
        yield from kinds[k]()


@dataclass(frozen=True)
class RuleChoice:
    """The rules planner's pick: the move and how many candidates were looked at."""

    move: Move
    candidates: int


def choose_rule_move(graph: RegionGraph, plan: Plan, current: Encoding, goal: Encoding,
                     failed: Collection[tuple[int, ...]] = (),
                     memory: RuleMemory | None = None) -> RuleChoice | None:
    """Return the first move of :func:`rule_moves` not seen to fail here (None when done).

    After ``MAX_CANDIDATES`` moves seen to fail, the paper's next move (the step stays
    within its time when most moves failed from a state).

    Args:
        failed: keys of moves that changed nothing (``Move.key``).
        memory: the closed loop's record of the moves made so far.
    """
    if plan.done:
        return None
    mem = memory if memory is not None else RuleMemory()
    n = 0
    for m in rule_moves(graph, plan, current, goal, mem):
        n += 1
        if m.key() not in failed and not mem.failed(plan.current, m):
            return RuleChoice(m, n)
        if n >= int(CFG["max_candidates"]):
            break
    fallback = next_paper_move(plan, current, failed)
    if fallback is None:  # pragma: no cover - a plan that is not done has actions
        return None
    return RuleChoice(fallback, n + 1)
