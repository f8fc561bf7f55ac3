"""``batch synth``: write synthetic board photos with their ground truth.

For scene ``i`` of seed ``S`` the generator is ``numpy.random.default_rng([S, i])``, so any
scene can be re-made alone. Output layout under ``--out DIR``::

    images/scene_0000.jpg   the photo (the JPEG bytes the renderer made, not re-encoded)
    truth/scene_0000.json   data.synth.scene_truth plus "sequence", "seed", "index", "image"
    masks/scene_0000.png    where the cable is visible (255) - with --masks
    goal.json               a random goal through two tunnels - with --goal
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from batch.sinks import write_atomic
from data.board import BoardSpec, load_board
from data.errors import InputError
from data.synth import random_cable, render_scene, scene_truth
from routing.encode import encode_path
from routing.graph import build_graph

_SIZE = re.compile(r"^\s*([0-9]+)\s*[xX]\s*([0-9]+)\s*$")
#: The goal path's seed stream (second entropy word), apart from every scene's index.
_GOAL_STREAM = 2**31 - 1


def register(sub: Any) -> None:
    """Add the ``synth`` subcommand."""
    p = sub.add_parser("synth", help="write synthetic board photos with ground truth",
                       description="Render synthetic photos of a board with a random cable, "
                                   "and write each one's ground truth (board corners, "
                                   "components, cable centreline, sequence) as JSON.")
    p.add_argument("--board", required=True, metavar="NAME_OR_FILE",
                   help="built-in board name or board file")
    p.add_argument("--n", type=int, required=True, help="number of scenes")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--size", default="1280x720", metavar="WxH",
                   help="image size in pixels (default 1280x720)")
    p.add_argument("--difficulty", type=float, default=None,
                   help="0..1 (tilt, roll, lighting, blur, noise); default random per scene")
    p.add_argument("--masks", action="store_true", help="also write the visible-cable masks")
    p.add_argument("--goal", action="store_true",
                   help="also write goal.json: a random goal path through two tunnels")
    p.set_defaults(func=run)


def parse_size(text: str) -> tuple[int, int]:
    """Parse ``"1280x720"`` into (W, H).

    Raises:
        InputError: for text that is not ``WxH`` with positive integers.
    """
    m = _SIZE.match(text)
    if m is None or int(m.group(1)) <= 0 or int(m.group(2)) <= 0:
        raise InputError(f"--size: expected WxH in pixels such as '1280x720', got {text!r}")
    return int(m.group(1)), int(m.group(2))


def goal_document(board: BoardSpec, seed: int) -> dict[str, Any]:
    """Return a goal file object: a random cable through two tunnels (paths in mm)."""
    rng = np.random.default_rng([seed, _GOAL_STREAM])
    path = random_cable(board, rng, width_mm=6.0, tunnels=min(2, len(board.tunnels)),
                        loop_prob=0.0)
    return {"board": board.name, "goal": {"path_mm": np.round(path, 2).tolist()},
            "cable": {"color": "auto", "bidirectional": True}}


def run(args: argparse.Namespace) -> int:
    """Render ``--n`` scenes into ``--out``; return 0."""
    size = parse_size(args.size)
    if args.n < 1:
        raise InputError(f"--n: expected a positive number of scenes, got {args.n!r}")
    if args.seed < 0:
        raise InputError(f"--seed: expected a non-negative integer, got {args.seed!r}")
    board = load_board(args.board)
    graph = build_graph(board)
    out = Path(args.out)
    width = max(4, len(str(args.n - 1)))
    for i in range(args.n):
        t0 = time.perf_counter()
        scene = render_scene(board, np.random.default_rng([args.seed, i]), size=size,
                             difficulty=args.difficulty)
        name = f"scene_{i:0{width}d}"
        truth = scene_truth(scene)
        truth["sequence"] = list(encode_path(graph, scene.path_mm).sequence)
        truth["seed"], truth["index"], truth["image"] = args.seed, i, f"images/{name}.jpg"
        write_atomic(out / "images" / f"{name}.jpg", scene.jpeg)
        write_atomic(out / "truth" / f"{name}.json", json.dumps(truth, indent=1) + "\n")
        if args.masks:
            ok, png = cv2.imencode(".png", scene.visible.astype(np.uint8) * 255)
            assert ok
            write_atomic(out / "masks" / f"{name}.png", png.tobytes())
        ms = (time.perf_counter() - t0) * 1000
        print(f"synth: {i + 1}/{args.n} {name} ({scene.color} cable, "
              f"{len(truth['sequence'])} elements, {ms:.0f} ms)", file=sys.stderr)
    if args.goal:
        write_atomic(out / "goal.json", json.dumps(goal_document(board, args.seed)) + "\n")
    return 0
