"""Build the skeleton graph of a cable mask (end points, junction clusters, chains), simplify it.

The skeleton and the distance transform come from ``detection.thinning``. Coordinates here
are ``rc`` (row, column) pixel coordinates of the full mask, float64; the tracer converts them
to ``xy`` once, when it builds the output centrelines.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

#: Node kinds.
END = 1
JUNCTION = 3


@dataclass
class Node:
    """A graph node: a skeleton end pixel or a cluster of junction pixels.

    Attributes:
        rc: (2,) float64 position (row, col), px; the mean of the member pixels.
        kind: END or JUNCTION.
        halfwidth: the distance transform at the node, px (half the local cable width there).
    """

    rc: FloatArray
    kind: int
    halfwidth: float


@dataclass
class Edge:
    """A chain of skeleton pixels between two nodes.

    Attributes:
        u, v: node ids at ``rc[0]`` and ``rc[-1]`` (equal for a loop).
        rc: (K, 2) float64 ordered (row, col) points, px, from the ``u`` side to the ``v`` side.
    """

    u: int
    v: int
    rc: FloatArray
    halfwidth: float | None = None  # cached median distance transform along the edge

    @property
    def length(self) -> float:
        """Return the polyline length in px."""
        if len(self.rc) < 2:
            return 0.0
        return float(np.hypot(*np.diff(self.rc, axis=0).T).sum())

    def end_node(self, side: int) -> int:
        """Return the node at ``side`` (0: the ``u`` end, 1: the ``v`` end)."""
        return self.u if side == 0 else self.v


@dataclass
class SkeletonGraph:
    """A mutable skeleton graph with the distance transform of its mask.

    Attributes:
        nodes, edges: by id.
        dt: (H, W) float32 distance to the background, px, of the mask the graph was built on.
        frame: (row0, col0, row1, col1) px, the image within a mask padded beyond its border
            (pixel centres row0..row1 - 1), or None when the mask is the image.
    """

    dt: npt.NDArray[np.float32]
    nodes: dict[int, Node] = field(default_factory=dict)
    edges: dict[int, Edge] = field(default_factory=dict)
    frame: tuple[int, int, int, int] | None = None
    _next_node: int = 0
    _next_edge: int = 0

    def add_node(self, rc: FloatArray, kind: int) -> int:
        """Add a node at ``rc`` and return its id."""
        r = int(np.clip(round(float(rc[0])), 0, self.dt.shape[0] - 1))
        c = int(np.clip(round(float(rc[1])), 0, self.dt.shape[1] - 1))
        self.nodes[self._next_node] = Node(np.asarray(rc, np.float64), kind, float(self.dt[r, c]))
        self._next_node += 1
        return self._next_node - 1

    def add_edge(self, u: int, v: int, rc: FloatArray) -> int:
        """Add an edge with points ``rc`` from node ``u`` to node ``v``; return its id."""
        self.edges[self._next_edge] = Edge(u, v, np.asarray(rc, np.float64))
        self._next_edge += 1
        return self._next_edge - 1

    def incident(self, n: int) -> list[tuple[int, int]]:
        """Return the (edge id, side) pairs that end at node ``n`` (a loop appears twice)."""
        out = []
        for eid, e in self.edges.items():
            if e.u == n:
                out.append((eid, 0))
            if e.v == n:
                out.append((eid, 1))
        return out

    def degrees(self) -> dict[int, int]:
        """Return the number of edge ends at every node."""
        deg = dict.fromkeys(self.nodes, 0)
        for e in self.edges.values():
            deg[e.u] += 1
            deg[e.v] += 1
        return deg

    def outside(self, rc: FloatArray) -> npt.NDArray[np.bool_]:
        """Return which (K, 2) rc points lie beyond the image border (all False with no frame)."""
        if self.frame is None:
            return np.zeros(len(rc), np.bool_)
        r0, c0, r1, c1 = self.frame
        out: npt.NDArray[np.bool_] = ((rc[:, 0] < r0 - 0.5) | (rc[:, 0] > r1 - 0.5)
                                      | (rc[:, 1] < c0 - 0.5) | (rc[:, 1] > c1 - 0.5))
        return out

    def at_border(self, n: int) -> bool:
        """Return whether node ``n`` is an end beyond the image border (a cable leaving it)."""
        nd = self.nodes[n]
        return nd.kind == END and bool(self.outside(nd.rc[None, :])[0])

    def halfwidth_along(self, rc: FloatArray) -> npt.NDArray[np.float32]:
        """Return the distance transform at (K, 2) rc points (nearest pixel), px."""
        r = np.minimum(np.maximum(np.rint(rc[:, 0]).astype(np.int64), 0), self.dt.shape[0] - 1)
        c = np.minimum(np.maximum(np.rint(rc[:, 1]).astype(np.int64), 0), self.dt.shape[1] - 1)
        out: npt.NDArray[np.float32] = self.dt[r, c]
        return out


def oriented(e: Edge, side: int) -> FloatArray:
    """Return the points of ``e`` ordered away from its end at ``side``."""
    return e.rc if side == 0 else e.rc[::-1]


# --- skeleton -> graph -----------------------------------------------------------------------


def _pixel_links(skel: BoolArray) -> tuple[IntArray, IntArray, IntArray]:
    """Return the skeleton pixels (P, 2) rc and their links (a, b) as index arrays.

    A diagonal link is dropped when a 4-connected path of two links joins the same pixels,
    so that staircase corners do not look like junctions.
    """
    rr, cc = np.nonzero(skel)
    idx = np.full(skel.shape, -1, np.int64)
    idx[rr, cc] = np.arange(len(rr))
    pairs: list[tuple[IntArray, IntArray]] = []
    s = skel
    m = s[:, :-1] & s[:, 1:]
    pairs.append((idx[:, :-1][m], idx[:, 1:][m]))
    m = s[:-1, :] & s[1:, :]
    pairs.append((idx[:-1, :][m], idx[1:, :][m]))
    m = s[:-1, :-1] & s[1:, 1:] & ~(s[:-1, 1:] | s[1:, :-1])
    pairs.append((idx[:-1, :-1][m], idx[1:, 1:][m]))
    m = s[:-1, 1:] & s[1:, :-1] & ~(s[:-1, :-1] | s[1:, 1:])
    pairs.append((idx[:-1, 1:][m], idx[1:, :-1][m]))
    a = np.concatenate([p[0] for p in pairs])
    b = np.concatenate([p[1] for p in pairs])
    return np.stack([rr, cc], axis=1).astype(np.int64), a, b


def build_graph(skel: BoolArray, dt: npt.NDArray[np.float32],
                frame: tuple[int, int, int, int] | None = None) -> SkeletonGraph:
    """Build the skeleton graph of a (H, W) bool one-pixel-wide skeleton.

    ``frame``: where the image lies in a padded mask (``SkeletonGraph.frame``).

    Nodes are end pixels (one neighbour) and clusters of adjacent junction pixels (three or
    more neighbours); edges are the pixel chains between them. A closed ring with no node
    becomes a loop edge on a node of its own.
    """
    g = SkeletonGraph(dt=dt, frame=frame)
    rows, cols = np.nonzero(skel)
    if len(rows) == 0:
        return g
    r0, c0 = int(rows.min()), int(cols.min())
    crop = skel[r0 : int(rows.max()) + 1, c0 : int(cols.max()) + 1]
    pix, a, b = _pixel_links(crop)
    pix = pix + np.array([r0, c0])
    n = len(pix)
    deg = np.bincount(np.concatenate([a, b]), minlength=n)
    nbrs: list[list[int]] = [[] for _ in range(n)]
    for i, j in zip(a.tolist(), b.tolist(), strict=True):
        nbrs[i].append(j)
        nbrs[j].append(i)

    # Junction pixels that touch form one cluster node.
    node_of = np.full(n, -1, np.int64)
    junc = np.flatnonzero(deg >= 3)
    if len(junc):
        jj = np.isin(a, junc) & np.isin(b, junc)
        local = np.full(n, -1, np.int64)
        local[junc] = np.arange(len(junc))
        adj = coo_matrix((np.ones(int(jj.sum())), (local[a[jj]], local[b[jj]])),
                         shape=(len(junc), len(junc)))
        ncl, lab = connected_components(adj, directed=False)
        for k in range(ncl):
            members = junc[lab == k]
            node_of[members] = g.add_node(pix[members].mean(axis=0), JUNCTION)
    for i in np.flatnonzero(deg == 1).tolist():
        node_of[i] = g.add_node(pix[i].astype(np.float64), END)

    is_node = node_of >= 0
    visited = np.zeros(n, np.bool_)
    seen_direct: set[tuple[int, int]] = set()
    for p in np.flatnonzero(is_node).tolist():
        for q in nbrs[p]:
            if is_node[q]:
                if node_of[q] == node_of[p]:
                    continue
                key = (min(p, q), max(p, q))
                if key in seen_direct:
                    continue
                seen_direct.add(key)
                g.add_edge(int(node_of[p]), int(node_of[q]), pix[[p, q]].astype(np.float64))
                continue
            if visited[q]:
                continue
            chain = [p, q]
            visited[q] = True
            prev, cur = p, q
            while True:
                nxt = -1
                for cand in nbrs[cur]:
                    if cand != prev and (is_node[cand] or not visited[cand]):
                        nxt = cand
                        break
                if nxt < 0:  # a dead end that is not a node: cannot happen on a clean graph
                    break
                chain.append(nxt)
                if is_node[nxt]:
                    break
                visited[nxt] = True
                prev, cur = cur, nxt
            end = chain[-1]
            if is_node[end]:
                g.add_edge(int(node_of[p]), int(node_of[end]), pix[chain].astype(np.float64))
    # Rings without nodes.
    for s in np.flatnonzero(~visited & ~is_node & (deg == 2)).tolist():
        if visited[s]:
            continue
        chain = [s]
        visited[s] = True
        prev, cur = -1, s
        while True:
            nxt = next((c for c in nbrs[cur] if c != prev and not visited[c]), -1)
            if nxt < 0:
                break
            chain.append(nxt)
            visited[nxt] = True
            prev, cur = cur, nxt
        chain.append(s)
        if len(chain) >= 4:
            nid = g.add_node(pix[s].astype(np.float64), JUNCTION)
            g.add_edge(nid, nid, pix[chain].astype(np.float64))
    return g


# --- simplification --------------------------------------------------------------------------


def edge_halfwidth(g: SkeletonGraph, e: Edge) -> float:
    """Return the median distance transform along an edge, px (half the cable width)."""
    if e.halfwidth is None:
        e.halfwidth = float(np.median(g.halfwidth_along(e.rc)))
    return e.halfwidth


def local_halfwidth(g: SkeletonGraph, n: int, default: float) -> float:
    """Return the half cable width near node ``n``: the thickest incident edge's, px."""
    vals = [edge_halfwidth(g, g.edges[eid]) for eid, _ in g.incident(n)]
    return max(vals) if vals else default


