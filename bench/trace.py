"""Benchmark the cable tracer on generated, segmentation-like masks; print JSON.

Masks imitate the real DLO datasets (mBEST, FASTDLO / RT-DLO): 1-5 smooth cables of one
mask-wide width of 8-40 px (each cable within +-20 % of it), crossing at all angles, running off
the image border, single cables often with a self-crossing loop; the mask is the union of the
thick cables (so a crossing is a wide blob), then its edge is made ragged with smooth noise
(a segmentation network's border), with small drop-out holes, filled blobs at a third of the
crossings, 20 % of masks with a disc hiding part of a cable and a few specks of noise.

A cable is traced right when one path covers its visible part end to end: 97 % of the cable
within max(3, width / 2) of the path and 97 % of the path within that of the cable. Reported
per group (1 cable, 2-3, 4-5), per bucket of the mask's mean cable width, per bucket of the
crossing angle between two cables (a crossing is right when both its cables are), with the
median and 90th-percentile ms per mask.

    python bench/trace.py [--n 40] [--seed 0] [--sizes WxH,...]
                          [--clean | --photo [--mixed] | --instances]
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

# Run as a script, this folder is first on sys.path, and bench/detection.py would shadow the
# package: import the tracer from the project instead.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
trace_mask = importlib.import_module("detection.trace").trace_mask
trace_image = importlib.import_module("detection.photo").trace_image
trace_instances = importlib.import_module("detection.instances").trace_instances

FloatArray = npt.NDArray[np.float64]

GROUPS = {"1": (1, 1), "2-3": (2, 3), "4-5": (4, 5)}
ANGLE_BUCKETS = ((0.0, 30.0), (30.0, 45.0), (45.0, 60.0), (60.0, 90.01))
#: Buckets of a mask's mean cable width (px).
WIDTH_BUCKETS = ((0.0, 16.0), (16.0, 24.0), (24.0, 32.0), (32.0, 48.0))


@dataclass
class Scene:
    """A generated mask and its truth: visible centrelines (N, 2) px (x, y) and widths."""

    mask: npt.NDArray[np.uint8]
    cables: list[FloatArray]
    widths: list[float]
    crossings: list[tuple[int, int, float]]  # cable i, cable j, angle in degrees (0-90)


def random_cable(rng: np.random.Generator, w: int, h: int, width: float,
                 loop: bool) -> FloatArray:
    """Return a smooth random cable, (N, 2) px (x, y) about 1 px apart; it may leave the frame.

    The heading turns by a smooth random curvature, never tighter than a radius of 2.5 widths;
    ``loop`` adds a full turn (a self-crossing) of radius 2.5-5 widths somewhere along it.
    """
    diag = float(np.hypot(w, h))
    length = rng.uniform(0.7, 1.3) * diag
    n = int(length)
    s = np.arange(n, dtype=np.float64)
    kmax = 1.0 / (2.5 * width)
    kappa = np.zeros(n)
    for k in range(1, 4):  # a few smooth bends
        amp = rng.normal(0, 2.2 / length) * (1 + 2 * k) / 3
        kappa += amp * np.sin(np.pi * k * s / length + rng.uniform(0, 2 * np.pi))
    kappa = np.clip(kappa, -kmax, kmax)
    heading = rng.uniform(0, 2 * np.pi) + np.cumsum(kappa)
    pts = np.cumsum(np.stack([np.cos(heading), np.sin(heading)], axis=1), axis=0)
    if loop:  # a trochoid loop: the cable crosses itself at 30-110 degrees or so
        r = max(2.5 * width, min(rng.uniform(2.5, 5.0) * width, 0.12 * min(w, h)))
        span = int(rng.uniform(1.2, 3.5) * r)
        a = int(rng.uniform(0.3, 0.6) * n)
        a = min(a, n - span - 1)
        th = 2 * np.pi * np.clip((s - a) / span, 0, 1)
        d = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        nn = rng.choice([-1.0, 1.0]) * np.stack([-d[:, 1], d[:, 0]], axis=1)
        pts = pts + (np.sin(th) * 1.3 * r)[:, None] * d[a] + ((1 - np.cos(th)) * r)[:, None] * nn[a]
        # Resample at 1 px: the loop moves points along the curve unevenly.
        seg = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        t = np.arange(0.0, seg[-1], 1.0)
        pts = np.stack([np.interp(t, seg, pts[:, 0]), np.interp(t, seg, pts[:, 1])], axis=1)
    # Place its middle near the frame's centre; ends may run off the border.
    mid = pts[len(pts) // 2]
    centre = np.array([w / 2, h / 2]) + rng.uniform(-0.25, 0.25, 2) * [w, h]
    out: FloatArray = pts - mid + centre
    return out


def visible(c: FloatArray, w: int, h: int) -> FloatArray | None:
    """Return the in-frame part of a cable when it is one run, else None."""
    inside = (c[:, 0] >= 0) & (c[:, 0] <= w - 1) & (c[:, 1] >= 0) & (c[:, 1] <= h - 1)
    idx = np.flatnonzero(inside)
    if len(idx) < 50 or idx[-1] - idx[0] + 1 != len(idx):
        return None
    return c[idx]


def crossings(a: FloatArray, b: FloatArray) -> list[float]:
    """Return the crossing angles (degrees, 0-90) of two polylines, at 3 px segments."""
    pa, pb = a[::3], b[::3]
    if len(pa) < 2 or len(pb) < 2:
        return []
    p, r = pa[:-1], np.diff(pa, axis=0)
    q, s = pb[:-1], np.diff(pb, axis=0)
    rxs = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    qp = q[None, :, :] - p[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[..., 0] * s[None, :, 1] - qp[..., 1] * s[None, :, 0]) / rxs
        u = (qp[..., 0] * r[:, None, 1] - qp[..., 1] * r[:, None, 0]) / rxs
    hit = (t >= 0) & (t < 1) & (u >= 0) & (u < 1)
    out = []
    for i, j in zip(*np.nonzero(hit), strict=True):
        cosang = abs(float(np.dot(r[i], s[j]))) / (np.hypot(*r[i]) * np.hypot(*s[j]) + 1e-9)
        out.append(float(np.degrees(np.arccos(min(1.0, cosang)))))
    return out


def ragged(mask: npt.NDArray[np.uint8], rng: np.random.Generator,
           width: float) -> npt.NDArray[np.uint8]:
    """Return the mask with a segmentation-like border: smooth noise on a soft edge."""
    h, w = mask.shape
    soft = cv2.GaussianBlur(mask.astype(np.float32) / 255, (0, 0), 1.5)
    amp = rng.uniform(0.15, 0.35)
    scale = rng.uniform(1.5, 0.25 * width + 2)
    raw = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), scale)
    noise = np.asarray(raw, np.float32) * np.float32(amp / max(float(raw.std()), 1e-6))
    # Damage stays within a quarter width of the true border, as a network's errors do.
    r = max(1, round(0.25 * width))
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    out = ((soft + noise) > 0.5) & (cv2.dilate(mask, ker) > 0) | (cv2.erode(mask, ker) > 0)
    return out.astype(np.uint8) * 255


def make_scene(rng: np.random.Generator, w: int, h: int, k: int,
               damage: bool = True) -> Scene:
    """Draw a mask of ``k`` cables with the damage a segmentation network does.

    Without ``damage`` the mask is the cables' union alone (the same cables: the random
    draws are the same).
    """
    base = rng.uniform(8, 40)
    while True:
        cables, widths = [], []
        for _ in range(k):
            cw = float(base * rng.uniform(0.8, 1.2))
            # A loop needs room: its radius is 2.5-5 widths, at most an eighth of the frame.
            loop = cw <= 0.05 * min(w, h) and rng.random() < (0.5 if k == 1 else 0.15)
            for _try in range(50):
                c = visible(random_cable(rng, w, h, cw, loop), w, h)
                if c is not None:
                    break
            if c is None:
                continue
            cables.append(c)
            widths.append(cw)
        if len(cables) == k:
            break
    mask = np.zeros((h, w), np.uint8)
    for c, cw in zip(cables, widths, strict=True):
        cv2.polylines(mask, [np.round(c).astype(np.int32)], False, 255, round(cw), cv2.LINE_8)
    cross = []
    for i in range(k):
        for j in range(i + 1, k):
            for ang in crossings(cables[i], cables[j]):
                cross.append((i, j, ang))
    drawn = mask.copy()
    # Blobs at a third of the crossings: fill around the crossing point.
    for i in range(k):
        for j in range(i + 1, k):
            d, _ = cKDTree(cables[j]).query(cables[i])
            near = np.flatnonzero(d < 1.5)
            if len(near) and rng.random() < 0.33:
                pt = cables[i][near[len(near) // 2]]
                r = 0.5 * max(widths[i], widths[j]) * rng.uniform(1.0, 1.6)
                cv2.circle(drawn, (int(pt[0]), int(pt[1])), int(r), 255, -1)
    drawn = ragged(drawn, rng, float(np.mean(widths)))
    for c, cw in zip(cables, widths, strict=True):  # drop-out holes inside the cable
        for i in rng.integers(0, len(c), int(rng.integers(0, 4))):
            cv2.circle(drawn, (int(c[i, 0]), int(c[i, 1])), max(1, int(cw * 0.15)), 0, -1)
    if rng.random() < 0.2:  # a component hides part of one cable
        c = cables[0]
        pt = c[int(rng.integers(len(c) // 5, 4 * len(c) // 5))]
        r = min(widths[0] * rng.uniform(0.6, 1.2), 18.0)  # gaps within the default 40 px
        cv2.circle(drawn, (int(pt[0]), int(pt[1])), int(r), 0, -1)
    for _ in range(int(rng.integers(0, 6))):  # specks
        cv2.circle(drawn, (int(rng.integers(0, w)), int(rng.integers(0, h))),
                   int(rng.integers(1, 4)), 255, -1)
    return Scene(drawn if damage else mask, cables, widths, cross)


#: Cable colours of ``--photo`` (BGR, the name the tracer is given) and table colours.
PHOTO_CABLES = (((40, 40, 200), "red"), ((200, 90, 30), "blue"), ((40, 150, 40), "green"),
                ((30, 170, 230), "yellow"), ((150, 50, 140), "purple"))
PHOTO_TABLES = ((150, 150, 150), (95, 125, 160), (200, 200, 195), (60, 60, 65))


def photo_of(sc: Scene, rng: np.random.Generator,
             mixed: bool = False) -> tuple[npt.NDArray[np.uint8], str]:
    """Render a scene's cables, all of one colour, as a photo on a table; return it and the
    colour's name (``mixed``: each cable of another colour, and ``"auto"``).

    Each cable in turn over the ones before (a crossing hides the lower cable), shaded
    (a dark rim, a highlight along the top), the table lit unevenly, blurred, noisy, JPEG.
    """
    h, w = sc.mask.shape
    first = int(rng.integers(len(PHOTO_CABLES)))
    name = "auto" if mixed else PHOTO_CABLES[first][1]
    table = np.array(PHOTO_TABLES[int(rng.integers(len(PHOTO_TABLES)))], np.float64)
    light = 0.8 + 0.4 * np.linspace(0.0, 1.0, w)[None, :] * rng.uniform(0.3, 1.0)
    img = (table[None, None, :] * light[..., None]).repeat(h, axis=0)
    for k, (c, cw) in enumerate(zip(sc.cables, sc.widths, strict=True)):
        bgr = PHOTO_CABLES[(first + k * mixed) % len(PHOTO_CABLES)][0]
        dark = tuple(0.45 * v for v in bgr)
        lit = tuple(min(255.0, 1.35 * v + 40) for v in bgr)
        pts = [np.round(c).astype(np.int32)]
        cv2.polylines(img, pts, False, dark, round(cw), cv2.LINE_AA)
        cv2.polylines(img, pts, False, bgr, max(1, round(0.8 * cw)), cv2.LINE_AA)
        top = [np.round(c - [0.0, 0.2 * cw]).astype(np.int32)]
        cv2.polylines(img, top, False, lit, max(1, round(0.2 * cw)), cv2.LINE_AA)
    img = cv2.GaussianBlur(img, (0, 0), 0.8) + rng.normal(0, 4, img.shape)
    ok, jpg = cv2.imencode(".jpg", np.clip(img, 0, 255).astype(np.uint8),
                           [cv2.IMWRITE_JPEG_QUALITY, 85])
    assert ok
    out = cv2.imdecode(jpg, cv2.IMREAD_COLOR)
    assert out is not None
    return out.astype(np.uint8), name


def labels_of(sc: Scene) -> npt.NDArray[np.int32]:
    """Return a scene's cables as a label map: cable k is k + 1, each over the ones before."""
    out = np.zeros(sc.mask.shape, np.int32)
    for k, (c, cw) in enumerate(zip(sc.cables, sc.widths, strict=True)):
        cv2.polylines(out, [np.round(c).astype(np.int32)], False, k + 1, round(cw), cv2.LINE_8)
    return out


