"""Convex decomposition of a board: the board rectangle minus the component outlines.

Method: a constrained Delaunay triangulation of the free space (shapely/GEOS, holes
handled), then Hertel-Mehlhorn merging: a diagonal is removed whenever the union of the two
regions on its sides stays convex. Several merge orders are tried (longest diagonal first,
shortest first, four sweeps, from the centre and from the border) and the one giving the
fewest regions is kept. Components are holes, so each component's outline vertices are
corners of the regions around it.

Regions are numbered 0..n-1 by their centroid (y, then x, rounded to ``ROUND_DECIMALS``), so
the same board gives the same ids whatever the order of its components.

Faces of the subdivision, as used in ``Decomposition.edge_faces``: a region id ``>= 0``,
``OUTSIDE`` (-1) beyond the board border, or ``hole_face(k)`` (``-2 - k``) for the outline of
``board.components[k]``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from data.board import BoardSpec
from data.types import OUTSIDE

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Decimals (mm) coordinates are rounded to before they are compared or sorted.
ROUND_DECIMALS = 6
_Order = Callable[[tuple[int, int]], tuple[float, ...]]  # sort key of a diagonal

#: Relative tolerance of the convexity test (cross product over the product of lengths).
CONVEX_TOL = 1e-9


def hole_face(k: int) -> int:
    """Return the face label of ``board.components[k]``'s outline (``-2 - k``)."""
    return -2 - k


def hole_index(face: int) -> int:
    """Return the component index of a hole face label (inverse of ``hole_face``)."""
    return -2 - face


@dataclass(frozen=True, eq=False)
class Decomposition:
    """A board's convex decomposition and its subdivision edges.

    Attributes:
        board: the board decomposed.
        polygons: per region id, (N, 2) float64, board frame, mm, (x, y), counter-clockwise,
            not closed, starting at the lowest (y, then x) vertex.
        centroids: (n, 2) float64 region centroids, mm.
        edges_mm: (E, 2, 2) float64 the unique edges of the subdivision, ``[e, 0]`` the start
            and ``[e, 1]`` the end point (x, y) mm.
        edge_faces: (E, 2) int64 the faces left and right of each edge when walking from its
            start to its end: region id, ``OUTSIDE`` or ``hole_face(k)``.
        holes: per component (board order), its outline, (N, 2) float64 mm, counter-clockwise.
    """

    board: BoardSpec
    polygons: tuple[FloatArray, ...]
    centroids: FloatArray
    edges_mm: FloatArray
    edge_faces: IntArray
    holes: tuple[FloatArray, ...]

    @property
    def n_regions(self) -> int:
        """Return the number of regions."""
        return len(self.polygons)

    def adjacent_pairs(self) -> list[tuple[int, int]]:
        """Return the sorted unique (a, b), a < b, of faces sharing an edge (holes excluded)."""
        pairs = {(min(int(a), int(b)), max(int(a), int(b)))
                 for a, b in self.edge_faces.tolist() if a >= OUTSIDE and b >= OUTSIDE}
        return sorted(pairs)


# --- geometry helpers ----------------------------------------------------------------------


def _free_space(board: BoardSpec) -> shapely.Geometry:
    """Return the board rectangle minus the component outlines, normalised (canonical)."""
    box = shapely.box(0.0, 0.0, board.width_mm, board.height_mm)
    holes = [c.outline() for c in board.components]
    poly = shapely.Polygon(shapely.get_coordinates(box.exterior), holes)
    if not shapely.is_valid(poly):
        # A component touching the border (or another one): let GEOS build the valid shape.
        poly = shapely.difference(box, shapely.union_all([shapely.Polygon(h) for h in holes]))
    # normalize() fixes ring orientation, start points and hole order: the triangulation,
    # and so the region ids, do not depend on the order of the components in the file.
    return shapely.normalize(poly)


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _convex_at(p: tuple[float, float], q: tuple[float, float], r: tuple[float, float]) -> bool:
    """Return whether the turn p -> q -> r is left or straight (within ``CONVEX_TOL``)."""
    c = (q[0] - p[0]) * (r[1] - q[1]) - (q[1] - p[1]) * (r[0] - q[0])
    scale = math.hypot(q[0] - p[0], q[1] - p[1]) * math.hypot(r[0] - q[0], r[1] - q[1])
    return c >= -CONVEX_TOL * scale


