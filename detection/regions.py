"""Crossing regions of a cable skeleton, and the arms that leave them (``detection.crossings``).

A crossing region is a cluster of junctions (the skeleton of a thick crossing, a shallow X
split in two, a hole's ring), cut out as the union of discs around them; every edge leaving it
is an arm, anchored where it leaves, with its direction and curvature fitted beyond.
Coordinates are ``rc`` (row, col) pixels, float64.
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

from detection.bending import arclen, fit_direction, signed_angle
from detection.lanes import Arm, ArmGeom, arm_dir
from detection.skeleton import JUNCTION, SkeletonGraph, edge_halfwidth, oriented

FloatArray = npt.NDArray[np.float64]


def _radius(g: SkeletonGraph, n: int, hw: float, trim_factor: float) -> float:
    """Return the cut radius around junction ``n``, px: its blob's half size plus a margin."""
    return g.nodes[n].halfwidth + trim_factor * hw


def _splays(g: SkeletonGraph, eid: int, hw: float) -> bool:
    """Return whether the other arms at both ends of edge ``eid`` point away from its far end.

    So do the arms of an X that thinning split in two along ``eid``; an edge that is a cable
    between two crossings has, at each end, the other cable crossing it, one arm pointing back.
    """
    e = g.edges[eid]
    for n, far in ((e.u, e.v), (e.v, e.u)):
        away = g.nodes[n].rc - g.nodes[far].rc
        for i, side in g.incident(n):
            if i != eid and float(np.dot(arm_dir(g, i, side, hw), away)) <= 0.0:
                return False
    return True


def find_regions(g: SkeletonGraph, *, trim_factor: float, merge_factor: float,
                 default_hw: float) -> tuple[list[list[int]], dict[int, float], set[int]]:
    """Group junctions into crossing regions.

    Two junctions are one region when their discs overlap (in the image or along the edge
    between them), or when a short edge joins two 3-way junctions (the split halves of one X:
    up to ``merge_factor`` widths, twice that when the edge is thicker than its neighbours,
    two cables lying along each other).

    Returns:
        The regions (lists of node ids), the cut radius (px) of every junction and the ids
        of the edges inside regions.
    """
    deg = g.degrees()
    junc = [n for n, nd in g.nodes.items() if nd.kind == JUNCTION and deg[n] >= 3]
    inc: dict[int, list[int]] = {n: [] for n in g.nodes}
    for eid, e in g.edges.items():
        inc[e.u].append(eid)
        if e.v != e.u:
            inc[e.v].append(eid)
    hw_node: dict[int, float] = {}
    for n in junc:
        ws = [edge_halfwidth(g, g.edges[i]) for i in inc[n]]
        hw_node[n] = float(np.median(ws)) if ws else default_hw
    rad = {n: _radius(g, n, hw_node[n], trim_factor) for n in junc}
    parent = {n: n for n in junc}

    def root(n: int) -> int:
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n

    internal: set[int] = set()
    # Shortest first, and only edges that join two groups: the other edges between the same
    # junctions close a cycle, a loop of cable through its own crossing, and are arms.
    for eid, e in sorted(g.edges.items(), key=lambda kv: kv[1].length):
        if e.u == e.v or e.u not in rad or e.v not in rad or root(e.u) == root(e.v):
            continue
        length = e.length
        others = [edge_halfwidth(g, g.edges[i]) for n in (e.u, e.v) for i in inc[n] if i != eid]
        hw = float(np.median(others)) if others else default_hw
        thick = bool(others) and edge_halfwidth(g, e) > 1.2 * hw
        # Two 3-way junctions a few widths apart are the halves of an X only when their arms
        # splay out: an edge that is a cable between two crossings has an arm turning back.
        split_x = deg[e.u] == 3 and deg[e.v] == 3 and (
            length < merge_factor * 2.0 * hw * (2.0 if thick else 1.0)) and _splays(g, eid, hw)
        odd_near = (deg[e.u] % 2 == 1 or deg[e.v] % 2 == 1) and length < 2.0 * 2.0 * hw
        if length < rad[e.u] + rad[e.v] or split_x or odd_near:
            parent[root(e.u)] = root(e.v)
            internal.add(eid)
    for a, b in itertools.combinations(junc, 2):
        d = float(np.hypot(*(g.nodes[a].rc - g.nodes[b].rc)))
        if d < 0.8 * (rad[a] + rad[b]):
            parent[root(a)] = root(b)
    groups: dict[int, list[int]] = {}
    for n in junc:
        groups.setdefault(root(n), []).append(n)
    # Edges joining two junctions of one region are inside it unless long (a loop of cable).
    for eid, e in g.edges.items():
        if eid in internal or e.u not in rad or e.v not in rad or root(e.u) != root(e.v):
            continue
        if e.u != e.v and e.length < rad[e.u] + rad[e.v]:
            internal.add(eid)
    return list(groups.values()), rad, internal


def cut_arm(g: SkeletonGraph, arm: Arm, centres: FloatArray, radii: FloatArray, hw: float,
             fit_factor: float) -> ArmGeom | None:
    """Cut an arm where it leaves the union of discs; fit its direction beyond. None if inside."""
    e = g.edges[arm[0]]
    pts = oriented(e, arm[1])
    s = arclen(pts)
    total = float(s[-1])
    d = np.hypot(pts[:, None, 0] - centres[None, :, 0], pts[:, None, 1] - centres[None, :, 1])
    inside = (d < radii[None, :]).any(axis=1)
    outside = np.flatnonzero(~inside)
    far_junction = g.nodes[e.end_node(1 - arm[1])].kind == JUNCTION and e.u != e.v
    cap = total / 2.0 if far_junction else total
    if len(outside) == 0 or float(s[outside[0]]) >= cap:
        if far_junction or e.u == e.v:
            i = int(np.searchsorted(s, min(cap, total / 3.0)))
        elif g.at_border(e.end_node(1 - arm[1])):
            # Where cables leave the image side by side: anchored at the border (the end
            # node lies beyond it, so some point does).
            i = int(np.argmax(g.outside(pts)))
        else:
            return None  # an end branch wholly inside the blob: a spur
    else:
        i = int(outside[0])
    i = min(i, len(pts) - 1)
    trim = float(s[i])
    fit_len = max(6.0, fit_factor * 2.0 * hw)
    stop = min(trim + fit_len, total - trim if far_junction else total)
    seg = pts[(s >= trim) & (s <= max(stop, trim + 2.0))]
    if len(seg) < 2:
        seg = pts[i:] if len(pts) - i >= 2 else pts
    return ArmGeom(anchor=pts[i], out_dir=fit_direction(seg), trim_px=trim, halfwidth=hw,
                   curvature=_curvature(pts[(s >= trim) & (s <= trim + 2.0 * fit_len)], hw))


def _curvature(pts: FloatArray, hw: float) -> float:
    """Return the signed curvature (1/px) of (K, 2) ordered points: the turn between halves.

    Zero when the points span less than three widths: the turn would be mostly noise.
    """
    s = arclen(pts)
    if len(pts) < 6 or float(s[-1]) < 6.0 * hw:
        return 0.0
    mid = float(s[-1]) / 2.0
    a, b = pts[s <= mid], pts[s >= mid]
    return signed_angle(fit_direction(a), fit_direction(b)) / mid
