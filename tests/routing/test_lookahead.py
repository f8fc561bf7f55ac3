"""The improved planner: moves from plans, geometric prediction, the lookahead choice."""

from __future__ import annotations

import math

import numpy as np

from data.board import board_from_dict
from data.sim import CableSim
from data.types import Encoding, Move, PlaceKey, RegionGraph
from routing.encode import encode_path
from routing.graph import build_graph
from routing.lookahead import choose_move, shape_distance
from routing.moves import (
    THREAD_LEADS_MM,
    anchored,
    arc_position,
    correspondence_moves,
    finish_moves,
    lay_moves,
    lay_step,
    multi_moves,
    next_paper_move,
    paper_moves,
    reachable_holds,
    thread_move,
    tunnel_anchors,
)
from routing.planner import plan
from routing.predict import (
    GeometricPredictor,
    PhysicsPredictor,
    arc_lengths,
    oracle_predictor,
    predict_path,
    resample_path,
)


def _graph(*centres_y: float) -> RegionGraph:
    pegs = [{"id": f"P{k}", "kind": "peg",
             "shape": {"circle": {"center": [100, y], "radius": 8}}}
            for k, y in enumerate(centres_y or (100.0,))]
    return build_graph(board_from_dict({"name": "t", "width_mm": 200, "height_mm": 200,
                                        "components": pegs}))


def _line(y: float, x0: float = 20.0, x1: float = 180.0, n: int = 33) -> np.ndarray:
    return np.stack([np.linspace(x0, x1, n), np.full(n, y)], axis=1)


def test_predict_keeps_segment_lengths_and_holds() -> None:
    path = _line(60.0)
    path[1::2, 1] += 10.0  # a zigzag: enough slack between the holds to reach the place
    move = Move((100.0, 60.0), (100.0, 140.0), ((40.0, 60.0), (160.0, 60.0)))
    assert reachable_holds(path, move.pick_mm, move.place_mm, move.holds_mm) == move.holds_mm
    out = predict_path(path, move)
    seg0 = np.hypot(*np.diff(path, axis=0).T)
    seg1 = np.hypot(*np.diff(out, axis=0).T)
    assert (seg1 <= seg0 + 1e-6).all()  # inextensible (up to the FABRIK tolerance)
    assert np.allclose(out[16], (100.0, 140.0))
    assert np.allclose(out[4], path[4])
    assert np.allclose(out[28], path[28])
    assert np.allclose(out[:4], path[:4])  # beyond the holds nothing moves


def test_predict_drags_a_free_end() -> None:
    path = _line(60.0)
    out = predict_path(path, Move((180.0, 60.0), (180.0, 160.0), ()))
    assert np.allclose(out[-1], (180.0, 160.0))
    seg = np.hypot(*np.diff(out, axis=0).T)
    assert seg.max() <= 5.0 + 1e-6


def test_arc_position_and_reach() -> None:
    path = _line(60.0)
    assert math.isclose(arc_position(path, (50.0, 70.0)), 30.0, abs_tol=1e-9)
    # 20 mm of cable between hold and pick cannot reach a place 100 mm from the hold.
    assert reachable_holds(path, (60.0, 60.0), (40.0, 160.0), [(40.0, 60.0)]) == ()
    assert reachable_holds(path, (140.0, 60.0), (40.0, 100.0), [(40.0, 60.0), None]) == \
        ((40.0, 60.0),)


def test_paper_moves_follow_the_plan_and_skip_failed() -> None:
    g = _graph(40.0, 100.0, 160.0)  # moving the line across the middle peg takes two edits
    cur, goal = encode_path(g, _line(60.0)), encode_path(g, _line(140.0))
    p = plan(g, cur, goal)
    moves = paper_moves(p, cur)
    assert len(moves) == len(p.actions) > 0
    assert moves[0].pick_mm == p.actions[0].pick_mm
    first = next_paper_move(p, cur)
    assert first == moves[0]
    second = next_paper_move(p, cur, {moves[0].key()})
    assert second is not None
    assert second.key() != moves[0].key()


def test_lookahead_picks_a_move_predicted_to_reach_the_goal() -> None:
    g = _graph()
    cur, goal = encode_path(g, _line(60.0)), encode_path(g, _line(140.0))
    assert cur.sequence != goal.sequence
    choice = choose_move(g, plan(g, cur, goal), cur, goal)
    assert choice is not None
    assert choice.candidates >= 1
    predicted = encode_path(g, predict_path(cur.path_mm, choice.move))
    assert choice.predicted_cost == plan(g, predicted, goal).cost
    assert choice.predicted_cost < plan(g, cur, goal).cost


