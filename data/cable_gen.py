"""Random cable centrelines on a board: smooth, around the posts, sometimes through tunnels.

A cable is grown as a random walk with a smoothly varying curvature (an Ornstein-Uhlenbeck
process on the curvature), stepping 2 mm at a time. Where the next step would enter a
component (inflated by the cable radius and a margin) or leave the allowed region, the walk
turns away, so the cable bends around posts the way a real one rests against them. Tunnel
passes are laid first (a straight run from one entrance to the other) and the walk grows
outwards from their ends; two tunnels are joined by a Hermite curve.

All points are (x, y) mm in the board frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
import shapely

from data.board import BoardSpec, Component, shape_geometry

FloatArray = npt.NDArray[np.float64]

#: The paper's cable length range, mm.
LENGTH_RANGE_MM = (300.0, 500.0)
#: Walk step, mm.
STEP_MM = 2.0
#: Extra clearance (mm) between a cable's edge and a component, on top of the cable radius.
CLEARANCE_MM = 1.5
#: How far (mm) the cable may lie outside the board, on the table.
OFF_BOARD_MM = 60.0
#: Resolution of the occupancy grid, cells per mm.
_GRID_PER_MM = 2.0
#: Heading changes (deg) the walk tries, in order, when the straight step is blocked.
_TURNS_DEG = (0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0, 45.0, -45.0)


class _FreeSpace:
    """A boolean occupancy grid of the plane: True where the cable centre may go."""

    def __init__(self, board: BoardSpec, radius_mm: float, region: shapely.Geometry) -> None:
        x0, y0, x1, y1 = region.bounds
        self.origin = np.array([x0, y0])
        s = _GRID_PER_MM
        w, h = math.ceil((x1 - x0) * s) + 1, math.ceil((y1 - y0) * s) + 1
        grid = np.zeros((h, w), np.uint8)
        _fill(grid, shapely.buffer(region, -radius_mm), self.origin, 1)
        for comp in board.components:
            _fill(grid, shapely.buffer(shape_geometry(comp.shape), radius_mm + CLEARANCE_MM),
                  self.origin, 0)
        self.grid = grid.astype(bool)

    def free(self, p: FloatArray) -> bool:
        """Return whether the (2,) point p (mm) is free."""
        c = np.rint((p - self.origin) * _GRID_PER_MM).astype(int)
        h, w = self.grid.shape
        return bool(0 <= c[0] < w and 0 <= c[1] < h and self.grid[c[1], c[0]])

    def all_free(self, pts: FloatArray) -> bool:
        """Return whether every point of the (N, 2) array (mm) is free."""
        c = np.rint((pts - self.origin) * _GRID_PER_MM).astype(int)
        h, w = self.grid.shape
        inside = (c[:, 0] >= 0) & (c[:, 0] < w) & (c[:, 1] >= 0) & (c[:, 1] < h)
        if not inside.all():
            return False
        return bool(self.grid[c[:, 1], c[:, 0]].all())

    def random_free_point(self, rng: np.random.Generator,
                          within: shapely.Geometry | None = None) -> FloatArray | None:
        """Return a random free point (mm), inside ``within`` when given; None if none."""
        ys, xs = np.nonzero(self.grid)
        if len(xs) == 0:
            return None
        for _ in range(50):
            k = int(rng.integers(len(xs)))
            p = self.origin + np.array([xs[k], ys[k]], dtype=np.float64) / _GRID_PER_MM
            if within is None or shapely.contains_xy(within, p[0], p[1]):
                return p
        return None


def _fill(grid: npt.NDArray[np.uint8], geom: shapely.Geometry, origin: FloatArray,
          value: int) -> None:
    polys = getattr(geom, "geoms", [geom])
    for poly in polys:
        if poly.is_empty:
            continue
        rings = [poly.exterior, *poly.interiors]
        pts = [np.rint((np.asarray(r.coords) - origin) * _GRID_PER_MM * 16).astype(np.int32)
               for r in rings]
        # Interiors are filled with the opposite value: fill the exterior, then the holes.
        cv2.fillPoly(grid, pts[:1], value, lineType=cv2.LINE_8, shift=4)
        if len(pts) > 1:
            cv2.fillPoly(grid, pts[1:], 1 - value, lineType=cv2.LINE_8, shift=4)


@dataclass(frozen=True)
class _WalkParams:
    """Curvature process: correlation per step, stationary std (1/mm), loop chance."""

    rho: float
    sigma: float
    loop_prob: float


def _grow(space: _FreeSpace, start: FloatArray, heading: float, length: float,
          rng: np.random.Generator, params: _WalkParams) -> FloatArray | None:
    """Grow a walk of ``length`` mm from ``start``; return (N, 2) mm or None when stuck."""
    n = max(1, math.ceil(length / STEP_MM))
    step = length / n
    pts = np.empty((n + 1, 2))
    pts[0] = start
    theta, kappa = heading, 0.0
    noise = params.sigma * math.sqrt(1 - params.rho**2)
    loop_at, loop_len = -1, 0
    if rng.random() < params.loop_prob:
        loop_len = int(2 * math.pi * rng.uniform(12.0, 25.0) / step)
        if n > loop_len + 5:
            loop_at = int(rng.integers(2, n - loop_len))
    loop_kappa = (1 if rng.random() < 0.5 else -1) * 2 * math.pi / max(1, loop_len) / step
    for i in range(n):
        if loop_at <= i < loop_at + loop_len:
            kappa = loop_kappa
        else:
            kappa = params.rho * kappa + noise * rng.normal()
        theta += kappa * step
        for turn in _TURNS_DEG:
            th = theta + math.radians(turn)
            p = pts[i] + step * np.array([math.cos(th), math.sin(th)])
            if space.free(p):
                theta = th
                break
        else:
            return None
        pts[i + 1] = p
    return pts


def _passage(comp: Component, space: _FreeSpace, rng: np.random.Generator,
             radius_mm: float) -> FloatArray | None:
    """Return the straight run through a tunnel, (N, 2) mm, from outside one end to the other.

    The run contains both entrance points exactly and reaches out of the inflated component
    on both sides; its direction (which entrance first) is random. None when an end of the
    run is not free (another component or the region border is too close).
    """
    assert comp.tunnel is not None
    a, b = (np.asarray(e, dtype=np.float64) for e in comp.tunnel.entrances)
    if rng.random() < 0.5:
        a, b = b, a
    u = (b - a) / np.linalg.norm(b - a)
    inflated = shapely.buffer(shape_geometry(comp.shape), radius_mm + CLEARANCE_MM + 0.5)
    stub = 0.5
    while shapely.contains_xy(inflated, *(a - u * stub)) or \
            shapely.contains_xy(inflated, *(b + u * stub)):
        stub += 0.5
    start, end = a - u * stub, b + u * stub
    if not (space.free(start) and space.free(end)):
        return None
    parts = []
    for p, q in ((start, a), (a, b), (b, end)):
        k = max(1, math.ceil(float(np.linalg.norm(q - p)) / STEP_MM))
        parts.append(p + np.linspace(0.0, 1.0, k + 1)[:-1, None] * (q - p))
    return np.concatenate([*parts, end[None]])


def _hermite(p: FloatArray, tp: FloatArray, q: FloatArray, tq: FloatArray) -> FloatArray:
    """Return a cubic Hermite curve from p (tangent tp) to q (tangent tq), ~STEP_MM apart."""
    t = np.linspace(0.0, 1.0, 200)[:, None]
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    dense = h00 * p + h10 * tp + h01 * q + h11 * tq
    return resample(dense, STEP_MM)


def resample(path: FloatArray, step: float) -> FloatArray:
    """Return the (N, 2) polyline resampled at even arc length ``step``, ends kept."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(1, math.ceil(cum[-1] / step))
    s = np.linspace(0.0, cum[-1], n + 1)
    out: FloatArray = np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])], 1)
    return out


