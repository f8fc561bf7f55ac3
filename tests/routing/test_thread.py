"""The lookahead's thread moves: a long lead along the tunnel's axis threads a far clip."""

from __future__ import annotations

import numpy as np

from data.sim import CableSim
from data.types import Move
from routing.encode import encode_path
from routing.lookahead import choose_move
from routing.moves import thread_move
from routing.planner import plan
from routing.predict import PhysicsPredictor, execute
from tests.routing.states import curated_state

#: (x, y) mm: a cable dropped on nist-atb3 for curated goal_28 (seen in the closed loop, seed
#: 1, experiment 177, before its first action), rounded to 0.1 mm. The goal runs through
#: clip C03 (x 300, y 230..270), entered by its bottom mouth; the thread move leads the
#: cable's far end (at x 8, y 415) there.
_FAR_FROM_THE_CLIP = np.array([
    (281.4, 192.0), (277.2, 201.2), (272.9, 210.4), (269.5, 219.9), (265.7, 229.3), (261.0, 238.2),
    (256.2, 247.1), (250.2, 255.3), (244.0, 263.2), (238.1, 271.4), (232.3, 279.7), (226.2, 287.7),
    (220.0, 295.8), (214.0, 303.9), (207.7, 311.8), (200.8, 319.2), (194.2, 326.9), (187.2, 334.2),
    (179.4, 340.5), (171.6, 347.0), (164.0, 353.7), (156.9, 360.8), (150.0, 368.2), (142.2, 374.6),
    (133.8, 380.3), (124.6, 384.6), (115.5, 388.9), (105.9, 392.2), (96.4, 395.7), (87.2, 399.7),
    (77.9, 403.7), (68.1, 406.3), (58.1, 407.8), (48.2, 409.7), (38.3, 411.6), (28.5, 414.3),
    (18.5, 416.0), (8.5, 415.5),
])


def test_a_long_lead_threads_a_clip_the_cable_is_far_from() -> None:
    # Led 15, 50 or 80 mm along the axis the cable's tail meets the clip's wall (the world
    # leaves it at cost 27-30 and no thread is predicted to help: a lay is chosen, 25 -> 21);
    # led from 140 mm the end draws the cable onto the axis and it threads (25 -> 4 in the
    # world, as predicted).
    st = curated_state("goal_28", _FAR_FROM_THE_CLIP)
    board, g, goal, cur, p = st.board, st.graph, st.goal, st.current, st.plan
    assert p.cost == 25.0
    clip = (g.n_regions + 4, g.n_regions + 5)  # C03's two entrances, bottom then top
    assert g.tunnel(clip[0]).component_id == "C03"

    def world(m: Move) -> tuple[tuple[int, ...], float]:
        """Return the sequence and plan cost after ``m`` in the world's physics."""
        sim = CableSim(board, _FAR_FROM_THE_CLIP, seed=0)
        execute(sim, m)
        enc = encode_path(g, sim.path_mm())
        return enc.sequence, plan(g, enc, goal).cost

    for lead in (15.0, 50.0, 80.0):  # the shorter leads do not thread it in the world
        m = thread_move(g, p, cur, lead)
        assert m is not None
        assert world(m)[1] > p.cost
    choice = choose_move(g, p, cur, goal, predict=PhysicsPredictor(board))
    assert choice is not None
    assert choice.move.label == "thread"
    seq, cost = world(choice.move)
    assert cost <= 8.0
    assert any(seq[k:k + 2] == clip for k in range(len(seq) - 1))
