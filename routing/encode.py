"""Encode a cable path as a sequence of G_s vertices; parse, check and simplify sequences.

The path is walked through the board's subdivision: every path segment is tested against
every subdivision edge at once (numpy), the crossings are sorted along the path, and each
crossing tells the face the path enters (a region, the outside, or a tunnel). Only tunnels
are holes of the subdivision; every other component is a point vertex (its centre), so a
path over a component's footprint crosses regions like any other. Crossings that fall on a
corner of the subdivision (a component point, say) are resolved by locating a point just
after them; consecutive vertices that are not neighbours in G_s (a corner crossing, a jump
across a tunnel) are joined by a deterministic shortest path. Passing through a tunnel, in
near one entrance and out near the other, gives its two entrance vertices; any other passage
over a tunnel (sideways, in and out of one mouth) gives the regions along the shorter way
round its outline, where the cable would lie pushed off it.

>>> from data.board import board_from_dict
>>> from routing.graph import build_graph
>>> peg = {"id": "P", "kind": "peg", "shape": {"circle": {"center": [50, 50], "radius": 5}}}
>>> graph = build_graph(board_from_dict({"name": "demo", "width_mm": 100, "height_mm": 100,
...                                      "components": [peg]}))
>>> below = encode_path(graph, np.array([[-10.0, 20.0], [110.0, 20.0]]))
>>> above = encode_path(graph, np.array([[-10.0, 80.0], [110.0, 80.0]]))
>>> below.sequence != above.sequence
True
>>> reduce_slack((-1, 3, 5, 3, 4, 4, -1))
(-1, 3, 4, -1)
>>> parse_sequence("-1, 3 5 -1")
(-1, 3, 5, -1)
"""

from __future__ import annotations

import functools
import math
import operator
import re
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely

from data.errors import InputError, SequenceError
from data.types import OUTSIDE, Encoding, RegionGraph, Sequence
from routing.decompose import decompose, hole_face, hole_index

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Crossings closer than this along the path (mm) are one event (a corner crossing).
EVENT_TOL_MM = 1e-6
#: A crossing closer than this (mm) to an edge's end point is resolved by re-locating.
CORNER_TOL_MM = 1e-6
#: Point-in-polygon tolerance (mm).
INSIDE_TOL_MM = 1e-9
#: A passage in and out of a tunnel that does not thread it is encoded as the regions along
#: the tunnel's outline grown by this much (mm), so the walk stays just off the outline.
DETOUR_MM = 1e-3


# --- precomputed tables --------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Tables:
    """Per-graph arrays for the walk; see ``_tables``."""

    graph: RegionGraph
    normal: FloatArray  # (2, E) so that side = xy @ normal + offset, > 0 left of the edge
    offset: FloatArray  # (E,)
    start: FloatArray  # (E, 2) edge start points, mm
    direction: FloatArray  # (E, 2) edge end - start, mm
    length: FloatArray  # (E,) mm
    left: IntArray  # (E,) face left of the edge
    right: IntArray  # (E,) face right of the edge
    face_labels: IntArray  # (F,) regions then holes
    f_start: FloatArray  # (T, 2) stacked sides of all faces
    f_normal: FloatArray  # (2, T) unit inward normals
    f_offset: FloatArray  # (T,)
    f_first: IntArray  # (F,) index of each face's first side in the stack
    region_polys: tuple[shapely.Geometry, ...]
    detour_rings: dict[int, shapely.Geometry]  # per hole face, its outline grown DETOUR_MM
    width: float
    height: float