def path_length(path: FloatArray) -> float:
    """Return the length (mm) of the (N, 2) polyline."""
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def _heading(p: FloatArray, q: FloatArray) -> float:
    return math.atan2(float(q[1] - p[1]), float(q[0] - p[0]))


def _middle(board: BoardSpec, space: _FreeSpace, rng: np.random.Generator, radius_mm: float,
            n_tunnels: int, budget: float) -> FloatArray | None:
    """Return the tunnel part of a cable (passes and their joins), or None if it fails."""
    comps = list(board.tunnels)
    if n_tunnels == 0 or not comps:
        return None
    order = rng.permutation(len(comps))[:n_tunnels]
    runs = [_passage(comps[int(k)], space, rng, radius_mm) for k in order]
    if any(r is None for r in runs):
        return None
    path: FloatArray = runs[0]  # type: ignore[assignment]
    for run in runs[1:]:
        assert run is not None
        p, q = path[-1], run[0]
        tp = (path[-1] - path[-2]) / np.linalg.norm(path[-1] - path[-2])
        tq = (run[1] - run[0]) / np.linalg.norm(run[1] - run[0])
        dist = float(np.linalg.norm(q - p))
        for _ in range(12):
            join = _hermite(p, tp * dist * rng.uniform(0.5, 2.0), q,
                            tq * dist * rng.uniform(0.5, 2.0))
            if space.all_free(join) and _clear_of_components(join, board, radius_mm):
                break
        else:
            return None
        path = np.concatenate([path, join[1:-1], run])
    return path if path_length(path) <= budget else None


def _clear_of_components(path: FloatArray, board: BoardSpec, radius_mm: float) -> bool:
    line = shapely.LineString(path)
    geoms = [shape_geometry(c.shape) for c in board.components]
    return bool(np.all(shapely.distance(line, geoms) >= radius_mm))


