"""Overlay images in the style of the paper's figures: regions, cable, goal and actions."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from data.types import FloatArray, FrameDetection, Move, Plan, RegionGraph

U8Image = npt.NDArray[np.uint8]

# BGR colours
_REGION = (200, 170, 60)
_CABLE = (40, 40, 230)
_GOAL = (40, 200, 40)
_ARROW = (0, 200, 255)
_FIXED = (255, 60, 200)
_REGION_ID = (120, 80, 0)
_LEGEND = (("regions", _REGION), ("cable", _CABLE), ("goal", _GOAL),
           ("action: pick -> place", _ARROW), ("held points", _FIXED))


def _px(det: FrameDetection, pts_mm: FloatArray) -> npt.NDArray[np.int32]:
    pts = det.layout.pose.mm_to_px(np.asarray(pts_mm, dtype=np.float64).reshape(-1, 2))
    return np.round(pts).astype(np.int32)


def draw_overlay(image: U8Image, det: FrameDetection, graph: RegionGraph, plan: Plan,
                 goal_mm: FloatArray | None, move: Move | None = None) -> U8Image:
    """Return a copy of the (H, W, 3) uint8 BGR frame with the board's regions and ids, the
    detected cable (red), the goal (green), and the actions as arrows from pick to place with
    their fixed points marked (magenta); with a planner ``move``, that move instead (its carry
    through its way points)."""
    out = image.copy()
    scale = max(1.0, out.shape[1] / 1280)
    thick = max(1, round(2 * scale))
    for r in graph.regions:
        poly = _px(det, r.polygon)
        cv2.polylines(out, [poly], True, _REGION, 1, cv2.LINE_AA)
        c = _px(det, np.array([r.centroid]))[0]
        org = (int(c[0]) - 7, int(c[1]) + 5)
        cv2.putText(out, str(r.id), org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale,
                    (255, 255, 255), 3, cv2.LINE_AA)
        cv2.putText(out, str(r.id), org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, _REGION_ID,
                    1, cv2.LINE_AA)
    if goal_mm is not None and len(goal_mm) > 1:
        cv2.polylines(out, [_px(det, goal_mm)], False, _GOAL, thick, cv2.LINE_AA)
    cable = np.round(det.cable.points_px).astype(np.int32)
    cv2.polylines(out, [cable], False, _CABLE, thick, cv2.LINE_AA)
    if move is not None:
        pts = _px(det, np.array([move.pick_mm, *move.via_mm, move.place_mm]))
        cv2.polylines(out, [pts[:-1]], False, _ARROW, thick + 1, cv2.LINE_AA)
        cv2.arrowedLine(out, tuple(map(int, pts[-2])), tuple(map(int, pts[-1])), _ARROW,
                        thick + 1, cv2.LINE_AA, tipLength=0.15)
    for a in plan.actions if move is None else ():
        p, q = _px(det, np.array([a.pick_mm, a.place_mm]))
        cv2.arrowedLine(out, tuple(map(int, p)), tuple(map(int, q)), _ARROW, thick + 1,
                        cv2.LINE_AA, tipLength=0.15)
        cv2.putText(out, str(a.step + 1), (int(p[0]) + 5, int(p[1]) - 5),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, _ARROW, thick, cv2.LINE_AA)
        for f in (a.fixed_before_mm, a.fixed_after_mm):
            if f is not None:
                c = _px(det, np.array([f]))[0]
                cv2.circle(out, (int(c[0]), int(c[1])), 4 * thick, _FIXED, thick, cv2.LINE_AA)
    text = f"cost {plan.cost:g}, " + (f"{len(plan.actions)} actions" if move is None else
                                      f"next move: {move.label}") + \
        (" (done)" if plan.done else "")
    _label(out, text, (10, int(24 * scale)), 0.7 * scale, (20, 20, 20), thick)
    for k, (name, colour) in enumerate(_LEGEND):
        y = int((48 + 20 * k) * scale)
        cv2.line(out, (10, y - 5), (34, y - 5), colour, thick + 1, cv2.LINE_AA)
        _label(out, name, (40, y), 0.5 * scale, (20, 20, 20), 1)
    return out


def _label(img: U8Image, text: str, org: tuple[int, int], size: float,
           colour: tuple[int, int, int], thick: int) -> None:
    """Draw dark text on a light halo, readable on any background."""
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, size, (255, 255, 255), thick + 3,
                cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, size, colour, thick, cv2.LINE_AA)
