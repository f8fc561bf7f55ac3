"""``batch annotate``: pre-annotations for CVAT, COCO or Label Studio, and their import back.

Export (``batch annotate INPUT... --out DIR --format cvat|coco|labelstudio``) writes::

    images/<name>            every frame's image (image files copied as they are, bag
                             frames encoded as JPEG)
    annotations.xml          --format cvat: CVAT for images 1.1
    annotations.json         --format coco: COCO instances + cable keypoints
    tasks.json               --format labelstudio: tasks with predictions
    labelstudio_config.xml   --format labelstudio: the labelling interface for them

Import (``batch annotate --import FILE --out DIR``: CVAT XML, COCO JSON or Label Studio
tasks) writes ``truth/<stem>.json`` per image, in the format ``batch synth`` writes, after the
whole file has been read and checked.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import cv2

from batch.ann_coco import coco_json
from batch.ann_cvat import cvat_xml
from batch.ann_import import import_annotations
from batch.ann_labelstudio import DEFAULT_URL_PREFIX, labeling_config, labelstudio_json
from batch.annotate import AnnFormat, ImageAnn, detect_frames
from batch.sinks import write_atomic
from data.board import BoardSpec, load_board
from data.errors import InputError, OutputError

#: The board used when --board is not given.
DEFAULT_BOARD = "nist-atb3"
#: JPEG quality of bag frames saved as images.
JPEG_QUALITY = 95


def register(sub: Any) -> None:
    """Add the ``annotate`` subcommand."""
    p = sub.add_parser(
        "annotate", help="write pre-annotations for CVAT / COCO / Label Studio, or import "
                         "corrected ones as ground truth",
        description="Detect the board, components and cable in every frame and write them as "
                    "pre-annotations a person corrects in a labelling tool; with --import, "
                    "read a corrected CVAT XML or COCO JSON back into ground-truth JSON.")
    p.add_argument("inputs", nargs="*", metavar="INPUT",
                   help="image files, directories, globs or bags (export)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--format", choices=[f.value for f in AnnFormat], default=AnnFormat.CVAT.value,
                   help="annotation format (default cvat)")
    p.add_argument("--board", metavar="NAME_OR_FILE",
                   help=f"built-in board name or board file (export default {DEFAULT_BOARD}; "
                        "import default: the board the file names)")
    p.add_argument("--color", default="auto", help="cable colour: auto, a name or #rrggbb")
    p.add_argument("--import", dest="import_file", metavar="FILE",
                   help="a corrected CVAT .xml or COCO .json to turn into truth/*.json")
    p.add_argument("--images", metavar="DIR", action="append",
                   help="where the imported file's images are (default: its folder); "
                        "repeatable")
    p.add_argument("--url-prefix", default=DEFAULT_URL_PREFIX,
                   help="Label Studio: prefix of the image URLs (default %(default)r)")
    p.set_defaults(func=run)


def export_annotations(inputs: list[str], out_dir: Path, fmt: AnnFormat, board: BoardSpec,
                       color: str = "auto", url_prefix: str = DEFAULT_URL_PREFIX
                       ) -> tuple[list[Path], Counter[str]]:
    """Detect every frame, save its image under ``out_dir/images`` and write the annotations.

    Returns:
        The annotation files written, and the count of frames per status ("ok" or a
        FailureReason value).

    Raises:
        InputError: for a missing input or a bad colour; OutputError when nothing can be
            written.
    """
    anns: list[ImageAnn] = []
    counts: Counter[str] = Counter()
    for det in detect_frames(inputs, board, color):
        counts[det.ann.failure or "ok"] += 1
        if det.frame.image is None:  # nothing to annotate: reported, not listed
            print(f"batch annotate: warning: {det.frame.source}: {det.frame.error}",
                  file=sys.stderr)
            continue
        target = out_dir / "images" / det.ann.name
        try:
            if det.is_bag and det.frame.image is not None:
                ok, buf = cv2.imencode(".jpg", det.frame.image,
                                       [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
                assert ok
                write_atomic(target, buf.tobytes())
            elif not det.is_bag:
                write_atomic(target, Path(det.frame.source).read_bytes())
        except OSError as err:
            raise OutputError(f"{target}: cannot write: {err.strerror or err}") from err
        anns.append(det.ann)
    if fmt is AnnFormat.CVAT:
        files = {out_dir / "annotations.xml": cvat_xml(anns, f"cable-routing {board.name}")}
    elif fmt is AnnFormat.COCO:
        files = {out_dir / "annotations.json": coco_json(anns)}
    else:
        files = {out_dir / "tasks.json": labelstudio_json(anns, url_prefix),
                 out_dir / "labelstudio_config.xml": labeling_config().encode("utf-8")}
    for path, data in files.items():
        write_atomic(path, data)
    return list(files), counts


def run(args: argparse.Namespace) -> int:
    """Export or import annotations as ``args`` say; return the exit status."""
    out = Path(args.out)
    if args.import_file is not None:
        if args.inputs:
            raise InputError(f"--import: give no INPUT with --import, got {args.inputs!r}")
        board = load_board(args.board) if args.board else None
        images = [Path(d) for d in args.images] if args.images else None
        written, warnings = import_annotations(Path(args.import_file), out, board, images)
        for w in warnings:
            print(f"batch annotate: warning: {w}", file=sys.stderr)
        print(f"{len(written)} truth files in {out / 'truth'}")
        return 0
    if not args.inputs:
        raise InputError("annotate: give INPUT images or bags to annotate, or --import FILE")
    board = load_board(args.board or DEFAULT_BOARD)
    files, counts = export_annotations(list(args.inputs), out, AnnFormat(args.format), board,
                                       args.color, args.url_prefix)
    summary = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    print(f"{sum(counts.values())} frames ({summary}); annotations in "
          f"{', '.join(str(f) for f in files)}")
    return 0
