"""Board detection: the light board's quadrilateral in an image and its homography mm -> px.

Method: Otsu threshold of a downscaled grey frame, the largest bright blob whose convex hull
is close to a quadrilateral, then sub-pixel sides: grey profiles across each side give edge
points (the strongest bright-to-dark step, parabola-refined), a robust line is fitted to each
side and adjacent lines are intersected. The 4-fold order ambiguity of the corners (a square
board looks the same turned by 90 deg) is resolved by the layout: each order is scored by how
well the spec's rendered components match the darker pixels of the rectified board.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from scipy.ndimage import grey_closing

from data.board import BoardSpec, Circle, Ellipse, Rect, Shape, shape_outline
from data.types import BoardPose, Failure, FailureReason

FloatArray = npt.NDArray[np.float64]
U8Image = npt.NDArray[np.uint8]

#: Longest side (px) of the frame the coarse quadrilateral search runs on.
COARSE_SIDE_PX = 480
#: The board must cover at least this fraction of the frame.
MIN_AREA_FRACTION = 0.02
#: Half-length (px, full resolution) of the grey profiles taken across each side.
PROFILE_HALF_PX = 7
#: Flood fill of the board: neighbouring grey levels (small frame, unblurred) that join.
FLOOD_STEP = 2
_DISC5 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
_DISC7 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))
#: Scale (px per mm) of the rectified board the corner order is scored on.
SCORE_PX_PER_MM = 1.0
#: The best corner order must correlate at least this well with the spec's components.
MIN_ORDER_SCORE = 0.15


@dataclass(frozen=True, eq=False)
class BoardTemplate:
    """The spec's components rendered in the rectified board frame, for scoring corner orders.

    Attributes:
        board: the spec.
        px_per_mm: scale of the rectified frame.
        mask: (h, w) float32, 1 inside a component and 0 elsewhere, zero mean-normalised
            (mask - mean) / std; row 0 is the board's top edge (y = height_mm).
    """

    board: BoardSpec
    px_per_mm: float
    mask: npt.NDArray[np.float32]


def rect_to_board(size_mm: tuple[float, float], px_per_mm: float) -> FloatArray:
    """Return the (3, 3) map from rectified-board pixels (u, v) to board mm (x, y).

    The rectified board image has row 0 at the board's top edge (y = height) and pixel
    centres at (u + 0.5) / s mm, so it looks like the board seen from above, x right.
    """
    _, h = size_mm
    s = px_per_mm
    return np.array([[1 / s, 0, 0.5 / s], [0, -1 / s, h - 0.5 / s], [0, 0, 1]], dtype=np.float64)


def rectify(image: npt.NDArray[np.uint8], pose: BoardPose, size_mm: tuple[float, float],
            px_per_mm: float, interpolation: int = cv2.INTER_LINEAR) -> npt.NDArray[np.uint8]:
    """Warp ``image`` (H, W[, C]) uint8 to the rectified board at ``px_per_mm``.

    Returns:
        (round(h_mm * s), round(w_mm * s)[, C]) uint8, row 0 at the board's top edge.
    """
    w_mm, h_mm = size_mm
    dsize = (round(w_mm * px_per_mm), round(h_mm * px_per_mm))
    M = pose.H_mm_to_px @ rect_to_board(size_mm, px_per_mm)
    return np.asarray(cv2.warpPerspective(
        image, M, dsize, flags=interpolation | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE), dtype=np.uint8)


def grow_shape(shape: Shape, grow_mm: float) -> Shape:
    """Return the shape grown by ``grow_mm`` on every side (shrunk when negative)."""
    if isinstance(shape, Circle):
        return Circle(shape.center, shape.radius + grow_mm)
    if isinstance(shape, Rect):
        return Rect(shape.center, (shape.size[0] + 2 * grow_mm, shape.size[1] + 2 * grow_mm),
                    shape.angle_deg)
    return Ellipse(shape.center, (shape.semi_axes[0] + grow_mm, shape.semi_axes[1] + grow_mm),
                   shape.angle_deg)


def render_components(board: BoardSpec, px_per_mm: float, grow_mm: float = 0.0) -> U8Image:
    """Rasterise the spec's component shapes (grown by ``grow_mm``) in the rectified frame.

    Returns:
        (h, w) uint8, 255 inside a component, 0 elsewhere.
    """
    size = (board.width_mm, board.height_mm)
    shape = (round(board.height_mm * px_per_mm), round(board.width_mm * px_per_mm))
    mask = np.zeros(shape, np.uint8)
    to_rect = np.linalg.inv(rect_to_board(size, px_per_mm))
    for comp in board.components:
        pts = shape_outline(grow_shape(comp.shape, grow_mm), sides=48)
        uv = np.concatenate([pts, np.ones((len(pts), 1))], axis=1) @ to_rect.T
        poly = np.round(uv[:, :2] * 16).astype(np.int32)
        cv2.fillPoly(mask, [poly], 255, lineType=cv2.LINE_AA, shift=4)
    return mask


def make_template(board: BoardSpec, px_per_mm: float = SCORE_PX_PER_MM) -> BoardTemplate:
    """Return the spec's normalised component mask for ``score_order``."""
    m = render_components(board, px_per_mm).astype(np.float32) / 255.0
    std = float(m.std())
    norm = (m - float(m.mean())) / (std if std > 0 else 1.0)
    return BoardTemplate(board, px_per_mm, norm.astype(np.float32))


