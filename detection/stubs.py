"""Find the short end of a cable that comes out of a tunnel (too short for the segmentation).

A cable threaded through a tunnel often shows only a few millimetres beyond the far mouth:
a blob too short and stubby for the segmentation's shape filters, which keep elongated
pieces only (or a curl, or a hook that bends round the component). Where a traced piece runs
into one mouth of a tunnel and nothing was traced at the other, the cable's colour is looked
for around that other mouth; a blob there that reaches the mouth and is no part of a traced
piece is the stub, and comes back as a short polyline the assembly joins through the tunnel.
A blob that meets one traced piece at its end only is the stretch between the mouth and that
end, which the segmentation dropped: it comes back as its path from the mouth to that end.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
from skimage.graph import route_through_array

from data.types import BoardPose, Layout
from detection.cable import color_mask, parse_color
from detection.contrast import contrast_mask

FloatArray = npt.NDArray[np.float64]
U8Image = npt.NDArray[np.uint8]

#: A traced end this close (mm) to a mouth runs into it (as ``assemble.TUNNEL_END_MM``).
MOUTH_MM = 12.0
#: The stub is looked for within this distance (mm) of the other mouth, and once more within
#: twice that when the blob runs out of the window (a curl, a hook round the component) ...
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
        Each stub as a (K, 2) float64 polyline, board mm, from the mouth side to its tip (or
        to the traced end it meets).
    """
    pose = layout.pose
    cls = parse_color(color)
    if cls is None and not contrast:
        return []
    ends_mm = [e for p in pieces_mm for e in (p[0], p[-1])]
    pieces_px = [pose.mm_to_px(p) for p in pieces_mm]
    out = []
    for comp in layout.board.tunnels:
        assert comp.tunnel is not None
        mouths = [np.asarray(e, np.float64) for e in comp.tunnel.entrances]
        near = [any(float(np.hypot(*(e - m))) <= MOUTH_MM for e in ends_mm) for m in mouths]
        for k in (0, 1):
            if near[1 - k] and not near[k]:
                for reach in (SEARCH_MM, 2 * SEARCH_MM):
                    stub = _stub_at(img, exclude, roi, pose, mouths[k], reach, cls, contrast,
                                    pieces_px)
                    if stub is not _LONGER:
                        break
                if isinstance(stub, np.ndarray):
                    out.append(stub)
    return out


#: ``_stub_at``: the blob runs out of the search window.
_LONGER = "longer"


def _stub_at(img: U8Image, exclude: npt.NDArray[np.bool_], roi: tuple[int, int, int, int],
             pose: BoardPose, mouth_mm: FloatArray, reach_mm: float, cls: object,
             contrast: bool, pieces_px: list[FloatArray]) -> FloatArray | str | None:
    """Return the stub (K, 2) mm at ``mouth_mm`` within ``reach_mm`` of it, None, or
    ``_LONGER`` when the blob runs out of that window."""
    ring = mouth_mm + reach_mm * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64)
    box = pose.mm_to_px(ring)
    scale = float(np.hypot(*(box[1] - box[0]))) / (2 * reach_mm)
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
    off = np.array([x0, y0], np.float64)
    # The traced pieces, drawn TRACED_MM wide: a blob there is that piece.
    zone = np.zeros(mask.shape, np.uint8)
    for p in pieces_px:
        cv2.polylines(zone, [np.round(p - off).astype(np.int32)], False, 1,
                      max(1, round(2 * TRACED_MM * scale)))
    mask &= zone == 0
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    mouth_px = pose.mm_to_px(mouth_mm[None, :])[0] - off
    best: tuple[int, int] | None = None
    for lab in range(1, n):
        bx, by, bw, bh, area = (int(v) for v in stats[lab])
        if area < MIN_AREA_MM2 * scale * scale:
            continue
        ys, xs = np.nonzero(labels[by:by + bh, bx:bx + bw] == lab)
        d = np.hypot(xs + bx - mouth_px[0], ys + by - mouth_px[1])
        if float(d.min()) > REACH_MM * scale:
            continue
        if best is None or area > best[0]:
            best = (area, lab)
    if best is None:
        return None
    blob = labels == best[1]
    bx, by, bw, bh, _ = (int(v) for v in stats[best[1]])
    touches = _touches(blob, zone, pieces_px, off, scale)
    if isinstance(touches, str):
        return None
    if touches is None and (bx == 0 or by == 0 or bx + bw == x1 - x0 or by + bh == y1 - y0):
        return _LONGER
    rc = np.argwhere(blob)
    xy = rc[:, ::-1].astype(np.float64)
    base = xy[int(np.argmin(np.hypot(*(xy - mouth_px).T)))]
    if isinstance(touches, np.ndarray):
        # the stretch from the mouth to the traced end it meets: its path through the blob,
        # kept near the blob's middle
        dist = cv2.distanceTransform(blob.astype(np.uint8), cv2.DIST_L2, 3)
        cost = np.where(blob, 1.0 / (dist + 0.5) ** 2, np.inf)
        goal = xy[int(np.argmin(np.hypot(*(xy - touches).T)))]
        path, _ = route_through_array(  # type: ignore[no-untyped-call]  # skimage is untyped
            cost, (int(base[1]), int(base[0])), (int(goal[1]), int(goal[0])),
            fully_connected=True)
        pts = np.asarray(path, np.float64)[:, ::-1]
        step = max(1, round(scale))  # about a point per mm
        pts = np.concatenate([pts[::step], pts[-1:]]) + off
        route: FloatArray = pose.px_to_mm(pts)
        return route
    d = np.hypot(*(xy - mouth_px).T)
    tip = xy[int(np.argmax(d))]
    # The farthest pixel is on the cable's rim: its centreline ends half a width short.
    half = float(cv2.distanceTransform(blob.astype(np.uint8), cv2.DIST_L2, 3).max())
    span = float(np.hypot(*(tip - base)))
    if span <= half:
        return None
    tip = tip - (tip - base) / span * half
    stub: FloatArray = pose.px_to_mm(np.stack([base, tip]) + off)
    return stub


def _touches(blob: npt.NDArray[np.bool_], zone: npt.NDArray[np.uint8],
             pieces_px: list[FloatArray], off: FloatArray, scale: float
             ) -> FloatArray | str | None:
    """Return where the blob meets a traced piece: None (nowhere), the piece end (2,) px of
    the crop it meets (at that end only), or ``"interior"``."""
    ring = cv2.dilate(blob.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    rc = np.argwhere(ring & (zone > 0))
    if not len(rc):
        return None
    met = rc[:, ::-1].astype(np.float64)
    near = (TRACED_MM + 2.0) * scale
    end_reach = 2.0 * TRACED_MM * scale + near
    found = None
    for p in pieces_px:
        q = p - off
        if not _near(q, met, near):
            continue
        for end in (q[0], q[-1]):
            # every traced point the blob meets is within reach of this end
            hit = q[((q[:, None, :] - met[None, :, :]) ** 2).sum(axis=2).min(axis=1) <= near ** 2]
            if float(np.hypot(*(hit - end).T).max()) <= end_reach:
                if found is not None:
                    return "interior"  # two pieces: a crossing, not a dropped stretch
                found = end
                break
        else:
            return "interior"
    return found


def _near(a: FloatArray, b: FloatArray, reach: float) -> bool:
    """Return whether any of the (N, 2) points ``a`` is within ``reach`` of the (M, 2) ``b``."""
    a = a[((a >= b.min(axis=0) - reach) & (a <= b.max(axis=0) + reach)).all(axis=1)]
    return bool(len(a)) and float(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2).min()) \
        <= reach * reach
