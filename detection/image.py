"""Input checks: turn whatever a reader decoded into a (H, W, 3) uint8 BGR frame, or a Failure.

A frame can arrive grayscale, 16-bit, with alpha or as floats; these are converted. Frames that
no later stage can use (too small, too large, blank, of the wrong shape or dtype) give a
``Failure`` with a typed reason instead of an exception. A frame larger than the stages were
set for is shrunk to the working size (:func:`work_frame`) and the results scaled back.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from data.types import BoardPose, Centreline, Failure, FailureReason, Layout

U8Image = npt.NDArray[np.uint8]

#: Frames smaller than this on a side are rejected (IMAGE_TOO_SMALL).
MIN_SIDE_PX = 64
#: Frames with more pixels than this are rejected (IMAGE_TOO_LARGE): 50 megapixels.
MAX_PIXELS = 50_000_000
#: A frame whose grey levels span less than this (of 255) is blank (BLANK_IMAGE).
MIN_CONTRAST = 8


def check_image(img: Any) -> U8Image | Failure:
    """Return ``img`` as a (H, W, 3) uint8 BGR array, or a Failure saying why it cannot be used.

    Accepts (H, W) grayscale, (H, W, 1), (H, W, 3) BGR and (H, W, 4) BGRA (composited over
    black), of dtype uint8, uint16 (scaled by 1/257), bool, other integers (scaled from their
    range) or float (taken as 0..1 when the maximum is at most 1, else 0..255; clipped).

    Returns:
        The converted frame (the input itself when it already is a contiguous (H, W, 3) uint8
        array), or ``Failure(BAD_IMAGE | IMAGE_TOO_SMALL | IMAGE_TOO_LARGE | BLANK_IMAGE)``.
    """
    if not isinstance(img, np.ndarray):
        return Failure(FailureReason.BAD_IMAGE, f"expected a numpy array, got {type(img).__name__}")
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3, 4)):
        return Failure(FailureReason.BAD_IMAGE,
                       f"expected (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), got {img.shape!r}")
    h, w = int(img.shape[0]), int(img.shape[1])
    if min(h, w) < MIN_SIDE_PX:
        return Failure(FailureReason.IMAGE_TOO_SMALL,
                       f"image {w}x{h} px is smaller than {MIN_SIDE_PX} px on a side")
    if h * w > MAX_PIXELS:
        return Failure(FailureReason.IMAGE_TOO_LARGE,
                       f"image {w}x{h} px has {h * w / 1e6:.1f} MP, more than "
                       f"{MAX_PIXELS / 1e6:g} MP")
    u8 = _to_uint8(img)
    if isinstance(u8, Failure):
        return u8
    if u8.ndim == 2:
        bgr = cv2.cvtColor(u8, cv2.COLOR_GRAY2BGR)
    elif u8.shape[2] == 1:
        bgr = cv2.cvtColor(u8[:, :, 0], cv2.COLOR_GRAY2BGR)
    elif u8.shape[2] == 4:
        alpha = u8[:, :, 3:4].astype(np.uint16)
        bgr = ((u8[:, :, :3].astype(np.uint16) * alpha + 127) // 255).astype(np.uint8)
    else:
        bgr = u8
    bgr_out: U8Image = np.ascontiguousarray(bgr, dtype=np.uint8)
    # Blank check on a subsample: enough to see a constant frame, cheap on big ones.
    step = max(1, int(np.sqrt(h * w / 250_000)))
    sample = bgr_out[::step, ::step]
    lo, hi = int(sample.min()), int(sample.max())
    if hi - lo < MIN_CONTRAST:
        return Failure(FailureReason.BLANK_IMAGE,
                       f"image is blank: all values within {lo}..{hi}")
    return bgr_out


def _to_uint8(img: npt.NDArray[Any]) -> U8Image | Failure:
    """Scale an integer, bool or float array to uint8, keeping its shape."""
    dt = img.dtype
    if dt == np.uint8:
        return img
    if dt == np.bool_:
        return img.astype(np.uint8) * np.uint8(255)
    if dt == np.uint16:
        return ((img.astype(np.uint32) + 128) // 257).astype(np.uint8)
    if np.issubdtype(dt, np.integer):
        info = np.iinfo(dt)
        f = (img.astype(np.float64) - float(max(info.min, 0))) / float(info.max) * 255.0
        return np.clip(f, 0, 255).astype(np.uint8)
    if np.issubdtype(dt, np.floating):
        f64 = img.astype(np.float64, copy=False)
        if not np.isfinite(f64).all():
            return Failure(FailureReason.BAD_IMAGE, "image has NaN or infinite values")
        scale = 255.0 if float(f64.max()) <= 1.0 else 1.0
        return np.clip(f64 * scale + 0.5, 0, 255).astype(np.uint8)
    return Failure(FailureReason.BAD_IMAGE, f"unsupported dtype {dt!r}")


#: Frames are detected at most this large (longest side, px): the scale the stages' pixel
#: parameters were set at. A larger frame (a phone's 4000 x 3000 photo) is shrunk to it and
#: the results are given in its own pixels; at three times this size the board's sides
#: were not found in half the rendered frames.
WORK_SIDE_PX = 1280


def work_frame(img: U8Image, side_px: int = WORK_SIDE_PX) -> tuple[U8Image, float]:
    """Return a (H, W, 3) uint8 frame at the working size, and its pixels' size in the frame's.

    Frames whose longest side is at most ``side_px`` are returned as they are (scale 1).
    """
    h, w = img.shape[:2]
    if max(h, w) <= side_px:
        return img, 1.0
    k = side_px / max(h, w)
    small = np.asarray(cv2.resize(img, (round(w * k), round(h * k)),
                                  interpolation=cv2.INTER_AREA), np.uint8)
    return small, w / small.shape[1]


def frame_px(points_px: npt.NDArray[np.float64], s: float,
             origin: tuple[int, int] = (0, 0)) -> npt.NDArray[np.float64]:
    """Return (N, 2) pixel (x, y) of the working frame in the frame's own pixels.

    ``s`` is ``work_frame``'s scale, ``origin`` the frame pixel (x, y) where the working
    frame's window starts (a crop's corner). Pixel centres map as ``cv2.resize`` puts them (a
    working pixel's centre is ``(s - 1) / 2`` frame pixels past ``s`` times its index).
    """
    out: npt.NDArray[np.float64] = points_px * s + (0.5 * (s - 1.0) + np.asarray(origin))
    return out


def frame_centreline(c: Centreline, s: float, origin: tuple[int, int] = (0, 0)) -> Centreline:
    """Return a working frame's centreline in the frame's own pixels (``frame_px``)."""
    return replace(c, points_px=frame_px(c.points_px, s, origin), length_px=c.length_px * s)


def scale_pose(pose: BoardPose, s: float, origin: tuple[int, int] = (0, 0)) -> BoardPose:
    """Return the pose in the frame's own pixels (``frame_px``: ``work_frame``'s scale back)."""
    if s == 1.0 and origin == (0, 0):
        return pose
    cx, cy = 0.5 * (s - 1.0) + origin[0], 0.5 * (s - 1.0) + origin[1]
    to_frame = np.array([[s, 0.0, cx], [0.0, s, cy], [0.0, 0.0, 1.0]])
    return BoardPose(corners_px=frame_px(pose.corners_px, s, origin),
                     H_mm_to_px=to_frame @ pose.H_mm_to_px)


def scale_layout(layout: Layout, s: float, origin: tuple[int, int] = (0, 0)) -> Layout:
    """Return the layout with its pose in the frame's own pixels (``scale_pose``)."""
    if s == 1.0 and origin == (0, 0):
        return layout
    return replace(layout, pose=scale_pose(layout.pose, s, origin))
