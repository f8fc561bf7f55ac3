"""Kisses: two cables touching side by side in a skeleton region, told from a crossing.

Two cables crossing at an angle t narrow their shared band to 1 / cos(t / 2) of one cable's
half width where they pass; two that only touch side by side never narrow that far. In a
region of two 3-way junctions joined by one inner edge whose band stays wider than that, the
pairing that crosses the cables over is the unlikely one (``detection.crossings`` charges it
``KISS_COST``).
"""

from __future__ import annotations

import itertools

import numpy as np

from detection.bending import angle
from detection.lanes import Arm, ArmGeom
from detection.skeleton import SkeletonGraph

#: Two cables that touch side by side (a kiss) make a band that never narrows to one cable's
#: width, where two crossing at the same angle t would, to 1 / cos(t / 2) of it: a band whose
#: narrowest half width passes that by this share of the arms' is a kiss (``kiss_pairs``).
KISS_EXCESS = 0.3

#: ... when the pairing that crosses over would cross at less than this angle (deg): cables
#: touch side by side only where they run nearly along each other, and a wider crossing's
#: band is widened by a blob filled in at the crossing (a wider X is no kiss).
KISS_MAX_DEG = 45.0

#: The cost (rad^2) of each pair that crosses over in a kiss.
KISS_COST = 0.5


def kiss_pairs(g: SkeletonGraph, region: list[int], arms: list[Arm],
                geoms: dict[Arm, ArmGeom], internal: set[int]) -> set[frozenset[Arm]]:
    """Return the arm pairs that cross over, when a region is two cables touching (a kiss).

    The region must be two 3-way junctions joined by one inner edge, each with an arm on
    either side of it. Two cables crossing at an angle t there pass each other where the band
    is 1 / cos(t / 2) times a cable's half width (t from the chords of the pairing that
    crosses over, below ``KISS_MAX_DEG``); two that touch side by side never narrow to that.
    When the inner edge's narrowest half width passes it by ``KISS_EXCESS`` of the arms' half
    width, the two pairs that cross from one side to the other are returned. Empty otherwise.
    """
    if len(region) != 2 or len(arms) != 4:
        return set()
    u, v = region
    inner = [e for i, e in g.edges.items() if i in internal and {e.u, e.v} == {u, v}]
    ends = [g.edges[a[0]].end_node(a[1]) for a in arms]
    if len(inner) != 1 or sorted(ends) != sorted([u, u, v, v]):
        return set()
    axis = g.nodes[v].rc - g.nodes[u].rc
    side = {}
    for a, n in zip(arms, ends, strict=True):
        off = geoms[a].anchor - g.nodes[n].rc
        side[a] = axis[0] * off[1] - axis[1] * off[0] > 0.0
    if any(sum(side[a] for a, n in zip(arms, ends, strict=True) if n == j) != 1 for j in (u, v)):
        return set()
    over = [(a, b) for a, b in itertools.combinations(arms, 2)
            if g.edges[a[0]].end_node(a[1]) != g.edges[b[0]].end_node(b[1]) and side[a] != side[b]]
    chords = [geoms[b].anchor - geoms[a].anchor for a, b in over]
    t = angle(chords[0], chords[1])
    t = min(t, np.pi - t)
    if t >= np.deg2rad(KISS_MAX_DEG):
        return set()
    hw = float(np.median([geoms[a].halfwidth for a in arms]))
    waist = float(g.halfwidth_along(inner[0].rc).min()) / max(hw, 1e-9)
    if waist - 1.0 / np.cos(t / 2.0) <= KISS_EXCESS:
        return set()
    return {frozenset(p) for p in over}
