"""``goal.json``: the board, the goal routing, the cable and the robot of a run.

Every error names the file and the JSON path of the bad field (``$.goal.path_mm[3]``), and is
raised before any frame runs.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from data.board import BoardSpec, board_from_dict, load_board
from data.errors import BoardSpecError, GoalError
from data.types import FloatArray, Sequence

_TOP_KEYS = {"board", "board_size_mm", "goal", "cable", "robot"}
_GOAL_KINDS = ("path_mm", "sequence", "image")


@dataclass(frozen=True, eq=False)
class GoalSpec:
    """A parsed goal file.

    Attributes:
        source: the goal file.
        board: the board spec, or None for ``"board": "detect"``.
        board_size_mm: (width, height) for ``detect``; else the spec's size.
        path_mm: the goal as a (N, 2) polyline in board mm, if given so.
        sequence: the goal as a vertex sequence, if given so.
        image: the goal as a photo to trace (absolute path), if given so.
        color: the cable colour hint (``auto``, a name or ``#rrggbb``).
        bidirectional: whether the cable has no head and tail.
        robot: the robot file (absolute path), or None: then no URScript is written.
    """

    source: Path
    board: BoardSpec | None
    board_size_mm: tuple[float, float]
    path_mm: FloatArray | None
    sequence: Sequence | None
    image: Path | None
    color: str
    bidirectional: bool
    robot: Path | None


def _err(source: Path, where: str, msg: str) -> GoalError:
    return GoalError(f"{source}: {where}: {msg}")


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def load_goal(path: str | Path) -> GoalSpec:
    """Read and validate a goal file; relative paths in it are relative to the file.

    Raises:
        GoalError: naming the file and the JSON path of the first bad field.
    """
    source = Path(path)
    try:
        obj = json.loads(source.read_text("utf-8"))
    except FileNotFoundError:
        raise GoalError(f"{source}: no such goal file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise GoalError(f"{source}: cannot read the goal file: {err}") from err
    except json.JSONDecodeError as err:
        raise GoalError(f"{source}: not valid JSON: {err}") from err
    return goal_from_dict(obj, source)


def goal_from_dict(obj: Any, source: Path) -> GoalSpec:
    """Validate a goal object read from ``source`` (used to resolve relative paths)."""
    base = source.parent
    if not isinstance(obj, dict):
        raise _err(source, "$", f"expected an object, got {type(obj).__name__}")
    unknown = sorted(set(obj) - _TOP_KEYS)
    if unknown:
        raise _err(source, f"$.{unknown[0]}",
                   f"unknown field; expected {', '.join(sorted(_TOP_KEYS))}")
    for key in ("board", "goal"):
        if key not in obj:
            raise _err(source, f"$.{key}", "missing field")

    board: BoardSpec | None
    raw_board = obj["board"]
    try:
        if raw_board == "detect":
            board = None
        elif isinstance(raw_board, str):
            board = load_board(raw_board, base=base)
        elif isinstance(raw_board, dict):
            board = board_from_dict(raw_board, f"{source}: $.board")
        else:
            raise _err(source, "$.board", f"expected a board name, a file, an object or "
                                          f"'detect', got {raw_board!r}")
    except BoardSpecError as err:
        raise GoalError(f"{source}: $.board: {err}") from err

    if board is None:
        size = obj.get("board_size_mm")
        if (not isinstance(size, list) or len(size) != 2 or not all(_finite(v) for v in size)
                or min(size) <= 0):
            raise _err(source, "$.board_size_mm",
                       f"with \"board\": \"detect\" give [width, height] in mm, got {size!r}")
        board_size = (float(size[0]), float(size[1]))
    else:
        if "board_size_mm" in obj:
            raise _err(source, "$.board_size_mm", "only allowed with \"board\": \"detect\"")
        board_size = (board.width_mm, board.height_mm)

    path_mm, sequence, image = _goal(obj["goal"], source, board is None)
    color, bidirectional = _cable(obj.get("cable", {}), source)
    robot = None
    if obj.get("robot") is not None:
        if not isinstance(obj["robot"], str) or not obj["robot"]:
            raise _err(source, "$.robot", f"expected a file name, got {obj['robot']!r}")
        robot = (base / obj["robot"]).resolve()
        if not robot.is_file():
            raise _err(source, "$.robot", f"no such file {str(robot)!r}")
    return GoalSpec(source, board, board_size, path_mm, sequence, image, color,
                    bidirectional, robot)


def _goal(goal: Any, source: Path,
          detect: bool) -> tuple[FloatArray | None, Sequence | None, Path | None]:
    if not isinstance(goal, dict) or len(goal) != 1 or next(iter(goal)) not in _GOAL_KINDS:
        raise _err(source, "$.goal", f"expected one of {{\"path_mm\": [[x, y], ...]}}, "
                                     f"{{\"sequence\": [...]}} or {{\"image\": FILE}}, "
                                     f"got {json.dumps(goal)[:60]}")
    ((kind, value),) = goal.items()
    where = f"$.goal.{kind}"
    if kind == "path_mm":
        if not isinstance(value, list) or len(value) < 2:
            raise _err(source, where, "expected at least two [x, y] points")
        for k, p in enumerate(value):
            if not isinstance(p, list) or len(p) != 2 or not all(_finite(v) for v in p):
                raise _err(source, f"{where}[{k}]", f"expected [x, y] numbers, got {p!r}")
        return np.asarray(value, dtype=np.float64), None, None
    if kind == "sequence":
        if detect:
            raise _err(source, where, "region ids depend on the board: with \"board\": "
                                      "\"detect\" give the goal as path_mm or image")
        if not isinstance(value, list) or not value:
            raise _err(source, where, "expected a non-empty list of vertex ids")
        for k, v in enumerate(value):
            if not isinstance(v, int) or isinstance(v, bool):
                raise _err(source, f"{where}[{k}]", f"expected an integer id, got {v!r}")
        return None, tuple(value), None
    if not isinstance(value, str) or not value:
        raise _err(source, where, f"expected an image file name, got {value!r}")
    image = (source.parent / value).resolve()
    if not image.is_file():
        raise _err(source, where, f"no such file {str(image)!r}")
    return None, None, image


def _cable(cable: Any, source: Path) -> tuple[str, bool]:
    if not isinstance(cable, dict):
        raise _err(source, "$.cable", f"expected an object, got {cable!r}")
    unknown = sorted(set(cable) - {"color", "bidirectional"})
    if unknown:
        raise _err(source, f"$.cable.{unknown[0]}", "unknown field; expected color, "
                                                    "bidirectional")
    color = cable.get("color", "auto")
    if not isinstance(color, str) or not color:
        raise _err(source, "$.cable.color", f"expected a colour name, got {color!r}")
    bidirectional = cable.get("bidirectional", True)
    if not isinstance(bidirectional, bool):
        raise _err(source, "$.cable.bidirectional", f"expected true or false, got "
                                                    f"{bidirectional!r}")
    return color, bidirectional
