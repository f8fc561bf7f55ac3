"""Board layout by rectangle and ellipse detection in the rectified board image.

The frame is warped to the board at ``PX_PER_MM`` (row 0 at the board's top edge). Components
are darker than the board or of another colour: "component-ness" is the darkness against the
board's own brightness (a grey closing, which fills every dark feature narrower than
``BACKGROUND_MM``) plus the colour distance from the board. Pixels clearly above the board
form a mask; an opening by a disc wider than the cable and narrower than the smallest
component removes the cable. In each blob the level whose outline is sharpest is kept (a soft
cast shadow is left out), and its contour is fitted twice: ``cv2.minAreaRect`` with a
rectangularity check, and ``cv2.fitEllipse`` with a fit-residual filter.

With a spec, detections are matched to components (Hungarian assignment on centre distance,
with a penalty for a different shape kind); each matched centre is refined by fitting the
spec's outline to the image's edges (``detection.outline_fit``: blob centroids are biased by
the cast shadows), a component no blob matched is looked for by its outline alone, the
homography is refined from the matched centres together with the board corners, and each
component's residual is reported. Without a spec, a valid ``BoardSpec`` is built from the
detections alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import shapely
from scipy.optimize import linear_sum_assignment

from data.board import (
    BoardSpec,
    Circle,
    Component,
    ComponentKind,
    Ellipse,
    Rect,
    Shape,
    board_from_dict,
    shape_geometry,
)
from data.types import BoardPose, Failure, FailureReason, Layout
from detection.board import rect_to_board, rectify
from detection.outline_fit import contrast, gradients, refine_centre

FloatArray = npt.NDArray[np.float64]
U8Image = npt.NDArray[np.uint8]
F32Image = npt.NDArray[np.float32]

#: Scale of the rectified board image the layout is detected in, px per mm.
PX_PER_MM = 2.0
#: Dark features narrower than this (mm) are removed by the background closing.
BACKGROUND_MM = 44.0
#: Diameter (mm) of the opening disc: wider than the cable, narrower than any component.
OPENING_MM = 9.0
#: A pixel is "component" when it is this much darker than the board (share of board grey).
DARK_FRACTION = 0.18
#: Lab colour distance from the board that counts as much as full darkness.
CHROMA_SCALE = 60.0
#: Blobs smaller than this (mm^2) are ignored.
MIN_AREA_MM2 = 50.0
#: Blobs larger than this share of the board are ignored (shadows, the cable in a heap).
MAX_AREA_FRACTION = 0.05
#: Rectangularity (contour area / min-area-rect area) a rectangle must reach.
MIN_RECT_FILL = 0.86
#: Mean relative radial residual of contour points a fitted ellipse must stay under.
MAX_ELLIPSE_RESIDUAL = 0.05
#: Axis ratio b / a above which an ellipse is a circle.
CIRCLE_RATIO = 0.85
#: Level sets tried per blob, sharpest first, until one fits a shape.
LEVEL_TRIES = 3
#: A detection is matched to a component only within this centre distance (mm).
MATCH_GATE_MM = 10.0
#: Matching cost (mm) added when the detected kind differs from the component's.
KIND_PENALTY_MM = 4.0
#: An outline fit whose edge is weaker than this (component-ness per px) keeps the blob centre.
MIN_EDGE_STRENGTH = 0.01
#: A component no blob matched is still found by its outline alone when the fit lands within
#: this distance (mm) of its place in the spec ...
RESCUE_MOVE_MM = 2.5
#: ... and the component-ness just inside the outline exceeds that just outside by this much.
RESCUE_CONTRAST = 0.15
#: A layout matching fewer than this share of the spec's components is a mismatch.
MIN_MATCHED_FRACTION = 0.5


class ShapeKind(StrEnum):
    """The shape a detected blob was fitted as."""

    CIRCLE = "circle"
    ELLIPSE = "ellipse"
    RECT = "rect"
    BLOB = "blob"  # neither fit passed: a component partly hidden (by the cable) or clutter


@dataclass(frozen=True)
class DetectedShape:
    """One dark blob on the board, fitted as a shape, in the board frame (mm).

    Attributes:
        kind: the fitted shape kind.
        shape: the fitted shape, mm (for BLOB, the min-area rectangle).
        center_mm: (x, y) mm, the fitted centre (the ellipse's, or the contour's centroid).
        area_mm2: the blob's area.
        fit: fit quality 0..1 (rect fill, or 1 - ellipse residual / limit).
    """

    kind: ShapeKind
    shape: Shape
    center_mm: tuple[float, float]
    area_mm2: float
    fit: float


def _kind_of(shape: Shape) -> ShapeKind:
    if isinstance(shape, Circle):
        return ShapeKind.CIRCLE
    if isinstance(shape, Ellipse):
        return ShapeKind.ELLIPSE
    return ShapeKind.RECT


# --- detection ------------------------------------------------------------------------------


def _darkness(rect_bgr: U8Image, px_per_mm: float) -> tuple[npt.NDArray[np.float32], U8Image]:
    """Return ((h, w) float32 "component-ness", (h, w) uint8 grey) of a rectified board.

    Component-ness is the darkness 1 - grey / board grey plus the colour distance from the
    board (Lab a*, b*) over ``CHROMA_SCALE``: a cast shadow darkens the board without changing
    its colour, so coloured components stand out from their shadows. The board's grey is a
    grey closing at a quarter of the scale (cheap), blurred and upsampled: it fills every dark
    feature narrower than ``BACKGROUND_MM``.
    """
    gray = np.asarray(cv2.cvtColor(rect_bgr, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    h, w = gray.shape
    k = 0.25
    small_bgr = cv2.resize(rect_bgr, (max(1, round(w * k)), max(1, round(h * k))),
                           interpolation=cv2.INTER_AREA)
    small = cv2.cvtColor(small_bgr, cv2.COLOR_BGR2GRAY)
    ks = max(3, int(BACKGROUND_MM * px_per_mm * k) | 1)
    bg_small = cv2.morphologyEx(small, cv2.MORPH_CLOSE,
                                cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (ks, ks)))
    bg_small = cv2.blur(bg_small, (5, 5))
    bg = cv2.resize(bg_small, (w, h), interpolation=cv2.INTER_LINEAR).astype(np.float32)
    dark = 1.0 - gray.astype(np.float32) / np.maximum(bg, 1.0)
    lab = cv2.cvtColor(cv2.GaussianBlur(rect_bgr, (3, 3), 0), cv2.COLOR_BGR2Lab)
    ab = lab[:, :, 1:].astype(np.float32)
    # The board's colour: the median a*, b* of the brightest pixels (the bare board).
    lab_small = cv2.cvtColor(small_bgr, cv2.COLOR_BGR2Lab)
    bare = bg_small.astype(np.int16) - small.astype(np.int16) < 8
    ref = np.median(lab_small[:, :, 1:][bare], axis=0) if bare.any() else np.array([128, 128])
    chroma = np.hypot(ab[:, :, 0] - float(ref[0]), ab[:, :, 1] - float(ref[1]))
    score: npt.NDArray[np.float32] = (dark + chroma / CHROMA_SCALE).astype(np.float32)
    return score, gray


def _open_disc(mask: U8Image, diameter_px: float) -> U8Image:
    """Return the opening of a 0/255 mask by a disc, computed with two distance transforms."""
    r = diameter_px / 2
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    core = np.where(dist >= r, np.uint8(0), np.uint8(255))  # background: 0 at disc centres
    dist2 = cv2.distanceTransform(core, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    out: U8Image = np.where(dist2 < r, np.uint8(255), np.uint8(0))
    return out


def _sharpest_levels(dark: npt.NDArray[np.float32], grad: npt.NDArray[np.float32],
                     region: U8Image) -> list[float]:
    """Return the darkness levels whose level sets in ``region`` have the sharpest outlines.

    A component has a hard outline; its cast shadow is soft. Of the level sets
    ``dark > t`` inside the blob's region, the one whose outer contour has the highest mean
    grey gradient is the component itself; among levels within 85 % of the best, the
    lowest (the largest region, so inner markings are not taken for the outline) comes
    first, then the other levels, sharpest first.
    """
    inside = dark[region > 0]
    if inside.size == 0:
        return []
    hi = float(np.percentile(inside, 98))
    levels = np.linspace(DARK_FRACTION, max(DARK_FRACTION + 0.01, hi - 0.05), 12)
    found: list[tuple[float, float]] = []
    for t in levels:
        bw = np.where((dark > t) & (region > 0), np.uint8(255), np.uint8(0))
        contours, _ = cv2.findContours(bw, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            continue
        cnt = max(contours, key=cv2.contourArea)
        if len(cnt) < 8:
            continue
        pts = cnt.reshape(-1, 2)
        score = float(grad[pts[:, 1], pts[:, 0]].mean())
        found.append((float(t), score))
    if not found:
        return []
    best = max(f[1] for f in found)
    # levels ascend: the first good one is the largest
    first = next(t for t, score in found if score >= 0.85 * best)
    return [first] + [t for t, _ in sorted(found, key=lambda f: -f[1]) if t != first]


def fit_blob(contour: npt.NDArray[Any], to_mm: FloatArray, s: float) -> DetectedShape:
    """Fit one contour (N, 1, 2) int32 rectified px as a rectangle or an ellipse.

    Args:
        to_mm: (3, 3) map rectified px -> board mm.
        s: rectified scale, px per mm.
    """
    area_px = float(cv2.contourArea(contour))
    m = cv2.moments(contour)
    cu, cv_ = (m["m10"] / m["m00"], m["m01"] / m["m00"]) if m["m00"] > 0 else \
        tuple(contour.reshape(-1, 2).mean(axis=0))
    (ru, rv), (rw, rh), rang = cv2.minAreaRect(contour)
    rect_fill = area_px / max(rw * rh, 1e-9)
    ell_resid = math.inf
    ell: tuple[tuple[float, float], tuple[float, float], float] | None = None
    if len(contour) >= 5:
        (eu, ev), (ew, eh), eang = cv2.fitEllipse(contour)
        if ew > 1 and eh > 1:
            ell = ((eu, ev), (ew, eh), eang)
            ell_resid = _ellipse_residual(contour.reshape(-1, 2).astype(np.float64), ell)
            area_ratio = area_px / (math.pi * ew * eh / 4)
            if not 0.85 < area_ratio < 1.15:
                ell_resid = math.inf

    def mm(u: float, v: float) -> tuple[float, float]:
        p = to_mm @ np.array([u, v, 1.0])
        return (float(p[0] / p[2]), float(p[1] / p[2]))

    area_mm2 = area_px / (s * s)
    rect_shape = _rect_mm(mm(ru, rv), rw / s, rh / s, rang)
    if ell is not None and ell_resid < MAX_ELLIPSE_RESIDUAL and rect_fill < 0.9:
        (eu, ev), (ew, eh), eang = ell
        a, b, ang = ew / 2 / s, eh / 2 / s, -eang
        if b > a:
            a, b, ang = b, a, ang - 90.0
        fit = 1.0 - ell_resid / MAX_ELLIPSE_RESIDUAL
        centre = mm(eu, ev)
        if b / a > CIRCLE_RATIO:
            return DetectedShape(ShapeKind.CIRCLE, Circle(centre, (a + b) / 2), centre,
                                 area_mm2, fit)
        return DetectedShape(ShapeKind.ELLIPSE, Ellipse(centre, (a, b), _wrap180(ang)), centre,
                             area_mm2, fit)
    centre = mm(cu, cv_)
    if rect_fill >= MIN_RECT_FILL:
        return DetectedShape(ShapeKind.RECT, Rect(centre, rect_shape.size, rect_shape.angle_deg),
                             centre, area_mm2, min(1.0, rect_fill))
    return DetectedShape(ShapeKind.BLOB, rect_shape, centre, area_mm2, 0.0)


def _wrap180(angle: float) -> float:
    """Return the angle in (-90, 90] (a shape symmetric under a half turn)."""
    a = (angle + 90.0) % 180.0 - 90.0
    return 90.0 if a == -90.0 else a


def _rect_mm(centre: tuple[float, float], w: float, h: float, cv_angle: float) -> Rect:
    """Return a board-frame Rect from an OpenCV rotated rect in the rectified frame (v down)."""
    ang = -cv_angle  # v points down: a clockwise turn on screen is ccw in the board frame
    if h > w:
        w, h, ang = h, w, ang + 90.0
    return Rect(centre, (w, h), _wrap180(ang))


def _ellipse_residual(pts: FloatArray,
                      ell: tuple[tuple[float, float], tuple[float, float], float]) -> float:
    """Return the mean |r - 1| of (N, 2) points in the ellipse's normalised radius r."""
    (cu, cv_), (w, h), ang = ell
    t = math.radians(ang)
    c, s = math.cos(t), math.sin(t)
    d = pts - np.array([cu, cv_])
    x = d[:, 0] * c + d[:, 1] * s
    y = -d[:, 0] * s + d[:, 1] * c
    r = np.sqrt((x / (w / 2)) ** 2 + (y / (h / 2)) ** 2)
    return float(np.mean(np.abs(r - 1.0)))


