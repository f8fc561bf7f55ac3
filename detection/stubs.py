"""Find the short end of a cable that comes out of a tunnel (too short for the segmentation).

A cable threaded through a tunnel often shows only a few millimetres beyond the far mouth:
a blob too short and stubby for the segmentation's shape filters, which keep elongated
pieces only. Where a traced piece runs into one mouth of a tunnel and nothing was traced at
the other, the cable's colour is looked for just outside that other mouth; a blob there
that reaches the mouth, lies within the search window and is no part of a traced piece is
the stub, and comes back as a short polyline the assembly joins through the tunnel.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from data.types import BoardPose, Layout
from detection.cable import color_mask, contrast_mask, parse_color

FloatArray = npt.NDArray[np.float64]
U8Image = npt.NDArray[np.uint8]

#: A traced end this close (mm) to a mouth runs into it (as ``assemble.TUNNEL_END_MM``).
MOUTH_MM = 12.0
#: The stub is looked for within this distance (mm) of the other mouth ...
SEARCH_MM = 25.0
#: ... and must come this close (mm) to it (the search leaves the component out grown by
#: 2.5 mm).
REACH_MM = 5.0
#: A stub covers at least this area (mm^2): a cable 4 mm wide seen 1 mm beyond the margin.
MIN_AREA_MM2 = 4.0
#: A blob within this distance (mm) of a traced piece is that piece, not a stub.
TRACED_MM = 3.0


def tunnel_stubs(img: U8Image, exclude: npt.NDArray[np.bool_], roi: tuple[int, int, int, int],
                 layout: Layout, color: str, contrast: bool,
                 pieces_mm: list[FloatArray]) -> list[FloatArray]:
    """Return the cable stubs beyond the tunnel mouths that only one traced end runs into.

    Args:
        img: (H, W, 3) uint8 BGR frame.
        exclude: (y1 - y0, x1 - x0) bool pixels of the window ``roi`` left out of the search.
        roi: (x0, y0, x1, y1) px, the search window of the frame.
        layout: the board's layout (pose and components).
        color: the cable's colour name or ``"#rrggbb"``.
        contrast: look for the cable by its contrast to the board (white, grey cables).
        pieces_mm: the traced pieces, (N, 2) float64 board mm each.

    Returns:
        Each stub as a (2, 2) float64 polyline, board mm, from the mouth side to its tip.
    """
    pose = layout.pose
    cls = parse_color(color)
    if cls is None and not contrast:
        return []
    ends_mm = [e for p in pieces_mm for e in (p[0], p[-1])]
    traced_px = pose.mm_to_px(np.concatenate(pieces_mm)) if pieces_mm else np.zeros((0, 2))
    out = []
    for comp in layout.board.tunnels:
        assert comp.tunnel is not None
        mouths = [np.asarray(e, np.float64) for e in comp.tunnel.entrances]
        near = [any(float(np.hypot(*(e - m))) <= MOUTH_MM for e in ends_mm) for m in mouths]
        for k in (0, 1):
            if near[1 - k] and not near[k]:
                stub = _stub_at(img, exclude, roi, pose, mouths[k], cls, contrast, traced_px)
                if stub is not None:
                    out.append(stub)
    return out


def _stub_at(img: U8Image, exclude: npt.NDArray[np.bool_], roi: tuple[int, int, int, int],
             pose: BoardPose, mouth_mm: FloatArray, cls: object, contrast: bool,
             traced_px: FloatArray) -> FloatArray | None:
    """Return the stub (2, 2) mm just outside ``mouth_mm``, or None."""
    ring = mouth_mm + SEARCH_MM * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64)
    box = pose.mm_to_px(ring)
    scale = float(np.hypot(*(box[1] - box[0]))) / (2 * SEARCH_MM)
    rx0, ry0, rx1, ry1 = roi
    x0 = max(rx0, int(box[:, 0].min()))
    y0 = max(ry0, int(box[:, 1].min()))
    x1 = min(rx1, int(np.ceil(box[:, 0].max())) + 1)
    y1 = min(ry1, int(np.ceil(box[:, 1].max())) + 1)
    if x1 - x0 < 4 or y1 - y0 < 4:
        return None
    crop = np.ascontiguousarray(img[y0:y1, x0:x1])
    drop = exclude[y0 - ry0:y1 - ry0, x0 - rx0:x1 - rx0]
    if contrast:
        mask = contrast_mask(crop, drop) & ~drop
    else:
        hsv = np.asarray(cv2.cvtColor(cv2.medianBlur(crop, 3), cv2.COLOR_BGR2HSV), np.uint8)
        mask = color_mask(hsv, cls) & ~drop  # type: ignore[arg-type]
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    off = np.array([x0, y0], np.float64)
    mouth_px = pose.mm_to_px(mouth_mm[None, :])[0] - off
    traced = traced_px - off
    best: tuple[int, FloatArray] | None = None
    for lab in range(1, n):
        bx, by, bw, bh, area = (int(v) for v in stats[lab])
        if area < MIN_AREA_MM2 * scale * scale:
            continue
        if bx == 0 or by == 0 or bx + bw == x1 - x0 or by + bh == y1 - y0:
            continue  # it runs out of the window: longer than a stub
        rc = np.argwhere(labels == lab)
        xy = rc[:, ::-1].astype(np.float64)
        d = np.hypot(*(xy - mouth_px).T)
        if float(d.min()) > REACH_MM * scale:
            continue
        if _near(traced, xy, TRACED_MM * scale):
            continue
        if best is None or area > best[0]:
            best = (area, xy)
    if best is None:
        return None
    xy = best[1]
    d = np.hypot(*(xy - mouth_px).T)
    base, tip = xy[int(np.argmin(d))], xy[int(np.argmax(d))]
    # The farthest pixel is on the cable's rim: its centreline ends half a width short.
    blob = (labels == labels[int(tip[1]), int(tip[0])]).astype(np.uint8)
    half = float(cv2.distanceTransform(blob, cv2.DIST_L2, 3).max())
    span = float(np.hypot(*(tip - base)))
    if span <= half:
        return None
    tip = tip - (tip - base) / span * half
    pts = np.stack([base, tip]) + off
    stub: FloatArray = pose.px_to_mm(pts)
    return stub


def _near(a: FloatArray, b: FloatArray, reach: float) -> bool:
    """Return whether any of the (N, 2) points ``a`` is within ``reach`` of the (M, 2) ``b``."""
    a = a[((a >= b.min(axis=0) - reach) & (a <= b.max(axis=0) + reach)).all(axis=1)]
    return bool(len(a)) and float(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2).min()) \
        <= reach * reach