def test_one_way_lookahead_does_not_take_the_reversed_goal_for_the_goal() -> None:
    # A cable with a head and a tail lying along the goal the wrong way round: matched
    # both ways it is done; one way, every move's prediction is judged against the goal as
    # it is, so none is predicted to reach it by leaving the cable where it lies.
    g = _graph(70.0, 130.0)
    goal = encode_path(g, np.array([[20.0, 100.0], [100.0, 100.0], [180.0, 40.0]]))
    cur = encode_path(g, np.array([[180.0, 40.0], [100.0, 100.0], [20.0, 100.0]]))
    assert plan(g, cur, goal).done
    p = plan(g, cur, goal, bidirectional=False)
    assert p.cost > 0
    choice = choose_move(g, p, cur, goal, bidirectional=False)
    assert choice is not None
    predicted = encode_path(g, predict_path(cur.path_mm, choice.move))
    assert choice.predicted_cost == plan(g, predicted, goal, bidirectional=False).cost


def test_lookahead_is_done_when_matched() -> None:
    g = _graph()
    cur = encode_path(g, _line(60.0))
    assert choose_move(g, plan(g, cur, cur), cur, cur) is None


def test_shape_distance_and_correspondence_moves() -> None:
    g = _graph()
    cur, goal = encode_path(g, _line(60.0)), encode_path(g, _line(140.0))
    assert math.isclose(shape_distance(cur.path_mm, goal.path_mm), 80.0, rel_tol=1e-9)
    assert shape_distance(cur.path_mm, cur.path_mm) == 0.0
    moves = correspondence_moves(plan(g, cur, goal), cur, goal)
    assert {m.pick_mm for m in moves} == {(60.0, 60.0), (100.0, 60.0), (140.0, 60.0)}
    for m in moves:  # each place is the goal point at the pick's arc fraction
        assert math.isclose(m.place_mm[0], m.pick_mm[0])
        assert m.place_mm[1] == 140.0


def test_physics_lookahead_move_reaches_the_goal_in_the_simulator() -> None:
    # Three pegs in a column: the cable below them must end above them. The physics model
    # predicts the chosen move; executing it in a fresh simulator gives the predicted cost.
    g = _graph(40.0, 100.0, 160.0)
    sim = CableSim(g.board, _line(20.0), seed=0)
    cur = encode_path(g, sim.path_mm())
    goal = encode_path(g, _line(180.0))
    p = plan(g, cur, goal)
    choice = choose_move(g, p, cur, goal, predict=oracle_predictor(g.board))
    assert choice is not None
    assert choice.candidates > 1
    assert choice.predicted_cost < p.cost
    m = choice.move
    sim.pick_place(m.pick_mm, m.place_mm, fixed_mm=list(m.holds_mm), via_mm=list(m.via_mm))
    after = plan(g, encode_path(g, sim.path_mm()), goal)
    assert after.cost == choice.predicted_cost


def test_geometric_prediction_wraps_a_peg_as_the_simulator_does() -> None:
    # The left end, dragged down past a peg, catches on it: the cable wraps the peg (as the
    # simulator predicts); the component-blind follow-the-leader pulls it through the peg.
    g = _graph(100.0)
    path, move = _line(110.0), Move((20.0, 110.0), (140.0, 30.0), ())
    geo = GeometricPredictor(g.board)(path, move)
    physics = oracle_predictor(g.board)(path, move)
    blind = predict_path(path, move)
    assert encode_path(g, geo).sequence == encode_path(g, physics).sequence
    assert encode_path(g, blind).sequence != encode_path(g, physics).sequence
    peg_clearance = np.hypot(*(geo - (100.0, 100.0)).T).min()
    assert peg_clearance > 8.0 + 2.0  # outside the peg (inflated by the cable radius, 2.5)
    assert np.hypot(*(blind - (100.0, 100.0)).T).min() < 8.0
    assert np.allclose(geo[0], move.place_mm)


def test_geometric_prediction_keeps_holds_length_and_free_end() -> None:
    g = _graph(40.0)
    path = _line(60.0)
    path[1::2, 1] += 10.0  # slack between the holds
    move = Move((100.0, 60.0), (100.0, 140.0), ((40.0, 60.0), (160.0, 60.0)))
    out = GeometricPredictor(g.board)(path, move)
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    seg = np.hypot(*np.diff(out, axis=0).T)
    assert seg.sum() <= length + 1e-6  # inextensible
    assert np.hypot(*(out - (100.0, 140.0)).T).min() < 1e-6  # the grasp is at the place
    for h in move.holds_mm:  # held links stay put, and nothing outside them moves
        assert np.hypot(*(out - h).T).min() < 6.0
    assert np.allclose(out[0], path[0], atol=6.0)
    free = GeometricPredictor(g.board)(_line(60.0), Move((180.0, 60.0), (180.0, 160.0), ()))
    assert np.allclose(free[-1], (180.0, 160.0))
    assert free[0, 0] > 20.0 + 1.0  # the free end is dragged after the grasp