def detect_shapes(image_bgr: U8Image, pose: BoardPose, size_mm: tuple[float, float],
                  px_per_mm: float = PX_PER_MM,
                  ignore: npt.NDArray[np.bool_] | None = None) -> list[DetectedShape]:
    """Detect the rectangular and elliptical components on the board; see ``detect_components``.
    """
    return detect_components(image_bgr, pose, size_mm, px_per_mm, ignore)[0]


def detect_components(image_bgr: U8Image, pose: BoardPose, size_mm: tuple[float, float],
                      px_per_mm: float = PX_PER_MM,
                      ignore: npt.NDArray[np.bool_] | None = None
                      ) -> tuple[list[DetectedShape], F32Image]:
    """Detect the rectangular and elliptical components on the board.

    Args:
        image_bgr: (H, W, 3) uint8 BGR frame.
        pose: the board pose in the frame.
        size_mm: board (width, height), mm.
        ignore: (H, W) bool pixels that are not components (the cable, when its mask is
            known); they are left out of the blobs.

    Returns:
        The detections (board frame, mm, in contour order) and the rectified (h, w) float32
        component-ness image they were found in (for ``layout_from_shapes``).
    """
    rect = rectify(image_bgr, pose, size_mm, px_per_mm)
    ignore_rect = None
    if ignore is not None:
        ig = rectify(np.where(ignore, np.uint8(255), np.uint8(0)), pose, size_mm, px_per_mm)
        ignore_rect = cv2.dilate(ig, np.ones((5, 5), np.uint8)) > 0
    dark, _ = _darkness(rect, px_per_mm)
    if ignore_rect is not None:
        dark = np.where(ignore_rect, np.float32(0.0), dark)
    return shapes_from_score(dark, size_mm, px_per_mm), dark


