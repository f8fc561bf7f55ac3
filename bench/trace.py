"""Benchmark the cable tracer on generated masks; print JSON.

Masks of 640x480 and 1280x720 with 1-3 random smooth cables (widths 4-20 px) that cross one
another, some with a self-crossing loop, some with a gap (the cable under a component) and
ragged edges. Reports the median and 90th-percentile ms per mask and the fraction of cables
traced right: one path covers the cable end to end (97 % of the cable within the tolerance of
the path and 97 % of the path within the tolerance of the cable; tolerance max(3, width/2)).

    python bench/trace.py [--n 40] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from detection.trace import trace_mask

FloatArray = npt.NDArray[np.float64]


def random_cable(rng: np.random.Generator, w: int, h: int, loop: bool) -> FloatArray:
    """A smooth random cable across the frame, (N, 2) px (x, y), densely sampled."""
    t = np.linspace(0.0, 1.0, 3000)
    a = rng.uniform(0, 2 * np.pi)
    c = np.array([w / 2, h / 2]) + rng.normal(0, 0.08, 2) * [w, h]
    d = np.array([np.cos(a), np.sin(a)])
    n = np.array([-d[1], d[0]])
    span = 0.75 * min(w, h) if loop else 0.9 * min(w, h)
    p = c + np.outer(t - 0.5, d) * span
    for k in (1, 2, 3):
        p += np.outer(np.sin(np.pi * k * t + rng.uniform(0, np.pi)), n) * rng.normal(
            0, 0.05 * min(w, h) / k)
    if loop:  # a trochoid loop in the middle: the cable crosses itself once
        r = 0.12 * min(w, h)
        th = 2 * np.pi * np.clip((t - 0.35) / 0.3, 0, 1)
        p += np.outer(np.sin(th), d) * r * 1.2 + np.outer(1 - np.cos(th), n) * r
    # Keep the whole cable in the frame (20 px margin), so the truth is all visible.
    lo, hi = p.min(axis=0), p.max(axis=0)
    scale = min(1.0, float(np.min((np.array([w, h]) - 40) / np.maximum(hi - lo, 1e-9))))
    p = (p - (lo + hi) / 2) * scale
    out: FloatArray = p + np.clip((lo + hi) / 2, 20 + (hi - lo) * scale / 2,
                                  np.array([w, h]) - 20 - (hi - lo) * scale / 2)
    return out


def covered(curve: FloatArray, path: FloatArray, tol: float) -> bool:
    there = np.mean(cKDTree(curve).query(path)[0] <= tol)
    back = np.mean(cKDTree(path).query(curve)[0] <= tol)
    return bool(there >= 0.97 and back >= 0.97)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=40, help="masks per frame size")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    trace_mask(np.pad(np.ones((5, 40), np.uint8), 10))  # warm-up (imports, caches)
    out: dict[str, object] = {}
    for w, h in ((640, 480), (1280, 720)):
        times, right, total, n_paths_extra = [], 0, 0, 0
        for _ in range(args.n):
            k = int(rng.integers(1, 4))
            mask = np.zeros((h, w), np.uint8)
            cables, widths = [], []
            for _ in range(k):
                cw = int(rng.integers(4, 21))
                c = random_cable(rng, w, h, loop=bool(rng.random() < 0.25))
                cv2.polylines(mask, [np.round(c).astype(np.int32)], False, 255, cw)
                cables.append(c)
                widths.append(cw)
            if rng.random() < 0.5:  # ragged edges
                for c, cw in zip(cables, widths, strict=True):
                    for i in rng.integers(0, len(c), 60):
                        pt = np.round(c[i] + rng.normal(0, cw / 2, 2)).astype(int)
                        cv2.circle(mask, (int(pt[0]), int(pt[1])), int(rng.integers(1, 3)),
                                   int(rng.choice([0, 255])), -1)
            if rng.random() < 0.3:  # a component hides part of one cable
                c = cables[0]
                pt = np.round(c[int(rng.integers(600, 2400))]).astype(int)
                cv2.circle(mask, (int(pt[0]), int(pt[1])), int(rng.integers(6, 14)), 0, -1)
            t0 = time.perf_counter()
            paths = trace_mask(mask)
            times.append((time.perf_counter() - t0) * 1e3)
            for c, cw in zip(cables, widths, strict=True):
                total += 1
                tol = max(3.0, cw / 2)
                right += any(covered(c, p.points_px, tol) for p in paths)
            n_paths_extra += max(0, len(paths) - k)
        out[f"{w}x{h}"] = {
            "masks": args.n,
            "median_ms": round(float(np.median(times)), 2),
            "p90_ms": round(float(np.percentile(times, 90)), 2),
            "cables": total,
            "fraction_right": round(right / total, 3),
            "extra_paths": n_paths_extra,
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
