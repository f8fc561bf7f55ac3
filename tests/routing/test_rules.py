"""The model-free rules planner on real simulated states: lays, unthreads, threads, memory."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import shapely

from data.board import load_board, shape_geometry
from data.sim import CableSim
from data.sim_random import random_cable_state
from data.types import Encoding, Move
from routing.encode import encode_path
from routing.graph import build_graph
from routing.moves import lay_moves as plain_lays
from routing.moves import matched_goal_path, thread_move
from routing.planner import plan
from routing.predict import execute
from routing.rule_moves import (
    lay_moves,
    loops,
    relay_moves,
    thread_on,
    unthread_moves,
    unwrap_moves,
)
from routing.rules import RuleMemory, choose_rule_move
from tests.routing.states import curated_state
from tests.routing.test_thread import _FAR_FROM_THE_CLIP

FloatArray = npt.NDArray[np.float64]

BOARD = load_board("nist-atb3")
GRAPH = build_graph(BOARD)


def _experiment(seed: int, k: int) -> tuple[Encoding, CableSim]:
    """Return the goal and the world of ``batch simulate``'s random experiment ``k``."""
    rng = np.random.default_rng([seed, k])  # as batch.simulate._setup draws them
    length = float(rng.uniform(300.0, 500.0))
    goal = random_cable_state(BOARD, rng, length)
    start = random_cable_state(BOARD, rng, length)
    return encode_path(GRAPH, goal), CableSim(BOARD, start, seed=seed * 100_003 + k)


def _step(sim: CableSim, goal: Encoding, memory: RuleMemory) -> tuple[Move, float, float]:
    """Choose and execute the rules' move; record it; return it with the cost before, after."""
    cur = encode_path(GRAPH, sim.path_mm())
    p = plan(GRAPH, cur, goal)
    choice = choose_rule_move(GRAPH, p, cur, goal, (), memory)
    assert choice is not None
    execute(sim, choice.move)
    after = plan(GRAPH, encode_path(GRAPH, sim.path_mm()), goal).cost
    memory.record(cur.sequence, choice.move, p.cost, after)
    return choice.move, p.cost, after


def test_a_dropped_cable_is_laid_along_the_goal_in_one_action() -> None:
    # seed 0, experiment 0 of the protocol: 8 edits away; one lay reaches the goal
    goal, sim = _experiment(0, 0)
    move, before, after = _step(sim, goal, RuleMemory())
    assert move.label == "lay"
    assert not move.holds_mm
    assert (before, after) == (8.0, 0.0)
    cur = encode_path(GRAPH, sim.path_mm())
    assert choose_rule_move(GRAPH, plan(GRAPH, cur, goal), cur, goal) is None


def test_a_cable_through_a_tunnel_the_goal_misses_is_pulled_out() -> None:
    # seed 0, experiment 54: the lay takes the cable through bridge B01 (34 33), which the
    # goal does not pass; a lay cannot undo it (the stretch under a tunnel is not lifted,
    # the next lays looped round it for 29 actions), an unthread does
    goal, sim = _experiment(0, 54)
    memory = RuleMemory()
    _step(sim, goal, memory)
    cur = encode_path(GRAPH, sim.path_mm())
    assert (34, 33) in zip(cur.sequence, cur.sequence[1:], strict=False)
    assert [m.label for m in unthread_moves(GRAPH, cur, goal)] == ["unthread"]
    move, before, after = _step(sim, goal, memory)
    assert move.label == "unthread"
    seq = encode_path(GRAPH, sim.path_mm()).sequence
    assert not {33, 34} & set(seq)
    assert after < before


def test_a_move_that_did_not_help_is_not_made_again_from_that_sequence() -> None:
    goal, sim = _experiment(0, 0)
    cur = encode_path(GRAPH, sim.path_mm())
    p = plan(GRAPH, cur, goal)
    memory = RuleMemory()
    first = choose_rule_move(GRAPH, p, cur, goal, (), memory)
    assert first is not None
    memory.record(cur.sequence, first.move, p.cost, p.cost)  # as if it had not helped
    again = choose_rule_move(GRAPH, p, cur, goal, (), memory)
    assert again is not None
    assert again.candidates > 1
    assert memory.failed(cur.sequence, first.move)
    assert not memory.failed(cur.sequence, again.move)
    # the same move with the cable a few mm off is still the same move
    moved = Move((first.move.pick_mm[0] + 3.0, first.move.pick_mm[1]), first.move.place_mm,
                 first.move.holds_mm, first.move.label, first.move.edit, first.move.via_mm)
    assert memory.failed(cur.sequence, moved)
    assert memory.kind_failures["lay"] == 1