def pose_from_corners(corners_px: FloatArray, size_mm: tuple[float, float]) -> BoardPose:
    """Return the pose whose board corners (0,0), (W,0), (W,H), (0,H) map to ``corners_px``.

    Args:
        corners_px: (4, 2) float64 pixel (x, y), in that board-frame order.
    """
    w, h = size_mm
    src = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float64)
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    H = cv2.getPerspectiveTransform(src.astype(np.float32), c.astype(np.float32))
    return BoardPose(corners_px=c.copy(), H_mm_to_px=np.asarray(H, dtype=np.float64))


# --- quadrilateral --------------------------------------------------------------------------


def whiteness(image_bgr: U8Image) -> U8Image:
    """Return the (H, W) uint8 minimum over the B, G, R channels.

    The board is light and nearly grey, so all three channels are high; wood, coloured
    tables and coloured cables have at least one low channel.
    """
    b, g, r = cv2.split(image_bgr)
    out: U8Image = np.asarray(cv2.min(cv2.min(b, g), r), dtype=np.uint8)
    return out


def find_board_quad(image_bgr: U8Image) -> FloatArray | Failure:
    """Find the board's quadrilateral in a (H, W, 3) uint8 BGR frame.

    Returns:
        (4, 2) float64 pixel (x, y) corners, sub-pixel, ordered clockwise on screen (negative
        shoelace area in image coordinates, i.e. the order board (0,0), (W,0), (W,H), (0,H)
        takes in an unmirrored view), starting anywhere; or ``Failure(NO_BOARD)``.
    """
    quads = find_board_quads(image_bgr)
    return quads if isinstance(quads, Failure) else quads[0]


