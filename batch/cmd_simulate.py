"""``batch simulate``: closed-loop experiments on the physics simulator, with their outputs.

Writes to ``--out``: ``experiments.csv`` and ``.parquet`` (one row per experiment and
planner), ``steps.parquet`` (one row per executed action), ``summary.json`` (per planner:
success rate, mean and max actions, routing-step p50/p99 ms; with two planners the ratio of
mean actions), ``actions_hist.png``, ``routing_ms.png`` and, with ``--filmstrips``,
``filmstrips/<planner>_<experiment>.png``.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pyarrow as pa

from batch.progress import ProgressBar
from batch.simulate import Perception, PlannerKind, Result, protocol, run_all
from batch.sinks import table_csv_bytes, table_parquet_bytes, to_table, write_atomic
from data.board import BoardSpec, load_board, shape_outline
from data.errors import InputError

matplotlib.use("Agg")
import matplotlib.pyplot as plt

_F, _I, _S, _B = pa.float64(), pa.int64(), pa.string(), pa.bool_()

#: One row per experiment and planner.
EXPERIMENT_SCHEMA = pa.schema([
    pa.field("experiment", _I, nullable=False), pa.field("seed", _I, nullable=False),
    pa.field("planner", _S, nullable=False), pa.field("goal_kind", _S, nullable=False),
    pa.field("goal_name", _S), pa.field("perception", _S, nullable=False),
    pa.field("cable_length_mm", _F), pa.field("actions", _I, nullable=False),
    pa.field("success", _B, nullable=False), pa.field("error", _S),
    pa.field("traceback", _S), pa.field("start_sequence", _S),
    pa.field("goal_sequence", _S), pa.field("final_sequence", _S),
    pa.field("routing_ms_mean", _F), pa.field("routing_ms_p50", _F),
    pa.field("routing_ms_max", _F), pa.field("routing_ms_steps", _S),  # "0.1200 0.0950"
    pa.field("routing_cpu_ms_steps", _S),
    pa.field("length_error", _F), pa.field("wall_s", _F),
])

#: One row per executed action.
STEP_SCHEMA = pa.schema([
    pa.field("experiment", _I, nullable=False), pa.field("planner", _S, nullable=False),
    pa.field("step", _I, nullable=False), pa.field("sequence", _S),
    pa.field("after_sequence", _S), pa.field("changed", _B), pa.field("cost", _F),
    pa.field("edits", _I), pa.field("label", _S), pa.field("edit", _S),
    pa.field("pick_x_mm", _F), pa.field("pick_y_mm", _F), pa.field("place_x_mm", _F),
    pa.field("place_y_mm", _F), pa.field("holds", _I), pa.field("predicted_cost", _F),
    pa.field("candidates", _I), pa.field("routing_ms", _F), pa.field("routing_cpu_ms", _F),
    pa.field("sim_ms", _F),
    pa.field("settled", _B), pa.field("place_error_mm", _F),
])


def register(sub: Any) -> None:
    """Add the ``simulate`` subcommand."""
    p = sub.add_parser("simulate", help="closed-loop routing experiments on the simulator",
                       description="The paper's protocol by default: 200 experiments on "
                                   "nist-atb3, 170 random and 30 curated goals, 300-500 mm "
                                   "cables, at most 30 actions each.")
    p.add_argument("--experiments", type=int, default=200, metavar="N")
    p.add_argument("--seed", type=int, default=0, metavar="S")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--goals", default="both", choices=("random", "curated", "both"))
    p.add_argument("--perception", default="state", choices=[k.value for k in Perception])
    p.add_argument("--planner", default="paper", metavar="NAME[,NAME]",
                   help="paper, lay (puts an end in place, leads the other along the goal "
                        "path once, then the paper's moves; no model), lookahead (lay and "
                        "other candidates, predicted with a cable model whose "
                        "parameters differ from the world's), lookahead-oracle (predicts "
                        "with the world's own physics: an upper bound), lookahead-geo "
                        "(geometric rope model), rules (the lookahead's lay, thread, "
                        "unthread and local moves ranked by rules and switched by the "
                        "closed loop's memory of what did not help; no model); "
                        "comma-separated: run on the same "
                        "experiments, compared side by side")
    p.add_argument("--max-actions", type=int, default=30)
    p.add_argument("--arms", type=int, default=3, choices=(1, 2, 3),
                   help="robot arms: one picks and places, the others hold the action's "
                        "fixed points (default 3, the paper's; batch run plans for 1)")
    p.add_argument("--workers", type=int, default=1, metavar="W")
    p.add_argument("--filmstrips", action="store_true", help="one PNG per experiment")
    p.set_defaults(func=run)


def parse_planners(text: str) -> list[PlannerKind]:
    """Return the planners named in ``text`` ("paper,lookahead")."""
    valid = [k.value for k in PlannerKind]
    out = []
    for name in (t.strip() for t in text.split(",")):
        if name not in valid:
            raise InputError(f"--planner: unknown planner {name!r}; expected one of "
                             f"{', '.join(map(repr, valid))}")
        if PlannerKind(name) not in out:
            out.append(PlannerKind(name))
    return out


#: What the paper reports for its 200 experiments (PAPER.md), beside the planners' figures.
PAPER_REPORTED = {"mean_actions": 4.34, "max_actions": 9, "routing_step_ms_below": 1.0}


def _actions(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Return the success rate and action counts of some experiments' rows."""
    acts = np.array([r["actions"] for r in rows], dtype=np.float64)
    ok = sum(1 for r in rows if r["success"])
    return {"experiments": len(rows), "successes": ok,
            "success_rate": ok / len(rows) if rows else None,
            "mean_actions": float(acts.mean()) if len(acts) else None,
            "median_actions": float(np.median(acts)) if len(acts) else None,
            "max_actions": int(acts.max()) if len(acts) else None,
            "runs_over_paper_max": int((acts > PAPER_REPORTED["max_actions"]).sum())}


