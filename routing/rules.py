"""A model-free planner: the lookahead's move kinds ranked by rules, switched by memory.

No physics and no prediction. :func:`choose_rule_move` offers the moves of
``routing.moves`` and ``routing.rule_moves`` in an order fixed by the plan (its cost, whether
the cable runs through a tunnel the goal does not pass, misses one it does, or runs through
one it does) and takes the first that the closed loop has not seen fail from the same
sequence (:class:`RuleMemory`); a kind of move that failed twice in the last six moves goes
after the others. So a dropped cable is laid along the whole goal path, a missed tunnel is
threaded and the end led on along the goal, a tunnel the goal does not pass is pulled out
(and, for goals through tunnels, a wrap round a component pulled off), and near the goal
the plan's own actions, finishes and end drags, held inside the goal tunnels, do the rest.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Collection, Iterable, Iterator
from dataclasses import dataclass, field

from data.board import XY
from data.types import Encoding, Move, Plan, RegionGraph
from routing.moves import (
    ANCHOR_COST,
    anchored,
    arc_position,
    finish_moves,
    iter_paper_moves,
    multi_moves,
    next_paper_move,
    thread_move,
    tunnel_anchors,
)
from routing.rule_moves import (
    lay_moves,
    passages,
    relay_moves,
    thread_on,
    unthread_moves,
    unwrap_moves,
)

#: Above this plan cost (and until the first lay or thread) the whole cable is moved first:
#: a lay, or a thread when the goal has a tunnel the cable misses.
LAY_COST = 5.0
#: A kind of move that did not lower the cost this many times in the last ``RECENT_MOVES``
#: moves goes after the others (counted over the whole run, a kind stayed last for good
#: once every kind had failed twice, and the order no longer switched).
KIND_FAILURES = 2
RECENT_MOVES = 6
#: Two moves from one sequence are the same when their place points (or, for moves that
#: lead a free end along a path, their picked ends) are this close (mm): the cable lies a
#: few mm differently each time a sequence comes back, and so do the derived points.
SIMILAR_MM = 25.0
#: Thread leads (mm), tried in turn as threads fail: 140 mm lowered the world's cost most
#: often (docs/simulation.md, eighth session).
RULE_LEADS_MM = (140.0, 80.0, 50.0, 15.0)

#: Move kinds in the order tried, per situation: far (cost above ``LAY_COST``, or no lay nor
#: thread made yet) or near, the cable through a goal tunnel (held) or not (plain). A goal
#: tunnel the cable misses puts ``MISSING`` first; ``unthread`` (a tunnel the goal does not
#: pass) comes before all, then for goals through tunnels ``unwrap``. The kinds not named
#: follow.
ORDERS = {
    ("plain", True): ("lay", "paper", "finish", "end"),
    ("plain", False): ("paper", "end", "finish", "lay"),
    ("held", True): ("paper", "end", "finish", "lay"),
    ("held", False): ("paper", "finish", "end", "lay"),
}
MISSING = ("thread", "lay")
KINDS = ("unthread", "unwrap", "thread", "relay", "lay", "finish", "paper", "end")

#: Moves that lead a free end along a path: the same move when they pick the same end.
_LEADS = frozenset({"lay", "relay", "finish", "thread"})
#: Labels counted as one kind (a plan action with or without holds, an end or stretch drag).
_KIND = {"free": "paper", "stretch": "end", "lay-start": "lay"}


def move_kind(label: str) -> str:
    """Return the kind of move a ``Move.label`` belongs to (one of ``KINDS``, or the label)."""
    return _KIND.get(label, label)


def similar(a: Move, b: Move) -> bool:
    """Return whether two moves from one sequence are the same move (cable moved a little)."""
    if a.label != b.label or len(a.holds_mm) != len(b.holds_mm):
        return False
    if math.dist(a.place_mm, b.place_mm) <= SIMILAR_MM:
        return True
    return a.label in _LEADS and math.dist(a.pick_mm, b.pick_mm) <= SIMILAR_MM


@dataclass
class RuleMemory:
    """What the closed loop saw: per sequence, the moves made from it that did not help.

    Call :meth:`record` after each executed move, with the plan costs before and after it.
    """

    failures: dict[tuple[int, ...], list[Move]] = field(default_factory=dict)
    kind_failures: Counter[str] = field(default_factory=Counter)
    made: Counter[str] = field(default_factory=Counter)  # moves made, per kind
    outcomes: list[tuple[str, bool]] = field(default_factory=list)  # (kind, helped), in order

    def record(self, sequence: tuple[int, ...], move: Move, cost_before: float,
               cost_after: float) -> None:
        """Remember that ``move``, made from ``sequence``, took the cost to ``cost_after``."""
        self.made[move_kind(move.label)] += 1
        self.outcomes.append((move_kind(move.label), cost_after < cost_before))
        if cost_after >= cost_before:
            self.failures.setdefault(sequence, []).append(move)
            self.kind_failures[move_kind(move.label)] += 1

    def recent_failures(self, window: int = RECENT_MOVES) -> Counter[str]:
        """Return, per kind, how many of the last ``window`` moves of it did not help."""
        return Counter(k for k, helped in self.outcomes[-window:] if not helped)

    def failed(self, sequence: tuple[int, ...], move: Move) -> bool:
        """Return whether a move :func:`similar` to ``move`` did not help from ``sequence``."""
        return any(similar(m, move) for m in self.failures.get(sequence, ()))


class _Positions:
    """A point's arc position on the current cable (``routing.moves.arc_position``), memoised:
    a plan's actions share their fixed points, and a position costs tens of microseconds."""

    def __init__(self, current: Encoding) -> None:
        self.current = current
        self.memo: dict[XY, float] = {}

    def __call__(self, xy: XY) -> float:
        s = self.memo.get(xy)
        if s is None:
            s = self.memo[xy] = arc_position(self.current.path_mm, xy, self.current.arc_mm)
        return s


