"""Sub-pixel centres of known component shapes: fit the spec outline to the image's edges.

A detected blob's centroid is biased by what sticks to it (a cast shadow, a touching
cable). When the spec gives the component's shape, its outline is slid over a small window of
the rectified board's "component-ness" image, and the offset where the image falls most
steeply across the outline (dark inside, light outside) is its position: a soft shadow adds a
weak, one-sided edge, the component's own outline a strong, closed one.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from data.board import Rect, Shape, shape_outline
from detection.board import grow_shape, sample_bilinear

FloatArray = npt.NDArray[np.float64]
F32Image = npt.NDArray[np.float32]

#: Outline samples per mm of perimeter.
SAMPLES_PER_MM = 1.0


def outline_with_normals(shape: Shape) -> tuple[FloatArray, FloatArray]:
    """Return points (N, 2) on the shape's outline and their outward unit normals, mm."""
    corners = shape_outline(shape) if isinstance(shape, Rect) else shape_outline(shape, sides=96)
    pts, nrm = [], []
    k = len(corners)
    for i in range(k):
        a, b = corners[i], corners[(i + 1) % k]
        d = b - a
        length = float(np.hypot(*d))
        if length < 1e-9:
            continue
        n_out = np.array([d[1], -d[0]]) / length  # ccw polygon: the right side is outside
        m = max(1, round(length * SAMPLES_PER_MM))
        t = (np.arange(m) + 0.5) / m
        pts.append(a + t[:, None] * d)
        nrm.append(np.repeat(n_out[None, :], m, axis=0))
    return np.concatenate(pts), np.concatenate(nrm)


def gradients(score: F32Image) -> tuple[F32Image, F32Image]:
    """Return the x and y derivatives (h, w) float32 of a rectified score image, per px."""
    gx = np.asarray(cv2.Sobel(score, cv2.CV_32F, 1, 0, ksize=3), np.float32) / 8.0
    gy = np.asarray(cv2.Sobel(score, cv2.CV_32F, 0, 1, ksize=3), np.float32) / 8.0
    return gx, gy


def refine_centre(grads: tuple[F32Image, F32Image], to_rect: FloatArray, shape: Shape,
                  at_mm: tuple[float, float], px_per_mm: float,
                  search_mm: float = 5.0) -> tuple[tuple[float, float], float]:
    """Slide the shape's outline around ``at_mm`` and return its best centre (x, y) mm.

    Args:
        grads: ``gradients(score)`` of the (h, w) float32 rectified board image that is high
            on components.
        to_rect: (3, 3) affine map board mm -> rectified px.
        shape: the component's shape (mm); its centre is replaced by ``at_mm``.
        at_mm: where to start, mm.
        search_mm: half-size of the square search window, mm.

    Returns:
        ((x, y) mm, edge strength): the centre and the mean drop of ``score`` across the
        outline there (per px), 0 when nothing like an edge is found.
    """
    pts_mm, nrm_mm = outline_with_normals(shape)
    pts_mm = pts_mm - np.asarray(shape.center) + np.asarray(at_mm)
    A = to_rect[:2, :2]
    pts = pts_mm @ A.T + to_rect[:2, 2]
    nrm = nrm_mm @ A.T
    nrm /= np.hypot(nrm[:, 0], nrm[:, 1])[:, None]
    s = px_per_mm
    r = int(np.ceil(search_mm * s))
    gx, gy = grads
    offs = np.arange(-r, r + 1, dtype=np.float64)
    du, dv = np.meshgrid(offs, offs)
    cand = pts[None, :, :] + np.stack([du.ravel(), dv.ravel()], 1)[:, None, :]
    gxs = sample_bilinear(gx, cand[..., 0], cand[..., 1])
    gys = sample_bilinear(gy, cand[..., 0], cand[..., 1])
    drop = -(gxs * nrm[None, :, 0] + gys * nrm[None, :, 1])  # score falls going outwards
    val = np.clip(drop, 0.0, None).mean(axis=1).reshape(du.shape)
    k = int(np.argmax(val))
    iy, ix = divmod(k, val.shape[1])
    fx = _parabola(val[iy, max(ix - 1, 0)], val[iy, ix], val[iy, min(ix + 1, val.shape[1] - 1)])
    fy = _parabola(val[max(iy - 1, 0), ix], val[iy, ix], val[min(iy + 1, val.shape[0] - 1), ix])
    off_px = np.array([offs[ix] + fx, offs[iy] + fy])
    off_mm = np.linalg.solve(A, off_px)
    centre = (float(at_mm[0] + off_mm[0]), float(at_mm[1] + off_mm[1]))
    return centre, float(val[iy, ix])


def _parabola(a: float, b: float, c: float) -> float:
    """Return the vertex offset (-0.5..0.5) of the parabola through (-1, a), (0, b), (1, c)."""
    den = a - 2 * b + c
    if abs(den) < 1e-12:
        return 0.0
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))


def contrast(score: F32Image, to_rect: FloatArray, shape: Shape, band_mm: float = 2.0) -> float:
    """Return the mean score just inside the shape's outline minus the mean just outside.

    The outline is sampled ``band_mm`` inside and outside (shape shrunk and grown); a
    component in place gives a high value, bare board or a misplaced outline a low one.
    """
    A = to_rect[:2, :2]
    vals = []
    for grow in (-band_mm, band_mm):
        sh = grow_shape(shape, grow)
        if isinstance(sh, Rect) and isinstance(shape, Rect) and min(sh.size) <= 0:
            sh = grow_shape(shape, -0.25 * min(shape.size))
        pts, _ = outline_with_normals(sh)
        uv = pts @ A.T + to_rect[:2, 2]
        vals.append(float(sample_bilinear(score, uv[:, 0], uv[:, 1]).mean()))
    return vals[0] - vals[1]
