"""One frame through detection, encoding, planning and the per-frame outputs.

A :class:`FrameProcessor` is built once per worker process (board layout, decomposition, the
goal and the robot are loaded once and reused); :meth:`FrameProcessor.process` never raises
for a frame: every failure becomes the frame's report row.
"""

from __future__ import annotations

import re
import time
import traceback
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from batch.goal import GoalSpec, load_goal
from batch.inputs import Frame
from batch.overlay import draw_overlay
from batch.plans import action_text, lookahead_move, move_text
from batch.robot import RobotConfig, load_robot
from batch.sinks import (
    ACTIONS_SCHEMA,
    Row,
    action_row,
    move_row,
    sequence_text,
    write_atomic,
    write_table,
)
from batch.urscript import Rejection, generate_script
from data.board import BoardSpec
from data.errors import GoalError
from data.types import (
    Action,
    Encoding,
    Failure,
    FailureReason,
    FrameDetection,
    Move,
    Plan,
    RegionGraph,
    Sequence,
)
from detection.pipeline import Detector
from routing.encode import encode_path, validate_sequence
from routing.graph import build_graph
from routing.levenshtein import warm_up
from routing.planner import plan

#: The row key of a frame's traceback (not a report column: the run logs and drops it).
TRACEBACK_KEY = "_traceback"

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def frame_name(source: str, index: int, root: str, is_bag: bool) -> str:
    """Return a file-name-safe, unique, readable name for a frame.

    Image files are named by their path below ``root`` without suffix (``a/b.png`` ->
    ``a__b``); bag frames by the bag's name and the frame index (``run1_000042``).
    """
    try:
        rel = Path(source).resolve().relative_to(Path(root).resolve())
    except ValueError:
        rel = Path(Path(source).name)
    stem = "__".join([*rel.parent.parts, rel.stem if not is_bag else rel.name])
    stem = _SAFE.sub("_", stem).strip("_") or "frame"
    return f"{stem}_{index:06d}" if is_bag else stem


class RunPlanner(StrEnum):
    """Which planner writes a frame's actions."""

    PAPER = "paper"  # every action of the paper's plan (one per edit)
    LOOKAHEAD = "lookahead"  # the one next move predicted to leave the lowest cost


@dataclass(frozen=True)
class RunConfig:
    """What every worker needs to process frames (picklable)."""

    goal_file: str
    out_dir: str
    overlays: bool = False
    planner: RunPlanner = RunPlanner.PAPER