def summarize(results: list[Result], planners: list[PlannerKind]) -> dict[str, Any]:
    """Return the summary: per planner the success rate, actions (also per goal kind) and
    routing-step times, and the paper's reported figures."""
    out: dict[str, Any] = {"paper_reported": PAPER_REPORTED, "planners": {}}
    for pk in planners:
        rows = [r.row for r in results if r.row["planner"] == pk.value]
        ok = [r for r in rows if r["success"]]
        ms, cpu = (np.array([float(v) for r in rows for v in (r.get(key) or "").split()])
                   for key in ("routing_ms_steps", "routing_cpu_ms_steps"))
        kinds = sorted({r["goal_kind"] for r in rows})
        out["planners"][pk.value] = {
            **_actions(rows),
            "errors": sum(1 for r in rows if r.get("error")),
            "by_goal_kind": {k: _actions([r for r in rows if r["goal_kind"] == k])
                             for k in kinds},
            "mean_actions_successful": float(np.mean([r["actions"] for r in ok])) if ok else None,
            "routing_steps": len(ms),
            "routing_ms_p50": float(np.percentile(ms, 50)) if len(ms) else None,
            "routing_ms_p99": float(np.percentile(ms, 99)) if len(ms) else None,
            "routing_ms_max": float(ms.max()) if len(ms) else None,
            # CPU time: on a shared machine, the wall time's tail is other processes' turns
            "routing_cpu_ms_p50": float(np.percentile(cpu, 50)) if len(cpu) else None,
            "routing_cpu_ms_p99": float(np.percentile(cpu, 99)) if len(cpu) else None,
        }
    p = out["planners"]
    for name in p:
        if name != "paper" and "paper" in p and p["paper"]["mean_actions"]:
            key = f"{name.replace('-', '_')}_over_paper_mean_actions"
            out[key] = p[name]["mean_actions"] / p["paper"]["mean_actions"]
    return out


def run(args: argparse.Namespace) -> int:
    """Run the experiments, write the outputs, print the summary; return 0."""
    if args.experiments < 1:
        raise InputError(f"--experiments: expected at least 1, got {args.experiments!r}")
    if args.workers < 1:
        raise InputError(f"--workers: expected at least 1, got {args.workers!r}")
    if args.max_actions < 1:
        raise InputError(f"--max-actions: expected at least 1, got {args.max_actions!r}")
    planners = parse_planners(args.planner)
    out = Path(args.out)
    exps = [e for pk in planners for e in protocol(
        args.experiments, args.seed, args.goals, pk, Perception(args.perception),
        max_actions=args.max_actions, arms=args.arms)]

    # a bar on a terminal; a line per experiment in a log
    bar = ProgressBar(len(exps), "experiments", enabled=sys.stderr.isatty())

    def progress(r: Result, done: int, total: int) -> None:
        row = r.row
        state = "ok" if row["success"] else ("error" if row.get("error") else "failed")
        bar.update(*((1, 0) if row["success"] else (0, 1)))
        if not bar.enabled:
            print(f"[{done}/{total}] {row['planner']} #{row['experiment']} {row['goal_kind']}: "
                  f"{state}, {row['actions']} actions, {row.get('wall_s', 0.0):.1f} s",
                  file=sys.stderr, flush=True)

    results = run_all(exps, args.workers, keep_frames=args.filmstrips, progress=progress)
    bar.close()
    exp_table = to_table([r.row for r in results], EXPERIMENT_SCHEMA)
    write_atomic(out / "experiments.csv", table_csv_bytes(exp_table))
    write_atomic(out / "experiments.parquet", table_parquet_bytes(exp_table))
    step_table = to_table([s for r in results for s in r.steps], STEP_SCHEMA)
    write_atomic(out / "steps.parquet", table_parquet_bytes(step_table))
    summary = {"experiments": args.experiments, "seed": args.seed, "goals": args.goals,
               "perception": args.perception, "max_actions": args.max_actions,
               "arms": args.arms,
               **summarize(results, planners)}
    write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_atomic(out / "actions_hist.png", plot_actions(results, planners))
    write_atomic(out / "routing_ms.png", plot_routing(results, planners))
    if args.filmstrips:
        for r in results:
            if r.frames and r.goal_mm is not None:
                name = f"{r.row['planner']}_{r.row['experiment']:04d}.png"
                write_atomic(out / "filmstrips" / name, plot_filmstrip(r))
    _print_summary(summary, planners)
    return 0


