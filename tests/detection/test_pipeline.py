"""The per-frame pipeline on synthetic scenes: cable in mm, caching, detect mode."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from data.board import BoardSpec, board_from_dict, load_board
from data.errors import InputError
from data.synth import Scene, render_scene
from data.types import Failure, FrameDetection
from detection.pipeline import Detector

STAGES = {"check", "board", "layout", "cable", "path", "total"}


@pytest.fixture(scope="module")
def board() -> BoardSpec:
    return load_board("nist-atb3")


@pytest.fixture(scope="module")
def scenes(board: BoardSpec) -> list[Scene]:
    return [render_scene(board, np.random.default_rng(seed), difficulty=0.3)
            for seed in (2, 5, 8)]


def test_cable_on_the_true_centreline(board: BoardSpec, scenes: list[Scene]) -> None:
    for scene in scenes:
        res = Detector(board, color=scene.color).detect(scene.image)
        assert isinstance(res, FrameDetection), res
        cable = res.cable
        assert cable.points_mm is not None
        assert cable.length_mm is not None
        assert set(res.times_ms) == STAGES
        # every detected point lies on the true centreline (px), on average within 2 px
        d = shapely.distance(shapely.LineString(scene.path_px), shapely.points(cable.points_px))
        assert float(np.mean(d)) < 2.0
        # the mm points are the px points through the pose: one boundary
        pose = res.layout.pose
        assert np.allclose(pose.px_to_mm(cable.points_px), cable.points_mm, atol=1e-6)
        # and close to the true mm centreline where the cable is on the board
        on = ((cable.points_mm >= 0) & (cable.points_mm <= 380)).all(axis=1)
        dm = shapely.distance(shapely.LineString(scene.path_mm),
                              shapely.points(cable.points_mm[on]))
        assert float(np.median(dm)) < 1.5
        assert res.layout.missing == ()


def test_layout_is_cached_while_the_board_is_still(board: BoardSpec, scenes: list[Scene]) -> None:
    scene = scenes[0]
    det = Detector(board, color=scene.color)
    first = det.detect(scene.image)
    second = det.detect(scene.image)
    assert isinstance(first, FrameDetection)
    assert isinstance(second, FrameDetection)
    assert second.layout is first.layout
    assert second.times_ms["layout"] < 0.2 * first.times_ms["layout"]
    # A moved board (the frame shifted by 12 px) gets a new layout, in the new place.
    moved = np.roll(scene.image, 12, axis=1)
    third = det.detect(moved)
    assert isinstance(third, FrameDetection)
    assert third.layout is not first.layout
    shift = third.layout.pose.corners_px - first.layout.pose.corners_px
    assert np.allclose(shift, [12.0, 0.0], atol=1.0)
    relayout = Detector(board, color=scene.color, relayout=True)
    a, b = relayout.detect(scene.image), relayout.detect(scene.image)
    assert isinstance(a, FrameDetection)
    assert isinstance(b, FrameDetection)
    assert b.layout is not a.layout


def test_detect_mode(scenes: list[Scene]) -> None:
    scene = scenes[1]
    det = Detector(None, size_mm=(380.0, 380.0), color=scene.color)
    res = det.detect(scene.image)
    assert isinstance(res, FrameDetection), res
    spec = res.layout.board
    assert board_from_dict(spec.to_dict()).components == spec.components
    assert len(spec.components) >= 15
    assert res.cable.points_mm is not None


def test_auto_colour_gives_a_result_or_a_typed_failure(board: BoardSpec,
                                                       scenes: list[Scene]) -> None:
    for scene in scenes:
        res = Detector(board).detect(scene.image)
        assert isinstance(res, FrameDetection | Failure)


def test_bad_arguments(board: BoardSpec) -> None:
    with pytest.raises(InputError, match="size_mm"):
        Detector(None)
    with pytest.raises(InputError, match="colour"):
        Detector(board, color="plaid")
    with pytest.raises(InputError, match="size_mm"):
        Detector(None, size_mm=(0.0, 10.0))


def _off_board(p: np.ndarray, size: float = 380.0) -> bool:
    return not bool(((p >= 0) & (p <= size)).all())


def test_ends_leave_the_board_as_the_cable_does(board: BoardSpec, scenes: list[Scene]) -> None:
    # Each end of the detected path is outside the board exactly when the true cable's
    # nearest end is: a cable ending near the edge is not continued outside, one leaving is.
    seen = set()
    for scene in scenes:
        res = Detector(board, color=scene.color).detect(scene.image)
        assert isinstance(res, FrameDetection), res
        mm = res.cable.points_mm
        assert mm is not None
        t0, t1 = scene.path_mm[0], scene.path_mm[-1]
        for end in (mm[0], mm[-1]):
            near = t0 if np.hypot(*(end - t0)) < np.hypot(*(end - t1)) else t1
            assert _off_board(end) == _off_board(near), (end, near)
            seen.add(_off_board(near))
    assert seen == {True, False}  # both kinds of end were checked


def test_pieces_of_one_crossing_cable_are_one_path(board: BoardSpec) -> None:
    # One red cable looping over itself: the tracer returns it in three long pieces (one
    # stretch of the loop lost at the crossing); they are one cable, not AMBIGUOUS_CABLE.
    scene = render_scene(board, np.random.default_rng(21), size=(960, 540), difficulty=0.0,
                         tunnels=0, color="red")
    res = Detector(board, color=scene.color).detect(scene.image)
    assert isinstance(res, FrameDetection), res
    mm = res.cable.points_mm
    assert mm is not None
    truth = shapely.LineString(scene.path_mm)
    # the one path runs from one true end to the other ...
    ends = np.array([scene.path_mm[0], scene.path_mm[-1]])
    for end in (mm[0], mm[-1]):
        assert float(np.hypot(*(ends - end).T).min()) < 6.0, end
    # ... and covers most of the true centreline, within 2 mm
    samples = shapely.line_interpolate_point(truth, np.linspace(0.0, 1.0, 200),
                                             normalized=True)
    covered = shapely.distance(shapely.LineString(mm), samples) <= 2.0
    assert float(np.mean(covered)) > 0.75
