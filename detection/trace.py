"""Trace cable centrelines in a binary mask: skeleton graph, least-bending crossings, gaps.

After mBEST (Choi et al., 2023): at a junction the branches are paired so that the total
bending is least, so each cable goes straight through the crossings, and a cable crossing
itself stays one path. Two cables lying side by side on one stretch of skeleton each get a
lane, moved onto their own centre. End points whose positions and directions line up are
bridged (``detection.gaps``), so a cable hidden under a tunnel or a component comes back
whole; a cable leaving the image at a shallow angle is followed straight on to where its
centre leaves; a cable that ends in a crossing is run on to its tip when that sticks out
beyond the cable it crosses. The mask is cleaned and thinned in ``detection.thinning``, its
skeleton graph built and simplified in ``detection.skeleton``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from scipy.ndimage import gaussian_filter1d

from data.types import Centreline
from detection.bending import MAX_CURVE_TURN
from detection.bending import angle as _angle
from detection.bending import arclen as _arclen
from detection.bending import fit_direction as _fit_direction
from detection.bending import hermite as _hermite
from detection.bending import rotate as _rotate
from detection.crossings import LOOP_CURVE_TURN, resolve
from detection.gaps import Strand, bridge, split_vs
from detection.lanes import ArmGeom, Lane
from detection.rings import open_rings
from detection.skeleton import SkeletonGraph, build_graph, edge_halfwidth, simplify
from detection.thinning import clean_and_skeletonise

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TraceParams:
    """Tuning of the tracer; widths are the local cable width (2 x distance transform).

    Attributes:
        max_gap_px: the longest gap bridged between two aligned end points, px.
        max_gap_angle_deg: the largest turn allowed at either end of a bridge.
        spur_factor: an end branch shorter than the junction's half width plus this many
            widths is a spur and is pruned.
        merge_factor: two 3-way junctions closer than this many widths are one crossing.
        trim_factor: near a junction the skeleton bends towards it; this many widths are
            cut and replaced by a smooth connector.
        fit_factor: branch directions are fitted over this many widths beyond the trim.
        min_area_px: mask components smaller than this are noise.
        min_length_px: paths shorter than this are dropped.
        step_px: spacing of the output points, px.
        border_pad_px: the mask is extended this far beyond the image border (edge pixels
            repeated) so that a cable leaving the image is traced to the border, not to a fork
            half a width inside it.
        hole_factor: holes up to this many widths squared are filled (drop-outs); the gap
            between two cables that cross twice or run close is larger and stays.
        smooth_factor: ragged edges are blurred and thresholded with sigma this many half
            widths; 0 (masks) keeps the gaps between close cables open, the board pipeline
            uses 0.35 on its colour-threshold masks of photos (``PHOTO_MASKS``).
        tip_inset_px: a path extended to a cable's tip stops this many pixels inside the
            mask's edge (the last pixel of an unsmoothed mask is its ragged boundary).
        cubic_pairing: arms are paired by the joining cubic's bending (an arc costs less
            than an S, ``bending.turn_cost``); False: by the sum of squared turns.
        eye_factor: a hole below ``hole_factor`` is still kept when, filled, its centre lies
            this many half widths deep (0: all filled): the eye of a small loop is ringed
            by a whole cable width, a drop-out lies within one cable's band. Photos use 2.
        border_stubs: an end branch that leaves the image is kept (not a spur, however
            short), anchored at the border when it lies inside a crossing region, and
            carries two cables from a Y at a lower width ratio
            (``lanes.BORDER_SHARED_WIDTH_RATIO``): two cables leaving the image side by
            side merge into one band there.
        mask_pairing: a pairing also costs the share of its joining cubic that runs over
            the background (``crossings.OFF_MASK_WEIGHT``): a cable lies on the mask.
        shared_chains: two cables lying along each other in one band may share a chain of
            edges through crossings with other cables, from where they come together to
            where they part (``lanes.CHAIN_WIDTH_RATIO``); off: only an edge between
            two crossings, 1.3x wider than the arms around it.
        loop_turn: the curvature cap (rad) of the pairing cost for the arms of a loop
            through its own crossing (``crossings.LOOP_CURVE_TURN``): a loop keeps
            bending; ``bending.MAX_CURVE_TURN`` (0.4) as for the other arms.
        skeleton_routes: two arms may be joined along the crossing region's skeleton
            where that bends less than the cubic between them (``crossings._routes``):
            round a loop's eye that the cubic cuts across, or through crossings merged
            into one region; the path then follows it.
        gap_over_mask: a bridge's gap counts only the background along its chord, not the
            mask it crosses (``gaps._on_mask``): an occluder that hides a crossing cuts one
            cable, and its far half comes out of the gap inside the other cable's band.
        v_split: an open path is cut where it turns by over ``gaps.V_TURN_DEG`` within
            ``gaps.V_WINDOW`` widths either side while its legs go on apart
            (``gaps.split_vs``), and its halves are bridged as gaps: an occluder over an
            acute crossing leaves its wedges joining the arms in V pairs round the hole,
            with no end at the gap; a tight loop's legs come back together and it stays
            whole.
        kiss_waist: in a region of two 3-way junctions whose band never narrows to
            what two cables crossing at its angle would (``kisses.KISS_EXCESS``), the
            two cables touch side by side: the pairing that crosses over costs more.
    """

    max_gap_px: float = 40.0
    max_gap_angle_deg: float = 45.0
    spur_factor: float = 0.6
    merge_factor: float = 6.0
    trim_factor: float = 0.8
    fit_factor: float = 2.0
    min_area_px: int = 20
    min_length_px: float = 10.0
    step_px: float = 1.0
    border_pad_px: int = 40
    hole_factor: float = 0.5
    smooth_factor: float = 0.0
    tip_inset_px: int = 1
    cubic_pairing: bool = True
    eye_factor: float = 0.0
    border_stubs: bool = True
    mask_pairing: bool = True
    shared_chains: bool = True
    loop_turn: float = LOOP_CURVE_TURN
    skeleton_routes: bool = True
    gap_over_mask: bool = True
    v_split: bool = True
    kiss_waist: bool = True


#: The tracing of colour-threshold masks of photos (the board pipeline, ``trace_image``):
#: their edges are ragged and a blur-threshold helps more than the gaps it closes cost
#: (on the board benchmark: 79.0 % of sequences right with it, 75.0 % without). Pairing by
#: squared turns: the cubic's bending gained one board scene of 200 but lost a loop through
#: its own crossing (tests/detection/test_pipeline.py), so photos keep what they had. The
#: eyes of small loops stay open (``eye_factor``): filled, the loop was a blob and was lost.
#: The off-mask pairing cost (``mask_pairing``) left the board benchmark's sequences as
#: they were (83.0 %, cable coverage +0.04 %): photos go without it. The loops' curvature cap
#: (``loop_turn``) and the skeleton routes each lost a scene of 100 there (seed 7, 80 -> 79 %):
#: photos keep the cap of 0.4 and the cubic connectors. Gaps counted over the background
#: only (``gap_over_mask``) and the V split (``v_split``) were measured on masks alone:
#: photos keep the whole chord and their Vs. The kiss test (``kiss_waist``) left the board
#: benchmark's 300 scenes of seeds 2026 and 7 as they were: photos of touching cables use it.
PHOTO_MASKS = TraceParams(hole_factor=1.5, smooth_factor=0.35, tip_inset_px=0,
                          cubic_pairing=False, eye_factor=2.0, mask_pairing=False,
                          shared_chains=False, loop_turn=MAX_CURVE_TURN,
                          skeleton_routes=False, gap_over_mask=False, v_split=False)


def trace_mask(
    mask: npt.NDArray[np.bool_] | npt.NDArray[np.uint8],
    *,
    max_gap_px: float = 40.0,
    max_gap_angle_deg: float = 45.0,
    spur_factor: float = 0.6,
    merge_factor: float = 6.0,
    min_length_px: float = 10.0,
    params: TraceParams | None = None,
    hidden: npt.NDArray[np.bool_] | None = None,
) -> list[Centreline]:
    """Trace every cable in a binary mask into ordered centrelines, longest first.

    Args:
        mask: (H, W) bool, or uint8 where nonzero is cable.
        max_gap_px, max_gap_angle_deg, spur_factor, merge_factor, min_length_px: see
            ``TraceParams``; ignored when ``params`` is given.
        params: all tuning at once.
        hidden: (H, W) bool pixels that may hide a cable (another cable over it: another
            colour's, another instance's): a gap's stretch over them does not count in its
            length.

    Returns:
        One centreline per cable, ``points_px`` (N, 2) float64 pixel (x, y), ``points_mm``
        None; an empty list when the mask holds no cable.
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        msg = f"mask must be (H, W), got shape {m.shape!r}"
        raise ValueError(msg)
    if hidden is not None and np.shape(hidden) != m.shape:
        msg = f"hidden must have the mask's shape {m.shape!r}, got {np.shape(hidden)!r}"
        raise ValueError(msg)
    p = params or TraceParams(max_gap_px=max_gap_px, max_gap_angle_deg=max_gap_angle_deg,
                              spur_factor=spur_factor, merge_factor=merge_factor,
                              min_length_px=min_length_px)
    h, w = m.shape
    if m.all():  # no background, so no cable edge in sight: nothing thin and long
        return []
    pad = max(0, p.border_pad_px)
    padded = cv2.copyMakeBorder((m != 0).astype(np.uint8), pad, pad, pad, pad,
                                cv2.BORDER_REPLICATE)
    clean, dt, skel = clean_and_skeletonise(padded > 0, min_area_px=p.min_area_px,
                                            hole_factor=p.hole_factor,
                                            smooth_factor=p.smooth_factor,
                                            eye_factor=p.eye_factor)
    frame = (pad, pad, pad + h, pad + w) if p.border_stubs and pad > 0 else None
    g = build_graph(skel, dt, frame)
    simplify(g, spur_factor=p.spur_factor, merge_factor=p.merge_factor, merge=False)
    pieces = _assemble(g, p)
    if p.v_split:
        pieces = split_vs(pieces, g)
    cover = None if hidden is None else (clean | cv2.copyMakeBorder(
        np.asarray(hidden, np.uint8), pad, pad, pad, pad, cv2.BORDER_REPLICATE).view(np.bool_))
    pieces = bridge(pieces, g, max_gap_px=p.max_gap_px, max_gap_angle_deg=p.max_gap_angle_deg,
                    fit_factor=p.fit_factor, gap_over_mask=p.gap_over_mask, cover=cover)
    out = []
    for pc in pieces:
        if not pc.closed:
            pc.rc = _extend_to_tips(pc.rc, clean, g, p.tip_inset_px)
        for run in _inside_runs(pc, pad, h, w):
            if pad > 0:
                run.rc = _border_ends(run.rc, clean, g, pad, h, w)
            cl = _centreline(run, g, p, pad)
            # A path no longer than its width is a blob, not a cable.
            if cl is not None and cl.length_px >= max(p.min_length_px, _width(run, g)):
                out.append(cl)
    out.sort(key=lambda c: -c.length_px)
    return out


