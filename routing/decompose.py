"""Convex decomposition of a board: tunnels are holes, other components are point vertices.

Method (paper, section III: "each component is a vertex of the decomposition"):

1. A constrained Delaunay triangulation (shapely/GEOS) of the board rectangle minus the
   tunnel outlines; tunnels stay polygonal holes because the cable passes under them.
2. The centre of every other component is inserted as a Steiner vertex (the triangle
   containing it is split into 3, or the two sharing the edge it lies on into 4), in
   (y, x) order, and the Delaunay property is restored by Lawson flips of unconstrained
   edges (the board border and the tunnel outlines are never flipped).
3. Hertel-Mehlhorn merging: a diagonal is removed whenever the union of the two regions on
   its sides stays convex. At a component point the turn must be strictly convex, so every
   region has an angle below 180 degrees there and at least three regions meet: a cable
   passing either side of a component gives different sequences. Several merge orders are
   tried (longest diagonal first, shortest first, four sweeps, from the centre and from the
   border) and the one giving the fewest regions is kept.

Regions are numbered 0..n-1 by their centroid (y, then x, rounded to ``ROUND_DECIMALS``), so
the same board gives the same ids whatever the order of its components.

Faces of the subdivision, as used in ``Decomposition.edge_faces``: a region id ``>= 0``,
``OUTSIDE`` (-1) beyond the board border, or ``hole_face(k)`` (``-2 - k``) for the outline of
the tunnel ``board.components[k]``.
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
        holes: per tunnel component (board order), its outline, (N, 2) float64 mm,
            counter-clockwise.
        hole_components: per hole, the index of its component in ``board.components``.
        points: (P, 2) float64 mm, the non-tunnel component centres that are vertices of the
            decomposition, sorted by (y, x).
        point_components: per point, the index of its component in ``board.components``.
    """

    board: BoardSpec
    polygons: tuple[FloatArray, ...]
    centroids: FloatArray
    edges_mm: FloatArray
    edge_faces: IntArray
    holes: tuple[FloatArray, ...]
    hole_components: tuple[int, ...]
    points: FloatArray
    point_components: tuple[int, ...]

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
    """Return the board rectangle minus the tunnel outlines, normalised (canonical)."""
    box = shapely.box(0.0, 0.0, board.width_mm, board.height_mm)
    holes = [c.outline() for c in board.tunnels]
    if not holes:
        return shapely.normalize(box)
    poly = shapely.Polygon(shapely.get_coordinates(box.exterior), holes)
    if not shapely.is_valid(poly):
        # A tunnel touching the border (or another one): let GEOS build the valid shape.
        poly = shapely.difference(box, shapely.union_all([shapely.Polygon(h) for h in holes]))
    # normalize() fixes ring orientation, start points and hole order: the triangulation,
    # and so the region ids, do not depend on the order of the components in the file.
    return shapely.normalize(poly)


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _convex_at(p: tuple[float, float], q: tuple[float, float], r: tuple[float, float],
               strict: bool = False) -> bool:
    """Return whether the turn p -> q -> r is left, or straight ahead unless ``strict``.

    The tolerance is ``CONVEX_TOL`` relative to the product of the two side lengths; a
    turn straight back (a spike) is never convex.
    """
    c = (q[0] - p[0]) * (r[1] - q[1]) - (q[1] - p[1]) * (r[0] - q[0])
    scale = math.hypot(q[0] - p[0], q[1] - p[1]) * math.hypot(r[0] - q[0], r[1] - q[1])
    if strict:
        return c > CONVEX_TOL * scale
    if c > CONVEX_TOL * scale:
        return True
    dot = (q[0] - p[0]) * (r[0] - q[0]) + (q[1] - p[1]) * (r[1] - q[1])
    return c >= -CONVEX_TOL * scale and dot > 0.0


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


# --- Steiner points and Lawson flips -------------------------------------------------------