def find_board_quads(image_bgr: U8Image, *, zoom: int = 1) -> list[FloatArray] | Failure:
    """Return the board quadrilaterals in view whose four sides are real edges, best first.

    Each as ``find_board_quad`` returns it; a caller that knows the layout picks among them
    (``orient_quads``), since a bright table or an unevenly lit board can give a better-shaped
    wrong candidate. ``zoom`` > 1 looks for boards ``zoom`` times smaller (the coarse search
    on a frame ``zoom`` times larger, boards down to ``MIN_AREA_FRACTION / zoom**2``).
    """
    white = whiteness(image_bgr)
    h, w = white.shape
    k = min(1.0, zoom * COARSE_SIDE_PX / max(h, w))
    small = cv2.resize(white, (round(w * k), round(h * k)), interpolation=cv2.INTER_AREA) \
        if k < 1.0 else white
    # Fill the board's mounting holes (dark dots of a few px here), which would otherwise
    # notch its edge in every blob. The thresholds see a blurred copy; the flood fill an
    # unblurred one, where the board's edge is a step of a pixel or two, not a ramp it leaks
    # down.
    sharp = np.asarray(cv2.morphologyEx(small, cv2.MORPH_CLOSE, _DISC7), dtype=np.uint8)
    small = np.asarray(cv2.GaussianBlur(small, (5, 5), 0), dtype=np.uint8)
    small = np.asarray(cv2.morphologyEx(small, cv2.MORPH_CLOSE, _DISC7), dtype=np.uint8)
    candidates = _coarse_quads(small, sharp, MIN_AREA_FRACTION / zoom ** 2)
    if not candidates:
        return Failure(FailureReason.NO_BOARD, "no bright quadrilateral of board size in view")
    quads: list[FloatArray] = []
    for coarse in candidates:
        start = coarse / k if k < 1.0 else coarse
        if any(np.abs(start - q).max() < 2.0 / k for q in quads):
            continue  # it would refine to a quad already found
        refined: FloatArray | None = start
        for half in (PROFILE_HALF_PX * 2, PROFILE_HALF_PX):
            if refined is not None:
                refined = _refine_quad(white, refined, half)
        if refined is not None and not any(np.abs(refined - q).max() < 1.0 for q in quads):
            quads.append(refined)
    if not quads:
        return Failure(FailureReason.NO_BOARD, "board edges could not be located")
    return quads


def track_board_quad(image_bgr: U8Image, prev_px: FloatArray,
                     max_move_px: float) -> FloatArray | None:
    """Re-find the board's corners near where they were in the last frame.

    Only the sub-pixel side fit runs, started from ``prev_px`` (4, 2); the coarse search is
    skipped. Returns the corners in the order of ``prev_px``, or None when the board is not
    within ``max_move_px`` of its last place (the caller then searches the whole frame).
    """
    white = whiteness(image_bgr)
    refined = _refine_quad(white, np.asarray(prev_px, dtype=np.float64), PROFILE_HALF_PX)
    if refined is None:
        return None
    if np.hypot(*(refined - prev_px).T).max() > max_move_px:
        return None
    return refined


