"""``batch plan`` called as a user would, through the command line's main."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from batch.cli import main
from data.board import load_board
from routing.graph import build_graph


def _seq_text() -> tuple[str, str]:
    graph = build_graph(load_board("nist-atb3"))
    border = next(r for r in graph.regions if -1 in r.neighbours)
    inner = next(v for v in border.neighbours if 0 <= v < graph.n_regions)
    return f"-1 {border.id} -1", f"-1 {border.id} {inner} {border.id} -1"


def test_plan_json_from_sequences(capsys: pytest.CaptureFixture[str]) -> None:
    cur, goal = _seq_text()
    assert main(["plan", "--board", "nist-atb3", "--current", cur, "--goal", goal,
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["current"] == [int(v) for v in cur.split()]
    assert out["cost"] == 2
    assert [a["kind"] for a in out["actions"]] == ["insert", "insert"]
    assert out["next_action"] == 0


def test_plan_from_path_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cur = tmp_path / "cur.json"
    goal = tmp_path / "goal.json"
    cur.write_text(json.dumps({"path_mm": [[-20, 190], [400, 190]]}))
    goal.write_text(json.dumps({"path_mm": [[-20, 190], [190, 370], [400, 190]]}))
    assert main(["plan", "--board", "nist-atb3", "--current", str(cur),
                 "--goal", str(goal)]) == 0
    text = capsys.readouterr().out
    assert "cost:" in text
    assert "pick (" in text


def test_plan_lookahead_move_from_path_files(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    cur = tmp_path / "cur.json"
    goal = tmp_path / "goal.json"
    cur.write_text(json.dumps({"path_mm": [[-20, 190], [400, 190]]}))
    goal.write_text(json.dumps({"path_mm": [[-20, 190], [190, 370], [400, 190]]}))
    args = ["plan", "--board", "nist-atb3", "--current", str(cur), "--goal", str(goal),
            "--planner", "lookahead", "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    move = out["lookahead"]
    assert move["holds_mm"] == []  # one arm by default
    assert move["predicted_cost"] < out["cost"]  # the model foresees progress
    assert len(move["pick_mm"]) == 2
    assert main(args[:-1]) == 0
    assert "lookahead (1 arm): " in capsys.readouterr().out
    # a sequence has no path to simulate
    assert main(["plan", "--board", "nist-atb3", "--current", "-1 14 -1", "--goal", str(goal),
                 "--planner", "lookahead"]) == 2
    assert "--current" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("current", "message"),
    [("-1 9999 -1", "position 1"), ("-1 x -1", "'x'"), ("missing.json", "missing.json")],
)
def test_bad_input_exits_2_with_one_line(current: str, message: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "--board", "nist-atb3", "--current", current, "--goal", "-1"]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1
    assert "Traceback" not in err


def test_bad_path_file_names_the_point(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cur = tmp_path / "cur.json"
    cur.write_text(json.dumps({"path_mm": [[0, 0], [1, "a"]]}))
    assert main(["plan", "--board", "nist-atb3", "--current", str(cur), "--goal", "-1"]) == 2
    assert "path_mm[1]" in capsys.readouterr().err
