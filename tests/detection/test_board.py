"""Board detection: corners within 2 px of the truth, in the board's own order."""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt
import pytest

from data.board import BoardSpec, board_from_dict, load_board
from data.camera import Camera, look_at_camera
from data.render import CABLE_COLOURS, Light, board_textures, draw_cable, table_texture, tex_from_mm
from data.synth import render_scene
from data.types import BoardPose, Failure
from detection.board import (
    find_board,
    find_board_quad,
    free_orientation,
    make_template,
    order_candidates,
    orient_quad,
    pose_from_corners,
    score_order,
)

U8 = npt.NDArray[np.uint8]
SIZE = (1280, 720)


@pytest.fixture(scope="module")
def board() -> BoardSpec:
    return load_board("nist-atb3")


def _corners_mm(board: BoardSpec) -> npt.NDArray[np.float64]:
    return np.array([[0.0, 0.0], [board.width_mm, 0.0], [board.width_mm, board.height_mm],
                     [0.0, board.height_mm]])


def _photo(board: BoardSpec, cam: Camera, seed: int, cable_mm: npt.NDArray[np.float64] | None
           = None) -> U8:
    """Paint the table, the board seen by ``cam`` and optionally a black cable."""
    rng = np.random.default_rng(seed)
    img = table_texture(rng, SIZE).astype(np.float32)
    light = Light(2.0, math.radians(55.0))
    base, over = board_textures(board, rng, 2.0, light)
    M = cam.H_mm_to_px @ np.linalg.inv(tex_from_mm(board, 2.0))
    for tex in (base, over):
        warped = cv2.warpPerspective(tex, M, SIZE, flags=cv2.INTER_LINEAR)
        a = warped[..., 3:4].astype(np.float32) / 255.0
        img = img * (1 - a) + warped[..., :3].astype(np.float32) * a
    if cable_mm is not None:
        px = cam.project(cable_mm)
        draw_cable(img, px, np.full(len(px), 4.0), CABLE_COLOURS["black"], np.array([0.0, 1.0]),
                   light.elevation, rng)
    noise = rng.normal(0.0, 2.0, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def _corner_error(pose: BoardPose, cam: Camera, board: BoardSpec) -> float:
    return float(np.hypot(*(pose.corners_px - cam.project(_corners_mm(board))).T).max())


@pytest.mark.parametrize("seed", [3, 11, 29])
def test_synthetic_scenes(board: BoardSpec, seed: int) -> None:
    scene = render_scene(board, np.random.default_rng(seed), difficulty=0.5)
    pose = find_board(scene.image, board)
    assert isinstance(pose, BoardPose), pose
    assert _corner_error(pose, scene.camera, board) < 2.0


@pytest.mark.parametrize("seed", [50, 105, 197])
def test_unevenly_lit_board_with_mounting_holes(board: BoardSpec, seed: int) -> None:
    # Rendered scenes whose board every global threshold cuts (its far side lies in the
    # light's falloff, as dark as the table; holes notch its edge): the board is flooded from
    # inside, and the candidate whose layout matches is kept. All were NO_BOARD before (197:
    # until the flood ran on the unblurred frame: a blurred edge is a ramp it leaks down).
    scene = render_scene(board, np.random.default_rng(seed))
    pose = find_board(scene.image, board)
    assert isinstance(pose, BoardPose), pose
    assert _corner_error(pose, scene.camera, board) < 2.0


def test_mounting_hole_by_the_edge_is_not_the_edge(board: BoardSpec) -> None:
    # A row of dark holes a few px inside each side, stronger than the board-to-table step:
    # the side fit must stay on the board's edge, not on the row of holes.
    cam = look_at_camera(board, SIZE, tilt_deg=5.0, tilt_azimuth_deg=0.0, roll_deg=30.0,
                         hfov_deg=55.0, fill=0.75)
    img = _photo(board, cam, seed=3).astype(np.float32)
    t = np.linspace(6.0, board.width_mm - 6.0, 40)
    inset = 4.0  # mm from the edge to the centres of holes of 2 mm radius, as on the NIST board
    px_mm = float(np.hypot(*(cam.project(np.array([[0.0, 0.0], [1.0, 0.0]]))[1]
                             - cam.project(np.array([[0.0, 0.0], [1.0, 0.0]]))[0])))
    w, h = board.width_mm, board.height_mm
    for xy in (np.c_[t, np.full_like(t, inset)], np.c_[t, np.full_like(t, h - inset)],
               np.c_[np.full_like(t, inset), t], np.c_[np.full_like(t, w - inset), t]):
        for x, y in cam.project(xy):
            cv2.circle(img, (round(x * 16), round(y * 16)), round(2.0 * px_mm * 16),
                       (40, 40, 40), -1, cv2.LINE_AA, shift=4)
    pose = find_board(np.clip(img, 0, 255).astype(np.uint8), board)
    assert isinstance(pose, BoardPose), pose
    assert _corner_error(pose, cam, board) < 1.5


@pytest.mark.parametrize(("tilt", "roll"), [(30.0, 90.0), (30.0, 200.0), (0.0, 0.0),
                                            (15.0, -90.0)])
def test_tilt_and_rotation(board: BoardSpec, tilt: float, roll: float) -> None:
    cam = look_at_camera(board, SIZE, tilt_deg=tilt, tilt_azimuth_deg=70.0, roll_deg=roll,
                         hfov_deg=55.0, fill=0.75)
    img = _photo(board, cam, seed=int(tilt + roll) % 7)
    pose = find_board(img, board)
    assert isinstance(pose, BoardPose), pose
    # Within 2 px and in the board's own corner order: a 90 degree mistake is ~400 px off.
    assert _corner_error(pose, cam, board) < 2.0
    centre = pose.mm_to_px(np.array([[190.0, 190.0], [60.0, 315.0]]))
    assert np.hypot(*(centre - cam.project(np.array([[190.0, 190.0], [60.0, 315.0]]))).T).max() \
        < 2.0


def test_cable_across_the_edge(board: BoardSpec) -> None:
    cam = look_at_camera(board, SIZE, tilt_deg=10.0, tilt_azimuth_deg=0.0, roll_deg=15.0,
                         hfov_deg=60.0, fill=0.7)
    t = np.linspace(0.0, 1.0, 100)
    cable = np.stack([-40.0 + 460.0 * t, 150.0 + 90.0 * np.sin(6.0 * t)], axis=1)
    pose = find_board(_photo(board, cam, seed=5, cable_mm=cable), board)
    assert isinstance(pose, BoardPose), pose
    assert _corner_error(pose, cam, board) < 2.0


def test_every_order_but_the_true_one_scores_lower(board: BoardSpec) -> None:
    cam = look_at_camera(board, SIZE, tilt_deg=20.0, tilt_azimuth_deg=30.0, roll_deg=60.0,
                         hfov_deg=55.0, fill=0.7)
    img = _photo(board, cam, seed=2)
    quad = find_board_quad(img)
    assert not isinstance(quad, Failure)
    gray = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), np.uint8)
    res = orient_quad(gray, quad, make_template(board))
    assert not isinstance(res, Failure)
    pose, score = res
    assert _corner_error(pose, cam, board) < 2.0
    scores = sorted(score_order(gray, p, make_template(board))
                    for p in order_candidates(quad, (board.width_mm, board.height_mm)))
    assert scores[-1] == pytest.approx(score)
    assert scores[-1] > scores[-2] + 0.2


