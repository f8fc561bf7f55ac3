"""Records passed between the stages: graph, sequences, plans, detections, failures.

Units and frames are in the field names and docstrings: ``*_mm`` is the board frame in
millimetres (x right, y up), ``*_px`` is image pixels (x = column, y = row).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from data.board import XY, BoardSpec

FloatArray = npt.NDArray[np.float64]

#: The outside vertex of the spatial graph.
OUTSIDE = -1

#: A cable configuration: the ordered G_s vertex ids it passes.
Sequence = tuple[int, ...]


# --- spatial representation graph ------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Region:
    """One convex region of the decomposition.

    Attributes:
        id: 0..n-1, deterministic for a board.
        polygon: (N, 2) float64, board frame, mm, (x, y), counter-clockwise, not closed.
        centroid: (x, y) mm.
        neighbours: sorted vertex ids adjacent in G_s (regions, -1, tunnel entrances).
    """

    id: int
    polygon: FloatArray
    centroid: XY
    neighbours: tuple[int, ...]


@dataclass(frozen=True)
class TunnelVertex:
    """A tunnel entrance as a vertex of G_s.

    Attributes:
        id: vertex id, numbered after the regions (n, n+1, ...) in component order.
        component_id: the tunnel component.
        entrance: 0 or 1, the index in the component's ``tunnel.entrances``.
        xy: the entrance point, mm.
        region: the region the entrance lies in, or -1 when it is outside the board.
        twin: the vertex id of the other entrance of the same tunnel.
    """

    id: int
    component_id: str
    entrance: int
    xy: XY
    region: int
    twin: int


@dataclass(frozen=True, eq=False)
class RegionGraph:
    """The spatial representation graph G_s of a board (paper, section III)."""

    board: BoardSpec
    regions: tuple[Region, ...]
    tunnels: tuple[TunnelVertex, ...]
    edges: tuple[tuple[int, int], ...]  # sorted (a, b) with a < b
    _adj: dict[int, tuple[int, ...]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        adj: dict[int, set[int]] = {OUTSIDE: set()}
        for r in self.regions:
            adj[r.id] = set()
        for t in self.tunnels:
            adj[t.id] = set()
        for a, b in self.edges:
            adj[a].add(b)
            adj[b].add(a)
        object.__setattr__(self, "_adj", {k: tuple(sorted(v)) for k, v in adj.items()})

    @property
    def n_regions(self) -> int:
        """Return the number of regions."""
        return len(self.regions)

    @property
    def vertices(self) -> tuple[int, ...]:
        """Return every vertex id, sorted: -1, regions, tunnel entrances."""
        return tuple(sorted(self._adj))

    def has_vertex(self, v: int) -> bool:
        """Return whether ``v`` is a vertex of the graph."""
        return v in self._adj

    def neighbours(self, v: int) -> tuple[int, ...]:
        """Return the sorted neighbours of vertex ``v``."""
        return self._adj[v]

    def is_tunnel(self, v: int) -> bool:
        """Return whether ``v`` is a tunnel-entrance vertex."""
        return v >= self.n_regions

    def tunnel(self, v: int) -> TunnelVertex:
        """Return the tunnel vertex with id ``v``."""
        return self.tunnels[v - self.n_regions]

    def point(self, v: int) -> XY | None:
        """Return a representative point (mm) of vertex ``v``; None for the outside."""
        if v == OUTSIDE:
            return None
        if self.is_tunnel(v):
            return self.tunnel(v).xy
        return self.regions[v].centroid


@dataclass(frozen=True, eq=False)
class Encoding:
    """A cable path encoded as a G_s sequence, with where along the path each element lies.

    Attributes:
        sequence: the vertex ids.
        spans_mm: (len(sequence), 2) float64 arc-length interval [start, end] in mm along
            ``path_mm`` of each element (zero length for vertices filled in between two
            non-adjacent ones, or for tunnel entrances; the regions round a tunnel that the
            path passes over without threading it share that passage's span).
        path_mm: (N, 2) float64 the encoded polyline, board frame, mm.
    """

    sequence: Sequence
    spans_mm: FloatArray
    path_mm: FloatArray

    @functools.cached_property
    def arc_mm(self) -> FloatArray:
        """Return the (N,) float64 cumulative arc length of ``path_mm`` at each point, mm."""
        p = self.path_mm
        out: FloatArray = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        return out

    def point_at(self, s_mm: float) -> XY:
        """Return the path point (x, y) mm at arc length ``s_mm`` (clamped to the path)."""
        p = self.path_mm
        if len(p) == 1:
            return (float(p[0, 0]), float(p[0, 1]))
        cum = self.arc_mm
        s = min(max(s_mm, 0.0), float(cum[-1]))
        return (float(np.interp(s, cum, p[:, 0])), float(np.interp(s, cum, p[:, 1])))

    def element_point(self, k: int) -> XY:
        """Return where the cable passes element ``k``: the middle of its span."""
        a, b = self.spans_mm[k]
        return self.point_at(0.5 * (float(a) + float(b)))

    def entry_point(self, k: int) -> XY:
        """Return where the cable crosses from element ``k - 1`` into element ``k``."""
        return self.point_at(float(self.spans_mm[k, 0]))


# --- planning ------------------------------------------------------------------------------


class EditKind(StrEnum):
    """The three edits of the modified Levenshtein distance."""

    REPLACE = "replace"
    REMOVE = "remove"
    INSERT = "insert"


@dataclass(frozen=True)
class Edit:
    """One edit on the current sequence towards the (possibly reversed) goal.

    Attributes:
        kind: replace s_i by g_j, remove s_i, or insert g_j.
        i: 0-based index in the current sequence (for insert: the element before which g_j
            goes, i.e. between s_{i-1} and s_i).
        j: 0-based index in the matched goal (for remove: the goal element after the gap).
        cost: the edit's cost (1, or the tunnel cost).
    """

    kind: EditKind
    i: int
    j: int
    cost: float


@dataclass(frozen=True)
class Action:
    """A pick-and-place manipulation derived from one edit, in the board frame (mm).

    Attributes:
        step: 0-based order in the plan.
        kind, i, j, cost: as the edit it comes from.
        region_from: the current-sequence vertex at the pick (None for an insert at an end).
        region_to: the goal vertex at the place (None for a remove).
        pick_mm, place_mm: (x, y) mm.
        fixed_before, fixed_after: indices in the current sequence of the nearest matched
            elements before and after the pick point, where other arms may hold the cable.
        fixed_before_mm, fixed_after_mm: their points, mm.
    """

    step: int
    kind: EditKind
    i: int
    j: int
    cost: float
    region_from: int | None
    region_to: int | None
    pick_mm: XY
    place_mm: XY
    fixed_before: int | None = None
    fixed_after: int | None = None
    fixed_before_mm: XY | None = None
    fixed_after_mm: XY | None = None


@dataclass(frozen=True)
class Plan:
    """The edits and actions that turn ``current`` into ``goal`` (or its reverse)."""

    current: Sequence
    goal: Sequence
    reversed: bool
    cost: float
    edits: tuple[Edit, ...]
    actions: tuple[Action, ...]

    @property
    def matched_goal(self) -> Sequence:
        """Return the goal as matched: reversed when ``reversed``."""
        return self.goal[::-1] if self.reversed else self.goal

    @property
    def done(self) -> bool:
        """Return whether the current configuration already matches the goal."""
        return not self.edits

    @property
    def next_action(self) -> Action | None:
        """Return the action to execute next (the paper runs one, then re-plans)."""
        return self.actions[0] if self.actions else None


#: Two moves whose points all agree to this many mm are the same move.
SAME_MOVE_MM = 5.0
#: Place points (mm) that agree to this are one move in a revisited state (``place_key``).
TABU_MM = 10.0
#: A move's place key: its label, its number of holds and its place point to ``TABU_MM``.
PlaceKey = tuple[str, int, int, int]


@dataclass(frozen=True)
class Move:
    """One executable manipulation, board frame, mm.

    Attributes:
        pick_mm, place_mm: (x, y) mm.
        holds_mm: (x, y) mm points held still by other arms during the move.
        label: where the move comes from: ``"paper"`` (a plan action), ``"free"`` (a plan
            action without holds), ``"end"`` (a free end dragged through the edits at that
            end), ``"stretch"`` (a wrong stretch between two fixed points moved as one),
            ``"match"`` (a cable point put on the goal path's point at the same arc fraction),
            ``"thread"`` (a free end led through a tunnel, ``routing.moves.thread_move``),
            ``"lay"`` (a free end led along the whole goal path, ``routing.moves.lay_moves``),
            ``"lay-start"`` (an end put at its goal end before a lay,
            ``routing.moves.lay_step``), ``"finish"`` (a wrong end led along the goal path
            from the last matched element, ``routing.moves.finish_moves``).
        edit: the plan edit's kind (``"replace"``, ``"remove"``, ``"insert"``) or ``"multi"``.
        via_mm: (x, y) mm points the carry passes through on its way to the place point.
    """

    pick_mm: XY
    place_mm: XY
    holds_mm: tuple[XY, ...]
    label: str = "paper"
    edit: str = "multi"
    via_mm: tuple[XY, ...] = ()

    def key(self) -> tuple[int, ...]:
        """Return the move rounded to ``SAME_MOVE_MM``: equal keys are the same move."""
        pts = [self.pick_mm, *self.via_mm, self.place_mm, *sorted(self.holds_mm)]
        return tuple(round(c / SAME_MOVE_MM) for p in pts for c in p)

    def place_key(self) -> PlaceKey:
        """Return the move's label with its number of holds, and its place to ``TABU_MM``.

        The place comes from the goal, the pick from the cable: back in a state already seen
        (the same sequence, the cable lying a little differently), the same move has the
        same place key. The number of holds counts: with a hold and without are two moves
        (seed 1 exp 190: a plan action without a hold pulled the cable's end out of its
        region; with one, it made the edit); ``routing.lookahead.choose_move`` offers a move
        remembered with other holds again only when it is foreseen to change the sequence.
        """
        return (self.label, len(self.holds_mm), round(self.place_mm[0] / TABU_MM),
                round(self.place_mm[1] / TABU_MM))


# --- perception ----------------------------------------------------------------------------


class FailureReason(StrEnum):
    """Why a frame produced no result; expected failures are values, not exceptions."""

    BAD_IMAGE = "bad_image"
    IMAGE_TOO_SMALL = "image_too_small"
    IMAGE_TOO_LARGE = "image_too_large"
    BLANK_IMAGE = "blank_image"
    NO_BOARD = "no_board"
    LAYOUT_MISMATCH = "layout_mismatch"
    NO_CABLE = "no_cable"
    AMBIGUOUS_CABLE = "ambiguous_cable"
    CABLE_OFF_BOARD = "cable_off_board"
    DECODE_ERROR = "decode_error"
    UNREACHABLE = "unreachable"
    ERROR = "error"


@dataclass(frozen=True)
class Failure:
    """An expected failure: a reason and a human-readable detail."""

    reason: FailureReason
    detail: str = ""


@dataclass(frozen=True, eq=False)
class BoardPose:
    """Where the board is in an image: the one boundary between pixels and millimetres.

    Attributes:
        corners_px: (4, 2) float64 pixel (x, y) of the board corners in board-frame order
            (0, 0), (W, 0), (W, H), (0, H).
        H_mm_to_px: (3, 3) float64 homography from board mm (x, y, 1) to pixels (x, y, 1).
    """

    corners_px: FloatArray
    H_mm_to_px: FloatArray

    def mm_to_px(self, pts_mm: FloatArray) -> FloatArray:
        """Map (N, 2) board mm to (N, 2) pixel (x, y)."""
        return _apply_h(self.H_mm_to_px, pts_mm)

    def px_to_mm(self, pts_px: FloatArray) -> FloatArray:
        """Map (N, 2) pixel (x, y) to (N, 2) board mm."""
        inv = np.asarray(np.linalg.inv(self.H_mm_to_px), dtype=np.float64)
        return _apply_h(inv, pts_px)


def _apply_h(H: FloatArray, pts: FloatArray) -> FloatArray:
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    q = np.concatenate([p, np.ones((len(p), 1))], axis=1) @ H.T
    out: FloatArray = q[:, :2] / q[:, 2:3]
    return out


@dataclass(frozen=True, eq=False)
class Centreline:
    """A traced cable, ordered from one end to the other.

    Attributes:
        points_px: (N, 2) float64 pixel (x, y).
        points_mm: (N, 2) float64 board mm (x, y), or None when no board pose is known.
        length_px: polyline length in pixels.
        length_mm: polyline length in mm, or None.
        confidence: 0..1.
    """

    points_px: FloatArray
    points_mm: FloatArray | None
    length_px: float
    length_mm: float | None
    confidence: float


@dataclass(frozen=True, eq=False)
class Layout:
    """A board's recovered layout in one image.

    Attributes:
        board: the spec (given, or built from detections with ``"board": "detect"``).
        pose: the refined board pose.
        residuals_mm: per matched component id, the centre residual in mm.
        missing: ids of spec components not found.
    """

    board: BoardSpec
    pose: BoardPose
    residuals_mm: dict[str, float]
    missing: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class FrameDetection:
    """Everything detection found in one frame.

    Attributes:
        layout: the board, its pose and the component residuals.
        cable: the cable centreline, with ``points_mm`` set.
        times_ms: per-stage wall time, e.g. ``{"board": 3.1, "layout": 0.0, "cable": 9.8}``.
    """

    layout: Layout
    cable: Centreline
    times_ms: dict[str, float]
