"""``batch simulate``: closed-loop experiments on the real simulator, end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from batch.cli import main
from batch.cmd_simulate import EXPERIMENT_SCHEMA, STEP_SCHEMA, parse_planners
from batch.simulate import (
    Experiment,
    GoalKind,
    Perception,
    PlannerKind,
    protocol,
    run_experiment,
)
from data.board import board_from_dict
from data.errors import InputError
from data.sim import CableSim
from routing.encode import encode_path
from routing.graph import build_graph
from routing.moves import next_paper_move
from routing.planner import plan


def test_five_experiments_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sim"
    status = main(["simulate", "--experiments", "5", "--seed", "3", "--out", str(out),
                   "--planner", "paper,lookahead", "--max-actions", "4", "--filmstrips"])
    assert status == 0
    exp = pq.read_table(out / "experiments.parquet")
    assert exp.schema.equals(EXPERIMENT_SCHEMA)
    assert exp.num_rows == 10
    steps = pq.read_table(out / "steps.parquet")
    assert steps.schema.equals(STEP_SCHEMA)
    rows = exp.to_pylist()
    assert sum(r["actions"] for r in rows) == steps.num_rows
    assert all(r["error"] is None for r in rows)
    assert all(0 <= r["actions"] <= 4 for r in rows)
    # Both planners ran the same cables and goals.
    by = {(r["planner"], r["experiment"]): r for r in rows}
    for k in range(5):
        a, b = by[("paper", k)], by[("lookahead", k)]
        assert a["start_sequence"] == b["start_sequence"]
        assert a["goal_sequence"] == b["goal_sequence"]
        assert 300.0 <= a["cable_length_mm"] <= 500.0
    assert [r["goal_kind"] for r in rows[:5]].count("curated") == 1  # round(5 * 30 / 200)
    for r in rows:  # success means the final sequence is the goal (or its reverse)
        if r["success"]:
            fin, goal = r["final_sequence"].split(), r["goal_sequence"].split()
            assert fin in (goal, goal[::-1])
    summary = json.loads((out / "summary.json").read_text())
    paper = summary["planners"]["paper"]
    assert paper["experiments"] == 5
    assert paper["success_rate"] == sum(r["success"] for r in rows[:5]) / 5
    assert paper["routing_ms_p99"] >= paper["routing_ms_p50"] > 0
    # per goal kind, against the paper's maximum: from the same rows
    kinds = paper["by_goal_kind"]
    assert sorted(kinds) == ["curated", "random"]
    assert sum(v["experiments"] for v in kinds.values()) == 5
    assert kinds["curated"]["max_actions"] == next(r["actions"] for r in rows[:5]
                                                   if r["goal_kind"] == "curated")
    assert paper["runs_over_paper_max"] == sum(r["actions"] > 9 for r in rows[:5])
    assert summary["paper_reported"]["max_actions"] == 9
    # the step's CPU time: never more than its wall time, step by step
    assert paper["routing_cpu_ms_p99"] >= paper["routing_cpu_ms_p50"] > 0
    walls = steps.column("routing_ms").to_numpy()
    cpus = steps.column("routing_cpu_ms").to_numpy()
    assert (cpus <= walls + 0.01).all()
    assert "lookahead_over_paper_mean_actions" in summary
    assert "experiment" in (out / "experiments.csv").read_text().splitlines()[0]
    for name in ("actions_hist.png", "routing_ms.png", "filmstrips/paper_0000.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert "lookahead/paper" in capsys.readouterr().out


def test_a_crash_is_the_experiment_s_error() -> None:
    res = run_experiment(Experiment(0, 0, GoalKind.CURATED, curated=None))
    assert res.row["success"] is False
    assert "curated goal without an index" in res.row["error"]


def test_one_arm_moves_hold_nothing() -> None:
    holds = {}
    for arms in (3, 1):
        exp = Experiment(0, 0, GoalKind.RANDOM, planner=PlannerKind.PAPER, max_actions=3,
                         arms=arms)
        res = run_experiment(exp)
        assert res.row.get("error") is None
        holds[arms] = [s["holds"] for s in res.steps]
    assert max(holds[3]) > 0  # the paper's moves hold their fixed points with two more arms
    assert holds[1] == [0] * len(holds[1])


def test_protocol_is_the_paper_s() -> None:
    exps = protocol(200, 0, "both", PlannerKind.PAPER, Perception.STATE)
    kinds = [e.goal_kind for e in exps]
    assert kinds.count(GoalKind.CURATED) == 30
    assert kinds.count(GoalKind.RANDOM) == 170
    assert {e.curated for e in exps if e.curated is not None} == set(range(30))


def test_bad_planner_names_the_value() -> None:
    with pytest.raises(InputError, match="'smart'"):
        parse_planners("paper,smart")
    assert main(["simulate", "--experiments", "0", "--out", "x"]) == 2


def test_one_known_action_reaches_the_goal() -> None:
    # A straight cable below a peg; the goal runs above it. Picking the cable's middle and
    # placing it above the peg, cable ends free, is one action that reaches the goal.
    peg = {"id": "P", "kind": "peg", "shape": {"circle": {"center": [200, 150], "radius": 8}}}
    board = board_from_dict({"name": "t", "width_mm": 400, "height_mm": 300,
                             "components": [peg]})
    graph = build_graph(board)
    start = np.stack([np.linspace(80, 320, 25), np.full(25, 120.0)], axis=1)
    goal = encode_path(graph, np.stack([np.linspace(80, 320, 25), np.full(25, 180.0)], axis=1))
    sim = CableSim(board, start, seed=1)
    current = encode_path(graph, sim.path_mm())
    assert current.sequence != goal.sequence
    rec = sim.pick_place((200.0, 120.0), (200.0, 185.0))
    assert rec.place_error_mm < 5.0
    after = encode_path(graph, sim.path_mm())
    assert plan(graph, after, goal).done
    # The paper's move for this case is executable as planned.
    move = next_paper_move(plan(graph, current, goal), current)
    assert move is not None


@pytest.mark.parametrize("other", [PlannerKind.LOOKAHEAD_GEO, PlannerKind.LOOKAHEAD_ORACLE,
                                   PlannerKind.LAY, PlannerKind.RULES])
def test_other_lookaheads_run_on_the_same_experiments(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str],
                                                      other: PlannerKind) -> None:
    name = other.value
    assert parse_planners(f"paper,{name}") == [PlannerKind.PAPER, other]
    out = tmp_path / "other"
    assert main(["simulate", "--experiments", "2", "--seed", "1", "--out", str(out),
                 "--planner", f"paper,{name}", "--max-actions", "3"]) == 0
    rows = pq.read_table(out / "experiments.parquet").to_pylist()
    by = {(r["planner"], r["experiment"]): r for r in rows}
    for k in range(2):
        assert by[("paper", k)]["start_sequence"] == by[(name, k)]["start_sequence"]
        assert by[(name, k)]["error"] is None
    summary = json.loads((out / "summary.json").read_text())
    key = name.replace("-", "_")
    assert summary[f"{key}_over_paper_mean_actions"] == pytest.approx(
        summary["planners"][name]["mean_actions"] / summary["planners"]["paper"]["mean_actions"])
    assert f"{name}/paper" in capsys.readouterr().out


def test_the_rules_planner_closes_the_loop_without_a_model() -> None:
    # seed 0's random experiments 0-4: each starts 3-9 edits away and is laid first; the rest
    # are local moves (1, 6, 4, 1 and 3 actions on this machine)
    rows = []
    for k in range(5):
        res = run_experiment(Experiment(k, 0, GoalKind.RANDOM, planner=PlannerKind.RULES))
        assert res.row.get("error") is None
        rows.append(res)
    assert all(r.row["success"] for r in rows)
    assert all(r.row["actions"] <= 9 for r in rows)
    assert [r.steps[0]["label"] for r in rows] == ["lay"] * 5
    for r in rows:
        assert all(s["candidates"] >= 1 for s in r.steps)
        # no model: nothing is predicted (the step's time is batch simulate's to measure)
        assert all(s["predicted_cost"] is None for s in r.steps)
