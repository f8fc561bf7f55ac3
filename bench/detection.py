"""Benchmark detection on synthetic scenes: components, cable centreline, encoding, speed.

Run: ``python bench/detection.py [--n 200] [--seed 2026] [--board nist-atb3]``; prints JSON.

Per scene (``data.synth.render_scene``, fixed seed), a fresh ``Detector`` sees the frame
(board, layout, cable), then the same frame again with the layout cached (the speed figure).

- Components: each spec component matched to a detection whose centre, mapped to mm by the
  *true* camera, is within ``TP_MM`` of the spec centre is a true positive; unmatched
  detections that fit a shape are false positives. F1 and the centre errors (mm) of the TPs.
- Cable: for every point of the detected centreline, the distance (px) to the true
  centreline; mean and p95 pooled over the scenes, and the share of the true visible
  centreline within 5 px of the detection (coverage).
- Encoding: ``routing.encode.encode_path`` of the detected and the true path (mm),
  slack-reduced; equal when one equals the other or its reverse.
- Speed: median per-frame detection time (decoded image to path in mm, layout cached) and the
  floor on the same frames: JPEG decode, one colour conversion and one threshold.

Each figure is also given per difficulty: tilt buckets, crossings yes/no, tunnels yes/no,
neutral (white, grey) or coloured cable.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict
from typing import Any

import cv2
import numpy as np
import shapely

# Run as a script, this file's folder comes first on sys.path and its name would shadow the
# ``detection`` package: drop it.
sys.path[:] = [p for p in sys.path if os.path.abspath(p) != os.path.dirname(__file__)]

from data.board import load_board
from data.synth import Scene, render_scene
from data.types import Failure, FrameDetection
from detection.layout import ShapeKind, match_components
from detection.pipeline import Detector
from routing.encode import encode_path
from routing.graph import build_graph

#: A component detection within this distance (mm, true frame) is a true positive.
TP_MM = 3.0
#: Coverage: a true centreline point within this distance (px) of the detection is covered.
COVER_PX = 5.0
#: Repetitions of the cached-layout frame and of the floor, per scene (the median is kept).
REPS = 3


def _tilt_bucket(t: float) -> str:
    return "tilt<10" if t < 10 else "tilt10-20" if t < 20 else "tilt20-30"


def _groups(scene: Scene) -> list[str]:
    tg = scene.tags
    return ["all", _tilt_bucket(tg.tilt_deg),
            "crossings" if tg.crossings else "no-crossings",
            "tunnels" if tg.tunnels else "no-tunnels",
            # a white or grey cable on the light board is told by contrast, not colour
            "neutral-cable" if scene.color in ("white", "grey") else "coloured-cable"]


def _floor_ms(jpeg: np.ndarray[Any, Any]) -> float:
    """Return the time (ms) of decode + BGR->HSV + one threshold of the frame."""
    t0 = time.perf_counter_ns()
    img = cv2.imdecode(jpeg, cv2.IMREAD_COLOR)
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    cv2.threshold(hsv[:, :, 1], 90, 255, cv2.THRESH_BINARY)
    return (time.perf_counter_ns() - t0) / 1e6


def _components(det: Detector, scene: Scene) -> tuple[int, int, int, list[float]]:
    """Return (tp, fp, fn, centre errors mm) of the cached layout against the truth."""
    got = det.detections
    board = scene.board
    if got is None:
        return 0, 0, len(board.components), []
    pose, shapes = got
    # Detected centres to the true board frame: estimated mm -> px -> true mm.
    Hinv = np.linalg.inv(scene.camera.H_mm_to_px)
    true_shapes = []
    for s in shapes:
        px = pose.mm_to_px(np.array([s.center_mm]))
        q = np.concatenate([px, [[1.0]]], axis=1) @ Hinv.T
        true_shapes.append(type(s)(s.kind, s.shape, (float(q[0, 0] / q[0, 2]),
                                                     float(q[0, 1] / q[0, 2])),
                                   s.area_mm2, s.fit))
    matches = match_components(true_shapes, board, gate_mm=TP_MM)
    errs = [float(np.hypot(*(np.array(true_shapes[k].center_mm)
                             - np.array(board.component(cid).shape.center))))
            for cid, k in matches.items()]
    used = set(matches.values())
    fp = sum(1 for k, s in enumerate(true_shapes) if k not in used and s.kind != ShapeKind.BLOB)
    return len(matches), fp, len(board.components) - len(matches), errs


def _cable_errors(res: FrameDetection, scene: Scene) -> tuple[np.ndarray[Any, Any], float]:
    """Return the per-point distances (px) to the truth, and the coverage of the truth."""
    truth = shapely.LineString(scene.path_px)
    pts = res.cable.points_px
    d = shapely.distance(truth, shapely.points(pts))
    # coverage over the visible true centreline, sampled every 2 px
    n = max(2, int(truth.length / 2))
    samples = np.array([truth.interpolate(t, normalized=True).coords[0]
                        for t in np.linspace(0, 1, n)])
    h, w = scene.visible.shape
    ij = np.clip(np.round(samples).astype(int), 0, [w - 1, h - 1])
    vis = cv2.dilate(scene.visible.astype(np.uint8), np.ones((5, 5), np.uint8))[ij[:, 1], ij[:, 0]]
    samples = samples[vis > 0]
    if len(samples) == 0:
        return np.asarray(d), 1.0
    det_line = shapely.LineString(pts) if len(pts) > 1 else shapely.Point(pts[0])
    cov = float(np.mean(shapely.distance(det_line, shapely.points(samples)) <= COVER_PX))
    return np.asarray(d), cov


def run(n: int, seed: int, board_name: str, color: str = "hint") -> dict[str, Any]:
    board = load_board(board_name)
    graph = build_graph(board)
    rng = np.random.default_rng(seed)
    acc: dict[str, dict[str, list[Any]]] = defaultdict(lambda: defaultdict(list))
    failures: dict[str, int] = defaultdict(int)
    det_ms: list[float] = []
    floor_ms: list[float] = []
    first_ms: list[float] = []
    stage_ms: dict[str, list[float]] = defaultdict(list)
    for _ in range(n):
        scene = render_scene(board, rng)
        groups = _groups(scene)
        det = Detector(board, color=scene.color if color == "hint" else color)
        t0 = time.perf_counter_ns()
        res = det.detect(scene.image)
        first_ms.append((time.perf_counter_ns() - t0) / 1e6)
        tp, fp, fn, errs = _components(det, scene)
        truth_enc = encode_path(graph, scene.path_mm).sequence
        for g in groups:
            a = acc[g]
            a["scenes"].append(1)
            a["tp"].append(tp)
            a["fp"].append(fp)
            a["fn"].append(fn)
            a["centre_err_mm"].extend(errs)
        if isinstance(res, Failure):
            failures[res.reason.value] += 1
            for g in groups:
                acc[g]["ok"].append(0)
                acc[g]["seq_equal"].append(0)
            continue
        d, cov = _cable_errors(res, scene)
        assert res.cable.points_mm is not None
        seq = encode_path(graph, res.cable.points_mm).sequence
        equal = seq in (truth_enc, truth_enc[::-1])
        for g in groups:
            a = acc[g]
            a["ok"].append(1)
            a["cable_err_px"].extend(d.tolist())
            a["coverage"].append(cov)
            a["seq_equal"].append(int(equal))
        # speed: the same frame again, layout cached; and the floor on its JPEG
        ok, jpeg = cv2.imencode(".jpg", scene.image, [cv2.IMWRITE_JPEG_QUALITY, 90])
        assert ok
        reps, fl = [], []
        for _ in range(REPS):
            r2 = det.detect(scene.image)
            if isinstance(r2, FrameDetection):
                reps.append(r2.times_ms["total"])
                for k, v in r2.times_ms.items():
                    stage_ms[k].append(v)
            fl.append(_floor_ms(jpeg))
        if reps:
            det_ms.append(float(np.median(reps)))
            floor_ms.append(float(np.median(fl)))
    out: dict[str, Any] = {"scenes": n, "seed": seed, "board": board_name, "color": color,
                           "failures": dict(failures), "groups": {}}
    for g, a in sorted(acc.items()):
        tp, fp, fn = sum(a["tp"]), sum(a["fp"]), sum(a["fn"])
        f1 = 2 * tp / max(1, 2 * tp + fp + fn)
        ce = np.array(a["centre_err_mm"]) if a["centre_err_mm"] else np.zeros(1)
        cab = np.array(a["cable_err_px"]) if a["cable_err_px"] else np.full(1, np.nan)
        out["groups"][g] = {
            "scenes": len(a["scenes"]),
            "detected": int(sum(a["ok"])),
            "component_f1": round(f1, 4),
            "component_precision": round(tp / max(1, tp + fp), 4),
            "component_recall": round(tp / max(1, tp + fn), 4),
            "centre_err_mm_mean": round(float(ce.mean()), 3),
            "centre_err_mm_p95": round(float(np.percentile(ce, 95)), 3),
            "centre_within_1mm": round(float(np.mean(ce <= 1.0)), 4),
            "cable_err_px_mean": round(float(np.mean(cab)), 3),
            "cable_err_px_p95": round(float(np.percentile(cab, 95)), 3),
            "cable_coverage_mean": round(float(np.mean(a["coverage"])), 4)
            if a["coverage"] else None,
            "sequence_equal": round(float(np.mean(a["seq_equal"])), 4),
        }
    med_det = float(np.median(det_ms)) if det_ms else float("nan")
    med_floor = float(np.median(floor_ms)) if floor_ms else float("nan")
    out["speed"] = {
        "frames": len(det_ms),
        "median_detect_ms_layout_cached": round(med_det, 2),
        "median_floor_ms": round(med_floor, 2),
        "ratio_to_floor": round(med_det / med_floor, 2) if floor_ms else None,
        "median_first_frame_ms": round(float(np.median(first_ms)), 2),
        "median_stage_ms": {k: round(float(np.median(v)), 2) for k, v in stage_ms.items()},
        "note": "wall time on this machine; cv2 set to one thread",
    }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="number of scenes (default 200)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--board", default="nist-atb3")
    ap.add_argument("--color", default="hint",
                    help="cable colour given to the detector: 'hint' (the scene's true colour "
                         "name, as a user would give it), 'auto', or a colour name")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)  # one core
    print(json.dumps(run(args.n, args.seed, args.board, args.color), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