class _Mesh:
    """A mutable ccw triangulation: triangles by id and the triangle left of each edge."""

    def __init__(self, verts: list[tuple[float, float]], tris: list[list[int]]) -> None:
        self.verts = verts
        self.tris: dict[int, tuple[int, int, int]] = {}
        self.left: dict[tuple[int, int], int] = {}  # directed edge -> triangle on its left
        self._next = 0
        for a, b, c in tris:
            self.add(a, b, c)

    def add(self, a: int, b: int, c: int) -> None:
        t = self._next
        self._next += 1
        self.tris[t] = (a, b, c)
        for e in ((a, b), (b, c), (c, a)):
            self.left[e] = t

    def remove(self, t: int) -> tuple[int, int, int]:
        a, b, c = self.tris.pop(t)
        for e in ((a, b), (b, c), (c, a)):
            del self.left[e]
        return a, b, c

    def apex(self, u: int, v: int) -> int | None:
        """Return the third vertex of the triangle left of u -> v, None on the boundary."""
        t = self.left.get((u, v))
        if t is None:
            return None
        tri = self.tris[t]
        return tri[(tri.index(u) + 2) % 3]

    def locate(self, p: tuple[float, float]) -> tuple[int, int] | None:
        """Return (triangle, side) holding ``p``, side -1 inside; None off the mesh or on a vertex.

        Side k runs from the triangle's vertex k to vertex k + 1.
        """
        tol = 10.0 ** -ROUND_DECIMALS
        for t, tri in self.tris.items():
            pts = [self.verts[i] for i in tri]
            dists = []
            for k in range(3):
                a, b = pts[k], pts[(k + 1) % 3]
                dists.append(_cross(a, b, p) / math.hypot(b[0] - a[0], b[1] - a[1]))
            if min(dists) < -tol:
                continue
            if any(math.hypot(p[0] - q[0], p[1] - q[1]) <= tol for q in pts):
                return None
            on = [k for k in range(3) if dists[k] <= tol]
            return t, (on[0] if on else -1)
        return None

    def insert(self, p: tuple[float, float]) -> int | None:
        """Insert ``p`` as a vertex and restore the Delaunay property; None if it cannot be."""
        where = self.locate(p)
        if where is None:
            return None
        t, k = where
        tri = self.tris[t]
        if k >= 0:
            a, b = tri[k], tri[(k + 1) % 3]
            d = self.apex(b, a)
            if d is None:
                return None  # on the board border or a tunnel outline: not a free vertex
        pi = len(self.verts)
        self.verts.append(p)
        stack: list[tuple[int, int]]
        if k < 0:
            a, b, c = self.remove(t)
            for x, y in ((a, b), (b, c), (c, a)):
                self.add(x, y, pi)
            stack = [(a, b), (b, c), (c, a)]
        else:
            c = tri[(k + 2) % 3]
            assert d is not None
            self.remove(t)
            self.remove(self.left[(b, a)])
            for x, y in ((b, c), (c, a), (a, d), (d, b)):
                self.add(x, y, pi)
            stack = [(b, c), (c, a), (a, d), (d, b)]
        while stack:
            x, y = stack.pop()
            d = self._flip(x, y, pi)
            if d is not None:
                stack.extend(((x, d), (d, y)))
        return pi

    def _flip(self, x: int, y: int, pi: int) -> int | None:
        """Flip x-y (triangle x, y, pi on its left) if it is not Delaunay; return the new apex.

        The edge is flipped when the apex d beyond it lies in the circumcircle of x, y, pi;
        the result is d, or None when the edge stays.
        """
        if self.apex(x, y) != pi:
            return None  # flipped away meanwhile
        d = self.apex(y, x)
        if d is None:
            return None  # a constrained edge: the board border or a tunnel outline
        vp, vx, vy, vd = (self.verts[i] for i in (pi, x, y, d))
        if not _in_circle(vx, vy, vp, vd):
            return None
        # The quadrilateral must be strictly convex for the new diagonal pi-d.
        if _cross(vp, vd, vx) >= 0.0 or _cross(vp, vd, vy) <= 0.0:
            return None
        self.remove(self.left[(x, y)])
        self.remove(self.left[(y, x)])
        self.add(x, d, pi)
        self.add(d, y, pi)
        return d


def _in_circle(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float],
               d: tuple[float, float]) -> bool:
    """Return whether ``d`` is strictly inside the circumcircle of the ccw triangle abc."""
    rows = []
    for q in (a, b, c):
        dx, dy = q[0] - d[0], q[1] - d[1]
        rows.append((dx, dy, dx * dx + dy * dy))
    (ax, ay, aw), (bx, by, bw), (cx, cy, cw) = rows
    det = ax * (by * cw - bw * cy) - ay * (bx * cw - bw * cx) + aw * (bx * cy - by * cx)
    scale = math.sqrt(aw * bw * cw * max(aw, bw, cw))
    return det > 1e-9 * scale


