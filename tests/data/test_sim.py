"""The cable simulator: real pymunk physics on small boards built in code."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

from data.board import BoardSpec, board_from_dict, load_board
from data.errors import SimulationError
from data.sim import CableSim
from data.sim_curated import (
    DESIGNS,
    CuratedGoalError,
    curated_goals,
    design_path,
    design_tunnels,
    goal_problems,
)
from data.sim_geometry import polyline_length, resample_polyline
from data.sim_random import random_cable_state


def _board(*components: dict[str, Any]) -> BoardSpec:
    return board_from_dict({"name": "t", "width_mm": 400, "height_mm": 300,
                            "components": list(components)})


PEG = {"id": "P01", "kind": "peg", "shape": {"circle": {"center": [200, 120], "radius": 6}}}
CLIP = {"id": "C01", "kind": "clip",
        "shape": {"rect": {"center": [200, 100], "size": [40, 12], "angle_deg": 0}},
        "tunnel": {"entrances": [[180, 100], [220, 100]]}}
STRAIGHT = np.array([[50.0, 100.0], [350.0, 100.0]])


def _grasped_point(sim: CableSim, xy: tuple[float, float]) -> float:
    """Return the distance from ``xy`` to the cable."""
    return float(shapely.LineString(sim.path_mm()).distance(shapely.Point(xy)))


def test_rejects_bad_paths() -> None:
    board = _board(PEG)
    with pytest.raises(SimulationError, match="shape"):
        CableSim(board, np.zeros((1, 2)))
    with pytest.raises(SimulationError, match="shorter than two"):
        CableSim(board, np.array([[0.0, 0.0], [12.0, 0.0]]))
    sim = CableSim(board, STRAIGHT)
    with pytest.raises(SimulationError, match="pick_mm"):
        sim.pick_place((np.nan, 0.0), (10.0, 10.0))


def test_pick_place_reaches_the_place_and_keeps_length() -> None:
    sim = CableSim(_board(PEG), STRAIGHT)
    length0 = sim.length_mm()
    assert length0 == pytest.approx(300.0, rel=0.01)
    rec = sim.pick_place((100.0, 100.0), (120.0, 200.0))
    assert rec.settled
    assert rec.place_error_mm < 3.0
    assert _grasped_point(sim, (120.0, 200.0)) < 3.0
    # The picked material point (segment 5 of 30) is now near the place point.
    seg_mid = sim.path_mm()[rec.segment:rec.segment + 2].mean(axis=0)
    assert np.hypot(*(seg_mid - (120.0, 200.0))) < 8.0
    sim.pick_place((350.0, 100.0), (300.0, 250.0))
    assert abs(sim.length_mm() - length0) < 0.02 * length0


def test_batched_reads_are_the_bodies_own_state_in_segment_order() -> None:
    # path_mm and the settle test read the space in one batch (pymunk.batch); its body order
    # is the space's, which changes as the gripper's body comes and goes
    sim = CableSim(_board(PEG), STRAIGHT)

    def by_body() -> tuple[np.ndarray, float]:
        half = sim._seg_len / 2
        pos = np.array([tuple(b.position) for b in sim.bodies])
        u = np.array([[np.cos(b.angle), np.sin(b.angle)] for b in sim.bodies]) * half
        joints = np.concatenate([[pos[0] - u[0]], (pos[:-1] + u[:-1] + pos[1:] - u[1:]) / 2,
                                 [pos[-1] + u[-1]]])
        speed = max(b.velocity.length + abs(b.angular_velocity) * half for b in sim.bodies)
        return joints, speed

    seen = []

    def step_and_check(n: int = 1) -> None:
        step(n)
        if len(sim.space.bodies) > sim.n_segments and len(seen) < 5:
            joints, speed = by_body()
            np.testing.assert_allclose(sim.path_mm(), joints, rtol=0, atol=1e-9)
            assert sim.kinetic_speed_mm_s() == pytest.approx(speed, rel=1e-12)
            seen.append(speed)

    step, sim.step = sim.step, step_and_check  # type: ignore[method-assign]
    sim.pick_place((100.0, 100.0), (120.0, 200.0), fixed_mm=[(300.0, 100.0)])
    assert len(seen) == 5  # checked while carried, the gripper's body in the space
    assert max(seen) > 10.0
    joints, speed = by_body()
    np.testing.assert_allclose(sim.path_mm(), joints, rtol=0, atol=1e-9)
    assert sim.kinetic_speed_mm_s() == pytest.approx(speed, rel=1e-12)


def test_a_segment_turned_a_whole_turn_is_the_same_cable() -> None:
    # A carried end swung round its joint (through a fold) has turned a whole turn against
    # its neighbour: the same pose, and the cable must lie still (a spring acting on the
    # raw angle difference folded it back 20 mm; in a run, a placed end 35 mm back).
    sim = CableSim(_board(), STRAIGHT)
    before = sim.path_mm()
    sim.bodies[0].angle += 2 * np.pi
    sim.bodies[17].angle -= 4 * np.pi
    sim.settle()
    assert np.abs(sim.path_mm() - before).max() < 2.0


def test_a_cable_heading_along_minus_x_lies_still_when_created() -> None:
    # Its segments' angles (from atan2) are +pi and -pi by turns: a whole turn apart.
    x = np.linspace(350.0, 50.0, 31)
    path = np.stack([x, 100.0 + 0.5 * (-1.0) ** np.arange(31)], axis=1)
    sim = CableSim(_board(), path)
    assert np.abs(sim.path_mm() - resample_polyline(path, sim.n_segments)).max() < 2.0


def test_same_seed_gives_bit_identical_paths() -> None:
    board = load_board("nist-atb3")
    rng_paths = []
    for _ in range(2):
        path = random_cable_state(board, np.random.default_rng(7), 350.0)
        sim = CableSim(board, path, seed=3)
        sim.pick_place(tuple(path[5]), (190.0, 200.0))
        sim.pick_place(tuple(path[-1]), (60.0, 60.0))
        rng_paths.append(sim.path_mm())
    assert np.array_equal(rng_paths[0], rng_paths[1])


def test_cable_drags_around_a_peg() -> None:
    sim = CableSim(_board(PEG), STRAIGHT)
    sim.pick_place((50.0, 100.0), (200.0, 250.0))
    path = sim.path_mm()
    assert sim.overlaps() == []
    # Hooked under the peg: the cable passes below it, not through it.
    near = path[np.abs(path[:, 0] - 200.0) < 15.0]
    assert (near[:, 1] < 120.0 - 6.0).any()
    assert shapely.LineString(path).distance(shapely.Point(200.0, 120.0)) >= 6.0 + 1.5


def test_lifted_part_lowered_onto_a_peg_is_pushed_off() -> None:
    sim = CableSim(_board(PEG), STRAIGHT)
    rec = sim.pick_place((100.0, 100.0), (200.0, 121.0))  # place right on the peg
    assert rec.resolved > 0
    assert sim.overlaps() == []
    assert abs(sim.length_mm() - 300.0) < 6.0


def test_threaded_cable_stays_threaded_while_another_part_moves() -> None:
    sim = CableSim(_board(CLIP), STRAIGHT)
    assert sim.threaded_tunnels() == ("C01",)
    assert sim.under_tunnel()["C01"]
    sim.pick_place((50.0, 100.0), (90.0, 220.0))
    assert sim.threaded_tunnels() == ("C01",)
    sim.pick_place((350.0, 100.0), (330.0, 10.0))
    assert sim.threaded_tunnels() == ("C01",)
    sim.pick_place((150.0, 100.0), (150.0, 200.0))
    assert sim.threaded_tunnels() == ("C01",)
    assert sim.overlaps() == []


def test_cable_dropped_across_a_tunnel_falls_off_it() -> None:
    path = np.array([[200.0, 20.0], [200.0, 250.0]])
    sim = CableSim(_board(CLIP), path)  # lies across the clip: pushed around an end
    assert sim.threaded_tunnels() == ()
    assert sim.overlaps() == []
    sim.pick_place((200.0, 240.0), (205.0, 70.0))  # carried over the clip
    assert sim.threaded_tunnels() == ()
    assert sim.overlaps() == []


def test_fixed_points_stay_put() -> None:
    slack = np.array([[50, 100], [150, 100], [200, 150], [250, 100], [350, 100]], float)
    sim = CableSim(_board(PEG), slack)
    before = sim.path_mm()
    held = [9, 25]  # the joints at x = 140 and x = 260
    rec = sim.pick_place((200.0, 150.0), (200.0, 70.0),
                         fixed_mm=[tuple(before[i]) for i in held])
    after = sim.path_mm()
    moved = np.hypot(*(after - before).T)
    assert rec.place_error_mm < 3.0
    assert moved[held].max() < 0.3
    assert moved[:held[0] + 1].max() < 0.3
    assert moved[held[1]:].max() < 0.3
    # Pulling an end sideways drags the free cable a little; one hold keeps the rest still.
    moves = []
    for fixed in ([], [(250.0, 100.0)]):
        sim = CableSim(_board(PEG), STRAIGHT)
        before = sim.path_mm()
        sim.pick_place((350.0, 100.0), (290.0, 160.0), fixed_mm=fixed)
        moves.append(float(np.hypot(*(sim.path_mm() - before)[:21].T).max()))
    assert moves[0] > 0.6
    assert moves[1] < 0.3


def test_random_cable_states_are_valid() -> None:
    board = load_board("nist-atb3")
    rng = np.random.default_rng(11)
    for _ in range(3):
        length = float(rng.uniform(300, 500))
        path = random_cable_state(board, rng, length)
        assert abs(polyline_length(path) - length) < 0.02 * length
        sim = CableSim(board, path)
        assert sim.overlaps() == []
        on = (path[:, 0] >= 0) & (path[:, 0] <= 380) & (path[:, 1] >= 0) & (path[:, 1] <= 380)
        assert on.mean() > 0.5


def test_experiment_of_actions_leaves_no_overlap() -> None:
    board = load_board("nist-atb3")
    rng = np.random.default_rng(5)
    sim = CableSim(board, random_cable_state(board, rng, 420.0))
    length0 = sim.length_mm()
    for _ in range(4):
        pick = sim.path_mm()[int(rng.integers(0, sim.n_segments + 1))]
        sim.pick_place(tuple(pick), tuple(rng.uniform(20.0, 360.0, 2)))
        assert sim.overlaps() == []
        assert abs(sim.length_mm() - length0) < 0.02 * length0


def test_curated_goals_are_valid_routings() -> None:
    board = load_board("nist-atb3")
    goals = curated_goals()
    assert [g.name for g in goals] == [f"goal_{k:02d}" for k in range(1, 31)]
    for goal, design in zip(goals, DESIGNS, strict=True):
        tunnels = design_tunnels(design)
        assert tunnels, design
        assert goal_problems(board, goal.path_mm, tunnels) == [], goal.name
        assert 300.0 <= goal.length_mm <= 500.0
        assert goal.length_mm == pytest.approx(polyline_length(goal.path_mm), abs=0.5)
        assert np.allclose(goal.path_mm, design_path(board, design), atol=0.01)


def test_goal_checks_catch_bad_routes() -> None:
    board = load_board("nist-atb3")
    through_peg = np.array([[100.0, 235.0], [400.0, 235.0]])  # through P06 and P07 (y=220)
    assert any("P06" in p for p in goal_problems(board, through_peg))
    short = np.array([[20.0, 20.0], [60.0, 20.0]])
    assert any("length" in p for p in goal_problems(board, short))
    along_c03 = np.array([[300.0, 140.0], [300.0, 290.0], [350.0, 370.0], [250.0, 385.0]])
    assert goal_problems(board, along_c03, ("C03",)) == []
    across_c03 = np.array([[260.0, 250.0], [330.0, 250.0], [330.0, 390.0], [160.0, 390.0]])
    assert any("'C03' through a wall" in p for p in goal_problems(board, across_c03))
    assert any("does not pass tunnel 'B01'" in p
               for p in goal_problems(board, along_c03, ("B01",)))


def test_curated_loader_rejects_bad_files(tmp_path: Path) -> None:
    (tmp_path / "goal_01.json").write_text(json.dumps({"name": "x", "length_mm": 300}))
    with pytest.raises(CuratedGoalError, match="path_mm"):
        curated_goals(tmp_path)
    (tmp_path / "goal_01.json").write_text(
        json.dumps({"name": "x", "length_mm": -1, "path_mm": [[0, 0], [1, 1]]}))
    with pytest.raises(CuratedGoalError, match="length_mm"):
        curated_goals(tmp_path)


def test_gripper_reaches_the_place_and_lets_go_of_an_infeasible_hold() -> None:
    # 100 mm of cable between the hold (x = 150) and the pick (x = 250) cannot reach a
    # place 180 mm from the hold: the position-controlled gripper gets there all the same,
    # the hold is let go and the cable is dragged after the gripper.
    sim = CableSim(_board(PEG), STRAIGHT)
    rec = sim.pick_place((250.0, 100.0), (330.0, 260.0), fixed_mm=[(150.0, 100.0)])
    assert rec.released == 1
    assert rec.place_error_mm < 3.0
    assert _grasped_point(sim, (330.0, 260.0)) < 3.0
    # A feasible hold is kept.
    sim = CableSim(_board(PEG), STRAIGHT)
    rec = sim.pick_place((250.0, 100.0), (220.0, 140.0), fixed_mm=[(150.0, 100.0)])
    assert rec.released == 0
    assert rec.place_error_mm < 3.0


def test_gripper_drags_a_cable_hooked_on_a_peg_to_a_far_place() -> None:
    # The cable is hooked under the peg; its far end is carried 250 mm away: it slides
    # around the frictionless peg instead of stopping short.
    sim = CableSim(_board(PEG), STRAIGHT)
    sim.pick_place((200.0, 100.0), (200.0, 200.0))
    rec = sim.pick_place((50.0, 100.0), (60.0, 290.0))
    assert rec.place_error_mm < 3.0
    assert sim.overlaps() == []


def test_a_carry_through_via_points_threads_a_free_end_through_a_tunnel() -> None:
    board = _board(CLIP)
    # A cable below the clip, parallel to it, its end left of the clip's left mouth.
    path = np.array([[180.0 - 300.0 + k, 145.0] for k in range(0, 301, 5)])
    place = (220.0 + 45.0, 100.0)
    threaded = []
    for via in ([(180.0 - 15.0, 100.0)], []):
        sim = CableSim(board, path)
        end = sim.path_mm()[-1]
        sim.pick_place((float(end[0]) - 5.0, float(end[1])), place, via_mm=via)
        threaded.append(sim.threaded_tunnels())
        assert sim.overlaps() == []
    # led to the mouth and along the axis it goes through; carried straight it goes over
    assert threaded == [("C01",), ()]
    with pytest.raises(SimulationError, match=r"via_mm\[0\]"):
        CableSim(board, path).pick_place((100.0, 145.0), place, via_mm=[(np.nan, 1.0)])