def random_cable(board: BoardSpec, rng: np.random.Generator, length_mm: float | None = None,
                 *, width_mm: float = 6.0, region: shapely.Geometry | None = None,
                 tunnels: int | None = None, loop_prob: float = 0.35) -> FloatArray:
    """Return a random cable centreline, (N, 2) float64, board frame, mm, ~2 mm apart.

    The cable stays clear (by its radius ``width_mm / 2``) of every component except where
    it runs straight through a tunnel, lies inside ``region`` (default: the board plus
    ``OFF_BOARD_MM`` of table around it), and so may hang off the board.

    Args:
        length_mm: the cable length; default uniform in ``LENGTH_RANGE_MM``.
        tunnels: how many tunnels to pass (0-2, capped by the board's); default random.
        loop_prob: chance of a tight loop, which makes the cable cross itself.

    Raises:
        RuntimeError: when no cable fits after many attempts (a tiny region or a full board).
    """
    length = float(length_mm) if length_mm is not None else rng.uniform(*LENGTH_RANGE_MM)
    radius = width_mm / 2
    board_box = shapely.box(0.0, 0.0, board.width_mm, board.height_mm)
    if region is None:
        region = shapely.buffer(board_box, OFF_BOARD_MM, join_style="mitre")
    space = _FreeSpace(board, radius, region)
    n_avail = len(board.tunnels)
    want = tunnels if tunnels is not None else int(rng.choice([0, 1, 1, 2]))
    want = min(max(want, 0), n_avail, 2)
    params = _WalkParams(rho=0.96, sigma=rng.uniform(0.008, 0.03), loop_prob=loop_prob)
    for attempt in range(200):
        n_t = want if attempt < 120 else max(0, want - 1 - (attempt - 120) // 40)
        middle = _middle(board, space, rng, radius, n_t, length - 20.0)
        if middle is None:
            if n_t > 0:
                continue
            start = space.random_free_point(rng, within=board_box)
            if start is None:
                break
            heading = rng.uniform(-math.pi, math.pi)
            middle = np.stack([start, start + 1e-3 * np.array([math.cos(heading),
                                                                math.sin(heading)])])
        rest = length - path_length(middle)
        split = rng.uniform(0.1, 0.9)
        head = _grow(space, middle[0], _heading(middle[1], middle[0]), rest * split, rng, params)
        if head is None:
            continue
        tail = _grow(space, middle[-1], _heading(middle[-2], middle[-1]), rest * (1 - split),
                     rng, params)
        if tail is None:
            continue
        path = np.concatenate([head[::-1][:-1], middle, tail[1:]])
        if not _valid(path, board, radius):
            continue
        return path
    raise RuntimeError(f"no cable of {length:.0f} mm fits on board {board.name!r}")


def _valid(path: FloatArray, board: BoardSpec, radius: float) -> bool:
    """Check exactly: clear of non-tunnel components; tunnels only crossed along their run."""
    line = shapely.LineString(path)
    for comp in board.components:
        geom = shape_geometry(comp.shape)
        if comp.tunnel is None:
            if shapely.distance(line, geom) < radius:
                return False
        else:
            # Inside the tunnel's inflated outline the cable must be on the entrance line.
            a, b = (np.asarray(e) for e in comp.tunnel.entrances)
            axis = shapely.LineString([a - 50 * (b - a), b + 50 * (b - a)])
            inside = shapely.intersection(line, shapely.buffer(geom, radius))
            if inside.is_empty:
                continue
            off_axis = shapely.distance(axis, shapely.points(shapely.get_coordinates(inside)))
            if float(np.max(off_axis)) > 1e-6:
                return False
    return True


def count_crossings(path: FloatArray) -> int:
    """Return how many times the (N, 2) polyline crosses itself (non-adjacent segments)."""
    p, q = path[:-1], path[1:]
    n = len(p)
    if n < 3:
        return 0
    d = q - p
    # Segment i and j intersect when each one's ends lie on opposite sides of the other.
    def cross(a: FloatArray, b: FloatArray) -> FloatArray:
        out: FloatArray = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
        return out
    i, j = np.triu_indices(n, k=2)
    s1 = cross(d[i], p[j] - p[i]) * cross(d[i], q[j] - p[i])
    s2 = cross(d[j], p[i] - p[j]) * cross(d[j], q[i] - p[j])
    return int(np.count_nonzero((s1 < 0) & (s2 < 0)))


def tunnels_passed(board: BoardSpec, path: FloatArray) -> tuple[str, ...]:
    """Return the ids of the tunnel components the (N, 2) mm polyline runs through."""
    line = shapely.LineString(path)
    return tuple(c.id for c in board.tunnels
                 if shapely.intersects(line, shapely.buffer(shape_geometry(c.shape), -0.5)))
