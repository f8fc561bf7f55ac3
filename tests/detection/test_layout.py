"""Layout by rectangle and ellipse detection: shapes, matching, residuals, detect mode."""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt
import pytest

from data.board import BoardSpec, Circle, Ellipse, Rect, board_from_dict, load_board, shape_outline
from data.camera import Camera, look_at_camera
from data.render import Light, board_textures, table_texture, tex_from_mm
from data.synth import render_scene
from data.types import BoardPose, Failure, FailureReason, Layout
from detection.board import find_board, rect_to_board
from detection.layout import (
    DetectedShape,
    ShapeKind,
    detect_components,
    detect_layout,
    detect_layout_free,
    layout_from_shapes,
    match_components,
    shapes_from_mask,
    shapes_from_score,
    spec_from_shapes,
)

U8 = npt.NDArray[np.uint8]
SIZE = (1280, 720)


@pytest.fixture(scope="module")
def board() -> BoardSpec:
    return load_board("nist-atb3")


def _photo(board: BoardSpec, cam: Camera, seed: int) -> U8:
    """Paint the table and the board (with its shaded components and shadows) seen by cam."""
    rng = np.random.default_rng(seed)
    img = table_texture(rng, SIZE).astype(np.float32)
    base, over = board_textures(board, rng, 2.0, Light(1.0, math.radians(50.0)))
    M = cam.H_mm_to_px @ np.linalg.inv(tex_from_mm(board, 2.0))
    for tex in (base, over):
        warped = cv2.warpPerspective(tex, M, SIZE, flags=cv2.INTER_LINEAR)
        a = warped[..., 3:4].astype(np.float32) / 255.0
        img = img * (1 - a) + warped[..., :3].astype(np.float32) * a
    return np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)


def _true_errors_mm(layout: Layout, shapes: list[DetectedShape], pose: BoardPose,
                    cam: Camera, board: BoardSpec) -> dict[str, float]:
    """Map each matched detection to mm through the true camera; return its error vs spec."""
    matches = match_components(shapes, board)
    inv = np.linalg.inv(cam.H_mm_to_px)
    out = {}
    for cid, k in matches.items():
        px = pose.mm_to_px(np.array([shapes[k].center_mm]))[0]
        q = inv @ np.array([px[0], px[1], 1.0])
        out[cid] = float(np.hypot(*(q[:2] / q[2] - board.component(cid).shape.center)))
    return out


@pytest.mark.parametrize(("tilt", "roll", "seed"), [(30.0, 90.0, 1), (20.0, 180.0, 2),
                                                    (5.0, -30.0, 3)])
def test_every_component_found_within_1mm(board: BoardSpec, tilt: float, roll: float,
                                          seed: int) -> None:
    cam = look_at_camera(board, SIZE, tilt_deg=tilt, tilt_azimuth_deg=120.0, roll_deg=roll,
                         hfov_deg=55.0, fill=0.8)
    img = _photo(board, cam, seed)
    pose = find_board(img, board)
    assert isinstance(pose, BoardPose)
    shapes, score = detect_components(img, pose, (board.width_mm, board.height_mm))
    layout = layout_from_shapes(shapes, pose, board, score)
    assert isinstance(layout, Layout), layout
    assert layout.missing == ()
    assert set(layout.residuals_mm) == {c.id for c in board.components}
    assert max(layout.residuals_mm.values()) < 1.0
    errs = _true_errors_mm(layout, shapes, pose, cam, board)
    assert max(errs.values()) < 1.0
    # The refined pose is still within 2 px of the true corners.
    true_corners = cam.project(np.array([[0.0, 0.0], [380.0, 0.0], [380.0, 380.0],
                                         [0.0, 380.0]]))
    assert np.hypot(*(layout.pose.corners_px - true_corners).T).max() < 2.0


def test_synthetic_scene_layout(board: BoardSpec) -> None:
    scene = render_scene(board, np.random.default_rng(8), difficulty=0.4)
    pose = find_board(scene.image, board)
    assert isinstance(pose, BoardPose)
    layout = detect_layout(scene.image, pose, board, ignore=scene.visible)
    assert isinstance(layout, Layout), layout
    assert len(layout.missing) <= 1
    assert np.median(list(layout.residuals_mm.values())) < 0.6


