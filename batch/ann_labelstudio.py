"""Write annotations as Label Studio tasks with ``predictions``, and the labelling config.

Every coordinate is a percentage of the image size (``100 * x / W``, ``100 * y / H``,
measured from the top-left image corner). Per task, one prediction whose ``result`` holds:

- ``polygonlabels`` (``from_name="outline"``): the board (label ``board``, closed) and the
  cable centreline (label ``cable``). Label Studio has no stable polyline tag (only the
  beta ``VectorLabels``), so the centreline is a polygon whose points are the polyline in
  order; its closing edge, last point back to the first, means nothing. A polygon keeps
  the order and is edited point by point, which keypoints (one region per point) are not;
- ``rectanglelabels`` (``from_name="component"``): rectangular components. Label Studio's
  ``x, y`` is the box's top-left corner and ``rotation`` (degrees, clockwise) turns the box
  about that corner;
- ``ellipselabels`` (``from_name="round"``): round components; ``x, y`` is the centre
  (the docs say top-left, the code uses the centre), ``radiusX`` in % of W along the
  ellipse's own axis, ``radiusY`` in % of H;
- ``textarea`` per region (the region's ``id``): ``component_id`` for components,
  ``sequence`` for the cable;
- ``choices`` ``failure`` and ``textarea`` ``failure_detail`` on images where detection
  failed. The prediction's ``score`` is the cable's confidence.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlparse
from xml.sax.saxutils import quoteattr

import numpy as np

from batch.annotate import (
    BOARD_LABEL,
    CABLE_LABEL,
    COMPONENT_LABELS,
    DECIMALS,
    FILE_OFFSET,
    ComponentAnn,
    FloatArray,
    ImageAnn,
    ShapeName,
    box_corners,
    handedness,
    read_json,
    rotated_box,
)
from data.errors import InputError
from data.types import FailureReason

#: Shown as the predictions' model.
MODEL_VERSION = "cable-routing-batch"
#: Default image URL prefix: Label Studio's local file serving, with
#: ``LABEL_STUDIO_LOCAL_FILES_DOCUMENT_ROOT`` set to the output directory.
DEFAULT_URL_PREFIX = "/data/local-files/?d=images/"


def labeling_config() -> str:
    """Return the labelling-interface XML the tasks are made for."""
    kinds = "".join(f'    <Label value={quoteattr(k)}/>\n' for k in COMPONENT_LABELS)
    reasons = "".join(f'    <Choice value={quoteattr(r.value)}/>\n' for r in FailureReason)
    return (
        "<View>\n"
        '  <Image name="image" value="$image" zoom="true"/>\n'
        '  <PolygonLabels name="outline" toName="image">\n'
        f'    <Label value="{BOARD_LABEL}"/>\n    <Label value="{CABLE_LABEL}"/>\n'
        "  </PolygonLabels>\n"
        f'  <RectangleLabels name="component" toName="image">\n{kinds}'
        "  </RectangleLabels>\n"
        f'  <EllipseLabels name="round" toName="image">\n{kinds}'
        "  </EllipseLabels>\n"
        '  <TextArea name="component_id" toName="image" perRegion="true" maxSubmissions="1"/>\n'
        '  <TextArea name="sequence" toName="image" perRegion="true" maxSubmissions="1"/>\n'
        f'  <Choices name="failure" toName="image" choice="single">\n{reasons}'
        "  </Choices>\n"
        '  <TextArea name="failure_detail" toName="image" maxSubmissions="1"/>\n'
        "</View>\n")


def _pct(points_px: FloatArray, size: tuple[int, int]) -> list[list[float]]:
    W, H = size
    p = (np.asarray(points_px, dtype=np.float64) + FILE_OFFSET) * np.array([100 / W, 100 / H])
    out: list[list[float]] = np.round(p, DECIMALS + 2).tolist()
    return out


def _task(ann: ImageAnn, url_prefix: str) -> dict[str, Any]:
    W, H = ann.size
    results: list[dict[str, Any]] = []

    def region(kind: str, from_name: str, value: dict[str, Any]) -> str:
        rid = f"r{len(results) + 1}"
        results.append({"id": rid, "from_name": from_name, "to_name": "image", "type": kind,
                        "original_width": W, "original_height": H, "image_rotation": 0,
                        "value": value})
        return rid

    def text(rid: str, from_name: str, value: str) -> None:
        results.append({"id": rid, "from_name": from_name, "to_name": "image",
                        "type": "textarea", "value": {"text": [value]}})

    if ann.board_corners_px is not None:
        region("polygonlabels", "outline", {"points": _pct(ann.board_corners_px, ann.size),
                                            "closed": True, "polygonlabels": [BOARD_LABEL]})
    for c in ann.components:
        if c.shape is ShapeName.RECT:
            assert c.corners_px is not None
            (cx, cy), (w, h), angle, _hand = rotated_box(c.corners_px)
            t = math.radians(angle)
            # the unrotated top-left corner, turned about the centre
            tlx = cx + FILE_OFFSET - 0.5 * w * math.cos(t) + 0.5 * h * math.sin(t)
            tly = cy + FILE_OFFSET - 0.5 * w * math.sin(t) - 0.5 * h * math.cos(t)
            nd = DECIMALS + 2
            rid = region("rectanglelabels", "component", {
                "x": round(100 * tlx / W, nd), "y": round(100 * tly / H, nd),
                "width": round(100 * w / W, nd), "height": round(100 * h / H, nd),
                "rotation": round(angle, DECIMALS), "rectanglelabels": [c.kind]})
        else:
            assert c.semi_axes_px is not None
            nd = DECIMALS + 2
            rid = region("ellipselabels", "round", {
                "x": round(100 * (c.center_px[0] + FILE_OFFSET) / W, nd),
                "y": round(100 * (c.center_px[1] + FILE_OFFSET) / H, nd),
                "radiusX": round(100 * c.semi_axes_px[0] / W, nd),
                "radiusY": round(100 * c.semi_axes_px[1] / H, nd),
                "rotation": round(c.angle_deg, DECIMALS), "ellipselabels": [c.kind]})
        text(rid, "component_id", c.id)
    if ann.centreline_px is not None:
        rid = region("polygonlabels", "outline", {"points": _pct(ann.centreline_px, ann.size),
                                                  "closed": False,
                                                  "polygonlabels": [CABLE_LABEL]})
        if ann.sequence is not None:
            text(rid, "sequence", " ".join(map(str, ann.sequence)))
    if ann.failure is not None:
        results.append({"id": "failure", "from_name": "failure", "to_name": "image",
                        "type": "choices", "value": {"choices": [ann.failure]}})
        results.append({"id": "failure_detail", "from_name": "failure_detail",
                        "to_name": "image", "type": "textarea",
                        "value": {"text": [ann.failure_detail]}})
    pred: dict[str, Any] = {"model_version": MODEL_VERSION, "result": results}
    if ann.confidence is not None:
        pred["score"] = round(ann.confidence, DECIMALS)
    return {"data": {"image": url_prefix + ann.name, "board": ann.board or ""},
            "predictions": [pred]}


def labelstudio_tasks(anns: Sequence[ImageAnn],
                      url_prefix: str = DEFAULT_URL_PREFIX) -> list[dict[str, Any]]:
    """Return the Label Studio import tasks, one per image."""
    return [_task(a, url_prefix) for a in anns]


def labelstudio_json(anns: Sequence[ImageAnn], url_prefix: str = DEFAULT_URL_PREFIX) -> bytes:
    """Return the tasks as UTF-8 JSON bytes."""
    return (json.dumps(labelstudio_tasks(anns, url_prefix), indent=1) + "\n").encode("utf-8")


# --- reading back -----------------------------------------------------------------------------


def read_labelstudio(path: Path) -> list[ImageAnn]:
    """Parse Label Studio tasks (a JSON list) written by ``batch annotate`` and corrected.

    Per task the newest annotation that was not cancelled is read, else the first
    prediction (the tasks as written). An image whose regions give no size gets (0, 0):
    the importer takes it from the image file.

    Raises:
        InputError: for bad JSON, a task without an image, an unknown label or region type,
            a component region without its ``component_id``, or bad coordinates.
    """
    doc = read_json(path)
    if not isinstance(doc, list):
        raise InputError(f"{path}: expected a JSON list of Label Studio tasks")
    return [_read_task(t, f"{path}: $[{i}]") for i, t in enumerate(doc)]


def _read_task(task: Any, where: str) -> ImageAnn:
    if not isinstance(task, dict) or not isinstance(task.get("data"), dict):
        raise InputError(f"{where}: expected a task object with 'data'")
    url = task["data"].get("image")
    if not isinstance(url, str) or not url:
        raise InputError(f"{where}.data.image: missing image")
    query = parse_qs(urlparse(url).query)
    name = Path(query["d"][0] if "d" in query else urlparse(url).path).name
    done = [a for a in task.get("annotations") or []
            if isinstance(a, dict) and not a.get("was_cancelled")]
    source, key = (done[-1], "annotations") if done else \
        ((task.get("predictions") or [{}])[0], "predictions")
    results = source.get("result") if isinstance(source, dict) else None
    if not isinstance(results, list):
        raise InputError(f"{where}.{key}: expected a 'result' list")
    texts: dict[tuple[str, str], str] = {}
    for r in results:
        if isinstance(r, dict) and r.get("type") == "textarea":
            value = (r.get("value") or {}).get("text") or [""]
            texts[(str(r.get("id")), str(r.get("from_name")))] = str(value[0])
    board = str(task["data"].get("board") or "") or None
    corners: FloatArray | None = None
    line: FloatArray | None = None
    seq: tuple[int, ...] | None = None
    pending: list[tuple[dict[str, Any], dict[str, Any], tuple[int, int], str, str]] = []
    failure: str | None = None
    size = (0, 0)
    for k, r in enumerate(results):
        w = f"{where}.{key}.result[{k}]"
        kind = r.get("type") if isinstance(r, dict) else None
        if kind in ("textarea", None):
            continue
        if kind == "choices":
            failure = str(((r.get("value") or {}).get("choices") or [""])[0]) or None
            continue
        if "original_width" in r and "original_height" in r:
            size = (int(r["original_width"]), int(r["original_height"]))
        value = r.get("value") or {}
        rid = str(r.get("id"))
        if kind == "polygonlabels":
            label = (value.get("polygonlabels") or [""])[0]
            pts = _px(value.get("points"), size, f"{w}.value.points")
            if label == BOARD_LABEL:
                if len(pts) != 4:
                    raise InputError(f"{w}: the board outline needs 4 corners, got {len(pts)}")
                corners = pts
            elif label == CABLE_LABEL:
                line = pts
                text = texts.get((rid, "sequence"), "").split()
                try:
                    seq = tuple(int(v) for v in text) or None
                except ValueError:
                    raise InputError(f"{w}: sequence {' '.join(text)!r} is not integers") \
                        from None
            else:
                raise InputError(f"{w}: unknown outline label {label!r}; expected "
                                 f"{BOARD_LABEL!r} or {CABLE_LABEL!r}")
        elif kind in ("rectanglelabels", "ellipselabels"):
            pending.append((r, value, size, texts.get((rid, "component_id"), ""), w))
        else:
            raise InputError(f"{w}: unknown region type {kind!r}")
    # box corners in the spec's order run as the board's do (``annotate.handedness``)
    hand = handedness(corners)
    comps = [_component(*p, hand) for p in pending]
    detail = next((t for (rid, fn), t in texts.items() if fn == "failure_detail"), "")
    score = source.get("score") if isinstance(source, dict) else None
    return ImageAnn(name, size, board, corners, tuple(comps), line, seq,
                    float(score) if isinstance(score, (int, float)) else None, failure, detail)


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: expected a number, got {v!r}")
    return float(v)


def _px(points: Any, size: tuple[int, int], where: str) -> FloatArray:
    """Return percentages of the image size as (N, 2) float64 px (x, y)."""
    if not isinstance(points, list) or len(points) < 2 or size == (0, 0):
        raise InputError(f"{where}: expected at least 2 [x, y] points in % of a known image "
                         "size")
    W, H = size
    xy = np.array([[_num(p[0], where), _num(p[1], where)] if isinstance(p, list) and
                   len(p) == 2 else [math.nan, math.nan] for p in points])
    if not np.isfinite(xy).all():
        raise InputError(f"{where}: every point must be [x, y] numbers")
    out: FloatArray = xy * np.array([W / 100, H / 100]) - FILE_OFFSET
    return out


def _component(r: dict[str, Any], value: dict[str, Any], size: tuple[int, int], cid: str,
               where: str, hand: int) -> ComponentAnn:
    if not cid:
        raise InputError(f"{where}: no component_id text for this region")
    kind = r["type"]
    label = (value.get(kind) or [""])[0]
    if label not in COMPONENT_LABELS:
        raise InputError(f"{where}: unknown component label {label!r}; expected one of "
                         f"{', '.join(map(repr, COMPONENT_LABELS))}")
    if size == (0, 0):
        raise InputError(f"{where}: no original_width / original_height")
    W, H = size
    x, y = _num(value.get("x"), f"{where}.value.x"), _num(value.get("y"), f"{where}.value.y")
    angle = _num(value.get("rotation", 0.0), f"{where}.value.rotation")
    if kind == "rectanglelabels":
        w = _num(value.get("width"), f"{where}.value.width") * W / 100
        h = _num(value.get("height"), f"{where}.value.height") * H / 100
        if w <= 0 or h <= 0:
            raise InputError(f"{where}: empty box {w!r} x {h!r} px")
        t = math.radians(angle)  # x, y: the top-left corner the box turns about
        cx = x * W / 100 - FILE_OFFSET + 0.5 * w * math.cos(t) - 0.5 * h * math.sin(t)
        cy = y * H / 100 - FILE_OFFSET + 0.5 * w * math.sin(t) + 0.5 * h * math.cos(t)
        return ComponentAnn(cid, label, ShapeName.RECT, False, (cx, cy),
                            corners_px=box_corners((cx, cy), (w, h), angle, hand))
    rx = _num(value.get("radiusX"), f"{where}.value.radiusX") * W / 100
    ry = _num(value.get("radiusY"), f"{where}.value.radiusY") * H / 100
    if ry > rx:  # keep (major, minor)
        rx, ry, angle = ry, rx, angle + 90.0
    return ComponentAnn(cid, label, ShapeName.CIRCLE, False,
                        (x * W / 100 - FILE_OFFSET, y * H / 100 - FILE_OFFSET),
                        semi_axes_px=(rx, ry), angle_deg=angle % 180.0)
