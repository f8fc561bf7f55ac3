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
from typing import Any
from xml.sax.saxutils import quoteattr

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
    rotated_box,
)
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
