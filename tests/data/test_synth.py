"""Synthetic scenes: camera geometry, cable invariants, rendering and ground truth."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import shapely

from data.board import BoardSpec, load_board, shape_geometry
from data.cable_gen import LENGTH_RANGE_MM, count_crossings, path_length, tunnels_passed
from data.camera import FILL_RANGE, MAX_TILT_DEG, board_inside
from data.synth import (
    CABLE_COLOURS,
    SynthError,
    project_ellipse,
    random_cable,
    random_camera,
    render_scene,
    scene_truth,
)

SMALL = (320, 240)


@pytest.fixture(scope="module")
def board() -> BoardSpec:
    return load_board("nist-atb3")


def _corners(board: BoardSpec) -> np.ndarray:
    return np.array([[0.0, 0.0], [board.width_mm, 0.0],
                     [board.width_mm, board.height_mm], [0.0, board.height_mm]])


def test_same_seed_same_scene_other_seed_other_scene(board: BoardSpec) -> None:
    a = render_scene(board, np.random.default_rng(11), size=SMALL)
    b = render_scene(board, np.random.default_rng(11), size=SMALL)
    c = render_scene(board, np.random.default_rng(12), size=SMALL)
    assert np.array_equal(a.image, b.image)
    assert np.array_equal(a.path_mm, b.path_mm)
    assert a.jpeg == b.jpeg
    assert a.path_mm.shape != c.path_mm.shape or not np.allclose(a.path_mm, c.path_mm)


@pytest.mark.parametrize("seed", range(12))
def test_cable_length_and_clearance(board: BoardSpec, seed: int) -> None:
    rng = np.random.default_rng(seed)
    width = rng.uniform(4.0, 8.0)
    path = random_cable(board, rng, width_mm=width)
    assert path.ndim == 2
    assert path.shape[1] == 2
    assert LENGTH_RANGE_MM[0] - 1e-6 <= path_length(path) <= LENGTH_RANGE_MM[1] + 1e-6
    line = shapely.LineString(path)
    for comp in board.components:
        if comp.tunnel is None:
            assert shapely.distance(line, shape_geometry(comp.shape)) >= width / 2, comp.id


def test_given_length_is_kept(board: BoardSpec) -> None:
    path = random_cable(board, np.random.default_rng(3), 420.0)
    assert path_length(path) == pytest.approx(420.0, abs=1e-6)


@pytest.mark.parametrize("seed", range(6))
def test_tunnel_passes_run_straight_through_both_entrances(board: BoardSpec, seed: int) -> None:
    path = random_cable(board, np.random.default_rng(seed), tunnels=2)
    passed = tunnels_passed(board, path)
    assert len(passed) == 2
    for cid in passed:
        comp = board.component(cid)
        assert comp.tunnel is not None
        for ent in comp.tunnel.entrances:
            assert np.min(np.hypot(*(path - np.asarray(ent)).T)) < 1e-9
        # Inside the component the cable lies on the line through the entrances.
        a, b = (np.asarray(e) for e in comp.tunnel.entrances)
        inside = path[shapely.contains_xy(shape_geometry(comp.shape), path[:, 0], path[:, 1])]
        u = (b - a) / np.linalg.norm(b - a)
        off = (inside - a) @ np.array([-u[1], u[0]])
        assert np.all(np.abs(off) < 1e-6)


def test_no_tunnels_when_asked(board: BoardSpec) -> None:
    for seed in range(4):
        path = random_cable(board, np.random.default_rng(seed), tunnels=0)
        assert tunnels_passed(board, path) == ()


def test_cable_stays_in_region(board: BoardSpec) -> None:
    region = shapely.box(0.0, 0.0, board.width_mm, board.height_mm)
    path = random_cable(board, np.random.default_rng(5), width_mm=6.0, region=region)
    assert np.all(path >= 3.0 - 1e-9)
    assert np.all(path <= board.width_mm - 3.0 + 1e-9)


def test_count_crossings() -> None:
    t = np.linspace(0, 2 * math.pi * 1.2, 200)
    loop = np.stack([t * 10 + 30 * np.sin(t), -30 * np.cos(t)], axis=1)
    assert count_crossings(loop) == 1
    assert count_crossings(np.stack([t, t**2], axis=1)) == 0
    zigzag = np.array([[0, 0], [10, 10], [10, 0], [0, 10]], dtype=float)
    assert count_crossings(zigzag) == 1


@pytest.mark.parametrize("seed", range(30))
def test_random_camera_sees_the_whole_board_tilted_at_most_30(board: BoardSpec,
                                                              seed: int) -> None:
    rng = np.random.default_rng(seed)
    cam = random_camera(board, rng, difficulty=1.0)
    assert 0.0 <= cam.tilt_deg <= MAX_TILT_DEG + 1e-9
    assert board_inside(cam, board, margin=0.0)
    px = cam.project(_corners(board))
    span = px.max(axis=0) - px.min(axis=0)
    fill = max(span[0] / cam.size[0], span[1] / cam.size[1])
    assert FILL_RANGE[0] - 0.03 <= fill <= FILL_RANGE[1] + 0.03
    # Not mirrored: the board's counter-clockwise corners stay counter-clockwise on screen,
    # which with the image y pointing down is a negative shoelace area.
    x, y = px[:, 0], px[:, 1]
    assert float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) < 0


def test_homography_matches_projection(board: BoardSpec) -> None:
    cam = random_camera(board, np.random.default_rng(4), difficulty=1.0)
    pts = np.random.default_rng(0).uniform(-50, 430, (20, 2))
    q = np.concatenate([pts, np.ones((20, 1))], axis=1) @ cam.H_mm_to_px.T
    np.testing.assert_allclose(q[:, :2] / q[:, 2:], cam.project(pts), atol=1e-6)
    np.testing.assert_allclose(cam.backproject(cam.project(pts)), pts, atol=1e-6)


def test_project_ellipse_maps_boundary_points(board: BoardSpec) -> None:
    cam = random_camera(board, np.random.default_rng(8), difficulty=1.0)
    centre, axes, angle = (120.0, 80.0), (18.0, 7.0), 35.0
    t = np.linspace(0, 2 * math.pi, 50, endpoint=False)
    a = math.radians(angle)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    pts = np.stack([axes[0] * np.cos(t), axes[1] * np.sin(t)], 1) @ rot.T + centre
    px = cam.project(pts)
    (cx, cy), (ma, mi), ang = project_ellipse(cam.H_mm_to_px, centre, axes, angle)
    assert ma >= mi > 0
    b = math.radians(ang)
    d = px - [cx, cy]
    u = d @ np.array([math.cos(b), math.sin(b)])
    v = d @ np.array([-math.sin(b), math.cos(b)])
    np.testing.assert_allclose((u / ma) ** 2 + (v / mi) ** 2, 1.0, atol=1e-6)


def test_scene_image_mask_and_truth(board: BoardSpec) -> None:
    scene = render_scene(board, np.random.default_rng(21), size=SMALL, tunnels=1)
    W, H = SMALL
    assert scene.image.shape == (H, W, 3)
    assert scene.image.dtype == np.uint8
    assert scene.visible.shape == (H, W)
    assert scene.visible.dtype == np.bool_
    assert scene.visible.any()
    decoded = cv2.imdecode(np.frombuffer(scene.jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(decoded, scene.image)
    truth = json.loads(json.dumps(scene_truth(scene)))
    assert truth == scene_truth(scene)
    np.testing.assert_allclose(truth["board_corners_px"], scene.camera.project(_corners(board)),
                               atol=1e-3)
    assert truth["image_size"] == [W, H]
    assert len(truth["components"]) == len(board.components)
    assert truth["difficulty"]["tilt_deg"] <= MAX_TILT_DEG
    assert truth["difficulty"]["tunnels"] == 1
    assert truth["cable"]["color"] in CABLE_COLOURS
    assert 4.0 <= truth["cable"]["width_mm"] <= 8.0
    np.testing.assert_allclose(truth["cable"]["centreline_px"],
                               scene.camera.project(np.asarray(truth["cable"]["centreline_mm"])),
                               atol=2e-2)
    for comp, d in zip(board.components, truth["components"], strict=True):
        centre = scene.camera.project(np.array([comp.shape.center]))[0]
        if d["shape"] == "rect":
            assert len(d["corners_px"]) == 4
            np.testing.assert_allclose(np.mean(d["corners_px"], axis=0), centre, atol=0.5)
        else:
            # A projected circle's centre moves off the projected centre only a little.
            np.testing.assert_allclose(d["center_px"], centre, atol=1.0)


def test_visible_mask_follows_the_cable_and_hides_under_tunnels(board: BoardSpec) -> None:
    scene = render_scene(board, np.random.default_rng(2), size=(640, 480), tunnels=2)
    ys, xs = np.nonzero(scene.visible)
    seg = shapely.LineString(scene.path_px)
    dist = shapely.distance(seg, shapely.points(np.stack([xs, ys], axis=1)))
    radius = scene.width_mm / 2 * 2.0  # px per mm is well under 2 at this size
    assert float(dist.max()) <= radius + 1.0
    for cid in scene.tags.tunnel_ids:
        comp = board.component(cid)
        cx, cy = np.rint(scene.camera.project(np.array([comp.shape.center]))[0]).astype(int)
        assert not scene.visible[cy, cx]


def test_cable_ends_are_cut_flat_at_the_true_ends(board: BoardSpec) -> None:
    # A straight cable across open board: no drawn pixel lies beyond either end of the true
    # centreline (a round cap would reach a radius, 3-6 px here, beyond it).
    path = np.stack([np.linspace(60.0, 320.0, 53), np.full(53, 60.0)], axis=1)
    scene = render_scene(board, np.random.default_rng(4), path_mm=path, difficulty=0.0)
    ys, xs = np.nonzero(scene.visible)
    pix = np.stack([xs, ys], axis=1).astype(np.float64)
    for end, inner in ((scene.path_px[0], scene.path_px[1]),
                       (scene.path_px[-1], scene.path_px[-2])):
        out = (end - inner) / np.hypot(*(end - inner))
        beyond = (pix - end) @ out
        assert float(beyond.max()) <= 1.0
        assert float(beyond.max()) >= -1.0  # and the cable does reach its end


def test_cable_colour_shows_in_the_image(board: BoardSpec) -> None:
    scene = render_scene(board, np.random.default_rng(6), size=(640, 480), color="red",
                         difficulty=0.0)
    core = cv2.erode(scene.visible.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    b, g, r = scene.image[core].astype(float).mean(axis=0)
    assert r > g + 40
    assert r > b + 40


def test_bad_options_raise(board: BoardSpec) -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(SynthError, match="difficulty"):
        render_scene(board, rng, size=SMALL, difficulty=1.5)
    with pytest.raises(SynthError, match="'teal'"):
        render_scene(board, rng, size=SMALL, color="teal")
    with pytest.raises(SynthError, match="size"):
        render_scene(board, rng, size=(32, 32))