class FrameProcessor:
    """Process frames of one run; built once per worker process."""

    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        self.out = Path(cfg.out_dir)
        self.goal: GoalSpec = load_goal(cfg.goal_file)
        g = self.goal
        self.detector = self._new_detector()
        self.robot: RobotConfig | None = None
        if g.robot is not None:
            self.robot, _warnings = load_robot(g.robot)  # load_robot logs them
        self._goal_path = g.path_mm if g.path_mm is not None else (
            self._trace_goal_image(g.image) if g.image is not None else None)
        if cfg.planner is RunPlanner.LOOKAHEAD and self._goal_path is None:
            raise GoalError(f"{g.source}: $.goal: the lookahead planner lays the cable along "
                            "the goal's path: give path_mm or image, not a sequence")
        self._goal_cache: dict[int, tuple[RegionGraph, Sequence | Encoding]] = {}
        warm_up()  # compile or load the planner kernels before the first frame
        if g.board is not None:
            self.goal_for(build_graph(g.board))  # reject a bad goal before any frame

    def _new_detector(self) -> Detector:
        g = self.goal
        return Detector(g.board, size_mm=g.board_size_mm, color=g.color)

    def start_task(self) -> None:
        """Forget what detection cached from earlier frames (board pose, layout, colour).

        Called at the start of every task, so a frame's result depends only on the frames
        before it in its own task, never on how tasks were spread over the workers.
        """
        self.detector = self._new_detector()

    def _trace_goal_image(self, path: Path) -> np.ndarray:
        import cv2

        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise GoalError(f"{self.goal.source}: $.goal.image: cannot decode {str(path)!r}")
        det = self.detector.detect(img)
        if isinstance(det, Failure):
            raise GoalError(f"{self.goal.source}: $.goal.image: {str(path)!r}: "
                            f"{det.reason.value}: {det.detail}")
        assert det.cable.points_mm is not None
        return det.cable.points_mm

    def goal_for(self, graph: RegionGraph) -> Sequence | Encoding:
        """Return the goal on this board's graph (cached per graph)."""
        hit = self._goal_cache.get(id(graph))
        if hit is not None and hit[0] is graph:
            return hit[1]
        goal: Sequence | Encoding
        if self._goal_path is not None:
            goal = encode_path(graph, self._goal_path)
        else:
            assert self.goal.sequence is not None
            try:
                goal = validate_sequence(graph, self.goal.sequence)
            except ValueError as err:
                raise GoalError(f"{self.goal.source}: $.goal.sequence: {err}") from err
        if len(self._goal_cache) >= 8:  # "detect" boards differ per frame: keep a few
            self._goal_cache.pop(next(iter(self._goal_cache)))
        self._goal_cache[id(graph)] = (graph, goal)
        return goal

    def process(self, frame: Frame, name: str) -> tuple[Row, list[Row]]:
        """Return the frame's report row and action rows; write its per-frame files.

        A bug in a frame does not end the batch: the row gets status ``error`` and the
        traceback under ``TRACEBACK_KEY``, which the run logs (workers do not log).
        """
        t0 = time.perf_counter_ns()
        row: Row = {"source": frame.source, "frame": frame.index,
                    "timestamp_ns": frame.timestamp_ns, "name": name}
        try:
            actions = self._process(frame, name, row)
        except Exception as err:
            row.update(status=FailureReason.ERROR.value, error=f"{type(err).__name__}: {err}")
            row[TRACEBACK_KEY] = traceback.format_exc()
            actions = []
        row["total_ms"] = (time.perf_counter_ns() - t0) / 1e6
        return row, actions

    def _process(self, frame: Frame, name: str, row: Row) -> list[Row]:
        if not frame.ok or frame.image is None:
            row.update(status=FailureReason.DECODE_ERROR.value, error=frame.error)
            return []
        t = time.perf_counter_ns()
        det = self.detector.detect(frame.image)
        row["detect_ms"] = (time.perf_counter_ns() - t) / 1e6
        if isinstance(det, Failure):
            row.update(status=det.reason.value, error=det.detail)
            return []
        assert det.cable.points_mm is not None
        row.update(cable_length_mm=det.cable.length_mm, confidence=det.cable.confidence)

        t = time.perf_counter_ns()
        graph = build_graph(det.layout.board)
        current = encode_path(graph, det.cable.points_mm)
        goal = self.goal_for(graph)
        row["encode_ms"] = (time.perf_counter_ns() - t) / 1e6

        t = time.perf_counter_ns()
        result = plan(graph, current, goal, bidirectional=self.goal.bidirectional)
        move = self._lookahead(graph, result, current, goal, det.layout.board)
        row["plan_ms"] = (time.perf_counter_ns() - t) / 1e6
        row.update(
            current_sequence=sequence_text(result.current),
            goal_sequence=sequence_text(result.goal), cost=result.cost,
            n_actions=len(result.actions), done=result.done, reversed=result.reversed,
            next_action=(action_text(result, result.actions[0]) if result.actions else None),
            planner=self.cfg.planner.value, status="ok", error=None)
        todo: list[Action | Move] = list(result.actions)
        if move is not None:
            todo = [move[0]]
            row.update(n_actions=1, next_action=move_text(move[0]), predicted_cost=move[1])
            actions = [move_row(frame.source, frame.index, 0, move[0], move[1],
                                det.layout.pose)]
        else:
            actions = [action_row(frame.source, frame.index, a, det.layout.pose)
                       for a in result.actions]
        write_table(actions, ACTIONS_SCHEMA, self.out / "actions" / f"{name}.csv",
                    self.out / "actions" / f"{name}.parquet")
        if self.robot is not None and todo:
            script = generate_script(todo, self.robot)
            if isinstance(script, Rejection):
                row.update(status=FailureReason.UNREACHABLE.value, error=script.detail)
            else:
                write_atomic(self.out / "urscript" / f"{name}.script", script.text)
        if self.cfg.overlays:
            self._overlay(frame, det, graph, goal, result, name,
                          None if move is None else move[0])
        return actions

    def _lookahead(self, graph: RegionGraph, result: Plan, current: Encoding,
                   goal: Sequence | Encoding, board: BoardSpec) -> tuple[Move, float] | None:
        """Return the lookahead's next move for one arm and its predicted cost, or None
        (the paper planner, or nothing left to do)."""
        if self.cfg.planner is not RunPlanner.LOOKAHEAD:
            return None
        assert isinstance(goal, Encoding)  # checked in __init__: the goal has a path
        return lookahead_move(graph, result, current, goal, board,
                              bidirectional=self.goal.bidirectional)

    def _overlay(self, frame: Frame, det: FrameDetection, graph: RegionGraph,
                 goal: Any, result: Any, name: str, move: Move | None) -> None:
        import cv2

        assert frame.image is not None
        goal_mm = goal.path_mm if isinstance(goal, Encoding) else None
        img = draw_overlay(frame.image, det, graph, result, goal_mm, move)
        ok, buf = cv2.imencode(".png", img)
        if ok:
            write_atomic(self.out / "overlays" / f"{name}.png", buf.tobytes())
