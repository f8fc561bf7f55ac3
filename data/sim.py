"""A 2-D physics simulation of a cable lying on a task board, for closed-loop experiments.

The cable is a chain of short rigid capsules (pymunk bodies) joined by pivots, with damped
rotary springs for bending stiffness and damping, and table friction from a velocity-only
pivot + gear joint to the static body per segment (limited ``max_force``: Coulomb-like
friction). Components are static obstacles with their true outlines; a tunnel is its two
walls (its outline less the two mouths), so the cable can slide in and out through the
entrances but not through the sides. The board edges are not walls: the table is a plane.

The robot primitive is :meth:`CableSim.pick_place`: grasp, lift (the grasped neighbourhood
clears the components), carry in a straight line at a bounded speed, lower (resolving any
overlap with a component), release and settle. See docs/simulation.md.

Frame and units: board frame, millimetres, (x, y); time in seconds of simulated time.
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pymunk
import pymunk.batch
import shapely

from data.board import BoardSpec, Circle, Rect, shape_geometry, shape_outline
from data.errors import SimulationError
from data.sim_geometry import (
    TunnelGeometry,
    polyline_length,
    resample_polyline,
    segment_lines,
    shortest_exit,
    tunnel_geometry,
    tunnel_runs,
    wrap_around,
)
from data.sim_types import ActionRecord, SimParams

FloatArray = npt.NDArray[np.float64]

_CAT_CABLE = 0b01
_CAT_BOARD = 0b10
_CABLE_GROUP = 1
_ALL = 0xFFFFFFFF
#: How often (steps) the under-a-tunnel flags are updated.
_FLAG_PERIOD = 5


def _tunnel_category(k: int) -> int:
    return 1 << (2 + k)
#: Vertices of the polygon standing for an elliptical component.
_ELLIPSE_SIDES = 32


class CableSim:
    """A cable on a board, simulated with pymunk.

    Args:
        board: the board; its components become static obstacles.
        path_mm: (N, 2) float64 initial centreline, board frame, mm; it is resampled into
            segments of about ``segment_mm``, keeping its length.
        segment_mm: target segment length, mm.
        seed: seeds the only random choice (the side a segment is pushed to when it lies
            exactly across a component), so equal seeds give bit-identical runs.
        params: physical parameters.

    Raises:
        SimulationError: for a path that is not (N >= 2, 2) and finite, or shorter than two
            segments.
    """

    def __init__(self, board: BoardSpec, path_mm: FloatArray, *, segment_mm: float = 10.0,
                 seed: int = 0, params: SimParams | None = None) -> None:
        p = np.asarray(path_mm, dtype=np.float64)
        if p.ndim != 2 or p.shape[0] < 2 or p.shape[1] != 2 or not np.isfinite(p).all():
            raise SimulationError(f"path_mm: expected a finite (N >= 2, 2) array, got shape "
                                  f"{p.shape!r}")
        length = polyline_length(p)
        n = round(length / segment_mm)
        if n < 2:
            raise SimulationError(f"path_mm: cable of {length:.1f} mm is shorter than two "
                                  f"segments of {segment_mm!r} mm")
        self.board = board
        self.params = params or SimParams()
        self._rng = np.random.default_rng(seed)
        self._seg_len = length / n
        self._build_space()
        self._build_board()
        self._build_cable(resample_polyline(p, n))
        self._unwind()  # angles from atan2: a cable heading along -x has +pi next to -pi
        self.steps_total = 0
        self.resolve(range(n))
        self._flag_threaded(range(n))
        self.settle()

    # --- construction ----------------------------------------------------------------------

    def _build_space(self) -> None:
        prm = self.params
        self.space = pymunk.Space()
        self.space.iterations = prm.iterations
        self.space.gravity = (0.0, 0.0)
        self._friction_force = prm.friction_coeff * prm.gravity_mm_s2 * prm.segment_mass
        # Friction spread along a segment resists turning about its centre with about f*L/4.
        self._friction_torque = self._friction_force * self._seg_len / 4

    def _build_board(self) -> None:
        prm = self.params
        static = self.space.static_body
        board_filter = pymunk.ShapeFilter(categories=_CAT_BOARD)
        geo = _board_geometry(self.board, prm.cable_radius_mm, prm.wall_radius_mm)
        self.tunnels: tuple[TunnelGeometry, ...] = geo.tunnels
        self._solids = geo.solids
        shapes: list[pymunk.Shape] = []
        for comp in self.board.components:
            if comp.tunnel is not None:
                continue
            sh = comp.shape
            if isinstance(sh, Circle):
                shapes.append(pymunk.Circle(static, sh.radius, offset=sh.center))
            elif isinstance(sh, Rect):
                shapes.append(pymunk.Poly(static, [tuple(v) for v in shape_outline(sh)]))
            else:
                pts = shape_outline(sh, sides=_ELLIPSE_SIDES)
                shapes.append(pymunk.Poly(static, [tuple(v) for v in pts]))
        for tun in self.tunnels:
            for a, b in tun.walls:
                shapes.append(pymunk.Segment(static, tuple(a), tuple(b), prm.wall_radius_mm))
        for s in shapes:
            s.filter = board_filter
        for k, tun in enumerate(self.tunnels):
            # The solid footprint stops segments not under this tunnel; the walls stop all.
            solid = pymunk.Poly(static, [tuple(v) for v in
                                         np.asarray(tun.footprint.exterior.coords)[:-1]])
            solid.filter = pymunk.ShapeFilter(categories=_tunnel_category(k))
            shapes.append(solid)
        for s in shapes:
            s.friction = 0.0
        self.space.add(*shapes)
        self._tunnel_zone, self._mouth_zone = geo.tunnel_zone, geo.mouth_zone
        self._wall_lines, self._tunnel_bounds = geo.wall_lines, geo.tunnel_bounds
        self._inflated, self._inflated_tree = geo.inflated, geo.inflated_tree
        self._tunnel_obstacle = geo.tunnel_obstacle

    def _build_cable(self, pts: FloatArray) -> None:
        prm = self.params
        L, r, m = self._seg_len, prm.cable_radius_mm, prm.segment_mass
        static = self.space.static_body
        n_seg = len(pts) - 1
        #: under[i, k]: segment i lies under tunnel k (does not collide with its solid).
        self._under = np.zeros((n_seg, len(self.tunnels)), dtype=bool)
        self._lifted = np.zeros(n_seg, dtype=bool)
        self._masks = [_ALL] * n_seg
        moment = pymunk.moment_for_segment(m, (-L / 2, 0), (L / 2, 0), r)
        self.bodies: list[pymunk.Body] = []
        self.shapes: list[pymunk.Segment] = []
        self._slide: list[pymunk.PivotJoint] = []
        self._turn: list[pymunk.GearJoint] = []
        items: list[pymunk.Body | pymunk.Shape | pymunk.Constraint] = []
        for a, b in itertools.pairwise(pts):
            body = pymunk.Body(m, moment)
            body.position = tuple((a + b) / 2)
            body.angle = math.atan2(b[1] - a[1], b[0] - a[0])
            shape = pymunk.Segment(body, (-L / 2, 0), (L / 2, 0), r)
            shape.filter = pymunk.ShapeFilter(group=_CABLE_GROUP, categories=_CAT_CABLE)
            shape.friction = 0.0
            slide = pymunk.PivotJoint(static, body, (0, 0), (0, 0))
            slide.max_bias = 0.0
            slide.max_force = self._friction_force
            turn = pymunk.GearJoint(static, body, 0.0, 1.0)
            turn.max_bias = 0.0
            turn.max_force = self._friction_torque
            self.bodies.append(body)
            self.shapes.append(shape)
            self._slide.append(slide)
            self._turn.append(turn)
            items += [body, shape, slide, turn]
        hold = self._friction_force * L / 2 + self._friction_torque
        k = prm.bend_stiffness * hold
        damping = prm.bend_damping * 2 * math.sqrt(k * moment)
        for a_body, b_body in zip(self.bodies[:-1], self.bodies[1:], strict=True):
            items.append(pymunk.PivotJoint(a_body, b_body, (L / 2, 0), (-L / 2, 0)))
            items.append(pymunk.DampedRotarySpring(a_body, b_body, 0.0, k, damping))
        self.space.add(*items)
        ids = np.array([b.id for b in self.bodies], np.uintp)
        self._ids_order = np.argsort(ids)
        self._ids_sorted = ids[self._ids_order]
        self._buffer = pymunk.batch.Buffer()
        self._take_ids = np.zeros(0, np.uintp)
        self._take = np.zeros(0, np.intp)

    # --- state -----------------------------------------------------------------------------

    @property
    def n_segments(self) -> int:
        """Return the number of segments."""
        return len(self.bodies)

    def path_mm(self) -> FloatArray:
        """Return the centreline: (n_segments + 1, 2) float64 segment joints, board mm."""
        half = self._seg_len / 2
        pos = self._read(pymunk.batch.BodyFields.POSITION)
        ang = self._read(pymunk.batch.BodyFields.ANGLE)[:, 0]
        u = np.stack([np.cos(ang), np.sin(ang)], axis=1) * half
        tails, heads = pos - u, pos + u
        out = np.empty((len(pos) + 1, 2))
        out[0], out[-1] = tails[0], heads[-1]
        out[1:-1] = (heads[:-1] + tails[1:]) / 2
        return out

    def length_mm(self) -> float:
        """Return the length of the current centreline, mm."""
        return polyline_length(self.path_mm())

    def threaded_tunnels(self) -> tuple[str, ...]:
        """Return the ids of the tunnels the cable lies in, entered through an entrance."""
        pts = self.path_mm()
        return tuple(t.component_id for t in self.tunnels
                     if any(run.threaded for run in tunnel_runs(pts, t)))

    def overlaps(self, tolerance_mm: float = 1.0) -> list[tuple[int, str]]:
        """Return (segment, component id) for segments resting inside a component.

        A segment overlaps a solid component when its centreline comes closer than the cable
        radius less ``tolerance_mm``; it overlaps a tunnel when it lies in the footprint in a
        run that did not enter through the mouths.
        """
        pts = self.path_mm()
        segs = segment_lines(pts)
        clear = self.params.cable_radius_mm - tolerance_mm
        out: list[tuple[int, str]] = []
        for cid, geom in self._solids:
            d = shapely.distance(geom, segs)
            out += [(int(i), cid) for i in np.flatnonzero(d < clear)]
        for tun in self.tunnels:
            for run in tunnel_runs(pts, tun):
                if not run.threaded:
                    out += [(i, tun.component_id) for i in range(run.first, run.last + 1)]
        return sorted(out)

    def kinetic_speed_mm_s(self) -> float:
        """Return the largest speed (mm/s) of any segment's centre or end."""
        half = self._seg_len / 2
        v = self._read(pymunk.batch.BodyFields.VELOCITY)
        w = self._read(pymunk.batch.BodyFields.ANGULAR_VELOCITY)[:, 0]
        speed = np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2) + np.abs(w) * half
        return float(speed.max())

    def _read(self, field: pymunk.batch.BodyFields) -> FloatArray:
        """Return one field of the segments' bodies, (n_segments, k) float64 in segment order.

        One batched read of the space (pymunk.batch) instead of a Python property access per
        body (about 8x faster for 40 segments); the gripper's and other bodies are dropped by
        their ids. One field per read: pymunk 7.4 packs several in another order than 7.3.
        """
        buf = self._buffer
        buf.clear()
        pymunk.batch.get_space_bodies(self.space, pymunk.batch.BodyFields.BODY_ID | field, buf)
        ids = np.frombuffer(buf.int_buf(), np.uintp)
        vals = np.frombuffer(buf.float_buf(), np.float64).reshape(len(ids), -1)
        if len(ids) != len(self._take_ids) or not np.array_equal(ids, self._take_ids):
            # the space's body order changes only when bodies come and go (a gripper)
            at = np.minimum(np.searchsorted(self._ids_sorted, ids), len(self._ids_sorted) - 1)
            mine = np.flatnonzero(self._ids_sorted[at] == ids)
            self._take = mine[np.argsort(self._ids_order[at[mine]])]
            self._take_ids = ids.copy()
        out: FloatArray = vals[self._take]
        return out

    # --- stepping --------------------------------------------------------------------------

    def step(self, n: int = 1) -> None:
        """Advance the simulation by ``n`` steps of ``params.dt_s``."""
        dt = self.params.dt_s
        for _ in range(n):
            self.space.step(dt)
            self.steps_total += 1
            if self.steps_total % _FLAG_PERIOD == 0 and self.tunnels:
                self._update_tunnel_flags()

    def _unwind(self, indices: Sequence[int] | None = None) -> None:
        """Turn segments by whole turns so that neighbours differ by at most half a turn.

        A rotary spring acts on the raw difference of its bodies' angles: a cable end swung
        round its joint while carried (through a fold) would keep a whole turn wound in its
        spring, and on release fold back 30-40 mm to unwind it. The bend is the wrapped angle.
        ``indices``: a contiguous run of segments (and its two neighbours); default all.
        """
        lo, hi = (0, self.n_segments - 1) if indices is None else (
            max(0, min(indices) - 1), min(self.n_segments - 1, max(indices) + 1))
        prev = self.bodies[lo].angle
        for body in self.bodies[lo + 1:hi + 1]:
            turns = round((body.angle - prev) / math.tau)
            if turns:
                body.angle -= turns * math.tau
            prev = body.angle

    # --- tunnels ---------------------------------------------------------------------------

    def under_tunnel(self) -> dict[str, tuple[int, ...]]:
        """Return, per tunnel id, the segments flagged as lying under it."""
        return {t.component_id: tuple(int(i) for i in np.flatnonzero(self._under[:, k]))
                for k, t in enumerate(self.tunnels)}

    def _refresh_filters(self, indices: Sequence[int] | range) -> None:
        for i in indices:
            if self._lifted[i]:
                mask = 0
            else:
                mask = _ALL
                for k in np.flatnonzero(self._under[i]):
                    mask &= ~_tunnel_category(int(k))
            if mask != self._masks[i]:
                self._masks[i] = mask
                self.shapes[i].filter = pymunk.ShapeFilter(
                    group=_CABLE_GROUP, categories=_CAT_CABLE, mask=mask)

    def _update_tunnel_flags(self) -> None:
        """Flag segments entering a mouth as under the tunnel; unflag those that left it."""
        pts = self.path_mm()
        mids = (pts[:-1] + pts[1:])[:, None, :] / 2
        pad, b = self._seg_len / 2, self._tunnel_bounds
        # (n_segments, n_tunnels): near the tunnel's zone, or flagged under it
        near = ((mids > b[None, :, :2] - pad) & (mids < b[None, :, 2:] + pad)).all(axis=2)
        look = (near | self._under) & ~self._lifted[:, None]
        if not look.any():
            return
        segs = shapely.linestrings(np.stack([pts[:-1], pts[1:]], axis=1))
        changed: list[int] = []
        for k in np.flatnonzero(look.any(axis=0)):
            idx = np.flatnonzero(look[:, k])
            was = self._under[idx, k]
            touching = shapely.intersects(self._tunnel_zone[k], segs[idx])
            new = touching & was
            fresh = touching & ~was
            if fresh.any():
                # A segment lying across a wall is not entering through the mouth.
                j = idx[fresh]
                new[fresh] = (shapely.intersects(self._mouth_zone[k], segs[j])
                              & ~shapely.intersects(self._wall_lines[k], segs[j]))
            diff = idx[new != was]
            if len(diff):
                self._under[idx, k] = new
                changed += diff.tolist()
        if changed:
            self._refresh_filters(sorted(set(changed)))

    def _flag_threaded(self, indices: Sequence[int] | range) -> None:
        """Set the tunnel flags of these segments from where the cable lies now."""
        pts = self.path_mm()
        want = np.zeros(self.n_segments, dtype=bool)
        want[list(indices)] = True
        for k, tun in enumerate(self.tunnels):
            inside = np.zeros(self.n_segments, dtype=bool)
            for run in tunnel_runs(pts, tun):
                if run.threaded:
                    inside[run.first:run.last + 1] = True
            self._under[want, k] = inside[want]
        self._refresh_filters(indices)

    def settle(self, max_steps: int | None = None) -> tuple[int, bool]:
        """Step until no segment moves faster than ``settle_speed_mm_s``; return (steps, ok)."""
        cap = self.params.settle_max_steps if max_steps is None else max_steps
        self._unwind()
        steps = 0
        while steps < cap:
            self.step(5)
            steps += 5
            if self.kinetic_speed_mm_s() < self.params.settle_speed_mm_s:
                return steps, True
        return steps, False

    # --- resolving overlaps ----------------------------------------------------------------

    def resolve(self, indices: Sequence[int] | range, taper: int = 3) -> int:
        """Push the cable out of the components that these segments lie in; return the count.

        For each obstacle (a solid component inflated by the cable radius, or a tunnel
        footprint the cable crosses through a wall) and each maximal run of consecutive
        segments inside it that holds one of ``indices``: a run that crosses the obstacle is
        re-routed around it the shorter way (the cable falls off the component on the side
        nearer to where it lay); a run holding a cable end is translated along the shortest
        of 24 directions that clears it, the ``taper`` segments either side by a decreasing
        part of it. The joints and contacts settle the rest.
        """
        wanted = set(indices)
        moved: set[int] = set()
        for _ in range(4):
            pts = self.path_mm()
            segs = segment_lines(pts)
            obstacles: list[tuple[shapely.Polygon, list[list[int]]]] = []
            seg_idx, geom_idx = self._inflated_tree.query(segs, predicate="intersects")
            per: dict[int, list[int]] = {}
            for si, g in zip(seg_idx.tolist(), geom_idx.tolist(), strict=True):
                per.setdefault(g, []).append(si)
            for g, idx in sorted(per.items()):
                runs = [c for c in _chunks(sorted(idx)) if wanted.intersection(c)]
                if runs:
                    obstacles.append((self._inflated[g], runs))
            for k, tun in enumerate(self.tunnels):
                runs = [list(range(run.first, run.last + 1)) for run in tunnel_runs(pts, tun)
                        if not run.threaded
                        and wanted.intersection(range(run.first, run.last + 1))]
                if runs:
                    obstacles.append((self._tunnel_obstacle[k], runs))
            if not obstacles:
                break
            for obstacle, runs in obstacles:
                for chunk in runs:
                    self._move_out(pts, chunk, obstacle, taper)
                    moved.update(chunk)
                    wanted.update(range(chunk[0] - taper, chunk[-1] + taper + 1))
        return len(moved)

    def _move_out(self, pts: FloatArray, chunk: list[int], obstacle: shapely.Polygon,
                  taper: int) -> None:
        """Move the segments of ``chunk`` (a run inside ``obstacle``) out of it."""
        n = self.n_segments
        lo, hi = chunk[0], chunk[-1]
        # Grow the run until its end vertices are outside the obstacle (or are cable ends).
        while lo > 0 and obstacle.contains(shapely.Point(pts[lo])):
            lo -= 1
        while hi < n - 1 and obstacle.contains(shapely.Point(pts[hi + 1])):
            hi += 1
        route = wrap_around(pts[lo:hi + 2], obstacle)
        if route is not None:
            # Borrow segments from both sides until the detour's length is covered.
            while polyline_length(route) > (hi - lo + 1) * self._seg_len and (
                    lo > 0 or hi < n - 1):
                lo, hi = max(0, lo - 1), min(n - 1, hi + 1)
                route = wrap_around(pts[lo:hi + 2], obstacle)
                if route is None:
                    break
        chunk = list(range(lo, hi + 1))
        if route is not None:
            new = resample_polyline(route, hi - lo + 1)
            for k, i in enumerate(chunk):
                a, b = new[k], new[k + 1]
                self._place_body(i, (a + b) / 2, math.atan2(b[1] - a[1], b[0] - a[0]))
            return
        phase = float(self._rng.uniform(0.0, 2 * math.pi / 24))
        shift = shortest_exit(pts[chunk[0]:chunk[-1] + 2], obstacle, phase)
        weights = dict.fromkeys(chunk, 1.0)
        for j in range(1, taper + 1):
            for i in (chunk[0] - j, chunk[-1] + j):
                if 0 <= i < n and i not in weights:
                    weights[i] = 1.0 - j / (taper + 1)
        for i, w in weights.items():
            b = self.bodies[i]
            self._place_body(i, np.asarray(b.position) + shift * w, b.angle)

    def _place_body(self, i: int, xy: FloatArray, angle: float) -> None:
        b = self.bodies[i]
        b.position = (float(xy[0]), float(xy[1]))
        b.angle = angle
        b.velocity = (0.0, 0.0)
        b.angular_velocity = 0.0

    # --- the robot primitive ---------------------------------------------------------------

    def _nearest(self, xy: Sequence[float]) -> tuple[int, FloatArray]:
        """Return the segment nearest ``xy`` and the nearest point on it, local frame."""
        pts = self.path_mm()
        p = np.asarray(xy, dtype=np.float64)
        a, b = pts[:-1], pts[1:]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        q = a + ab * t[:, None]
        i = int(np.argmin(np.hypot(*(q - p).T)))
        return i, np.array([(t[i] - 0.5) * self._seg_len, 0.0])

    def _set_lifted(self, indices: Sequence[int], lifted: bool) -> None:
        scale = self.params.lifted_friction if lifted else 1.0
        for i in indices:
            self._lifted[i] = lifted
            self._slide[i].max_force = self._friction_force * scale
            self._turn[i].max_force = self._friction_torque * scale
        self._refresh_filters(indices)

    def _lift_set(self, seg: int, lift_radius_mm: float) -> list[int]:
        """Return the segments lifted with ``seg``: a few either side, none under a tunnel.

        A segment under a tunnel cannot be lifted (the tunnel is over it): the gripper then
        drags it along the table, and the lifted range stops at the tunnel.
        """
        under: npt.NDArray[np.bool_] = np.asarray(self._under.any(axis=1))
        if under[seg]:
            return []
        reach = max(1, round(lift_radius_mm / self._seg_len))
        lo = seg
        while lo - 1 >= max(0, seg - reach) and not under[lo - 1]:
            lo -= 1
        hi = seg
        while hi + 1 <= min(self.n_segments - 1, seg + reach) and not under[hi + 1]:
            hi += 1
        return list(range(lo, hi + 1))

    def pick_place(self, pick_mm: Sequence[float], place_mm: Sequence[float], *,
                   fixed_mm: Sequence[Sequence[float]] = (),
                   via_mm: Sequence[Sequence[float]] = (),
                   lift_radius_mm: float = 30.0) -> ActionRecord:
        """Grasp the cable nearest ``pick_mm``, carry it to ``place_mm``, release, settle.

        Args:
            pick_mm, place_mm: (x, y) board mm.
            fixed_mm: points (x, y) mm where extra grippers hold the cable still during the
                move (the nearest segment to each is pinned).
            via_mm: points (x, y) mm the carry passes through, in order, on straight lines
                (e.g. a cable end led through a tunnel along its axis).
            lift_radius_mm: the segments within this arc length of the grasp are lifted:
                they pass over components while carried.

        Raises:
            SimulationError: for a non-finite point.
        """
        for name, xy in (("pick_mm", pick_mm), ("place_mm", place_mm), *(
                (f"fixed_mm[{k}]", f) for k, f in enumerate(fixed_mm)), *(
                (f"via_mm[{k}]", v) for k, v in enumerate(via_mm))):
            if len(xy) != 2 or not np.isfinite(np.asarray(xy, dtype=np.float64)).all():
                raise SimulationError(f"{name}: expected a finite (x, y), got {xy!r}")
        t0 = time.perf_counter()
        start_steps = self.steps_total
        prm = self.params
        seg, anchor = self._nearest(pick_mm)
        body = self.bodies[seg]
        lifted = self._lift_set(seg, lift_radius_mm)
        whole = self._friction_force * self.n_segments

        holds: list[tuple[pymunk.PivotJoint, pymunk.GearJoint]] = []
        for f in fixed_mm:
            i, loc = self._nearest(f)
            if i in lifted:
                continue
            b = self.bodies[i]
            pin = pymunk.PivotJoint(self.space.static_body, b,
                                    _xy(b.local_to_world(_xy(loc))), _xy(loc))
            pin.max_force = prm.hold_force * whole
            lock = pymunk.GearJoint(self.space.static_body, b, b.angle, 1.0)
            lock.max_force = prm.hold_force * whole * self._seg_len
            holds.append((pin, lock))
            self.space.add(pin, lock)
        strained = [0] * len(holds)  # consecutive steps at the force limit; -1: let go
        released = 0

        grip_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        start = np.asarray(body.local_to_world(_xy(anchor)))
        grip_body.position = _xy(start)
        grip = pymunk.PivotJoint(grip_body, body, (0, 0), _xy(anchor))
        grip.max_force = prm.grip_force * whole
        self.space.add(grip_body, grip)
        self._set_lifted(lifted, True)

        target = np.asarray(place_mm, dtype=np.float64)
        dt, speed = prm.dt_s, prm.carry_speed_mm_s
        leg_start = start
        for leg_end in [*(np.asarray(v, dtype=np.float64) for v in via_mm), target]:
            dist = float(np.hypot(*(leg_end - leg_start)))
            if dist > 0:
                direction = (leg_end - leg_start) / dist
                travelled = 0.0
                while travelled < dist:
                    v = min(speed, (dist - travelled) / dt)
                    grip_body.velocity = _xy(direction * v)
                    self.step()
                    travelled += v * dt
                    if lifted and self.steps_total % _FLAG_PERIOD == 0:
                        self._unwind(lifted)  # the swinging, lifted part
                    released += self._release_strained(holds, strained)
            leg_start = leg_end
        grip_body.velocity = (0.0, 0.0)
        grip_body.position = _xy(target)
        for _ in range(20):
            self.step(5)
            if np.hypot(*(np.asarray(body.local_to_world(_xy(anchor))) - target)) < 0.5:
                break
        # Lower: the lifted part must not come down inside a component.
        resolved = self.resolve(lifted)
        self._set_lifted(lifted, False)
        self._flag_threaded(lifted)
        self._unwind()
        self.step(10)
        error = float(np.hypot(*(np.asarray(body.local_to_world(_xy(anchor))) - target)))
        self.space.remove(grip, grip_body)
        _, settled = self.settle()
        kept = [c for k, h in enumerate(holds) if strained[k] >= 0 for c in h]
        if kept:
            self.space.remove(*kept)
            _, settled = self.settle()
        return ActionRecord(steps=self.steps_total - start_steps,
                            wall_ms=(time.perf_counter() - t0) * 1000.0, settled=settled,
                            segment=seg, place_error_mm=error, resolved=resolved,
                            released=released)

    def _release_strained(self, holds: list[tuple[pymunk.PivotJoint, pymunk.GearJoint]],
                          strained: list[int]) -> int:
        """Let go of the holds that worked at their force limit too long; return how many.

        ``strained[k]`` counts hold k's consecutive steps at the limit, -1 once let go
        (updated in place).
        """
        out = 0
        dt = self.params.dt_s
        for k, (pin, lock) in enumerate(holds):
            if strained[k] < 0:
                continue
            at_limit = pin.impulse / dt >= 0.95 * pin.max_force
            strained[k] = strained[k] + 1 if at_limit else 0
            if strained[k] >= self.params.release_steps:
                self.space.remove(pin, lock)
                strained[k] = -1
                out += 1
        return out


