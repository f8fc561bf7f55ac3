"""The per-frame pipeline on synthetic scenes: cable in mm, caching, detect mode."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import pytest
import shapely

from data.board import BoardSpec, board_from_dict, load_board
from data.errors import InputError
from data.synth import Scene, render_scene
from data.types import Centreline, Failure, FrameDetection
from detection.pipeline import Detector
from detection.search import LEAVE_EDGE_FAR_MM, LEAVE_EDGE_MM, heads_out, split_at_bridges
from detection.stubs import tunnel_stubs
from routing.encode import encode_path
from routing.graph import build_graph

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


def test_a_large_frame_is_detected_at_the_working_size_in_its_own_pixels(
        board: BoardSpec, scenes: list[Scene]) -> None:
    # A 3840 x 2160 frame (the rendered scene enlarged 3x): at full size the board's sides
    # were not found (NO_BOARD); shrunk to the working size it is the 1280 x 720 result,
    # in the large frame's pixels, as precise (pixel centres: x maps to 3 x + 1).
    graph = build_graph(board)
    for scene in scenes:
        big = cv2.resize(scene.image, None, fx=3, fy=3, interpolation=cv2.INTER_CUBIC)
        small = Detector(board, color=scene.color).detect(scene.image)
        det = Detector(board, color=scene.color)
        res = det.detect(big)
        assert isinstance(small, FrameDetection)
        assert isinstance(res, FrameDetection), res
        assert np.abs(res.layout.pose.corners_px - (3 * small.layout.pose.corners_px + 1)
                      ).max() < 2
        d = shapely.distance(shapely.LineString(3 * scene.path_px + 1),
                             shapely.points(res.cable.points_px))
        d_small = shapely.distance(shapely.LineString(scene.path_px),
                                   shapely.points(small.cable.points_px))
        assert float(np.mean(d)) < 1.1 * 3 * float(np.mean(d_small)) + 0.2
        assert res.cable.length_px == pytest.approx(3 * small.cable.length_px, rel=0.02)
        pose = res.layout.pose
        assert np.allclose(pose.px_to_mm(res.cable.points_px), res.cable.points_mm, atol=1e-6)
        assert encode_path(graph, res.cable.points_mm).sequence == \
            encode_path(graph, small.cable.points_mm).sequence
        assert det.detections is not None
        assert np.allclose(det.detections[0].corners_px, pose.corners_px, atol=3)


def test_a_small_board_in_a_large_frame_is_detected_in_a_crop_round_it(
        board: BoardSpec, scenes: list[Scene]) -> None:
    # The rendered scene in the middle of a 3840 x 2160 frame (the table stretched round
    # it): at the working size the board spans a sixth of the frame and was not found
    # (NO_BOARD in 8 of 8 scenes); found 2x smaller, it is detected in a crop at the frame's
    # own pixels, and so is the next frame, until the board leaves the crop.
    graph = build_graph(board)
    for scene in scenes:
        h, w = scene.image.shape[:2]
        top, left = (2160 - h) // 2, (3840 - w) // 2
        big = cv2.copyMakeBorder(scene.image, top, 2160 - h - top, left, 3840 - w - left,
                                 cv2.BORDER_REPLICATE)
        det = Detector(board, color=scene.color)
        small = Detector(board, color=scene.color).detect(scene.image)
        assert isinstance(small, FrameDetection)
        at = np.array([left, top], np.float64)  # the scene's corner in the frame
        for frame in (big, big):
            res = det.detect(frame)
            assert isinstance(res, FrameDetection), res
            assert det._window is not None
            d = shapely.distance(shapely.LineString(scene.path_px + at),
                                 shapely.points(res.cable.points_px))
            assert float(np.mean(d)) < 2.0
            assert np.abs(res.layout.pose.corners_px - (small.layout.pose.corners_px + at)
                          ).max() < 1.0
            pose = res.layout.pose
            assert np.allclose(pose.px_to_mm(res.cable.points_px), res.cable.points_mm,
                               atol=1e-6)
            assert encode_path(graph, res.cable.points_mm).sequence == \
                encode_path(graph, small.cable.points_mm).sequence
        # the board moved out of the crop: it is looked for, and found, anew
        moved = np.roll(big, (-top + 20, -left + 30), axis=(0, 1))
        res = det.detect(moved)
        assert isinstance(res, FrameDetection), res
        at = np.array([30.0, 20.0])
        assert np.abs(res.layout.pose.corners_px - (small.layout.pose.corners_px + at)
                      ).max() < 1.0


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


def test_an_end_a_little_further_in_leaves_only_when_heading_out() -> None:
    # A wide cable cut by the searched edge ends up to half its width further in than a thin
    # one: between LEAVE_EDGE_MM and LEAVE_EDGE_FAR_MM of the edge its end leaves when it
    # runs out towards the edge, not when it runs along it (a cable ending beside the edge).
    size = (380.0, 380.0)
    gap = 0.5 * (LEAVE_EDGE_MM + LEAVE_EDGE_FAR_MM)
    end = np.array([380.0 - gap, 200.0])  # by the right edge, whose outward normal is +x
    back = np.linspace(40.0, 0.0, 41)[:, None]  # mm before the end
    heading = np.array([1.0, -0.3]) / np.hypot(1.0, 0.3)
    out = end - back * heading
    along = end - back * np.array([0.0, 1.0])
    assert heads_out(out, False, size)
    assert heads_out(out[::-1], True, size)
    assert not heads_out(along, False, size)
    near = along + np.array([gap - 0.5 * LEAVE_EDGE_MM, 0.0])  # closer in: leaves either way
    assert heads_out(near, False, size)
    far = out - np.array([LEAVE_EDGE_FAR_MM, 0.0])  # too far in, even heading out
    assert not heads_out(far, False, size)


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


_B01 = next(c for c in load_board("nist-atb3").components if c.id == "B01")
assert _B01.tunnel is not None
_FAR, _NEAR = (np.asarray(e, np.float64) for e in _B01.tunnel.entrances)  # x 165, x 215


@pytest.mark.parametrize("color", ["green", "red", "blue"])
def test_a_cable_curling_back_beside_its_tunnel_is_traced_through_it(board: BoardSpec,
                                                                      color: str) -> None:
    # Down to the near mouth, through the bridge, round a loop that ends beside the bridge:
    # the tracer bridges the near mouth to that end (aligned, along the bridge's side); the
    # path is cut there and the assembly takes the tunnel.
    path = np.array([[246, 150], [246, 237], [245, 247], [243, 257], [241, 267], [237, 276],
                     [232, 284], [223, 289], [215, 290], [165, 290], [155, 291], [146, 296],
                     [141, 305], [141, 316], [145, 325], [153, 331], [162, 333], [172, 330],
                     [179, 323], [183, 314]], np.float64)
    graph = build_graph(board)
    truth = encode_path(graph, path).sequence
    assert {v for v in truth if graph.is_tunnel(v)}  # the truth runs through the bridge
    for seed in range(3):
        scene = render_scene(board, np.random.default_rng(seed), path_mm=path, color=color,
                             difficulty=0.2)
        res = Detector(board, color=color).detect(scene.image)
        assert isinstance(res, FrameDetection), res
        assert res.cable.points_mm is not None
        assert encode_path(graph, res.cable.points_mm).sequence in (truth, truth[::-1])


def test_a_path_is_cut_where_it_runs_off_the_mask() -> None:
    mask = np.zeros((40, 200), np.bool_)
    mask[18:23, 10:80] = True
    mask[18:23, 120:190] = True
    xs = np.arange(12.0, 188.0)
    pts = np.stack([xs, np.full_like(xs, 20.0)], axis=1) + np.array([100.0, 50.0])
    path = Centreline(pts, None, float(xs[-1] - xs[0]), None, 0.9)
    pieces = split_at_bridges(path, mask, (100, 50))
    assert len(pieces) == 2
    assert pieces[0].points_px[-1, 0] < 100 + 81
    assert pieces[1].points_px[0, 0] > 100 + 118
    mask[18:23, 80:120] = True  # no gap: one piece
    assert len(split_at_bridges(path, mask, (100, 50))) == 1


def _stub_inputs(board: BoardSpec, path: np.ndarray) -> tuple[Any, ...]:
    scene = render_scene(board, np.random.default_rng(0), path_mm=path, color="black",
                         difficulty=0.2)
    det = Detector(board, color="black")
    det.detect(scene.image)
    cache = det._cache  # the layout and the search masks of this frame
    assert cache is not None
    return scene.image, cache.masks.exclude, cache.masks.roi, cache.layout


def test_a_curl_past_a_mouth_larger_than_the_window_is_a_stub(board: BoardSpec) -> None:
    # In at the near mouth, out at the far one, then a curl 14 mm in radius: it reaches
    # more than 25 mm from the mouth (the first window) and is found in the second.
    turn = np.linspace(0.5 * np.pi, 2.2 * np.pi, 40)
    curl = np.array([152.0, 276.0]) + 14.0 * np.stack([np.cos(turn), np.sin(turn)], axis=1)
    head = np.array([[300.0, 290.0], _NEAR, _FAR, [152.0, 290.0]])
    path = np.concatenate([head, curl])
    img, exclude, roi, layout = _stub_inputs(board, path)
    traced = [np.array([[300.0, 290.0], _NEAR + np.array([3.0, 0.0])])]
    stubs = tunnel_stubs(img, exclude, roi, layout, "black", False, traced)
    assert len(stubs) == 1
    stub = stubs[0]
    assert float(np.hypot(*(stub[0] - _FAR))) < 6.0
    assert float(np.hypot(*(stub[-1] - _FAR))) > 25.0


def test_a_hook_between_a_mouth_and_a_traced_end_is_a_stub(board: BoardSpec) -> None:
    # Out of the far mouth the cable hooks back and away; the segmentation lost the hook,
    # the stretch after it was traced. The stub runs from the mouth to that traced end.
    hook = np.array([[157.0, 290.0], [151.0, 286.0], [150.0, 278.0], [155.0, 270.0],
                     [164.0, 263.0]])
    tail = np.array([[164.0, 263.0], [176.0, 254.0], [188.0, 245.0], [200.0, 236.0]])
    path = np.concatenate([[[300.0, 290.0], _NEAR, _FAR], hook, tail[1:]])
    img, exclude, roi, layout = _stub_inputs(board, path)
    traced = [np.array([[300.0, 290.0], _NEAR + np.array([3.0, 0.0])]), tail]
    stubs = tunnel_stubs(img, exclude, roi, layout, "black", False, traced)
    assert len(stubs) == 1
    stub = stubs[0]
    assert float(np.hypot(*(stub[0] - _FAR))) < 6.0
    assert float(np.hypot(*(stub[-1] - tail[0]))) < 6.0
    # it follows the hook, not the chord
    d = shapely.distance(shapely.LineString([_FAR, *hook]), shapely.points(stub))
    assert float(np.max(d)) < 3.0


def test_a_black_cable_its_colour_class_misses_is_found_by_contrast(board: BoardSpec) -> None:
    # Thin and blurred, this black cable is lighter than the black class allows (no
    # cable-like region of it); on the light board it stands out by contrast.
    scene = render_scene(board, np.random.default_rng(0), color="black")
    res = Detector(board, color="black").detect(scene.image)
    assert isinstance(res, FrameDetection)
    graph = build_graph(board)
    truth = encode_path(graph, scene.path_mm).sequence
    assert res.cable.points_mm is not None
    got = encode_path(graph, res.cable.points_mm).sequence
    assert got in (truth, truth[::-1])


@pytest.mark.parametrize("seed", [0, 1])
def test_a_cable_on_the_table_reaching_onto_the_board_is_found(board: BoardSpec,
                                                               seed: int) -> None:
    # 260 mm on the table left of the board, then 35 mm onto it (free of components): the
    # on-board end alone is shorter than a cable, but it leaves the board and the cable is
    # seen around it.
    table = np.stack([np.full(30, -60.0), np.linspace(320.0, 110.0, 30)], axis=1)
    bend = np.array([[-55.0, 95.0], [-40.0, 88.0], [-20.0, 86.0], [0.0, 86.0]])
    path = np.concatenate([table, bend, np.stack([np.linspace(5.0, 35.0, 7),
                                                  np.full(7, 86.0)], axis=1)])
    graph = build_graph(board)
    truth = encode_path(graph, path).sequence
    scene = render_scene(board, np.random.default_rng(seed), path_mm=path, color="red",
                         difficulty=0.2)
    res = Detector(board, color="red").detect(scene.image)
    assert isinstance(res, FrameDetection), res
    assert res.cable.points_mm is not None
    ends = res.cable.points_mm[[0, -1]]
    inside = ends[np.argmax(ends[:, 0])]
    assert np.hypot(*(inside - (35.0, 86.0))) < 3.0
    assert encode_path(graph, res.cable.points_mm).sequence in (truth, truth[::-1])


def test_a_white_cables_shadow_does_not_pull_a_peg_off(board: BoardSpec) -> None:
    # A white cable's mask is moved off its shadow onto the cable for tracing; the layout
    # must still leave that shadow out: beside peg P14 it pulled the peg's fit 3.4 mm off.
    rng = np.random.default_rng(2026)
    for _ in range(12):
        scene = render_scene(board, rng)
    assert scene.color == "white"
    det = Detector(board, color="white")
    assert isinstance(det.detect(scene.image), FrameDetection)
    assert det.detections is not None
    pose, shapes = det.detections
    # each detected centre through the estimated pose to px, then the true camera to mm
    px = pose.mm_to_px(np.array([s.center_mm for s in shapes]))
    q = np.concatenate([px, np.ones((len(px), 1))], axis=1) @ np.linalg.inv(
        scene.camera.H_mm_to_px).T
    true_mm = q[:, :2] / q[:, 2:]
    for comp in board.components:
        nearest = float(np.min(np.hypot(*(true_mm - comp.shape.center).T)))
        assert nearest < 1.5, (comp.id, nearest)


#: The generator's state (PCG64 state, its cached 32-bit half) before scenes 66 and 127 of
#: ``bench/detection.py --seed 2026``.
_SEED_2026_AT = {
    66: (289184620795409714659241421026604282286, 3517778227),
    127: (42333742333895830425019839075611204598, 3452252480),
}
_SEED_2026_INC = 253583831573602660626028118101560951819


@pytest.mark.parametrize("k", sorted(_SEED_2026_AT))
def test_a_white_loop_its_shadow_fills_is_traced_round(board: BoardSpec, k: int) -> None:
    # A white cable's small loop: its shadow fills the eye, so its contrast pieces make a
    # blob, too wide for a cable, beside the cable; the trace used to cut across the loop
    # (the sequence lost its regions). The cable's bright top ridge keeps the loop a ring.
    rng = np.random.default_rng(0)
    state, half = _SEED_2026_AT[k]
    rng.bit_generator.state = {"bit_generator": "PCG64", "state": {
        "state": state, "inc": _SEED_2026_INC}, "has_uint32": 1, "uinteger": half}
    scene = render_scene(board, rng)
    assert scene.color == "white"
    res = Detector(board, color="white").detect(scene.image)
    assert isinstance(res, FrameDetection), res
    graph = build_graph(board)
    truth = encode_path(graph, scene.path_mm).sequence
    assert res.cable.points_mm is not None
    assert encode_path(graph, res.cable.points_mm).sequence in (truth, truth[::-1])
