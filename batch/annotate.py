"""Pre-annotations for labelling tools: the records, and conversions to and from ground truth.

An :class:`ImageAnn` is what one image's annotation holds: the board outline, each component
(rectangles as rotated boxes, circles and ellipses as ellipses), the cable centreline with its
sequence and confidence, and the detection's failure reason when it failed. It is built from a
detection (:func:`ann_from_detection`) or from a ground-truth JSON (:func:`ann_from_truth`,
the format ``batch synth`` writes), and turned back into ground truth by
:func:`truth_from_ann`. The writers live in ``batch.ann_cvat``, ``batch.ann_coco`` and
``batch.ann_labelstudio``; the readers in ``batch.ann_import``.

Pixels here are the project's: (x = column, y = row) with integer values at pixel centres
(OpenCV). Every file format counts from the top-left corner of the image instead (the centre
of the top-left pixel is (0.5, 0.5)): :data:`FILE_OFFSET` is added on export and taken off on
import, in one place each.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from batch.frames import frame_name
from batch.inputs import Frame, SourceKind, iter_source_frames, list_sources
from data.board import BoardSpec, Circle, ComponentKind, Rect, shape_outline
from data.errors import InputError
from data.synth import project_ellipse
from data.types import BoardPose, Failure, FailureReason, FrameDetection, Layout
from detection.board import find_board_quad
from detection.image import frame_px, work_frame
from detection.pipeline import Detector
from routing.encode import encode_path
from routing.graph import build_graph

FloatArray = npt.NDArray[np.float64]
XY = tuple[float, float]

#: Added to project pixels to get file coordinates (pixel centre -> top-left-corner origin).
FILE_OFFSET = 0.5
#: Decimals kept in the files (1/1000 px).
DECIMALS = 3
#: Label names besides the component kinds.
BOARD_LABEL = "board"
CABLE_LABEL = "cable"
FAILURE_LABEL = "detection_failed"
#: The component labels: every ComponentKind value.
COMPONENT_LABELS = tuple(k.value for k in ComponentKind)


class AnnFormat(StrEnum):
    """The annotation file formats ``batch annotate`` writes."""

    CVAT = "cvat"
    COCO = "coco"
    LABELSTUDIO = "labelstudio"


class ShapeName(StrEnum):
    """A component's shape as the ground truth names it."""

    RECT = "rect"
    CIRCLE = "circle"
    ELLIPSE = "ellipse"


@dataclass(frozen=True, eq=False)
class ComponentAnn:
    """One component in one image, in pixels.

    Attributes:
        id: the component id of the board spec.
        kind: a ComponentKind value (the label).
        shape: rect, circle or ellipse.
        tunnel: whether the cable can pass through it.
        center_px: (x, y) px.
        corners_px: rect only: (4, 2) float64 px (x, y), the spec's corner order.
        semi_axes_px: circle and ellipse: (major, minor) px.
        angle_deg: circle and ellipse: the major axis from the image x axis towards +y
            (down), as ``cv2.ellipse`` takes it, in [0, 180).
        entrances_px: tunnels: (2, 2) float64 px (x, y), or None.
        detected: False when detection did not find it (it is drawn where the spec puts it).
    """

    id: str
    kind: str
    shape: ShapeName
    tunnel: bool
    center_px: XY
    corners_px: FloatArray | None = None
    semi_axes_px: XY | None = None
    angle_deg: float = 0.0
    entrances_px: FloatArray | None = None
    detected: bool = True


@dataclass(frozen=True, eq=False)
class ImageAnn:
    """One image's annotation, in pixels.

    Attributes:
        name: the image file name as the annotation file refers to it.
        size: (W, H) px.
        board: the board's name, or None.
        board_corners_px: (4, 2) float64 px (x, y) in board-frame order (0, 0), (W, 0),
            (W, H), (0, H), or None when the board was not found.
        components: in board order.
        centreline_px: (N, 2) float64 px (x, y), one cable end to the other, or None.
        sequence: the cable's G_s sequence, or None.
        confidence: the tracer's confidence 0..1, or None (ground truth).
        failure: the detection's FailureReason value, or None.
        failure_detail: its human-readable detail.
    """

    name: str
    size: tuple[int, int]
    board: str | None = None
    board_corners_px: FloatArray | None = None
    components: tuple[ComponentAnn, ...] = field(default_factory=tuple)
    centreline_px: FloatArray | None = None
    sequence: tuple[int, ...] | None = None
    confidence: float | None = None
    failure: str | None = None
    failure_detail: str = ""