def test_non_square_board_without_spec() -> None:
    spec = board_from_dict({
        "name": "wide", "width_mm": 300, "height_mm": 180,
        "components": [
            {"id": "P01", "kind": "peg", "shape": {"circle": {"center": [60, 60], "radius": 6}}},
            {"id": "K01", "kind": "connector",
             "shape": {"rect": {"center": [200, 120], "size": [30, 20]}}},
        ],
    })
    cam = look_at_camera(spec, SIZE, tilt_deg=12.0, tilt_azimuth_deg=0.0, roll_deg=8.0,
                         hfov_deg=60.0, fill=0.7)
    img = _photo(spec, cam, seed=4)
    quad = find_board_quad(img)
    assert not isinstance(quad, Failure)
    pose = free_orientation(quad, (spec.width_mm, spec.height_mm))
    # Barely rolled: the free orientation puts (0, 0) at the lower left, as the camera does.
    assert _corner_error(pose, cam, spec) < 2.0
    with_spec = find_board(img, spec)
    assert isinstance(with_spec, BoardPose)
    assert _corner_error(with_spec, cam, spec) < 2.0


def test_pose_from_corners_round_trip(board: BoardSpec) -> None:
    corners = np.array([[100.0, 600.0], [700.0, 620.0], [650.0, 50.0], [120.0, 80.0]])
    pose = pose_from_corners(corners, (board.width_mm, board.height_mm))
    assert np.allclose(pose.mm_to_px(_corners_mm(board)), corners, atol=1e-6)
    pts = np.array([[10.0, 20.0], [200.0, 300.0]])
    assert np.allclose(pose.px_to_mm(pose.mm_to_px(pts)), pts, atol=1e-6)
