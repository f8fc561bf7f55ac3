"""Read corrected annotations (CVAT XML, COCO JSON, Label Studio tasks) back into ground truth.

The readers accept what ``batch annotate`` writes and what CVAT exports after a person
corrected it (shapes added, moved or deleted; ``source`` "manual"). Everything is parsed and
checked before anything is written: a malformed file, an unknown label, a shape of the wrong
type, a component id not on the board, or an image that is not there raises
:class:`data.errors.InputError` naming the file and the element, and no truth file is written.
"""

from __future__ import annotations

import dataclasses
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from batch.ann_coco import category_ids
from batch.ann_labelstudio import read_labelstudio
from batch.annotate import (
    BOARD_LABEL,
    CABLE_LABEL,
    COMPONENT_LABELS,
    FAILURE_LABEL,
    FILE_OFFSET,
    ComponentAnn,
    FloatArray,
    ImageAnn,
    ShapeName,
    box_corners,
    handedness,
    read_json,
    truth_from_ann,
)
from batch.sinks import write_atomic
from data.board import BoardSpec, Circle, Rect, load_board
from data.errors import BoardSpecError, InputError


def _num(text: str | None, where: str) -> float:
    try:
        v = float(text) if text is not None else math.nan
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise InputError(f"{where}: expected a number, got {text!r}")
    return v


def _cvat_points(text: str | None, where: str) -> FloatArray:
    try:
        pts = [tuple(float(v) for v in p.split(",")) for p in (text or "").split(";")]
        arr = np.array(pts, dtype=np.float64)
    except ValueError:
        arr = np.zeros((0, 0))
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 2 or not np.isfinite(arr).all():
        raise InputError(f"{where}: points: expected 'x,y;x,y;...', got {text!r}")
    out: FloatArray = arr - FILE_OFFSET
    return out


def _attrs(el: ET.Element) -> dict[str, str]:
    return {a.get("name", ""): (a.text or "").strip() for a in el.findall("attribute")}


def _bool(text: str | None, default: bool) -> bool:
    if text is None or text == "":
        return default
    return text.strip().lower() in ("true", "1", "yes")


