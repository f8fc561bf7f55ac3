"""Closed-loop experiments on the physics simulator (the paper's protocol by default).

One experiment: a random 300-500 mm cable is dropped on the board and a goal is drawn (a
random cable of the same length, or a curated routing); then encode, plan, execute the next
action in the simulator, settle, and repeat until the current sequence matches the goal
(success) or ``max_actions`` actions were executed (failure).
"""

from __future__ import annotations

import math
import multiprocessing
import time
import traceback
from collections.abc import Callable, Collection
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
import numpy.typing as npt

from batch.plans import arm_limited, limit_holds
from data.board import BoardSpec, load_board
from data.errors import SimulationError
from data.sim import CableSim
from data.sim_curated import curated_goals
from data.sim_random import random_cable_state
from data.types import Encoding, Move, PlaceKey, Plan, RegionGraph
from routing.encode import encode_path
from routing.graph import build_graph
from routing.levenshtein import warm_up
from routing.lookahead import choose_move
from routing.moves import lay_step, next_paper_move
from routing.planner import plan
from routing.predict import (
    GeometricPredictor,
    PhysicsPredictor,
    Predictor,
    execute,
    oracle_predictor,
)
from routing.rules import RuleMemory, choose_rule_move

FloatArray = npt.NDArray[np.float64]

#: Cable lengths of the paper, mm.
LENGTH_RANGE_MM = (300.0, 500.0)


class GoalKind(StrEnum):
    """Where an experiment's goal comes from."""

    RANDOM = "random"
    CURATED = "curated"


class PlannerKind(StrEnum):
    """Which action to execute each iteration."""

    PAPER = "paper"  # the plan's first action, as the paper
    LAY = "lay"  # an end put in place, the other led along the goal path; no model
    LOOKAHEAD = "lookahead"  # cheapest predicted result, by a mis-set cable model
    LOOKAHEAD_ORACLE = "lookahead-oracle"  # the same, predicted by the world's own physics
    LOOKAHEAD_GEO = "lookahead-geo"  # cheapest predicted result, by the geometric rope model
    RULES = "rules"  # the lookahead's move kinds ranked by rules and memory; no model


class Perception(StrEnum):
    """How the current cable is observed."""

    STATE = "state"  # the simulator's state
    IMAGE = "image"  # a rendered photo through the detection pipeline


@dataclass(frozen=True)
class Experiment:
    """One experiment's set-up (picklable)."""

    index: int
    seed: int
    goal_kind: GoalKind
    curated: int | None = None  # index into the curated goals
    planner: PlannerKind = PlannerKind.PAPER
    perception: Perception = Perception.STATE
    max_actions: int = 30
    board: str = "nist-atb3"
    arms: int = 3  # one picks and places, the others hold the action's fixed points


def protocol(n: int, seed: int, goals: str, planner: PlannerKind,
             perception: Perception, *, max_actions: int = 30,
             arms: int = 3) -> list[Experiment]:
    """Return the experiments: with ``both``, 15% curated goals (30 of the paper's 200).

    Equal ``(n, seed, goals)`` give the same cables and goals whatever the planner.
    """
    n_curated = {"random": 0, "curated": n, "both": round(n * 30 / 200)}[goals]
    n_cur = len(curated_goals())
    out = []
    for k in range(n):
        kind = GoalKind.CURATED if k >= n - n_curated else GoalKind.RANDOM
        out.append(Experiment(k, seed, kind, (k % n_cur) if kind is GoalKind.CURATED else None,
                              planner, perception, max_actions, arms=arms))
    return out


class _Observer:
    """Turns the simulator's cable into an encoding, from its state or a rendered photo."""

    def __init__(self, board: BoardSpec, graph: RegionGraph, perception: Perception,
                 rng: np.random.Generator) -> None:
        self.board, self.graph, self.perception, self.rng = board, graph, perception, rng
        self.detector: Any = None
        if perception is Perception.IMAGE:
            from detection.pipeline import Detector

            self.detector = Detector(board)

    def observe(self, sim: CableSim) -> Encoding | str:
        path = sim.path_mm()
        if self.perception is Perception.STATE:
            return encode_path(self.graph, path)
        from data.synth import render_scene

        scene = render_scene(self.board, self.rng, path_mm=path, difficulty=0.3)
        det = self.detector.detect(scene.image)
        if not hasattr(det, "cable"):
            return f"perception failed: {det.reason.value}: {det.detail}"
        return encode_path(self.graph, det.cable.points_mm)


