"""The improved ("lookahead") planner: predict each candidate move, execute the best.

:func:`choose_move` offers the paper's next move and the candidates of
:func:`routing.moves.candidate_moves`, predicts each candidate's resulting cable with a model
(``routing.predict``: a mis-set cable simulation; the world's own physics; a rope model of the
board geometry; or follow-the-leader on the polyline), encodes the prediction and executes the
candidate whose predicted remaining modified-Levenshtein cost is lowest, skipping the moves
that the caller saw fail from the same state (``tabu``). Pure with respect to its inputs: it
never touches the caller's simulation.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from data.board import BoardSpec, shape_geometry
from data.types import Encoding, Move, PlaceKey, Plan, RegionGraph
from routing.encode import encode_path
from routing.levenshtein import align
from routing.moves import (
    ANCHOR_COST,
    anchored,
    candidate_moves,
    matched_goal_path,
    next_paper_move,
    tunnel_anchors,
)
from routing.predict import Predictor, predict_path, resample_path
from routing.wrap import WRAP_COST, wrapped_tunnels

FloatArray = npt.NDArray[np.float64]

#: Weight (per mm of mean distance to the goal path) of the shape term that breaks ties
#: between candidates predicted to leave the same edit cost.
SHAPE_WEIGHT = 1.0 / 1000.0


def shape_distance(path: FloatArray, goal_path: FloatArray, n: int = 32) -> float:
    """Return the mean distance (mm) between points at equal arc-length fractions.

    Args:
        path, goal_path: (N, 2) and (M, 2) float64 board mm, in matched orientation.
    """
    a, b = resample_path(path, n), resample_path(goal_path, n)
    return float(np.hypot(*(a - b).T).mean())


@dataclass(frozen=True)
class Choice:
    """The improved planner's pick: the move, its predicted remaining cost, the candidates."""

    move: Move
    predicted_cost: float
    candidates: int


#: Added to the score of a move predicted to lead back to a sequence in ``stuck``: less than
#: one edit, so it only breaks ties.
STUCK_PENALTY = 0.5


