"""Models of a move's result: the cable after a pick-and-place, from the cable before it.

- :func:`predict_path`: follow-the-leader on the polyline, components ignored;
- :class:`GeometricPredictor`: a rope dragged among the board's components (geometry only);
- :class:`PhysicsPredictor`: a cable simulation laid along the observed path; by default one
  whose parameters are off the simulated world's (``MODEL_PARAMS``), with
  :func:`oracle_predictor` the world's own physics (an upper bound of what a model buys).

>>> from data.types import Move
>>> path = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0]])
>>> predict_path(path, Move((30.0, 0.0), (30.0, 10.0), ())).round(1)[-1].tolist()
[30.0, 10.0]
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import shapely

from data.board import BoardSpec, Circle, Rect, shape_geometry, shape_outline
from data.sim import CableSim
from data.sim_geometry import tunnel_geometry
from data.sim_types import ActionRecord, SimParams

if TYPE_CHECKING:
    from data.types import Move

FloatArray = npt.NDArray[np.float64]

#: Follow-the-leader passes between two fixed points.
_PASSES = 8


def arc_lengths(path: FloatArray) -> FloatArray:
    """Return the (N,) cumulative arc length (mm) of an (N, 2) polyline at each point."""
    out: FloatArray = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    return out


def resample_path(path: FloatArray, n: int) -> FloatArray:
    """Return ``n`` points evenly spaced along an (N, 2) polyline, ends included."""
    cum = arc_lengths(path)
    s = np.linspace(0.0, float(cum[-1]), n)
    out: FloatArray = np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])],
                               axis=1)
    return out


def _follow(pts: FloatArray, seg: FloatArray, start: int, stop: int) -> None:
    """Pull ``pts[start + step ...]`` towards ``pts[start]`` until ``stop`` (in place).

    A point further than its segment length from its (moved) neighbour is pulled onto the
    line to it; closer points keep their place (slack stays where it is, friction).
    """
    step = 1 if stop > start else -1
    for k in range(start + step, stop + step, step):
        prev = k - step
        length = seg[min(k, prev)]
        d = pts[k] - pts[prev]
        dist = math.hypot(d[0], d[1])
        if dist > length:
            pts[k] = pts[prev] + d * (length / dist)


def predict_path(path: FloatArray, move: Move) -> FloatArray:
    """Predict the cable after ``move``, ignoring the components.

    The vertex nearest the pick goes to the place point; each side is pulled after it
    (follow-the-leader) up to the nearest held vertex on that side, or to the free end; a
    stretch between the pick and a hold is relaxed between the two fixed points.

    Args:
        path: (N, 2) float64 current centreline, board frame, mm.

    Returns:
        (N, 2) float64 predicted centreline, mm.
    """
    pts = np.array(path, dtype=np.float64)
    n = len(pts)
    if n < 2:
        return pts
    seg = np.hypot(*np.diff(pts, axis=0).T)
    p = int(np.argmin(np.hypot(*(pts - np.asarray(move.pick_mm)).T)))
    held = sorted({int(np.argmin(np.hypot(*(pts - np.asarray(h)).T))) for h in move.holds_mm}
                  - {p})
    lo = max((h for h in held if h < p), default=None)
    hi = min((h for h in held if h > p), default=None)
    pts[p] = move.place_mm
    for end, hold in ((0, lo), (n - 1, hi)):
        stop = end if hold is None else hold
        if stop == p:
            continue
        if hold is None:
            _follow(pts, seg, p, stop)
            continue
        fixed = pts[hold].copy()
        for _ in range(_PASSES):  # FABRIK between the two fixed points
            _follow(pts, seg, p, hold)
            pts[hold] = fixed
            _follow(pts, seg, hold, p)
            pts[p] = move.place_mm
    return pts


#: Predictor: the cable after a move, from the cable before it ((N, 2) float64 mm each).
Predictor = Callable[[FloatArray, "Move"], FloatArray]
#: The ``lookahead`` planner's cable model: not the simulated world's physics
#: (``SimParams()``) but its friction, bend stiffness and damping and lifted friction set
#: 20-50 % off, as a model identified roughly on a real cable would be; 10 mm segments (20 mm
#: measured worse, docs/simulation.md). ``oracle_predictor`` is the world's own physics: an
#: upper bound of what a model buys.
MODEL_SEGMENT_MM = 10.0
MODEL_PARAMS = SimParams(friction_coeff=0.4, bend_stiffness=0.45, bend_damping=0.75,
                         lifted_friction=0.15)
#: The model cable is laid at least this far (mm) beyond the cable radius from the solid
#: components. An observed cable lies against them (at the cable radius); resampled, its
#: chords cut into the simulator's inflated outline, and a fresh cable is re-routed out of
#: it, borrowing length from the ends or unwrapping it from a peg: in 17 of 369 states of
#: the 60 curated runs the model started from another sequence, once with a cable end
#: pulled back out of a tunnel (every move predicted at cost 21-25 where the world left 1-3,
#: seed 1 exp 194); with the clearance in none.
MODEL_CLEARANCE_MM = 1.0
#: Passes of :func:`clear_of`.
_CLEAR_PASSES = 4


class PhysicsPredictor:
    """Predict a move's result with a cable simulation laid along the observed path.

    By default the model cable's parameters (``MODEL_PARAMS``) are off the world's; the board
    is the graph's. The observed path is first moved clear of the solid components
    (:func:`clear_of`). Pure with respect to the caller: each call builds its own simulation.
    """

    def __init__(self, board: BoardSpec, segment_mm: float = MODEL_SEGMENT_MM,
                 params: SimParams = MODEL_PARAMS) -> None:
        self.board, self.segment_mm, self.params = board, segment_mm, params
        self.solids = shapely.STRtree([shape_geometry(c.shape) for c in board.components
                                       if c.tunnel is None])
        self.clearance_mm = params.cable_radius_mm + MODEL_CLEARANCE_MM
        # the candidates of one step share the observed path: clear it once
        self._laid: tuple[bytes, FloatArray] = (b"", np.empty((0, 2)))

    def __call__(self, path: FloatArray, move: Move) -> FloatArray:
        """Return the predicted centreline: (M, 2) float64 board mm."""
        key = np.asarray(path, dtype=np.float64).tobytes()
        if key != self._laid[0]:
            self._laid = (key, clear_of(path, self.solids, self.clearance_mm))
        laid = self._laid[1]
        sim = CableSim(self.board, laid, segment_mm=self.segment_mm, params=self.params)
        execute(sim, move)
        return sim.path_mm()


def execute(sim: CableSim, move: Move) -> ActionRecord:
    """Carry out ``move`` in ``sim`` (its pick, way points, place and holds); return the
    simulator's record of it."""
    return sim.pick_place(move.pick_mm, move.place_mm, fixed_mm=list(move.holds_mm),
                          via_mm=list(move.via_mm))