# --- geometry helpers --------------------------------------------------------------------------


def rotated_box(corners_px: FloatArray) -> tuple[XY, XY, float, int]:
    """Fit a rotated box to a (4, 2) quad of px (x, y) corners in the spec's order.

    Returns:
        (centre, (w, h), angle_deg, hand): ``w`` along corner 0 -> 1, ``h`` along 1 -> 2,
        ``angle_deg`` the direction of 0 -> 1 from the image x axis towards +y (clockwise on
        screen, as CVAT's ``rotation``), in [0, 360); ``hand`` +1 when the corners run
        clockwise on screen (0 is the box's top-left), -1 when anticlockwise (0 is its
        bottom-left; the usual case for a board seen from above).
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    e_u = (c[1] - c[0]) + (c[2] - c[3])
    e_v = (c[2] - c[1]) + (c[3] - c[0])
    w = 0.5 * (float(np.hypot(*(c[1] - c[0]))) + float(np.hypot(*(c[2] - c[3]))))
    h = 0.5 * (float(np.hypot(*(c[2] - c[1]))) + float(np.hypot(*(c[3] - c[0]))))
    angle = math.degrees(math.atan2(float(e_u[1]), float(e_u[0]))) % 360.0
    cross = float(e_u[0] * e_v[1] - e_u[1] * e_v[0])
    centre = c.mean(axis=0)
    return (float(centre[0]), float(centre[1])), (w, h), angle, 1 if cross >= 0 else -1


def box_corners(center: XY, size: XY, angle_deg: float, hand: int) -> FloatArray:
    """Return the (4, 2) float64 px corners of a rotated box in the spec's order.

    The inverse of :func:`rotated_box` (see there for ``angle_deg`` and ``hand``).
    """
    w, h = size
    t = math.radians(angle_deg)
    u = np.array([math.cos(t), math.sin(t)])
    n = np.array([-math.sin(t), math.cos(t)]) * (1.0 if hand >= 0 else -1.0)
    signs = ((-1, -1), (1, -1), (1, 1), (-1, 1))
    cxy = np.asarray(center, dtype=np.float64)
    out: FloatArray = np.array([cxy + sx * 0.5 * w * u + sy * 0.5 * h * n for sx, sy in signs])
    return out


def handedness(board_corners_px: FloatArray | None) -> int:
    """Return +1 when the board's corners run clockwise on screen, -1 otherwise (or unknown).

    Component corners share the board's handedness (both are anticlockwise in the board
    frame), which tells an importer how a box's corners map to the spec's order.
    """
    if board_corners_px is None:
        return -1
    b = np.asarray(board_corners_px, dtype=np.float64)
    x, y = b[:, 0], b[:, 1]
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    return 1 if area2 > 0 else -1


def ellipse_polygon(center: XY, semi_axes: XY, angle_deg: float, n: int = 32) -> FloatArray:
    """Return (n, 2) float64 px points on an ellipse (``cv2.ellipse`` angle convention)."""
    a, b = semi_axes
    t = np.arange(n) * (2 * math.pi / n)
    r = math.radians(angle_deg)
    local = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
    rot = np.array([[math.cos(r), -math.sin(r)], [math.sin(r), math.cos(r)]])
    out: FloatArray = local @ rot.T + np.asarray(center, dtype=np.float64)
    return out


def component_outline(comp: ComponentAnn) -> FloatArray:
    """Return a component's outline as (N, 2) float64 px (rect corners or 32 ellipse points)."""
    if comp.corners_px is not None:
        return np.asarray(comp.corners_px, dtype=np.float64)
    assert comp.semi_axes_px is not None
    return ellipse_polygon(comp.center_px, comp.semi_axes_px, comp.angle_deg)


