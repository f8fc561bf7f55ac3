"""``batch board show``: print a board's convex regions and graph G_s, optionally draw them."""

from __future__ import annotations

import argparse
import colorsys
import json
import math
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from batch.sinks import write_atomic
from data.board import load_board
from data.errors import InputError
from data.types import RegionGraph
from routing.graph import build_graph

#: Blank border around the board in the drawing, pixels.
MARGIN_PX = 20


def register(sub: Any) -> None:
    """Add the ``board`` subcommand and its ``show`` action."""
    p = sub.add_parser("board", help="inspect a board's decomposition and graph",
                       description="Inspect a board's convex regions and spatial graph G_s.")
    actions = p.add_subparsers(dest="board_command", required=True, metavar="ACTION")
    show = actions.add_parser("show", help="print the regions, tunnel vertices and edges")
    show.add_argument("board", metavar="NAME_OR_FILE", help="built-in board name or board file")
    show.add_argument("--json", action="store_true", help="print one JSON object")
    show.add_argument("--png", metavar="FILE", help="draw the board and its regions to FILE")
    show.add_argument("--px-per-mm", type=float, default=2.0,
                      help="drawing scale, pixels per mm (default 2)")
    show.set_defaults(func=run_show)


def graph_to_dict(graph: RegionGraph) -> dict[str, Any]:
    """Return the graph as a JSON-ready object (coordinates in board mm)."""
    board = graph.board
    return {
        "board": board.name,
        "width_mm": board.width_mm,
        "height_mm": board.height_mm,
        "n_regions": graph.n_regions,
        "regions": [{"id": r.id, "centroid_mm": [round(c, 3) for c in r.centroid],
                     "polygon_mm": np.round(r.polygon, 3).tolist(),
                     "neighbours": list(r.neighbours)} for r in graph.regions],
        "tunnels": [{"id": t.id, "component_id": t.component_id, "entrance": t.entrance,
                     "xy_mm": list(t.xy), "region": t.region, "twin": t.twin}
                    for t in graph.tunnels],
        "edges": [list(e) for e in graph.edges],
    }


def _text(graph: RegionGraph) -> str:
    board = graph.board
    lines = [f"board {board.name}: {board.width_mm:g} x {board.height_mm:g} mm, "
             f"{len(board.components)} components, {graph.n_regions} regions, "
             f"{len(graph.tunnels)} tunnel vertices, {len(graph.edges)} edges",
             "regions (id, centroid mm, neighbours):"]
    lines += [f"  {r.id:3d}  ({r.centroid[0]:7.2f}, {r.centroid[1]:7.2f})  "
              f"{' '.join(map(str, r.neighbours))}" for r in graph.regions]
    lines.append("tunnel vertices (id, component, entrance, xy mm, region, twin):")
    lines += [f"  {t.id:3d}  {t.component_id} {t.entrance}  ({t.xy[0]:.2f}, {t.xy[1]:.2f})  "
              f"region {t.region}  twin {t.twin}" for t in graph.tunnels]
    lines.append("edges: " + " ".join(f"{a}-{b}" for a, b in graph.edges))
    return "\n".join(lines)


def image_size(graph: RegionGraph, px_per_mm: float) -> tuple[int, int]:
    """Return the drawing's (width, height) in pixels."""
    b = graph.board
    return (round(b.width_mm * px_per_mm) + 2 * MARGIN_PX,
            round(b.height_mm * px_per_mm) + 2 * MARGIN_PX)


def render(graph: RegionGraph, px_per_mm: float = 2.0) -> npt.NDArray[np.uint8]:
    """Draw the board, its components and regions with their ids: (H, W, 3) uint8 BGR."""
    w, h = image_size(graph, px_per_mm)
    img = np.full((h, w, 3), 255, dtype=np.uint8)
    height = graph.board.height_mm

    def px(xy: npt.NDArray[np.float64]) -> npt.NDArray[np.int32]:
        x = MARGIN_PX + xy[..., 0] * px_per_mm
        y = MARGIN_PX + (height - xy[..., 1]) * px_per_mm  # board y is up, image rows down
        return np.round(np.stack([x, y], axis=-1)).astype(np.int32)

    for r in graph.regions:
        hue = (r.id * 0.618034) % 1.0  # golden-ratio hues: neighbours look different
        red, green, blue = colorsys.hsv_to_rgb(hue, 0.25, 1.0)
        colour = (int(blue * 255), int(green * 255), int(red * 255))
        cv2.fillPoly(img, [px(r.polygon)], colour, lineType=cv2.LINE_AA)
    for r in graph.regions:
        cv2.polylines(img, [px(r.polygon)], True, (150, 150, 150), 1, cv2.LINE_AA)
    for comp in graph.board.components:
        cv2.fillPoly(img, [px(comp.outline())], (70, 70, 70), lineType=cv2.LINE_AA)
    corners = px(np.array([[0.0, 0.0], [graph.board.width_mm, graph.board.height_mm]]))
    cv2.rectangle(img, tuple(corners[0].tolist()), tuple(corners[1].tolist()), (0, 0, 0), 2)
    font_scale = max(0.3, min(0.6, px_per_mm * 0.2))
    for t in graph.tunnels:
        centre = px(np.asarray(t.xy))
        cv2.circle(img, tuple(centre.tolist()), max(2, math.ceil(px_per_mm * 1.5)),
                   (0, 0, 220), -1, cv2.LINE_AA)
        cv2.putText(img, str(t.id), tuple((centre + np.array([4, -4])).tolist()),
                    cv2.FONT_HERSHEY_SIMPLEX, font_scale, (0, 0, 220), 1, cv2.LINE_AA)
    for r in graph.regions:
        label = str(r.id)
        (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, font_scale, 1)
        c = px(np.asarray(r.centroid))
        org = (int(c[0]) - tw // 2, int(c[1]) + th // 2)
        cv2.putText(img, label, org, cv2.FONT_HERSHEY_SIMPLEX, font_scale, (0, 0, 0), 1,
                    cv2.LINE_AA)
    return img


def run_show(args: argparse.Namespace) -> int:
    """Print the board's regions, tunnel vertices and edges; draw them with ``--png``."""
    if not (math.isfinite(args.px_per_mm) and 0.1 <= args.px_per_mm <= 20):
        raise InputError(f"--px-per-mm: expected a number in [0.1, 20], got {args.px_per_mm!r}")
    graph = build_graph(load_board(args.board))
    if args.png is not None:
        ok, buf = cv2.imencode(".png", render(graph, args.px_per_mm))
        if not ok:
            raise InputError(f"--png {args.png!r}: OpenCV could not encode the drawing")
        try:
            write_atomic(args.png, buf.tobytes())
        except OSError as err:
            raise InputError(f"--png {args.png!r}: cannot write the drawing: {err}") from err
    if args.json:
        print(json.dumps(graph_to_dict(graph)))
    else:
        print(_text(graph))
    return 0
