"""Stubs beyond tunnel mouths: a cable end showing a few mm past a tunnel is found."""

from __future__ import annotations

import numpy as np
import pytest

from data.board import load_board
from data.synth import render_scene
from data.types import FrameDetection
from detection.pipeline import Detector
from routing.encode import encode_path
from routing.graph import build_graph

BOARD = load_board("nist-atb3")
GRAPH = build_graph(BOARD)
_CLIP = next(c for c in BOARD.components if c.id == "C01")
assert _CLIP.tunnel is not None
MOUTH_A, MOUTH_B = (np.asarray(e, np.float64) for e in _CLIP.tunnel.entrances)
AXIS = (MOUTH_B - MOUTH_A) / np.hypot(*(MOUTH_B - MOUTH_A))


def _cable(start: np.ndarray, through: bool) -> np.ndarray:
    """Return a straight cable from ``start`` away from the clip along its axis (mm).

    ``through``: the cable first runs through the clip from ``MOUTH_A`` (the clip's free
    side clear of other components for 280 mm).
    """
    head = [start, MOUTH_A] if through else [start]
    tail = [MOUTH_A - AXIS * (4.0 * k) for k in range(1, 71)]
    return np.array(head + tail)


def _detect(path: np.ndarray, seed: int) -> tuple[tuple[int, ...], FrameDetection]:
    scene = render_scene(BOARD, np.random.default_rng(seed), path_mm=path, color="red",
                         difficulty=0.2)
    res = Detector(BOARD, color="red").detect(scene.image)
    assert isinstance(res, FrameDetection)
    assert res.cable.points_mm is not None
    return encode_path(GRAPH, path).sequence, res


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_end_just_past_a_tunnel_is_traced_through_it(seed: int) -> None:
    tip = MOUTH_B + AXIS * 9.0  # 9 mm out of the far mouth: shorter than any piece kept
    truth, res = _detect(_cable(tip, through=True), seed)
    assert res.cable.points_mm is not None
    seq = encode_path(GRAPH, res.cable.points_mm).sequence
    assert seq in (truth, truth[::-1])
    tunnel = {v for v in truth if GRAPH.is_tunnel(v)}
    assert len(tunnel) == 2
    assert tunnel <= set(seq)
    ends = res.cable.points_mm[[0, -1]]
    assert float(np.hypot(*(ends - tip).T).min()) < 4.0  # the stub's tip, not the mouth


def test_an_end_short_of_a_mouth_gets_no_stub() -> None:
    start = MOUTH_A - AXIS * 9.0  # 9 mm short of the near mouth: nothing in the tunnel
    truth, res = _detect(_cable(start, through=False), 0)
    assert res.cable.points_mm is not None
    seq = encode_path(GRAPH, res.cable.points_mm).sequence
    assert seq in (truth, truth[::-1])
    assert not any(GRAPH.is_tunnel(v) for v in seq)
