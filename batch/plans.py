"""Reading paths and sequences given by users; plans as JSON-ready dicts and text."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from data.board import XY, BoardSpec
from data.errors import InputError
from data.types import Action, EditKind, Encoding, FloatArray, Move, Plan, RegionGraph, Sequence
from routing.encode import encode_path, parse_sequence, validate_sequence
from routing.lookahead import choose_move
from routing.predict import PhysicsPredictor, Predictor


def read_path_mm(obj: Any, where: str) -> np.ndarray:
    """Return an (N, 2) float64 polyline (mm) from ``[[x, y], ...]``; errors name ``where``."""
    if not isinstance(obj, list) or len(obj) < 2:
        raise InputError(f"{where}: expected a list of at least two [x, y] points, got "
                         f"{_short(obj)}")
    for k, p in enumerate(obj):
        ok = isinstance(p, list | tuple) and len(p) == 2 and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in p)
        if not ok:
            raise InputError(f"{where}[{k}]: expected [x, y] with finite numbers, got {p!r}")
    return np.asarray(obj, dtype=np.float64)


def _short(obj: Any) -> str:
    text = repr(obj)
    return text if len(text) <= 60 else text[:57] + "..."


def load_configuration(graph: RegionGraph, spec: str, *,
                       reduce_slack: bool = True) -> Sequence | Encoding:
    """Return a sequence (``"-1 3 5 -1"``) or the encoding of a path file (``{"path_mm": ...}``).

    Raises:
        InputError: for an unreadable file or a bad path.
        SequenceError: for a sequence that is not a walk in the graph.
    """
    path = Path(spec)
    if spec.endswith(".json") or path.is_file():
        try:
            obj = json.loads(path.read_text("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise InputError(f"{spec}: cannot read a path file: {err}") from err
        if not isinstance(obj, dict) or "path_mm" not in obj:
            raise InputError(f"{spec}: expected an object with a 'path_mm' field")
        return encode_path(graph, read_path_mm(obj["path_mm"], f"{spec}: path_mm"),
                           reduce_slack=reduce_slack)
    return validate_sequence(graph, parse_sequence(spec))


def _xy(p: XY | None) -> list[float] | None:
    return None if p is None else [round(float(p[0]), 3), round(float(p[1]), 3)]


def action_to_dict(a: Action) -> dict[str, Any]:
    """Return an action as a JSON-ready dict (points in board mm)."""
    return {
        "step": a.step, "kind": a.kind.value, "i": a.i, "j": a.j, "cost": a.cost,
        "region_from": a.region_from, "region_to": a.region_to,
        "pick_mm": _xy(a.pick_mm), "place_mm": _xy(a.place_mm),
        "fixed_before": a.fixed_before, "fixed_after": a.fixed_after,
        "fixed_before_mm": _xy(a.fixed_before_mm), "fixed_after_mm": _xy(a.fixed_after_mm),
    }


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """Return a plan as a JSON-ready dict."""
    return {
        "current": list(plan.current), "goal": list(plan.goal),
        "matched_goal": list(plan.matched_goal), "reversed": plan.reversed,
        "cost": plan.cost, "done": plan.done,
        "edits": [{"kind": e.kind.value, "i": e.i, "j": e.j, "cost": e.cost}
                  for e in plan.edits],
        "actions": [action_to_dict(a) for a in plan.actions],
        "next_action": 0 if plan.actions else None,
    }


def action_text(plan: Plan, a: Action) -> str:
    """Return one line describing an action."""
    g = plan.matched_goal
    s = plan.current
    if a.kind is EditKind.REPLACE:
        what = f"replace s{a.i}={s[a.i]} by g{a.j}={g[a.j]}"
    elif a.kind is EditKind.REMOVE:
        what = f"remove s{a.i}={s[a.i]}"
    else:
        what = f"insert g{a.j}={g[a.j]} before s{a.i}"
    fixed = ", ".join(f"s{k}" for k in (a.fixed_before, a.fixed_after) if k is not None)
    return (f"{what}: pick ({a.pick_mm[0]:.1f}, {a.pick_mm[1]:.1f}) mm, place "
            f"({a.place_mm[0]:.1f}, {a.place_mm[1]:.1f}) mm, cost {a.cost:g}"
            + (f", hold {fixed}" if fixed else ""))


def move_text(move: Move) -> str:
    """Return one line describing a planner move."""
    via = f", via {len(move.via_mm)} points" if move.via_mm else ""
    return (f"{move.label}: pick ({move.pick_mm[0]:.1f}, {move.pick_mm[1]:.1f}) mm, place "
            f"({move.place_mm[0]:.1f}, {move.place_mm[1]:.1f}) mm{via}")


def limit_holds(move: Move, arms: int = 1) -> Move:
    """Return the move with the holds that ``arms`` arms can do: one picks, carries and
    places, the others hold (one arm: no holds)."""
    keep = max(0, arms - 1)
    return replace(move, holds_mm=move.holds_mm[:keep]) if len(move.holds_mm) > keep else move


def arm_limited(predict: Predictor, arms: int = 1) -> Predictor:
    """Return ``predict`` for the moves ``arms`` arms can do (:func:`limit_holds`)."""

    def limited(path: FloatArray, move: Move) -> FloatArray:
        return predict(path, limit_holds(move, arms))

    return limited


def lookahead_move(graph: RegionGraph, result: Plan, current: Encoding, goal: Encoding,
                   board: BoardSpec, arms: int = 1, *,
                   bidirectional: bool = True) -> tuple[Move, float] | None:
    """Return the lookahead's next move for ``arms`` arms and its predicted cost (None when
    the plan is done), predicted with the cable model (``PhysicsPredictor``).

    ``bidirectional`` must be the plan's: a cable with a head and a tail matches the goal one
    way only."""
    if result.done:
        return None
    choice = choose_move(graph, result, current, goal, bidirectional=bidirectional,
                         predict=arm_limited(PhysicsPredictor(board), arms))
    if choice is None:  # pragma: no cover - a plan that is not done has a move
        return None
    return limit_holds(choice.move, arms), choice.predicted_cost


def move_to_dict(move: Move, predicted_cost: float) -> dict[str, Any]:
    """Return a planner move as a JSON-ready dict (points in board mm)."""
    return {"kind": move.label, "pick_mm": _xy(move.pick_mm), "place_mm": _xy(move.place_mm),
            "via_mm": [_xy(p) for p in move.via_mm], "holds_mm": [_xy(p) for p in move.holds_mm],
            "predicted_cost": predicted_cost}
