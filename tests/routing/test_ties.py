"""The lookahead's ties: a clean move over a drag across a component, a new state over an old."""

from __future__ import annotations

import numpy as np

from data.board import load_board
from data.sim import CableSim
from data.types import Move
from routing.encode import encode_path
from routing.lookahead import choose_move, drags_across
from routing.planner import plan
from routing.predict import PhysicsPredictor, execute
from tests.routing.states import curated_state, world_sequence

#: (x, y) mm: the cable on nist-atb3 for curated goal_10 (the closed loop, seed 1, experiment
#: 189, before its seventh action), rounded to 0.1 mm: head to tail `26 23 21 34 33 17 20 24
#: 26`, through bridge B01 (x 165..215, y 280..300) as the goal, the tail in region 26 where
#: the goal has `15 9 8`.
_TAIL_ASTRAY = np.array([
    (255.9, 352.2), (258.2, 342.4), (261.0, 332.7), (262.4, 322.8), (256.7, 314.5), (246.6, 314.1),
    (236.6, 314.5), (226.5, 313.6), (218.4, 307.6), (217.2, 297.6), (208.7, 292.1), (198.7, 290.5),
    (189.0, 293.4), (179.2, 295.9), (170.2, 291.1), (160.2, 289.8), (156.2, 280.5), (158.7, 270.7),
    (148.8, 272.6), (147.5, 282.6), (148.7, 292.6), (156.0, 299.4), (165.2, 303.5), (175.3, 303.7),
    (177.7, 313.4), (171.6, 305.5), (161.5, 305.3), (155.8, 313.6), (152.7, 304.0), (161.8, 299.7),
    (168.0, 291.8), (159.0, 287.3), (162.0, 296.9), (153.7, 302.6), (144.9, 307.5), (136.2, 312.5),
    (127.5, 317.5), (119.0, 323.0), (112.7, 330.8), (115.1, 340.6), (124.1, 345.0),
])

#: The cable for curated goal_11 (seed 1, experiment 190, before its seventh action): the
#: paper's insert of region 25 from `12 11 15 13 7 31 32 21 18 10 -1` had pulled the head end
#: out of region 12, leaving `11 15 13 7 31 32 21 18 10 -1` (two edits: 12 and 25).
_END_PULLED_OUT = np.array([
    (142.8, 221.1), (152.3, 217.8), (161.5, 213.6), (171.5, 213.2), (179.4, 219.4), (185.6, 227.4),
    (191.9, 235.1), (201.2, 238.9), (209.0, 232.6), (210.9, 222.7), (220.5, 219.6), (228.5, 225.7),
    (235.5, 232.9), (245.6, 233.0), (253.1, 226.3), (263.2, 227.0), (273.0, 229.1), (283.0, 229.6),
    (292.6, 226.6), (302.5, 228.6), (302.0, 238.6), (302.0, 248.7), (302.4, 258.7), (301.8, 268.7),
    (301.3, 278.8), (305.4, 288.0), (308.4, 297.5), (307.6, 307.6), (316.3, 303.0), (322.0, 294.8),
    (331.8, 296.8), (335.0, 306.3), (340.8, 298.1), (350.5, 301.0), (358.4, 307.0), (366.8, 312.5),
    (376.9, 312.7), (384.2, 305.8), (387.6, 296.4),
])


def test_a_straight_drag_across_a_component_is_recognised() -> None:
    board = load_board("nist-atb3")
    # B01 spans x 165..215, y 280..300: a line clipping its lower left corner crosses it
    assert drags_across(board, Move((124.1, 345.0), (240.0, 170.0), ()))
    assert not drags_across(board, Move((124.1, 345.0), (120.0, 170.0), ()))
    # a carry through via points was laid out along the goal (or a tunnel's axis)
    assert not drags_across(board, Move((124.1, 345.0), (240.0, 170.0), (), "lay", "multi",
                                        ((150.0, 250.0),)))


def test_a_clean_finish_wins_over_a_drag_across_the_bridge() -> None:
    # The model predicts the goal both for the end drag (its straight line clips B01's corner)
    # and for the lay along the goal path. The drag was taken first; in the world its trailing
    # cable caught on the bridge and pulled the cable out of it (cost 3 -> 18). The lay is
    # now preferred, and it finishes in the world.
    st = curated_state("goal_10", _TAIL_ASTRAY)
    board, g, goal, cur, p = st.board, st.graph, st.goal, st.current, st.plan
    assert p.cost == 3.0
    choice = choose_move(g, p, cur, goal, predict=PhysicsPredictor(board))
    assert choice is not None
    m = choice.move
    assert choice.predicted_cost == 0.0
    assert not drags_across(board, m)
    sim = CableSim(board, _TAIL_ASTRAY, seed=0)
    execute(sim, m)
    assert plan(g, encode_path(g, sim.path_mm()), goal).cost == 0.0


def test_a_move_back_to_a_stuck_state_loses_the_tie() -> None:
    # Putting the head end back into region 12 and inserting 25 are both predicted to leave
    # one edit. The first leads back to the sequence from which the insert had failed (and
    # did again, twice, in the closed loop); the second to a new one, from which the end's
    # move finishes.
    st = curated_state("goal_11", _END_PULLED_OUT)
    board, g, goal, cur, p = st.board, st.graph, st.goal, st.current, st.plan
    assert p.cost == 2.0
    stuck = (12, 11, 15, 13, 7, 31, 32, 21, 18, 10, -1)
    pred = PhysicsPredictor(board)
    naive = choose_move(g, p, cur, goal, predict=pred)
    assert naive is not None
    choice = choose_move(g, p, cur, goal, predict=pred, stuck={stuck})
    assert choice is not None
    assert naive.move.key() != choice.move.key()
    assert choice.predicted_cost == 1.0
    seq = world_sequence(CableSim(board, _END_PULLED_OUT, seed=0), g, choice.move)
    assert seq not in (stuck, stuck[::-1])
    assert (21, 25, 18) in {seq[k:k + 3] for k in range(len(seq) - 2)}