def _coarse_quads(small: U8Image, sharp: U8Image, min_area: float,
                  keep: int = 3) -> list[FloatArray]:
    """Return up to ``keep`` bright convex quadrilaterals (4, 2) in the small frame, best first.

    ``small`` is the small frame blurred, ``sharp`` the same unblurred (for the flood).

    Thresholds are swept from Otsu's upwards; at each, the large bright blobs (closed first,
    so a dark cable across the board does not split it) are scored by how well their hull
    fills a 4-corner polygon. A board lit unevenly is cut by every global threshold, so it
    is also flooded from inside each large blob, following slow changes of
    brightness and stopping at its sharp edge. The best quads of all are returned.
    """
    otsu, _ = cv2.threshold(small, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    top = float(np.percentile(small[::3, ::3], 99.5))
    found: list[tuple[float, FloatArray]] = []
    seeds: list[tuple[int, int]] = []
    for frac in (0.0, 0.15, 0.3, 0.45, 0.6, -0.15):
        _, bw = cv2.threshold(small, otsu + frac * (top - otsu), 255, cv2.THRESH_BINARY)
        seeds += _add_blob_quads(np.asarray(bw, dtype=np.uint8), found, min_area)
    done = np.zeros((small.shape[0] + 2, small.shape[1] + 2), np.uint8)
    for x, y in seeds:
        if done[y + 1, x + 1]:
            continue  # already inside a flooded region
        flood = np.zeros_like(done)
        cv2.floodFill(sharp, flood, (x, y), 255, FLOOD_STEP, FLOOD_STEP,
                      4 | cv2.FLOODFILL_MASK_ONLY | (255 << 8))
        done |= flood
        _add_blob_quads(flood[1:-1, 1:-1], found, min_area, want_seeds=False)
    found.sort(key=lambda f: -f[0])
    return [q for _, q in found[:keep]]


def _add_blob_quads(bw: U8Image, found: list[tuple[float, FloatArray]], min_area: float,
                    want_seeds: bool = True) -> list[tuple[int, int]]:
    """Append (score, quad) for the large blobs of the binary ``bw`` that fill a quad well.

    Large: at least ``min_area`` of the frame. The largest blob alone and joined with each
    other large one (the board split in pieces by a cable across it); quads already in
    ``found`` (within 3 px) are skipped.

    Returns:
        With ``want_seeds``, a pixel (x, y) inside each large blob, at its centre when that is
        in it: a seed to flood the board from.
    """
    area_img = float(bw.shape[0] * bw.shape[1])
    # Open: drop a light cable leaving the board; close: bridge a dark one across it.
    bw = np.asarray(cv2.morphologyEx(cv2.morphologyEx(bw, cv2.MORPH_OPEN, _DISC5),
                                     cv2.MORPH_CLOSE, _DISC7), dtype=np.uint8)
    contours, _ = cv2.findContours(bw, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    contours = sorted(contours, key=cv2.contourArea, reverse=True)[:3]
    areas = [float(cv2.contourArea(c)) for c in contours]
    if not areas or areas[0] < min_area * area_img:
        return []
    seeds = []
    for c, a in zip(contours, areas, strict=True):
        if a < min_area * area_img or not want_seeds:
            continue
        m = cv2.moments(c)
        cx, cy = int(m["m10"] / m["m00"]), int(m["m01"] / m["m00"])
        if not bw[cy, cx]:  # the centre falls on a component: the blob's innermost pixel
            x, y, w, h = cv2.boundingRect(c)
            dist = cv2.distanceTransform(np.ascontiguousarray(bw[y:y + h, x:x + w]),
                                         cv2.DIST_L2, 3)
            r, q = np.unravel_index(int(np.argmax(dist)), (h, w))
            cx, cy = int(x + q), int(y + r)
        seeds.append((cx, cy))
    groups = [[0]] + [[0, j] for j in (1, 2) if j < len(areas) and areas[j] > 0.05 * areas[0]]
    if len(groups) == 3:
        groups.append([0, 1, 2])
    for grp in groups:
        cnt = np.concatenate([contours[j] for j in grp])
        area = sum(areas[j] for j in grp)
        quad = _hull_quad(cnt)
        if quad is None:
            continue
        qa = abs(cv2.contourArea(quad.astype(np.float32)))
        if qa <= 0:
            continue
        fill = area / qa
        cover = cv2.contourArea(cv2.convexHull(cnt)) / qa
        if fill < 0.85 or not 0.95 < cover < 1.05 or not _inside(quad, bw.shape, 4.0):
            continue
        score = qa * min(fill, 1.0) ** 2 * (1.0 - abs(1.0 - cover)) ** 2
        if not any(np.abs(quad - q).max() < 3.0 for _, q in found):
            found.append((score, quad))
    return seeds


def _inside(quad: FloatArray, shape: tuple[int, ...], tol: float) -> bool:
    """Return whether every corner (4, 2) lies in the (H, W) frame, up to ``tol`` px out."""
    h, w = shape[0], shape[1]
    return bool(np.all(quad >= -tol) and np.all(quad[:, 0] <= w - 1 + tol)
                and np.all(quad[:, 1] <= h - 1 + tol))


def _hull_quad(cnt: npt.NDArray[Any]) -> FloatArray | None:
    """Return the 4-corner polygon (4, 2) float64 enclosing the contour's hull, or None.

    The hull is simplified, then its shortest-costing edges are removed one by one (the two
    neighbouring edges extended to meet), so a corner cut off by the cable or the frame
    comes back where the board's sides meet.
    """
    hull = cv2.convexHull(cnt)
    peri = cv2.arcLength(hull, True)
    poly = cv2.approxPolyDP(hull, 0.01 * peri, True).reshape(-1, 2).astype(np.float64)
    if len(poly) < 4:
        return None
    poly = _clockwise(poly)
    while len(poly) > 4:
        n = len(poly)
        best: tuple[float, int, FloatArray] | None = None
        for i in range(n):
            p0, p1, p2, p3 = poly[i - 1], poly[i], poly[(i + 1) % n], poly[(i + 2) % n]
            x = _intersect((p0, p1 - p0), (p3, p2 - p3))
            if x is None:
                continue
            # x must lie beyond p1 along p0->p1 and beyond p2 along p3->p2 (outside the hull)
            if np.dot(x - p1, p1 - p0) < 0 or np.dot(x - p2, p2 - p3) < 0:
                continue
            u, v = p1 - x, p2 - x
            added = 0.5 * abs(float(u[0] * v[1] - u[1] * v[0]))
            if best is None or added < best[0]:
                best = (added, i, x)
        if best is None:
            return None
        _, i, x = best
        j = (i + 1) % n
        keep = [k for k in range(n) if k not in (i, j)]
        insert_at = keep.index((i - 1) % n) + 1 if (i - 1) % n in keep else 0
        pts = [poly[k] for k in keep]
        pts.insert(insert_at, x)
        poly = np.array(pts)
    if not cv2.isContourConvex(np.round(poly).astype(np.int32)):
        return None
    return _clockwise(poly)


def _clockwise(q: FloatArray) -> FloatArray:
    """Return ``q`` (4, 2) ordered with negative shoelace area in image coordinates."""
    x, y = q[:, 0], q[:, 1]
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    return q if area2 < 0 else q[::-1].copy()


def _refine_quad(gray: U8Image, quad: FloatArray, half_px: int) -> FloatArray | None:
    """Refine the corners (4, 2) to sub-pixel from edge points along each side, or None."""
    centre = quad.mean(axis=0)
    lines = []
    for i in range(4):
        a, b = quad[i], quad[(i + 1) % 4]
        line = _fit_side(gray, a, b, centre, half_px)
        if line is None:
            return None
        lines.append(line)
    out = np.empty((4, 2))
    for i in range(4):
        p = _intersect(lines[(i - 1) % 4], lines[i])
        if p is None or np.hypot(*(p - quad[i])) > 0.1 * np.hypot(*(quad[i] - centre)) + 10:
            return None
        out[i] = p
    return out


def sample_bilinear(img: npt.NDArray[Any], x: FloatArray, y: FloatArray) -> FloatArray:
    """Sample the (H, W) image at float pixel (x, y) arrays, bilinear, edge-clamped, float64."""
    h, w = img.shape
    x = np.clip(x, 0, w - 1.001)
    y = np.clip(y, 0, h - 1.001)
    x0 = x.astype(np.intp)
    y0 = y.astype(np.intp)
    fx, fy = x - x0, y - y0
    v00 = img[y0, x0].astype(np.float64)
    out: FloatArray = (v00 * (1 - fx) * (1 - fy) + img[y0, x0 + 1] * fx * (1 - fy)
                       + img[y0 + 1, x0] * (1 - fx) * fy + img[y0 + 1, x0 + 1] * fx * fy)
    return out


def _fit_side(g: U8Image, a: FloatArray, b: FloatArray, centre: FloatArray,
              half_px: int) -> tuple[FloatArray, FloatArray] | None:
    """Return a line (point, unit direction) fitted to the edge points of side a-b, or None."""
    d = b - a
    length = float(np.hypot(*d))
    if length < 10:
        return None
    t_dir = d / length
    n = np.array([t_dir[1], -t_dir[0]])
    if np.dot(n, (a + b) / 2 - centre) < 0:
        n = -n  # outward
    n_samples = max(8, min(60, int(length / 6)))
    ts = np.linspace(0.06, 0.94, n_samples)
    offs = np.arange(-half_px, half_px + 1, dtype=np.float64)
    base = a[None, :] + ts[:, None] * d[None, :]
    # Three parallel profiles 1 px apart along the side, averaged: smoothing along the edge.
    shifts = np.array([-1.0, 0.0, 1.0])
    pts = (base[None, :, None, :] + shifts[:, None, None, None] * t_dir
           + offs[None, None, :, None] * n)
    prof = sample_bilinear(g, pts[..., 0], pts[..., 1]).mean(axis=0)
    prof[:, 1:-1] = 0.25 * prof[:, :-2] + 0.5 * prof[:, 1:-1] + 0.25 * prof[:, 2:]
    grad = prof[:, 2:] - prof[:, :-2]  # derivative along the outward normal, at offs[1:-1]
    # Bright inside -> dark outside: the most negative step of the profile closed along the
    # normal, which fills dark dips narrower than the board's mounting holes (about 1.2 % of
    # its side), so a hole by the edge is not taken for it; the step is then located on the
    # profile itself, within 2 px.
    hole = 2 * int(0.0075 * length) + 1
    closed = grey_closing(prof, size=(1, hole), mode="nearest") if hole >= 3 else prof
    k0 = np.argmin(closed[:, 2:] - closed[:, :-2], axis=1)
    near = np.abs(np.arange(grad.shape[1])[None, :] - k0[:, None]) <= 2
    k = np.argmin(np.where(near, grad, np.inf), axis=1)
    rows = np.arange(len(k))
    strength = -grad[rows, k]
    ok = (k > 0) & (k < grad.shape[1] - 1) & (strength > 6.0)
    if ok.sum() < 5:
        return None
    kk, rr = k[ok], rows[ok]
    g0, g1, g2 = grad[rr, kk - 1], grad[rr, kk], grad[rr, kk + 1]
    den = g0 - 2 * g1 + g2
    frac = np.where(np.abs(den) > 1e-6, 0.5 * (g0 - g2) / np.where(den == 0, 1, den), 0.0)
    frac = np.clip(frac, -0.5, 0.5)
    off = offs[1:-1][kk] + frac
    edge = base[rr] + off[:, None] * n[None, :]
    return _ransac_line(edge, strength[ok])


def _ransac_line(pts: FloatArray, weight: FloatArray,
                 tol: float = 1.0) -> tuple[FloatArray, FloatArray] | None:
    """Fit a line (point, unit direction) to (N, 2) points robustly, or None.

    RANSAC over point pairs (deterministic: evenly spread pairs), scoring the summed
    ``weight`` of the points within ``tol`` px; then a total-least-squares fit to the inliers.
    """
    n = len(pts)
    if n < 5:
        return None
    i = np.arange(n)
    j = np.concatenate([(i + n // 3) % n, (i + n // 2) % n])
    p0, p1 = pts[np.concatenate([i, i])], pts[j]
    d = p1 - p0
    nrm = np.hypot(d[:, 0], d[:, 1])
    good = nrm > 1e-6
    p0, d, nrm = p0[good], d[good], nrm[good]
    if len(p0) == 0:
        return None
    normal = np.stack([-d[:, 1], d[:, 0]], 1) / nrm[:, None]
    dist = np.abs(np.einsum("hnk,hk->hn", pts[None, :, :] - p0[:, None, :], normal))
    score = ((dist < tol) * weight[None, :]).sum(axis=1)
    inl = dist[int(np.argmax(score))] < tol
    if inl.sum() < max(5, 0.25 * n):
        return None
    q = pts[inl]
    c = q.mean(axis=0)
    _, _, vt = np.linalg.svd(q - c, full_matrices=False)
    u = vt[0]
    # one refit on the points near the least-squares line
    dist2 = np.abs((pts - c) @ np.array([-u[1], u[0]]))
    inl2 = dist2 < tol
    if inl2.sum() >= 5:
        q = pts[inl2]
        c = q.mean(axis=0)
        _, _, vt = np.linalg.svd(q - c, full_matrices=False)
        u = vt[0]
    return c, u


def _intersect(l1: tuple[FloatArray, FloatArray],
               l2: tuple[FloatArray, FloatArray]) -> FloatArray | None:
    """Return the intersection of two lines given as (point, direction), or None if parallel."""
    (p, u), (q, v) = l1, l2
    A = np.array([u, -v]).T
    if abs(np.linalg.det(A)) < 1e-6:
        return None
    s, _ = np.linalg.solve(A, q - p)
    out: FloatArray = p + s * u
    return out


# --- corner order ---------------------------------------------------------------------------


def order_candidates(quad: FloatArray, size_mm: tuple[float, float]) -> list[BoardPose]:
    """Return the 4 poses of the cyclic corner orders of a clockwise quad (4, 2)."""
    return [pose_from_corners(np.roll(quad, -i, axis=0), size_mm) for i in range(4)]


def score_order(gray: U8Image, pose: BoardPose, template: BoardTemplate) -> float:
    """Return how well the spec's components match the dark pixels of the rectified board.

    The Pearson correlation (-1..1) between the template mask and the darkness of the grey
    (H, W) uint8 frame rectified by ``pose`` at the template's scale.
    """
    b = template.board
    rect = rectify(gray, pose, (b.width_mm, b.height_mm), template.px_per_mm,
                   cv2.INTER_AREA).astype(np.float32)
    dark = -rect
    std = float(dark.std())
    if std < 1e-3:
        return 0.0
    return float(((dark - float(dark.mean())) * template.mask).mean() / std)


def orient_quad(gray: U8Image, quad: FloatArray,
                template: BoardTemplate) -> tuple[BoardPose, float] | Failure:
    """Pick the corner order of ``quad`` whose rectified image matches the spec best.

    Returns:
        (pose, score) or ``Failure(NO_BOARD)`` when no order matches the layout.
    """
    return orient_quads(gray, [quad], template)


def orient_quads(gray: U8Image, quads: list[FloatArray],
                 template: BoardTemplate) -> tuple[BoardPose, float] | Failure:
    """Pick the quad and corner order whose rectified image matches the spec best.

    Returns:
        (pose, score) or ``Failure(NO_BOARD)`` when no order of any quad matches the layout.
    """
    b = template.board
    poses = [p for q in quads for p in order_candidates(q, (b.width_mm, b.height_mm))]
    scores = [score_order(gray, p, template) for p in poses]
    best = int(np.argmax(scores))
    if scores[best] < MIN_ORDER_SCORE:
        return Failure(FailureReason.NO_BOARD,
                       f"quadrilateral found but the layout does not match it (best "
                       f"correlation {scores[best]:.2f} < {MIN_ORDER_SCORE:g})")
    return poses[best], scores[best]


def free_orientation(quad: FloatArray, size_mm: tuple[float, float]) -> BoardPose:
    """Return a pose for a board without a spec: board (0, 0) at the quad's lowest-left corner.

    The side mapped to the board's x axis is the longer one in the image when the board is
    wider than tall (and the shorter one when taller), so the aspect ratio is kept.
    """
    best: tuple[float, int] | None = None
    w, h = size_mm
    for i in range(4):
        q = np.roll(quad, -i, axis=0)
        x_len = np.hypot(*(q[1] - q[0])) + np.hypot(*(q[2] - q[3]))
        y_len = np.hypot(*(q[3] - q[0])) + np.hypot(*(q[2] - q[1]))
        aspect_ok = (x_len >= y_len) == (w >= h) or abs(w - h) < 1e-9
        # lower-left on screen: large y (row), small x
        key = (0.0 if aspect_ok else 1e9) - float(q[0, 1]) + float(q[0, 0])
        if best is None or key < best[0]:
            best = (key, i)
    assert best is not None
    return pose_from_corners(np.roll(quad, -best[1], axis=0), size_mm)


def find_board(image_bgr: U8Image, board: BoardSpec,
               template: BoardTemplate | None = None) -> BoardPose | Failure:
    """Find the board in a (H, W, 3) uint8 BGR frame: its corners and homography mm -> px.

    Args:
        template: ``make_template(board)``, cached by the caller across frames.

    Returns:
        The pose (corners in board-frame order (0,0), (W,0), (W,H), (0,H)), or
        ``Failure(NO_BOARD)``.
    """
    quads = find_board_quads(image_bgr)
    if isinstance(quads, Failure):
        return quads
    tpl = template if template is not None else make_template(board)
    gray = np.asarray(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    res = orient_quads(gray, quads, tpl)
    if isinstance(res, Failure):
        return res
    return res[0]
