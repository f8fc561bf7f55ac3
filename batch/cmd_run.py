"""``batch run``: images and ROS bags in; report, action tables and URScript out."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from typing import Any

from batch.frames import RunPlanner
from batch.run import ExecutorKind, RunOptions, run


def register(sub: Any) -> None:
    """Add the ``run`` subcommand."""
    p = sub.add_parser(
        "run", help="detect, encode and plan every frame of images or ROS bags",
        description="Exit status: 0 when every frame is ok, 3 when some failed, 2 for usage "
                    "and goal errors.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="image files, directories (recursive), globs, ROS1 .bag, ROS2 bag "
                        "directories, .db3 or .mcap files")
    p.add_argument("--goal", required=True, help="goal.json")
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: the number of cores)")
    p.add_argument("--executor", choices=[e.value for e in ExecutorKind],
                   default=ExecutorKind.PROCESS.value)
    p.add_argument("--scheduler", metavar="ADDR",
                   help="Dask scheduler address (default: a local cluster)")
    p.add_argument("--force", action="store_true", help="redo frames already done")
    p.add_argument("--fail-fast", action="store_true", help="stop at the first failed frame")
    p.add_argument("--overlays", action="store_true", help="write an overlay PNG per frame")
    p.add_argument("--planner", choices=[k.value for k in RunPlanner], default="paper",
                   help="paper: every action of the paper's plan; lookahead: the one next "
                        "move a cable model predicts to leave the lowest cost, for one arm "
                        "(slower; needs the goal's path)")
    p.add_argument("--topic", help="the bag's image topic (default: the only one)")
    p.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th frame")
    p.add_argument("--start", type=float, metavar="S", help="seconds after the bag's start")
    p.add_argument("--stop", type=float, metavar="S", help="seconds after the bag's start")
    p.add_argument("--camera", metavar="FILE", help="ROS camera_calibration YAML")
    p.add_argument("-v", "--verbose", action="count", default=0)
    p.add_argument("-q", "--quiet", action="count", default=0)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run the batch and print a one-line summary; return the exit status."""
    level = logging.WARNING - 10 * args.verbose + 10 * args.quiet
    log = logging.getLogger("batch")
    log.setLevel(logging.DEBUG)
    stderr = logging.StreamHandler(sys.stderr)
    stderr.setLevel(max(logging.DEBUG, level))
    stderr.setFormatter(logging.Formatter("batch run: %(levelname)s: %(message)s"))
    log.addHandler(stderr)
    log.propagate = False
    try:
        summary = run(RunOptions(
            inputs=tuple(args.inputs), goal_file=args.goal, out_dir=args.out,
            workers=args.workers, executor=ExecutorKind(args.executor),
            scheduler=args.scheduler, force=args.force, fail_fast=args.fail_fast,
            overlays=args.overlays, planner=RunPlanner(args.planner), topic=args.topic,
            every=args.every, start_s=args.start, stop_s=args.stop, camera_file=args.camera,
            progress=sys.stderr.isatty()))
    finally:
        log.removeHandler(stderr)
    if args.quiet < 2:
        counts = ", ".join(f"{k} {v}" for k, v in sorted(summary.status_counts.items()))
        print(f"{summary.frames} frames ({counts}) in {summary.wall_s:.1f} s; "
              f"report in {os.path.join(args.out, 'report.csv')}")
    return summary.exit_code
