"""``batch plan``: plan the actions from a current to a goal routing."""

from __future__ import annotations

import argparse
import json
from typing import Any

from batch.plans import (
    action_text,
    load_configuration,
    lookahead_move,
    move_text,
    move_to_dict,
    plan_to_dict,
)
from batch.sinks import sequence_text
from data.board import load_board
from data.errors import InputError
from data.types import Encoding
from routing.graph import build_graph
from routing.planner import plan


def register(sub: Any) -> None:
    """Add the ``plan`` subcommand."""
    p = sub.add_parser("plan", help="plan pick/place actions from a current to a goal routing",
                       description="X and Y are each a sequence ('-1 3 5 -1') or a JSON file "
                                   "with {\"path_mm\": [[x, y], ...]} in board mm.")
    p.add_argument("--board", required=True, help="built-in board name or board file")
    p.add_argument("--current", required=True, metavar="X", help="current routing")
    p.add_argument("--goal", required=True, metavar="Y", help="goal routing")
    p.add_argument("--one-way", action="store_true",
                   help="the cable has a head and a tail: do not match the reversed goal")
    p.add_argument("--keep-slack", action="store_true",
                   help="do not reduce slack when encoding path files")
    p.add_argument("--planner", choices=("paper", "lookahead"), default="paper",
                   help="lookahead: also the one next move a cable model predicts to leave "
                        "the lowest cost (X and Y must be path files)")
    p.add_argument("--arms", type=int, choices=(1, 2, 3), default=1,
                   help="with --planner lookahead: arms to move and hold (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the plan; return 0."""
    board = load_board(args.board)
    graph = build_graph(board)
    current = load_configuration(graph, args.current, reduce_slack=not args.keep_slack)
    goal = load_configuration(graph, args.goal, reduce_slack=not args.keep_slack)
    if args.planner == "lookahead":
        for name, conf in (("--current", current), ("--goal", goal)):
            if not isinstance(conf, Encoding):
                raise InputError(f"{name}: the lookahead planner needs a path file "
                                 f"({{\"path_mm\": ...}}), got the sequence {conf!r}")
    result = plan(graph, current, goal, bidirectional=not args.one_way)
    move = None
    if args.planner == "lookahead":
        assert isinstance(current, Encoding)
        assert isinstance(goal, Encoding)
        move = lookahead_move(graph, result, current, goal, board, args.arms,
                              bidirectional=not args.one_way)
    if args.json:
        out = {"board": board.name, **plan_to_dict(result)}
        if args.planner == "lookahead":
            out["lookahead"] = None if move is None else move_to_dict(*move)
        print(json.dumps(out))
        return 0
    print(f"board:   {board.name} ({graph.n_regions} regions, {len(graph.tunnels)} tunnel "
          f"vertices)")
    print(f"current: {sequence_text(result.current)}")
    print(f"goal:    {sequence_text(result.goal)}"
          + ("   (matched reversed)" if result.reversed else ""))
    print(f"cost:    {result.cost:g}")
    if result.done:
        print("done: the current routing matches the goal")
        return 0
    print("actions (execute the first, observe, plan again):")
    for a in result.actions:
        print(f"  {a.step + 1}. {action_text(result, a)}")
    if move is not None:
        holds = "".join(f", hold ({x:.1f}, {y:.1f}) mm" for x, y in move[0].holds_mm)
        print(f"lookahead ({args.arms} arm{'s' if args.arms > 1 else ''}): "
              f"{move_text(move[0])}{holds}, predicted cost {move[1]:g}")
    return 0
