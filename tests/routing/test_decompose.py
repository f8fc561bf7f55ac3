"""Convex decomposition: regions are convex, disjoint, cover the free space; ids are stable."""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import pytest
import shapely

from data.board import (
    BoardSpec,
    Circle,
    Component,
    ComponentKind,
    Rect,
    Tunnel,
    board_from_dict,
    load_board,
)
from data.types import OUTSIDE
from routing.decompose import Decomposition, decompose, hole_face

AREA_TOL = 1e-6  # mm^2


def _peg_board(extra: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    comps: list[dict[str, Any]] = [
        {"id": "P1", "kind": "peg", "shape": {"circle": {"center": [40, 50], "radius": 5}}},
        {"id": "P2", "kind": "peg", "shape": {"circle": {"center": [120, 30], "radius": 5}}},
        {"id": "B1", "kind": "bridge",
         "shape": {"rect": {"center": [150, 70], "size": [30, 10], "angle_deg": 20}},
         "tunnel": {"entrances": [[135.9, 64.87], [164.1, 75.13]]}},
        {"id": "E1", "kind": "guide",
         "shape": {"ellipse": {"center": [80, 75], "semi_axes": [12, 6], "angle_deg": -10}}},
    ]
    return {"name": "pegs", "width_mm": 200, "height_mm": 100, "components": comps + (extra or [])}


def _boards() -> list[BoardSpec]:
    touching = {"id": "K1", "kind": "connector",
                "shape": {"rect": {"center": [10, 20], "size": [20, 10], "angle_deg": 0}}}
    return [load_board("nist-atb3"), board_from_dict(_peg_board()),
            board_from_dict(_peg_board([touching]))]


BOARDS = _boards()
IDS = ["nist-atb3", "pegs", "touching-border"]


def _free_space(board: BoardSpec) -> shapely.Geometry:
    """The board minus the tunnel outlines (other components are point vertices)."""
    box = shapely.box(0, 0, board.width_mm, board.height_mm)
    return box.difference(shapely.union_all([shapely.Polygon(c.outline())
                                             for c in board.tunnels]))


@pytest.mark.parametrize("board", BOARDS, ids=IDS)
def test_regions_are_convex_and_ccw(board: BoardSpec) -> None:
    dec = decompose(board)
    for rid, poly in enumerate(dec.polygons):
        d = np.roll(poly, -1, axis=0) - poly
        turn = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
        scale = np.hypot(*d.T) * np.hypot(*np.roll(d, -1, axis=0).T)
        assert (turn >= -1e-9 * scale).all(), f"region {rid} is not convex: {poly.tolist()}"
        assert shapely.Polygon(poly).is_valid
        assert shapely.Polygon(poly).area > 0


@pytest.mark.parametrize("board", BOARDS, ids=IDS)
def test_regions_partition_the_free_space(board: BoardSpec) -> None:
    dec = decompose(board)
    polys = [shapely.Polygon(p) for p in dec.polygons]
    tree = shapely.STRtree(polys)
    left, right = tree.query(polys, predicate="intersects")
    for a, b in zip(left.tolist(), right.tolist(), strict=True):
        if a < b:
            assert polys[a].intersection(polys[b]).area < AREA_TOL, (a, b)
    union = shapely.union_all(polys)
    free = _free_space(board)
    assert abs(union.area - free.area) < AREA_TOL * len(polys)
    assert union.symmetric_difference(free).area < AREA_TOL * len(polys)


@pytest.mark.parametrize("board", BOARDS, ids=IDS)
def test_tunnels_are_holes_with_their_corners(board: BoardSpec) -> None:
    dec = decompose(board)
    polys = [shapely.Polygon(p) for p in dec.polygons]
    corners = {(round(x, 6), round(y, 6)) for p in dec.polygons for x, y in p.tolist()}
    assert [board.components[k].id for k in dec.hole_components] == [c.id for c in board.tunnels]
    for comp, hole_xy in zip(board.tunnels, dec.holes, strict=True):
        hole = shapely.Polygon(comp.outline())
        assert np.allclose(hole_xy, comp.outline())
        assert all(hole.intersection(p).area < AREA_TOL for p in polys), comp.id
        outline = {(round(x, 6), round(y, 6)) for x, y in comp.outline().tolist()}
        # Every outline vertex inside the board is a corner of some region.
        inner = {v for v in outline if 0 < v[0] < board.width_mm and 0 < v[1] < board.height_mm}
        assert inner <= corners, comp.id


@pytest.mark.parametrize("board", BOARDS, ids=IDS)
def test_components_are_point_vertices_of_three_regions(board: BoardSpec) -> None:
    dec = decompose(board)
    others = [k for k, c in enumerate(board.components) if c.tunnel is None]
    assert sorted(dec.point_components) == others
    keys = [(round(y, 6), round(x, 6)) for x, y in dec.points.tolist()]
    assert keys == sorted(keys)
    for (x, y), k in zip(dec.points.tolist(), dec.point_components, strict=True):
        assert (x, y) == board.components[k].shape.center
        pt = shapely.Point(x, y)
        at = [rid for rid, p in enumerate(dec.polygons)
              if np.hypot(*(p - (x, y)).T).min() < 1e-9]
        # Strictly convex at the point in each region, so at least three regions meet there
        # and the sides of the component are told apart.
        assert len(at) >= 3, (board.components[k].id, at)
        for rid, poly in enumerate(dec.polygons):
            assert not shapely.Polygon(poly).contains(pt), (board.components[k].id, rid)
        for rid in at:
            poly = dec.polygons[rid]
            i = int(np.argmin(np.hypot(*(poly - (x, y)).T)))
            a, b, c = poly[i - 1], poly[i], poly[(i + 1) % len(poly)]
            (ux, uy), (vx, vy) = b - a, c - b
            assert ux * vy - uy * vx > 0, (board.components[k].id, rid)


def test_a_component_in_a_tunnel_or_on_another_centre_is_no_new_point() -> None:
    # Overlaps that board_from_dict rejects, built directly: the decomposition still works.
    bridge = Component("B1", ComponentKind.BRIDGE, Rect((50.0, 50.0), (30.0, 10.0)),
                       Tunnel(((35.0, 50.0), (65.0, 50.0))))
    comps = (bridge,
             Component("P1", ComponentKind.PEG, Circle((52.0, 50.0), 2.0)),
             Component("P2", ComponentKind.PEG, Circle((20.0, 80.0), 3.0)),
             Component("P3", ComponentKind.PEG, Circle((20.0, 80.0), 4.0)),
             Component("P4", ComponentKind.PEG, Circle((35.0, 55.0), 1.0)))  # on B1's corner
    dec = decompose(BoardSpec("overlaps", 100.0, 100.0, comps))
    assert [comps[k].id for k in dec.point_components] == ["P2"]
    assert dec.points.tolist() == [[20.0, 80.0]]


def test_a_board_without_tunnels_or_components() -> None:
    empty = board_from_dict({"name": "empty", "width_mm": 100, "height_mm": 50,
                             "components": []})
    dec = decompose(empty)
    assert dec.n_regions == 1
    assert dec.holes == ()
    assert dec.points.shape == (0, 2)
    one = board_from_dict({"name": "one", "width_mm": 100, "height_mm": 50, "components": [
        {"id": "P", "kind": "peg", "shape": {"circle": {"center": [50, 25], "radius": 5}}}]})
    assert decompose(one).n_regions >= 3


def _signature(dec: Decomposition) -> list[list[list[float]]]:
    return [np.round(p, 6).tolist() for p in dec.polygons]


def test_ids_are_deterministic_and_independent_of_component_order() -> None:
    board = load_board("nist-atb3")
    first = decompose.__wrapped__(board)
    again = decompose.__wrapped__(board)
    assert _signature(first) == _signature(again)
    shuffled = list(board.components)
    random.Random(3).shuffle(shuffled)
    for comps in (tuple(reversed(board.components)), tuple(shuffled)):
        other = decompose(BoardSpec(board.name, board.width_mm, board.height_mm, comps))
        assert _signature(other) == _signature(first)
    # ids follow the centroid, y then x
    keys = [(round(y, 6), round(x, 6)) for x, y in first.centroids.tolist()]
    assert keys == sorted(keys)


def test_region_count_is_small_on_the_builtin_board() -> None:
    board = load_board("nist-atb3")
    dec = decompose(board)
    triangles = len(shapely.get_parts(shapely.constrained_delaunay_triangles(_free_space(board))))
    triangles += 2 * len(decompose(board).points)  # each inserted point adds two triangles
    # Hertel-Mehlhorn stays within 4x the optimum; here it merges well over half the triangles.
    # Each of the 19 component points needs three regions around it; the paper's example
    # sequence on this board suggests 25-30 vertices.
    assert dec.n_regions < triangles / 2
    assert dec.n_regions <= 30


@pytest.mark.parametrize("board", BOARDS, ids=IDS)
def test_edge_faces_match_the_geometry(board: BoardSpec) -> None:
    dec = decompose(board)
    n = dec.n_regions
    holes = [shapely.Polygon(c.outline()) for c in board.components]
    for (a, b), (left, right) in zip(dec.edges_mm.tolist(), dec.edge_faces.tolist(),
                                     strict=True):
        mid = np.add(a, b) / 2
        normal = np.array([a[1] - b[1], b[0] - a[0]])
        normal /= np.linalg.norm(normal)
        for face, probe in ((left, mid + 1e-3 * normal), (right, mid - 1e-3 * normal)):
            pt = shapely.Point(probe)
            if face >= 0:
                assert face < n
                assert shapely.Polygon(dec.polygons[face]).buffer(1e-6).contains(pt)
            elif face == OUTSIDE:
                assert not shapely.box(0, 0, board.width_mm, board.height_mm).contains(pt)
            else:
                k = next(i for i in range(len(holes)) if hole_face(i) == face)
                assert holes[k].buffer(1e-6).contains(pt)
    # every edge appears once
    keys = [tuple(sorted(map(tuple, np.round(e, 6).tolist()))) for e in dec.edges_mm]
    assert len(keys) == len(set(keys))