def test_geometric_lookahead_chooses_a_move_that_works_in_the_simulator() -> None:
    g = _graph(40.0, 100.0, 160.0)
    sim = CableSim(g.board, _line(20.0), seed=0)
    cur = encode_path(g, sim.path_mm())
    goal = encode_path(g, _line(180.0))
    p = plan(g, cur, goal)
    choice = choose_move(g, p, cur, goal, predict=GeometricPredictor(g.board))
    assert choice is not None
    assert choice.predicted_cost < p.cost
    m = choice.move
    sim.pick_place(m.pick_mm, m.place_mm, fixed_mm=list(m.holds_mm))
    assert plan(g, encode_path(g, sim.path_mm()), goal).cost < p.cost


def _clip_graph(width_mm: float) -> RegionGraph:
    """Return a board with one clip at (100, 100), its tunnel along x (mouths at 80, 120)."""
    clip = {"id": "C01", "kind": "clip",
            "shape": {"rect": {"center": [100, 100], "size": [40, 12], "angle_deg": 0}},
            "tunnel": {"entrances": [[80, 100], [120, 100]]}}
    return build_graph(board_from_dict({"name": "t", "width_mm": width_mm, "height_mm": 200,
                                        "components": [clip]}))


def test_thread_move_leads_a_free_end_through_the_missing_tunnel() -> None:
    g = _clip_graph(200.0)
    sim = CableSim(g.board, _line(150.0, 190.0, 120.0), seed=0)  # ends above the clip
    cur = encode_path(g, sim.path_mm())
    goal = encode_path(g, _line(100.0, 190.0, 20.0))  # through the clip
    p = plan(g, cur, goal)
    m = thread_move(g, p, cur)
    assert m is not None
    assert m.label == "thread"
    assert math.dist(m.pick_mm, tuple(cur.path_mm[-1])) < 6.0  # the end that is nearer
    (vx, vy), = m.via_mm
    assert (vx, vy) == (120.0 + 15.0, 100.0)  # before the right mouth, on the axis
    assert m.place_mm == (80.0 - 45.0, 100.0)  # beyond the left mouth
    sim.pick_place(m.pick_mm, m.place_mm, via_mm=list(m.via_mm))
    assert sim.threaded_tunnels() == ("C01",)
    assert thread_move(g, plan(g, goal, goal), goal) is None  # nothing left to thread


def test_a_cable_coming_from_the_side_is_threaded_with_a_longer_lead() -> None:
    # Only the grasped 30 mm are lifted: led to 15 mm before the mouth, the cable dragged
    # behind meets the clip's wall; led from 50 mm out on the axis, it follows into the
    # tunnel. The model sees it and the move reaches the goal in one action.
    g = _clip_graph(300.0)
    start = resample_path(np.array([[280.0, 20.0], [150.0, 40.0]]), 40)
    goal = encode_path(g, resample_path(np.array([[290.0, 100.0], [20.0, 100.0]]), 40))
    cur = encode_path(g, CableSim(g.board, start, seed=0).path_mm())
    p = plan(g, cur, goal)
    threaded = {}
    for lead in THREAD_LEADS_MM[:2]:
        m = thread_move(g, p, cur, lead)
        assert m is not None
        sim = CableSim(g.board, start, seed=0)
        sim.pick_place(m.pick_mm, m.place_mm, via_mm=list(m.via_mm))
        threaded[lead] = sim.threaded_tunnels()
    assert threaded == {15.0: (), 50.0: ("C01",)}
    choice = choose_move(g, p, cur, goal, predict=PhysicsPredictor(g.board))
    assert choice is not None
    assert choice.move.label == "thread"
    sim = CableSim(g.board, start, seed=0)
    sim.pick_place(choice.move.pick_mm, choice.move.place_mm, via_mm=list(choice.move.via_mm))
    assert plan(g, encode_path(g, sim.path_mm()), goal).done