def _insert_points(board: BoardSpec, verts: list[tuple[float, float]], tris: list[list[int]]
                   ) -> tuple[list[list[int]], list[int], list[int]]:
    """Insert the non-tunnel component centres into the triangulation (in place on verts).

    Returns the triangles, the vertex index of each inserted point and its component index,
    both in (y, x) order of the centres. Centres off the free space's interior (outside the
    board, in a tunnel, on the border) or on an existing vertex are skipped.
    """
    mesh = _Mesh(verts, tris)
    cands = sorted(
        ((round(c.shape.center[1], ROUND_DECIMALS), round(c.shape.center[0], ROUND_DECIMALS), k)
         for k, c in enumerate(board.components) if c.tunnel is None))
    point_verts: list[int] = []
    point_comps: list[int] = []
    seen: set[tuple[float, float]] = set()
    for y, x, k in cands:
        if (x, y) in seen:
            continue
        seen.add((x, y))
        cx, cy = board.components[k].shape.center
        vi = mesh.insert((float(cx), float(cy)))
        if vi is not None:
            point_verts.append(vi)
            point_comps.append(k)
    return [list(t) for t in mesh.tris.values()], point_verts, point_comps


# --- Hertel-Mehlhorn merging ---------------------------------------------------------------


def _merge(verts: list[tuple[float, float]], tris: list[list[int]],
           order: _Order, points: frozenset[int] = frozenset()) -> list[list[int]]:
    """Return convex regions (ccw vertex-index lists) merged greedily in ``order``.

    At the vertices in ``points`` every region keeps a strictly convex angle.
    """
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
        if len(set(merged)) != len(merged):
            continue  # the regions also meet elsewhere: the union would not be simple
        if not (_convex_at(verts[a_rot[-2]], verts[u], verts[b_rot[1]], u in points)
                and _convex_at(verts[b_rot[-2]], verts[v], verts[a_rot[1]], v in points)):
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


def _boundary_face(board: BoardSpec, holes: tuple[FloatArray, ...], hole_comps: tuple[int, ...],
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
    # An edge GEOS made where a tunnel touches the border or another tunnel.
    dists = shapely.distance(shapely.linearrings(list(holes)), shapely.Point(m))
    return hole_face(hole_comps[int(np.argmin(dists))])


def _edges(board: BoardSpec, verts: FloatArray, regions: list[list[int]],
           holes: tuple[FloatArray, ...], hole_comps: tuple[int, ...]
           ) -> tuple[FloatArray, IntArray]:
    directed: dict[tuple[int, int], int] = {}
    for rid, poly in enumerate(regions):
        for k, u in enumerate(poly):
            directed[(u, poly[(k + 1) % len(poly)])] = rid
    hole_of = {(round(float(x), ROUND_DECIMALS), round(float(y), ROUND_DECIMALS)): k
               for k, hl in zip(hole_comps, holes, strict=True) for x, y in hl.tolist()}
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
            faces.append((left, _boundary_face(board, holes, hole_comps, hole_of,
                                               verts[u], verts[v])))
    idx = np.asarray(seg, dtype=np.int64).reshape(-1, 2)
    return verts[idx], np.asarray(faces, dtype=np.int64).reshape(-1, 2)


@functools.lru_cache(maxsize=64)
def decompose(board: BoardSpec) -> Decomposition:
    """Return the convex decomposition of ``board`` (cached per board)."""
    verts_l, tris = _triangulate(_free_space(board))
    tris, point_verts, point_comps = _insert_points(board, verts_l, tris)
    points = frozenset(point_verts)
    best: list[list[int]] | None = None
    for order in _orders(verts_l):
        regions = _merge(verts_l, tris, order, points)
        if best is None or len(regions) < len(best):
            best = regions
    assert best is not None
    verts = np.asarray(verts_l, dtype=np.float64)
    polys = [verts[r] for r in best]
    cents = [_centroid(p) for p in polys]
    order_ids = sorted(range(len(polys)), key=lambda i: (round(cents[i][1], ROUND_DECIMALS),
                                                        round(cents[i][0], ROUND_DECIMALS)))
    regions = [best[i] for i in order_ids]
    hole_comps = tuple(k for k, c in enumerate(board.components) if c.tunnel is not None)
    holes = tuple(board.components[k].outline() for k in hole_comps)
    edges_mm, edge_faces = _edges(board, verts, regions, holes, hole_comps)
    return Decomposition(
        board=board,
        polygons=tuple(_canonical(verts[r]) for r in regions),
        centroids=np.asarray([cents[i] for i in order_ids], dtype=np.float64).reshape(-1, 2),
        edges_mm=edges_mm,
        edge_faces=edge_faces,
        holes=holes,
        hole_components=hole_comps,
        points=verts[np.asarray(point_verts, dtype=np.int64)].reshape(-1, 2),
        point_components=tuple(point_comps),
    )
