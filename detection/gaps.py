"""Join traced paths across gaps: cut them at Vs round a hidden crossing, bridge aligned ends.

An occluder (a tunnel, a component) hides a stretch of cable, and the tracer's paths
(``Strand``) end on either side of it: ends whose positions and directions line up are bridged,
least bending first, straight or along a smooth arc (``bridge``). Where an occluder sits on an
acute crossing, the blob's wedges join the arms round the hole in V pairs and leave no end at
the gap: such a path is cut at its V first (``split_vs``), and its halves are bridged.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.cluster.hierarchy import DisjointSet

from detection.bending import angle as _angle
from detection.bending import arclen as _arclen
from detection.bending import fit_direction as _fit_direction
from detection.bending import hermite as _hermite
from detection.bending import on_mask_share
from detection.skeleton import SkeletonGraph

FloatArray = npt.NDArray[np.float64]


@dataclass
class Strand:
    """A path under construction: (K, 2) rc points and its confidence factors."""

    rc: FloatArray
    factors: list[float]
    closed: bool = False


def _end_geom(rc: FloatArray, at_start: bool, fit_px: float,
              trim_px: float) -> tuple[FloatArray, FloatArray]:
    """Return a path's end point and the unit direction out of the path there.

    The last ``trim_px`` are skipped: a skeleton cut by an occluder curls towards a corner.
    """
    pts = rc if at_start else rc[::-1]
    s = _arclen(pts)
    i = min(int(np.searchsorted(s, trim_px)), len(pts) - 1)
    seg = pts[(s >= s[i]) & (s <= s[i] + max(fit_px, 3.0))]
    if len(seg) < 2:
        seg = pts[:2]
    return pts[i], -_fit_direction(seg)


def _cut(rc: FloatArray, at_start: bool, trim_px: float) -> FloatArray:
    """Drop the first (or last) ``trim_px`` of arc length of a path."""
    s = _arclen(rc)
    if at_start:
        out: FloatArray = rc[s >= min(trim_px, float(s[-1]))]
        return out
    return rc[s <= max(float(s[-1]) - trim_px, 0.0)]


def _gap_cost(pa: FloatArray, da: FloatArray, pb: FloatArray, db: FloatArray, slack: float,
              max_gap: float, max_turn: float, trimmed: float = 0.0) -> float | None:
    """Return the cost of bridging end a (at pa, pointing out along da) to end b, or None.

    ``slack`` (px, the two half widths) is forgiven in the gap and in the sideways offsets:
    an occluder's edge cuts a cable obliquely, which moves the skeleton end across the cable.
    ``trimmed`` (px) was cut from the two ends, or lies on the mask, and does not count in
    the gap either.

    A straight bridge turns at most ``max_turn`` at either end. A curved one (the cable bends
    under the occluder) may turn up to twice that in all when it is a smooth arc: both ends
    turn the same way, by about half the total each, on a radius of at least one cable width
    (``slack``); it costs its bending, plus the asymmetry of the two turns.
    """
    chord = pb - pa
    dist = float(np.hypot(*chord))
    gap = max(0.0, dist - slack - trimmed)
    if gap > max_gap:
        return None
    turn = _angle(da, -db)
    if turn > 2.0 * max_turn:
        return None
    offs, sides = [], []
    for d, sign in ((da, 1.0), (db, -1.0)):
        ahead = sign * float(np.dot(d, chord))
        cross = sign * float(d[0] * chord[1] - d[1] * chord[0])
        if ahead < -slack:
            return None
        off = float(np.arctan2(max(0.0, abs(cross) - slack), max(ahead, 1.0)))
        offs.append(off)
        sides.append(np.sign(cross) if abs(cross) > slack else 0.0)
    if turn <= max_turn and max(offs) <= max_turn:
        cost = turn**2 + offs[0] ** 2 + offs[1] ** 2
    else:
        # A curved gap: a circular arc of total turn ``turn`` meets its chord at turn / 2.
        radius = dist / max(2.0 * np.sin(turn / 2.0), 1e-6)
        same_way = sides[0] * sides[1] <= 0  # with ``sign`` above, an arc gives opposite signs
        asym = abs(offs[0] - offs[1])
        if not same_way or radius < slack or asym > 0.5 * max_turn or max(offs) > max_turn:
            return None
        cost = 0.5 * turn**2 + asym**2
    return cost + 0.5 * (gap / max_gap) ** 2


def bridge(pieces: list[Strand], g: SkeletonGraph, *, max_gap_px: float,
           max_gap_angle_deg: float, fit_factor: float,
           gap_over_mask: bool, cover: npt.NDArray[np.bool_] | None = None) -> list[Strand]:
    """Join path ends that line up across gaps up to ``max_gap_px``, least bending first.

    The keywords are those of ``trace.TraceParams``; closed paths are passed on as they are.
    ``cover``: (H, W) bool, the mask and the pixels that may hide a cable; with it a gap's
    stretch over them does not count (as ``gap_over_mask`` the mask's).
    """
    open_idx = [i for i, pc in enumerate(pieces) if not pc.closed]
    if len(open_idx) < 2 or max_gap_px <= 0:
        return pieces
    max_turn = np.deg2rad(max_gap_angle_deg)
    ends: list[tuple[int, int, FloatArray, FloatArray, float]] = []  # piece, end, pos, dir, hw
    trim: dict[int, float] = {}
    for i in open_idx:
        hw = float(np.median(g.halfwidth_along(pieces[i].rc)))
        fit = max(8.0, fit_factor * 2.0 * hw)
        trim[i] = min(1.5 * hw, 0.2 * float(_arclen(pieces[i].rc)[-1]))
        for which in (0, 1):
            pos, d = _end_geom(pieces[i].rc, which == 0, fit, trim[i])
            ends.append((i, which, pos, d, hw))
    out_dir = {(i, w): d for i, w, _, d, _ in ends}
    cands = []
    for (ia, wa, pa, da, ha), (ib, wb, pb, db, hb) in itertools.combinations(ends, 2):
        if ia == ib:
            continue
        hidden = trim[ia] + trim[ib]
        if (gap_over_mask or cover is not None) and _angle(da, -db) <= 2.0 * max_turn:
            # (else no bridge anyway)
            # on the mask, the cable's way bends with the bridge; under a cover it is not
            # seen: the chord only
            if gap_over_mask:
                hidden = max(hidden, _on_mask(g.dt, pa, pb, da, db))
            if cover is not None:
                hidden = max(hidden, _on_mask(cover, pa, pb))
        cost = _gap_cost(pa, da, pb, db, ha + hb, max_gap_px, max_turn, hidden)
        if cost is not None:
            cands.append((cost, float(np.hypot(*(pb - pa))), ia, wa, ib, wb))
    cands.sort(key=lambda c: c[0])
    chains = DisjointSet(range(len(pieces)))  # each end joins at most once, no cycle
    joined: dict[tuple[int, int], tuple[int, int, float]] = {}
    for cost, gap, ia, wa, ib, wb in cands:
        if (ia, wa) in joined or (ib, wb) in joined or chains.connected(ia, ib):
            continue
        chains.merge(ia, ib)
        f = float(np.clip(1.0 - 0.3 * gap / max_gap_px - 0.15 * cost, 0.3, 1.0))
        joined[(ia, wa)] = (ib, wb, f)
        joined[(ib, wb)] = (ia, wa, f)
    if not joined:
        return pieces
    for (i, which) in joined:
        pieces[i].rc = _cut(pieces[i].rc, which == 0, trim[i])
    out = [pc for i, pc in enumerate(pieces) if pc.closed]
    done: set[int] = set()
    for i in open_idx:
        if i in done:
            continue
        # Walk to one free end of this chain of pieces, then along it.
        cur, end_in = i, 0
        seen = {i}
        while (cur, end_in) in joined:
            nb, nbw, _ = joined[(cur, end_in)]
            if nb in seen:
                break
            seen.add(nb)
            cur, end_in = nb, 1 - nbw
        # Now (cur, end_in) is a free end; traverse from it.
        parts: list[FloatArray] = []
        factors: list[float] = []
        start_end = end_in
        prev_dir = np.zeros(2)
        while True:
            done.add(cur)
            pts = pieces[cur].rc if start_end == 0 else pieces[cur].rc[::-1]
            factors += pieces[cur].factors
            if parts:  # leave the previous piece along its end direction, enter this one
                d_in = -out_dir[(cur, start_end)]
                parts.append(_hermite(parts[-1][-1], prev_dir, pts[0], d_in))
            parts.append(pts)
            far = (cur, 1 - start_end)
            prev_dir = out_dir.get(far, np.zeros(2))
            if far not in joined:
                break
            nb, nbw, f = joined[far]
            if nb in done:
                break
            factors.append(f)
            cur, start_end = nb, nbw
        out.append(Strand(rc=np.concatenate([q for q in parts if len(q)]), factors=factors))
    return out


def _on_mask(dt: npt.NDArray[np.float32] | npt.NDArray[np.bool_], a: FloatArray,
             b: FloatArray, da: FloatArray | None = None, db: FloatArray | None = None
             ) -> float:
    """Return how much (px) of the gap from rc ``a`` to rc ``b`` lies on the mask: the length
    of the straight segment on it; with the ends' directions out of their paths (``da``,
    ``db``), the more of that and of the distance less the background along the cubic the
    bridge draws (a cable bending through a crossing to a gap beyond it leaves the mask later
    than the chord does).

    ``dt`` is the mask's (H, W) distance transform, 0 on the background, or the mask itself.
    """
    length = float(np.hypot(*(b - a)))
    t = np.linspace(0.0, 1.0, max(2, int(np.ceil(length)) + 1))[:, None]
    chord = on_mask_share(dt, a + t * (b - a)) * length
    if da is None or db is None:
        return chord
    pts = _hermite(a, da, b, -db)
    if len(pts) < 2:
        return chord
    curve = np.concatenate([a[None, :], pts, b[None, :]])
    off = (1.0 - on_mask_share(dt, curve)) * float(_arclen(curve)[-1])
    return max(chord, length - off)


#: A V round a hole (``split_vs``): the path turns by over this many degrees ...
V_TURN_DEG = 90.0
#: ... between points this many cable widths before and after the vertex ...
V_WINDOW = 1.5
#: ... and its legs move apart over this many windows either side (``_legs_part``).
V_LEGS = 4


def split_vs(pieces: list[Strand], g: SkeletonGraph) -> list[Strand]:
    """Cut open paths at their Vs round a hole: two cables joined round a hidden crossing."""
    out: list[Strand] = []
    for pc in pieces:
        if pc.closed or len(pc.rc) < 10:
            out.append(pc)
            continue
        win = V_WINDOW * 2.0 * float(np.median(g.halfwidth_along(pc.rc)))
        cuts = sorted(k for k in _kinks(pc.rc, win) if _legs_part(pc.rc, k, win))
        if not cuts:
            out.append(pc)
            continue
        bounds = [0, *cuts, len(pc.rc) - 1]
        out += [Strand(rc=pc.rc[a:b + 1], factors=list(pc.factors))
                for a, b in itertools.pairwise(bounds) if b - a >= 2]
    return out


def _kinks(rc: FloatArray, win: float) -> list[int]:
    """Return the indices of a (K, 2) rc path's turns over ``V_TURN_DEG`` within ``win`` px."""
    s = _arclen(rc)
    if float(s[-1]) < 4.0 * win:
        return []
    i0 = np.searchsorted(s, s - win).clip(0, len(s) - 1)
    i1 = np.searchsorted(s, s + win).clip(0, len(s) - 1)
    d0 = rc - rc[i0]
    d1 = rc[i1] - rc
    n0 = np.hypot(*d0.T) + 1e-9
    n1 = np.hypot(*d1.T) + 1e-9
    turn = np.degrees(np.arccos(np.clip(np.sum(d0 * d1, axis=1) / (n0 * n1), -1.0, 1.0)))
    turn[(s < win) | (s > s[-1] - win)] = 0.0
    out: list[int] = []
    while True:
        k = int(np.argmax(turn))
        if turn[k] < V_TURN_DEG:
            return out
        out.append(k)
        turn[np.abs(s - s[k]) < 2.0 * win] = 0.0


def _legs_part(rc: FloatArray, k: int, win: float) -> bool:
    """Say whether the legs of the turn at ``rc[k]`` move apart at every step of ``win`` px.

    Steps up to ``V_LEGS`` windows, as far as both legs go: the legs of a tight loop come
    back together at its own crossing, two cables joined round a hidden crossing go apart.
    """
    s = _arclen(rc)
    steps = np.arange(1, V_LEGS + 1) * win
    a = np.searchsorted(s, s[k] - steps)
    b = np.searchsorted(s, s[k] + steps)
    both = (s[k] - steps >= 0.0) & (s[k] + steps <= s[-1])
    sep = np.hypot(*(rc[a[both]] - rc[b[both]]).T)
    return len(sep) >= 2 and bool(np.all(np.diff(sep) > 0.0))  # legs of a window: no test