@functools.lru_cache(maxsize=64)
def _tables(graph: RegionGraph) -> _Tables:
    dec = decompose(graph.board)
    a = dec.edges_mm[:, 0]
    d = dec.edges_mm[:, 1] - a
    normal = np.stack([-d[:, 1], d[:, 0]])
    offset = d[:, 1] * a[:, 0] - d[:, 0] * a[:, 1]
    faces = list(dec.polygons) + list(dec.holes)
    labels = list(range(dec.n_regions)) + [hole_face(k) for k in dec.hole_components]
    starts, dirs, first = [], [], []
    total = 0
    for poly in faces:
        first.append(total)
        starts.append(poly)
        dirs.append(np.roll(poly, -1, axis=0) - poly)
        total += len(poly)
    fs = np.concatenate(starts)
    fd = np.concatenate(dirs)
    fn = np.hypot(fd[:, 0], fd[:, 1])
    f_normal = np.stack([-fd[:, 1], fd[:, 0]]) / fn
    f_offset = (fd[:, 1] * fs[:, 0] - fd[:, 0] * fs[:, 1]) / fn
    return _Tables(
        graph=graph, normal=normal, offset=offset, start=a, direction=d,
        length=np.hypot(d[:, 0], d[:, 1]), left=dec.edge_faces[:, 0].copy(),
        right=dec.edge_faces[:, 1].copy(), face_labels=np.asarray(labels, dtype=np.int64),
        f_start=fs, f_normal=f_normal, f_offset=f_offset,
        f_first=np.asarray(first, dtype=np.int64),
        region_polys=tuple(shapely.Polygon(p) for p in dec.polygons),
        detour_rings={hole_face(k): shapely.Polygon(h).buffer(DETOUR_MM, quad_segs=2).exterior
                      for k, h in zip(dec.hole_components, dec.holes, strict=True)},
        width=dec.board.width_mm, height=dec.board.height_mm)


def _faces_at(tb: _Tables, xy: FloatArray) -> list[int]:
    """Return the face (region, -1 or hole label) of each point of (M, 2) float64 mm."""
    side = xy @ tb.f_normal + tb.f_offset
    worst = np.minimum.reduceat(side, tb.f_first, axis=1)  # (M, F)
    inside = worst >= -INSIDE_TOL_MM
    out: list[int] = []
    for m in range(len(xy)):
        x, y = float(xy[m, 0]), float(xy[m, 1])
        if not (0.0 <= x <= tb.width and 0.0 <= y <= tb.height):
            out.append(OUTSIDE)
            continue
        hits = np.flatnonzero(inside[m])
        k = int(hits[0]) if len(hits) else int(np.argmax(worst[m]))
        out.append(int(tb.face_labels[k]))
    return out


def locate(graph: RegionGraph, xy: tuple[float, float]) -> int:
    """Return the region containing point ``xy`` (mm); -1 off the board.

    A point inside a tunnel's outline gets the nearest region; one inside another
    component's footprint gets the region containing it, as any point.
    """
    tb = _tables(graph)
    face = _faces_at(tb, np.array([xy], dtype=np.float64))[0]
    if face >= OUTSIDE:
        return face
    dists = shapely.distance(np.asarray(tb.region_polys, dtype=object), shapely.Point(xy))
    return int(np.argmin(dists))


# --- shortest paths for filling gaps -------------------------------------------------------


@functools.lru_cache(maxsize=4096)
def _bfs(graph: RegionGraph, src: int, allow_outside: bool, allow_tunnels: bool
         ) -> dict[int, int]:
    """Return BFS parents from ``src`` (neighbours in sorted order, so deterministic)."""
    parent = {src: src}
    queue = deque([src])
    while queue:
        v = queue.popleft()
        for w in graph.neighbours(v):
            if w in parent or (w == OUTSIDE and not allow_outside) or \
                    (graph.is_tunnel(w) and not allow_tunnels):
                continue
            parent[w] = v
            queue.append(w)
    return parent


def _shortest(graph: RegionGraph, a: int, b: int) -> list[int]:
    """Return a shortest path a..b, through regions only when possible, then via -1."""
    for allow_outside, allow_tunnels in ((False, False), (True, False), (True, True)):
        if (a == OUTSIDE or b == OUTSIDE) and not allow_outside:
            continue
        parent = _bfs(graph, a, allow_outside, allow_tunnels)
        if b in parent:
            path = [b]
            while path[-1] != a:
                path.append(parent[path[-1]])
            return path[::-1]
    return [a, b]  # unreachable: the free space is split and the outside does not join it


def _between(graph: RegionGraph, x: int, y: int) -> list[int]:
    """Return the vertices to put between ``x`` and ``y`` so every pair is an edge."""
    if y in graph.neighbours(x) or x == y:
        return []
    ax = graph.tunnel(x).region if graph.is_tunnel(x) else x
    ay = graph.tunnel(y).region if graph.is_tunnel(y) else y
    path = _shortest(graph, ax, ay)
    if path[0] == x:
        path = path[1:]
    if path and path[-1] == y:
        path = path[:-1]
    return path


# --- the walk ------------------------------------------------------------------------------