def test_a_move_in_the_tabu_of_a_state_is_not_chosen_again() -> None:
    g = _graph(40.0, 100.0, 160.0)
    cur = encode_path(g, _line(20.0))
    goal = encode_path(g, _line(180.0))
    p = plan(g, cur, goal)
    model = GeometricPredictor(g.board)
    first = choose_move(g, p, cur, goal, predict=model)
    assert first is not None
    again = choose_move(g, p, cur, goal, predict=model, tabu={first.move.place_key()})
    assert again is not None
    assert again.move.place_key() != first.move.place_key()
    # the place key ignores where the cable is picked: the same move from a cable lying
    # a few mm differently
    moved = Move((first.move.pick_mm[0] + 7.0, first.move.pick_mm[1]), first.move.place_mm,
                 (), first.move.label)
    assert moved.place_key() == first.move.place_key()
    assert moved.key() != first.move.key()


def _cost_after(g: RegionGraph, path: np.ndarray, move: Move, goal: Encoding) -> float:
    """Return the plan cost left after executing ``move`` in a fresh simulation of ``path``."""
    sim = CableSim(g.board, path, seed=0)
    sim.pick_place(move.pick_mm, move.place_mm, fixed_mm=list(move.holds_mm),
                   via_mm=list(move.via_mm))
    return plan(g, encode_path(g, sim.path_mm()), goal).cost


def _over_the_peg() -> tuple[RegionGraph, np.ndarray, float]:
    """Return a board with a peg and a goal path that goes up, over it and down again."""
    g = _graph(100.0, 160.0)
    t = np.linspace(math.pi, 0.0, 40)
    arc = np.stack([100 + 35 * np.cos(t), 100 + 35 * np.sin(t)], axis=1)
    goal_path = resample_path(np.concatenate([[[65.0, 20.0]], arc, [[135.0, 20.0]]]), 60)
    return g, goal_path, float(arc_lengths(goal_path)[-1])


def test_a_lay_move_wraps_a_peg_in_one_action_where_one_edit_does_not() -> None:
    # Two edits from the straight cable, one end already in place: led along the goal
    # path, the far end draws the cable over the peg.
    g, goal_path, length = _over_the_peg()
    sim = CableSim(g.board, resample_path(np.array([[65.0, 20.0], [65.0 + length, 20.0]]), 40),
                   seed=0)
    cur, goal = encode_path(g, sim.path_mm()), encode_path(g, goal_path)
    p = plan(g, cur, goal)
    assert p.cost == 2.0
    held, free = lay_moves(p, cur, goal)
    assert held.label == "lay"
    assert math.dist(held.pick_mm, tuple(cur.path_mm[-1])) < 6.0  # the far end leads
    assert held.holds_mm
    assert math.dist(held.holds_mm[0], (65.0, 20.0)) < 6.0  # the near end is held
    assert not free.holds_mm  # its other end is far from the goal's end: not held
    assert min(math.dist(v, (100.0, 135.0)) for v in held.via_mm) < 8.0  # over the peg
    paper = next_paper_move(p, cur)
    assert paper is not None
    assert _cost_after(g, sim.path_mm(), paper, goal) >= 1.0
    choice = choose_move(g, p, cur, goal, predict=PhysicsPredictor(g.board))
    assert choice is not None
    assert choice.move == held  # the mis-set model sees it too
    sim.pick_place(held.pick_mm, held.place_mm, fixed_mm=list(held.holds_mm),
                   via_mm=list(held.via_mm))
    assert plan(g, encode_path(g, sim.path_mm()), goal).cost == 0.0


def test_the_lay_routine_puts_an_end_in_place_then_lays() -> None:
    g, goal_path, length = _over_the_peg()
    sim = CableSim(g.board, resample_path(np.array([[110.0, 40.0], [110.0 + length, 40.0]]),
                                          40), seed=0)
    goal = encode_path(g, goal_path)
    labels = []
    for _ in range(3):
        cur = encode_path(g, sim.path_mm())
        p = plan(g, cur, goal)
        if p.done:
            break
        m = lay_step(p, cur, goal)
        assert m is not None
        labels.append(m.label)
        sim.pick_place(m.pick_mm, m.place_mm, fixed_mm=list(m.holds_mm),
                       via_mm=list(m.via_mm))
    assert labels == ["lay-start", "lay"]  # the nearer end to (65, 20), then the lay
    assert plan(g, encode_path(g, sim.path_mm()), goal).done
    cur = encode_path(g, _line(40.0, 110.0, 110.0 + length))
    p = plan(g, cur, goal)
    tabu: set[PlaceKey] = set()
    while (m := lay_step(p, cur, goal, tabu)) is not None:  # every move seen to fail
        assert m.place_key() not in tabu
        tabu.add(m.place_key())
    assert len(tabu) == 2  # one per end: then the caller takes the paper's moves


