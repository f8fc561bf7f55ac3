"""Plain geometry for the cable simulator: polylines, tunnel mouths and walls, push-out.

Everything here is in the board frame, millimetres, (x, y); no physics engine is involved,
so the simulator (``data.sim``) and the curated goals (``data.sim_curated``) share it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from data.board import Component, shape_geometry

FloatArray = npt.NDArray[np.float64]

#: Half-width (mm) of a tunnel mouth when the footprint has no straight edge at the entrance.
DEFAULT_MOUTH_HALF_MM = 6.0
#: How far (mm) a crossing may lie beyond the mouth and still count as through the mouth.
MOUTH_TOLERANCE_MM = 1.5
#: The footprint is shrunk by this much (mm) before testing "inside", so a cable touching
#: a tunnel from outside is not inside it.
INSIDE_SHRINK_MM = 0.5


def polyline_length(path_mm: FloatArray) -> float:
    """Return the length (mm) of an (N, 2) polyline."""
    p = np.asarray(path_mm, dtype=np.float64)
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


def resample_polyline(path_mm: FloatArray, n_segments: int) -> FloatArray:
    """Return ``n_segments + 1`` points spaced evenly by arc length along an (N, 2) polyline.

    The result is (n_segments + 1, 2) float64, same frame and unit; its ends are the input's.
    """
    p = np.asarray(path_mm, dtype=np.float64)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    s = np.linspace(0.0, float(cum[-1]), n_segments + 1)
    out: FloatArray = np.stack([np.interp(s, cum, p[:, 0]), np.interp(s, cum, p[:, 1])], axis=1)
    return out


@dataclass(frozen=True, eq=False)
class TunnelGeometry:
    """A tunnel component as the simulator sees it.

    Attributes:
        component_id: the tunnel component.
        footprint: the true outline as a shapely polygon, mm.
        entrances: (2, 2) float64 entrance points (x, y) mm.
        mouth_half_mm: half the width of each mouth (the open part of the outline around an
            entrance).
        walls: (K, 2, 2) float64 wall segments [[x0, y0], [x1, y1]] mm: the outline less the
            two mouths; the cable cannot cross them, but may slide in and out of the mouths.
    """

    component_id: str
    footprint: shapely.Polygon
    entrances: FloatArray
    mouth_half_mm: float
    walls: FloatArray

    def through_mouth(self, xy: FloatArray) -> bool:
        """Return whether a boundary crossing at ``xy`` (x, y) mm lies in one of the mouths."""
        d = np.hypot(*(self.entrances - np.asarray(xy, dtype=np.float64)).T)
        return bool(d.min() <= self.mouth_half_mm + MOUTH_TOLERANCE_MM)


def tunnel_geometry(comp: Component) -> TunnelGeometry:
    """Return the walls and mouths of a tunnel component.

    A mouth is the outline edge nearest to the entrance (the short end of a clip or bridge);
    for round outlines, the part of the outline within ``DEFAULT_MOUTH_HALF_MM`` of it.
    """
    if comp.tunnel is None:
        raise ValueError(f"component {comp.id!r} is not a tunnel")
    poly = shape_geometry(comp.shape)
    ring = np.asarray(poly.exterior.coords, dtype=np.float64)
    ents = np.asarray(comp.tunnel.entrances, dtype=np.float64)
    edges = shapely.linestrings(np.stack([ring[:-1], ring[1:]], axis=1))
    halves = []
    for e in ents:
        k = int(np.argmin(shapely.distance(edges, shapely.Point(e))))
        edge_len = float(shapely.length(edges[k]))
        halves.append(edge_len / 2 if edge_len > 2 * DEFAULT_MOUTH_HALF_MM / 3
                      else DEFAULT_MOUTH_HALF_MM)
    half = max(halves)
    mouths = shapely.union_all([shapely.Point(e).buffer(half + 0.05) for e in ents])
    rest = shapely.difference(poly.exterior, mouths)
    walls: list[FloatArray] = []
    for line in shapely.get_parts(shapely.line_merge(rest)
                                  if rest.geom_type == "MultiLineString" else rest):
        c = np.asarray(line.coords, dtype=np.float64)
        walls.extend(np.stack([c[:-1], c[1:]], axis=1))
    return TunnelGeometry(comp.id, poly, ents, half, np.asarray(walls).reshape(-1, 2, 2))


def segment_lines(points_mm: FloatArray) -> npt.NDArray[np.object_]:
    """Return the N - 1 segments of an (N, 2) polyline as shapely LineStrings."""
    p = np.asarray(points_mm, dtype=np.float64)
    lines: npt.NDArray[np.object_] = shapely.linestrings(np.stack([p[:-1], p[1:]], axis=1))
    return lines


@dataclass(frozen=True)
class TunnelRun:
    """A maximal run of consecutive cable segments inside a tunnel footprint.

    Attributes:
        first, last: segment indices (inclusive).
        threaded: whether every crossing of the footprint outline is through a mouth, so the
            cable entered the tunnel through an entrance (an end of the cable may lie inside).
    """

    first: int
    last: int
    threaded: bool


def tunnel_runs(points_mm: FloatArray, tunnel: TunnelGeometry) -> list[TunnelRun]:
    """Return the runs of an (N, 2) cable polyline (mm) inside a tunnel footprint, in order."""
    inner = tunnel.footprint.buffer(-INSIDE_SHRINK_MM)
    segs = segment_lines(points_mm)
    inside = shapely.intersects(inner, segs)
    runs: list[TunnelRun] = []
    i, n = 0, len(inside)
    while i < n:
        if not inside[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and inside[j + 1]:
            j += 1
        cuts = shapely.intersection(segs[i:j + 1], inner.exterior)
        pts = shapely.get_coordinates(cuts)
        threaded = all(tunnel.through_mouth(p) for p in pts)
        runs.append(TunnelRun(i, j, threaded))
        i = j + 1
    return runs


def wrap_around(points_mm: FloatArray, obstacle: shapely.Polygon,
                pad_mm: float = 1.5) -> FloatArray | None:
    """Re-route a cable run that crosses an obstacle around it, the shorter way.

    Args:
        points_mm: (M, 2) float64 run vertices, mm; the first and last lie outside the
            obstacle and stay put.
        obstacle: the region the cable must leave (a component inflated by the cable radius).
        pad_mm: the detour follows the obstacle's outline grown by this much, so chords
            between vertices spread along it do not cut its corners.

    Returns:
        (K, 2) float64 route: the run up to where it enters the obstacle, the shorter arc of
        the padded outline, the run from where it leaves; None when the run does not cross
        the obstacle or its ends are inside it.
    """
    p = np.asarray(points_mm, dtype=np.float64)
    if shapely.intersects(obstacle, shapely.points(p[[0, -1]])).any():
        return None
    line = shapely.LineString(p)
    cuts = shapely.get_coordinates(shapely.intersection(line, obstacle.exterior))
    if len(cuts) < 2:
        return None
    along = shapely.line_locate_point(line, shapely.points(cuts))
    s_in, s_out = float(along.min()), float(along.max())
    ring = obstacle.buffer(pad_mm, quad_segs=8).exterior
    a_xy, b_xy = cuts[int(np.argmin(along))], cuts[int(np.argmax(along))]
    total = float(ring.length)
    sa = float(shapely.line_locate_point(ring, shapely.Point(a_xy)))
    sb = float(shapely.line_locate_point(ring, shapely.Point(b_xy)))
    fwd = (sb - sa) % total
    if fwd <= total - fwd:
        s = sa + np.linspace(0.0, fwd, 33)
    else:
        s = sa - np.linspace(0.0, total - fwd, 33)
    arc = shapely.get_coordinates(shapely.line_interpolate_point(ring, s % total))
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    route: FloatArray = np.concatenate([p[cum < s_in], arc, p[cum > s_out]])
    return route


def shortest_exit(chunk_mm: FloatArray, obstacle: shapely.Polygon, phase: float = 0.0,
                  n_dir: int = 24) -> FloatArray:
    """Return the shortest translation (2,) mm, among ``n_dir`` directions, that moves an
    (M, 2) polyline out of ``obstacle`` (bisection to 0.25 mm, plus 0.3 mm)."""
    line = shapely.LineString(chunk_mm)
    x0, y0, x1, y1 = obstacle.bounds
    reach = math.hypot(x1 - x0, y1 - y0) + 1.0
    best, best_t = np.zeros(2), math.inf
    for k in range(n_dir):
        th = phase + k * 2 * math.pi / n_dir
        d = np.array([math.cos(th), math.sin(th)])
        lo, hi = 0.0, min(reach, best_t)
        if shapely.intersects(shapely.transform(line, lambda c, v=d * hi: c + v), obstacle):
            continue
        while hi - lo > 0.25:
            mid = (lo + hi) / 2
            if shapely.intersects(shapely.transform(line, lambda c, v=d * mid: c + v),
                                  obstacle):
                lo = mid
            else:
                hi = mid
        if hi < best_t:
            best_t, best = hi, d * (hi + 0.3)
    return best