@dataclass
class _Elem:
    vertex: int
    s0: float
    s1: float
    xy_in: tuple[float, float] | None = None
    xy_out: tuple[float, float] | None = None


def _check_path(path_mm: object) -> FloatArray:
    p = np.asarray(path_mm, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
        raise InputError(f"path: expected an (N, 2) array of (x, y) mm, got shape {p.shape!r}")
    if not np.isfinite(p).all():
        bad = int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])
        raise InputError(f"path: point {bad} is not finite: {p[bad].tolist()!r}")
    return p


def _walk(tb: _Tables, p: FloatArray, cum: FloatArray) -> list[_Elem]:
    """Return the faces the path passes, with arc-length spans and crossing points."""
    total = float(cum[-1])
    if len(p) < 2:
        return [_Elem(_faces_at(tb, p)[0], 0.0, 0.0)]
    side = p @ tb.normal + tb.offset  # (N, E)
    pos = side > 0.0
    seg_i, edge = np.nonzero(pos[:-1] != pos[1:])
    s0 = side[seg_i, edge]
    s1 = side[seg_i + 1, edge]
    t = s0 / (s0 - s1)
    seg = p[seg_i + 1] - p[seg_i]
    x = p[seg_i] + t[:, None] * seg
    along = np.einsum("ij,ij->i", x - tb.start[edge], tb.direction[edge]) / tb.length[edge]
    ok = (along >= -CORNER_TOL_MM) & (along <= tb.length[edge] + CORNER_TOL_MM)
    seg_i, edge, t, x, along = seg_i[ok], edge[ok], t[ok], x[ok], along[ok]
    s = cum[seg_i] + t * (cum[seg_i + 1] - cum[seg_i])
    order = np.lexsort((edge, s))
    s, edge, x, along = s[order], edge[order], x[order], along[order]
    corner = (along <= CORNER_TOL_MM) | (along >= tb.length[edge] - CORNER_TOL_MM)
    entered = np.where(pos[seg_i[order] + 1, edge], tb.left[edge], tb.right[edge])
    exited = np.where(pos[seg_i[order] + 1, edge], tb.right[edge], tb.left[edge])

    # Events: runs of crossings at one place along the path.
    n = len(s)
    breaks = np.flatnonzero(np.diff(s) > EVENT_TOL_MM) + 1 if n else np.zeros(0, np.int64)
    ev_first = np.concatenate([[0], breaks]).astype(np.int64) if n else breaks
    ev_last = np.concatenate([breaks - 1, [n - 1]]).astype(np.int64) if n else breaks
    ev_s = s[ev_first]
    nxt = np.concatenate([ev_s[1:], [total]])
    probe_s = np.concatenate([[0.5 * (0.0 + (ev_s[0] if n else total))], 0.5 * (ev_s + nxt)])
    probes = np.stack([np.interp(probe_s, cum, p[:, 0]), np.interp(probe_s, cum, p[:, 1])],
                      axis=1)
    # Locate lazily: only the start and the events that need it.
    need = [0] + [k + 1 for k in range(len(ev_s))
                  if ev_first[k] != ev_last[k] or bool(corner[ev_first[k]])]
    located = dict(zip(need, _faces_at(tb, probes[need]), strict=True))

    elems = [_Elem(located[0], 0.0, total)]
    for k in range(len(ev_s)):
        i0 = int(ev_first[k])
        cur = elems[-1]
        if k + 1 in located:
            face = located[k + 1]
        elif int(exited[i0]) == cur.vertex:
            face = int(entered[i0])
        else:  # inconsistent with the face we are in: trust a located point instead
            face = _faces_at(tb, probes[k + 1: k + 2])[0]
        if face == cur.vertex:
            continue
        sk = float(ev_s[k])
        xy = (float(x[i0, 0]), float(x[i0, 1]))
        cur.s1, cur.xy_out = sk, xy
        elems.append(_Elem(face, sk, total, xy_in=xy))
    return elems


def _near_entrance(graph: RegionGraph, comp_id: str, xy: tuple[float, float] | None
                   ) -> int | None:
    """Return which entrance (0, 1) of a tunnel ``xy`` is near, or None."""
    if xy is None:
        return None
    ents = graph.board.component(comp_id).tunnel
    assert ents is not None
    (ax, ay), (bx, by) = ents.entrances
    da = math.hypot(xy[0] - ax, xy[1] - ay)
    db = math.hypot(xy[0] - bx, xy[1] - by)
    half = 0.5 * math.hypot(bx - ax, by - ay)
    if min(da, db) > half:
        return None
    return 0 if da < db else 1