def shapes_from_score(dark: F32Image, size_mm: tuple[float, float],
                      px_per_mm: float = PX_PER_MM) -> list[DetectedShape]:
    """Fit every component blob of a rectified (h, w) float32 component-ness image."""
    mask = _open_disc(np.where(dark > DARK_FRACTION, np.uint8(255), np.uint8(0)),
                      OPENING_MM * px_per_mm)
    gx = cv2.Sobel(dark, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(dark, cv2.CV_32F, 0, 1, ksize=3)
    grad = np.asarray(cv2.magnitude(gx, gy), dtype=np.float32)
    to_mm = rect_to_board(size_mm, px_per_mm)
    s = px_per_mm
    max_area = MAX_AREA_FRACTION * size_mm[0] * size_mm[1]
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = mask.shape
    pad = math.ceil(2.0 * s) + 1
    grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * pad - 1, 2 * pad - 1))
    out = []
    for k in range(1, n):
        x, y, bw, bh, area = (int(v) for v in stats[k])
        if area / (s * s) < MIN_AREA_MM2 or area / (s * s) > max_area:
            continue
        x0, y0 = max(0, x - pad), max(0, y - pad)
        x1, y1 = min(w, x + bw + pad), min(h, y + bh + pad)
        region = np.asarray(cv2.dilate(
            np.where(labels[y0:y1, x0:x1] == k, np.uint8(255), np.uint8(0)), grow), np.uint8)
        sub_dark = dark[y0:y1, x0:x1]
        # The sharpest outline is the component's; where it fits no shape (a level just
        # taking in a rim of shadow), the next sharpest that does.
        fits: list[list[DetectedShape]] = []
        for t in _sharpest_levels(sub_dark, grad[y0:y1, x0:x1], region)[:LEVEL_TRIES]:
            level = np.where((sub_dark > t) & (region > 0), np.uint8(255), np.uint8(0))
            contours, _ = cv2.findContours(level, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            fits.append([fit_blob(cnt + np.array([x0, y0], np.int32), to_mm, s)
                         for cnt in contours if cv2.contourArea(cnt) / (s * s) >= MIN_AREA_MM2])
            if fits[-1] and all(f.kind != ShapeKind.BLOB for f in fits[-1]):
                break
        else:
            fits = fits[:1]
        out.extend(fits[-1] if fits else [])
    return out


def shapes_from_mask(mask: U8Image, size_mm: tuple[float, float],
                     px_per_mm: float = PX_PER_MM) -> list[DetectedShape]:
    """Fit every blob of a rectified (h, w) uint8 component mask as it is."""
    to_mm = rect_to_board(size_mm, px_per_mm)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    max_area = MAX_AREA_FRACTION * size_mm[0] * size_mm[1]
    out = []
    for cnt in contours:
        a = cv2.contourArea(cnt) / (px_per_mm * px_per_mm)
        if a < MIN_AREA_MM2 or a > max_area:
            continue
        out.append(fit_blob(cnt, to_mm, px_per_mm))
    return out


# --- matching against a spec ----------------------------------------------------------------


def match_components(shapes: list[DetectedShape], board: BoardSpec,
                     gate_mm: float = MATCH_GATE_MM) -> dict[str, int]:
    """Assign detections to spec components: component id -> index in ``shapes``.

    Hungarian assignment on centre distance (mm) plus ``KIND_PENALTY_MM`` for a different
    kind; pairs farther apart than ``gate_mm`` are never matched.
    """
    if not shapes or not board.components:
        return {}
    spec_c = np.array([c.shape.center for c in board.components])
    det_c = np.array([s.center_mm for s in shapes])
    dist = np.hypot(*(spec_c[:, None, :] - det_c[None, :, :]).transpose(2, 0, 1))
    penalty = np.array([[0.0 if _kind_of(c.shape) == s.kind else KIND_PENALTY_MM
                         for s in shapes] for c in board.components])
    cost = np.where(dist <= gate_mm, dist + penalty, 1e6)
    rows, cols = linear_sum_assignment(cost)
    return {board.components[r].id: int(c) for r, c in zip(rows, cols, strict=True)
            if cost[r, c] < 1e6}


def refine_pose(pose: BoardPose, board: BoardSpec, shapes: list[DetectedShape],
                matches: dict[str, int]) -> BoardPose:
    """Refine the homography from matched, well-fitted centres together with the corners.

    RANSAC (``cv2.findHomography``) on spec mm -> detected px; the refined pose is kept only
    when it moves no corner by more than 2 px and does not raise the median residual.
    """
    w, h = board.width_mm, board.height_mm
    src = [np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float64)]
    dst = [pose.corners_px]
    good = [(board.component(cid), shapes[k]) for cid, k in matches.items()
            if shapes[k].kind != ShapeKind.BLOB]
    if len(good) < 4:
        return pose
    src.append(np.array([c.shape.center for c, _ in good]))
    dst.append(pose.mm_to_px(np.array([s.center_mm for _, s in good])))
    # The corners are the surer points (sub-pixel edge fits): they count four times.
    src_a = np.concatenate([src[0]] * 3 + src)
    dst_a = np.concatenate([dst[0]] * 3 + dst)
    H_found, _ = cv2.findHomography(src_a, dst_a, cv2.RANSAC, 1.5)
    if H_found is None:
        return pose
    H: FloatArray = np.asarray(H_found, dtype=np.float64)
    corners = _apply(H, src[0])
    if np.hypot(*(corners - pose.corners_px).T).max() > 2.0:
        return pose
    new = BoardPose(corners, np.asarray(H / H[2, 2], dtype=np.float64))
    old_res = _residuals(pose, pose, board, shapes, matches)
    new_res = _residuals(new, pose, board, shapes, matches)
    if np.median(list(new_res.values())) > np.median(list(old_res.values())):
        return pose
    return new


