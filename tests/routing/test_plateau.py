"""The lookahead on a plateau: what it does when no move is predicted to lower the cost."""

from __future__ import annotations

import numpy as np

from data.board import load_board
from data.sim import CableSim
from data.sim_curated import curated_goals
from data.types import Encoding, Move, RegionGraph
from routing.encode import encode_path
from routing.graph import build_graph
from routing.lookahead import choose_move
from routing.moves import next_paper_move
from routing.planner import plan
from routing.predict import PhysicsPredictor

#: (x, y) mm: a cable on nist-atb3 one tunnel short of curated goal_17 at its tail (seen in
#: the closed loop, seed 0, experiment 196, before its fifth action), rounded to 0.1 mm.
_SHORT_OF_THE_CLIP = np.array([
    (160.6, 390.1), (164.1, 380.8), (162.1, 371.0), (158.8, 361.5), (157.7, 351.6),
    (158.8, 341.6), (160.9, 331.8), (161.9, 321.9), (162.0, 311.9), (161.2, 301.9),
    (165.0, 292.7), (173.2, 286.9), (183.1, 285.5), (175.5, 292.0), (185.5, 293.1),
    (195.4, 292.6), (205.0, 289.7), (210.6, 279.8), (207.9, 269.1), (201.7, 262.0),
    (207.6, 253.9), (217.4, 252.2), (225.9, 246.8), (233.5, 240.4), (243.5, 239.2),
    (253.4, 240.0), (263.4, 239.3), (272.7, 235.6), (282.2, 232.4), (291.3, 228.2),
    (300.4, 224.1), (310.3, 225.6), (316.4, 233.5), (319.1, 243.1), (323.5, 252.1),
    (320.0, 261.5), (318.7, 271.5), (317.8, 281.4), (317.1, 291.4), (315.2, 301.2),
    (313.8, 311.1), (305.0, 315.9), (295.1, 314.8),
])


def _goal(name: str, g: RegionGraph) -> Encoding:
    """Return the curated goal ``name`` encoded on ``g``."""
    path = next(c.path_mm for c in curated_goals() if c.name == name)
    return encode_path(g, np.asarray(path, dtype=np.float64))


def test_on_a_plateau_a_move_that_changes_nothing_is_not_the_fallback() -> None:
    # No candidate is predicted to lower the cost 13. The paper's move (held at both matched
    # neighbours) is predicted to leave the sequence as it is, and in the world it does:
    # the old fallback spent actions on it. A move predicted to change the sequence at no
    # predicted cost is taken instead, and in the world it changes it, no worse.
    board = load_board("nist-atb3")
    g = build_graph(board)
    goal = _goal("goal_17", g)
    cur = encode_path(g, _SHORT_OF_THE_CLIP)
    p = plan(g, cur, goal)
    assert p.cost == 13.0

    def world(m: Move | None) -> tuple[tuple[int, ...], float]:
        """Return the sequence and plan cost after ``m`` in the world's physics."""
        assert m is not None
        sim = CableSim(board, _SHORT_OF_THE_CLIP, seed=0)
        sim.pick_place(m.pick_mm, m.place_mm, fixed_mm=list(m.holds_mm), via_mm=list(m.via_mm))
        enc = encode_path(g, sim.path_mm())
        return enc.sequence, plan(g, enc, goal).cost

    paper = next_paper_move(p, cur)
    assert world(paper) == (cur.sequence, 13.0)  # the paper's move changes nothing
    choice = choose_move(g, p, cur, goal, predict=PhysicsPredictor(board))
    assert choice is not None
    assert choice.predicted_cost == 13.0  # nothing is predicted to help
    assert choice.move != paper
    seq, cost = world(choice.move)
    assert seq != cur.sequence
    assert cost <= p.cost