def test_a_thread_is_led_on_along_the_goal_to_its_end_and_threads_the_clip() -> None:
    # curated goal_28 through clip C03 (x 300, y 230..270), the cable far from it: the
    # 140 mm lead, then on along the goal path to the goal's end
    st = curated_state("goal_28", _FAR_FROM_THE_CLIP)
    g, goal, cur, p = st.graph, st.goal, st.current, st.plan
    memory = RuleMemory()
    choice = choose_rule_move(g, p, cur, goal, (), memory)
    assert choice is not None
    move = choice.move
    plain = thread_move(g, p, cur, 140.0)
    assert plain is not None
    assert move.label == "thread"
    assert move == thread_on(g, p, goal, plain)
    assert move.via_mm[0] == plain.via_mm[0]  # the lead point 140 mm before the mouth
    gpath, _ = matched_goal_path(p, goal)
    assert min(math.dist(move.place_mm, tuple(e)) for e in (gpath[0], gpath[-1])) < 6.0
    sim = CableSim(st.board, _FAR_FROM_THE_CLIP, seed=0)
    execute(sim, move)
    enc = encode_path(g, sim.path_mm())
    clip = (g.n_regions + 4, g.n_regions + 5)
    assert clip in zip(enc.sequence, enc.sequence[1:], strict=False)
    assert plan(g, enc, goal).cost <= 2.0  # 25 before; the plain 140 mm thread leaves <= 8
    # once through, a relay holds the cable inside the clip and ends on the goal path
    relays = relay_moves(g, plan(g, enc, goal), enc, goal)
    assert relays
    c03 = shape_geometry(next(c for c in st.board.components if c.id == "C03").shape)
    for r in relays:
        assert c03.contains(shapely.Point(r.holds_mm[0]))
        assert shapely.LineString(gpath).distance(shapely.Point(r.place_mm)) < 1.0


def test_the_cached_lays_are_the_lay_moves() -> None:
    for k in (0, 54, 7):
        goal, sim = _experiment(0, k)
        cur = encode_path(GRAPH, sim.path_mm())
        for p in (plan(GRAPH, cur, goal), plan(GRAPH, cur, goal, bidirectional=False)):
            assert [m.key() for m in lay_moves(p, cur, goal)] == \
                [m.key() for m in plain_lays(p, cur, goal)]


#: (x, y) mm: the cable of seed 0's curated experiment 171 (goal_22) before its third action,
#: rounded to 0.1 mm: threaded through C02 (30 29) after an unthread from C03, its head
#: loops round a component (``15 13 8 9 15``) where the goal does not.
_LOOPED = np.array([
    (267.6, 262.1), (257.8, 259.9), (249.5, 254.2), (246.5, 244.6), (245.9, 234.6),
    (244.8, 224.7), (244.1, 214.6), (239.2, 205.9), (229.2, 206.3), (220.7, 211.7),
    (212.3, 217.2), (203.4, 221.9), (194.3, 226.2), (185.1, 230.3), (176.0, 234.4),
    (167.8, 240.2), (159.4, 245.7), (149.6, 247.9), (139.6, 249.1), (129.9, 251.6),
    (120.2, 254.4), (110.8, 257.9), (101.9, 262.6), (93.1, 267.5), (84.3, 272.3),
    (77.0, 279.3), (81.9, 288.0), (88.9, 295.2), (95.9, 302.5), (102.3, 310.2), (108.0, 318.5),
    (113.5, 327.0), (119.2, 335.3), (125.4, 343.2), (132.7, 350.1), (140.6, 356.3),
    (149.0, 361.7), (157.8, 366.7), (166.0, 372.4), (172.5, 380.1), (176.5, 389.3),
])


def test_a_cable_looped_round_a_component_is_pulled_off_it() -> None:
    st = curated_state("goal_22", _LOOPED)
    g, goal, cur, p = st.graph, st.goal, st.current, st.plan
    assert loops(g, cur.sequence) == [(0, 4)]
    choice = choose_rule_move(g, p, cur, goal)
    assert choice is not None
    assert choice.move.label == "unwrap"  # a goal through a tunnel: unwrap before the rest
    assert choice.move == unwrap_moves(g, cur, goal)[0]
    sim = CableSim(st.board, _LOOPED, seed=0)
    execute(sim, choice.move)
    enc = encode_path(g, sim.path_mm())
    assert loops(g, enc.sequence) == []
    assert (30, 29) in zip(enc.sequence, enc.sequence[1:], strict=False)  # still threaded
    assert plan(g, enc, goal).cost < p.cost