def _dissolve(g: SkeletonGraph) -> bool:
    """Join the two edges at every junction left with exactly two edge ends."""
    changed = False
    for n in list(g.nodes):
        if g.nodes[n].kind != JUNCTION:
            continue
        inc = g.incident(n)
        if len(inc) == 2 and inc[0][0] != inc[1][0]:
            (e1, s1), (e2, s2) = inc
            a, b = g.edges.pop(e1), g.edges.pop(e2)
            pa = oriented(a, s1)[::-1]  # towards n
            pb = oriented(b, s2)  # away from n
            far_a = a.end_node(1 - s1)
            far_b = b.end_node(1 - s2)
            g.add_edge(far_a, far_b, np.concatenate([pa, pb]))
            del g.nodes[n]
            changed = True
        elif len(inc) == 1:
            g.nodes[n].kind = END
            changed = True
        elif not inc:
            del g.nodes[n]
            changed = True
    return changed


def _closes_loop(g: SkeletonGraph, n: int, eid: int) -> bool:
    """Return whether the edges at junction ``n`` other than ``eid`` all go to one node.

    Removing ``eid`` would then leave those edges as one loop through that node: the end
    branch is a cable's end that leaves its own crossing, not a spur.
    """
    far = {g.edges[i].end_node(1 - side) for i, side in g.incident(n) if i != eid}
    return len(far) == 1


