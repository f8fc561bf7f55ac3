"""The spatial representation graph G_s: vertex numbering and the edge rules."""

from __future__ import annotations

from typing import Any

import pytest
import shapely

from data.board import BoardSpec, board_from_dict, load_board
from data.types import OUTSIDE, RegionGraph
from routing.graph import build_graph, entrance_probe

SIDE_TOL = 1e-6  # mm


def _clip_board() -> BoardSpec:
    comps: list[dict[str, Any]] = [
        {"id": "P1", "kind": "peg", "shape": {"circle": {"center": [60, 50], "radius": 5}}},
        # A clip against the left border: its entrance 0 opens off the board.
        {"id": "C1", "kind": "clip",
         "shape": {"rect": {"center": [10, 20], "size": [20, 6], "angle_deg": 0}},
         "tunnel": {"entrances": [[0, 20], [20, 20]]}},
        {"id": "B1", "kind": "bridge",
         "shape": {"rect": {"center": [130, 60], "size": [30, 10], "angle_deg": 0}},
         "tunnel": {"entrances": [[115, 60], [145, 60]]}},
    ]
    return board_from_dict({"name": "clips", "width_mm": 180, "height_mm": 100,
                            "components": comps})


BOARDS = [load_board("nist-atb3"), _clip_board()]
IDS = ["nist-atb3", "clips"]


@pytest.mark.parametrize("board", BOARDS, ids=IDS)
def test_region_edges_are_shared_sides(board: BoardSpec) -> None:
    graph = build_graph(board)
    polys = [shapely.Polygon(r.polygon) for r in graph.regions]
    edges = set(graph.edges)
    for a in range(graph.n_regions):
        for b in range(a + 1, graph.n_regions):
            shared = polys[a].boundary.intersection(polys[b].boundary).length
            assert ((a, b) in edges) == (shared > SIDE_TOL), (a, b, shared)


@pytest.mark.parametrize("board", BOARDS, ids=IDS)
def test_border_regions_connect_to_outside(board: BoardSpec) -> None:
    graph = build_graph(board)
    border = shapely.box(0, 0, board.width_mm, board.height_mm).boundary
    for region in graph.regions:
        on_border = shapely.Polygon(region.polygon).boundary.intersection(border).length
        assert ((OUTSIDE, region.id) in graph.edges) == (on_border > SIDE_TOL), region.id


@pytest.mark.parametrize("board", BOARDS, ids=IDS)
def test_tunnel_vertices(board: BoardSpec) -> None:
    graph = build_graph(board)
    n = graph.n_regions
    assert [t.id for t in graph.tunnels] == list(range(n, n + 2 * len(board.tunnels)))
    expected = [(c.id, k) for c in board.tunnels for k in (0, 1)]
    assert [(t.component_id, t.entrance) for t in graph.tunnels] == expected
    for t in graph.tunnels:
        comp = board.component(t.component_id)
        assert graph.tunnel(t.twin).twin == t.id
        assert t.xy == comp.tunnel.entrances[t.entrance]  # type: ignore[union-attr]
        assert set(graph.neighbours(t.id)) == {t.twin, t.region}
        probe = shapely.Point(entrance_probe(comp, t.entrance))
        assert not shapely.Polygon(comp.outline()).contains(probe)
        if t.region == OUTSIDE:
            assert not shapely.box(0, 0, board.width_mm, board.height_mm).contains(probe)
        else:
            assert shapely.Polygon(graph.regions[t.region].polygon).buffer(1e-9).contains(probe)
            assert t.id in graph.regions[t.region].neighbours


def test_entrance_off_the_board_goes_to_outside() -> None:
    graph = build_graph(_clip_board())
    c1 = [t for t in graph.tunnels if t.component_id == "C1"]
    assert c1[0].region == OUTSIDE
    assert c1[1].region >= 0


@pytest.mark.parametrize("board", BOARDS, ids=IDS)
def test_neighbours_are_the_graph_neighbours(board: BoardSpec) -> None:
    graph = build_graph(board)
    assert all(a < b for a, b in graph.edges)
    assert list(graph.edges) == sorted(set(graph.edges))
    for region in graph.regions:
        assert region.neighbours == graph.neighbours(region.id)
        assert region.id not in region.neighbours
    # one connected graph
    seen = {OUTSIDE}
    stack = [OUTSIDE]
    while stack:
        for w in graph.neighbours(stack.pop()):
            if w not in seen:
                seen.add(w)
                stack.append(w)
    assert seen == set(graph.vertices)


def test_graph_is_cached_and_ids_stable() -> None:
    board = load_board("nist-atb3")
    graph: RegionGraph = build_graph(board)
    assert build_graph(board) is graph
    again = build_graph.__wrapped__(load_board("nist-atb3"))
    assert again.edges == graph.edges
    assert [r.centroid for r in again.regions] == [r.centroid for r in graph.regions]
