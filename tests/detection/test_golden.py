"""Golden tests: the committed sample photos (data/samples, `batch synth --seed 2`) detected
against their committed ground truth, and the committed masks traced."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import shapely

from data.board import load_board
from data.types import FrameDetection
from detection.pipeline import Detector
from detection.trace import trace_mask
from routing.encode import encode_path
from routing.graph import build_graph

SAMPLES = Path(__file__).parents[2] / "data" / "samples"
BOARD = load_board("nist-atb3")
GRAPH = build_graph(BOARD)
NAMES = [p.stem for p in sorted((SAMPLES / "images").glob("*.jpg"))]
#: Known failure, kept visible: the detected cable runs on past the true end of scene 5
#: through two more regions (a strict xfail: it fails loudly once fixed).
WRONG_SEQUENCE = {"scene_0005"}


def _truth(name: str) -> dict[str, Any]:
    out: dict[str, Any] = json.loads((SAMPLES / "truth" / f"{name}.json").read_text())
    return out


def _detect(name: str, color: str) -> FrameDetection:
    img = cv2.imread(str(SAMPLES / "images" / f"{name}.jpg"), cv2.IMREAD_COLOR)
    res = Detector(BOARD, color=color).detect(img)
    assert isinstance(res, FrameDetection), res
    return res


def test_six_samples_are_committed() -> None:
    assert [f"scene_{k:04d}" for k in range(6)] == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_sample_board_components_and_centreline(name: str) -> None:
    t = _truth(name)
    res = _detect(name, t["cable"]["color"])
    corners = np.asarray(t["board_corners_px"])
    np.testing.assert_allclose(res.layout.pose.mm_to_px(np.array(
        [[0.0, 0.0], [BOARD.width_mm, 0.0], [BOARD.width_mm, BOARD.height_mm],
         [0.0, BOARD.height_mm]])), corners, atol=1.5)
    assert res.layout.missing == ()
    for c in t["components"]:  # every component where the detected pose puts it: <= 1.5 px
        spec = BOARD.component(c["id"]).shape.center
        at = res.layout.pose.mm_to_px(np.array([spec], np.float64))[0]
        assert float(np.hypot(*(at - np.asarray(c["center_px"])))) < 1.5
    assert res.cable.points_px is not None
    d = shapely.distance(shapely.LineString(t["cable"]["centreline_px"]),
                         shapely.points(res.cable.points_px))
    assert float(d.mean()) < 1.0
    assert float(np.percentile(d, 95)) < 3.0


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(
    strict=True, reason="known wrong sequence")) if n in WRONG_SEQUENCE else n
    for n in NAMES])
def test_sample_sequence(name: str) -> None:
    t = _truth(name)
    for color in (t["cable"]["color"], "auto"):  # the colour given, and found
        res = _detect(name, color)
        assert res.cable.points_mm is not None
        seq = encode_path(GRAPH, res.cable.points_mm).sequence
        truth = tuple(t["sequence"])
        assert seq in (truth, truth[::-1])


@pytest.mark.parametrize("name", NAMES)
def test_sample_mask_traces_to_one_cable(name: str) -> None:
    t = _truth(name)
    mask = cv2.imread(str(SAMPLES / "masks" / f"{name}.png"), cv2.IMREAD_GRAYSCALE) > 127
    paths = trace_mask(mask)
    assert paths
    true_line = shapely.LineString(t["cable"]["centreline_px"])
    for p in paths:  # every path lies on the cable (the mask is cut where tunnels hide it)
        d = shapely.distance(true_line, shapely.points(p.points_px))
        assert float(np.percentile(d, 95)) < 3.0
    # and together they cover the visible cable
    visible = np.argwhere(mask)[:, ::-1].astype(np.float64)
    traced = shapely.MultiLineString([p.points_px for p in paths])
    assert float(np.mean(shapely.distance(traced, shapely.points(visible)) <= 6.0)) > 0.97