@dataclass
class Result:
    """One experiment's outcome: its row, one row per action, and (optionally) its frames.

    ``frames`` holds, per executed action, the cable before it ((N, 2) float64 board mm) and
    the move; then the final cable with no move. Empty unless ``keep_frames``.
    """

    row: dict[str, Any]
    steps: list[dict[str, Any]]
    goal_mm: FloatArray | None = None
    frames: list[tuple[FloatArray, Move | None]] = field(default_factory=list)


def run_experiment(exp: Experiment, keep_frames: bool = False) -> Result:
    """Run one experiment; never raises: a crash is the row's ``error``."""
    t_start = time.perf_counter()
    res = Result({"experiment": exp.index, "seed": exp.seed,
                  "goal_kind": exp.goal_kind.value, "planner": exp.planner.value,
                  "perception": exp.perception.value, "success": False, "actions": 0}, [])
    try:
        _run(exp, res, keep_frames)
    except Exception as err:  # one experiment's crash is its own error, the rest go on
        res.row.update(success=False, error=f"{type(err).__name__}: {err}",
                       traceback=traceback.format_exc(limit=6))
    res.row["wall_s"] = time.perf_counter() - t_start
    return res


def _setup(exp: Experiment, board: BoardSpec,
           rng: np.random.Generator) -> tuple[float, FloatArray, FloatArray, str | None]:
    """Return (length mm, goal path, start path, goal name): equal for every planner."""
    if exp.goal_kind is GoalKind.CURATED:
        if exp.curated is None:
            raise SimulationError(f"experiment {exp.index!r}: curated goal without an index")
        goal_def = curated_goals()[exp.curated]
        length = float(goal_def.length_mm)
        goal_path = np.asarray(goal_def.path_mm, dtype=np.float64)
        name: str | None = goal_def.name
    else:
        length = float(rng.uniform(*LENGTH_RANGE_MM))
        goal_path = random_cable_state(board, rng, length)
        name = None
    return length, goal_path, random_cable_state(board, rng, length), name


def _run(exp: Experiment, res: Result, keep_frames: bool) -> None:
    board = load_board(exp.board)
    graph = build_graph(board)
    warm_up()
    rng = np.random.default_rng([exp.seed, exp.index])
    length, goal_path, start, name = _setup(exp, board, rng)
    row = res.row
    row.update(goal_name=name, cable_length_mm=length)
    goal = encode_path(graph, goal_path)
    res.goal_mm = goal_path if keep_frames else None
    sim = CableSim(board, start, seed=exp.seed * 100_003 + exp.index)
    observer = _Observer(board, graph, exp.perception, rng)
    row["goal_sequence"] = _text(goal.sequence)
    routing_ms: list[float] = []
    routing_cpu_ms: list[float] = []  # the same steps' CPU time: no other process's share
    predictor: Predictor
    if exp.planner is PlannerKind.LOOKAHEAD_GEO:
        predictor = GeometricPredictor(board)
    elif exp.planner is PlannerKind.LOOKAHEAD_ORACLE:
        predictor = oracle_predictor(board)
    else:
        predictor = PhysicsPredictor(board)
    if exp.arms < 3:  # the model predicts the moves the arms can do
        predictor = arm_limited(predictor, exp.arms)
    failed: set[tuple[int, ...]] = set()
    # per sequence, the moves made from it that did not lower the cost (lookahead only)
    tabu: dict[tuple[int, ...], set[PlaceKey]] = {}
    actions, success = 0, False
    prev: tuple[int, ...] | None = None
    prev_cost = math.inf
    last: Move | None = None
    laying = True  # the lay planner lays once (after putting an end in place)
    memory = RuleMemory()  # the rules planner's record of what each move did
    while True:
        current = observer.observe(sim)
        if isinstance(current, str):
            row["error"] = current
            break
        if last is not None and current.sequence == prev:
            failed.add(last.key())  # it changed nothing: do not repeat it identically
        if res.steps:
            res.steps[-1]["after_sequence"] = _text(current.sequence)
            res.steps[-1]["changed"] = current.sequence != prev
        row.setdefault("start_sequence", _text(current.sequence))
        t, t_cpu = time.perf_counter_ns(), time.thread_time_ns()
        result = plan(graph, current, goal)
        if last is not None and prev is not None and result.cost >= prev_cost:
            tabu.setdefault(prev, set()).add(last.place_key())
        if last is not None and prev is not None:
            memory.record(prev, last, prev_cost, result.cost)
        laying = laying and (last is None or last.label != "lay")
        move, predicted, n_cand = _choose(exp.planner, graph, result, current, goal, failed,
                                          predictor, tabu.get(current.sequence, set()), laying,
                                          stuck=tabu.keys(), memory=memory)
        cpu_ns = time.thread_time_ns() - t_cpu  # the CPU interval inside the wall one
        routing_ms.append((time.perf_counter_ns() - t) / 1e6)
        routing_cpu_ms.append(cpu_ns / 1e6)
        if move is None:
            success = True
            break
        if actions >= exp.max_actions:
            break
        move = limit_holds(move, exp.arms)
        if keep_frames:
            res.frames.append((current.path_mm.copy(), move))
        rec = execute(sim, move)
        res.steps.append({
            "experiment": exp.index, "planner": exp.planner.value, "step": actions,
            "sequence": _text(current.sequence), "cost": result.cost, "edits": len(result.edits),
            "label": move.label, "edit": move.edit, "pick_x_mm": move.pick_mm[0],
            "pick_y_mm": move.pick_mm[1], "place_x_mm": move.place_mm[0],
            "place_y_mm": move.place_mm[1], "holds": len(move.holds_mm),
            "predicted_cost": predicted, "candidates": n_cand, "routing_ms": routing_ms[-1],
            "routing_cpu_ms": routing_cpu_ms[-1],
            "sim_ms": rec.wall_ms, "settled": rec.settled,
            "place_error_mm": rec.place_error_mm})
        prev, last, prev_cost = current.sequence, move, result.cost
        actions += 1
    if keep_frames:
        res.frames.append((sim.path_mm(), None))
    row.update(actions=actions, success=success, final_sequence=row.get("final_sequence"),
               routing_ms_mean=float(np.mean(routing_ms)) if routing_ms else None,
               routing_ms_p50=float(np.median(routing_ms)) if routing_ms else None,
               routing_ms_max=float(max(routing_ms)) if routing_ms else None,
               routing_ms_steps=" ".join(f"{v:.4f}" for v in routing_ms),
               routing_cpu_ms_steps=" ".join(f"{v:.4f}" for v in routing_cpu_ms),
               length_error=abs(sim.length_mm() - length) / length)
    if res.steps and "after_sequence" in res.steps[-1]:
        row["final_sequence"] = res.steps[-1]["after_sequence"]
    else:
        row["final_sequence"] = row.get("start_sequence")


