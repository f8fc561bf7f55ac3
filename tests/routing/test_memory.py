"""The lookahead's memory of failed moves: a move with other holds is another move."""

from __future__ import annotations

import numpy as np

from data.sim import CableSim
from data.types import Move
from routing.encode import encode_path
from routing.lookahead import choose_move
from routing.planner import plan
from routing.predict import PhysicsPredictor
from tests.routing.states import curated_state, world_sequence

#: (x, y) mm: the cable on nist-atb3 for curated goal_11 (seen in the closed loop, seed 1,
#: experiment 190, before its tenth action), rounded to 0.1 mm. One edit is left: the goal
#: passes region 25 between 21 and 18 (x 320..340, y 295..315), where the cable goes
#: straight from 21 to 18.
_ONE_REGION_SHORT = np.array([
    (100.4, 229.3), (108.9, 224.0), (118.9, 222.9), (128.9, 223.3), (138.9, 224.5), (148.9, 225.9),
    (159.0, 226.9), (169.0, 226.7), (179.1, 226.2), (189.2, 226.2), (199.2, 226.3), (209.3, 226.9),
    (219.3, 228.1), (229.3, 228.5), (239.4, 228.4), (249.4, 227.9), (259.5, 227.1), (269.3, 224.9),
    (279.2, 223.1), (289.3, 223.4), (297.6, 229.1), (299.0, 239.1), (299.5, 249.2), (298.7, 259.2),
    (300.3, 269.1), (305.0, 278.0), (310.5, 286.4), (319.4, 291.2), (329.4, 290.7), (334.3, 299.4),
    (333.7, 309.4), (343.8, 309.4), (340.5, 299.9), (350.5, 300.9), (358.4, 307.0), (366.8, 312.6),
    (376.9, 312.7), (384.2, 305.8), (387.6, 296.4),
])


def test_a_move_with_a_hold_is_remembered_apart_from_the_one_without() -> None:
    free = Move((0.0, 0.0), (100.0, 50.0), ())
    held = Move((0.0, 0.0), (100.0, 50.0), ((20.0, 0.0),))
    assert free.place_key() != held.place_key()
    assert held.place_key() == Move((3.0, 0.0), (102.0, 51.0), ((25.0, 4.0),)).place_key()


def test_the_held_insert_is_tried_after_the_free_one_failed() -> None:
    # From this sequence the closed loop had tried the paper's insert without a hold (it pulled
    # the head end out of region 12 and did not insert 25) and a stretch move to the same
    # place. With both remembered by place alone, the held insert was skipped too and a lay
    # predicted to take the cost from 1 to 10 was the fallback (9 in the world). Remembered
    # with their holds, the held insert is offered: foreseen to change the sequence at no
    # cost, it is taken, and in the world it inserts 25.
    st = curated_state("goal_11", _ONE_REGION_SHORT)
    board, g, goal, cur, p = st.board, st.graph, st.goal, st.current, st.plan
    assert p.cost == 1.0
    place = (324.8, 317.7)
    failed = [Move((310.0, 277.4), place, (), "paper", "insert"),
              Move((320.4, 296.5), place, ((338.8, 300.9),), "stretch")]
    choice = choose_move(g, p, cur, goal, predict=PhysicsPredictor(board),
                         tabu={m.place_key() for m in failed})
    assert choice is not None
    m = choice.move
    assert (m.label, len(m.holds_mm)) == ("paper", 1)
    assert m.place_key() not in {f.place_key() for f in failed}
    sim = CableSim(board, _ONE_REGION_SHORT, seed=0)
    seq = world_sequence(sim, g, m)
    assert (21, 25, 18) in {seq[k:k + 3] for k in range(len(seq) - 2)}
    assert plan(g, encode_path(g, sim.path_mm()), goal).cost <= 1.0
