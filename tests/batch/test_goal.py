"""goal.json parsing: every error names the file and the JSON path."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from batch.goal import load_goal
from data.errors import GoalError


def _write(tmp_path: Path, obj: Any) -> Path:
    p = tmp_path / "goal.json"
    p.write_text(json.dumps(obj))
    return p


def test_path_goal_with_builtin_board(tmp_path: Path) -> None:
    g = load_goal(_write(tmp_path, {"board": "nist-atb3",
                                    "goal": {"path_mm": [[0, 0], [10, 20]]},
                                    "cable": {"color": "red", "bidirectional": False}}))
    assert g.board is not None
    assert g.board.name == "nist-atb3"
    assert g.path_mm is not None
    assert g.path_mm.shape == (2, 2)
    assert (g.color, g.bidirectional, g.robot) == ("red", False, None)


def test_board_file_and_robot_are_relative_to_the_goal(tmp_path: Path) -> None:
    sub = tmp_path / "cfg"
    sub.mkdir()
    (sub / "b.json").write_text(json.dumps({"name": "b", "width_mm": 100, "height_mm": 100,
                                            "components": []}))
    (sub / "robot.json").write_text("{}")
    p = sub / "goal.json"
    p.write_text(json.dumps({"board": "b.json", "goal": {"sequence": [-1, 0, -1]},
                             "robot": "robot.json"}))
    g = load_goal(p)
    assert g.board is not None
    assert g.board.name == "b"
    assert g.sequence == (-1, 0, -1)
    assert g.robot == (sub / "robot.json").resolve()


def test_detect_board_needs_a_size(tmp_path: Path) -> None:
    g = load_goal(_write(tmp_path, {"board": "detect", "board_size_mm": [380, 380],
                                    "goal": {"path_mm": [[0, 0], [1, 1]]}}))
    assert g.board is None
    assert g.board_size_mm == (380.0, 380.0)


@pytest.mark.parametrize(
    ("obj", "where"),
    [
        ({"goal": {"sequence": [-1]}}, "$.board"),
        ({"board": "nist-atb3"}, "$.goal"),
        ({"board": "nist-atb3", "goal": {"path_mm": [[0, 0], [1, "x"]]}}, "$.goal.path_mm[1]"),
        ({"board": "nist-atb3", "goal": {"sequence": [-1, 2.5]}}, "$.goal.sequence[1]"),
        ({"board": "nist-atb3", "goal": {"image": "nope.png"}}, "$.goal.image"),
        ({"board": "nist-atb3", "goal": {"route": []}}, "$.goal"),
        ({"board": "no-such-board", "goal": {"sequence": [-1]}}, "$.board"),
        ({"board": "detect", "goal": {"sequence": [-1]}}, "$.board_size_mm"),
        ({"board": "detect", "board_size_mm": [380, 380], "goal": {"sequence": [-1]}},
         "$.goal.sequence"),
        ({"board": "nist-atb3", "board_size_mm": [1, 1], "goal": {"sequence": [-1]}},
         "$.board_size_mm"),
        ({"board": "nist-atb3", "goal": {"sequence": [-1]}, "cable": {"bidirectional": 1}},
         "$.cable.bidirectional"),
        ({"board": "nist-atb3", "goal": {"sequence": [-1]}, "robot": "missing.json"},
         "$.robot"),
        ({"board": "nist-atb3", "goal": {"sequence": [-1]}, "extra": 1}, "$.extra"),
    ],
)
def test_bad_goal_names_the_json_path(tmp_path: Path, obj: Any, where: str) -> None:
    p = _write(tmp_path, obj)
    with pytest.raises(GoalError) as info:
        load_goal(p)
    assert str(p) in str(info.value)
    assert where in str(info.value)


def test_not_json(tmp_path: Path) -> None:
    p = tmp_path / "goal.json"
    p.write_text("{not json")
    with pytest.raises(GoalError, match="not valid JSON"):
        load_goal(p)