def test_detect_mode_builds_a_valid_spec(board: BoardSpec) -> None:
    cam = look_at_camera(board, SIZE, tilt_deg=10.0, tilt_azimuth_deg=0.0, roll_deg=0.0,
                         hfov_deg=55.0, fill=0.8)
    img = _photo(board, cam, 4)
    pose = find_board(img, board)
    assert isinstance(pose, BoardPose)
    layout = detect_layout_free(img, pose, (board.width_mm, board.height_mm))
    spec = layout.board
    again = board_from_dict(spec.to_dict())  # valid: raises otherwise
    assert len(again.components) == len(spec.components)
    assert abs(len(spec.components) - len(board.components)) <= 3
    pegs = [c for c in spec.components if c.kind.value == "peg"]
    assert len(pegs) >= 12
    assert all(isinstance(c.shape, Circle) for c in pegs)
    assert all(abs(c.shape.radius - 6.0) < 1.5 for c in pegs if isinstance(c.shape, Circle))
    # every true peg has a detected peg near it
    for c in board.components:
        if isinstance(c.shape, Circle):
            d = min(np.hypot(*(np.array(p.shape.center) - c.shape.center)) for p in pegs)
            assert d < 2.0, c.id


def _mask_with(shapes: list[Circle | Rect | Ellipse], s: float = 2.0) -> U8:
    size = (200.0, 120.0)
    to_rect = np.linalg.inv(rect_to_board(size, s))
    mask = np.zeros((round(size[1] * s), round(size[0] * s)), np.uint8)

    for sh in shapes:
        pts = shape_outline(sh, sides=128)
        uv = np.c_[pts, np.ones(len(pts))] @ to_rect.T
        cv2.fillPoly(mask, [np.round(uv[:, :2] * 16).astype(np.int32)], 255, cv2.LINE_8,
                     shift=4)
    return mask


def test_fit_rect_ellipse_circle() -> None:
    truth: list[Circle | Rect | Ellipse] = [Rect((40.0, 60.0), (40.0, 14.0), 25.0),
                                            Ellipse((110.0, 50.0), (16.0, 9.0), -35.0),
                                            Circle((165.0, 80.0), 7.0)]
    found = shapes_from_mask(_mask_with(truth), (200.0, 120.0))
    assert sorted(f.kind for f in found) == sorted([ShapeKind.RECT, ShapeKind.ELLIPSE,
                                                    ShapeKind.CIRCLE])
    by_kind = {f.kind: f for f in found}
    r = by_kind[ShapeKind.RECT].shape
    assert isinstance(r, Rect)
    assert np.allclose(r.center, (40.0, 60.0), atol=0.3)
    assert np.allclose(r.size, (40.0, 14.0), atol=1.0)  # 2 px at 2 px/mm
    assert abs(r.angle_deg - 25.0) < 1.5
    e = by_kind[ShapeKind.ELLIPSE].shape
    assert isinstance(e, Ellipse)
    assert np.allclose(e.center, (110.0, 50.0), atol=0.3)
    assert np.allclose(e.semi_axes, (16.0, 9.0), atol=0.6)
    assert abs(e.angle_deg + 35.0) < 2.0
    c = by_kind[ShapeKind.CIRCLE].shape
    assert isinstance(c, Circle)
    assert np.allclose(c.center, (165.0, 80.0), atol=0.3)
    assert abs(c.radius - 7.0) < 0.5


def _det(kind: ShapeKind, shape: Circle | Rect | Ellipse, area: float = 100.0) -> DetectedShape:
    return DetectedShape(kind, shape, shape.center, area, 1.0)


