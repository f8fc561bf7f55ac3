"""``batch eval``: detection scored against ``batch synth`` ground truth."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from batch.annotate import ComponentAnn, ImageAnn, ShapeName, ann_from_truth
from batch.cli import main
from batch.evaluate import densify, line_errors, load_truth_dir, prf, score_image
from data.board import load_board
from data.errors import InputError

BOARD = load_board("nist-atb3")


@pytest.fixture(scope="module")
def synth(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synth")
    assert main(["synth", "--board", "nist-atb3", "--n", "3", "--seed", "4", "--size",
                 "800x450", "--difficulty", "0.1", "--out", str(out)]) == 0
    return out


def _truth(synth: Path, k: int) -> dict[str, Any]:
    t: dict[str, Any] = json.loads((synth / "truth" / f"scene_{k:04d}.json").read_text())
    return t


def test_truth_scores_perfectly_against_itself(synth: Path) -> None:
    t = ann_from_truth(_truth(synth, 0))
    sc = score_image("scene_0000", t, t, BOARD)
    row = sc.row()
    assert (row["precision"], row["recall"], row["f1"]) == (1.0, 1.0, 1.0)
    assert row["centre_err_px"] == pytest.approx(0.0, abs=1e-9)
    assert row["centre_err_mm"] == pytest.approx(0.0, abs=1e-6)
    assert row["line_mean_px"] == pytest.approx(0.0, abs=1e-6)
    assert row["sequence_match"] is True


def test_scores_see_a_shift_a_missing_component_and_a_reversed_cable(synth: Path) -> None:
    t = ann_from_truth(_truth(synth, 1))
    assert t.centreline_px is not None
    assert t.sequence is not None
    shift = np.array([3.0, 4.0])  # 5 px
    comps = tuple(ComponentAnn(c.id, c.kind, c.shape, c.tunnel,
                               (c.center_px[0] + 0.6, c.center_px[1] + 0.8),
                               None if c.corners_px is None else c.corners_px,
                               c.semi_axes_px, c.angle_deg, c.entrances_px,
                               detected=c.id != "P01") for c in t.components)
    det = ImageAnn(t.name, t.size, t.board, t.board_corners_px, comps,
                   t.centreline_px[::-1] + shift, t.sequence[::-1], 0.9)
    row = score_image("x", t, det, BOARD).row()
    n = len(t.components)
    assert row["n_detected"] == n - 1
    assert row["n_matched"] == n - 1
    assert row["recall"] == pytest.approx((n - 1) / n)
    assert row["precision"] == 1.0
    assert row["centre_err_px"] == pytest.approx(1.0, abs=1e-9)
    assert 0.5 < row["centre_err_mm"] < 3.0  # about 1 px at 1-2 mm per px
    # a pure 5 px shift: every sample is at most 5 px from the other line
    assert 0.0 < row["line_mean_px"] <= 5.0 + 1e-6
    assert row["line_p95_px"] <= 5.0 + 1e-6
    assert row["sequence_match"] is True  # a reversed sequence is the same configuration
    assert row["sequence_edits"] == 0
    wrong = ImageAnn(t.name, t.size, t.board, t.board_corners_px, (), t.centreline_px,
                     (*t.sequence[:2], 99, *t.sequence[2:]))
    wrong_row = score_image("y", t, wrong, BOARD).row()
    assert wrong_row["sequence_match"] is False
    assert wrong_row["sequence_edits"] == 1


def test_component_of_another_kind_does_not_match(synth: Path) -> None:
    t = ann_from_truth(_truth(synth, 0))
    c = next(c for c in t.components if c.shape is ShapeName.CIRCLE)
    other = ComponentAnn(c.id, "clip", c.shape, c.tunnel, c.center_px,
                         semi_axes_px=c.semi_axes_px)
    det = ImageAnn(t.name, t.size, t.board, t.board_corners_px, (other,))
    row = score_image("z", t, det, BOARD).row()
    assert (row["n_detected"], row["n_matched"]) == (1, 0)
    assert row["f1"] == 0.0


def test_line_errors_are_symmetric() -> None:
    a = np.array([[0.0, 0.0], [100.0, 0.0]])
    b = np.array([[0.0, 2.0], [50.0, 2.0]])  # shorter: half of a is 2..50 px away
    e1, e2 = line_errors(a, b), line_errors(b, a)
    assert np.sort(e1) == pytest.approx(np.sort(e2))
    assert float(e1.max()) == pytest.approx(np.hypot(50.0, 2.0))
    assert len(densify(a)) == 101
    assert prf(0, 0, 0) == (None, None, None)


def test_eval_cli(synth: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (synth / "images" / "extra.png").write_bytes((synth / "images" /
                                                  "scene_0000.jpg").read_bytes())
    try:
        assert main(["eval", str(synth / "images"), "--truth", str(synth / "truth"),
                     "--out", str(tmp_path)]) == 0
    finally:
        (synth / "images" / "extra.png").unlink()
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert "extra.png: no truth file" in captured.err
    assert summary == json.loads((tmp_path / "eval_summary.json").read_text())
    assert summary["images"] == 3
    assert summary["no_truth"] == 1
    with (tmp_path / "eval.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["name"] for r in rows] == ["scene_0000", "scene_0001", "scene_0002"]
    ok = [r for r in rows if r["status"] == "ok"]
    assert summary["status"].get("ok", 0) == len(ok)
    assert summary["components"]["truth"] == 3 * len(BOARD.components)
    # the detector on easy synthetic scenes: every component found, within a pixel
    if ok:
        assert summary["components"]["f1"] >= 0.9
        assert summary["centre_err_px"]["mean"] < 2.0
        assert summary["centreline_px"]["images"] == len(ok)
    rate = summary["sequence"]["match_rate"]
    assert rate == pytest.approx(sum(r["sequence_match"] == "true" for r in rows) / 3, abs=1e-4)


def test_bad_truth(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such directory"):
        load_truth_dir(tmp_path / "none")
    (tmp_path / "t").mkdir()
    with pytest.raises(InputError, match=r"no \*\.json"):
        load_truth_dir(tmp_path / "t")
    (tmp_path / "t" / "a.json").write_text(json.dumps({"image_size": [10, 10],
                                                       "components": [{"id": "x"}]}))
    with pytest.raises(InputError, match=r"a\.json: \$\.components\[0\]: missing key 'shape'"):
        load_truth_dir(tmp_path / "t")