def board_homography(board: BoardSpec, corners_px: FloatArray) -> FloatArray:
    """Return the (3, 3) float64 homography board mm -> px from the four board corners.

    Solved in float64 (``cv2.getPerspectiveTransform`` takes float32 points only).
    """
    src = np.array([[0, 0], [board.width_mm, 0], [board.width_mm, board.height_mm],
                    [0, board.height_mm]], dtype=np.float64)
    dst = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    A = np.zeros((8, 8))
    rhs = np.zeros(8)
    for k, ((x, y), (u, v)) in enumerate(zip(src, dst, strict=True)):
        A[2 * k] = [x, y, 1, 0, 0, 0, -u * x, -u * y]
        A[2 * k + 1] = [0, 0, 0, x, y, 1, -v * x, -v * y]
        rhs[2 * k], rhs[2 * k + 1] = u, v
    try:
        h = np.linalg.solve(A, rhs)
    except np.linalg.LinAlgError as err:
        raise InputError(f"board corners {np.round(dst, 1).tolist()!r}: degenerate "
                         "quadrilateral") from err
    out: FloatArray = np.append(h, 1.0).reshape(3, 3)
    return out


def _apply(H: FloatArray, pts: FloatArray) -> FloatArray:
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    q = np.concatenate([p, np.ones((len(p), 1))], axis=1) @ H.T
    out: FloatArray = q[:, :2] / q[:, 2:3]
    return out


# --- from a detection ----------------------------------------------------------------------------


def components_px(board: BoardSpec, H_mm_to_px: FloatArray,
                  missing: tuple[str, ...] = ()) -> tuple[ComponentAnn, ...]:
    """Project every component of ``board`` into the image through ``H_mm_to_px`` (3, 3)."""
    out: list[ComponentAnn] = []
    for comp in board.components:
        shape = comp.shape
        centre = _apply(H_mm_to_px, np.array([shape.center]))[0]
        ents = None if comp.tunnel is None else _apply(
            H_mm_to_px, np.array(comp.tunnel.entrances, dtype=np.float64))
        common: dict[str, Any] = {"id": comp.id, "kind": comp.kind.value,
                                  "tunnel": comp.tunnel is not None, "entrances_px": ents,
                                  "detected": comp.id not in missing}
        if isinstance(shape, Rect):
            corners = _apply(H_mm_to_px, shape_outline(shape))
            out.append(ComponentAnn(shape=ShapeName.RECT,
                                    center_px=(float(centre[0]), float(centre[1])),
                                    corners_px=corners, **common))
            continue
        if isinstance(shape, Circle):
            name, axes, ang = ShapeName.CIRCLE, (shape.radius, shape.radius), 0.0
        else:
            name, axes, ang = ShapeName.ELLIPSE, shape.semi_axes, shape.angle_deg
        c, ax, a = project_ellipse(H_mm_to_px, shape.center, axes, ang)
        out.append(ComponentAnn(shape=name, center_px=c, semi_axes_px=ax, angle_deg=a,
                                **common))
    return tuple(out)


def ann_from_detection(name: str, size: tuple[int, int], result: FrameDetection | Failure,
                       layout: Layout | None = None, quad_px: FloatArray | None = None,
                       sequence: tuple[int, ...] | None = None) -> ImageAnn:
    """Build a pre-annotation from a detection, or from what was found before it failed.

    Args:
        name: the image's file name in the annotation.
        size: (W, H) px.
        result: the detection, or its Failure.
        layout: for a failure: the layout found before the cable stage failed, if any.
        quad_px: for a failure without a layout: the board quadrilateral (4, 2) px, if any.
        sequence: the cable's encoded sequence (for a detection).
    """
    if isinstance(result, FrameDetection):
        layout = result.layout
    corners: FloatArray | None = None
    comps: tuple[ComponentAnn, ...] = ()
    board_name: str | None = None
    if layout is not None:
        corners = np.asarray(layout.pose.corners_px, dtype=np.float64)
        comps = components_px(layout.board, layout.pose.H_mm_to_px, layout.missing)
        board_name = layout.board.name
    elif quad_px is not None:
        corners = np.asarray(quad_px, dtype=np.float64)
    if isinstance(result, Failure):
        return ImageAnn(name, size, board_name, corners, comps, failure=result.reason.value,
                        failure_detail=result.detail)
    cable = result.cable
    return ImageAnn(name, size, board_name, corners, comps,
                    np.asarray(cable.points_px, dtype=np.float64), sequence,
                    float(cable.confidence))


