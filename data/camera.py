"""A pinhole camera looking at the board plane, and random cameras for synthetic scenes.

World frame = board frame: millimetres, origin at the board's lower-left corner, x right,
y up, z out of the board (towards the camera). Camera frame: x right and y down in the
image, z along the optical axis. Pixels: (x = column, y = row), integer values at pixel
centres (OpenCV convention). No lens distortion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from data.board import BoardSpec
from data.types import BoardPose

FloatArray = npt.NDArray[np.float64]

#: Largest camera tilt (angle between the optical axis and the board normal), degrees.
MAX_TILT_DEG = 30.0
#: Range of the board's share of the frame: max(bbox width / W, bbox height / H).
FILL_RANGE = (0.4, 0.9)
#: Horizontal field of view range, degrees.
HFOV_RANGE_DEG = (45.0, 70.0)
#: Smallest gap between the board and the image border, as a share of the image size.
BORDER_MARGIN = 0.02


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera: ``x_cam = R @ X_world + t``, ``px ~ K @ x_cam``.

    Attributes:
        K: (3, 3) float64 intrinsics, pixels.
        R: (3, 3) float64 rotation world (board) -> camera.
        t: (3,) float64 translation world -> camera, mm.
        size: image size (W, H) in pixels.
    """

    K: FloatArray
    R: FloatArray
    t: FloatArray
    size: tuple[int, int]

    def project(self, points_mm: FloatArray) -> FloatArray:
        """Project (N, 2) board-plane points (z = 0) or (N, 3) points, mm, to (N, 2) px (x, y)."""
        p = np.asarray(points_mm, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] not in (2, 3):
            raise ValueError(f"points_mm: expected shape (N, 2) or (N, 3), got {p.shape!r}")
        if p.shape[1] == 2:
            p = np.concatenate([p, np.zeros((len(p), 1))], axis=1)
        xc = p @ self.R.T + self.t
        uv = xc @ self.K.T
        out: FloatArray = uv[:, :2] / uv[:, 2:3]
        return out

    @property
    def H_mm_to_px(self) -> FloatArray:  # noqa: N802 - the name of BoardPose's field
        """Return the (3, 3) float64 homography board mm (x, y, 1) -> pixels, H[2, 2] = 1."""
        M = np.stack([self.R[:, 0], self.R[:, 1], self.t], axis=1)
        H = self.K @ M
        out: FloatArray = H / H[2, 2]
        return out

    @property
    def center_mm(self) -> FloatArray:
        """Return the (3,) float64 camera centre in the board frame, mm."""
        out: FloatArray = -self.R.T @ self.t
        return out

    @property
    def tilt_deg(self) -> float:
        """Return the angle between the optical axis and the board normal, degrees."""
        # Row 2 of R is the optical axis in the world frame; it points down (-z) at tilt 0.
        return math.degrees(math.acos(float(np.clip(-self.R[2, 2], -1.0, 1.0))))

    def board_pose(self, board: BoardSpec) -> BoardPose:
        """Return the true board pose in this camera's image (corners and homography)."""
        return BoardPose(self.project(board_corners(board)), self.H_mm_to_px)

    def backproject(self, points_px: FloatArray) -> FloatArray:
        """Intersect the rays of (N, 2) pixels with the board plane; return (N, 2) mm."""
        inv = np.linalg.inv(self.H_mm_to_px)
        p = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
        q = np.concatenate([p, np.ones((len(p), 1))], axis=1) @ inv.T
        out: FloatArray = q[:, :2] / q[:, 2:3]
        return out


def board_corners(board: BoardSpec) -> FloatArray:
    """Return the (4, 2) float64 board corners (0, 0), (W, 0), (W, H), (0, H), mm."""
    return np.array([[0.0, 0.0], [board.width_mm, 0.0],
                     [board.width_mm, board.height_mm], [0.0, board.height_mm]])


def _area(poly: FloatArray) -> float:
    """Return the unsigned shoelace area of an (N, 2) polygon."""
    x, y = poly[:, 0], poly[:, 1]
    return abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))) / 2