def kind_order(graph: RegionGraph, plan: Plan, current: Encoding, goal: Encoding,
               memory: RuleMemory) -> list[str]:
    """Return the move kinds in the order :func:`rule_moves` offers them."""
    laid = memory.made["lay"] + memory.made["thread"] > 0
    far = plan.cost > LAY_COST or not laid
    have = {c for _, c in passages(graph, plan.current)}
    want = {c for _, c in passages(graph, goal.sequence)}
    order = list(ORDERS[("held" if have & want else "plain", far)])
    if want - have:
        order = [*MISSING, *order]
    # for a goal through a tunnel a wrap round a component is pulled off first
    first = ("unthread", "unwrap") if want else ("unthread",)
    order = [*first, *dict.fromkeys(order)]
    order += [k for k in KINDS if k not in order]
    recent = memory.recent_failures()
    order.sort(key=lambda k: recent[k] >= KIND_FAILURES)  # stable
    return order


def rule_moves(graph: RegionGraph, plan: Plan, current: Encoding, goal: Encoding,
               memory: RuleMemory) -> Iterator[Move]:
    """Yield the candidate moves in the order the rules rank them (lazily).

    Within a kind, a move comes first with the cable also held inside the goal tunnels it
    runs through (at a plan cost of at most ``ANCHOR_COST``; a relay always), then as it is.
    """
    anchors_all = tunnel_anchors(graph, current, goal) if current.sequence else ()
    anchors = anchors_all if plan.cost <= ANCHOR_COST else ()
    position = _Positions(current)

    def with_anchors(moves: Iterable[Move]) -> Iterator[Move]:
        for m in moves:
            a = anchored(m, anchors_all if m.label == "relay" else anchors, current, position)
            if a is not None:
                yield a
            yield m

    def threads() -> Iterator[Move]:
        k = memory.kind_failures["thread"] % len(RULE_LEADS_MM)
        for lead in RULE_LEADS_MM[k:] + RULE_LEADS_MM[:k]:
            t = thread_move(graph, plan, current, lead)
            if t is None:
                return
            yield thread_on(graph, plan, goal, t)

    kinds: dict[str, Callable[[], Iterator[Move]]] = {
        "unthread": lambda: iter(unthread_moves(graph, current, goal)),
        "unwrap": lambda: iter(unwrap_moves(graph, current, goal)),
        "thread": threads,
        "relay": lambda: with_anchors(relay_moves(graph, plan, current, goal)),
        "lay": lambda: iter(lay_moves(plan, current, goal)),
        "finish": lambda: with_anchors(finish_moves(graph, plan, current, goal)),
        "paper": lambda: with_anchors(iter_paper_moves(plan, current, position)),
        "end": lambda: with_anchors(multi_moves(graph, plan, current, goal)),
    }
    for k in kind_order(graph, plan, current, goal, memory):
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

    When every candidate failed from this sequence, the paper's next move.

    Args:
        failed: keys of moves that changed nothing (``Move.key``).
        memory: the closed loop's record of the moves made so far (none: the first action).
    """
    if plan.done:
        return None
    mem = memory if memory is not None else RuleMemory()
    n = 0
    for m in rule_moves(graph, plan, current, goal, mem):
        n += 1
        if m.key() not in failed and not mem.failed(plan.current, m):
            return RuleChoice(m, n)
    fallback = next_paper_move(plan, current, failed)
    if fallback is None:  # pragma: no cover - a plan that is not done has actions
        return None
    return RuleChoice(fallback, n + 1)