# --- ground truth JSON ---------------------------------------------------------------------------


def _points(value: Any, where: str, n: int | None = None) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.zeros((0, 0))
    if arr.ndim != 2 or arr.shape[1] != 2 or (n is not None and len(arr) != n) or \
            not np.isfinite(arr).all() or len(arr) == 0:
        want = f"{n} [x, y] points" if n is not None else "a list of [x, y] points"
        raise InputError(f"{where}: expected {want}, got {_short(value)}")
    return arr


def _pair(value: Any, where: str) -> XY:
    p = _points([value], where, 1)[0]
    return (float(p[0]), float(p[1]))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def read_json(path: Path) -> Any:
    """Return the parsed JSON of an annotation file.

    Raises:
        InputError: naming the file, when it cannot be read or is not valid JSON.
    """
    try:
        return json.loads(path.read_text("utf-8"))
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: cannot read: {err}") from err
    except json.JSONDecodeError as err:
        raise InputError(f"{path}: not valid JSON: {err}") from err


def ann_from_truth(truth: Any, source: str = "truth") -> ImageAnn:
    """Parse a ground-truth object (``batch synth``'s format) into an :class:`ImageAnn`.

    Raises:
        InputError: naming ``source`` and the key, for a missing or malformed field.
    """
    if not isinstance(truth, dict):
        raise InputError(f"{source}: expected a JSON object, got {_short(truth)}")

    def need(obj: dict[str, Any], key: str, where: str) -> Any:
        if key not in obj:
            raise InputError(f"{source}: {where}: missing key {key!r}")
        return obj[key]

    size_v = need(truth, "image_size", "$")
    if not (isinstance(size_v, list) and len(size_v) == 2 and
            all(isinstance(v, int) and v > 0 for v in size_v)):
        raise InputError(f"{source}: $.image_size: expected [W, H] > 0, got {_short(size_v)}")
    name = str(truth.get("image", ""))
    corners_v = truth.get("board_corners_px")
    corners = None if corners_v is None else _points(corners_v, f"{source}: "
                                                     "$.board_corners_px", 4)
    comps: list[ComponentAnn] = []
    comps_v = truth.get("components", [])
    if not isinstance(comps_v, list):
        raise InputError(f"{source}: $.components: expected a list, got {_short(comps_v)}")
    for i, c in enumerate(comps_v):
        w = f"$.components[{i}]"
        if not isinstance(c, dict):
            raise InputError(f"{source}: {w}: expected an object, got {_short(c)}")
        shape_s = need(c, "shape", w)
        try:
            shape = ShapeName(shape_s)
        except ValueError:
            raise InputError(f"{source}: {w}.shape: unknown shape {shape_s!r}; expected one "
                             f"of {', '.join(repr(s.value) for s in ShapeName)}") from None
        kind = str(need(c, "kind", w))
        if kind not in COMPONENT_LABELS:
            raise InputError(f"{source}: {w}.kind: unknown kind {kind!r}; expected one of "
                             f"{', '.join(map(repr, COMPONENT_LABELS))}")
        ents = c.get("entrances_px")
        common: dict[str, Any] = {
            "id": str(need(c, "id", w)), "kind": kind, "shape": shape,
            "tunnel": bool(c.get("tunnel", False)),
            "center_px": _pair(need(c, "center_px", w), f"{source}: {w}.center_px"),
            "entrances_px": None if ents is None else _points(ents, f"{source}: "
                                                              f"{w}.entrances_px", 2),
            "detected": bool(c.get("detected", True))}
        if shape is ShapeName.RECT:
            comps.append(ComponentAnn(corners_px=_points(need(c, "corners_px", w),
                                                         f"{source}: {w}.corners_px", 4),
                                      **common))
        else:
            axes = _pair(need(c, "semi_axes_px", w), f"{source}: {w}.semi_axes_px")
            ang = c.get("angle_deg", 0.0)
            if isinstance(ang, bool) or not isinstance(ang, int | float):
                raise InputError(f"{source}: {w}.angle_deg: expected a number, got "
                                 f"{_short(ang)}")
            comps.append(ComponentAnn(semi_axes_px=axes, angle_deg=float(ang), **common))
    cable = truth.get("cable") or {}
    line_v = cable.get("centreline_px") if isinstance(cable, dict) else None
    line = None if line_v is None else _points(line_v, f"{source}: $.cable.centreline_px")
    seq_v = truth.get("sequence")
    if seq_v is not None and not (isinstance(seq_v, list) and
                                  all(isinstance(v, int) for v in seq_v)):
        raise InputError(f"{source}: $.sequence: expected a list of integers, got "
                         f"{_short(seq_v)}")
    board = truth.get("board")
    return ImageAnn(name=name, size=(int(size_v[0]), int(size_v[1])),
                    board=board if isinstance(board, str) else None,
                    board_corners_px=corners, components=tuple(comps), centreline_px=line,
                    sequence=None if seq_v is None else tuple(seq_v))


