"""Plans on the built-in board: actions, their points and their fixed points."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from data.board import load_board
from data.errors import PlanningError
from data.types import OUTSIDE, EditKind, RegionGraph
from routing.encode import encode_path
from routing.graph import build_graph
from routing.levenshtein import apply_edits
from routing.planner import plan


@pytest.fixture(scope="module")
def graph() -> RegionGraph:
    return build_graph(load_board("nist-atb3"))


def _walk(graph: RegionGraph, start: int, n: int) -> tuple[int, ...]:
    seq = [start]
    while len(seq) < n:
        nbrs = [v for v in graph.neighbours(seq[-1])
                if v not in seq and v != OUTSIDE and not graph.is_tunnel(v)]
        seq.append(nbrs[0])
    return tuple(seq)


def test_matching_sequences_need_no_action(graph: RegionGraph) -> None:
    seq = _walk(graph, 0, 5)
    p = plan(graph, seq, seq[::-1])
    assert p.done
    assert p.reversed
    assert p.next_action is None
    assert p.cost == 0


def _diamond(graph: RegionGraph) -> tuple[int, int, int, int]:
    """Return regions a, b, x, c with a-b-c and a-x-c both walks of G_s."""
    regions = range(graph.n_regions)
    for a in regions:
        for c in regions:
            if c == a or c in graph.neighbours(a):
                continue
            common = [v for v in graph.neighbours(a)
                      if 0 <= v < graph.n_regions and c in graph.neighbours(v)]
            if len(common) >= 2:
                return a, common[0], common[1], c
    raise AssertionError("no diamond in the graph")


def test_replace_picks_at_the_current_region_and_places_at_the_goal(graph: RegionGraph) -> None:
    a0, b, x, c = _diamond(graph)
    seq, goal = (a0, b, c), (a0, x, c)
    p = plan(graph, seq, goal, bidirectional=False)
    (a,) = p.actions
    assert a.kind is EditKind.REPLACE
    assert (a.i, a.j) == (1, 1)
    assert a.pick_mm == graph.regions[b].centroid
    assert a.place_mm == graph.regions[x].centroid
    assert (a.fixed_before, a.fixed_after) == (0, 2)
    assert a.fixed_before_mm == graph.regions[a0].centroid
    assert p.next_action == a
    assert apply_edits(p.current, p.matched_goal, p.edits) == goal


def test_points_lie_on_the_paths_when_paths_are_given(graph: RegionGraph) -> None:
    # Current: straight across the middle; goal: the same but bent up round the top.
    cur_path = np.array([[-20.0, 190.0], [400.0, 190.0]])
    goal_path = np.array([[-20.0, 190.0], [190.0, 370.0], [400.0, 190.0]])
    cur, goal = encode_path(graph, cur_path), encode_path(graph, goal_path)
    p = plan(graph, cur, goal)
    assert not p.done
    cur_line, goal_line = shapely.LineString(cur_path), shapely.LineString(goal_path)
    goal_rev = shapely.LineString(goal_path[::-1])
    for a in p.actions:
        assert cur_line.distance(shapely.Point(a.pick_mm)) < 1e-6
        assert min(goal_line.distance(shapely.Point(a.place_mm)),
                   goal_rev.distance(shapely.Point(a.place_mm))) < 1e-6
    assert p.cost == sum(e.cost for e in p.edits)


def test_reversed_goal_path_keeps_place_points_on_the_goal(graph: RegionGraph) -> None:
    cur_path = np.array([[-20.0, 100.0], [400.0, 100.0]])
    goal_path = np.array([[400.0, 100.0], [190.0, 250.0], [-20.0, 100.0]])
    p = plan(graph, encode_path(graph, cur_path), encode_path(graph, goal_path))
    assert p.reversed
    line = shapely.LineString(goal_path)
    assert p.actions
    for a in p.actions:
        assert line.distance(shapely.Point(a.place_mm)) < 1e-6


def test_outside_points_are_off_the_board(graph: RegionGraph) -> None:
    border = next(r.id for r in graph.regions if OUTSIDE in r.neighbours)
    inner = next(v for v in graph.neighbours(border) if v != OUTSIDE and not graph.is_tunnel(v))
    p = plan(graph, (inner, border), (inner, border, OUTSIDE), bidirectional=False)
    (a,) = p.actions
    assert a.kind is EditKind.INSERT
    x, y = a.place_mm
    assert not (0 <= x <= 380 and 0 <= y <= 380)


def test_empty_sequence_is_an_error(graph: RegionGraph) -> None:
    with pytest.raises(PlanningError, match="current"):
        plan(graph, (), (0,))
