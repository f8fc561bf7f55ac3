"""``batch board show``: text, JSON and PNG outputs, called through ``batch.cli.main``."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from batch.cli import main
from batch.cmd_board import MARGIN_PX
from data.board import load_board
from routing.graph import build_graph


def _board_file(tmp_path: Path) -> Path:
    board = {"name": "tiny", "width_mm": 150, "height_mm": 90, "components": [
        {"id": "P1", "kind": "peg", "shape": {"circle": {"center": [40, 45], "radius": 5}}},
        {"id": "C1", "kind": "clip",
         "shape": {"rect": {"center": [100, 45], "size": [30, 8], "angle_deg": 0}},
         "tunnel": {"entrances": [[85, 45], [115, 45]]}}]}
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(board), encoding="utf-8")
    return path


def test_json_matches_the_graph(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["board", "show", "nist-atb3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    graph = build_graph(load_board("nist-atb3"))
    assert out["n_regions"] == graph.n_regions == len(out["regions"])
    assert [tuple(e) for e in out["edges"]] == list(graph.edges)
    assert [r["neighbours"] for r in out["regions"]] == [list(r.neighbours)
                                                         for r in graph.regions]
    assert [t["id"] for t in out["tunnels"]] == [t.id for t in graph.tunnels]


def test_text_lists_regions_and_tunnels(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["board", "show", str(_board_file(tmp_path))]) == 0
    out = capsys.readouterr().out
    graph = build_graph(load_board(_board_file(tmp_path)))
    assert f"{graph.n_regions} regions" in out
    assert "C1 0" in out
    assert "C1 1" in out
    assert out.count("\n") >= graph.n_regions + 3


def test_png_decodes_with_the_right_size(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "out" / "regions.png"
    assert main(["board", "show", str(_board_file(tmp_path)), "--png", str(png),
                 "--px-per-mm", "3"]) == 0
    capsys.readouterr()
    img = cv2.imread(str(png), cv2.IMREAD_COLOR)
    assert img is not None
    assert img.shape == (90 * 3 + 2 * MARGIN_PX, 150 * 3 + 2 * MARGIN_PX, 3)
    # the peg is drawn dark, the free board light
    peg = img[MARGIN_PX + (90 - 45) * 3, MARGIN_PX + 40 * 3]
    free = img[MARGIN_PX + (90 - 80) * 3, MARGIN_PX + 75 * 3]
    assert int(peg.max()) < 100
    assert int(free.min()) > 150
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 5


def test_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["board", "show", "no-such-board"]) == 2
    assert "no-such-board" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{", encoding="utf-8")
    assert main(["board", "show", str(bad)]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    assert main(["board", "show", "nist-atb3", "--px-per-mm", "0"]) == 2
    assert "--px-per-mm" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("x", encoding="utf-8")
    assert main(["board", "show", "nist-atb3", "--png", str(blocker / "x.png")]) == 2
    assert "--png" in capsys.readouterr().err