def _r(a: Any) -> Any:
    return np.round(np.asarray(a, dtype=np.float64), DECIMALS).tolist()


def truth_from_ann(ann: ImageAnn, board: BoardSpec | None) -> tuple[dict[str, Any], list[str]]:
    """Return the ground-truth object of an annotation, and warnings.

    With a board and the board's corners, the centreline is also mapped to mm (through the
    homography of the four corners), tunnel entrances are projected from the spec, and the
    sequence is encoded from the (possibly corrected) centreline; a warning notes where it
    differs from the annotated one.
    """
    warnings: list[str] = []
    H = None
    if board is not None and ann.board_corners_px is not None:
        H = board_homography(board, ann.board_corners_px)
    comps: list[dict[str, Any]] = []
    for c in ann.components:
        d: dict[str, Any] = {"id": c.id, "kind": c.kind, "tunnel": c.tunnel,
                             "shape": c.shape.value, "center_px": _r(c.center_px)}
        if c.shape is ShapeName.RECT:
            d["corners_px"] = _r(c.corners_px)
        else:
            assert c.semi_axes_px is not None
            d["semi_axes_px"] = _r(c.semi_axes_px)
            d["angle_deg"] = round(c.angle_deg, DECIMALS)
        ents = c.entrances_px
        if ents is None and H is not None and board is not None:
            spec = next((s for s in board.components if s.id == c.id), None)
            if spec is not None and spec.tunnel is not None:
                ents = _apply(H, np.array(spec.tunnel.entrances, dtype=np.float64))
        if ents is not None:
            d["entrances_px"] = _r(ents)
        if not c.detected:
            d["detected"] = False
        comps.append(d)
    truth: dict[str, Any] = {"board": board.name if board is not None else ann.board,
                             "image_size": list(ann.size), "image": ann.name}
    if ann.board_corners_px is not None:
        truth["board_corners_px"] = _r(ann.board_corners_px)
    truth["components"] = comps
    seq = ann.sequence
    if ann.centreline_px is not None:
        cable: dict[str, Any] = {"centreline_px": _r(ann.centreline_px)}
        if H is not None and board is not None:
            mm = _apply(np.asarray(np.linalg.inv(H), dtype=np.float64), ann.centreline_px)
            cable["centreline_mm"] = _r(mm)
            cable["length_mm"] = round(float(np.hypot(*np.diff(mm, axis=0).T).sum()), 3)
            encoded = encode_path(build_graph(board), mm).sequence
            if seq is not None and encoded not in (tuple(seq), tuple(seq)[::-1]):
                warnings.append(f"{ann.name}: the annotated sequence {list(seq)!r} does not "
                                f"match the centreline's {list(encoded)!r}; kept the "
                                "centreline's")
            seq = encoded
        truth["cable"] = cable
    if seq is not None:
        truth["sequence"] = list(seq)
    if H is not None:
        truth["camera"] = {"size": list(ann.size), "H_mm_to_px": np.round(H, 9).tolist()}
    return truth, warnings


