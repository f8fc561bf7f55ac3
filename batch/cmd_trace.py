"""``batch trace IMAGE... [--mask] [--color C] [--json] [--cvat FILE]``: trace cable centrelines."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from batch.ann_cvat import trace_cvat_xml
from batch.sinks import write_atomic
from data.errors import InputError
from data.types import Centreline
from detection.cable import parse_color
from detection.instances import trace_instances
from detection.photo import trace_image

#: Exit status when some of several images could not be read (as ``batch run``'s).
EXIT_SOME_FAILED = 3


def register(subparsers: Any) -> None:  # argparse's _SubParsersAction is private
    """Add the ``trace`` subcommand."""
    p = subparsers.add_parser(
        "trace", help="trace cable centrelines in a photo or a binary mask",
        description="Trace every cable centreline in an image; prints paths longest first.")
    p.add_argument("image", type=Path, nargs="+",
                   help="photos, or masks with --mask; with several, --json prints one "
                        "document per line, each with its \"image\"")
    p.add_argument("--mask", action="store_true",
                   help="the image is a mask (binary, grey, label map or colour instances; "
                        "bright or nonzero is cable, the minority class if it covers most; "
                        "instances are traced one by one)")
    p.add_argument("--color", default="auto",
                   help="cable colour for photos: auto, a name (red, blue, ...) or #rrggbb")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--cvat", type=Path, metavar="FILE",
                   help="also write the paths as CVAT for images 1.1 XML (one cable polyline "
                        "per path), image names relative to the images' common folder")
    p.set_defaults(func=run)


#: An 8-bit mask whose brightest value is below this is a label map (0/1, or instance ids 1,
#: 2, ...): every nonzero pixel is cable. Above it, a grey mask (anti-aliased or
#: JPEG-compressed): cable is brighter than half the brightest value. A 16-bit mask is a grey
#: one when its brightest value is 65535 or all its values are 8-bit ones scaled (multiples
#: of 257), else a label map (instance ids may pass 255 there).
LABEL_MAP_MAX = 64


#: An instance colour holds at least this share of a colour mask's cable pixels ...
INSTANCE_SHARE = 0.02
#: ... and a mask is a map of instances when two or more of them hold this share together
#: (an anti-aliased or JPEG-compressed mask spreads over many values: it is one mask).
INSTANCES_COVER = 0.97
#: Two instance colours differ by at least this in some channel.
INSTANCE_STEP = 64


def read_labels(path: Path) -> npt.NDArray[np.int32]:
    """Read an image file as a (H, W) int32 label map: 0 background, 1, 2, ... its cables.

    A label map (0 and two or more ids: see ``LABEL_MAP_MAX``) gives one label per id; a colour
    instance mask (a few exact colours on a background: the commonest colour when it covers half
    the image, else black) one per colour holding ``INSTANCE_SHARE`` of the cable pixels, when
    two or more together hold ``INSTANCES_COVER`` (the rest, their edges, is dropped). Any other
    mask is one label, 1: binary and grey masks (bright is cable; anti-aliased or JPEG edges are
    cut at half the brightest value), 0/1 masks, colour masks (any channel lit is cable; on a
    white or coloured background, what differs from it), 8 or 16 bits, and masks with an alpha
    channel (the alpha is the mask when it varies). Cables are thin: when the selected pixels
    cover more than half the image, the mask is taken as drawn dark on light and inverted.

    Raises:
        InputError: when the file cannot be read as an image.
    """
    img = _decode(path, cv2.IMREAD_UNCHANGED)
    grey = img.ndim == 2  # its levels may be ids; an alpha's or a colour's are not
    if img.ndim == 3:
        alpha = img[:, :, 3] if img.shape[2] == 4 else None
        if alpha is not None and alpha.min() != alpha.max():
            img = alpha
        else:
            bgr = img[:, :, :3].astype(np.int64)
            packed = bgr[:, :, 0] | bgr[:, :, 1] << 16 | bgr[:, :, 2] << 32
            vals, counts = np.unique(packed, return_counts=True)
            # the background: the commonest colour when it covers half the image, else black
            bg = int(vals[np.argmax(counts)]) if 2 * int(counts.max()) > packed.size else 0
            labels = _instances(packed, 16, bg)
            if labels is not None:
                return labels
            if bg:  # cables drawn on a white or coloured background: what differs from it
                far: npt.NDArray[np.int32] = (np.abs(bgr - _unpack(bg, 16)).max(axis=2)
                                              >= INSTANCE_STEP).astype(np.int32)
                return far
            img = img[:, :, :3].max(axis=2)
    ids = _is_id_map(img)  # else grey levels, which are no instances
    if grey and ids:
        labels = _instances(img, 0, 0)
        if labels is not None:
            return labels
    top = float(img.max()) if img.size else 0.0
    mask: npt.NDArray[np.bool_] = img > 0 if ids else img > top / 2
    if 2 * np.count_nonzero(mask) > mask.size:
        mask = ~mask
    return mask.astype(np.int32)


def _is_id_map(img: npt.NDArray[np.integer]) -> bool:
    """Return whether a (H, W) mask holds ids (0/1, instance ids), not grey levels."""
    top = int(img.max(initial=0))
    if img.dtype != np.uint16:
        return top < LABEL_MAP_MAX
    return top < LABEL_MAP_MAX or (top < 65535 and bool((img % 257).any()))


def _instances(values: npt.NDArray[np.integer], shift: int,
               background: int) -> npt.NDArray[np.int32] | None:
    """Return the label map of a (H, W) image of instance values on ``background``, or None.

    ``shift`` 0: the values are ids, each an instance. ``shift`` > 0: they are colours packed
    ``shift`` bits a channel; an instance's colour holds ``INSTANCE_SHARE`` of the cable
    pixels, together they hold ``INSTANCES_COVER``, and any two differ by ``INSTANCE_STEP``
    in some channel (an anti-aliased or compressed mask's many near-equal colours are one).
    A value covering half the image is a background: then None.
    """
    vals, counts = np.unique(values[values != background], return_counts=True)
    if not len(vals) or 2 * int(counts.max()) > values.size:
        return None
    main = vals
    if shift:
        big = counts >= INSTANCE_SHARE * counts.sum()
        main = vals[big]
        if counts[big].sum() < INSTANCES_COVER * counts.sum():
            return None
        ch = _unpack(main, shift)
        step = np.abs(ch[:, None, :] - ch[None, :, :]).max(axis=2)
        if (step[np.triu_indices(len(main), 1)] < INSTANCE_STEP).any():
            return None
    if len(main) < 2:
        return None
    lut = np.searchsorted(main, values)
    found = (lut < len(main)) & (main[np.minimum(lut, len(main) - 1)] == values)
    out: npt.NDArray[np.int32] = np.where(found, lut + 1, 0).astype(np.int32)
    return out


def _unpack(packed: int | npt.NDArray[np.integer], shift: int) -> npt.NDArray[np.int64]:
    """Return colours packed ``shift`` bits a channel as (..., 3) int64 channels."""
    p = np.asarray(packed, np.int64)
    return np.stack([(p >> (shift * k)) & ((1 << shift) - 1) for k in range(3)], axis=-1)


def read_photo(path: Path) -> npt.NDArray[np.uint8]:
    """Read an image file as (H, W, 3) uint8 BGR.

    Raises:
        InputError: when the file cannot be read as an image.
    """
    out: npt.NDArray[np.uint8] = _decode(path, cv2.IMREAD_COLOR)
    return out


def _decode(path: Path, flags: int) -> npt.NDArray[Any]:
    try:
        data = np.frombuffer(path.read_bytes(), np.uint8)
    except OSError as err:
        msg = f"cannot read image {str(path)!r}: {err.strerror}"
        raise InputError(msg) from err
    img = cv2.imdecode(data, flags) if data.size else None
    if img is None:
        msg = f"cannot read image {str(path)!r}: not an image file OpenCV can decode"
        raise InputError(msg)
    out: npt.NDArray[Any] = img
    return out


def to_json(paths: list[Centreline], time_ms: float) -> dict[str, Any]:
    """Return the ``--json`` document: the paths (pixel x, y) and the wall time."""
    return {
        "paths": [
            {
                "points_px": np.round(p.points_px, 2).tolist(),
                "length_px": round(p.length_px, 2),
                "confidence": round(p.confidence, 3),
            }
            for p in paths
        ],
        "time_ms": round(time_ms, 2),
    }


def run(args: argparse.Namespace) -> int:
    """Trace the images named in ``args``, print their paths; return the exit status.

    One image that cannot be read is an error (exit 2); among several it gets an error line
    (and with ``--json`` a document ``{"image": ..., "error": ...}``), the rest are traced,
    and the exit status is 3.
    """
    if not args.mask:
        parse_color(args.color)  # a bad colour is an error before any work
    many = len(args.image) > 1
    failed = 0
    traced: list[tuple[str, tuple[int, int], list[Centreline]]] = []
    root = _common_folder(args.image)
    for image in args.image:
        try:
            paths, ms, size = _trace(image, args.mask, args.color)
            traced.append((os.path.relpath(image.resolve(), root), size, paths))
        except InputError as err:
            if not many:
                raise
            failed += 1
            print(f"batch trace: error: {err}", file=sys.stderr)
            if args.json:
                print(json.dumps({"image": str(image), "error": str(err)}))
            continue
        if args.json:
            doc = to_json(paths, ms)
            print(json.dumps({"image": str(image), **doc} if many else doc))
            continue
        print(f"{image}: {len(paths)} path(s) in {ms:.1f} ms")
        for i, p in enumerate(paths, 1):
            (x0, y0), (x1, y1) = p.points_px[0], p.points_px[-1]
            print(f"  {i}: length {p.length_px:.1f} px, {len(p.points_px)} points, "
                  f"confidence {p.confidence:.2f}, "
                  f"from ({x0:.1f}, {y0:.1f}) to ({x1:.1f}, {y1:.1f})")
    if args.cvat is not None:
        write_atomic(args.cvat, trace_cvat_xml(traced))
    return EXIT_SOME_FAILED if failed else 0


def _common_folder(images: list[Path]) -> str:
    """Return the deepest folder holding all ``images``."""
    return os.path.commonpath([str(p.resolve().parent) for p in images])


def _trace(image: Path, mask: bool, color: str
           ) -> tuple[list[Centreline], float, tuple[int, int]]:
    """Return one image's paths, the time (ms) tracing them took, decoding aside, and the
    image's (W, H) px."""
    if mask:
        labels = read_labels(image)
        t0 = time.perf_counter()
        paths = trace_instances(labels)
        shape = labels.shape
    else:
        img = read_photo(image)
        t0 = time.perf_counter()
        paths = trace_image(img, color)
        shape = img.shape
    return paths, (time.perf_counter() - t0) * 1e3, (int(shape[1]), int(shape[0]))
