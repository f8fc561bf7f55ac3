"""Score detection against ground truth: components, centreline and sequence, per image.

Per image (pixels are the image's, mm the board frame through the truth's board corners):

- components: detected ones (those not in the layout's ``missing``) are matched one to one
  to the truth's of the same kind by centre distance (Hungarian), a match counting when the
  centres are within ``max(MATCH_MIN_PX, r)``, r the truth component's equivalent radius;
  precision, recall, F1, and the mean centre error of the matches in px and mm;
- centreline: both polylines sampled every ``SAMPLE_PX``; the distance of each sample to the
  other polyline, both ways (so a missed end counts as much as a spurious one); its mean
  and 95th percentile in px;
- sequence: whether the detected sequence equals the truth's or its reverse, and the edit
  (Levenshtein) distance to the nearer of the two.

Overall: components micro-averaged (sums over images), centre errors over all matches,
centreline mean and p95 over all samples pooled, sequence match rate over the images with a
truth sequence (a failed detection is a mismatch) and the mean edit distance over the images
with both sequences.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import shapely
from scipy.optimize import linear_sum_assignment

from batch.annotate import (
    DetectedFrame,
    FloatArray,
    ImageAnn,
    ShapeName,
    ann_from_truth,
    board_homography,
    detect_frames,
)
from batch.sinks import write_atomic, write_table
from data.board import BoardSpec
from data.errors import InputError

#: Smallest centre distance (px) that still counts as a component match.
MATCH_MIN_PX = 4.0
#: Centreline sampling step, px.
SAMPLE_PX = 1.0

_F, _I, _S, _B = pa.float64(), pa.int64(), pa.string(), pa.bool_()
#: One row per image of ``eval.csv``.
EVAL_SCHEMA = pa.schema([
    pa.field("name", _S, nullable=False), pa.field("status", _S, nullable=False),
    pa.field("n_truth", _I), pa.field("n_detected", _I), pa.field("n_matched", _I),
    pa.field("precision", _F), pa.field("recall", _F), pa.field("f1", _F),
    pa.field("centre_err_px", _F), pa.field("centre_err_mm", _F),
    pa.field("line_mean_px", _F), pa.field("line_p95_px", _F),
    pa.field("sequence_match", _B), pa.field("sequence_edits", _I),
    pa.field("detected_sequence", _S),
    pa.field("truth_sequence", _S), pa.field("detect_ms", _F),
])


@dataclass
class ImageScore:
    """The scores of one image (None where not defined, e.g. no detection)."""

    name: str
    status: str
    n_truth: int = 0
    n_detected: int = 0
    n_matched: int = 0
    centre_err_px: list[float] = field(default_factory=list)
    centre_err_mm: list[float] = field(default_factory=list)
    line_err_px: FloatArray | None = None
    sequence_match: bool | None = None
    sequence_edits: int | None = None
    detected_sequence: tuple[int, ...] | None = None
    truth_sequence: tuple[int, ...] | None = None
    detect_ms: float | None = None

    def row(self) -> dict[str, Any]:
        """Return the image's row of ``EVAL_SCHEMA``."""
        p, r, f = prf(self.n_matched, self.n_detected, self.n_truth)
        line = self.line_err_px
        return {"name": self.name, "status": self.status, "n_truth": self.n_truth,
                "n_detected": self.n_detected, "n_matched": self.n_matched,
                "precision": p, "recall": r, "f1": f,
                "centre_err_px": _mean(self.centre_err_px),
                "centre_err_mm": _mean(self.centre_err_mm),
                "line_mean_px": None if line is None else float(line.mean()),
                "line_p95_px": None if line is None else float(np.percentile(line, 95)),
                "sequence_match": self.sequence_match, "sequence_edits": self.sequence_edits,
                "detected_sequence": _seq(self.detected_sequence),
                "truth_sequence": _seq(self.truth_sequence), "detect_ms": self.detect_ms}


def _mean(v: list[float]) -> float | None:
    return float(np.mean(v)) if v else None


def _seq(s: tuple[int, ...] | None) -> str | None:
    return None if s is None else " ".join(map(str, s))


def prf(matched: int, detected: int, truth: int) -> tuple[float | None, float | None,
                                                         float | None]:
    """Return (precision, recall, F1); None where a denominator is zero."""
    p = matched / detected if detected else None
    r = matched / truth if truth else None
    f = 2 * matched / (detected + truth) if detected + truth else None
    return p, r, f