def clear_of(path: FloatArray, solids: shapely.STRtree, clearance_mm: float) -> FloatArray:
    """Return ``path`` with its segments moved out to ``clearance_mm`` from the solids.

    A segment nearer than that to a solid (and not touching it) has both its vertices moved
    away from the solid's nearest point by the shortfall; a few passes (a vertex is shared
    by two segments). A cable wrapped round a peg stays wrapped, a little wider.

    Args:
        path: (N, 2) float64 board mm.
        solids: a tree of the solid components' polygons.
    """
    out = np.array(path, dtype=np.float64)
    for _ in range(_CLEAR_PASSES):
        segs = shapely.linestrings(np.stack([out[:-1], out[1:]], axis=1))
        si, gi = solids.query(segs, predicate="dwithin", distance=clearance_mm)
        d = shapely.distance(solids.geometries[gi], segs[si])
        near = (d > 0.0) & (d < clearance_mm)
        if not near.any():
            break
        si, gi, d = si[near], gi[near], d[near]
        lines = shapely.get_coordinates(shapely.shortest_line(solids.geometries[gi], segs[si]))
        push = (lines[1::2] - lines[0::2]) * ((clearance_mm - d) / d)[:, None]
        np.add.at(out, si, push)
        np.add.at(out, si + 1, push)
    return out


def oracle_predictor(board: BoardSpec) -> PhysicsPredictor:
    """Return a predictor with the simulated world's own physics (an upper bound)."""
    return PhysicsPredictor(board, segment_mm=10.0, params=SimParams())


# --- geometric prediction: a rope dragged among the board's components ---------------------

#: Cable radius (mm) the geometric model inflates the components by.
GEO_CABLE_RADIUS_MM = 2.5
#: Segment length (mm) of the geometric model's cable.
GEO_SEGMENT_MM = 10.0
#: Largest carry increment (mm): below a peg's inflated radius, so no point jumps through one.
GEO_STEP_MM = 5.0
#: Arc length (mm) either side of the grasp that is lifted over the components while carried.
GEO_LIFT_MM = 30.0
#: Relaxation passes after lowering (projection out of components, then length constraints).
GEO_SETTLE_PASSES = 3
#: Sides of the polygon that stands for a circle or ellipse that is not a peg.
_GEO_SIDES = 12