def _apply(H: FloatArray, pts: FloatArray) -> FloatArray:
    q = np.concatenate([pts, np.ones((len(pts), 1))], axis=1) @ H.T
    out: FloatArray = q[:, :2] / q[:, 2:3]
    return out


def _residuals(new: BoardPose, old: BoardPose, board: BoardSpec, shapes: list[DetectedShape],
               matches: dict[str, int]) -> dict[str, float]:
    """Return per component id the distance (mm) from its spec centre to its detection.

    Detections are in the board frame of ``old``; they are mapped to pixels by ``old`` and
    back to mm by ``new``.
    """
    ids = list(matches)
    if not ids:
        return {}
    det = np.array([shapes[matches[i]].center_mm for i in ids])
    det_new = new.px_to_mm(old.mm_to_px(det))
    spec = np.array([board.component(i).shape.center for i in ids])
    d = np.hypot(*(det_new - spec).T)
    return {i: float(v) for i, v in zip(ids, d, strict=True)}


def layout_from_shapes(shapes: list[DetectedShape], pose: BoardPose, board: BoardSpec,
                       score: F32Image | None = None) -> Layout | Failure:
    """Match detections to the spec, refine the pose, and report residuals and misses.

    Args:
        score: the rectified component-ness image of ``detect_components``; when given, each
            matched component's centre is refined by fitting its spec outline to the image's
            edges (``detection.outline_fit``), which a cast shadow does not bias. ``shapes``
            is updated in place with the refined centres.
    """
    matches = match_components(shapes, board)
    n = len(board.components)
    if n and len(matches) < MIN_MATCHED_FRACTION * n:
        return Failure(FailureReason.LAYOUT_MISMATCH,
                       f"only {len(matches)} of {n} components of {board.name!r} found "
                       f"({len(shapes)} detections)")
    if score is not None:
        _refine_centres(shapes, matches, board, score)
    refined = refine_pose(pose, board, shapes, matches)
    residuals = _residuals(refined, pose, board, shapes, matches)
    missing = tuple(c.id for c in board.components if c.id not in matches)
    return Layout(board=board, pose=refined, residuals_mm=residuals, missing=missing)


