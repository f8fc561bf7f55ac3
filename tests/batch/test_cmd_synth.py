"""``batch synth``: writes images, truth files, masks and a goal, through batch.cli.main."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from batch.cli import main
from data.board import load_board
from routing.encode import encode_path, validate_sequence
from routing.graph import build_graph


def test_synth_writes_n_scenes_with_truth(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "set"
    status = main(["synth", "--board", "nist-atb3", "--n", "3", "--seed", "5", "--out",
                   str(out), "--size", "320x240", "--masks", "--goal"])
    assert status == 0
    images = sorted((out / "images").glob("*.jpg"))
    truths = sorted((out / "truth").glob("*.json"))
    masks = sorted((out / "masks").glob("*.png"))
    assert [p.stem for p in images] == ["scene_0000", "scene_0001", "scene_0002"]
    assert [p.stem for p in truths] == [p.stem for p in images] == [p.stem for p in masks]
    assert capsys.readouterr().err.count("synth: ") == 3
    graph = build_graph(load_board("nist-atb3"))
    for img_path, truth_path, mask_path in zip(images, truths, masks, strict=True):
        img = cv2.imread(str(img_path))
        assert img.shape == (240, 320, 3)
        truth = json.loads(truth_path.read_text())
        assert truth["image"] == f"images/{img_path.name}"
        assert truth["image_size"] == [320, 240]
        # The sequence is a walk in G_s and is the encoding of the truth's own mm path.
        seq = tuple(truth["sequence"])
        assert validate_sequence(graph, seq) == seq
        path = np.asarray(truth["cable"]["centreline_mm"])
        assert encode_path(graph, path).sequence == seq
        mask = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
        assert mask.shape == (240, 320)
        assert int(np.count_nonzero(mask)) == truth["cable"]["visible_px"]
    goal = json.loads((out / "goal.json").read_text())
    assert goal["board"] == "nist-atb3"
    assert goal["cable"] == {"color": "auto", "bidirectional": True}
    assert len(goal["goal"]["path_mm"]) > 10


def test_synth_is_reproducible_per_scene(tmp_path: Path) -> None:
    for name, n in (("a", 2), ("b", 1)):
        assert main(["synth", "--board", "nist-atb3", "--n", str(n), "--seed", "9", "--out",
                     str(tmp_path / name), "--size", "200x150"]) == 0
    first = (tmp_path / "a" / "images" / "scene_0000.jpg").read_bytes()
    assert first == (tmp_path / "b" / "images" / "scene_0000.jpg").read_bytes()
    assert first != (tmp_path / "a" / "images" / "scene_0001.jpg").read_bytes()


@pytest.mark.parametrize(("argv", "needle"), [
    (["--size", "12x"], "--size"),
    (["--n", "0"], "--n"),
    (["--board", "no-such-board"], "no-such-board"),
    (["--difficulty", "2"], "difficulty"),
])
def test_synth_reports_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     argv: list[str], needle: str) -> None:
    base = {"--board": "nist-atb3", "--n": "1", "--out": str(tmp_path), "--size": "200x150"}
    for k, v in zip(argv[::2], argv[1::2], strict=True):
        base[k] = v
    args = ["synth"] + [x for kv in base.items() for x in kv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "batch synth: error:" in err
    assert needle in err
    assert not (tmp_path / "images").exists()
