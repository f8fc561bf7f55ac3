"""The spatial representation graph G_s of a board (paper, section III).

Vertices: the convex regions 0..n-1 of ``routing.decompose``, ``OUTSIDE`` (-1), and one
vertex per tunnel entrance numbered n, n+1, ... in component order (entrance 0, then 1).
Edges: regions sharing a side of positive length; regions with a side on the board border
and -1; the two entrances of a tunnel; each entrance and the region it lies in (or -1).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt
import shapely

from data.board import XY, BoardSpec, Component
from data.types import OUTSIDE, Region, RegionGraph, TunnelVertex
from routing.decompose import Decomposition, decompose

FloatArray = npt.NDArray[np.float64]

#: How far (mm) an entrance is moved out of its component before it is located.
ENTRANCE_NUDGE_MM = 1.0


def _inside_convex(poly: FloatArray, xy: FloatArray) -> FloatArray:
    """Return, per point, the smallest signed distance to the sides of a ccw convex polygon.

    ``xy`` is (M, 2) float64 mm; the result is (M,) float64 mm, >= 0 inside.
    """
    a = poly
    d = np.roll(poly, -1, axis=0) - a
    n = np.hypot(d[:, 0], d[:, 1])
    side = (d[None, :, 0] * (xy[:, None, 1] - a[None, :, 1])
            - d[None, :, 1] * (xy[:, None, 0] - a[None, :, 0])) / n[None, :]
    out: FloatArray = side.min(axis=1)
    return out


def locate_in(dec: Decomposition, xy: XY) -> int:
    """Return the region containing ``xy`` (mm): -1 off the board, nearest in a tunnel."""
    x, y = xy
    if not (0.0 <= x <= dec.board.width_mm and 0.0 <= y <= dec.board.height_mm):
        return OUTSIDE
    p = np.array([[x, y]], dtype=np.float64)
    for rid, poly in enumerate(dec.polygons):
        if float(_inside_convex(poly, p)[0]) >= 0.0:
            return rid
    # In a tunnel (or a rounding gap between regions): the nearest region.
    dists = shapely.distance(shapely.polygons(list(dec.polygons)), shapely.Point(x, y))
    return int(np.argmin(dists))


def entrance_probe(comp: Component, k: int) -> XY:
    """Return entrance ``k`` of a tunnel moved ``ENTRANCE_NUDGE_MM`` out of its outline.

    The point goes along the ray from the component centre through the entrance, to just
    beyond where that ray leaves the (convex) outline, or stays at the entrance when that is
    farther out already.
    """
    assert comp.tunnel is not None
    ex, ey = comp.tunnel.entrances[k]
    cx, cy = comp.shape.center
    dx, dy = ex - cx, ey - cy
    norm = math.hypot(dx, dy)
    if norm == 0.0:
        dx, dy, norm = 1.0, 0.0, 1.0
    ux, uy = dx / norm, dy / norm
    outline = shapely.Polygon(comp.outline())
    reach = 2.0 * max(norm, shapely.length(outline))
    ray = shapely.LineString([(cx, cy), (cx + reach * ux, cy + reach * uy)])
    exit_d = float(shapely.length(shapely.intersection(ray, outline)))
    t = max(exit_d + ENTRANCE_NUDGE_MM, norm)
    return (cx + t * ux, cy + t * uy)


@functools.lru_cache(maxsize=64)
def build_graph(board: BoardSpec) -> RegionGraph:
    """Return the spatial representation graph G_s of ``board`` (cached per board)."""
    dec = decompose(board)
    n = dec.n_regions
    edges: set[tuple[int, int]] = set(dec.adjacent_pairs())
    tunnels: list[TunnelVertex] = []
    for comp in board.tunnels:
        assert comp.tunnel is not None
        base = n + len(tunnels)
        for k in (0, 1):
            region = locate_in(dec, entrance_probe(comp, k))
            vid = base + k
            tunnels.append(TunnelVertex(id=vid, component_id=comp.id, entrance=k,
                                        xy=comp.tunnel.entrances[k], region=region,
                                        twin=base + 1 - k))
            edges.add((min(vid, region), max(vid, region)))
        edges.add((base, base + 1))
    adj: dict[int, set[int]] = {v: set() for v in range(n)}
    for a, b in edges:
        for u, w in ((a, b), (b, a)):
            if u in adj:
                adj[u].add(w)
    regions = tuple(
        Region(id=rid, polygon=dec.polygons[rid],
               centroid=(float(dec.centroids[rid, 0]), float(dec.centroids[rid, 1])),
               neighbours=tuple(sorted(adj[rid])))
        for rid in range(n))
    return RegionGraph(board=board, regions=regions, tunnels=tuple(tunnels),
                       edges=tuple(sorted(edges)))
