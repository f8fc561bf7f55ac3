"""``batch plan``: plan the actions from a current to a goal routing."""

from __future__ import annotations

import argparse
import json
from typing import Any

from batch.plans import action_text, load_configuration, plan_to_dict
from batch.sinks import sequence_text
from data.board import load_board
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
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the plan; return 0."""
    board = load_board(args.board)
    graph = build_graph(board)
    current = load_configuration(graph, args.current, reduce_slack=not args.keep_slack)
    goal = load_configuration(graph, args.goal, reduce_slack=not args.keep_slack)
    result = plan(graph, current, goal, bidirectional=not args.one_way)
    if args.json:
        out = {"board": board.name, **plan_to_dict(result)}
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
    return 0