class GeometricPredictor:
    """Predict a move's result from the board geometry and the observed cable alone.

    A rope model, no simulator: the cable is resampled to ``segment_mm`` links; the grasped
    link is carried to the place point in increments of at most ``step_mm``; after each, the
    links between the grasp and the nearest held link (or the free end) on each side are
    pulled after it (follow-the-leader: a link further than its length from its neighbour is
    pulled onto the line to it, slack stays where it lies), held links stay put, and every
    link outside the lifted part (``lift_mm`` of arc either side of the grasp) is pushed out
    of the components, inflated by ``cable_radius_mm`` (pegs as circles, the others as convex
    polygons). So a cable wrapped around a peg stays wrapped and slides around it, one pulled
    past a peg slides off it, and a free end drags behind along the old path. A link lying
    under a tunnel when the move starts is not pushed out of that tunnel (it may slide out of
    it along the cable). After the place, the lifted part is lowered: a few passes of
    push-out and length constraints.

    Pure: no state between calls; about 2-6 ms per move here (numpy + Python floats).
    """

    def __init__(self, board: BoardSpec, *, segment_mm: float = GEO_SEGMENT_MM,
                 step_mm: float = GEO_STEP_MM, lift_mm: float = GEO_LIFT_MM,
                 cable_radius_mm: float = GEO_CABLE_RADIUS_MM) -> None:
        self.segment_mm, self.step_mm, self.lift_mm = segment_mm, step_mm, lift_mm
        centres, radii, polys, tunnel = [], [], [], []
        mouths: list[FloatArray] = []
        halves: list[float] = []
        for comp in board.components:
            shape = comp.shape
            if isinstance(shape, Circle) and comp.tunnel is None:
                centres.append(shape.center)
                radii.append(shape.radius + cable_radius_mm)
                continue
            ring = shape_outline(shape, None if isinstance(shape, Rect) else _GEO_SIDES)
            polys.append(ring)
            tunnel.append(comp.tunnel is not None)
            if comp.tunnel is None:
                mouths.append(np.full((2, 2), np.inf))
                halves.append(0.0)
            else:
                mouths.append(np.asarray(comp.tunnel.entrances, dtype=np.float64))
                halves.append(tunnel_geometry(comp).mouth_half_mm + cable_radius_mm)
        #: (C, 2) peg centres mm, (C,) inflated radii mm.
        self.centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
        self.radii = np.asarray(radii, dtype=np.float64)
        k = max((len(r) for r in polys), default=1)
        normals = np.zeros((len(polys), k, 2))
        offsets = np.full((len(polys), k), np.inf)  # padding: a side that is never the worst
        for j, ring in enumerate(polys):
            edge = np.roll(ring, -1, axis=0) - ring
            n = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for a CCW ring
            n /= np.hypot(*n.T)[:, None]
            normals[j, :len(ring)] = n
            offsets[j, :len(ring)] = (n * ring).sum(axis=1) + cable_radius_mm
        #: (P, K, 2) outward unit normals, (P, K) offsets mm (inflated): inside <=> n.x < d.
        self.normals, self.offsets = normals, offsets
        self.tunnel = np.asarray(tunnel, dtype=bool)
        #: (P, 2, 2) entrance points mm (inf for solid components), (P,) mouth half-widths mm.
        self.mouths = np.asarray(mouths, dtype=np.float64).reshape(-1, 2, 2)
        self.mouth_half = np.asarray(halves, dtype=np.float64)
        self.cable_radius_mm = cable_radius_mm

    def _signed(self, pts: FloatArray) -> tuple[FloatArray, npt.NDArray[np.intp]]:
        """Return per link and polygon the largest n.x - d ((N, P), < 0 inside) and its side."""
        s = np.einsum("nd,pkd->npk", pts, self.normals) - self.offsets[None]
        return s.max(axis=2), s.argmax(axis=2)

    def _push_out(self, pts: FloatArray, active: npt.NDArray[np.bool_],
                  exempt: npt.NDArray[np.bool_]) -> None:
        """Move the active links ((N,) bool) out of the inflated components (in place)."""
        if len(self.radii):
            d = pts[:, None, :] - self.centres[None]
            dist = np.hypot(d[..., 0], d[..., 1])
            inside = (dist < self.radii[None]) & active[:, None]
            for i, c in zip(*np.nonzero(inside), strict=True):
                r = dist[i, c]
                u = d[i, c] / r if r > 1e-9 else np.array([1.0, 0.0])
                pts[i] = self.centres[c] + u * self.radii[c]
        if len(self.offsets):
            worst, side = self._signed(pts)
            # flags, as a tunnel's: a link at a mouth may slide in; one that left, is out
            at_mouth = (np.hypot(*(pts[:, None, None, :] - self.mouths[None]).transpose(
                3, 0, 1, 2)).min(axis=2) < self.mouth_half[None]) & self.tunnel[None]
            exempt |= at_mouth & active[:, None]
            exempt &= (worst + self.cable_radius_mm < 0) | at_mouth
            inside = (worst < 0) & active[:, None] & ~exempt
            for i, j in zip(*np.nonzero(inside), strict=True):
                pts[i] -= worst[i, j] * self.normals[j, side[i, j]]

    def __call__(self, path: FloatArray, move: Move) -> FloatArray:
        """Return the predicted centreline: (M, 2) float64 board mm."""
        length = float(arc_lengths(path)[-1])
        n_seg = max(2, round(length / self.segment_mm))
        pts = resample_path(path, n_seg + 1)
        n = len(pts)
        seg = float(length / n_seg)
        p = int(np.argmin(np.hypot(*(pts - np.asarray(move.pick_mm)).T)))
        held = sorted({int(np.argmin(np.hypot(*(pts - np.asarray(h)).T)))
                       for h in move.holds_mm} - {p})
        lo = max((h for h in held if h < p), default=0)
        hi = min((h for h in held if h > p), default=n - 1)
        fixed = {h: (float(pts[h, 0]), float(pts[h, 1])) for h in held}
        if len(self.offsets):  # links under a tunnel (footprint, not inflated) stay under it
            worst, _ = self._signed(pts)
            exempt = ((worst + self.cable_radius_mm) < 0) & self.tunnel[None]
        else:
            exempt = np.zeros((n, 0), dtype=bool)
        lift = int(self.lift_mm // seg)
        idx = np.arange(n)
        ground = np.abs(idx - p) > lift
        for h in held:
            ground[h] = False
        start = pts[p].copy()
        goal = np.asarray(move.place_mm, dtype=np.float64)
        steps = max(1, math.ceil(math.dist(start, goal) / self.step_mm))
        xs, ys = pts[:, 0].tolist(), pts[:, 1].tolist()
        for k in range(1, steps + 1):
            gx, gy = start + (goal - start) * (k / steps)
            xs[p], ys[p] = float(gx), float(gy)
            _drag(xs, ys, seg, p, lo, fixed)
            _drag(xs, ys, seg, p, hi, fixed)
            pts[:, 0], pts[:, 1] = xs, ys
            self._push_out(pts, ground, exempt)
            xs, ys = pts[:, 0].tolist(), pts[:, 1].tolist()
        free = np.ones(n, dtype=bool)
        for h in held:
            free[h] = False
        for _ in range(GEO_SETTLE_PASSES):  # lower the lifted part
            self._push_out(pts, free, exempt)
            xs, ys = pts[:, 0].tolist(), pts[:, 1].tolist()
            _drag(xs, ys, seg, p, lo, fixed)
            _drag(xs, ys, seg, p, hi, fixed)
            pts[:, 0], pts[:, 1] = xs, ys
        return pts


def _drag(xs: list[float], ys: list[float], seg: float, p: int, stop: int,
          fixed: dict[int, tuple[float, float]]) -> None:
    """Pull links ``p +- 1 ... stop`` after link ``p`` (in place); a held ``stop`` stays.

    Follow-the-leader towards ``stop``; when ``stop`` is held, a backward pass from it
    (FABRIK) restores its place, and the link next to the grasp may be left longer.
    """
    if stop == p:
        return
    step = 1 if stop > p else -1
    for k in range(p + step, stop + step, step):
        q = k - step
        dx, dy = xs[k] - xs[q], ys[k] - ys[q]
        d = math.hypot(dx, dy)
        if d > seg:
            xs[k], ys[k] = xs[q] + dx * seg / d, ys[q] + dy * seg / d
    if stop not in fixed:
        return
    xs[stop], ys[stop] = fixed[stop]
    for k in range(stop - step, p, -step):
        q = k + step
        dx, dy = xs[k] - xs[q], ys[k] - ys[q]
        d = math.hypot(dx, dy)
        if d > seg:
            xs[k], ys[k] = xs[q] + dx * seg / d, ys[q] + dy * seg / d