def _sequence(text: str, where: str) -> tuple[int, ...] | None:
    if not text.strip():
        return None
    try:
        return tuple(int(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise InputError(f"{where}: sequence: expected integers such as '-1 3 5 -1', got "
                         f"{text!r}") from None


def _element(path: Path, img: ET.Element, el: ET.Element) -> str:
    return f"{path}: <image id={img.get('id')!r} name={img.get('name')!r}> <{el.tag} " \
           f"label={el.get('label')!r}>"


def read_cvat(path: Path) -> list[ImageAnn]:
    """Parse a CVAT for images 1.1 XML file into annotations (file coordinates -> px).

    Raises:
        InputError: for malformed XML, an unknown label, a label on the wrong shape type,
            bad points or numbers, or two images of the same name.
    """
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise InputError(f"{path}: not well-formed XML: {err}") from err
    except OSError as err:
        raise InputError(f"{path}: cannot read: {err.strerror or err}") from err
    if root.tag != "annotations":
        raise InputError(f"{path}: expected a CVAT <annotations> root, got <{root.tag}>")
    anns: list[ImageAnn] = []
    seen: set[str] = set()
    for img in root.iter("image"):
        name = img.get("name")
        where = f"{path}: <image id={img.get('id')!r} name={name!r}>"
        if not name:
            raise InputError(f"{where}: missing attribute 'name'")
        if name in seen:
            raise InputError(f"{where}: a second image of this name")
        seen.add(name)
        size = (int(_num(img.get("width"), f"{where} width")),
                int(_num(img.get("height"), f"{where} height")))
        anns.append(_cvat_image(path, img, name, size))
    return anns


def _cvat_image(path: Path, img: ET.Element, name: str, size: tuple[int, int]) -> ImageAnn:
    corners: FloatArray | None = None
    board_name: str | None = None
    line: FloatArray | None = None
    seq: tuple[int, ...] | None = None
    conf: float | None = None
    failure: str | None = None
    detail = ""
    boxes: list[tuple[ET.Element, dict[str, str]]] = []
    comps: list[ComponentAnn] = []
    for el in img:
        label = el.get("label", "")
        where = _element(path, img, el)
        attrs = _attrs(el)
        if el.tag == "tag":
            if label != FAILURE_LABEL:
                raise InputError(f"{where}: unknown tag label {label!r}; expected "
                                 f"{FAILURE_LABEL!r}")
            failure, detail = attrs.get("reason") or None, attrs.get("detail", "")
        elif label == BOARD_LABEL:
            if el.tag != "polygon":
                raise InputError(f"{where}: the board must be a <polygon>, got <{el.tag}>")
            corners = _cvat_points(el.get("points"), where)
            if len(corners) != 4:
                raise InputError(f"{where}: the board outline needs 4 corners, got "
                                 f"{len(corners)}")
            board_name = attrs.get("spec") or None
        elif label == CABLE_LABEL:
            if el.tag != "polyline":
                raise InputError(f"{where}: the cable must be a <polyline>, got <{el.tag}>")
            if line is not None:
                raise InputError(f"{where}: a second cable polyline in one image")
            line = _cvat_points(el.get("points"), where)
            seq = _sequence(attrs.get("sequence", ""), where)
            c = attrs.get("confidence", "")
            conf = _num(c, f"{where} confidence") if c else None
        elif label in COMPONENT_LABELS:
            if el.tag == "box":
                boxes.append((el, attrs))  # corners need the board's handedness
            elif el.tag == "ellipse":
                comps.append(_cvat_ellipse(el, attrs, label, where))
            else:
                raise InputError(f"{where}: a component must be a <box> or an <ellipse>, got "
                                 f"<{el.tag}>")
        else:
            valid = ", ".join(map(repr, (BOARD_LABEL, *COMPONENT_LABELS, CABLE_LABEL)))
            raise InputError(f"{where}: unknown label {label!r}; expected one of {valid}")
    hand = handedness(corners)
    for el, attrs in boxes:
        comps.append(_cvat_box(el, attrs, hand, _element(path, img, el)))
    return ImageAnn(name, size, board_name, corners, tuple(comps), line, seq, conf, failure,
                    detail)


def _component_id(attrs: dict[str, str], where: str) -> str:
    cid = attrs.get("id", "")
    if not cid:
        raise InputError(f"{where}: missing attribute 'id' (the component id)")
    return cid


def _cvat_ellipse(el: ET.Element, attrs: dict[str, str], label: str,
                  where: str) -> ComponentAnn:
    cx, cy = (_num(el.get(k), f"{where} {k}") - FILE_OFFSET for k in ("cx", "cy"))
    rx, ry = (_num(el.get(k), f"{where} {k}") for k in ("rx", "ry"))
    angle = _num(el.get("rotation", "0"), f"{where} rotation")
    if ry > rx:  # keep (major, minor)
        rx, ry, angle = ry, rx, angle + 90.0
    shape = ShapeName.ELLIPSE if attrs.get("shape") == "ellipse" else ShapeName.CIRCLE
    return ComponentAnn(_component_id(attrs, where), label, shape,
                        _bool(attrs.get("tunnel"), False), (cx, cy), semi_axes_px=(rx, ry),
                        angle_deg=angle % 180.0, detected=_bool(attrs.get("detected"), True))


def _cvat_box(el: ET.Element, attrs: dict[str, str], hand: int, where: str) -> ComponentAnn:
    xtl, ytl, xbr, ybr = (_num(el.get(k), f"{where} {k}") - FILE_OFFSET
                          for k in ("xtl", "ytl", "xbr", "ybr"))
    angle = _num(el.get("rotation", "0"), f"{where} rotation")
    if xbr <= xtl or ybr <= ytl:
        raise InputError(f"{where}: empty box ({xtl!r}, {ytl!r}) - ({xbr!r}, {ybr!r})")
    centre = (0.5 * (xtl + xbr), 0.5 * (ytl + ybr))
    corners = box_corners(centre, (xbr - xtl, ybr - ytl), angle, hand)
    return ComponentAnn(_component_id(attrs, where), el.get("label", ""), ShapeName.RECT,
                        _bool(attrs.get("tunnel"), False), centre, corners_px=corners,
                        detected=_bool(attrs.get("detected"), True))


# --- COCO --------------------------------------------------------------------------------------


def _coco_field(obj: Any, key: str, where: str) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise InputError(f"{where}: missing key {key!r}")
    return obj[key]


def _flat_points(value: Any, where: str, min_n: int = 2) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1, 2)
    except (TypeError, ValueError):
        arr = np.zeros((0, 2))
    if len(arr) < min_n or not np.isfinite(arr).all():
        raise InputError(f"{where}: expected [x0, y0, x1, y1, ...] with at least {min_n} "
                         f"points, got {str(value)[:80]}")
    out: FloatArray = arr - FILE_OFFSET
    return out


def read_coco(path: Path) -> list[ImageAnn]:
    """Parse a COCO JSON file written by ``batch annotate`` (or CVAT's COCO export of it).

    Raises:
        InputError: for bad JSON, a missing key, an unknown category, an annotation of an
            unknown image, or bad coordinates.
    """
    doc = read_json(path)
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a COCO object with 'images', 'annotations' and "
                         "'categories'")
    cats: dict[int, str] = {}
    known = set(category_ids())
    for i, c in enumerate(_coco_field(doc, "categories", f"{path}: $")):
        name = str(_coco_field(c, "name", f"{path}: $.categories[{i}]"))
        if name not in known:
            raise InputError(f"{path}: $.categories[{i}]: unknown label {name!r}; expected one "
                             f"of {', '.join(map(repr, sorted(known)))}")
        cats[int(_coco_field(c, "id", f"{path}: $.categories[{i}]"))] = name
    images: dict[int, dict[str, Any]] = {}
    names: set[str] = set()
    for i, im in enumerate(_coco_field(doc, "images", f"{path}: $")):
        w = f"{path}: $.images[{i}]"
        fname = str(_coco_field(im, "file_name", w))
        if fname in names:
            raise InputError(f"{w}: a second image named {fname!r}")
        names.add(fname)
        images[int(_coco_field(im, "id", w))] = {
            "im": im, "name": fname, "size": (int(_coco_field(im, "width", w)),
                                              int(_coco_field(im, "height", w))),
            "anns": []}
    for i, a in enumerate(_coco_field(doc, "annotations", f"{path}: $")):
        w = f"{path}: $.annotations[{i}]"
        iid = int(_coco_field(a, "image_id", w))
        if iid not in images:
            raise InputError(f"{w}: image_id {iid!r} is not in $.images")
        cid = int(_coco_field(a, "category_id", w))
        if cid not in cats:
            raise InputError(f"{w}: category_id {cid!r} is not in $.categories")
        images[iid]["anns"].append((w, cats[cid], a))
    return [_coco_image(rec) for rec in images.values()]


