"""Resolve cable crossings per blob: cut the skeleton in each crossing region, pair all its arms.

After mBEST (Choi et al., 2023). A thick crossing shows up in the skeleton as a cluster of
junctions joined by short edges (an X at a shallow angle is split into two 3-way junctions,
three cables over one blob give several, a hole from an occluder gives a small ring). Each
cluster is one *crossing region* (``detection.regions``): the union of discs around its
junctions, of radius the distance transform there (the blob's half size) plus ``trim_factor``
cable widths. The skeleton inside a region is thrown away; every edge that leaves it is an
*arm*, anchored where it leaves the region, with its direction (and curvature) fitted outside
the region. Two 3-way junctions a few widths apart are the halves of one X only when their
other arms splay away from each other; otherwise the edge between them is a cable between two
crossings, each paired on its own. All arms of a region are paired at once, by the least total
bending energy (that of the cubic joining two arms, from the turns off each arm's heading onto
the chord between the anchors and off it into the other arm, the chord expected turned by a
bending arm's curvature; an arc costs less than an S) plus a width term, plus the share of that
cubic off the mask (a cable lies on the mask; two crossings merged into one region leave
background between them that a wrong pairing cuts across); an arm may stay unpaired (a cable
ends in the blob, or a T). An edge much wider than the arms around it carries two cables side
by side: two lanes (``detection.lanes``; an end branch beyond the image border is anchored at
the border when the region covers it). The two ends of one edge (a loop of cable through its
own crossing) are never paired with each other when the region has other arms, so the loop's
cable passes the crossing twice; such an arm is expected to keep bending further than others
(``LOOP_CURVE_TURN``). With ``routes``, a pairing may instead follow the region's own skeleton
from arm to arm when that bends less than the cubic (round a loop's eye that the cubic cuts
across, or through two crossings merged into one region), and its cable is then traced along
it. With ``kisses``, two cables that touch side by side (a band that never narrows to what two
crossing at its shallow angle would) pay more for the pairing that crosses them over. A shallow
self-crossing that thinning splits into a *lens* (two 3-way junctions joined by the loop and by
the stretch the two passes share) is resolved first, as one cable along the shared stretch,
round the loop and along it again.
Coordinates are ``rc`` (row, col) pixels, float64.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from detection.bending import (
    MAX_CURVE_TURN,
    arclen,
    fit_direction,
    off_mask,
    path_bending,
    turn_cost,
    width_cost,
)
from detection.kisses import KISS_COST, kiss_pairs
from detection.lanes import Arm, ArmGeom, Lane, assign_lanes, shared_edges, through
from detection.regions import cut_arm, find_regions
from detection.skeleton import END, SkeletonGraph, edge_halfwidth, oriented

FloatArray = npt.NDArray[np.float64]

#: The cost (rad^2) of leaving an arm unpaired.
UNPAIRED_COST = 1.2

#: The cost (rad^2) of leaving unpaired an arm whose edge returns to the same region (a loop).
LOOP_UNPAIRED_COST = 4.0

#: A lens whose edges are at least this share of its outer arms' width is a cable's loop.
LENS_WIDTH_RATIO = 0.75

#: The cost (rad^2) of a pairing whose joining cubic lies wholly off the mask (a real
#: cable lies on it); a tenth off costs about a 70 degree turn.
OFF_MASK_WEIGHT = 16.0

#: The largest turn (rad) that the curvature of a loop's arm (its edge returns to the region)
#: may bring to the chord of a pairing: a loop keeps bending (``MAX_CURVE_TURN`` elsewhere).
LOOP_CURVE_TURN = 1.2

#: A route through a region's skeleton whose median half width passes this many times that
#: of the two arms runs along a band of two cables (its skeleton lies between them): not taken.
ROUTE_WIDTH_RATIO = 1.3

#: Regions with more arms than this are paired greedily instead of exactly.
MAX_EXACT_ARMS = 10



@dataclass
class Resolution:
    """The pairing of every crossing region of a graph.

    Attributes:
        link: lane -> the lane it continues into, both ways.
        geoms: the geometry of every arm of every region.
        conf: lane -> the confidence (0.5-1) of its region's pairing.
        dropped: ids of the edges inside regions (removed from the graph).
        lanes: edge id -> how many cables run along it (1, or 2 on a shared edge).
        sided: the shared edges whose lanes are known by side (each end a Y of three arms, or
            a free end), so that each lane can be moved onto its cable's centre.
        regions: the lanes of each region's arms, as paired (lenses left out).
        routes: (lane, lane) -> the (K, 2) rc skeleton from the first lane's anchor to the
            second's, for the paired lanes whose cable follows the region's skeleton.
    """

    link: dict[Lane, Lane]
    geoms: dict[Arm, ArmGeom]
    conf: dict[Lane, float]
    dropped: set[int]
    lanes: dict[int, int]
    sided: set[int]
    regions: list[list[Lane]] = field(default_factory=list)
    routes: dict[tuple[Lane, Lane], FloatArray] = field(default_factory=dict)


def matchings(k: int, forbid: set[frozenset[int]]) -> list[list[tuple[int, int]]]:
    """Return every matching of arms 0..k-1 (any number left unpaired), no forbidden pair."""
    out: list[list[tuple[int, int]]] = []

    def rec(free: list[int], cur: list[tuple[int, int]]) -> None:
        if len(free) < 2:
            out.append(list(cur))
            return
        first, rest = free[0], free[1:]
        rec(rest, cur)
        for j in rest:
            if frozenset((first, j)) in forbid:
                continue
            cur.append((first, j))
            rec([x for x in rest if x != j], cur)
            cur.pop()

    rec(list(range(k)), [])
    return out


def pair_costs(arms: list[Lane], geoms: dict[Arm, ArmGeom], double: set[int],
               cubic: bool = True, dt: npt.NDArray[np.float32] | None = None,
               routes: dict[tuple[Arm, Arm], float] | None = None,
               loop_turn: float = MAX_CURVE_TURN) -> FloatArray:
    """Return the (k, k) cost (rad^2) of joining each two of ``k`` arms: bending plus width.

    With the mask's (H, W) distance transform ``dt``, a joining curve that runs over
    background costs ``OFF_MASK_WEIGHT`` times the share of it off the mask: a cable lies
    on the mask. Even a pixel or two off counts: a path a little outside a long merged
    region is still more often wrong than right. ``routes``: the bending of the region's
    skeleton between two arms, taken where it is less than the cubic's cost. ``loop_turn``:
    the curvature cap (rad) of ``turn_cost`` for the arms of an edge that returns to the
    region (a loop), ``MAX_CURVE_TURN`` for the others.
    """
    k = len(arms)
    gs = [geoms[a[:2]] for a in arms]
    # An edge two cables share is about twice as wide as either.
    hws = [gm.halfwidth / (2.0 if a[0] in double else 1.0) for a, gm in zip(arms, gs, strict=True)]
    loops = _loop_arms(arms)
    cost = np.full((k, k), np.inf)
    for i, j in itertools.combinations(range(k), 2):
        a, b = arms[i][:2], arms[j][:2]
        c = joint_cost(gs[i], gs[j], cubic, dt, loop_turn if a in loops else MAX_CURVE_TURN,
                       loop_turn if b in loops else MAX_CURVE_TURN)
        if routes is not None:
            c = min(c, routes.get((a, b), np.inf))
        cost[i, j] = cost[j, i] = c + width_cost(hws[i], hws[j])
    return cost


def _loop_arms(arms: list[Lane]) -> set[Arm]:
    """Return the arms whose edge has both ends among ``arms`` (a loop through the region)."""
    sides: dict[int, set[int]] = {}
    for eid, side, _ in arms:
        sides.setdefault(eid, set()).add(side)
    return {a[:2] for a in arms if len(sides[a[0]]) == 2}


def joint_cost(ga: ArmGeom, gb: ArmGeom, cubic: bool, dt: npt.NDArray[np.float32] | None,
               cap_a: float = MAX_CURVE_TURN, cap_b: float = MAX_CURVE_TURN) -> float:
    """Return the cost (rad^2) of the cubic joining arm ``ga`` to arm ``gb``: its bending
    (``turn_cost``, curvature caps ``cap_a`` and ``cap_b``) and, with the mask's distance
    transform ``dt``, ``OFF_MASK_WEIGHT`` times its share off the mask."""
    c = turn_cost(ga.anchor, -ga.out_dir, gb.anchor, gb.out_dir, -ga.curvature,
                  gb.curvature, cubic=cubic, caps=(cap_a, cap_b))
    if dt is not None:
        c += OFF_MASK_WEIGHT * off_mask(dt, ga.anchor, -ga.out_dir, gb.anchor, gb.out_dir)
    return c


def _pair(arms: list[Lane], geoms: dict[Arm, ArmGeom], double: set[int],
          cubic: bool = True, dt: npt.NDArray[np.float32] | None = None,
          routes: dict[tuple[Arm, Arm], float] | None = None,
          loop_turn: float = MAX_CURVE_TURN,
          crossover: set[frozenset[Arm]] | None = None) -> tuple[list[tuple[Lane, Lane]], float]:
    """Pair arms by least total bending plus width cost; return the pairs and a confidence.

    ``dt``, ``routes``, ``loop_turn``: as in ``pair_costs``. ``crossover``: the arm pairs
    that would cross over in a kiss (``kisses.kiss_pairs``); each costs ``KISS_COST`` more.
    """
    k = len(arms)
    forbid = set()
    if k > 2:
        forbid = {frozenset((i, j)) for i, j in itertools.combinations(range(k), 2)
                  if arms[i][0] == arms[j][0]}
    cost = pair_costs(arms, geoms, double, cubic, dt, routes, loop_turn)
    for i, j in itertools.combinations(range(k), 2):
        if crossover and frozenset((arms[i][:2], arms[j][:2])) in crossover:
            cost[i, j] = cost[j, i] = cost[i, j] + KISS_COST
    if k > MAX_EXACT_ARMS:
        return _greedy(arms, cost, forbid), 0.5
    options = matchings(k, forbid)
    if not options:
        return [], 1.0
    # An arm of an edge that starts and ends in this region (a loop of cable through its own
    # crossing) has no free end: leaving it unpaired would make the loop a cable of its own.
    sides: dict[int, set[int]] = {}
    for eid, side, _ in arms:
        sides.setdefault(eid, set()).add(side)
    free = np.array([LOOP_UNPAIRED_COST if len(sides[a[0]]) == 2 else UNPAIRED_COST
                     for a in arms])
    total_free = float(free.sum())
    totals = sorted((sum(cost[i, j] - free[i] - free[j] for i, j in mt) + total_free, idx)
                    for idx, mt in enumerate(options))
    best = options[totals[0][1]]
    margin = totals[1][0] - totals[0][0] if len(totals) > 1 else np.pi
    conf = 0.5 + 0.5 * float(np.clip(margin, 0.0, 1.0))
    return [(arms[i], arms[j]) for i, j in best], conf


def _routes(g: SkeletonGraph, arms: list[Arm], geoms: dict[Arm, ArmGeom], members: set[int],
            internal: set[int]) -> dict[tuple[Arm, Arm], FloatArray]:
    """Return the (K, 2) rc skeleton between every two arms' anchors through their region.

    From one anchor back along its edge to the region's junction, the shortest way along the
    edges inside the region, and out along the other arm's edge to its anchor. A route whose
    median half width passes ``ROUTE_WIDTH_RATIO`` times the arms' runs along a band of two
    cables, and is left out.
    """
    adj: dict[int, list[tuple[int, int, float]]] = {n: [] for n in members}
    for eid in internal:
        e = g.edges[eid]
        if e.u != e.v and e.u in members and e.v in members:
            adj[e.u].append((eid, e.v, e.length))
            adj[e.v].append((eid, e.u, e.length))
    out: dict[tuple[Arm, Arm], FloatArray] = {}
    for a in arms:
        start = g.edges[a[0]].end_node(a[1])
        dist, back = {start: 0.0}, {}
        heap = [(0.0, start)]
        while heap:
            d, n = heapq.heappop(heap)
            if d > dist[n]:
                continue
            for eid, m, length in adj[n]:
                if d + length < dist.get(m, np.inf):
                    dist[m] = d + length
                    back[m] = (eid, n)
                    heapq.heappush(heap, (dist[m], m))
        pa = oriented(g.edges[a[0]], a[1])
        head = pa[: int(np.searchsorted(arclen(pa), geoms[a].trim_px)) + 1][::-1]
        for b in arms:
            if b[0] == a[0] or (b, a) in out or g.edges[b[0]].end_node(b[1]) not in dist:
                continue
            mid, n = [], g.edges[b[0]].end_node(b[1])
            while n != start:
                eid, prev = back[n]
                e = g.edges[eid]
                mid.append(e.rc if e.u == prev else e.rc[::-1])
                n = prev
            pb = oriented(g.edges[b[0]], b[1])
            tail = pb[: int(np.searchsorted(arclen(pb), geoms[b].trim_px)) + 1]
            route = np.concatenate([q for q in (head, *mid[::-1], tail) if len(q)])
            hw = 0.5 * (geoms[a].halfwidth + geoms[b].halfwidth)
            if float(np.median(g.halfwidth_along(route))) <= ROUTE_WIDTH_RATIO * hw:
                out[(a, b)], out[(b, a)] = route, route[::-1]
    return out


def _greedy(arms: list[Lane], cost: FloatArray, forbid: set[frozenset[int]]) -> list[
        tuple[Lane, Lane]]:
    cands = sorted((float(cost[i, j]), i, j) for i, j in itertools.combinations(range(len(arms)), 2)
                   if frozenset((i, j)) not in forbid and cost[i, j] < 2 * UNPAIRED_COST)
    used: set[int] = set()
    out = []
    for _, i, j in cands:
        if i not in used and j not in used:
            used |= {i, j}
            out.append((arms[i], arms[j]))
    return out


def _lens_arm(g: SkeletonGraph, arm: Arm, centre: FloatArray, radius: float,
              fit_factor: float) -> ArmGeom:
    """Cut an arm at a lens junction; an end branch wholly inside is anchored at its tip."""
    hw = edge_halfwidth(g, g.edges[arm[0]])
    geom = cut_arm(g, arm, centre[None, :], np.array([radius]), hw, fit_factor)
    if geom is not None:
        return geom
    pts = oriented(g.edges[arm[0]], arm[1])
    return ArmGeom(anchor=pts[-1], out_dir=fit_direction(pts), trim_px=float(arclen(pts)[-1]),
                   halfwidth=hw)


def _is_stub(g: SkeletonGraph, eid: int) -> bool:
    """Return whether edge ``eid`` is an end branch no longer than its width."""
    e = g.edges[eid]
    ends = g.nodes[e.u].kind == END or g.nodes[e.v].kind == END
    return ends and e.length <= 2.0 * edge_halfwidth(g, e)


def _side_at(g: SkeletonGraph, eid: int, n: int) -> int:
    """Return the side (0 at ``u``, 1 at ``v``) of edge ``eid`` that ends at node ``n``."""
    return 0 if g.edges[eid].u == n else 1


def _turn(geom: dict[Arm, ArmGeom], x: Arm, y: Arm) -> float:
    """Return the bending (rad^2) of coming in along arm ``x`` and leaving along arm ``y``."""
    gx, gy = geom[x], geom[y]
    return turn_cost(gx.anchor, -gx.out_dir, gy.anchor, gy.out_dir)


def _resolve_lenses(g: SkeletonGraph, regions: list[list[int]], rad: dict[int, float],
                    skip: set[int], res: Resolution, fit_factor: float) -> set[int]:
    """Resolve lenses: two 3-way junctions joined by two edges of the full cable width.

    A cable crossing itself at a shallow angle (or running into a tight loop) shows as a
    lens: it comes in at one junction, runs the shared stretch ``s``, goes round the loop
    ``l`` back and along ``s`` again, and leaves at the other junction. ``s`` gets two lanes;
    of the two edges, ``s`` is the one the other three arms join most smoothly. A lens of
    edges thinner than the outer arms (a tip's short blob of a stub not counted) is a hole in
    the cable and is left to the regions. The two junctions may be
    two regions of one node each, or one region of the two (its inner edge is then kept).
    Links, geometry and lanes are written to ``res``.

    Returns:
        The ids of the junctions resolved; their regions are not paired again.
    """
    deg = g.degrees()
    single = {reg[0] for reg in regions if len(reg) == 1 and deg[reg[0]] == 3}
    pairs = {frozenset(reg) for reg in regions if len(reg) == 2 and all(deg[n] == 3 for n in reg)}
    by_pair: dict[frozenset[int], list[int]] = {}
    for eid, e in g.edges.items():
        if e.u == e.v:
            continue
        key = frozenset((e.u, e.v))
        if key in pairs or (eid not in skip and e.u in single and e.v in single):
            by_pair.setdefault(key, []).append(eid)
    done: set[int] = set()
    for pair, eids in sorted(by_pair.items(), key=lambda kv: sorted(kv[1])):
        if len(eids) != 2 or pair & done or any(i in skip - res.dropped for i in eids):
            continue
        j0, j1 = sorted(pair)
        outer = []
        for j in (j0, j1):
            rest = [(i, sd) for i, sd in g.incident(j) if i not in eids]
            outer.append(rest[0] if len(rest) == 1 else None)
        o0, o1 = outer
        if o0 is None or o1 is None or o0[0] == o1[0] or o0[0] in skip or o1[0] in skip:
            continue
        hw_in = min(edge_halfwidth(g, g.edges[i]) for i in eids)
        # A tip just past the crossing is a blob no longer than it is wide: its width says
        # nothing of the cable's.
        body = [o for o in (o0, o1) if not _is_stub(g, o[0])] or [o0, o1]
        hw_out = max(edge_halfwidth(g, g.edges[o[0]]) for o in body)
        if hw_in < LENS_WIDTH_RATIO * hw_out:
            continue
        geom: dict[Arm, ArmGeom] = {}
        for arm, j in [(o0, j0), (o1, j1)] + [((i, _side_at(g, i, j)), j)
                                              for i in eids for j in (j0, j1)]:
            geom[arm] = _lens_arm(g, arm, g.nodes[j].rc, rad[j], fit_factor)
        costs = []
        for sh, lo in (eids, eids[::-1]):
            s0, s1 = (sh, _side_at(g, sh, j0)), (sh, _side_at(g, sh, j1))
            l0, l1 = (lo, _side_at(g, lo, j0)), (lo, _side_at(g, lo, j1))
            turns = [_turn(geom, x, y) for x, y in ((o0, s0), (l0, s0), (s1, l1), (s1, o1))]
            costs.append((sum(turns), sh, lo))
        costs.sort()
        _, sh, lo = costs[0]
        conf = 0.5 + 0.5 * float(np.clip(costs[1][0] - costs[0][0], 0.0, 1.0))
        s0l, s1l = _side_at(g, sh, j0), _side_at(g, sh, j1)
        links = [((o0[0], o0[1], 0), (sh, s0l, 0)),
                 ((sh, s1l, 0), (lo, _side_at(g, lo, j1), 0)),
                 ((lo, _side_at(g, lo, j0), 0), (sh, s0l, 1)),
                 ((sh, s1l, 1), (o1[0], o1[1], 0))]
        for a, b in links:
            res.link[a], res.link[b] = b, a
            res.conf[a] = res.conf[b] = conf
        res.geoms.update(geom)
        res.dropped -= set(eids)
        res.lanes[sh] = 2
        done |= {j0, j1}
    return done


def resolve(g: SkeletonGraph, *, trim_factor: float, fit_factor: float, merge_factor: float,
            default_hw: float, cubic: bool = True, mask_pairing: bool = False,
            chains: bool = False, loop_turn: float = MAX_CURVE_TURN,
            routes: bool = False, kisses: bool = False) -> Resolution:
    """Find the crossing regions of ``g``, cut them out and pair their arms.

    ``cubic``: pairings cost the joining cubic's bending (:func:`turn_cost`);
    ``mask_pairing``: and the share of that cubic off the mask (``pair_costs``);
    ``chains``: two cables may share a chain of edges through crossings (``_chains``);
    ``loop_turn``: the curvature cap of a loop's arms (``pair_costs``);
    ``routes``: a pairing may follow the region's skeleton (``_routes``), kept in
    ``Resolution.routes`` where it does;
    ``kisses``: in two cables touching side by side, crossing over costs more
    (``kisses.kiss_pairs``).

    The edges inside regions (and end branches wholly inside one) are removed from ``g``.
    """
    regions, rad, internal = find_regions(g, trim_factor=trim_factor,
                                          merge_factor=merge_factor, default_hw=default_hw)
    double = shared_edges(g, regions, internal, chains)
    res = Resolution(link={}, geoms={}, conf={}, dropped=set(internal),
                     lanes={eid: 2 if eid in double else 1 for eid in g.edges}, sided=set(double))
    done = _resolve_lenses(g, regions, rad, internal | double, res, fit_factor)
    for region in regions:
        if region[0] in done:
            continue
        members = set(region)
        centres = np.array([g.nodes[n].rc for n in region])
        radii = np.array([rad[n] for n in region])
        arms: list[Arm] = []
        for eid, e in g.edges.items():
            if eid in internal:
                continue
            for side in (0, 1):
                if e.end_node(side) in members:
                    arms.append((eid, side))
        kept: list[Lane] = []
        for arm in arms:
            hw = edge_halfwidth(g, g.edges[arm[0]])
            geom = cut_arm(g, arm, centres, radii, hw, fit_factor)
            if geom is None:
                res.dropped.add(arm[0])
                continue
            res.geoms[arm] = geom
            kept += [(arm[0], arm[1], c) for c in range(res.lanes[arm[0]])]
        res.regions.append(kept)
        if len(kept) < 2:
            res.sided -= {a[0] for a in arms} if len(arms) != 3 else set()
            continue
        dt = g.dt if mask_pairing else None
        # Above MAX_EXACT_ARMS a region is paired greedily, and its routes cost the most.
        ways = _routes(g, sorted({a[:2] for a in kept}), res.geoms, members,
                       internal) if routes and len(kept) <= MAX_EXACT_ARMS else {}
        bends = {ab: path_bending(r, 0.5 * (res.geoms[ab[0]].halfwidth
                                            + res.geoms[ab[1]].halfwidth))
                 for ab, r in ways.items()}
        over = kiss_pairs(g, region, [a[:2] for a in kept], res.geoms,
                           internal) if kisses and not double & {a[0] for a in kept} else set()
        pairs, conf = _pair(kept, res.geoms, double, cubic, dt, bends, loop_turn, over)
        assigned = assign_lanes(pairs, res.geoms, double, chains)
        if len(arms) != 3:  # beyond a Y, a cable may cross over before it takes its lane
            res.sided -= {a[0] for a in arms} - (through(assigned, double) if chains else set())
        loops = _loop_arms(kept)
        for a, b in assigned:
            res.link[a], res.link[b] = b, a
            res.conf[a] = res.conf[b] = conf
            ab = (a[:2], b[:2])
            if ab in ways and bends[ab] < joint_cost(
                    res.geoms[ab[0]], res.geoms[ab[1]], cubic, dt,
                    loop_turn if ab[0] in loops else MAX_CURVE_TURN,
                    loop_turn if ab[1] in loops else MAX_CURVE_TURN):
                # the cable follows the skeleton, as costed in the pairing, not the cubic
                res.routes[(a, b)], res.routes[(b, a)] = ways[ab], ways[ab[::-1]]
    for eid in res.dropped:
        g.edges.pop(eid, None)
        res.lanes.pop(eid, None)
    return res