def _refine_centres(shapes: list[DetectedShape], matches: dict[str, int], board: BoardSpec,
                    score: F32Image) -> None:
    """Replace the matched detections' centres by the spec-outline fit (see ``outline_fit``).

    A component no blob was matched to (a clip the cable runs through, merged with it; a
    pale bridge) is looked for by the outline fit alone, at its place in the spec: when the
    fit stays within ``RESCUE_MOVE_MM`` of that place and the image is clearly darker just
    inside the outline than just outside (``RESCUE_CONTRAST``), it is added to ``shapes``
    and ``matches``, with the spec's shape.
    """
    size = (board.width_mm, board.height_mm)
    s = score.shape[1] / board.width_mm
    to_rect = np.asarray(np.linalg.inv(rect_to_board(size, s)), dtype=np.float64)
    grads = gradients(score)
    for cid, k in matches.items():
        comp = board.component(cid)
        centre, strength = refine_centre(grads, to_rect, comp.shape, comp.shape.center, s)
        if strength > MIN_EDGE_STRENGTH:
            shapes[k] = replace(shapes[k], center_mm=centre)
    for comp in board.components:
        if comp.id in matches:
            continue
        centre, strength = refine_centre(grads, to_rect, comp.shape, comp.shape.center, s)
        if strength <= MIN_EDGE_STRENGTH or \
                math.dist(centre, comp.shape.center) > RESCUE_MOVE_MM:
            continue
        moved = replace(comp.shape, center=centre)
        c = contrast(score, to_rect, moved)
        if c >= RESCUE_CONTRAST:
            shapes.append(DetectedShape(_kind_of(comp.shape), moved, centre,
                                        float(shape_geometry(comp.shape).area), min(1.0, c)))
            matches[comp.id] = len(shapes) - 1