def _coco_image(rec: dict[str, Any]) -> ImageAnn:
    im = rec["im"]
    corners: FloatArray | None = None
    board_name = im.get("board") if isinstance(im.get("board"), str) else None
    line: FloatArray | None = None
    seq: tuple[int, ...] | None = None
    conf: float | None = None
    comps: list[ComponentAnn] = []
    for w, label, a in rec["anns"]:
        attrs = a.get("attributes") or {}
        seg = a.get("segmentation") or []
        if label == BOARD_LABEL:
            if not seg:
                raise InputError(f"{w}: the board needs a segmentation polygon")
            corners = _flat_points(seg[0], f"{w}.segmentation[0]", 4)
            if len(corners) != 4:
                raise InputError(f"{w}.segmentation[0]: the board outline needs 4 corners, "
                                 f"got {len(corners)}")
            board_name = str(attrs.get("spec") or board_name or "") or None
        elif label == CABLE_LABEL:
            if "polyline" in a:
                line = _flat_points(a["polyline"], f"{w}.polyline")
            else:
                kp = np.asarray(_coco_field(a, "keypoints", w), dtype=np.float64).reshape(-1, 3)
                line = _flat_points(kp[kp[:, 2] > 0, :2].reshape(-1).tolist(),
                                    f"{w}.keypoints")
            seq = _sequence(str(attrs.get("sequence") or ""), w)
            c = attrs.get("confidence")
            conf = None if c is None else _num(str(c), f"{w}.attributes.confidence")
        else:
            comps.append(_coco_component(w, label, attrs, seg))
    failure = im.get("failure") or {}
    return ImageAnn(rec["name"], rec["size"], board_name, corners, tuple(comps), line, seq,
                    conf, failure.get("reason"), str(failure.get("detail", "")))