def _radius(comp: Any) -> float:
    if comp.shape is ShapeName.RECT:
        c = np.asarray(comp.corners_px)
        x, y = c[:, 0], c[:, 1]
        area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)))
        return math.sqrt(area / math.pi)
    a, b = comp.semi_axes_px
    return math.sqrt(a * b)


def densify(points_px: FloatArray, step: float = SAMPLE_PX) -> FloatArray:
    """Return (M, 2) float64 points along an (N, 2) polyline, at most ``step`` apart."""
    p = np.asarray(points_px, dtype=np.float64)
    if len(p) < 2:
        return p
    seg = np.hypot(*np.diff(p, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, math.ceil(cum[-1] / step) + 1)
    s = np.linspace(0.0, cum[-1], n)
    out: FloatArray = np.stack([np.interp(s, cum, p[:, 0]), np.interp(s, cum, p[:, 1])], 1)
    return out


def line_errors(det_px: FloatArray, truth_px: FloatArray) -> FloatArray:
    """Return the (M,) float64 symmetric sample-to-polyline distances (px) of two centrelines."""
    a, b = densify(det_px), densify(truth_px)
    la, lb = shapely.LineString(a), shapely.LineString(b)
    d1 = shapely.distance(shapely.points(a), lb)
    d2 = shapely.distance(shapely.points(b), la)
    out: FloatArray = np.concatenate([d1, d2]).astype(np.float64)
    return out


def score_image(name: str, truth: ImageAnn, det: ImageAnn, board: BoardSpec | None,
                detect_ms: float | None = None) -> ImageScore:
    """Score one image's detection ``det`` (an annotation built from it) against ``truth``."""
    sc = ImageScore(name, det.failure or "ok", detect_ms=detect_ms,
                    truth_sequence=truth.sequence, detected_sequence=det.sequence)
    found = [c for c in det.components if c.detected] if det.failure is None else []
    sc.n_truth, sc.n_detected = len(truth.components), len(found)
    to_mm = None
    if board is not None and truth.board_corners_px is not None:
        to_mm = np.linalg.inv(board_homography(board, truth.board_corners_px))
    if found and truth.components:
        cost = np.full((len(found), len(truth.components)), 1e9)
        for i, d in enumerate(found):
            for j, t in enumerate(truth.components):
                dist = math.dist(d.center_px, t.center_px)
                if d.kind == t.kind and dist <= max(MATCH_MIN_PX, _radius(t)):
                    cost[i, j] = dist
        rows, cols = linear_sum_assignment(cost)
        for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
            if cost[i, j] >= 1e9:
                continue
            sc.n_matched += 1
            sc.centre_err_px.append(float(cost[i, j]))
            if to_mm is not None:
                pts = np.array([found[i].center_px, truth.components[j].center_px, ])
                q = np.concatenate([pts, np.ones((2, 1))], axis=1) @ to_mm.T
                mm = q[:, :2] / q[:, 2:3]
                sc.centre_err_mm.append(float(np.hypot(*(mm[0] - mm[1]))))
    if det.centreline_px is not None and truth.centreline_px is not None:
        sc.line_err_px = line_errors(det.centreline_px, truth.centreline_px)
    if truth.sequence is not None:
        s = det.sequence
        sc.sequence_match = s is not None and (s == truth.sequence or s[::-1] == truth.sequence)
        if s is not None:
            sc.sequence_edits = min(edit_distance(s, truth.sequence),
                                    edit_distance(s[::-1], truth.sequence))
    return sc


def edit_distance(a: tuple[int, ...], b: tuple[int, ...]) -> int:
    """Return the plain Levenshtein distance between two sequences (unit costs).

    >>> edit_distance((-1, 3, 5, -1), (-1, 3, 4, 5, -1))
    1
    """
    prev = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        cur = [i]
        for j, y in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (x != y)))
        prev = cur
    return prev[-1]