# --- path assembly ---------------------------------------------------------------------------


def _orphan(lane: Lane, lanes: dict[int, int], link: dict[Lane, Lane]) -> bool:
    """Return whether ``lane`` is one of an edge's two lanes that no pairing enters at either
    end while the other lane is paired: the second cable along it was never there (a lens
    whose outer arm was lost), and walking it would only trace the edge again."""
    eid, side, copy = lane
    if lanes.get(eid, 1) != 2 or lane in link or (eid, 1 - side, copy) in link:
        return False
    return any((eid, s, 1 - copy) in link for s in (0, 1))


def _assemble(g: SkeletonGraph, p: TraceParams) -> list[Strand]:
    """Resolve the crossing regions, then follow edges through their pairings into paths."""
    hws = [edge_halfwidth(g, e) for e in g.edges.values()]
    default_hw = float(np.median(hws)) if hws else 1.0
    res = resolve(g, trim_factor=p.trim_factor, fit_factor=p.fit_factor,
                  merge_factor=p.merge_factor, default_hw=default_hw, cubic=p.cubic_pairing,
                  mask_pairing=p.mask_pairing, chains=p.shared_chains, loop_turn=p.loop_turn,
                  routes=p.skeleton_routes, kisses=p.kiss_waist)
    open_rings(res, cubic=p.cubic_pairing)
    geoms, link, conf_at = res.geoms, res.link, res.conf

    def kept(lane: Lane) -> FloatArray:
        """Points of the lane's edge entered at its end, cut where it leaves crossing regions."""
        eid, side, copy = lane
        arm_in = (eid, side)
        pts = g.edges[eid].rc
        if res.lanes.get(eid, 1) == 2 and eid in res.sided:
            # A lane going on along another shared edge (a chain): its cable is half that band.
            split = 2.0 if p.shared_chains else 1.0
            pts = _lane_offset(g, pts, copy, [
                geoms[link[q][:2]].halfwidth / (split if res.lanes.get(link[q][0], 1) == 2 else 1.0)
                for q in (lane, (eid, 1 - side, copy)) if q in link])
        pts = pts if side == 0 else pts[::-1]
        s = _arclen(pts)
        t0 = geoms[arm_in].trim_px if arm_in in geoms else 0.0
        far = (eid, 1 - side)
        t1 = float(s[-1]) - (geoms[far].trim_px if far in geoms else 0.0)
        sel = (s >= t0 - 1e-9) & (s <= t1 + 1e-9)
        return pts[sel] if sel.any() else pts[[len(pts) // 2]]

    used: dict[int, int] = {}  # edge id -> how many cables have been walked along it
    walked: set[tuple[int, int]] = set()  # (edge id, lane) walked
    pieces: list[Strand] = []

    def full(eid: int) -> bool:
        return used.get(eid, 0) >= res.lanes.get(eid, 1)

    def walk(start: Lane) -> Strand:
        parts: list[FloatArray] = []
        factors: list[float] = []
        lane = start
        closed = False
        here = kept(lane)
        if start[:2] in geoms and start not in link:
            parts.append(_across(geoms[start[:2]], g)[::-1])
        while True:
            eid, side, copy = lane
            used[eid] = used.get(eid, 0) + 1
            walked.add((eid, copy))
            parts.append(here)
            out_lane = (eid, 1 - side, copy)
            nxt = link.get(out_lane)
            if nxt is None:
                if out_lane[:2] in geoms:
                    parts.append(_across(geoms[out_lane[:2]], g))
                break
            if nxt == start or full(nxt[0]):
                closed = nxt == start
                break
            ga, gb = geoms[out_lane[:2]], geoms[nxt[:2]]
            here = kept(nxt)  # a lane's points are moved off the edge: join the moved ends
            route = res.routes.get((out_lane, nxt))
            if route is not None:  # the cable follows the region's skeleton
                parts.append(route[1:-1])
            else:
                parts.append(_hermite(parts[-1][-1], -ga.out_dir, here[0], gb.out_dir))
            factors.append(conf_at[out_lane])
            lane = nxt
        rc = np.concatenate([q for q in parts if len(q)]) if parts else np.zeros((0, 2))
        return Strand(rc=rc, factors=factors, closed=closed)

    # Open paths start at free edge ends: END nodes and unpaired arms.
    for eid in sorted(g.edges):
        for side in (0, 1):
            for copy in range(res.lanes.get(eid, 1)):
                lane = (eid, side, copy)
                if full(eid) or lane in link or (eid, copy) in walked:
                    continue
                if _orphan(lane, res.lanes, link):
                    used[eid] = used.get(eid, 0) + 1  # no second cable along it
                    walked.add((eid, copy))
                    continue
                pieces.append(walk(lane))
    # What is left are closed loops.
    for eid in sorted(g.edges):
        while not full(eid):
            pc = walk((eid, 0, next(c for c in range(res.lanes.get(eid, 1))
                                    if (eid, c) not in walked)))
            pc.closed = True
            pc.factors.append(0.7)
            pieces.append(pc)
    return [pc for pc in pieces if len(pc.rc) >= 2]


#: The tip of a cable that ends in a crossing (``_across``): the lines tried, within this
#: angle (deg) of the arm's heading, and their number.
_ACROSS_DEG = 35.0
_ACROSS_LINES = 15
#: ... and the mask across the line just inside the tip, at most this many cable widths.
_ACROSS_WIDE = 1.5


def _across(geom: ArmGeom, g: SkeletonGraph) -> FloatArray:
    """Return the (K, 2) rc run of an unpaired arm's cable on across its crossing to its tip.

    An arm left unpaired in a crossing region is a cable that ends in it, and the region
    cut away its tip. When the mask goes on along a line from the anchor near the arm's
    heading (within ``_ACROSS_DEG``: the cable may bend) past the far side of the region and
    ends there in a tip (no wider across than a cable: not the side of a band), that is the
    tip sticking out beyond the cable it crosses, too short a branch to survive as an arm:
    the run goes to it along the longest such line. Else the tip lies in the blob and the
    run is empty (the path ends at the anchor, as cut).
    """
    hw = max(geom.halfwidth, 1.0)
    least = 2.0 * geom.trim_px - hw  # the far side of the region, less a half width
    most = 2.0 * geom.trim_px + 2.0 * hw
    steps = np.arange(0.5, most, 0.5)
    across = np.arange(-3.0 * hw, 3.0 * hw + 0.25, 0.5)
    mid = len(across) // 2
    best: FloatArray | None = None
    for theta in np.deg2rad(np.linspace(-_ACROSS_DEG, _ACROSS_DEG, _ACROSS_LINES)):
        d = _rotate(-geom.out_dir, float(theta))
        line = geom.anchor + steps[:, None] * d
        on = g.halfwidth_along(line) > 0.0
        n = int(np.argmin(on))  # 0 when the line never leaves the mask: along a cable
        if n == 0 or 0.5 * n < least or (best is not None and n <= len(best)):
            continue
        # A tip ends the mask ahead and 60 deg to both sides; out of a band's side at a
        # slant, the band goes on to one side.
        ahead = line[n - 1] + hw * np.stack([_rotate(d, a) for a in (-np.pi / 3, np.pi / 3)])
        if (g.halfwidth_along(ahead) > 0.0).any():
            continue
        # Just inside the end, the mask across the line is no wider than a cable there (a
        # band's side the line leaves runs on along it).
        cut = g.halfwidth_along(line[n - 1] - 0.5 * hw * d
                                + across[:, None] * np.array([-d[1], d[0]])) > 0.0
        off = np.flatnonzero(~cut)
        left, right = off[off < mid], off[off > mid]
        if len(left) and len(right) and 0.5 * (right[0] - left[-1] - 1) <= _ACROSS_WIDE * 2.0 * hw:
            best = line[:n]
    return np.zeros((0, 2)) if best is None else best


def _lane_offset(g: SkeletonGraph, rc: FloatArray, copy: int, cable_hws: list[float]) -> FloatArray:
    """Move the (K, 2) rc points of an edge two cables share onto one cable's centre.

    The band is the two cables side by side: each centre lies its own half width inside the
    band's edge, lane 0 on the left looking along ``rc``. ``cable_hws`` are the half widths
    of the arms the lane joins (px); without them, the cable is taken as half the band.
    """
    if len(rc) < 3:
        return rc
    band = gaussian_filter1d(g.halfwidth_along(rc).astype(np.float64), 3.0, mode="nearest")
    hw = float(np.mean(cable_hws)) if cable_hws else 0.5 * float(np.median(band))
    off = np.clip(band - hw, 0.0, hw)
    tangent = gaussian_filter1d(np.gradient(rc, axis=0), max(2.0, hw), axis=0, mode="nearest")
    norm = np.maximum(np.hypot(tangent[:, 0], tangent[:, 1]), 1e-9)
    left = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) / norm[:, None]
    out: FloatArray = rc + (1.0 if copy == 0 else -1.0) * off[:, None] * left
    return out


# --- ends ------------------------------------------------------------------------------------


def _extend_to_tips(rc: FloatArray, clean: npt.NDArray[np.bool_], g: SkeletonGraph,
                    inset: int) -> FloatArray:
    """Extend both ends of an open (K, 2) rc path straight on to the edge of the mask.

    A skeleton stops about half a width short of a cable's tip (the centre of a round cap,
    less for a square cut); the path goes on along its end direction while it is on the mask,
    at most 1.5 half widths plus 2 px, and stops ``inset`` pixels short of its edge (the last
    pixel on an unsmoothed mask is its boundary, a ragged edge's bump or a round cap's rim).
    """
    if len(rc) < 3:
        return rc
    hh, ww = clean.shape
    parts = [rc]
    for at_start in (True, False):
        pts = rc if at_start else rc[::-1]
        hw = float(g.halfwidth_along(pts[:1])[0]) or 1.0
        hw = max(hw, float(np.median(g.halfwidth_along(pts[: max(3, int(4 * hw))]))))
        s = _arclen(pts)
        seg = pts[s <= max(6.0, 3.0 * hw)]
        if len(seg) < 2:
            continue
        d = -_fit_direction(seg)
        steps = np.arange(1.0, 1.5 * hw + 2.0)
        cand = pts[0] + steps[:, None] * d
        r = np.rint(cand[:, 0]).astype(np.int64)
        c = np.rint(cand[:, 1]).astype(np.int64)
        ok = (r >= 0) & (r < hh) & (c >= 0) & (c < ww)
        ok[ok] = clean[r[ok], c[ok]]
        n = int(np.argmin(ok)) if not ok.all() else len(ok)
        ext = cand[: max(0, n - inset)]
        if at_start:
            parts.insert(0, ext[::-1])
        else:
            parts.append(ext)
    return np.concatenate(parts)


def _inside_runs(pc: Strand, pad: int, h: int, w: int) -> list[Strand]:
    """Split a path in padded rc into its runs inside the (h, w) image (a cable may leave it)."""
    r = pc.rc[:, 0] - pad
    c = pc.rc[:, 1] - pad
    inside = (r >= -0.5) & (r <= h - 0.5) & (c >= -0.5) & (c <= w - 0.5)
    if inside.all():
        return [pc]
    idx = np.flatnonzero(inside)
    if len(idx) == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    runs = np.split(idx, breaks + 1)
    return [Strand(rc=pc.rc[run], factors=pc.factors) for run in runs if len(run) >= 2]


def _border_ends(rc: FloatArray, clean: npt.NDArray[np.bool_], g: SkeletonGraph, pad: int,
                 h: int, w: int) -> FloatArray:
    """Run the ends of a (K, 2) padded-rc path that leave the (h, w) image straight to it.

    A cable that leaves the image at a shallow angle touches the border along a stretch, and
    the edge pixels repeated into the margin make a wide smear whose skeleton turns straight
    out of the image. From where the path is a half width clear of the border (where the
    cable starts to touch it), it goes on along its direction there to the border, or to the
    end of the mask, unless it already does.
    """
    lo, hi = np.array([pad - 0.5, pad - 0.5]), np.array([pad + h - 0.5, pad + w - 0.5])
    for at_start in (True, False):
        pts = rc if at_start else rc[::-1]
        clear = np.minimum(pts - lo, hi - pts).min(axis=1)
        if len(pts) < 3 or clear[0] > 1.5:
            continue  # this end is not at the border
        hw = float(np.median(g.halfwidth_along(pts)))
        far = np.flatnonzero(clear >= hw + 1.0)
        if len(far) == 0 or far[0] == 0:
            continue
        j = int(far[0])
        seg = pts[j:][_arclen(pts[j:]) <= 6.0 * hw]
        if len(seg) < 3:
            continue
        d = -_fit_direction(seg)
        if _angle(d, pts[0] - pts[j]) < np.deg2rad(15.0):
            continue
        steps = np.arange(1.0, float(j) + 40.0 * hw + 2.0)
        cand = pts[j] + steps[:, None] * d
        ok = ((cand >= lo) & (cand <= hi)).all(axis=1)
        r = np.clip(np.rint(cand[:, 0]).astype(np.int64), 0, clean.shape[0] - 1)
        c = np.clip(np.rint(cand[:, 1]).astype(np.int64), 0, clean.shape[1] - 1)
        ok &= clean[r, c]
        n = int(np.argmin(ok)) if not ok.all() else len(ok)
        pts = np.concatenate([cand[:n][::-1], pts[j:]])
        rc = pts if at_start else pts[::-1]
    return rc


# --- output ----------------------------------------------------------------------------------


def _smooth(rc: FloatArray, sigma: float) -> FloatArray:
    """Gaussian-smooth an ordered (K, 2) polyline, keeping its end points in place."""
    if len(rc) < 5 or sigma <= 0:
        return rc
    k = min(len(rc) - 1, int(np.ceil(3 * sigma)))
    head = 2 * rc[0] - rc[1 : k + 1][::-1]
    tail = 2 * rc[-1] - rc[-k - 1 : -1][::-1]
    ext = np.concatenate([head, rc, tail])
    sm = gaussian_filter1d(ext, sigma, axis=0, mode="nearest")
    out: FloatArray = sm[k : k + len(rc)]
    return out


def _resample(rc: FloatArray, step: float) -> FloatArray:
    s = _arclen(rc)
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    rc, s = rc[keep], s[keep]
    if len(rc) < 2:
        return rc
    n = max(2, int(np.ceil(s[-1] / step)) + 1)
    t = np.linspace(0.0, float(s[-1]), n)
    return np.stack([np.interp(t, s, rc[:, 0]), np.interp(t, s, rc[:, 1])], axis=1)


def _width(pc: Strand, g: SkeletonGraph) -> float:
    """Return the median width along a path, px (twice the distance transform)."""
    return 2.0 * float(np.median(g.halfwidth_along(pc.rc))) if len(pc.rc) else 0.0


def _centreline(pc: Strand, g: SkeletonGraph, p: TraceParams, pad: int) -> Centreline | None:
    """Smooth, resample and score a path; convert padded rc to image xy."""
    raw = _resample(pc.rc, 1.0)
    if len(raw) < 2:
        return None
    hw_samples = g.halfwidth_along(raw).astype(np.float64)
    inside = hw_samples[hw_samples > 0]
    hw = float(np.median(inside)) if len(inside) else 1.0
    sm = _resample(_smooth(raw, float(np.clip(0.8 * hw, 1.5, 6.0))), p.step_px)
    xy = np.ascontiguousarray(sm[:, ::-1] - pad, dtype=np.float64)
    length = float(_arclen(sm)[-1])
    conf = float(np.prod(pc.factors)) if pc.factors else 1.0
    # Width consistency: a steady width reads as one cable; blobs and drop-outs do not.
    if len(inside) > 4:
        cv = float(np.std(inside)) / max(float(np.mean(inside)), 1e-6)
        conf *= float(np.clip(1.2 - cv, 0.5, 1.0))
    conf *= len(inside) / len(hw_samples)  # the fraction of the path on the mask
    return Centreline(points_px=xy, points_mm=None, length_px=length, length_mm=None,
                      confidence=float(np.clip(conf, 0.0, 1.0)))