def _prune_spurs(g: SkeletonGraph, spur_factor: float, default_hw: float) -> bool:
    """Remove short end branches: shorter than the junction's half width + factor x width.

    End branches that leave the image (``SkeletonGraph.at_border``) stay.
    """
    deg = g.degrees()
    drop: dict[int, list[tuple[int, float]]] = {}
    for eid, e in g.edges.items():
        for side in (0, 1):
            n_end, n_j = e.end_node(side), e.end_node(1 - side)
            if g.nodes[n_end].kind != END or deg[n_j] < 3 or n_end == n_j:
                continue
            if deg[n_j] == 3 and _closes_loop(g, n_j, eid):
                continue  # a cable's end next to its own crossing: pruning it makes a loop
            if g.at_border(n_end):
                continue  # where cables leave the image: two bands side by side merge there
            hw = local_halfwidth(g, n_j, default_hw)
            limit = g.nodes[n_j].halfwidth + spur_factor * 2.0 * hw
            if e.length < limit:
                drop.setdefault(n_j, []).append((eid, e.length))
    changed = False
    for n_j, cands in drop.items():
        # Keep at least two edges at a junction: a tiny blob keeps its longest chains.
        cands.sort(key=lambda t: t[1])
        room = deg[n_j] - 2
        for eid, _ in cands[: max(0, room)]:
            if eid in g.edges:
                e = g.edges.pop(eid)
                for nn in (e.u, e.v):
                    if g.nodes[nn].kind == END:
                        del g.nodes[nn]
                changed = True
    return changed