def load_truth_dir(truth_dir: Path) -> dict[str, tuple[Path, ImageAnn]]:
    """Read every ``*.json`` of a truth directory; key each by its image's stem and its own.

    Raises:
        InputError: for a missing directory, no truth file, or a malformed one.
    """
    if not truth_dir.is_dir():
        raise InputError(f"--truth {str(truth_dir)!r}: no such directory")
    files = sorted(truth_dir.glob("*.json"))
    if not files:
        raise InputError(f"--truth {str(truth_dir)!r}: no *.json truth files")
    out: dict[str, tuple[Path, ImageAnn]] = {}
    for f in files:
        try:
            obj = json.loads(f.read_text("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise InputError(f"{f}: cannot read truth JSON: {err}") from err
        ann = ann_from_truth(obj, str(f))
        out.setdefault(f.stem, (f, ann))
        if ann.name:
            out.setdefault(Path(ann.name).stem, (f, ann))
    return out


@dataclass
class EvalResult:
    """Per-image scores and the overall summary."""

    scores: list[ImageScore]
    summary: dict[str, Any]
    unmatched: list[str]


def summarise(scores: Iterable[ImageScore], unmatched: list[str]) -> dict[str, Any]:
    """Return the overall summary of per-image scores (JSON-ready)."""
    scores = list(scores)
    m = sum(s.n_matched for s in scores)
    d = sum(s.n_detected for s in scores)
    t = sum(s.n_truth for s in scores)
    p, r, f = prf(m, d, t)
    px = [e for s in scores for e in s.centre_err_px]
    mm = [e for s in scores for e in s.centre_err_mm]
    lines = [s.line_err_px for s in scores if s.line_err_px is not None]
    pooled = np.concatenate(lines) if lines else None
    seqs = [s.sequence_match for s in scores if s.sequence_match is not None]
    edits = [s.sequence_edits for s in scores if s.sequence_edits is not None]

    def rnd(v: float | None, nd: int = 4) -> float | None:
        return None if v is None else round(v, nd)

    return {
        "images": len(scores), "no_truth": len(unmatched),
        "status": dict(sorted(Counter(s.status for s in scores).items())),
        "components": {"truth": t, "detected": d, "matched": m, "precision": rnd(p),
                       "recall": rnd(r), "f1": rnd(f)},
        "centre_err_px": {"mean": rnd(_mean(px), 3),
                          "p95": rnd(float(np.percentile(px, 95)), 3) if px else None},
        "centre_err_mm": {"mean": rnd(_mean(mm), 3),
                          "p95": rnd(float(np.percentile(mm, 95)), 3) if mm else None},
        "centreline_px": {"images": len(lines),
                          "mean": None if pooled is None else round(float(pooled.mean()), 3),
                          "p95": None if pooled is None else
                          round(float(np.percentile(pooled, 95)), 3)},
        "sequence": {"images": len(seqs), "matched": sum(seqs),
                     "match_rate": rnd(sum(seqs) / len(seqs)) if seqs else None,
                     "mean_edits": rnd(float(np.mean(edits)), 3) if edits else None},
    }


def evaluate(inputs: list[str], truth_dir: Path, board: BoardSpec, color: str = "auto",
             out_dir: Path | None = None) -> EvalResult:
    """Detect every input frame and score it against its truth file.

    Frames are matched to truth files by name (the image's stem, or the truth's ``image``);
    frames without one are listed in ``unmatched`` and not scored. With ``out_dir``, writes
    ``eval.csv`` (``EVAL_SCHEMA``) and ``eval_summary.json`` there.

    Raises:
        InputError: for a missing input or truth directory, or a malformed truth file.
    """
    truth = load_truth_dir(truth_dir)
    scores: list[ImageScore] = []
    unmatched: list[str] = []
    for det in detect_frames(inputs, board, color):
        hit = _lookup(truth, det)
        if hit is None:
            unmatched.append(det.frame.source if not det.is_bag else det.name)
            continue
        _path, t = hit
        scores.append(score_image(det.name, t, det.ann, board, det.times_ms.get("total")))
    summary = summarise(scores, unmatched)
    if out_dir is not None:
        write_table([s.row() for s in scores], EVAL_SCHEMA, out_dir / "eval.csv")
        write_atomic(out_dir / "eval_summary.json", json.dumps(summary, indent=1) + "\n")
    return EvalResult(scores, summary, unmatched)


def _lookup(truth: dict[str, tuple[Path, ImageAnn]],
            det: DetectedFrame) -> tuple[Path, ImageAnn] | None:
    if det.name in truth:
        return truth[det.name]
    return truth.get(Path(det.frame.source).stem) if not det.is_bag else None
