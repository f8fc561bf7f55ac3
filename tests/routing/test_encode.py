"""Encoding paths as G_s sequences, slack reduction, sequence parsing and validation."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from data.board import BoardSpec, board_from_dict, load_board
from data.errors import InputError, SequenceError
from data.types import OUTSIDE, Encoding, RegionGraph
from routing.encode import encode_path, locate, parse_sequence, reduce_slack, validate_sequence
from routing.graph import build_graph

FloatArray = npt.NDArray[np.float64]


def _board() -> BoardSpec:
    comps: list[dict[str, Any]] = [
        {"id": "P1", "kind": "peg", "shape": {"circle": {"center": [50, 50], "radius": 6}}},
        {"id": "P2", "kind": "peg", "shape": {"circle": {"center": [150, 30], "radius": 6}}},
        {"id": "C1", "kind": "clip",
         "shape": {"rect": {"center": [110, 70], "size": [30, 8], "angle_deg": 0}},
         "tunnel": {"entrances": [[95, 70], [125, 70]]}},
    ]
    return board_from_dict({"name": "small", "width_mm": 200, "height_mm": 100,
                            "components": comps})


SMALL = build_graph(_board())
NIST = build_graph(load_board("nist-atb3"))


def _path(*pts: tuple[float, float], step: float = 0.0) -> FloatArray:
    """Return the polyline through ``pts``, resampled every ``step`` mm when step > 0."""
    p = np.asarray(pts, dtype=np.float64)
    if step <= 0:
        return p
    out = [p[0]]
    for a, b in itertools.pairwise(p):
        k = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        out.extend(a + (b - a) * (i / k) for i in range(1, k + 1))
    return np.asarray(out)


def _oracle(graph: RegionGraph, path: FloatArray) -> tuple[int, ...]:
    """Return the faces a path visits, from dense sampling and shapely point-in-polygon."""
    polys = [shapely.Polygon(r.polygon) for r in graph.regions]
    box = shapely.box(0, 0, graph.board.width_mm, graph.board.height_mm)
    seq: list[int] = []
    for x, y in _path(*map(tuple, path), step=0.05).tolist():
        pt = shapely.Point(x, y)
        if not box.contains(pt):
            face = OUTSIDE
        else:
            face = next(i for i, p in enumerate(polys) if p.covers(pt))
        if not seq or seq[-1] != face:
            seq.append(face)
    return tuple(seq)


def _check_encoding(graph: RegionGraph, enc: Encoding) -> None:
    seq = enc.sequence
    assert validate_sequence(graph, seq) == seq
    for a, b in itertools.pairwise(seq):
        assert (min(a, b), max(a, b)) in graph.edges
    spans = enc.spans_mm
    assert spans.shape == (len(seq), 2)
    total = float(np.sum(np.hypot(*np.diff(enc.path_mm, axis=0).T)))
    assert (spans[:, 0] <= spans[:, 1] + 1e-9).all()
    assert (np.diff(spans[:, 0]) >= -1e-9).all()
    assert spans.min() >= 0.0
    assert spans.max() <= total + 1e-9
    # the spans reach the path's ends unless an end lies in (or on) a tunnel
    holes = shapely.union_all([shapely.Polygon(c.outline()) for c in graph.board.tunnels])
    if not holes.intersects(shapely.Point(enc.path_mm[0])):
        assert spans[0, 0] == pytest.approx(0.0, abs=1e-9)
    if not holes.intersects(shapely.Point(enc.path_mm[-1])):
        assert spans[-1, 1] == pytest.approx(total, abs=1e-6)


def test_straight_path_across_the_board() -> None:
    path = np.array([[-10.0, 15.0], [210.0, 15.0]])
    enc = encode_path(SMALL, path)
    _check_encoding(SMALL, enc)
    assert enc.sequence[0] == OUTSIDE
    assert enc.sequence[-1] == OUTSIDE
    assert OUTSIDE not in enc.sequence[1:-1]
    assert enc.sequence == _oracle(SMALL, path)
    # the first region starts where the path enters the board
    assert enc.spans_mm[1, 0] == pytest.approx(10.0)
    assert enc.spans_mm[-1, 0] == pytest.approx(210.0)


def test_either_side_of_a_peg_gives_different_sequences() -> None:
    # (100, 40) would lie on the edge between the two peg points: end just above it
    below = encode_path(SMALL, _path((0.0, 40.0), (50.0, 38.0), (100.0, 44.0), step=2.0))
    above = encode_path(SMALL, _path((0.0, 40.0), (50.0, 62.0), (100.0, 44.0), step=2.0))
    _check_encoding(SMALL, below)
    _check_encoding(SMALL, above)
    assert below.sequence != above.sequence
    assert below.sequence[0] == above.sequence[0]
    assert below.sequence[-1] == above.sequence[-1]
    # pulled tight, the two sides still differ: the peg is between them
    assert reduce_slack(below.sequence) != reduce_slack(above.sequence)


def test_path_through_a_tunnel_yields_its_entrances() -> None:
    t0, t1 = (t.id for t in SMALL.tunnels)
    through = encode_path(SMALL, _path((80.0, 70.0), (140.0, 70.0), step=2.0))
    _check_encoding(SMALL, through)
    seq = through.sequence
    i = seq.index(t0)
    assert seq[i + 1] == t1
    assert seq[i - 1] == SMALL.tunnel(t0).region
    assert seq[i + 2] == SMALL.tunnel(t1).region
    # zero-length spans where the path crosses into and out of the clip
    assert through.spans_mm[i].tolist() == pytest.approx([15.0, 15.0])
    assert through.spans_mm[i + 1].tolist() == pytest.approx([45.0, 45.0])
    backwards = encode_path(SMALL, through.path_mm[::-1])
    assert backwards.sequence == seq[::-1]


def test_crossing_a_tunnel_sideways_does_not_thread_it() -> None:
    enc = encode_path(SMALL, _path((110.0, 55.0), (110.0, 85.0), step=2.0))
    _check_encoding(SMALL, enc)
    assert not any(SMALL.is_tunnel(v) for v in enc.sequence)


@pytest.mark.parametrize(("x_cut", "x_round"), [(167.5, 164.0), (212.5, 216.0)])
def test_cutting_a_tunnel_end_is_encoded_as_going_round_that_end(x_cut: float,
                                                                   x_round: float) -> None:
    # nist-atb3's bridge B01 covers x 165..215, y 280..300, its entrances at its short
    # ends; a settled random goal (seed 1, experiment 66) cut its left end like this, in
    # and out of one mouth, and was encoded as going round the right end
    cut = _path((x_cut, 265.0), (x_cut, 315.0), step=2.0)
    x = x_cut
    round_end = _path((x, 265.0), (x, 279.0), (x_round, 279.0), (x_round, 301.0), (x, 301.0),
                      (x, 315.0), step=2.0)
    enc = encode_path(NIST, cut)
    _check_encoding(NIST, enc)
    assert enc.sequence == encode_path(NIST, round_end).sequence
    assert not any(NIST.is_tunnel(v) for v in enc.sequence)
    assert encode_path(NIST, cut[::-1]).sequence == enc.sequence[::-1]
    # the regions round the end share the span of the path over the bridge
    assert enc.spans_mm[0, 1] == pytest.approx(15.0, abs=3.0)
    assert enc.spans_mm[-1, 0] == pytest.approx(35.0, abs=3.0)


def test_jump_across_a_peg_is_filled() -> None:
    # two points on either side of the peg: the segment passes through it
    enc = encode_path(SMALL, np.array([[30.0, 50.0], [70.0, 50.0]]), reduce_slack=False)
    _check_encoding(SMALL, enc)
    assert enc.sequence[0] == locate(SMALL, (30.0, 50.0))
    assert enc.sequence[-1] == locate(SMALL, (70.0, 50.0))


def test_leaving_and_reentering_the_board() -> None:
    # out through the left side, round the corner outside, back in through the top
    path = _path((20.0, 50.0), (-15.0, 50.0), (-15.0, 115.0), (100.0, 115.0), (100.0, 90.0),
                 step=3.0)
    for enc in (encode_path(SMALL, path, reduce_slack=False), encode_path(SMALL, path)):
        _check_encoding(SMALL, enc)
        assert enc.sequence.count(OUTSIDE) == 1
        k = enc.sequence.index(OUTSIDE)
        assert 0 < k < len(enc.sequence) - 1
        assert enc.spans_mm[k].tolist() == pytest.approx([20.0, 20.0 + 15.0 + 65.0 + 115.0 + 15.0])
        assert enc.sequence[k - 1] == locate(SMALL, (0.5, 50.0))
        assert enc.sequence[k + 1] == locate(SMALL, (100.0, 99.5))
    # out and back in through the same region's side: slack
    loop = _path((20.0, 20.0), (20.0, -15.0), (30.0, -15.0), (30.0, 20.0), step=3.0)
    assert OUTSIDE in encode_path(SMALL, loop, reduce_slack=False).sequence
    assert OUTSIDE not in encode_path(SMALL, loop).sequence


def test_back_and_forth_is_slack_and_spans_merge() -> None:
    # from one region into its neighbour and back
    r = SMALL.regions[0]
    nb = next(v for v in r.neighbours if 0 <= v < SMALL.n_regions)
    a = np.asarray(r.centroid)
    b = np.asarray(SMALL.regions[nb].centroid)
    path = np.array([a, b, a])
    raw = encode_path(SMALL, path, reduce_slack=False)
    assert raw.sequence == (r.id, nb, r.id)
    tight = encode_path(SMALL, path)
    assert tight.sequence == (r.id,)
    assert tight.spans_mm[0].tolist() == pytest.approx([0.0, 2 * float(np.linalg.norm(b - a))])


def test_matches_dense_sampling_on_paths_that_miss_the_tunnels() -> None:
    rng = np.random.default_rng(7)
    outlines = shapely.union_all([shapely.Polygon(c.outline()) for c in NIST.board.tunnels])
    checked = 0
    while checked < 40:
        pts = rng.uniform(-20, 400, size=(3, 2))
        if shapely.LineString(pts).intersects(outlines):
            continue
        enc = encode_path(NIST, pts, reduce_slack=False)
        _check_encoding(NIST, enc)
        assert enc.sequence == _oracle(NIST, pts)
        checked += 1


def test_paths_through_corners_and_along_edges() -> None:
    dec_edges = [(r.polygon[k], r.polygon[(k + 1) % len(r.polygon)])
                 for r in NIST.regions for k in range(len(r.polygon))]
    for a, b in dec_edges[::5]:
        d = b - a
        # along an edge (extended past its ends), and through its end point at an angle
        across = np.array([d[1], -d[0]])
        for path in (np.array([a - 0.5 * d, b + 0.5 * d]), np.array([a - across, a + across])):
            _check_encoding(NIST, encode_path(NIST, path))
            _check_encoding(NIST, encode_path(NIST, path, reduce_slack=False))


def test_single_point_and_path_inside_a_tunnel() -> None:
    enc = encode_path(SMALL, np.array([[10.0, 90.0]]))
    assert enc.sequence == (locate(SMALL, (10.0, 90.0)),)
    inside = encode_path(SMALL, np.array([[105.0, 70.0], [108.0, 70.0]]))  # in the clip C1
    assert len(inside.sequence) == 1
    assert inside.sequence[0] >= 0


def test_path_over_a_peg_footprint_crosses_regions() -> None:
    # Detection noise: a path over the peg's outline but beside its centre point is a path
    # like any other (no jump, no fill-in), on the side of the point it passes.
    for y in (47.0, 53.0):
        path = _path((40.0, y), (60.0, y), step=1.0)
        enc = encode_path(SMALL, path, reduce_slack=False)
        _check_encoding(SMALL, enc)
        assert enc.sequence == _oracle(SMALL, path)
    below = encode_path(SMALL, _path((40.0, 47.0), (60.0, 47.0), step=1.0)).sequence
    above = encode_path(SMALL, _path((40.0, 53.0), (60.0, 53.0), step=1.0)).sequence
    assert below != above
    # Exactly through the point: the regions in between are filled by a shortest path.
    through = encode_path(SMALL, np.array([[49.0, 50.0], [51.0, 50.0]]), reduce_slack=False)
    _check_encoding(SMALL, through)
    assert through.sequence[0] == locate(SMALL, (49.0, 50.0))
    assert through.sequence[-1] == locate(SMALL, (51.0, 50.0))
    assert through.sequence[0] != through.sequence[-1]


def test_locate() -> None:
    assert locate(SMALL, (-1.0, 50.0)) == OUTSIDE
    assert locate(SMALL, (50.0, 101.0)) == OUTSIDE
    rid = locate(SMALL, (10.0, 10.0))
    assert shapely.Polygon(SMALL.regions[rid].polygon).covers(shapely.Point(10, 10))
    # inside the peg's footprint: the region containing the point; on the peg's centre, a
    # region with the centre as a corner
    rid = locate(SMALL, (52.0, 51.0))
    assert shapely.Polygon(SMALL.regions[rid].polygon).covers(shapely.Point(52, 51))
    rid = locate(SMALL, (50.0, 50.0))
    assert shapely.Polygon(SMALL.regions[rid].polygon).buffer(1e-9).covers(shapely.Point(50, 50))
    # inside a tunnel (the clip C1): a region next to it
    rid = locate(SMALL, (110.0, 70.0))
    gap = shapely.Polygon(SMALL.regions[rid].polygon).distance(shapely.Point(110, 70))
    assert gap <= 4.0 + 1e-9


@pytest.mark.parametrize(
    "bad", [np.zeros((0, 2)), np.zeros((3, 3)), np.array([[0.0, 0.0], [np.nan, 1.0]])])
def test_bad_paths_raise(bad: FloatArray) -> None:
    with pytest.raises(InputError, match="path"):
        encode_path(SMALL, bad)


# --- properties ----------------------------------------------------------------------------

coord = st.one_of(st.integers(-40, 420).map(float),
                  st.floats(-40, 420, allow_nan=False, allow_infinity=False))
polylines = st.lists(st.tuples(coord, coord), min_size=1, max_size=12)


@settings(max_examples=200, deadline=None)
@given(polylines)
def test_random_polylines_give_walks_in_the_graph(pts: list[tuple[float, float]]) -> None:
    path = np.asarray(pts, dtype=np.float64)
    enc = encode_path(NIST, path)
    _check_encoding(NIST, enc)
    assert reduce_slack(enc.sequence) == enc.sequence
    raw = encode_path(NIST, path, reduce_slack=False)
    _check_encoding(NIST, raw)
    assert reduce_slack(raw.sequence) == enc.sequence


@st.composite
def walks(draw: st.DrawFn) -> tuple[int, ...]:
    v = draw(st.sampled_from(NIST.vertices))
    out = [v]
    for _ in range(draw(st.integers(0, 30))):
        v = draw(st.sampled_from(NIST.neighbours(v)))
        out.append(v)
    return tuple(out)


@settings(max_examples=200, deadline=None)
@given(walks())
def test_slack_reduction_is_idempotent_and_keeps_a_walk(seq: tuple[int, ...]) -> None:
    once = reduce_slack(seq)
    assert reduce_slack(once) == once
    assert validate_sequence(NIST, once) == once
    assert all(once[i] != once[i + 2] for i in range(len(once) - 2))
    assert all(once[i] != once[i + 1] for i in range(len(once) - 1))
    assert (once[0], once[-1]) == (seq[0], seq[-1]) or len(once) < 3


@given(st.lists(st.integers(-1, 9), max_size=20), st.integers(-1, 9), st.integers(-1, 9))
def test_slack_reduction_removes_back_and_forth(head: list[int], x: int, y: int) -> None:
    seq = (*head, x, y, x)
    assert reduce_slack(seq) == reduce_slack((*head, x))


def test_slack_examples() -> None:
    assert reduce_slack((1, 2, 1)) == (1,)
    assert reduce_slack((-1, 4, 5, 4, 5, 4, 6, -1)) == (-1, 4, 6, -1)
    assert reduce_slack((3, 3, 3)) == (3,)
    assert reduce_slack(()) == ()


# --- parsing and validation ----------------------------------------------------------------


def test_parse_sequence() -> None:
    assert parse_sequence("-1 3 5 -1") == (-1, 3, 5, -1)
    assert parse_sequence("-1,3,5,-1") == (-1, 3, 5, -1)
    assert parse_sequence(" [-1, 3,  5, -1] ") == (-1, 3, 5, -1)
    with pytest.raises(SequenceError, match=r"token 2 '5x'"):
        parse_sequence("-1 3 5x -1")
    with pytest.raises(SequenceError, match="empty"):
        parse_sequence("  ")


def test_validate_sequence_names_the_position() -> None:
    r = SMALL.regions[0]
    nb = r.neighbours[-1]
    assert validate_sequence(SMALL, [r.id, nb]) == (r.id, nb)
    with pytest.raises(SequenceError, match=r"position 2: unknown vertex 999"):
        validate_sequence(SMALL, [r.id, nb, 999])
    far = next(v for v in range(SMALL.n_regions) if v not in r.neighbours and v != r.id)
    with pytest.raises(SequenceError, match=rf"position 1: vertex {far} is not a neighbour"):
        validate_sequence(SMALL, [r.id, far])
    with pytest.raises(SequenceError, match="position 0"):
        validate_sequence(SMALL, ["a"])  # type: ignore[list-item]
    with pytest.raises(SequenceError, match="empty"):
        validate_sequence(SMALL, [])