def _coco_component(w: str, label: str, attrs: dict[str, Any], seg: Any) -> ComponentAnn:
    cid = str(attrs.get("id") or "")
    if not cid:
        raise InputError(f"{w}.attributes: missing 'id' (the component id)")
    shape_s = str(attrs.get("shape") or "")
    tunnel, detected = bool(attrs.get("tunnel", False)), bool(attrs.get("detected", True))
    if not seg and "ellipse" not in attrs:
        raise InputError(f"{w}: a component needs a segmentation polygon")
    outline = _flat_points(seg[0], f"{w}.segmentation[0]", 4) if seg else None
    if shape_s == ShapeName.RECT.value or (not shape_s and outline is not None and
                                            len(outline) == 4):
        assert outline is not None
        if len(outline) != 4:
            raise InputError(f"{w}.segmentation[0]: a rect needs 4 corners, got {len(outline)}")
        centre = outline.mean(axis=0)
        return ComponentAnn(cid, label, ShapeName.RECT, tunnel,
                            (float(centre[0]), float(centre[1])), corners_px=outline,
                            detected=detected)
    shape = ShapeName.ELLIPSE if shape_s == ShapeName.ELLIPSE.value else ShapeName.CIRCLE
    if "ellipse" in attrs:
        e = np.asarray(attrs["ellipse"], dtype=np.float64).reshape(-1)
        if len(e) != 5 or not np.isfinite(e).all():
            raise InputError(f"{w}.attributes.ellipse: expected [cx, cy, major, minor, "
                             f"angle_deg], got {attrs['ellipse']!r}")
        centre, axes, angle = (e[0] - FILE_OFFSET, e[1] - FILE_OFFSET), (e[2], e[3]), e[4]
    else:  # no exact ellipse (e.g. redrawn by hand): fit the polygon
        assert outline is not None
        (ex, ey), (d1, d2), angle = cv2.fitEllipse(outline.astype(np.float32))
        centre, axes = (ex, ey), (d1 / 2, d2 / 2)
        if axes[1] > axes[0]:
            axes, angle = (axes[1], axes[0]), angle + 90.0
    return ComponentAnn(cid, label, shape, tunnel, (float(centre[0]), float(centre[1])),
                        semi_axes_px=(float(axes[0]), float(axes[1])),
                        angle_deg=float(angle) % 180.0, detected=detected)


# --- checks and the import ------------------------------------------------------------------


def _sized(ann: ImageAnn, dirs: list[Path]) -> ImageAnn:
    """Return ``ann`` with the size of its image file (a format that did not give it)."""
    found = _find_image(ann.name, dirs)
    img = None if found is None else cv2.imread(str(found), cv2.IMREAD_UNCHANGED)
    if img is None:
        return ann  # check_against names the missing file
    return dataclasses.replace(ann, size=(int(img.shape[1]), int(img.shape[0])))


def _find_image(name: str, dirs: list[Path]) -> Path | None:
    for d in dirs:
        for cand in (d / name, d / "images" / name, d / Path(name).name):
            if cand.is_file():
                return cand
    return None


