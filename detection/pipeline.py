"""The per-frame detection pipeline: image checks, board, layout, cable, path in mm.

``Detector`` keeps what can be kept across the frames of one board: the spec's template for
scoring corner orders, the layout (re-detected only when the board moves), and the mask of
component pixels the cable segmentation leaves out.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import shapely

from data.board import BoardSpec
from data.errors import InputError
from data.types import BoardPose, Centreline, Failure, FailureReason, FrameDetection, Layout
from detection.assemble import Piece, assemble, open_board
from detection.board import (
    BoardTemplate,
    find_board_quads,
    free_orientation,
    make_template,
    orient_quads,
    pose_from_corners,
    track_board_quad,
)
from detection.cable import CableColor, color_mask, parse_color, segment_cable
from detection.image import (
    MIN_SIDE_PX,
    WORK_SIDE_PX,
    check_image,
    frame_centreline,
    frame_px,
    scale_layout,
    scale_pose,
    work_frame,
)
from detection.layout import (
    DetectedShape,
    detect_components,
    layout_free_from_shapes,
    layout_from_shapes,
)
from detection.search import SearchMasks, board_pieces, search_masks
from detection.stubs import tunnel_stubs
from detection.trace import PHOTO_MASKS, trace_mask

FloatArray = npt.NDArray[np.float64]
U8Image = npt.NDArray[np.uint8]

#: The board counts as not moved when no corner moved more than this (px).
STABLE_PX = 1.5
#: Assembled paths shorter than this (mm) are not a cable (a shadow edge, a speck).
MIN_CABLE_MM = 80.0
#: ... unless it leaves the board, the cable being seen on the table around it, and is this long.
MIN_ENTRY_MM = 20.0
#: A second traced path at least this share of the longest one makes the frame ambiguous.
AMBIGUOUS_RATIO = 0.5
#: The shortest cable piece kept, as a share of the image's smaller side.
MIN_PIECE_FRACTION = 0.02
#: ... and the least length / width of a piece (short pieces between components are stubby).
MIN_PIECE_ASPECT = 1.2
#: Colours segmented with the segmenter's own strict shape filters.
_STRICT_COLORS = frozenset({"auto"})
#: Colours told on the board by their contrast to the board's own appearance (a colour
#: class cannot separate them from a light board and its shadows).
_CONTRAST_COLORS = frozenset({"white", "grey", "gray"})
#: ... their pieces kept by width alone need this least length / width (a component's cast
#: shadow is as wide as a cable with its shadow, but stubbier).
CONTRAST_EXTRA_ASPECT = 2.5
#: Colours also looked for by their contrast to the board when their colour class finds no cable.
_DARK_COLORS = frozenset({"black"})
#: Extra pixels allowed on top of the longest tunnel when bridging gaps in the trace.
GAP_SLACK_PX = 25.0
#: A board not found in a frame, or spanning less than this share of the working size in a
#: frame larger than it, is looked for ``ZOOM`` times smaller and detected again in a crop of
#: the frame around it, at up to the frame's own resolution; the frames after it are
#: detected in that crop while they give a detection there.
ZOOM_BELOW = 0.5
ZOOM = 2
#: The crop: the board's bounding box grown by this share of its size on each side (the
#: cable around the board, the off-board ring).
ZOOM_MARGIN = 0.5


@dataclass(frozen=True, eq=False)
class _CableMask:
    """The cable mask of a search window and how it was found.

    Attributes:
        mask: (y1 - y0, x1 - x0) bool, the window's cable pixels.
        by_contrast: found by contrast to the board (a white, grey or faint black cable),
            not by a colour class: the stubs beyond tunnel mouths are looked for the same way.
    """

    mask: npt.NDArray[np.bool_]
    by_contrast: bool


@dataclass(frozen=True, eq=False)
class _Cache:
    """What one board pose gives: the layout and the cable-search masks."""

    corners_px: FloatArray
    layout: Layout
    masks: SearchMasks
    max_gap_px: float
    shapes: tuple[DetectedShape, ...]  # the raw detections, board frame of ``shapes_pose``
    shapes_pose: BoardPose


def _ms(t0: int) -> float:
    return (time.perf_counter_ns() - t0) / 1e6


class Detector:
    """Detect the board, its layout and the cable in frames of one board.

    Args:
        board: the spec, or None to build one from the detections (``"board": "detect"``).
        size_mm: the board's (width, height) mm; required when ``board`` is None.
        color: the cable colour for ``detection.cable.segment_cable`` ("auto", a name, or
            "#rrggbb"). With "auto", the colour is named on a board's first frame (the
            segmenter's own choice) and used as if given for the frames after it.
        relayout: re-detect the layout on every frame instead of only when the board moves.

    Raises:
        InputError: for a bad colour, or neither a board nor a size.
    """

    def __init__(self, board: BoardSpec | None, size_mm: tuple[float, float] | None = None,
                 color: str = "auto", *, relayout: bool = False) -> None:
        if board is None and size_mm is None:
            raise InputError("Detector: give a board spec or the board's size_mm, got neither")
        if size_mm is not None and (len(size_mm) != 2 or min(size_mm) <= 0):
            raise InputError(f"Detector: size_mm must be (width, height) > 0, got {size_mm!r}")
        parse_color(color)  # raises InputError for an unknown colour
        self.board = board
        self.size_mm: tuple[float, float] = (
            (board.width_mm, board.height_mm) if board is not None else
            (float(size_mm[0]), float(size_mm[1])) if size_mm is not None else (0.0, 0.0))
        self.color = color
        self._color = color  # the colour in use: "auto" resolved to a name per board
        self.relayout = relayout
        self._template: BoardTemplate | None = make_template(board) if board is not None \
            else None
        self._cache: _Cache | None = None
        #: AMBIGUOUS_CABLE when "auto" found two cable-like colours on the board's first frame
        self._ambiguous: Failure | None = None
        #: where a cable would be seen on the board (``assemble.open_board``), per layout
        self._open: tuple[Layout, shapely.Geometry] | None = None
        #: the last frame's pixel size in working pixels (``work_frame``), and where its
        #: working window starts in the frame (x, y): a crop round a small board
        self._scale = 1.0
        self._origin = (0, 0)
        #: the crop (x0, y0, x1, y1) frame px the frames are detected in, or None
        self._window: tuple[int, int, int, int] | None = None
        #: what the last frame's detection got to (working px, then frame px): the board's
        #: pose and the layout, each None when it failed before
        self._found: tuple[BoardPose | None, Layout | None] = (None, None)
        self._seen: tuple[BoardPose | None, Layout | None] = (None, None)

    @property
    def found(self) -> tuple[BoardPose | None, Layout | None]:
        """Return the board pose and the layout (frame px) the last frame's detection got to,
        each None when it failed before it: what a failed frame still shows."""
        return self._seen

    @property
    def detections(self) -> tuple[BoardPose, tuple[DetectedShape, ...]] | None:
        """Return the raw component detections of the cached layout and the pose they are
        in (board frame mm under that pose), or None before the first layout."""
        c = self._cache
        return None if c is None else \
            (scale_pose(c.shapes_pose, self._scale, self._origin), c.shapes)

    # --- stages ---------------------------------------------------------------------------

    def _pose(self, img: U8Image, quads: list[FloatArray]) -> BoardPose | Failure:
        """Pick the board's quad and order its corners: keep the cached board while it has
        not moved; with a spec, the quad and order that match the layout best."""
        if self._cache is not None:
            prev = self._cache.corners_px
            for quad in quads:
                for k in range(4):
                    q = np.roll(quad, -k, axis=0)
                    if np.hypot(*(q - prev).T).max() <= STABLE_PX:
                        return pose_from_corners(q, self.size_mm)
        if self._template is None:
            return free_orientation(quads[0], self.size_mm)
        gray = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
        res = orient_quads(gray, quads, self._template)
        return res if isinstance(res, Failure) else res[0]

    def _layout(self, img: U8Image, pose: BoardPose
                ) -> tuple[_Cache, _CableMask | Failure | None] | Failure:
        """Return the cached layout while the board is still, else detect it anew.

        A new layout is detected with the cable left out: the cable is segmented first
        (components masked by the spec at the corner pose), and its mask, returned with the
        cache, is reused for this frame's trace. None: the cached layout was used.
        """
        c = self._cache
        if c is not None and not self.relayout and \
                np.hypot(*(pose.corners_px - c.corners_px).T).max() <= STABLE_PX:
            return c, None
        shape = img.shape[:2]
        first = search_masks(shape, pose, self.size_mm, self.board)
        roi = first.roi
        if self.color == "auto":
            self._resolve_color(img, roi, first.exclude)
        mask = self._segment(img, roi, first.exclude)
        ignore = None
        if not isinstance(mask, Failure):
            x0, y0, x1, y1 = roi
            ignore = np.zeros(shape, np.bool_)
            ignore[y0:y1, x0:x1] = mask.mask
            if mask.by_contrast:
                # moved onto the cable: its shadow is no component either (it pulled a
                # peg's fit 3 mm off)
                found = self._segment(img, roi, first.exclude, recentre=False)
                if not isinstance(found, Failure):
                    ignore[y0:y1, x0:x1] |= found.mask
        shapes, score = detect_components(img, pose, self.size_mm, ignore=ignore)
        if self.board is None:
            layout: Layout | Failure = layout_free_from_shapes(shapes, pose, self.size_mm)
        else:
            layout = layout_from_shapes(shapes, pose, self.board, score)
        if isinstance(layout, Failure):
            return layout
        masks = search_masks(shape, layout.pose, self.size_mm, layout.board)
        if self.board is None or masks.roi != roi:
            # the detected components (detect mode) or the window changed: search again
            mask = self._segment(img, masks.roi, masks.exclude)
        cache = _Cache(pose.corners_px.copy(), layout, masks,
                       self._max_gap_px(layout),
                       tuple(shapes), pose)
        self._cache = cache
        return cache, mask

    def _max_gap_px(self, layout: Layout) -> float:
        """Return the longest gap (px) the tracer may bridge: the longest tunnel, plus slack."""
        pose = layout.pose
        longest = 0.0
        for comp in layout.board.tunnels:
            assert comp.tunnel is not None
            a, b = pose.mm_to_px(np.array(comp.tunnel.entrances, dtype=np.float64))
            longest = max(longest, float(np.hypot(*(a - b))))
        return max(40.0, longest + GAP_SLACK_PX)

    def _resolve_color(self, img: U8Image, roi: tuple[int, int, int, int],
                       exclude: npt.NDArray[np.bool_]) -> None:
        """Name the cable's colour once per board, for ``color="auto"``.

        The segmenter's own choice ("auto", with its strict shape filters) gives a mask; the
        named colour class holding most of its pixels is used from then on, with the lenient
        piece filters that keep the short pieces between components (with "auto" they would
        let shadows and wood grain compete for the colour).
        """
        x0, y0, x1, y1 = roi
        crop = np.ascontiguousarray(img[y0:y1, x0:x1])
        mask = segment_cable(crop, "auto", exclude=exclude, max_cables=1, count_paths=False)
        self._ambiguous = mask if isinstance(mask, Failure) and \
            mask.reason is FailureReason.AMBIGUOUS_CABLE else None
        if isinstance(mask, Failure) or not mask.any():
            # no colour class is cable-like: look for a neutral cable by its contrast
            self._color = "auto" if self._ambiguous is not None else CableColor.WHITE.value
            return
        hsv = np.asarray(cv2.cvtColor(cv2.medianBlur(crop, 3), cv2.COLOR_BGR2HSV), np.uint8)
        share = {c: float(color_mask(hsv, c)[mask].mean()) for c in CableColor}
        self._color = max(share, key=lambda c: share[c]).value

    def _segment(self, img: U8Image, roi: tuple[int, int, int, int],
                 exclude: npt.NDArray[np.bool_], color: str | None = None, *,
                 on_board: bool = True, recentre: bool = True) -> _CableMask | Failure:
        """Return the cable mask of the search window, or a Failure.

        Args:
            color: the colour to look for; default the one in use for this board.
            on_board: the window is the board (white and grey are told by contrast to it,
                black too when its colour class finds no cable); False for the table around
                it (by colour class, strict shape filters).
            recentre: a contrast mask is moved off the cable's shadow onto the cable
                (``segment_cable``); False: it is left where it is found (cable and shadow).
        """
        x0, y0, x1, y1 = roi
        crop = img[y0:y1, x0:x1]  # a view: OpenCV takes strided rows, no copy needed
        col = self._color if color is None else color
        min_piece = MIN_PIECE_FRACTION * min(img.shape[0], img.shape[1])

        def by_contrast() -> _CableMask | Failure:
            # Long pieces by the segmenter's own aspect; shorter ones of the same width
            # (between components, a curled end) when not stubby.
            m = segment_cable(crop, col, exclude=exclude, max_cables=None,
                              min_length_px=min_piece, contrast=True,
                              extra_aspect=CONTRAST_EXTRA_ASPECT, recentre=recentre)
            return m if isinstance(m, Failure) else _CableMask(m, True)

        if col in _CONTRAST_COLORS and on_board:
            return by_contrast()
        if col in _STRICT_COLORS or col in _CONTRAST_COLORS:
            mask = segment_cable(crop, col, exclude=exclude, max_cables=None)
        else:
            # The components and tunnels cut the cable in pieces: keep short ones, the
            # tracer joins them.
            mask = segment_cable(crop, col, exclude=exclude, max_cables=None,
                                 min_length_px=min_piece, min_aspect=MIN_PIECE_ASPECT)
        if on_board and col in _DARK_COLORS and isinstance(mask, Failure) and \
                mask.reason is FailureReason.NO_CABLE:
            # A thin dark cable, blurred, can be lighter than its colour class allows; on the
            # light board it still stands out by contrast.
            return by_contrast()
        return mask if isinstance(mask, Failure) else _CableMask(mask, False)

    def _cable(self, img: U8Image, cache: _Cache, mask: _CableMask | Failure | None
               ) -> tuple[list[Centreline], _CableMask] | Failure:
        """Segment (unless ``mask`` is given) and trace the cable.

        Returns:
            The traced paths (full-frame px) and the window's cable mask.
        """
        x0, y0 = cache.masks.roi[0], cache.masks.roi[1]
        if mask is None:
            mask = self._segment(img, cache.masks.roi, cache.masks.exclude)
        if isinstance(mask, Failure):
            return mask
        min_len = MIN_PIECE_FRACTION * min(img.shape[0], img.shape[1])
        paths = trace_mask(mask.mask, params=replace(PHOTO_MASKS, max_gap_px=cache.max_gap_px,
                                                min_length_px=min_len))
        off = np.array([x0, y0], np.float64)
        return [Centreline(p.points_px + off, None, p.length_px, None, p.confidence)
                for p in paths], mask

    def _off_board_or(self, fail: Failure, img: U8Image, cache: _Cache) -> Failure:
        """Return CABLE_OFF_BOARD for a NO_CABLE with a cable seen around the board, else
        ``fail``."""
        if fail.reason is FailureReason.NO_CABLE and self._off_board(img, cache):
            return Failure(FailureReason.CABLE_OFF_BOARD,
                           "a cable is in view but not on or near the board")
        return fail

    def _off_board(self, img: U8Image, cache: _Cache) -> bool:
        """Return whether a cable can be seen on the table around the board."""
        m = cache.masks
        return not isinstance(self._segment(img, m.ring_roi, m.ring, self.color,
                                            on_board=False), Failure)

    # --- the frame ------------------------------------------------------------------------

    def detect(self, image: Any) -> FrameDetection | Failure:
        """Detect the board, its layout and the cable in one frame.

        Args:
            image: the decoded frame: (H, W[, 1|3|4]) uint8 / uint16 / float (see
                ``check_image``).

        Returns:
            The detection, with the cable's ``points_mm`` in the board frame and per-stage
            ``times_ms`` ("check", "board", "layout", "cable", "path", "total"), or a Failure
            (bad image, NO_BOARD, LAYOUT_MISMATCH, NO_CABLE, AMBIGUOUS_CABLE,
            CABLE_OFF_BOARD). A frame larger than ``image.WORK_SIDE_PX`` is detected shrunk to it,
            a small board in a crop round it (``ZOOM_BELOW``); the pixels returned are the
            frame's own.
        """
        times: dict[str, float] = {}
        t_all = t = time.perf_counter_ns()
        self._seen = (None, None)
        img = check_image(image)
        if isinstance(img, Failure):
            return img
        if self._window is not None:
            res = self._detect_in(img, self._window, times, t, t_all)
            if isinstance(res, FrameDetection):
                return res
            # the board left the crop, or another frame's board is in part of it: the frame
            # is looked at whole again
            self._window, self._cache = None, None
        fresh = self._cache is None
        res = self._detect_in(img, None, times, t, t_all)
        seen = self._seen
        window = self._zoom_window(img, res, fresh)
        if window is None:
            return res
        kept = self._cache, self._ambiguous, self._color, self._scale, self._origin
        self._cache = None
        zoomed = self._detect_in(img, window, times, t, t_all)
        if isinstance(zoomed, FrameDetection) or (isinstance(res, Failure) and
                                                  not _no_board(zoomed)):
            self._window = window
            return zoomed
        self._cache, self._ambiguous, self._color, self._scale, self._origin = kept
        self._seen = seen
        return res

    def _detect_in(self, img: U8Image, window: tuple[int, int, int, int] | None,
                   times: dict[str, float], t: int, t_all: int) -> FrameDetection | Failure:
        """Detect in the frame, or in its crop ``window``, at the working size; return the
        result in the frame's own pixels."""
        x0, y0 = (0, 0) if window is None else window[:2]
        crop = img if window is None else img[window[1]:window[3], window[0]:window[2]]
        work, s = work_frame(np.ascontiguousarray(crop))
        self._scale, self._origin = s, (x0, y0)
        times["check"] = _ms(t)
        self._found = (None, None)
        res = self._detect(work, times, t_all)
        pose, layout = self._found
        self._seen = (None if pose is None else scale_pose(pose, s, (x0, y0)),
                      None if layout is None else scale_layout(layout, s, (x0, y0)))
        if isinstance(res, Failure) or (s == 1.0 and window is None):
            return res
        return replace(res, layout=scale_layout(res.layout, s, (x0, y0)),
                       cable=frame_centreline(res.cable, s, (x0, y0)))

    def _zoom_window(self, img: U8Image, res: FrameDetection | Failure, fresh: bool
                     ) -> tuple[int, int, int, int] | None:
        """Return the crop (x0, y0, x1, y1) frame px to detect a small board in, or None.

        A board not found is looked for ``ZOOM`` times smaller in the working frame; a board
        found on its first frame (``fresh``; with or without its cable) in a frame larger
        than the working size is zoomed in on when it spans less than ``ZOOM_BELOW`` of the
        working size.
        """
        if _no_board(res):
            work, s = work_frame(img)
            quads = find_board_quads(work, zoom=ZOOM)
            if isinstance(quads, Failure):
                return None
            corners = frame_px(quads[0], s)
        else:
            if not fresh or self._scale == 1.0 or self._cache is None:
                return None
            corners = frame_px(self._cache.corners_px, self._scale, self._origin)
            if np.ptp(corners, axis=0).max() >= ZOOM_BELOW * WORK_SIDE_PX * self._scale:
                return None
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        grow = ZOOM_MARGIN * (hi - lo)
        h, w = img.shape[:2]
        x0, y0 = (max(0, math.floor(v)) for v in lo - grow)
        x1, y1 = min(w, math.ceil(hi[0] + grow[0])), min(h, math.ceil(hi[1] + grow[1]))
        if (x1 - x0) * (y1 - y0) >= 0.8 * w * h or min(x1 - x0, y1 - y0) < MIN_SIDE_PX:
            return None  # no smaller than the frame
        return (x0, y0, x1, y1)

    def _detect(self, img: U8Image, times: dict[str, float],
                t_all: int) -> FrameDetection | Failure:
        """Run :meth:`detect`'s stages on a checked frame at the working size."""
        t = time.perf_counter_ns()
        tracked = None if self._cache is None else \
            track_board_quad(img, self._cache.corners_px, STABLE_PX)
        if tracked is not None:
            pose: BoardPose | Failure = pose_from_corners(tracked, self.size_mm)
        else:
            quads = find_board_quads(img)
            if isinstance(quads, Failure):
                return quads
            pose = self._pose(img, quads)
        times["board"] = _ms(t)
        if isinstance(pose, Failure):
            return pose
        self._found = (pose, None)
        t = time.perf_counter_ns()
        got = self._layout(img, pose)
        times["layout"] = _ms(t)
        if isinstance(got, Failure):
            return got
        cache, mask = got
        self._found = (cache.layout.pose, cache.layout)
        if self._ambiguous is not None:
            return self._ambiguous
        t = time.perf_counter_ns()
        traced = self._cable(img, cache, mask)
        times["cable"] = _ms(t)
        if isinstance(traced, Failure):
            return self._off_board_or(traced, img, cache)
        paths, cable_mask = traced
        if not paths:
            return Failure(FailureReason.NO_CABLE, "the cable mask traced to no path")
        t = time.perf_counter_ns()
        res = self._pick(img, paths, cable_mask, cache)
        times["path"] = _ms(t)
        times["total"] = _ms(t_all)
        if isinstance(res, Failure):
            return self._off_board_or(res, img, cache)
        return FrameDetection(layout=cache.layout, cable=res, times_ms=times)

    def _pick(self, img: U8Image, paths: list[Centreline], found: _CableMask,
              cache: _Cache) -> Centreline | Failure:
        """Assemble the traced pieces (``detection.assemble``), choose the cable, map to mm.

        The pieces' ends that leave the board are flagged (``search.board_pieces``). Stubs
        beyond tunnel mouths (``detection.stubs``) join the pieces.
        """
        layout = cache.layout
        pose = layout.pose
        size = (layout.board.width_mm, layout.board.height_mm)
        pieces = board_pieces(paths, found.mask, cache.masks, pose, size)
        pieces += [Piece(stub, 0.5) for stub in tunnel_stubs(
            img, cache.masks.exclude, cache.masks.roi, layout, self._color,
            found.by_contrast, [p.mm for p in pieces])]
        tunnels = [c.tunnel.entrances for c in layout.board.components if c.tunnel is not None]
        if self._open is None or self._open[0] is not layout:
            self._open = (layout, open_board(size, [c.outline() for c in layout.board.components]))
        chains = assemble(pieces, size, tunnels, self._open[1])
        joined = [p for p in chains if p.length >= MIN_CABLE_MM]
        if not joined:
            # A cable lying mostly on the table may reach onto the board with one end only:
            # a short piece that leaves the board, with the cable seen around it.
            joined = [p for p in chains if p.length >= MIN_ENTRY_MM and any(p.leaves)]
            if not joined or not self._off_board(img, cache):
                return Failure(FailureReason.NO_CABLE, f"only short cable-like pieces "
                                                       f"(< {MIN_CABLE_MM:g} mm) on the board")
        best = joined[0]
        if len(joined) > 1 and joined[1].length >= AMBIGUOUS_RATIO * best.length:
            return Failure(FailureReason.AMBIGUOUS_CABLE,
                           f"two comparable cables: {best.length:.0f} mm and "
                           f"{joined[1].length:.0f} mm long")
        mm = best.mm
        px = pose.mm_to_px(mm)
        length_px = float(np.hypot(*np.diff(px, axis=0).T).sum()) if len(px) > 1 else 0.0
        return Centreline(points_px=px, points_mm=mm, length_px=length_px,
                          length_mm=best.length, confidence=best.confidence)


def _no_board(res: FrameDetection | Failure) -> bool:
    return isinstance(res, Failure) and res.reason is FailureReason.NO_BOARD
