"""``batch eval INPUT... --truth DIR``: score detection against ground truth.

Prints the summary JSON on stdout; with ``--out DIR`` also writes ``eval.csv`` (one row per
image) and ``eval_summary.json``. The metrics are described in ``batch.evaluate``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from batch.evaluate import evaluate
from data.board import load_board

#: The board used when neither --board nor the truth files name one.
DEFAULT_BOARD = "nist-atb3"


def register(sub: Any) -> None:
    """Add the ``eval`` subcommand."""
    p = sub.add_parser(
        "eval", help="score detection against ground truth (batch synth or annotate --import)",
        description="Detect every frame and score it against truth/*.json: component F1 and "
                    "centre error (px, mm), centreline mean and p95 error (px), sequence "
                    "match rate, per image and overall.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="images, directories or bags")
    p.add_argument("--truth", required=True, metavar="DIR", help="directory of truth JSON")
    p.add_argument("--board", metavar="NAME_OR_FILE",
                   help=f"built-in board name or board file (default {DEFAULT_BOARD})")
    p.add_argument("--color", default="auto", help="cable colour: auto, a name or #rrggbb")
    p.add_argument("--out", metavar="DIR", help="write eval.csv and eval_summary.json here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Evaluate, print the summary JSON; return 0."""
    board = load_board(args.board or DEFAULT_BOARD)
    res = evaluate(list(args.inputs), Path(args.truth), board, args.color,
                   Path(args.out) if args.out else None)
    for name in res.unmatched:
        print(f"batch eval: warning: {name}: no truth file, not scored", file=sys.stderr)
    print(json.dumps(res.summary, indent=1))
    return 0