def _triangulate(free: shapely.Geometry) -> tuple[list[tuple[float, float]], list[list[int]]]:
    """Return the vertices and the ccw index triangles of the free space's CDT."""
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(free))
    coords = shapely.get_coordinates(shapely.get_exterior_ring(tris)).reshape(len(tris), 4, 2)
    index: dict[tuple[float, float], int] = {}
    verts: list[tuple[float, float]] = []
    out: list[list[int]] = []
    for tri in coords[:, :3].tolist():
        ids = []
        for x, y in tri:
            key = (round(x, ROUND_DECIMALS), round(y, ROUND_DECIMALS))
            if key not in index:
                index[key] = len(verts)
                verts.append((x, y))
            ids.append(index[key])
        a, b, c = (verts[i] for i in ids)
        if _cross(a, b, c) < 0:
            ids.reverse()
        out.append(ids)
    return verts, out


# --- Hertel-Mehlhorn merging ---------------------------------------------------------------


def _merge(verts: list[tuple[float, float]], tris: list[list[int]],
           order: _Order) -> list[list[int]]:
    """Return convex regions (ccw vertex-index lists) merged greedily in ``order``."""
    owner: dict[tuple[int, int], int] = {}  # directed edge -> triangle index
    for t, (a, b, c) in enumerate(tris):
        owner[(a, b)] = t
        owner[(b, c)] = t
        owner[(c, a)] = t
    diagonals = sorted(((u, v) for (u, v) in owner if u < v and (v, u) in owner), key=order)
    parent = list(range(len(tris)))

    def find(t: int) -> int:
        while parent[t] != t:
            parent[t] = parent[parent[t]]
            t = parent[t]
        return t

    polys: dict[int, list[int]] = {t: list(tri) for t, tri in enumerate(tris)}
    for u, v in diagonals:
        ra, rb = find(owner[(u, v)]), find(owner[(v, u)])
        if ra == rb:
            continue
        pa, pb = polys[ra], polys[rb]
        ia, ib = pa.index(v), pb.index(u)
        a_rot = pa[ia:] + pa[:ia]  # v ... u  (region A holds u -> v)
        b_rot = pb[ib:] + pb[:ib]  # u ... v
        if a_rot[-1] != u or b_rot[-1] != v:
            continue  # not a single shared side
        merged = a_rot + b_rot[1:-1]
        if not (_convex_at(verts[a_rot[-2]], verts[u], verts[b_rot[1]])
                and _convex_at(verts[b_rot[-2]], verts[v], verts[a_rot[1]])):
            continue
        parent[rb] = ra
        polys[ra] = merged
        del polys[rb]
    return list(polys.values())


def _orders(verts: list[tuple[float, float]]) -> list[_Order]:
    """Return the merge orders tried: by length, by position (four sweeps), from the centre."""
    xs = [x for x, _ in verts]
    ys = [y for _, y in verts]
    cx, cy = 0.5 * (min(xs) + max(xs)), 0.5 * (min(ys) + max(ys))

    @functools.cache
    def key(e: tuple[int, int]) -> tuple[float, ...]:
        (x0, y0), (x1, y1) = verts[e[0]], verts[e[1]]
        mx, my = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        r = ROUND_DECIMALS
        (ax, ay), (bx, by) = sorted((verts[e[0]], verts[e[1]]))
        return (round(math.hypot(x1 - x0, y1 - y0), r), round(mx, r), round(my, r),
                round(math.hypot(mx - cx, my - cy), r), ax, ay, bx, by)

    # Each key: (primary, then the midpoint and end points, so ties are deterministic).
    return [
        lambda e: (-key(e)[0], *key(e)[1:]),  # longest diagonal first
        lambda e: key(e),  # shortest first
        lambda e: key(e)[1:],  # left to right
        lambda e: (-key(e)[1], *key(e)[2:]),  # right to left
        lambda e: (key(e)[2], key(e)[1], *key(e)[3:]),  # bottom to top
        lambda e: (-key(e)[2], key(e)[1], *key(e)[3:]),  # top to bottom
        lambda e: (key(e)[3], *key(e)[1:3], *key(e)[4:]),  # centre outwards
        lambda e: (-key(e)[3], *key(e)[1:3], *key(e)[4:]),  # border inwards
    ]


