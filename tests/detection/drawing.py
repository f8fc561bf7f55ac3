"""Colour photos drawn in code for the segmentation tests: a textured board, cables on it."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
T = np.linspace(0.0, 1.0, 1500)
RED = (40, 40, 210)  # BGR
BLUE = (200, 90, 30)


def curve(phase: float = 0.0, y0: float = 240.0) -> FloatArray:
    return np.stack([70 + 500 * T, y0 + 90 * np.sin(2 * np.pi * (1.1 * T + phase))], axis=1)


def dense(points: list[list[int]]) -> FloatArray:
    """Return a polyline (K, 2) through ``points`` (x, y) resampled every pixel of its length."""
    c = np.asarray(points, np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(c, axis=0).T))])
    u = np.arange(0.0, s[-1], 1.0)
    return np.stack([np.interp(u, s, c[:, 0]), np.interp(u, s, c[:, 1])], axis=1)


def board(seed: int = 3) -> npt.NDArray[np.uint8]:
    """A grey-beige textured board with dark holes and a white component: no cable colours."""
    rng = np.random.default_rng(seed)
    base = np.full((480, 640, 3), (150, 160, 170), np.float64)
    grain = cv2.GaussianBlur(rng.normal(0, 25, (480, 640)), (0, 0), 2.0)
    img = base + grain[..., None] + rng.normal(0, 6, (480, 640, 3))
    out = np.clip(img, 0, 255).astype(np.uint8)
    for x in range(40, 640, 80):
        for y in range(40, 480, 80):
            cv2.circle(out, (x, y), 6, (35, 35, 35), -1)  # holes of the board
    cv2.rectangle(out, (480, 30), (600, 110), (235, 235, 235), -1)  # a white component
    return out


def draw(img: npt.NDArray[np.uint8], c: FloatArray, bgr: tuple[int, int, int],
         width: int = 9) -> npt.NDArray[np.bool_]:
    cv2.polylines(img, [np.round(c).astype(np.int32)], False, bgr, width, cv2.LINE_AA)
    truth = np.zeros(img.shape[:2], np.uint8)
    cv2.polylines(truth, [np.round(c).astype(np.int32)], False, 1, width)
    return truth > 0