def _rotation(axis: FloatArray, angle: float) -> FloatArray:
    """Return the (3, 3) rotation by ``angle`` radians about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    out: FloatArray = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)
    return out


def look_at_camera(board: BoardSpec, size: tuple[int, int], *, tilt_deg: float,
                   tilt_azimuth_deg: float, roll_deg: float, hfov_deg: float,
                   fill: float, shift: tuple[float, float] = (0.0, 0.0)) -> Camera:
    """Return a camera aimed at the board centre with the board filling ``fill`` of the frame.

    Args:
        tilt_deg: angle between the optical axis and the board normal.
        tilt_azimuth_deg: direction (in the board plane, ccw from +x) the tilt axis points to.
        roll_deg: rotation of the image about the optical axis.
        hfov_deg: horizontal field of view.
        fill: max(board bbox width / W, bbox height / H), approximately.
        shift: where the board centre lands, as a share of (W, H) off the image centre.
    """
    W, H = size
    f = (W / 2) / math.tan(math.radians(hfov_deg) / 2)
    K = np.array([[f, 0.0, (W - 1) / 2], [0.0, f, (H - 1) / 2], [0.0, 0.0, 1.0]])
    # Camera-to-world rotation looking straight down, image up = board +y.
    c2w = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]).T
    az = math.radians(tilt_azimuth_deg)
    c2w = _rotation(np.array([math.cos(az), math.sin(az), 0.0]), math.radians(tilt_deg)) @ c2w
    c2w = c2w @ _rotation(np.array([0.0, 0.0, 1.0]), math.radians(roll_deg))
    R = c2w.T
    centre = np.array([board.width_mm / 2, board.height_mm / 2, 0.0])
    corners = board_corners(board)
    d = 2.0 * f * max(board.width_mm, board.height_mm) / (fill * W)
    cam = Camera(K, R, -R @ (centre - d * c2w[:, 2]), size)
    for _ in range(6):  # the fill is close to 1 / d: a few fixed-point steps converge
        px = cam.project(corners)
        span = px.max(axis=0) - px.min(axis=0)
        now = max(span[0] / W, span[1] / H)
        d *= now / fill
        cam = Camera(K, R, -R @ (centre - d * c2w[:, 2]), size)
    # Move the camera in its own image plane so that the board centre lands at ``shift``.
    dx, dy = shift[0] * W * d / f, shift[1] * H * d / f
    pos = centre - d * c2w[:, 2] - dx * c2w[:, 0] - dy * c2w[:, 1]
    return Camera(K, R, -R @ pos, size)


def board_inside(cam: Camera, board: BoardSpec, margin: float = BORDER_MARGIN) -> bool:
    """Return whether the four board corners project inside the image with ``margin``."""
    W, H = cam.size
    px = cam.project(board_corners(board))
    mx, my = margin * W, margin * H
    return bool(np.all(px[:, 0] >= mx) and np.all(px[:, 0] <= W - 1 - mx)
                and np.all(px[:, 1] >= my) and np.all(px[:, 1] <= H - 1 - my))


def random_camera(board: BoardSpec, rng: np.random.Generator, difficulty: float = 0.5,
                  size: tuple[int, int] = (1280, 720)) -> Camera:
    """Draw a camera that sees the whole board: tilt, roll, scale and position at random.

    ``difficulty`` in [0, 1] widens the ranges: tilt up to ``MAX_TILT_DEG * difficulty``
    (at least 3 degrees), roll up to +-(15 + 165 * difficulty) degrees; the board's
    apparent size (square root of its image area over the shorter image side) is drawn from
    ``FILL_RANGE``, skewed towards large, with its bounding box at most ``FILL_RANGE[1]`` of
    the frame; the board centre is placed at random where the board still fits.
    """
    tilt = rng.uniform(0.0, max(3.0, MAX_TILT_DEG * difficulty))
    roll_max = 15.0 + 165.0 * difficulty
    roll = rng.uniform(-roll_max, roll_max)
    az = rng.uniform(0.0, 360.0)
    hfov = rng.uniform(*HFOV_RANGE_DEG)
    # The apparent size (square root of the board's image area over the shorter image side)
    # is drawn from FILL_RANGE, skewed to large as photos frame the board; the bounding box
    # (which a rotated board makes larger) is then capped so that the board fits.
    want = FILL_RANGE[0] + (FILL_RANGE[1] - FILL_RANGE[0]) * math.sqrt(rng.uniform())
    probe = look_at_camera(board, size, tilt_deg=tilt, tilt_azimuth_deg=az, roll_deg=roll,
                           hfov_deg=hfov, fill=0.6)
    W, H = size
    ratio = 0.6 / (math.sqrt(_area(probe.project(board_corners(board)))) / min(W, H))
    fill = min(FILL_RANGE[1], want * ratio)
    base = look_at_camera(board, size, tilt_deg=tilt, tilt_azimuth_deg=az, roll_deg=roll,
                          hfov_deg=hfov, fill=fill)
    px = base.project(board_corners(board))
    lo, hi = px.min(axis=0), px.max(axis=0)
    # Free room on each side, as a share of the image size, minus the border margin.
    room_x = (max(0.0, lo[0] / W - BORDER_MARGIN), max(0.0, (W - 1 - hi[0]) / W - BORDER_MARGIN))
    room_y = (max(0.0, lo[1] / H - BORDER_MARGIN), max(0.0, (H - 1 - hi[1]) / H - BORDER_MARGIN))
    sx, sy = rng.uniform(-room_x[0], room_x[1]), rng.uniform(-room_y[0], room_y[1])
    for scale in (1.0, 0.7, 0.4, 0.0):
        cam = look_at_camera(board, size, tilt_deg=tilt, tilt_azimuth_deg=az, roll_deg=roll,
                             hfov_deg=hfov, fill=fill, shift=(sx * scale, sy * scale))
        if board_inside(cam, board) or scale == 0.0:
            return cam
    raise AssertionError("unreachable")  # pragma: no cover