def test_a_finish_move_lays_a_wrong_tail_again_from_the_last_matched_element() -> None:
    # The goal passes over one peg and under the next; the cable follows it over the first
    # and then runs straight off: only its tail is wrong. Dragging the end to the goal's end
    # or one plan edit leaves it on the wrong side of the second peg; led along the goal
    # path from the last matched element, the tail wraps under it.
    pegs = [{"id": f"P{k}", "kind": "peg", "shape": {"circle": {"center": [x, 100],
                                                                 "radius": 8}}}
            for k, x in enumerate((60, 120))]
    g = build_graph(board_from_dict({"name": "t", "width_mm": 200, "height_mm": 200,
                                     "components": pegs}))
    over, under = np.linspace(math.pi, 0, 30)[1:], np.linspace(math.pi, 2 * math.pi, 30)[1:]
    goal_path = resample_path(np.concatenate([
        [[30.0, 40.0]], np.stack([60 + 30 * np.cos(over), 100 + 30 * np.sin(over)], axis=1),
        np.stack([120 + 30 * np.cos(under), 100 + 30 * np.sin(under)], axis=1),
        [[150.0, 160.0]]]), 80)
    head = goal_path[:30]
    rest = float(arc_lengths(goal_path)[-1] - arc_lengths(head)[-1])
    tail = head[-1] + np.outer(np.linspace(0.0, rest, 30)[1:], (0.5, math.sqrt(0.75)))
    sim = CableSim(g.board, resample_path(np.concatenate([head, tail]), 60), seed=0)
    cur, goal = encode_path(g, sim.path_mm()), encode_path(g, goal_path)
    p = plan(g, cur, goal)
    assert p.cost == 3.0
    moves = finish_moves(g, p, cur, goal)
    held = [m for m in moves if m.holds_mm and m.via_mm]
    assert len(held) == 1
    assert math.dist(held[0].pick_mm, tuple(cur.path_mm[-1])) < 6.0  # the wrong end leads
    assert min(math.dist(v, (120.0, 70.0)) for v in held[0].via_mm) < 8.0  # under peg 2
    for m in (next_paper_move(p, cur), *(m for m in multi_moves(g, p, cur, goal)
                                          if m.label == "end")):
        assert m is not None
        assert _cost_after(g, sim.path_mm(), m, goal) >= 1.0
    choice = choose_move(g, p, cur, goal, predict=PhysicsPredictor(g.board))
    assert choice is not None
    assert choice.move.label == "finish"  # the mis-set model sees it too
    m = choice.move
    sim.pick_place(m.pick_mm, m.place_mm, fixed_mm=list(m.holds_mm), via_mm=list(m.via_mm))
    assert plan(g, encode_path(g, sim.path_mm()), goal).done


def test_near_the_goal_the_cable_is_held_inside_the_goal_tunnel_it_runs_through() -> None:
    # Threaded through the clip, one edit from the goal: every move is offered with the
    # cable held in the tunnel as well, that one first, so a model that foresees nothing
    # (here: no move changes the cable) falls back on the paper's move with the hold.
    g = _clip_graph(300.0)
    sim = CableSim(g.board, resample_path(np.array([[65.0, 100.0], [265.0, 100.0]]), 41),
                   seed=0)
    goal = encode_path(g, resample_path(np.array([[65.0, 100.0], [150.0, 100.0],
                                                  [150.0, 190.0], [125.0, 190.0]]), 41))
    cur = encode_path(g, sim.path_mm())
    p = plan(g, cur, goal)
    assert p.cost == 1.0
    assert sim.threaded_tunnels() == ("C01",)
    anchors = tunnel_anchors(g, cur, goal)
    assert len(anchors) == 1
    assert math.dist(anchors[0], (100.0, 100.0)) < 3.0  # midway through the tunnel
    assert tunnel_anchors(g, cur, encode_path(g, _line(180.0))) == ()  # not a goal tunnel
    paper = next_paper_move(p, cur)
    assert paper is not None
    # a hold the cable cannot reach from the pick is not added
    assert anchored(Move((180.0, 100.0), (150.0, 190.0), ()), anchors, cur) is None
    choice = choose_move(g, p, cur, goal, predict=lambda path, move: path)
    assert choice is not None
    assert choice.move == anchored(paper, anchors, cur)
    assert choice.move.holds_mm == (*paper.holds_mm, anchors[0])
    m = choice.move
    sim.pick_place(m.pick_mm, m.place_mm, fixed_mm=list(m.holds_mm), via_mm=list(m.via_mm))
    assert plan(g, encode_path(g, sim.path_mm()), goal).done
    assert sim.threaded_tunnels() == ("C01",)
