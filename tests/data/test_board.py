"""Board spec parsing and validation."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from data.board import Circle, Rect, board_from_dict, builtin_boards, load_board, shape_outline
from data.errors import BoardSpecError


def _board() -> dict[str, Any]:
    return {
        "name": "t", "width_mm": 200, "height_mm": 100,
        "components": [
            {"id": "P01", "kind": "peg", "shape": {"circle": {"center": [50, 50], "radius": 6}}},
            {"id": "C01", "kind": "clip",
             "shape": {"rect": {"center": [120, 50], "size": [40, 12], "angle_deg": 0}},
             "tunnel": {"entrances": [[100, 50], [140, 50]]}},
        ],
    }


def test_builtin_board_loads_with_tunnels() -> None:
    assert "nist-atb3" in builtin_boards()
    board = load_board("nist-atb3")
    assert (board.width_mm, board.height_mm) == (380, 380)
    assert 20 <= len(board.components) <= 30
    assert len(board.tunnels) >= 2
    kinds = {type(c.shape) for c in board.components}
    assert {Circle, Rect} <= kinds


def test_round_trip_through_dict(tmp_path: Path) -> None:
    board = load_board("nist-atb3")
    path = tmp_path / "b.json"
    path.write_text(json.dumps(board.to_dict()))
    assert load_board(path) == board


def test_outline_is_ccw_and_inscribed() -> None:
    out = shape_outline(Circle((10.0, 10.0), 5.0), sides=8)
    x, y = out[:, 0], out[:, 1]
    area = 0.5 * float((x * np.roll(y, -1) - np.roll(x, -1) * y).sum())
    assert area > 0
    assert ((out - 10.0) ** 2).sum(axis=1).max() == pytest.approx(25.0)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda b: b.pop("width_mm"), "missing field 'width_mm'"),
        (lambda b: b["components"][0].__setitem__("shape", {"hexagon": {}}), "'hexagon'"),
        (lambda b: b["components"][0]["shape"]["circle"].__setitem__("center", [2, 50]),
         "off the board"),
        (lambda b: b["components"][0]["shape"]["circle"].__setitem__("center", [104, 50]),
         "overlaps"),
        (lambda b: b["components"][1]["tunnel"].__setitem__("entrances", [[100, 50], [170, 50]]),
         "entrances[1]"),
        (lambda b: b["components"][1].__setitem__("id", "P01"), "duplicate id 'P01'"),
        (lambda b: b["components"][0].__setitem__("kind", "rocket"), "'rocket'"),
        (lambda b: b["components"][0]["shape"]["circle"].__setitem__("radius", -1), "radius"),
    ],
)
def test_bad_board_names_field_and_value(mutate: Any, message: str) -> None:
    obj = copy.deepcopy(_board())
    mutate(obj)
    with pytest.raises(BoardSpecError, match=message.replace("[", r"\[").replace("(", r"\(")):
        board_from_dict(obj, "b.json")


def test_unknown_board_name_lists_builtins() -> None:
    with pytest.raises(BoardSpecError, match="nist-atb3"):
        load_board("no-such-board")