def detect_layout(image_bgr: U8Image, pose: BoardPose, board: BoardSpec,
                  ignore: npt.NDArray[np.bool_] | None = None) -> Layout | Failure:
    """Detect the spec's components in a (H, W, 3) uint8 BGR frame and refine the pose.

    Args:
        ignore: (H, W) bool pixels known not to be components (the cable's mask).

    Returns:
        The layout (refined pose, residual per matched id in mm, ids not found), or
        ``Failure(LAYOUT_MISMATCH)`` when fewer than half the components are found.
    """
    shapes, score = detect_components(image_bgr, pose, (board.width_mm, board.height_mm),
                                      ignore=ignore)
    return layout_from_shapes(shapes, pose, board, score)


# --- building a spec from the detections ----------------------------------------------------


_KIND_FOR = {ShapeKind.CIRCLE: (ComponentKind.PEG, "P"),
             ShapeKind.ELLIPSE: (ComponentKind.GUIDE, "E"),
             ShapeKind.RECT: (ComponentKind.CONNECTOR, "K")}


def spec_from_shapes(shapes: list[DetectedShape], size_mm: tuple[float, float],
                     name: str = "detected") -> BoardSpec:
    """Build a valid board spec from detections: circle -> peg, ellipse -> guide, rect ->
    connector; no tunnels. Blobs, shapes not inside the board and the smaller of two
    overlapping shapes are left out. Ids are by kind and position: top row first, left to right.
    """
    w, h = size_mm
    area = shapely.box(0.0, 0.0, w, h)
    cands = [s for s in shapes if s.kind != ShapeKind.BLOB]
    cands.sort(key=lambda s: -s.area_mm2)
    kept: list[tuple[DetectedShape, shapely.Geometry]] = []
    for s in cands:
        g = shape_geometry(s.shape)
        if not area.contains(g) or any(g.intersects(kg) for _, kg in kept):
            continue
        kept.append((s, g))
    ordered = sorted((s for s, _ in kept), key=lambda s: (-round(s.center_mm[1] / 20.0),
                                                          s.center_mm[0]))
    counters: dict[str, int] = {}
    comps = []
    for s in ordered:
        kind, prefix = _KIND_FOR[s.kind]
        counters[prefix] = counters.get(prefix, 0) + 1
        comps.append(Component(f"{prefix}{counters[prefix]:02d}", kind, _rounded(s.shape)))
    spec = BoardSpec(name, float(w), float(h), tuple(comps))
    return board_from_dict(spec.to_dict(), source=name)  # validates; shapes are kept valid