def choose_move(graph: RegionGraph, plan: Plan, current: Encoding, goal: Encoding,
                failed: Collection[tuple[int, ...]] = (), *,
                predict: Predictor | None = None,
                tabu: Collection[PlaceKey] = (), stuck: Collection[tuple[int, ...]] = (),
                bidirectional: bool = True) -> Choice | None:
    """Return the move predicted to leave the lowest cost (None when done).

    Candidates: the paper's move (:func:`routing.moves.next_paper_move`) and
    :func:`routing.moves.candidate_moves`. The lowest predicted remaining modified-Levenshtein
    cost wins, ties broken by ``SHAPE_WEIGHT`` times the predicted cable's mean distance (mm) to
    the goal path, then by order (the paper's move first). When no candidate is predicted to
    lower the cost, the paper's move; but when the model predicts that it leaves the sequence as
    it is, the best move predicted to change the sequence without raising the cost (on a plateau
    the paper's move that changes nothing was repeated for several actions, model and world
    agreeing). Moves already seen to change nothing are skipped, and so are the moves whose
    ``place_key`` is in ``tabu``; one in ``tabu`` with other holds counts only when it is
    predicted to change the sequence (else a plateau repeats each hold variant of a move). A
    move predicted to reach the goal is taken at once, unless it is a straight drag across a
    component (:func:`drags_across`): then the first other move predicted to reach it, if any
    (seed 1 exp 189: an end drag that clips bridge B01's corner pulled the cable out of the
    bridge in the world, cost 3 -> 18, with or without holds; from two copies of the state moved
    0.3 mm it finished). A thread predicted to leave the cable wrapped round a goal tunnel's
    component (``routing.wrap.wrapped_tunnels``) is charged ``WRAP_COST``. At a plan cost of at
    most ``ANCHOR_COST``, each move is scored first with the cable held in the goal tunnels it
    runs through (:func:`routing.moves.anchored`), then as it is.

    Args:
        predict: the model of a move's result; default :func:`predict_path` (geometric,
            components ignored); :class:`PhysicsPredictor` simulates it.
        tabu: place keys of moves that were executed from this same sequence before and did
            not lower the cost: experience overrules the model (a model that is wrong about
            a move in a state is wrong about it again, and the loop would cycle).
        stuck: sequences from which a move was executed before and did not lower the cost:
            a move predicted to lead back to one loses a tie (``STUCK_PENALTY``) to a move
            predicted to reach a new state at the same cost (seed 1 exp 190: an insert in the
            middle pulled the end out of its region, and putting the end back first led to
            the same insert failing again).
        bidirectional: a cable without head and tail (as the plan): a predicted cable
            also matches the reversed goal.
    """
    if plan.done:
        return None
    model: Predictor = predict if predict is not None else predict_path
    first = next_paper_move(plan, current, failed)
    if first is None:  # pragma: no cover - a plan that is not done has actions
        return None
    gpath, _ = matched_goal_path(plan, goal)
    wraps_now = wrapped_tunnels(graph, current.sequence, goal.sequence)
    seen: set[tuple[int, ...]] = set(failed)
    cands = [m for m in [first, *candidate_moves(graph, plan, current, goal)]
             if m.place_key() not in tabu]
    anchors = tunnel_anchors(graph, current, goal) if plan.cost <= ANCHOR_COST else ()
    if anchors:  # each move also with a goal tunnel held, that one first (ties, fallback)
        cands = [v for m in cands for v in (anchored(m, anchors, current), m) if v is not None]
    # the moves tried here before with other holds: again only if foreseen to change the state
    tried = {_unheld(t) for t in tabu}
    retried = {m.key() for m in cands if _unheld(m.place_key()) in tried}
    changes: dict[tuple[int, ...], bool] = {}  # per move key: predicted to change the sequence
    best = Choice(cands[0] if cands else first, plan.cost, 0)
    best_score = math.inf
    moving: Choice | None = None  # the best move predicted to change the sequence
    moving_score = math.inf
    n = 0
    for m in cands:
        k = m.key()
        if k in seen:
            continue
        seen.add(k)
        n += 1
        out = model(current.path_mm, m)
        enc = encode_path(graph, out)
        cost, _, _ = align(enc.sequence, goal.sequence, tunnel_min=graph.n_regions,
                           bidirectional=bidirectional)
        raw = float(cost)
        if m.label == "thread" and wrapped_tunnels(graph, enc.sequence, goal.sequence) > wraps_now:
            raw += WRAP_COST  # a trap the edit count does not see: judged as a failed thread
        shape = shape_distance(out, gpath)
        if bidirectional:
            shape = min(shape, shape_distance(out[::-1], gpath))
        score = raw + SHAPE_WEIGHT * shape
        if enc.sequence in stuck or enc.sequence[::-1] in stuck:
            score += STUCK_PENALTY
        same = enc.sequence in (current.sequence, current.sequence[::-1])
        changes[k] = not same
        if same and k in retried:
            continue
        if score < best_score:
            best, best_score = Choice(m, raw, 0), score
        if not same and raw <= plan.cost and score < moving_score:
            moving, moving_score = Choice(m, raw, 0), score
        # a straight drag across a component may reach the goal in the model while the
        # world's trailing cable catches on the component: then look on for a clean move
        if raw == 0 and not drags_across(graph.board, m):
            best = Choice(m, raw, 0)
            break
    if best.predicted_cost >= plan.cost:  # nothing is predicted to help: the paper's move,
        # unless it is foreseen to change nothing: a sure wasted action against a move that
        # at least changes the state at no predicted cost
        fallback = next((m for m in cands if m.key() not in retried or changes.get(m.key())),
                        cands[0] if cands else first)
        stalls = changes.get(fallback.key()) is False
        best = moving if stalls and moving is not None else Choice(fallback, plan.cost, 0)
    return Choice(best.move, best.predicted_cost, n)


def drags_across(board: BoardSpec, move: Move) -> bool:
    """Return whether ``move`` is a straight carry (no via points) across a component.

    The lifted part passes over the component, the cable dragged behind meets it and slides
    to one side or the other: which one, the model cannot tell.
    """
    if move.via_mm:
        return False
    line = shapely.LineString([move.pick_mm, move.place_mm])
    return any(line.intersects(g) for g in _component_shapes(board))


@functools.cache
def _component_shapes(board: BoardSpec) -> tuple[shapely.Geometry, ...]:
    """Return the board's component polygons (cached per board)."""
    return tuple(shape_geometry(c.shape) for c in board.components)


def _unheld(key: PlaceKey) -> tuple[str, int, int]:
    """Return a ``Move.place_key`` without its number of holds."""
    return (key[0], key[2], key[3])