def _detour(tb: _Tables, el: _Elem, xy_in: tuple[float, float], xy_out: tuple[float, float]
            ) -> list[_Elem]:
    """Return the faces along the shorter way round hole ``el`` from ``xy_in`` to ``xy_out``.

    Their spans share out ``el``'s span in proportion to the length of the way round.
    """
    ring = tb.detour_rings[el.vertex]
    total = float(ring.length)
    sa, sb = (float(v) for v in shapely.line_locate_point(ring, shapely.points([xy_in, xy_out])))
    ahead = (sb - sa) % total
    sign, span = (1.0, ahead) if ahead <= total - ahead else (-1.0, total - ahead)
    corners = shapely.get_coordinates(ring)[:-1]
    at = (sign * (shapely.line_locate_point(ring, shapely.points(corners)) - sa)) % total
    keep = (at > 0.0) & (at < span)
    s = np.concatenate([[0.0], np.sort(at[keep]), [span]])
    pts = shapely.get_coordinates(shapely.line_interpolate_point(ring, (sa + sign * s) % total))
    out = [e for e in _walk(tb, pts, s) if e.vertex >= OUTSIDE]
    scale = (el.s1 - el.s0) / span if span > 0.0 else 0.0
    for e in out:
        e.s0, e.s1 = el.s0 + scale * e.s0, el.s0 + scale * e.s1
    return out


def _resolve_holes(tb: _Tables, elems: list[_Elem]) -> list[_Elem]:
    """Replace tunnel passages by their two entrance vertices, the others by a detour.

    A passage that does not go from one entrance to the other (sideways, or in and out of
    one mouth) becomes the regions along the shorter way round the tunnel's outline, as if
    the cable were pushed off the tunnel: the regions on the side the path actually passes.
    A passage at an end of the path (in the tunnel at its start or end) is dropped.
    """
    graph = tb.graph
    board = graph.board
    first_vertex = {t.component_id: t.id - t.entrance for t in graph.tunnels}
    out: list[_Elem] = []
    for el in elems:
        if el.vertex >= OUTSIDE:
            out.append(el)
            continue
        comp = board.components[hole_index(el.vertex)]
        assert comp.tunnel is not None  # only tunnels are holes
        ea = _near_entrance(graph, comp.id, el.xy_in)
        eb = _near_entrance(graph, comp.id, el.xy_out)
        if ea is not None and eb is not None and ea != eb:
            base = first_vertex[comp.id]
            out.append(_Elem(base + ea, el.s0, el.s0))
            out.append(_Elem(base + eb, el.s1, el.s1))
        elif el.xy_in is not None and el.xy_out is not None:
            out.extend(_detour(tb, el, el.xy_in, el.xy_out))
    return out


def _collapse(elems: list[_Elem]) -> list[_Elem]:
    out: list[_Elem] = []
    for el in elems:
        if out and out[-1].vertex == el.vertex:
            out[-1].s1 = max(out[-1].s1, el.s1)
        else:
            out.append(el)
    return out


def _fill(graph: RegionGraph, elems: list[_Elem]) -> list[_Elem]:
    out: list[_Elem] = []
    for el in elems:
        if out:
            prev = out[-1]
            mid = 0.5 * (prev.s1 + el.s0)
            out.extend(_Elem(v, mid, mid) for v in _between(graph, prev.vertex, el.vertex))
        out.append(el)
    return out


def _reduce(elems: list[_Elem]) -> list[_Elem]:
    """Remove every back-and-forth x y x (to x) and repeat x x (to x), merging spans."""
    out: list[_Elem] = []
    for el in elems:
        out.append(_Elem(el.vertex, el.s0, el.s1))
        while True:
            if len(out) >= 2 and out[-1].vertex == out[-2].vertex:
                last = out.pop()
                out[-1].s1 = max(out[-1].s1, last.s1)
            elif len(out) >= 3 and out[-1].vertex == out[-3].vertex:
                last = out.pop()
                out.pop()
                out[-1].s1 = max(out[-1].s1, last.s1)
            else:
                break
    return out