def _print_summary(summary: dict[str, Any], planners: list[PlannerKind]) -> None:
    keys = ("experiments", "success_rate", "mean_actions", "max_actions", "runs_over_paper_max",
            "routing_ms_p50", "routing_ms_p99", "routing_cpu_ms_p99", "errors")
    print(f"{'':<20}" + "".join(f"{pk.value:>12}" for pk in planners))
    for k in keys:
        vals = [summary["planners"][pk.value][k] for pk in planners]
        print(f"{k:<20}" + "".join(
            f"{v:>12.3f}" if isinstance(v, float) else f"{v!s:>12}" for v in vals))
    for pk in planners:
        key = f"{pk.value.replace('-', '_')}_over_paper_mean_actions"
        if key in summary:
            print(f"{pk.value}/paper mean actions: {summary[key]:.3f}")


# --- plots -----------------------------------------------------------------------------------


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def plot_actions(results: list[Result], planners: list[PlannerKind]) -> bytes:
    """Return a PNG histogram of actions per experiment, one series per planner."""
    fig, ax = plt.subplots(figsize=(6, 4))
    top = max([r.row["actions"] for r in results] + [1])
    bins = [k - 0.5 for k in range(top + 2)]
    for pk in planners:
        vals = [r.row["actions"] for r in results if r.row["planner"] == pk.value]
        ax.hist(vals, bins=bins, alpha=0.6, label=pk.value)
    ax.set_xlabel("actions per experiment")
    ax.set_ylabel("experiments")
    ax.legend()
    return _png(fig)


def plot_routing(results: list[Result], planners: list[PlannerKind]) -> bytes:
    """Return a PNG histogram of routing-step times (ms), one series per planner."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for pk in planners:
        ms = [float(v) for r in results if r.row["planner"] == pk.value
              for v in (r.row.get("routing_ms_steps") or "").split()]
        if ms:
            ax.hist(ms, bins=40, alpha=0.6, label=pk.value)
    ax.set_xlabel("routing step, ms (plan + choice)")
    ax.set_ylabel("steps")
    ax.legend()
    return _png(fig)


def plot_filmstrip(result: Result, board: BoardSpec | None = None) -> bytes:
    """Return a PNG with one panel per step: the cable (blue), the goal (green, dashed), the
    move (red arrow, held points as black squares)."""
    frames = result.frames
    board = board if board is not None else load_board("nist-atb3")
    cols = min(len(frames), 6)
    rows = (len(frames) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.6 * rows), squeeze=False)
    goal = result.goal_mm if result.goal_mm is not None else np.zeros((0, 2))
    for k, ax in enumerate(axes.flat):
        ax.set_axis_off()
        if k >= len(frames):
            continue
        path, move = frames[k]
        for c in board.components:
            outline = np.asarray(shape_outline(c.shape))
            ax.fill(outline[:, 0], outline[:, 1], color="0.75")
        ax.plot(goal[:, 0], goal[:, 1], "g--", lw=1)
        ax.plot(path[:, 0], path[:, 1], "b-", lw=1.5)
        if move is not None:
            (px, py), (qx, qy) = move.pick_mm, move.place_mm
            ax.annotate("", (qx, qy), (px, py), arrowprops={"arrowstyle": "->", "color": "r"})
            for hx, hy in move.holds_mm:
                ax.plot(hx, hy, "ks", ms=4)
        ax.set_title(f"{k}: {move.label if move else 'final'}", fontsize=8)
        ax.set_xlim(-60, board.width_mm + 60)
        ax.set_ylim(-60, board.height_mm + 60)
        ax.set_aspect("equal")
    return _png(fig)