def covered(curve: FloatArray, path: FloatArray, tol: float) -> bool:
    there = np.mean(cKDTree(curve).query(path)[0] <= tol)
    back = np.mean(cKDTree(path).query(curve)[0] <= tol)
    return bool(there >= 0.97 and back >= 0.97)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=40, help="masks per group and frame size")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sizes", default="640x480,1280x720")
    ap.add_argument("--clean", action="store_true",
                    help="the same cables in undamaged masks (their union alone)")
    ap.add_argument("--photo", action="store_true",
                    help="the same cables rendered as photos, all of one colour, traced "
                         "from the photo with that colour's name (detection.photo)")
    ap.add_argument("--mixed", action="store_true",
                    help="with --photo: each cable of another colour, traced with 'auto'")
    ap.add_argument("--instances", action="store_true",
                    help="the same cables as a label map (one id per cable, each over the "
                         "ones before), traced instance by instance (detection.photo)")
    args = ap.parse_args()
    trace_mask(np.pad(np.ones((5, 40), np.uint8), 10))  # warm-up (imports, caches)
    out: dict[str, object] = {}
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        rng = np.random.default_rng([args.seed, w, h])
        times: list[float] = []
        groups: dict[str, list[int]] = {}
        buckets = {f"{lo:.0f}-{min(hi, 90):.0f}": [0, 0] for lo, hi in ANGLE_BUCKETS}
        by_width = {f"{lo:.0f}-{hi:.0f}": [0, 0] for lo, hi in WIDTH_BUCKETS}
        extra = 0
        for name, (k0, k1) in GROUPS.items():
            right = total = 0
            for _ in range(args.n):
                sc = make_scene(rng, w, h, int(rng.integers(k0, k1 + 1)), not args.clean)
                if args.photo:
                    img, colour = photo_of(sc, np.random.default_rng([args.seed, len(times)]),
                                           args.mixed)
                labels = labels_of(sc) if args.instances else None
                t0 = time.perf_counter()
                if args.photo:
                    paths = trace_image(img, colour)
                elif labels is not None:
                    paths = trace_instances(labels)
                else:
                    paths = trace_mask(sc.mask)
                times.append((time.perf_counter() - t0) * 1e3)
                ok = [any(covered(c, p.points_px, max(3.0, cw / 2)) for p in paths)
                      for c, cw in zip(sc.cables, sc.widths, strict=True)]
                right += sum(ok)
                total += len(ok)
                for (lo, hi), key in zip(WIDTH_BUCKETS, by_width, strict=True):
                    if lo <= float(np.mean(sc.widths)) < hi:
                        by_width[key][0] += sum(ok)
                        by_width[key][1] += len(ok)
                extra += max(0, len(paths) - len(sc.cables))
                for i, j, ang in sc.crossings:
                    for (lo, hi), key in zip(ANGLE_BUCKETS, buckets, strict=True):
                        if lo <= ang < hi:
                            buckets[key][0] += int(ok[i] and ok[j])
                            buckets[key][1] += 1
            groups[name] = [right, total]
        all_right = sum(v[0] for v in groups.values())
        all_total = sum(v[1] for v in groups.values())
        out[size] = {
            "masks": len(times),
            "median_ms": round(float(np.median(times)), 2),
            "p90_ms": round(float(np.percentile(times, 90)), 2),
            "cables": all_total,
            "fraction_right": round(all_right / all_total, 3),
            "by_cables": {k: {"cables": v[1], "right": round(v[0] / max(v[1], 1), 3)}
                          for k, v in groups.items()},
            "by_width_px": {k: {"cables": v[1], "right": round(v[0] / max(v[1], 1), 3)}
                            for k, v in by_width.items()},
            "by_crossing_deg": {k: {"crossings": v[1], "right": round(v[0] / max(v[1], 1), 3)}
                                for k, v in buckets.items()},
            "extra_paths": extra,
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
