"""Write annotations as CVAT for images 1.1 XML.

Shapes, all with ``source="auto"`` (pre-annotations):

- ``<polygon label="board">`` the board outline, corners in board-frame order (0, 0),
  (W, 0), (W, H), (0, H); attribute ``spec`` is the board's name;
- ``<box label="KIND" ... rotation="DEG">`` each rectangular component: ``xtl..ybr`` is the
  unrotated box, ``rotation`` (degrees, clockwise on screen, about the centre) turns its top
  edge along the spec's corner 0 -> 1; attributes ``id``, ``tunnel``, ``detected``;
- ``<ellipse label="KIND" cx cy rx ry rotation>`` each round component (``rx`` the major
  semi-axis, ``rotation`` its direction, clockwise on screen), same attributes plus ``shape``
  (circle or ellipse);
- ``<polyline label="cable" points="x,y;x,y">`` the centreline, attributes ``sequence``
  (``"-1 3 5 -1"``) and ``confidence``;
- ``<tag label="detection_failed">`` on images where detection failed, attributes
  ``reason`` (a FailureReason value) and ``detail``.

``trace_cvat_xml`` writes what ``batch trace --cvat`` traced: one ``cable`` polyline per path
(attribute ``confidence``; ``sequence`` empty, there is no board), longest first.

Coordinates are file coordinates (top-left image corner at 0, 0), 3 decimals.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence

import numpy as np

from batch.annotate import (
    BOARD_LABEL,
    CABLE_LABEL,
    COMPONENT_LABELS,
    DECIMALS,
    FAILURE_LABEL,
    FILE_OFFSET,
    ComponentAnn,
    FloatArray,
    ImageAnn,
    ShapeName,
    rotated_box,
)
from data.types import Centreline, FailureReason

#: Label colours in the CVAT UI.
_COLOURS = {BOARD_LABEL: "#3d8bfd", CABLE_LABEL: "#e8384f", FAILURE_LABEL: "#888888",
            "peg": "#f59f00", "post": "#fab005", "clip": "#37b24d", "connector": "#1098ad",
            "bridge": "#7048e8", "pass": "#ae3ec9", "guide": "#d6336c", "other": "#868e96"}

#: (name, input type, default, values) of each label's attributes.
_Attr = tuple[str, str, str, tuple[str, ...]]
_COMPONENT_ATTRS: tuple[_Attr, ...] = (
    ("id", "text", "", ()),
    ("tunnel", "checkbox", "false", ("false", "true")),
    ("detected", "checkbox", "true", ("true", "false")),
    ("shape", "select", "circle", ("circle", "ellipse", "rect")),
)
_LABELS: tuple[tuple[str, str, tuple[_Attr, ...]], ...] = (
    (BOARD_LABEL, "polygon", (("spec", "text", "", ()),)),
    *((k, "any", _COMPONENT_ATTRS) for k in COMPONENT_LABELS),
    (CABLE_LABEL, "polyline", (("sequence", "text", "", ()),
                               ("confidence", "number", "0", ("0", "1", "0.001")))),
    (FAILURE_LABEL, "tag", (("reason", "select", FailureReason.ERROR.value,
                             tuple(r.value for r in FailureReason)),
                            ("detail", "text", "", ()))),
)


def _f(v: float) -> str:
    text = f"{v:.{DECIMALS}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _pts(points_px: FloatArray) -> str:
    p = np.asarray(points_px, dtype=np.float64) + FILE_OFFSET
    return ";".join(f"{_f(x)},{_f(y)}" for x, y in p)


def _attr(parent: ET.Element, name: str, value: str) -> None:
    el = ET.SubElement(parent, "attribute", name=name)
    el.text = value


def _meta(root: ET.Element, task_name: str, n_images: int) -> None:
    task = ET.SubElement(ET.SubElement(root, "meta"), "task")
    for key, value in (("id", "0"), ("name", task_name), ("size", str(n_images)),
                       ("mode", "annotation"), ("overlap", "0")):
        ET.SubElement(task, key).text = value
    labels = ET.SubElement(task, "labels")
    for name, kind, attrs in _LABELS:
        lab = ET.SubElement(labels, "label")
        ET.SubElement(lab, "name").text = name
        ET.SubElement(lab, "color").text = _COLOURS.get(name, "#888888")
        ET.SubElement(lab, "type").text = kind
        el = ET.SubElement(lab, "attributes")
        for a_name, a_type, default, values in attrs:
            a = ET.SubElement(el, "attribute")
            ET.SubElement(a, "name").text = a_name
            ET.SubElement(a, "mutable").text = "False"
            ET.SubElement(a, "input_type").text = a_type
            ET.SubElement(a, "default_value").text = default
            ET.SubElement(a, "values").text = "\n".join(values)


def _shape(parent: ET.Element, tag: str, label: str, **coords: str) -> ET.Element:
    attrib = {"label": label, "source": "auto", "occluded": "0", **coords, "z_order": "0"}
    return ET.SubElement(parent, tag, attrib)


def _image(root: ET.Element, k: int, ann: ImageAnn) -> None:
    W, H = ann.size
    img = ET.SubElement(root, "image", id=str(k), name=ann.name, width=str(W), height=str(H))
    if ann.failure is not None:
        tag = ET.SubElement(img, "tag", label=FAILURE_LABEL, source="auto")
        _attr(tag, "reason", ann.failure)
        _attr(tag, "detail", ann.failure_detail)
    if ann.board_corners_px is not None:
        el = _shape(img, "polygon", BOARD_LABEL, points=_pts(ann.board_corners_px))
        _attr(el, "spec", ann.board or "")
    # Boxes, the cable, then the ellipses last: datumaro (1.13) skips ellipses but adds their
    # <attribute>s to the shape read before them, and only the cable's attribute names
    # (sequence, confidence) differ from the components' (id, tunnel, detected, shape).
    rects = [c for c in ann.components if c.shape is ShapeName.RECT]
    rounds = [c for c in ann.components if c.shape is not ShapeName.RECT]
    for c in rects:
        assert c.corners_px is not None
        (cx, cy), (w, h), angle, _hand = rotated_box(c.corners_px)
        cx, cy = cx + FILE_OFFSET, cy + FILE_OFFSET
        el = _shape(img, "box", c.kind, xtl=_f(cx - w / 2), ytl=_f(cy - h / 2),
                    xbr=_f(cx + w / 2), ybr=_f(cy + h / 2), rotation=_f(angle))
        _component_attrs(el, c)
    if ann.centreline_px is not None:
        el = _shape(img, "polyline", CABLE_LABEL, points=_pts(ann.centreline_px))
        _attr(el, "sequence", "" if ann.sequence is None else " ".join(map(str, ann.sequence)))
        _attr(el, "confidence", "" if ann.confidence is None else _f(ann.confidence))
    for c in rounds:
        assert c.semi_axes_px is not None
        el = _shape(img, "ellipse", c.kind, cx=_f(c.center_px[0] + FILE_OFFSET),
                    cy=_f(c.center_px[1] + FILE_OFFSET), rx=_f(c.semi_axes_px[0]),
                    ry=_f(c.semi_axes_px[1]), rotation=_f(c.angle_deg))
        _component_attrs(el, c)


def _component_attrs(el: ET.Element, c: ComponentAnn) -> None:
    _attr(el, "id", c.id)
    _attr(el, "tunnel", "true" if c.tunnel else "false")
    _attr(el, "detected", "true" if c.detected else "false")
    _attr(el, "shape", c.shape.value)


def cvat_xml(anns: Sequence[ImageAnn], task_name: str = "cable-routing") -> bytes:
    """Return the annotations as CVAT for images 1.1 XML (UTF-8 bytes)."""
    root = _document(task_name, len(anns))
    for k, ann in enumerate(anns):
        _image(root, k, ann)
    return _bytes(root)


def trace_cvat_xml(images: Sequence[tuple[str, tuple[int, int], Sequence[Centreline]]],
                   task_name: str = "cable-tracing") -> bytes:
    """Return traced paths as CVAT for images 1.1 XML (UTF-8 bytes).

    Args:
        images: per image its name as the file refers to it, its (W, H) px and its paths.
    """
    root = _document(task_name, len(images))
    for k, (name, (w, h), paths) in enumerate(images):
        img = ET.SubElement(root, "image", id=str(k), name=name, width=str(w), height=str(h))
        for p in paths:
            el = _shape(img, "polyline", CABLE_LABEL, points=_pts(p.points_px))
            _attr(el, "sequence", "")
            _attr(el, "confidence", _f(p.confidence))
    return _bytes(root)


def _document(task_name: str, n_images: int) -> ET.Element:
    root = ET.Element("annotations")
    ET.SubElement(root, "version").text = "1.1"
    _meta(root, task_name, n_images)
    return root


def _bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    out: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return out + b"\n"


def label_names() -> Iterable[str]:
    """Return the label names the CVAT file declares."""
    return (name for name, _kind, _attrs in _LABELS)