def _rounded(shape: Shape) -> Shape:
    """Round a shape's numbers to 0.01 mm / 0.1 deg (a spec meant for people to read)."""
    def r2(p: tuple[float, float]) -> tuple[float, float]:
        return (round(p[0], 2), round(p[1], 2))
    if isinstance(shape, Circle):
        return Circle(r2(shape.center), round(shape.radius, 2))
    if isinstance(shape, Rect):
        return Rect(r2(shape.center), r2(shape.size), round(shape.angle_deg, 1))
    return Ellipse(r2(shape.center), r2(shape.semi_axes), round(shape.angle_deg, 1))


def detect_layout_free(image_bgr: U8Image, pose: BoardPose, size_mm: tuple[float, float],
                       ignore: npt.NDArray[np.bool_] | None = None) -> Layout:
    """Detect the layout without a spec and build one (``"board": "detect"``).

    Args:
        ignore: (H, W) bool pixels known not to be components (the cable's mask).

    Returns:
        A layout whose board is built from the detections; residuals are those of the fits
        (0 for every component: the spec is the detection), nothing is missing.
    """
    shapes = detect_shapes(image_bgr, pose, size_mm, ignore=ignore)
    return layout_free_from_shapes(shapes, pose, size_mm)


def layout_free_from_shapes(shapes: list[DetectedShape], pose: BoardPose,
                            size_mm: tuple[float, float]) -> Layout:
    """Build the layout of ``detect_layout_free`` from detections already made."""
    spec = spec_from_shapes(shapes, size_mm)
    return Layout(board=spec, pose=pose, residuals_mm={c.id: 0.0 for c in spec.components},
                  missing=())