def _choose(planner: PlannerKind, graph: RegionGraph, result: Plan, current: Encoding,
            goal: Encoding, failed: set[tuple[int, ...]], predictor: Predictor,
            tabu: set[PlaceKey],
            laying: bool, stuck: Collection[tuple[int, ...]] = (),
            memory: RuleMemory | None = None) -> tuple[Move | None, float | None, int]:
    """Return (move, predicted remaining cost, candidates scored) for the planner."""
    if result.done:
        return None, None, 0
    if planner is PlannerKind.PAPER:
        return next_paper_move(result, current, failed), None, 1
    if planner is PlannerKind.LAY:
        # the lay routine once: an end put in place, the other led along the goal path;
        # then the paper's moves
        move = lay_step(result, current, goal, tabu) if laying else None
        return (move or next_paper_move(result, current, failed)), None, 1
    if planner is PlannerKind.RULES:
        rule = choose_rule_move(graph, result, current, goal, failed, memory or RuleMemory())
        return (None, None, 0) if rule is None else (rule.move, None, rule.candidates)
    choice = choose_move(graph, result, current, goal, failed, predict=predictor, tabu=tabu,
                         stuck=stuck)
    if choice is None:
        return None, None, 0
    return choice.move, choice.predicted_cost, choice.candidates


def _text(seq: tuple[int, ...]) -> str:
    return " ".join(map(str, seq))


def run_all(experiments: list[Experiment], workers: int = 1, keep_frames: bool = False,
            progress: Callable[[Result, int, int], None] | None = None) -> list[Result]:
    """Run experiments, in a spawn process pool when ``workers > 1``; return them in order."""
    out: list[Result] = []
    total = len(experiments)
    if workers <= 1 or total <= 1:
        for e in experiments:
            out.append(run_experiment(e, keep_frames))
            if progress is not None:
                progress(out[-1], len(out), total)
        return out
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(run_experiment, e, keep_frames): e for e in experiments}
        for fut in as_completed(futures):
            e = futures[fut]
            try:
                r = fut.result()
            except Exception as err:  # a dead worker: that experiment's error
                r = Result({"experiment": e.index, "seed": e.seed,
                            "goal_kind": e.goal_kind.value, "planner": e.planner.value,
                            "perception": e.perception.value, "success": False,
                            "actions": 0, "error": f"{type(err).__name__}: {err}"}, [])
            out.append(r)
            if progress is not None:
                progress(r, len(out), total)
    order = {(e.planner.value, e.index): k for k, e in enumerate(experiments)}
    out.sort(key=lambda r: order[(r.row["planner"], r.row["experiment"])])
    return out
