"""Write annotations as COCO JSON (instances, plus keypoints for the cable).

Categories: ``board`` (id 1), one per component kind (ids 2..), and ``cable`` (last), which
is a keypoint category whose ``keypoints`` are ``p0 .. p{K-1}``, K the longest centreline
of the file (shorter ones are padded with ``[0, 0, 0]``, "not labelled").

Annotations: every one has ``bbox`` [x, y, w, h], ``area``, ``iscrowd`` 0 and an
``attributes`` object (CVAT's COCO extension, so CVAT keeps them on import):

- board: ``segmentation`` the outline polygon (corners in board-frame order), attributes
  ``spec`` (the board's name);
- components: ``segmentation`` the outline polygon (a rect's 4 corners in the spec's
  order, a circle's or ellipse's 32 points), attributes ``id``, ``shape``, ``tunnel``,
  ``detected``, and for round ones ``ellipse`` [cx, cy, major, minor, angle_deg]
  (``cv2.ellipse``'s angle) so no fit is needed to read them back;
- cable: ``segmentation`` empty (a centreline is no area), the extra field ``polyline``
  [x0, y0, x1, y1, ...] with every point, ``keypoints`` the same points with visibility 2,
  attributes ``sequence`` ("-1 3 5 -1") and ``confidence``.

Images carry two extra fields: ``board`` (the board's name) and, where detection failed,
``failure`` {"reason", "detail"}. Coordinates are file coordinates (top-left image corner at
0, 0), 3 decimals.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import numpy as np

from batch.annotate import (
    BOARD_LABEL,
    CABLE_LABEL,
    COMPONENT_LABELS,
    DECIMALS,
    FILE_OFFSET,
    FloatArray,
    ImageAnn,
    ShapeName,
    component_outline,
)


def category_ids() -> dict[str, int]:
    """Return the category ids by name: board 1, the component kinds, cable last."""
    names = (BOARD_LABEL, *COMPONENT_LABELS, CABLE_LABEL)
    return {n: i + 1 for i, n in enumerate(names)}


def _flat(points_px: FloatArray) -> list[float]:
    p = np.round(np.asarray(points_px, dtype=np.float64) + FILE_OFFSET, DECIMALS)
    out: list[float] = p.reshape(-1).tolist()
    return out


def _bbox(points_px: FloatArray) -> list[float]:
    p = np.asarray(points_px, dtype=np.float64) + FILE_OFFSET
    x0, y0 = p.min(axis=0)
    x1, y1 = p.max(axis=0)
    out: list[float] = np.round([x0, y0, x1 - x0, y1 - y0], DECIMALS).tolist()
    return out


def _area(points_px: FloatArray) -> float:
    p = np.asarray(points_px, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return round(0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))),
                 DECIMALS)


def coco_document(anns: Sequence[ImageAnn]) -> dict[str, Any]:
    """Return the annotations as a COCO object (``json.dumps`` it)."""
    cats = category_ids()
    k_max = max([len(a.centreline_px) for a in anns if a.centreline_px is not None] or [1])
    categories: list[dict[str, Any]] = []
    for name, cid in cats.items():
        cat: dict[str, Any] = {"id": cid, "name": name, "supercategory": ""}
        if name == CABLE_LABEL:
            cat["keypoints"] = [f"p{i}" for i in range(k_max)]
            cat["skeleton"] = [[i + 1, i + 2] for i in range(k_max - 1)]
        categories.append(cat)
    images: list[dict[str, Any]] = []
    annotations: list[dict[str, Any]] = []

    def add(image_id: int, cat: str, points: FloatArray, **extra: Any) -> None:
        annotations.append({"id": len(annotations) + 1, "image_id": image_id,
                            "category_id": cats[cat], "bbox": _bbox(points),
                            "iscrowd": 0, **extra})

    for k, ann in enumerate(anns):
        image_id = k + 1
        img: dict[str, Any] = {"id": image_id, "file_name": ann.name, "width": ann.size[0],
                               "height": ann.size[1], "board": ann.board}
        if ann.failure is not None:
            img["failure"] = {"reason": ann.failure, "detail": ann.failure_detail}
        images.append(img)
        if ann.board_corners_px is not None:
            b = ann.board_corners_px
            add(image_id, BOARD_LABEL, b, area=_area(b), segmentation=[_flat(b)],
                attributes={"spec": ann.board or ""})
        for c in ann.components:
            outline = component_outline(c)
            attrs: dict[str, Any] = {"id": c.id, "shape": c.shape.value, "tunnel": c.tunnel,
                                     "detected": c.detected}
            if c.shape is not ShapeName.RECT:
                assert c.semi_axes_px is not None
                attrs["ellipse"] = np.round(
                    [c.center_px[0] + FILE_OFFSET, c.center_px[1] + FILE_OFFSET,
                     *c.semi_axes_px, c.angle_deg], DECIMALS).tolist()
            add(image_id, c.kind, outline, area=_area(outline), segmentation=[_flat(outline)],
                attributes=attrs)
        if ann.centreline_px is not None:
            line = ann.centreline_px
            flat = _flat(line)
            kps: list[float] = []
            for i in range(k_max):
                kps.extend([flat[2 * i], flat[2 * i + 1], 2] if i < len(line) else [0, 0, 0])
            add(image_id, CABLE_LABEL, line, area=0.0, segmentation=[], polyline=flat,
                keypoints=kps, num_keypoints=len(line),
                attributes={"sequence": "" if ann.sequence is None else
                            " ".join(map(str, ann.sequence)),
                            "confidence": None if ann.confidence is None else
                            round(ann.confidence, DECIMALS)})
    return {
        "info": {"description": "cable-routing-batch pre-annotations", "version": "1.0",
                 "date_created": datetime.now(UTC).isoformat(timespec="seconds")},
        "licenses": [],
        "categories": categories,
        "images": images,
        "annotations": annotations,
    }


def coco_json(anns: Sequence[ImageAnn]) -> bytes:
    """Return the COCO document as UTF-8 JSON bytes."""
    return (json.dumps(coco_document(anns), indent=1) + "\n").encode("utf-8")
