"""The arms and lanes of crossing regions, and the edges two cables share.

An *arm* is an edge end leaving a crossing region; a *lane* is one cable's way along it. An
edge much wider than the arms around it carries two cables side by side (two lanes):
between two odd regions (two cables lying along each other between two crossings), from
a Y to an end (a little wider suffices towards an end beyond the image border, where two
cables leaving side by side merge), or, on masks, along a chain of wide edges through
crossings with other cables from where the two come together to where they part; each
cable then keeps its side. ``detection.crossings`` pairs the lanes.
Coordinates are ``rc`` (row, col) pixels, float64.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from detection.bending import arclen, unit
from detection.skeleton import END, SkeletonGraph, edge_halfwidth, oriented

FloatArray = npt.NDArray[np.float64]

#: An edge end: (edge id, side), side 0 at ``Edge.u``, 1 at ``Edge.v``.
Arm = tuple[int, int]

#: One cable's way along an edge end: (edge id, side, lane); lane 0 only, except on an edge
#: two cables share (lane 0 is then the cable on the left looking from ``u`` to ``v``).
Lane = tuple[int, int, int]

#: An edge at least this much wider than the arms around it carries two cables side by side.
SHARED_WIDTH_RATIO = 1.3

#: ... or this much, on an edge from a Y out of the image: the two cables' bands merge
#: where the replicated border smears them, so the band is no wider than the two.
BORDER_SHARED_WIDTH_RATIO = 1.15

#: A chain of edges at least this much wider than the arms around them, from an odd region
#: through even ones (a band crossed by another cable) to another odd one, carries two cables.
CHAIN_WIDTH_RATIO = 1.2

#: ... when it has at most this many edges.
MAX_CHAIN_EDGES = 3


@dataclass
class ArmGeom:
    """Where an arm leaves its crossing region.

    Attributes:
        anchor: (2,) float64 rc, px: the first kept skeleton point outside the region.
        out_dir: (2,) float64 unit rc direction away from the region along the arm.
        trim_px: arc length (px) of the edge cut at this end.
        halfwidth: the arm's half width, px (median distance transform along its edge).
        curvature: signed curvature (1/px) of the arm beyond the anchor, going away from the
            region (positive turning from +row towards +col); 0 when the arm is too short.
    """

    anchor: FloatArray
    out_dir: FloatArray
    trim_px: float
    halfwidth: float
    curvature: float = 0.0


def arm_dir(g: SkeletonGraph, eid: int, side: int, hw: float) -> FloatArray:
    """Return the direction (rc, not unit) from an edge's end node to a point along it.

    The point is two half widths beyond the node's blob, at most half-way along the edge.
    """
    n = g.edges[eid].end_node(side)
    pts = oriented(g.edges[eid], side)
    s = arclen(pts)
    reach = min(float(s[-1]) / 2.0, g.nodes[n].halfwidth + 2.0 * hw)
    out: FloatArray = pts[min(int(np.searchsorted(s, reach)), len(pts) - 1)] - g.nodes[n].rc
    return out


def _is_y(g: SkeletonGraph, arms: list[Arm], eid: int) -> bool:
    """Return whether a region of three arms is a Y into edge ``eid``: both others head back."""
    if len(arms) != 3 or sum(a[0] == eid for a in arms) != 1:
        return False
    hw = edge_halfwidth(g, g.edges[eid])
    band = unit(next(arm_dir(g, *a, hw) for a in arms if a[0] == eid))
    return all(float(np.dot(unit(arm_dir(g, *a, hw)), band)) < -0.5 for a in arms if a[0] != eid)


def shared_edges(g: SkeletonGraph, regions: list[list[int]], internal: set[int],
                  chains: bool = False) -> set[int]:
    """Return the edges two cables share: wider than the arms around them.

    Such an edge joins two odd regions (two cables lying along each other between two
    crossings), or runs from a Y (two cables coming together at a shallow angle) to an end
    (the two go on side by side to the border, or to their tips). With ``chains``, the
    edges between regions are found by ``_chains`` instead: the band may also pass
    through crossings with other cables.
    """
    region_of = {n: i for i, reg in enumerate(regions) for n in reg}
    arms_of: dict[int, list[Arm]] = {}
    for eid, e in g.edges.items():
        if eid in internal:
            continue
        for side in (0, 1):
            r = region_of.get(e.end_node(side))
            if r is not None:
                arms_of.setdefault(r, []).append((eid, side))
    out = set()
    for eid, e in g.edges.items():
        ru, rv = region_of.get(e.u), region_of.get(e.v)
        if eid in internal or ru == rv or (ru is None and g.nodes[e.u].kind != END) or (
                rv is None and g.nodes[e.v].kind != END):
            continue
        ends = [r for r in (ru, rv) if r is not None]
        if any(len(arms_of[r]) % 2 == 0 for r in ends) or (chains and len(ends) == 2):
            continue
        others = [edge_halfwidth(g, g.edges[a[0]]) for r in ends for a in arms_of[r]
                  if a[0] != eid]
        if not others:
            continue
        # Towards an end, only a Y: a single cable that thickens to its end (a blob, the
        # border) has a plain crossing or a stub at its other end.
        ratio = BORDER_SHARED_WIDTH_RATIO if len(ends) == 1 and (
            g.at_border(e.u) or g.at_border(e.v)) else SHARED_WIDTH_RATIO
        if edge_halfwidth(g, e) > ratio * float(np.median(others)) and (
                len(ends) == 2 or _is_y(g, arms_of[ends[0]], eid)):
            out.add(eid)
    if chains:
        out |= _chains(g, region_of, arms_of, internal, out)
    return out


def _chains(g: SkeletonGraph, region_of: dict[int, int], arms_of: dict[int, list[Arm]],
            internal: set[int], double: set[int]) -> set[int]:
    """Return chains of wide edges that join two odd regions through even ones.

    A region's lanes (its arms, two on a shared edge) are even unless a cable ends in it.
    Two cables lying along each other into a crossing make it odd, and so they do where
    they part; between the two, the band may cross other cables (even regions, entered
    and left by the band). From each odd region, breadth first over edges
    ``CHAIN_WIDTH_RATIO`` wider than the other arms of their two regions, through even
    regions, to the nearest other odd region, at most ``MAX_CHAIN_EDGES`` edges.
    """
    lanes = {r: len(a) for r, a in arms_of.items()}
    for eid in double:
        for n in (g.edges[eid].u, g.edges[eid].v):
            if n in region_of:
                lanes[region_of[n]] += 1
    wide: dict[int, list[tuple[int, int]]] = {}  # region -> (edge, region at its far end)
    for eid, e in g.edges.items():
        ru, rv = region_of.get(e.u), region_of.get(e.v)
        if eid in internal or eid in double or ru is None or rv is None or ru == rv:
            continue
        others = [edge_halfwidth(g, g.edges[a[0]]) for r in (ru, rv) for a in arms_of[r]
                  if a[0] != eid]
        if others and edge_halfwidth(g, e) > CHAIN_WIDTH_RATIO * float(np.median(others)):
            wide.setdefault(ru, []).append((eid, rv))
            wide.setdefault(rv, []).append((eid, ru))
    out: set[int] = set()
    for start in sorted(lanes):
        if lanes[start] % 2 == 0:
            continue
        prev: dict[int, tuple[int, int]] = {start: (start, -1)}  # region -> (before, edge)
        frontier, found = [start], None
        for _ in range(MAX_CHAIN_EDGES):
            ahead = []
            for r in frontier:
                for eid, far in wide.get(r, []):
                    if far in prev or eid in out:
                        continue
                    prev[far] = (r, eid)
                    if lanes[far] % 2 == 1:
                        found = far
                        break
                    ahead.append(far)
                if found is not None:
                    break
            if found is not None:
                break
            frontier = ahead
        if found is None:
            continue
        lanes[start] += 1
        lanes[found] += 1
        r = found
        while r != start:
            r, eid = prev[r]
            out.add(eid)
    return out


def assign_lanes(pairs: list[tuple[Lane, Lane]], geoms: dict[Arm, ArmGeom],
                  double: set[int], bands: bool = False) -> list[tuple[Lane, Lane]]:
    """Give the two cables on a shared edge lanes by side: lane 0 on the left from u to v.

    ``bands``: also where two shared edges are paired twice (a band through a crossing).
    """
    out = []
    by_edge: dict[int, list[tuple[Lane, Lane]]] = {}
    through: dict[tuple[Arm, Arm], list[tuple[Lane, Lane]]] = {}
    for a, b in pairs:
        if a[0] in double and b[0] not in double:
            a, b = b, a
        if b[0] in double and a[0] not in double:
            by_edge.setdefault(b[0], []).append((a, b))
        elif bands and a[0] in double and b[0] in double:
            through.setdefault((min(a[:2], b[:2]), max(a[:2], b[:2])), []).append((a, b))
        else:
            out.append((a, b))
    for (x, y), got2 in through.items():
        if len(got2) != 2:
            out += got2
            continue
        # A band going on through a crossing: the cable on its left stays on its left. Lane 0
        # is the left one walking from u to v: into the region along x when it ends there at
        # v (side 1), out of it along y when y starts there (side 0).
        same = x[1] != y[1]
        out += [((x[0], x[1], c), (y[0], y[1], c if same else 1 - c)) for c in (0, 1)]
    for eid, got in by_edge.items():
        if len(got) != 2:
            out += got
            continue
        side = got[0][1][1]
        ref = geoms[(eid, side)]
        along = ref.out_dir if side == 0 else -ref.out_dir  # the edge's u -> v direction
        offs = [geoms[a[:2]].anchor - ref.anchor for a, _ in got]
        left = [float(along[0] * v[1] - along[1] * v[0]) for v in offs]
        if left[1] > left[0]:
            got.reverse()
        for copy, (a, _) in enumerate(got):
            out.append((a, (eid, side, copy)))
    return out


def through(pairs: list[tuple[Lane, Lane]], double: set[int]) -> set[int]:
    """Return the shared edges whose two lanes both go on along one other shared edge.

    There the band goes on through the crossing, each cable on its own side
    (``assign_lanes`` with ``bands``), so its lanes stay known by side.
    """
    count: dict[tuple[int, int], int] = {}
    for a, b in pairs:
        if a[0] in double and b[0] in double:
            key = (min(a[0], b[0]), max(a[0], b[0]))
            count[key] = count.get(key, 0) + 1
    return {eid for key, n in count.items() if n == 2 for eid in key}
