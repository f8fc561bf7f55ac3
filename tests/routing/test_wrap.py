"""The lookahead's threads are judged by the side the rest of the cable passes."""

from __future__ import annotations

import numpy as np

from data.sim import CableSim
from routing.encode import encode_path
from routing.lookahead import choose_move
from routing.moves import thread_move
from routing.planner import plan
from routing.predict import PhysicsPredictor
from routing.wrap import wrapped_tunnels
from tests.routing.states import curated_state, world_sequence

#: (x, y) mm: a cable dropped on nist-atb3 for curated goal_12 (seen in the closed loop, seed
#: 1, experiment 191, before its first action), rounded to 0.1 mm. The goal runs through clip
#: C01 (x 176..214, y 125..135) from the left; the cable's middle lies past the clip's right
#: end and its tail below the board's bottom edge, near the goal's tail end.
_PAST_THE_CLIP = np.array([
    (9.3, 408.6), (14.1, 399.9), (19.7, 391.7), (26.6, 384.5), (33.9, 377.8), (41.0, 370.9),
    (47.5, 363.3), (54.2, 356.0), (61.4, 349.2), (68.6, 342.3), (76.5, 336.3), (85.1, 331.2),
    (94.0, 326.8), (103.4, 323.7), (112.8, 320.6), (122.1, 316.9), (130.9, 312.3), (139.2, 306.9),
    (146.2, 299.8), (150.9, 291.1), (155.0, 282.0), (159.6, 273.2), (164.5, 264.6), (168.1, 255.3),
    (171.1, 245.8), (174.4, 236.5), (178.5, 227.4), (182.4, 218.3), (185.8, 209.0), (190.4, 200.1),
    (194.2, 190.9), (198.0, 181.8), (202.6, 173.0), (206.7, 163.9), (210.0, 154.5), (213.9, 145.4),
    (217.7, 136.2), (222.4, 127.5), (227.0, 118.7), (231.7, 109.9), (236.1, 101.0), (241.3, 92.5),
    (246.0, 83.8), (250.1, 74.7), (253.8, 65.5), (256.7, 56.0), (259.5, 46.5), (261.9, 36.8),
    (265.0, 27.4),
])


def test_a_thread_that_wraps_the_clip_waits_for_a_lay() -> None:
    # Threaded at once, the tail goes in by the clip's left mouth with the cable's middle
    # still past its right end: the cable comes round the clip and under its wall into the
    # mouth (cost 30 -> 11, the best predicted), a trap no move undid for ten actions in the
    # closed loop. Laid first, the cable lies on the goal's side and the thread then taken
    # runs through the clip from there.
    st = curated_state("goal_12", _PAST_THE_CLIP)
    board, g, goal, cur, p = st.board, st.graph, st.goal, st.current, st.plan
    assert p.cost == 30.0
    clip = (g.n_regions, g.n_regions + 1)  # C01's entrances, left then right
    assert g.tunnel(clip[0]).component_id == "C01"
    sim = CableSim(board, _PAST_THE_CLIP, seed=0)
    thread = thread_move(g, p, cur, 140.0)
    assert thread is not None
    wrapped = world_sequence(CableSim(board, _PAST_THE_CLIP, seed=0), g, thread)
    assert wrapped == (24, 20, 17, 15, 9, 8, 4, 6, 27, 28, 8)
    assert wrapped_tunnels(g, wrapped, goal.sequence) == 1

    model = PhysicsPredictor(board)
    choice = choose_move(g, p, cur, goal, predict=model)
    assert choice is not None
    assert choice.move.label != "thread"
    world_sequence(sim, g, choice.move)
    cur2 = encode_path(g, sim.path_mm())
    second = choose_move(g, plan(g, cur2, goal), cur2, goal, predict=model)
    assert second is not None
    assert second.move.label == "thread"
    seq = world_sequence(sim, g, second.move)
    assert any(seq[k:k + 2] == clip for k in range(len(seq) - 1))
    assert wrapped_tunnels(g, seq, goal.sequence) == 0



def test_doctests() -> None:
    import doctest

    import routing.wrap

    res = doctest.testmod(routing.wrap)
    assert res.attempted > 0
    assert res.failed == 0
