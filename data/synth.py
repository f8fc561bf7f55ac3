"""Synthetic photo-like scenes of a board with a cable, and their ground truth.

``render_scene`` draws a random camera (tilt up to 30 degrees, any roll, the board filling
40-90 % of the frame), a random cable (300-500 mm, around the posts, sometimes through
tunnels, sometimes crossing itself, partly on the table), and paints the scene: a wood or
plain table, a light board with shaded components and soft shadows, a cylinder-shaded
cable hidden under the tunnels, uneven lighting, blur, sensor noise and JPEG artefacts.
``scene_truth`` gives the JSON-ready ground truth. Deterministic for a given generator.
See docs/synthetic.md for what varies and the ranges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import shapely

from data.board import BoardSpec, Circle, Ellipse, Rect, shape_outline
from data.cable_gen import (
    OFF_BOARD_MM,
    count_crossings,
    path_length,
    random_cable,
    tunnels_passed,
)
from data.camera import Camera, board_corners, random_camera
from data.errors import CableRoutingError
from data.render import (
    CABLE_COLOURS,
    Light,
    board_textures,
    cable_shadow,
    camera_effects,
    draw_cable,
    lighting_gain,
    table_texture,
    tex_from_mm,
)

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "CABLE_COLOURS",
    "Camera",
    "Scene",
    "SceneTags",
    "SynthError",
    "project_ellipse",
    "random_cable",
    "random_camera",
    "render_scene",
    "scene_truth",
]

#: Cable width range, mm.
WIDTH_RANGE_MM = (4.0, 8.0)
#: Pixels kept free between the cable and the image border.
_BORDER_PX = 8.0


class SynthError(CableRoutingError, ValueError):
    """A synthetic-scene option is invalid; the message names the value."""


@dataclass(frozen=True)
class SceneTags:
    """What makes a scene hard.

    Attributes:
        level: the difficulty drawn or given, 0..1 (scales tilt, roll, lighting, blur, noise).
        tilt_deg: angle between the optical axis and the board normal.
        crossings: times the cable crosses itself.
        tunnels: tunnels the cable runs through.
        tunnel_ids: their component ids, in board order.
    """

    level: float
    tilt_deg: float
    crossings: int
    tunnels: int
    tunnel_ids: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class Scene:
    """A rendered scene and what is true about it.

    Attributes:
        board: the board drawn.
        image: (H, W, 3) uint8 BGR.
        camera: the camera that took it (board frame mm -> pixels).
        path_mm: (N, 2) float64 cable centreline, board frame, mm, one end to the other.
        path_px: (N, 2) float64 the same points in pixels (x, y).
        color: the cable colour's name (a key of ``CABLE_COLOURS``).
        width_mm: the cable's diameter, mm.
        visible: (H, W) bool, True where the cable is seen (not under a tunnel).
        tags: the difficulty tags.
        jpeg: the JPEG file whose decoding is ``image`` (write it as is: no second loss).
    """

    board: BoardSpec
    image: npt.NDArray[np.uint8]
    camera: Camera
    path_mm: FloatArray
    path_px: FloatArray
    color: str
    width_mm: float
    visible: npt.NDArray[np.bool_]
    tags: SceneTags
    jpeg: bytes


def _visible_region(cam: Camera) -> shapely.Geometry:
    """Return the board-plane polygon (mm) seen inside the image, ``_BORDER_PX`` inset."""
    W, H = cam.size
    b = _BORDER_PX
    px = np.array([[b, b], [W - 1 - b, b], [W - 1 - b, H - 1 - b], [b, H - 1 - b]])
    return shapely.Polygon(cam.backproject(px))


def _local_scale(cam: Camera, pts_mm: FloatArray) -> FloatArray:
    """Return (N,) float64 image pixels per mm at each board point (geometric mean of axes)."""
    p = cam.project(pts_mm)
    gx = np.hypot(*(cam.project(pts_mm + np.array([0.5, 0.0])) - p).T) / 0.5
    gy = np.hypot(*(cam.project(pts_mm + np.array([0.0, 0.5])) - p).T) / 0.5
    out: FloatArray = np.sqrt(gx * gy)
    return out


def _image_dir(cam: Camera, at_mm: FloatArray, dir_mm: FloatArray) -> FloatArray:
    """Return the (2,) image direction (unit) of board direction ``dir_mm`` at ``at_mm``."""
    p = cam.project(np.stack([at_mm, at_mm + 10.0 * dir_mm]))
    d = p[1] - p[0]
    out: FloatArray = d / max(float(np.linalg.norm(d)), 1e-9)
    return out


def render_scene(board: BoardSpec, rng: np.random.Generator, *,
                 size: tuple[int, int] = (1280, 720), difficulty: float | None = None,
                 tunnels: int | None = None, color: str | None = None,
                 path_mm: FloatArray | None = None) -> Scene:
    """Render one random scene of ``board``.

    Args:
        size: image (W, H) in pixels.
        difficulty: 0..1, or None to draw it uniformly.
        tunnels: how many tunnels the cable passes (0-2), or None for random.
        color: the cable colour (a key of ``CABLE_COLOURS``), or None for random.
        path_mm: (N, 2) float64 the cable centreline in board mm to draw (e.g. a simulator's
            state), or None for a random cable.

    Raises:
        SynthError: for a size under 64 px, a difficulty outside [0, 1], or an unknown
            colour.
    """
    W, H = size
    if W < 64 or H < 64:
        raise SynthError(f"size: expected at least 64x64 pixels, got {size!r}")
    if difficulty is not None and not 0.0 <= difficulty <= 1.0:
        raise SynthError(f"difficulty: expected a number in [0, 1], got {difficulty!r}")
    if color is not None and color not in CABLE_COLOURS:
        raise SynthError(f"color: unknown cable colour {color!r}; expected one of "
                         f"{', '.join(map(repr, sorted(CABLE_COLOURS)))}")
    level = float(rng.uniform()) if difficulty is None else float(difficulty)
    cam = random_camera(board, rng, level, size)
    light = Light(rng.uniform(0.0, 2 * math.pi), math.radians(rng.uniform(45.0, 75.0)))
    centre = np.array([board.width_mm / 2, board.height_mm / 2])

    drawn = str(rng.choice(sorted(CABLE_COLOURS)))
    color = drawn if color is None else color
    width = float(rng.uniform(*WIDTH_RANGE_MM))
    board_area = shapely.box(0.0, 0.0, board.width_mm, board.height_mm)
    region = shapely.intersection(
        shapely.buffer(board_area, OFF_BOARD_MM, join_style="mitre"), _visible_region(cam))
    if path_mm is None:
        path_mm = random_cable(board, rng, width_mm=width, region=region, tunnels=tunnels,
                               loop_prob=0.2 + 0.4 * level)
    else:
        path_mm = np.asarray(path_mm, dtype=np.float64)
    path_px = cam.project(path_mm)

    # Board texture at about the image's own resolution, so warping does not alias.
    corners = board_corners(board)
    s = float(np.clip(math.ceil(2.0 * float(_local_scale(cam, corners).max())) / 2, 1.0, 3.0))
    base, over = board_textures(board, rng, s, light)
    M = cam.H_mm_to_px @ np.linalg.inv(tex_from_mm(board, s))
    warped = cv2.warpPerspective(base, M, size, flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
    alpha = warped[..., 3].astype(np.float32) * np.float32(1 / 255)
    img = table_texture(rng, size).astype(np.float32)
    # The board's own soft shadow on the table (it is ~10 mm thick), blurred at 1/4 size.
    off = cam.project(np.stack([centre, centre + light.shadow_mm(10.0)]))
    small = cv2.resize(alpha, (W // 4, H // 4), interpolation=cv2.INTER_AREA)
    shift = np.array([[1, 0, (off[1, 0] - off[0, 0]) / 4], [0, 1, (off[1, 1] - off[0, 1]) / 4]],
                     dtype=np.float32)
    drop = cv2.resize(cv2.GaussianBlur(cv2.warpAffine(small, shift, (W // 4, H // 4)), (0, 0),
                                       1.0), size, interpolation=cv2.INTER_LINEAR)
    keep = (1.0 - alpha) * (1.0 - 0.45 * drop)
    img = img * keep[..., None] + warped[..., :3].astype(np.float32) * alpha[..., None]

    radius_px = 0.5 * width * _local_scale(cam, path_mm)
    light_dir = np.array([math.cos(light.azimuth), math.sin(light.azimuth)])
    light_px = _image_dir(cam, centre, light_dir)
    shadow_px = cam.project(np.stack([centre, centre + light.shadow_mm(width)]))
    cable_shadow(img, path_px, radius_px, shadow_px[1] - shadow_px[0], rng.uniform(0.3, 0.5))
    cover = draw_cable(img, path_px, radius_px, CABLE_COLOURS[color], light_px,
                       light.elevation, rng)

    top = cv2.warpPerspective(over, M, size, flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
    a_top = top[..., 3]
    visible = cover > 0.5
    ys, xs = np.nonzero(a_top)
    if len(xs):  # composite the tunnels only where they are
        roi = np.s_[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
        a = a_top[roi].astype(np.float32)[..., None] * np.float32(1 / 255)
        img[roi] = img[roi] * (1 - a) + top[roi][..., :3].astype(np.float32) * a
        visible[roi] &= a_top[roi] < 128

    img *= lighting_gain(rng, size, level)
    image, jpeg = camera_effects(img, rng, level)
    passed = tunnels_passed(board, path_mm)
    tags = SceneTags(level=level, tilt_deg=cam.tilt_deg, crossings=count_crossings(path_mm),
                     tunnels=len(passed), tunnel_ids=passed)
    return Scene(board, image, cam, path_mm, path_px, color, width, visible, tags, jpeg)


def project_ellipse(H: FloatArray, center: tuple[float, float], semi_axes: tuple[float, float],
                    angle_deg: float) -> tuple[tuple[float, float], tuple[float, float], float]:
    """Map an ellipse through the (3, 3) homography ``H`` exactly (as a conic).

    Args:
        center, semi_axes, angle_deg: the ellipse in the source frame; ``angle_deg`` is the
            angle of the first semi-axis from the source x axis.

    Returns:
        (centre, (major, minor) semi-axes, angle_deg of the major axis from the target x
        axis in [0, 180)), in the target frame. For board mm -> pixels the angle is measured
        from the image x axis towards +y (down), as ``cv2.ellipse`` takes it.
    """
    a, b = semi_axes
    t = math.radians(angle_deg)
    rot = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    Q = rot @ np.diag([1 / a**2, 1 / b**2]) @ rot.T
    c = np.asarray(center, dtype=np.float64)
    C = np.zeros((3, 3))
    C[:2, :2] = Q
    C[:2, 2] = C[2, :2] = -Q @ c
    C[2, 2] = c @ Q @ c - 1.0
    Hi = np.linalg.inv(H)
    C2 = Hi.T @ C @ Hi
    Q2 = C2[:2, :2]
    c2 = -np.linalg.solve(Q2, C2[:2, 2])
    k = c2 @ Q2 @ c2 - C2[2, 2]
    vals, vecs = np.linalg.eigh(Q2 / k)
    major, minor = 1 / math.sqrt(vals[0]), 1 / math.sqrt(vals[1])
    ang = math.degrees(math.atan2(vecs[1, 0], vecs[0, 0])) % 180.0
    return (float(c2[0]), float(c2[1])), (major, minor), ang


def _r(a: FloatArray | list[float], nd: int = 3) -> Any:
    return np.round(np.asarray(a, dtype=np.float64), nd).tolist()


def scene_truth(scene: Scene) -> dict[str, Any]:
    """Return the scene's ground truth as a JSON-ready dict (pixels are (x, y), mm board frame).

    Keys: ``board``, ``image_size`` [W, H], ``board_corners_px`` (corners (0, 0), (W, 0),
    (W, H), (0, H)), ``components`` (id, kind, tunnel, and for circles and ellipses
    ``center_px``, ``semi_axes_px`` [major, minor] and ``angle_deg`` as ``cv2.ellipse`` takes
    it; for rects ``corners_px`` in the spec's counter-clockwise order; for tunnels
    ``entrances_px``), ``cable`` (color, width_mm, length_mm, centreline_px, centreline_mm,
    visible_px), ``camera`` (K, R, t, size, H_mm_to_px) and ``difficulty``.
    """
    cam, board = scene.camera, scene.board
    Hm = cam.H_mm_to_px
    corners = board_corners(board)
    comps: list[dict[str, Any]] = []
    for comp in board.components:
        shape = comp.shape
        d: dict[str, Any] = {"id": comp.id, "kind": comp.kind.value,
                             "tunnel": comp.tunnel is not None}
        if isinstance(shape, Rect):
            d["shape"] = "rect"
            d["center_px"] = _r(cam.project(np.array([shape.center]))[0])
            d["corners_px"] = _r(cam.project(shape_outline(shape)))
        else:
            if isinstance(shape, Circle):
                d["shape"] = "circle"
                axes, ang = (shape.radius, shape.radius), 0.0
            else:
                assert isinstance(shape, Ellipse)
                d["shape"] = "ellipse"
                axes, ang = shape.semi_axes, shape.angle_deg
            c, ax, a = project_ellipse(Hm, shape.center, axes, ang)
            d["center_px"], d["semi_axes_px"], d["angle_deg"] = _r(list(c)), _r(list(ax)), \
                round(a, 3)
        if comp.tunnel is not None:
            d["entrances_px"] = _r(cam.project(np.array(comp.tunnel.entrances, dtype=float)))
        comps.append(d)
    W, H = cam.size
    return {
        "board": board.name,
        "image_size": [W, H],
        "board_corners_px": _r(cam.project(corners)),
        "components": comps,
        "cable": {
            "color": scene.color,
            "width_mm": round(scene.width_mm, 3),
            "length_mm": round(path_length(scene.path_mm), 3),
            "centreline_px": _r(scene.path_px),
            "centreline_mm": _r(scene.path_mm),
            "visible_px": int(np.count_nonzero(scene.visible)),
        },
        "camera": {"K": _r(cam.K, 6), "R": _r(cam.R, 9), "t": _r(cam.t, 6),
                   "size": [W, H], "H_mm_to_px": _r(Hm, 9)},
        "difficulty": {"level": round(scene.tags.level, 4),
                       "tilt_deg": round(scene.tags.tilt_deg, 3),
                       "crossings": scene.tags.crossings, "tunnels": scene.tags.tunnels,
                       "tunnel_ids": list(scene.tags.tunnel_ids)},
    }