# --- assembly ------------------------------------------------------------------------------


def _canonical(poly: FloatArray) -> FloatArray:
    """Rotate a ccw polygon to start at its lowest (y, then x) vertex."""
    r = np.round(poly, ROUND_DECIMALS)
    start = min(range(len(poly)), key=lambda i: (r[i, 1], r[i, 0]))
    out: FloatArray = np.roll(poly, -start, axis=0)
    return out


def _centroid(poly: FloatArray) -> tuple[float, float]:
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    w = x * yn - xn * y
    a = 3.0 * float(w.sum())
    return float(((x + xn) * w).sum() / a), float(((y + yn) * w).sum() / a)


def _boundary_face(board: BoardSpec, holes: tuple[FloatArray, ...],
                   hole_of: dict[tuple[float, float], int], a: FloatArray, b: FloatArray) -> int:
    """Return the face beyond a boundary edge a-b: OUTSIDE on the border, else its hole."""
    ka, kb = (hole_of.get((round(float(p[0]), ROUND_DECIMALS), round(float(p[1]), ROUND_DECIMALS)))
              for p in (a, b))
    if ka is not None and ka == kb:
        return hole_face(ka)
    tol = 10.0 ** -(ROUND_DECIMALS - 2)
    m = 0.5 * (a + b)
    w, h = board.width_mm, board.height_mm
    if min(abs(m[0]), abs(m[0] - w), abs(m[1]), abs(m[1] - h)) <= tol:
        return OUTSIDE
    # An edge GEOS made where a component touches the border or another component.
    dists = shapely.distance(shapely.linearrings(list(holes)), shapely.Point(m))
    return hole_face(int(np.argmin(dists)))


def _edges(board: BoardSpec, verts: FloatArray, regions: list[list[int]],
           holes: tuple[FloatArray, ...]) -> tuple[FloatArray, IntArray]:
    directed: dict[tuple[int, int], int] = {}
    for rid, poly in enumerate(regions):
        for k, u in enumerate(poly):
            directed[(u, poly[(k + 1) % len(poly)])] = rid
    hole_of = {(round(float(x), ROUND_DECIMALS), round(float(y), ROUND_DECIMALS)): k
               for k, hl in enumerate(holes) for x, y in hl.tolist()}
    seg: list[tuple[int, int]] = []
    faces: list[tuple[int, int]] = []
    for (u, v), left in sorted(directed.items()):
        right = directed.get((v, u))
        if right is not None:
            if u < v:
                seg.append((u, v))
                faces.append((left, right))
        else:
            seg.append((u, v))
            faces.append((left, _boundary_face(board, holes, hole_of, verts[u], verts[v])))
    idx = np.asarray(seg, dtype=np.int64).reshape(-1, 2)
    return verts[idx], np.asarray(faces, dtype=np.int64).reshape(-1, 2)


@functools.lru_cache(maxsize=64)
def decompose(board: BoardSpec) -> Decomposition:
    """Return the convex decomposition of ``board`` (cached per board)."""
    verts_l, tris = _triangulate(_free_space(board))
    best: list[list[int]] | None = None
    for order in _orders(verts_l):
        regions = _merge(verts_l, tris, order)
        if best is None or len(regions) < len(best):
            best = regions
    assert best is not None
    verts = np.asarray(verts_l, dtype=np.float64)
    polys = [verts[r] for r in best]
    cents = [_centroid(p) for p in polys]
    order_ids = sorted(range(len(polys)), key=lambda i: (round(cents[i][1], ROUND_DECIMALS),
                                                        round(cents[i][0], ROUND_DECIMALS)))
    regions = [best[i] for i in order_ids]
    holes = tuple(c.outline() for c in board.components)
    edges_mm, edge_faces = _edges(board, verts, regions, holes)
    return Decomposition(
        board=board,
        polygons=tuple(_canonical(verts[r]) for r in regions),
        centroids=np.asarray([cents[i] for i in order_ids], dtype=np.float64).reshape(-1, 2),
        edges_mm=edges_mm,
        edge_faces=edge_faces,
        holes=holes,
    )