def _remove_bubbles(g: SkeletonGraph, loop_factor: float, default_hw: float) -> bool:
    """Remove small cycles left by holes: short loops at a node, short parallel edges."""
    changed = False
    by_pair: dict[tuple[int, int], list[int]] = {}
    for eid, e in list(g.edges.items()):
        if e.u == e.v:
            hw = local_halfwidth(g, e.u, default_hw)
            if e.length < loop_factor * 2.0 * hw and len(g.incident(e.u)) > 2:
                del g.edges[eid]
                changed = True
            continue
        by_pair.setdefault((min(e.u, e.v), max(e.u, e.v)), []).append(eid)
    for (u, _v), eids in by_pair.items():
        if len(eids) < 2:
            continue
        eids.sort(key=lambda i: g.edges[i].length)
        hw = local_halfwidth(g, u, default_hw)
        for eid in eids[1:]:
            if g.edges[eid].length < loop_factor * 2.0 * hw:
                del g.edges[eid]
                changed = True
    return changed


def _contract(g: SkeletonGraph, eid: int) -> None:
    """Merge the two junctions of edge ``eid`` into one node at their mean position."""
    e = g.edges.pop(eid)
    keep, gone = e.u, e.v
    g.nodes[keep].rc = 0.5 * (g.nodes[keep].rc + g.nodes[gone].rc)
    g.nodes[keep].halfwidth = max(g.nodes[keep].halfwidth, g.nodes[gone].halfwidth)
    for other in g.edges.values():
        if other.u == gone:
            other.u = keep
        if other.v == gone:
            other.v = keep
    del g.nodes[gone]


def _merge_junctions(g: SkeletonGraph, merge_factor: float, default_hw: float) -> bool:
    """Contract short junction-junction edges: the split halves of one crossing.

    Thinning splits an X crossing into two 3-way junctions, farther apart the shallower the
    crossing. An edge shorter than one cable width is always contracted; one between two odd
    (3-way) junction is contracted up to ``merge_factor`` widths, or up to twice that
    when it is thicker than the branches around it (two cables lying along one another).
    The pairing at the merged node then decides which branches continue which.
    """
    deg = g.degrees()
    cands = []
    for eid, e in g.edges.items():
        if e.u == e.v or g.nodes[e.u].kind != JUNCTION or g.nodes[e.v].kind != JUNCTION:
            continue
        others = [edge_halfwidth(g, g.edges[i]) for n in (e.u, e.v)
                  for i, _ in g.incident(n) if i != eid]
        hw = max(others) if others else default_hw
        length = e.length
        # Two 3-way junctions are the split halves of one X; a junction that is already a
        # whole crossing (4-way) next to a 3-way one is usually a separate crossing, unless
        # it is very close (three cables crossing near one point).
        both_odd = deg[e.u] == 3 and deg[e.v] == 3
        one_odd = deg[e.u] % 2 == 1 or deg[e.v] % 2 == 1
        thick = edge_halfwidth(g, e) > 1.2 * float(np.median(others)) if others else False
        limit = merge_factor * 2.0 * hw * (2.0 if thick else 1.0)
        if (length < 2.0 * hw or (both_odd and length < limit)
                or (one_odd and length < 2.0 * 2.0 * hw)):
            cands.append((length, eid))
    if not cands:
        return False
    cands.sort()
    _contract(g, cands[0][1])
    return True


def simplify(g: SkeletonGraph, *, spur_factor: float, merge_factor: float,
             loop_factor: float = 3.0, merge: bool = True) -> None:
    """Prune spurs and hole bubbles, join chains through 2-way nodes, merge split crossings.

    With ``merge`` False, junctions are not contracted (the crossing regions of
    ``detection.crossings`` group them instead). End branches that leave the image (with a
    ``SkeletonGraph.frame``) are no spurs.
    """
    hws = [edge_halfwidth(g, e) for e in g.edges.values()]
    default_hw = float(np.median(hws)) if hws else 1.0
    for _ in range(200):
        changed = _prune_spurs(g, spur_factor, default_hw)
        changed |= _remove_bubbles(g, loop_factor, default_hw)
        changed |= _dissolve(g)
        if not changed and merge:
            changed = _merge_junctions(g, merge_factor, default_hw)
        if not changed:
            break