def encode_path(graph: RegionGraph, path_mm: FloatArray, *, reduce_slack: bool = True
                ) -> Encoding:
    """Encode a polyline as the G_s vertices it passes, in order.

    Args:
        graph: the board's G_s (``routing.graph.build_graph``).
        path_mm: (N, 2) float64, board frame, mm, (x, y); it may leave the board.
        reduce_slack: remove back-and-forth ``x y x`` and repeats (slack).

    Returns:
        The sequence, with per element its arc-length span (mm) along the path.

    Raises:
        InputError: the path is not an (N, 2) array of finite numbers.
    """
    p = _check_path(path_mm)
    tb = _tables(graph)
    steps = np.hypot(*np.diff(p, axis=0).T) if len(p) > 1 else np.zeros(0)
    cum = np.concatenate([[0.0], np.cumsum(steps)])
    elems = _collapse(_resolve_holes(tb, _walk(tb, p, cum)))
    # A path starting or ending exactly on an edge leaves a zero-length end element.
    while len(elems) > 1 and elems[0].s1 <= elems[0].s0 and not graph.is_tunnel(elems[0].vertex):
        elems.pop(0)
    while len(elems) > 1 and elems[-1].s1 <= elems[-1].s0 and \
            not graph.is_tunnel(elems[-1].vertex):
        elems.pop()
    if not elems:  # the whole path lies inside one tunnel
        elems = [_Elem(locate(graph, (float(p[0, 0]), float(p[0, 1]))), 0.0, float(cum[-1]))]
    elems = _fill(graph, elems)
    if reduce_slack:
        elems = _reduce(elems)
    spans = np.array([[e.s0, e.s1] for e in elems], dtype=np.float64).reshape(-1, 2)
    return Encoding(sequence=tuple(e.vertex for e in elems), spans_mm=spans, path_mm=p)


# --- sequences -----------------------------------------------------------------------------


def reduce_slack(seq: Iterable[int]) -> Sequence:
    """Return ``seq`` with every back-and-forth ``x y x`` reduced to ``x`` and repeats merged.

    Reductions are applied until none is left, so the result is a fixed point (idempotent).
    """
    return tuple(e.vertex for e in _reduce([_Elem(int(v), 0.0, 0.0) for v in seq]))


def validate_sequence(graph: RegionGraph, seq: Iterable[int]) -> Sequence:
    """Return ``seq`` as a tuple after checking it is a walk in G_s.

    Raises:
        SequenceError: naming the 0-based position and the value of an unknown vertex, or of
            an element that is not a neighbour of the one before it; or for an empty sequence.
    """
    out: list[int] = []
    for pos, raw in enumerate(seq):
        try:
            v = operator.index(raw)
        except TypeError:
            raise SequenceError(f"position {pos}: {raw!r} is not an integer vertex id") from None
        if isinstance(raw, bool) or not graph.has_vertex(v):
            raise SequenceError(
                f"position {pos}: unknown vertex {raw!r} (vertices are -1..{max(graph.vertices)})")
        if out and v not in graph.neighbours(out[-1]):
            raise SequenceError(
                f"position {pos}: vertex {v!r} is not a neighbour of vertex {out[-1]!r} at "
                f"position {pos - 1} (its neighbours: {list(graph.neighbours(out[-1]))!r})")
        out.append(v)
    if not out:
        raise SequenceError("empty sequence: expected at least one vertex id")
    return tuple(out)


_TOKEN = re.compile(r"[\s,]+")
_INT = re.compile(r"[+-]?[0-9]+")


def parse_sequence(text: str) -> Sequence:
    """Parse ``"-1 3 5 -1"`` or ``"-1,3,5,-1"`` (optionally in brackets) into a sequence.

    Raises:
        SequenceError: naming the first token that is not an integer, or for empty text.
    """
    body = text.strip().removeprefix("(").removesuffix(")").removeprefix("[").removesuffix("]")
    tokens = [tok for tok in _TOKEN.split(body.strip()) if tok]
    if not tokens:
        raise SequenceError(f"empty sequence {text!r}: expected vertex ids like '-1 3 5 -1'")
    out: list[int] = []
    for pos, tok in enumerate(tokens):
        if not _INT.fullmatch(tok):
            raise SequenceError(
                f"sequence {text!r}: token {pos} {tok!r} is not an integer vertex id")
        out.append(int(tok))
    return tuple(out)