@dataclass(frozen=True)
class _BoardGeometry:
    """A board's obstacle geometry (shapely, mm) for one cable radius, shared by simulations."""

    tunnels: tuple[TunnelGeometry, ...]
    solids: list[tuple[str, shapely.Polygon]]  # (component id, outline), tunnels left out
    tunnel_zone: list[shapely.Polygon]  # a footprint grown to where a segment touches it
    mouth_zone: list[shapely.Geometry]  # both mouths, grown by the mouth and cable widths
    wall_lines: list[shapely.MultiLineString]
    tunnel_bounds: FloatArray  # (n_tunnels, 4) the zones' bounds
    inflated: list[shapely.Geometry]  # the solids grown by the cable radius and a margin
    inflated_tree: shapely.STRtree
    tunnel_obstacle: list[shapely.Geometry]


@functools.lru_cache(maxsize=8)
def _board_geometry(board: BoardSpec, cable_radius_mm: float,
                    wall_radius_mm: float) -> _BoardGeometry:
    """Return the board's obstacle geometry (the same for every simulation of it: the
    lookahead builds one per candidate move)."""
    tunnels = tuple(tunnel_geometry(c) for c in board.components if c.tunnel is not None)
    solids = [(c.id, shape_geometry(c.shape)) for c in board.components if c.tunnel is None]
    reach = cable_radius_mm + 1.0
    zone = [t.footprint.buffer(reach, quad_segs=4) for t in tunnels]
    r = cable_radius_mm + 0.5
    inflated = [g.buffer(r, quad_segs=8) for _, g in solids]
    geo = _BoardGeometry(
        tunnels, solids, zone,
        [shapely.union_all([shapely.Point(e).buffer(t.mouth_half_mm + cable_radius_mm,
                                                    quad_segs=4) for e in t.entrances])
         for t in tunnels],
        [shapely.multilinestrings(t.walls) for t in tunnels],
        np.array([z.bounds for z in zone]).reshape(-1, 4),
        inflated, shapely.STRtree(inflated),
        [t.footprint.buffer(r + wall_radius_mm, quad_segs=8) for t in tunnels])
    for g in (*geo.tunnel_zone, *geo.mouth_zone, *geo.wall_lines):
        shapely.prepare(g)  # the flags test them every few steps
    return geo


def _chunks(indices: Sequence[int]) -> list[list[int]]:
    """Split sorted indices into runs of consecutive integers."""
    out: list[list[int]] = []
    for i in indices:
        if out and i == out[-1][-1] + 1:
            out[-1].append(i)
        else:
            out.append([i])
    return out


def _xy(v: FloatArray | Sequence[float]) -> tuple[float, float]:
    """Return a 2-vector as a pymunk-friendly (x, y) tuple of floats."""
    return (float(v[0]), float(v[1]))