# --- detecting the frames of the inputs ----------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DetectedFrame:
    """One input frame through detection.

    Attributes:
        name: a unique, file-name-safe stem for the frame (``batch.frames.frame_name``).
        frame: the frame as read (``image`` None when it could not be decoded).
        is_bag: whether it comes from a bag (its image exists only in memory).
        result: the detection or its failure.
        ann: the pre-annotation (named ``name`` + suffix).
        times_ms: the detection's stage times.
    """

    name: str
    frame: Frame
    is_bag: bool
    result: FrameDetection | Failure
    ann: ImageAnn
    times_ms: dict[str, float]


def _root(inputs: list[str]) -> str:
    """Return the folder frame names are relative to (a ROS2 bag folder's parent, so its
    frames are named after it)."""
    def base(p: Path) -> Path:
        bag_dir = p.is_dir() and (p / "metadata.yaml").is_file()
        return p.resolve() if p.is_dir() and not bag_dir else p.resolve().parent

    dirs = [str(base(Path(p))) for p in inputs if Path(p).exists()]
    return os.path.commonpath(dirs) if dirs else os.getcwd()


def _partial(img: npt.NDArray[np.uint8], board: BoardSpec, failure: Failure,
             found: tuple[BoardPose | None, Layout | None]
             ) -> tuple[Layout | None, FloatArray | None]:
    """Return what detection finds before the stage that failed: a layout, or the board quad.

    ``found`` is what the detector got to (``Detector.found``, frame px; a small board in a
    large frame is found in a crop round it). For a layout mismatch the components are drawn
    where the spec puts them, all marked not detected. With no board found, the frame is
    searched again for a quad alone.
    """
    pose, layout = found
    if layout is not None:
        return layout, None
    if pose is not None:
        return Layout(board, pose, {}, tuple(c.id for c in board.components)), None
    if failure.reason in (FailureReason.BAD_IMAGE, FailureReason.IMAGE_TOO_SMALL,
                          FailureReason.IMAGE_TOO_LARGE, FailureReason.BLANK_IMAGE):
        return None, None
    work, s = work_frame(img)  # as the detector sees it; the quad in the frame's pixels
    quad = find_board_quad(work)
    return None, None if isinstance(quad, Failure) else frame_px(np.asarray(quad, np.float64), s)


def detect_frames(inputs: list[str], board: BoardSpec, color: str = "auto"
                  ) -> Iterator[DetectedFrame]:
    """Detect every frame of the inputs (images, directories, globs, bags), lazily.

    A frame that cannot be decoded, or where detection fails, is still yielded, with
    whatever was found before the failure in its annotation. Image frames keep their file's
    suffix in the annotation's name; bag frames are named ``<bag>_<index>.jpg``.

    Raises:
        InputError: for a path that does not exist, or a bad colour.
    """
    detector = Detector(board, color=color)
    graph = build_graph(board)
    root = _root(inputs)
    for source in list_sources(inputs):
        is_bag = source.kind is SourceKind.BAG
        for frame in iter_source_frames(source):
            stem = frame_name(frame.source, frame.index, root, is_bag)
            suffix = ".jpg" if is_bag else Path(frame.source).suffix.lower()
            fname = stem + suffix
            if frame.image is None:
                fail = Failure(FailureReason.DECODE_ERROR, frame.error or "")
                ann = ImageAnn(fname, (0, 0), board.name, failure=fail.reason.value,
                               failure_detail=fail.detail)
                yield DetectedFrame(stem, frame, is_bag, fail, ann, {})
                continue
            h, w = frame.image.shape[:2]
            t0 = time.perf_counter_ns()
            res = detector.detect(frame.image)
            times = dict(res.times_ms) if isinstance(res, FrameDetection) else \
                {"total": (time.perf_counter_ns() - t0) / 1e6}
            if isinstance(res, Failure):
                layout, quad = _partial(frame.image, board, res, detector.found)
                ann = ann_from_detection(fname, (w, h), res, layout, quad)
            else:
                assert res.cable.points_mm is not None
                seq = encode_path(graph, res.cable.points_mm).sequence
                ann = ann_from_detection(fname, (w, h), res, sequence=tuple(seq))
            yield DetectedFrame(stem, frame, is_bag, res, ann, times)
