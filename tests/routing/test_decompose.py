"""Convex decomposition: regions are convex, disjoint, cover the free space; ids are stable."""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import pytest
import shapely

from data.board import BoardSpec, board_from_dict, load_board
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
    box = shapely.box(0, 0, board.width_mm, board.height_mm)
    return box.difference(shapely.union_all([shapely.Polygon(c.outline())
                                             for c in board.components]))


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
def test_components_are_corners_not_inside(board: BoardSpec) -> None:
    dec = decompose(board)
    polys = [shapely.Polygon(p) for p in dec.polygons]
    corners = {(round(x, 6), round(y, 6)) for p in dec.polygons for x, y in p.tolist()}
    for comp in board.components:
        hole = shapely.Polygon(comp.outline())
        assert all(hole.intersection(p).area < AREA_TOL for p in polys), comp.id
        assert not any(p.contains(shapely.Point(comp.shape.center)) for p in polys), comp.id
        outline = {(round(x, 6), round(y, 6)) for x, y in comp.outline().tolist()}
        # Every outline vertex inside the board is a corner of some region.
        inner = {v for v in outline if 0 < v[0] < board.width_mm and 0 < v[1] < board.height_mm}
        assert inner <= corners, comp.id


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
    # Hertel-Mehlhorn stays within 4x the optimum; here it merges well over half the triangles.
    assert dec.n_regions < triangles / 2
    assert dec.n_regions <= 52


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