def check_against(path: Path, ann: ImageAnn, board: BoardSpec | None,
                  image_dirs: list[Path]) -> None:
    """Check one parsed image: its file exists with the stated size; its components are the
    board's, each with the spec's kind and shape.

    Raises:
        InputError: naming the annotation file, the image and the element.
    """
    where = f"{path}: image {ann.name!r}"
    found = _find_image(ann.name, image_dirs)
    if found is None:
        looked = ", ".join(str(d) for d in image_dirs)
        raise InputError(f"{where}: no such image file (looked in {looked})")
    img = cv2.imread(str(found), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{where}: {str(found)!r} is not an image OpenCV can read")
    h, w = img.shape[:2]
    if (w, h) != ann.size:
        raise InputError(f"{where}: the file is {w}x{h} px, the annotation says "
                         f"{ann.size[0]}x{ann.size[1]}")
    if board is None:
        return
    seen: set[str] = set()
    for c in ann.components:
        cw = f"{where}: component {c.id!r} ({c.kind})"
        if c.id in seen:
            raise InputError(f"{cw}: a second component with this id")
        seen.add(c.id)
        try:
            spec = board.component(c.id)
        except KeyError:
            raise InputError(f"{cw}: no component of this id on board {board.name!r}") \
                from None
        if spec.kind.value != c.kind:
            raise InputError(f"{cw}: labelled {c.kind!r}, but the board's is a "
                             f"{spec.kind.value!r}")
        want = ShapeName.RECT if isinstance(spec.shape, Rect) else ShapeName.CIRCLE if \
            isinstance(spec.shape, Circle) else ShapeName.ELLIPSE
        if (want is ShapeName.RECT) != (c.shape is ShapeName.RECT):
            raise InputError(f"{cw}: drawn as a {c.shape.value}, but the board's is a "
                             f"{want.value}")


def _with_spec_shapes(ann: ImageAnn, board: BoardSpec | None) -> ImageAnn:
    """Name round components circle or ellipse as the board does (CVAT has one ellipse), take
    ``tunnel`` from the board, and put the components in board order."""
    if board is None:
        return ann
    comps = []
    for c in ann.components:
        spec = board.component(c.id)
        if c.shape is not ShapeName.RECT:
            shape = ShapeName.CIRCLE if isinstance(spec.shape, Circle) else ShapeName.ELLIPSE
            c = ComponentAnn(c.id, c.kind, shape, spec.tunnel is not None, c.center_px,
                             c.corners_px, c.semi_axes_px, c.angle_deg, c.entrances_px,
                             c.detected)
        else:
            c = ComponentAnn(c.id, c.kind, c.shape, spec.tunnel is not None, c.center_px,
                             c.corners_px, c.semi_axes_px, c.angle_deg, c.entrances_px,
                             c.detected)
        comps.append(c)
    order = {c.id: i for i, c in enumerate(board.components)}
    comps.sort(key=lambda c: order[c.id])  # board order, whatever order the file has
    return ImageAnn(ann.name, ann.size, board.name, ann.board_corners_px, tuple(comps),
                    ann.centreline_px, ann.sequence, ann.confidence, ann.failure,
                    ann.failure_detail)


def read_annotations(path: Path) -> list[ImageAnn]:
    """Read a CVAT XML (``.xml``), COCO JSON or Label Studio tasks (``.json``) file.

    Raises:
        InputError: for another suffix, a missing file, or a malformed file.
    """
    if not path.is_file():
        raise InputError(f"{path}: no such annotation file")
    suffix = path.suffix.lower()
    if suffix == ".xml":
        return read_cvat(path)
    if suffix == ".json":
        # a COCO file is one object; Label Studio's tasks are a list
        return read_labelstudio(path) if path.read_bytes().lstrip()[:1] == b"[" \
            else read_coco(path)
    raise InputError(f"{path}: unknown annotation format {suffix!r}; expected a CVAT '.xml', "
                     "a COCO '.json' or Label Studio tasks '.json'")


def _board_for(path: Path, anns: list[ImageAnn], board: BoardSpec | None) -> BoardSpec | None:
    if board is not None:
        return board
    names = sorted({a.board for a in anns if a.board})
    if len(names) > 1:
        raise InputError(f"{path}: images of several boards {names!r}; give --board")
    if not names:
        return None
    try:
        return load_board(names[0], base=path.parent)
    except BoardSpecError as err:
        raise InputError(f"{path}: board {names[0]!r} named in the file: {err}; give "
                         "--board") from err


def import_annotations(path: Path, out_dir: Path, board: BoardSpec | None = None,
                       image_dirs: list[Path] | None = None) -> tuple[list[Path], list[str]]:
    """Read an annotation file and write one ground-truth JSON per image to ``out_dir/truth``.

    Images are looked for by name in ``image_dirs`` (default: the file's folder), directly
    or under ``images/``. The board is ``board``, else the one the file names.

    Returns:
        The truth files written (sorted by image name) and the warnings.

    Raises:
        InputError: before anything is written, for any problem with the file or an image.
    """
    anns = read_annotations(path)
    spec = _board_for(path, anns, board)
    dirs = image_dirs or [path.parent]
    anns = [_sized(a, dirs) if a.size == (0, 0) else a for a in anns]
    for ann in anns:
        check_against(path, ann, spec, dirs)
    outputs: list[tuple[Path, str]] = []
    warnings: list[str] = []
    stems: dict[str, str] = {}
    for ann in sorted(anns, key=lambda a: a.name):
        truth, warn = truth_from_ann(_with_spec_shapes(ann, spec), spec)
        warnings.extend(warn)
        stem = Path(ann.name).stem
        if stem in stems:
            raise InputError(f"{path}: images {stems[stem]!r} and {ann.name!r} would both "
                             f"write truth/{stem}.json")
        stems[stem] = ann.name
        truth["source"] = str(path)
        outputs.append((out_dir / "truth" / f"{stem}.json", json.dumps(truth, indent=1) + "\n"))
    for target, text in outputs:
        write_atomic(target, text)
    return [t for t, _ in outputs], warnings