@pytest.mark.parametrize(("grow_px", "half_deg"), [(5, 20), (5, 60), (8, 40)])
def test_peg_with_a_hard_edged_shadow_is_still_a_circle(grow_px: int, half_deg: int) -> None:
    # A peg (6.5 mm radius at 2 px/mm) with a wedge of darker shadow as sharp as itself: the
    # largest sharp level set takes the wedge in and fits no shape; the next one is the peg.
    dark = np.zeros((120, 120), np.float32)
    cv2.circle(dark, (60, 60), 13, 0.9, -1, cv2.LINE_AA)
    wedge = np.zeros_like(dark)
    cv2.ellipse(wedge, (60, 60), (13 + grow_px, 13 + grow_px), 0, -half_deg, half_deg, 0.5, -1,
                cv2.LINE_AA)
    shapes = shapes_from_score(np.maximum(dark, wedge), (60.0, 60.0))
    assert [s.kind for s in shapes] == [ShapeKind.CIRCLE]
    assert isinstance(shapes[0].shape, Circle)
    # pixel (60, 60) is board (30.25, 29.75) mm: pixel centres, y up
    assert np.hypot(*(np.array(shapes[0].center_mm) - (30.25, 29.75))) < 0.3
    assert abs(shapes[0].shape.radius - 6.5) < 0.5


def test_matching_gates_and_prefers_the_same_kind() -> None:
    spec = board_from_dict({
        "name": "m", "width_mm": 200, "height_mm": 100,
        "components": [
            {"id": "P01", "kind": "peg", "shape": {"circle": {"center": [50, 50], "radius": 6}}},
            {"id": "K01", "kind": "connector",
             "shape": {"rect": {"center": [70, 50], "size": [10, 10]}}},
            {"id": "P02", "kind": "peg",
             "shape": {"circle": {"center": [170, 50], "radius": 6}}},
        ],
    })
    dets = [_det(ShapeKind.RECT, Rect((62.0, 50.0), (10.0, 10.0))),  # between P01 and K01
            _det(ShapeKind.CIRCLE, Circle((58.0, 50.0), 6.0)),
            _det(ShapeKind.CIRCLE, Circle((140.0, 50.0), 6.0))]  # 30 mm from P02: no match
    m = match_components(dets, spec)
    assert m == {"P01": 1, "K01": 0}


def test_spec_from_shapes_drops_overlaps_and_off_board() -> None:
    dets = [_det(ShapeKind.CIRCLE, Circle((50.0, 50.0), 6.0), 113.0),
            _det(ShapeKind.CIRCLE, Circle((54.0, 50.0), 5.0), 78.0),  # overlaps the first
            _det(ShapeKind.RECT, Rect((197.0, 50.0), (20.0, 10.0))),  # sticks out
            _det(ShapeKind.ELLIPSE, Ellipse((120.0, 30.0), (12.0, 6.0), 10.0)),
            _det(ShapeKind.BLOB, Rect((150.0, 70.0), (20.0, 10.0))),  # no shape fitted
            _det(ShapeKind.RECT, Rect((100.0, 80.0), (20.0, 10.0), 30.0))]
    spec = spec_from_shapes(dets, (200.0, 100.0))
    assert [(c.id, c.kind.value) for c in spec.components] == [
        ("K01", "connector"), ("P01", "peg"), ("E01", "guide")]
    assert board_from_dict(spec.to_dict()).components == spec.components


def test_wrong_spec_is_a_mismatch(board: BoardSpec) -> None:
    cam = look_at_camera(board, SIZE, tilt_deg=5.0, tilt_azimuth_deg=0.0, roll_deg=0.0,
                         hfov_deg=55.0, fill=0.8)
    img = _photo(board, cam, 6)
    other = board_from_dict({
        "name": "other", "width_mm": 380, "height_mm": 380,
        "components": [{"id": f"P{i:02d}", "kind": "peg",
                        "shape": {"circle": {"center": [30 + 40 * i, 30 + 35 * i], "radius": 6}}}
                       for i in range(9)],
    })
    pose = find_board(img, board)
    assert isinstance(pose, BoardPose)
    res = detect_layout(img, pose, other)
    assert isinstance(res, Failure)
    assert res.reason is FailureReason.LAYOUT_MISMATCH
