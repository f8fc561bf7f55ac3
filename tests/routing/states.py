"""States of the closed loop on nist-atb3 for the lookahead's tests: a curated goal, a cable."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from data.board import BoardSpec, load_board
from data.sim import CableSim
from data.sim_curated import curated_goals
from data.types import Encoding, Move, Plan, RegionGraph
from routing.encode import encode_path
from routing.graph import build_graph
from routing.planner import plan
from routing.predict import execute

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class State:
    """The board, its graph, the goal, the cable's encoding and the plan between them."""

    board: BoardSpec
    graph: RegionGraph
    goal: Encoding
    current: Encoding
    plan: Plan


def curated_state(goal_name: str, cable_mm: FloatArray) -> State:
    """Return the state of a cable ((N, 2) board mm) against the curated goal ``goal_name``."""
    board = load_board("nist-atb3")
    g = build_graph(board)
    path = next(c.path_mm for c in curated_goals() if c.name == goal_name)
    goal = encode_path(g, np.asarray(path, dtype=np.float64))
    cur = encode_path(g, cable_mm)
    return State(board, g, goal, cur, plan(g, cur, goal))


def world_sequence(sim: CableSim, graph: RegionGraph, move: Move) -> tuple[int, ...]:
    """Return the sequence after ``move`` in ``sim`` (the world's physics, in place)."""
    execute(sim, move)
    return encode_path(graph, sim.path_mm()).sequence
