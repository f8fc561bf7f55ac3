"""The physics predictor's model cable: laid clear of the components it lies against."""

from __future__ import annotations

import numpy as np
import shapely

from data.board import load_board
from data.sim import CableSim
from data.sim_curated import curated_goals
from routing.encode import encode_path
from routing.graph import build_graph
from routing.moves import next_paper_move
from routing.planner import plan
from routing.predict import MODEL_PARAMS, PhysicsPredictor, clear_of

#: (x, y) mm: a cable seen in the closed loop (seed 1, experiment 194, curated goal_15, before
#: its sixth action), rounded to 0.1 mm. It wraps tightly round the ellipse at (105, 160) and
#: runs through clip C01 (x 175..215, y 120..140) with its end just beyond the far mouth.
_AGAINST_THE_ELLIPSE = np.array([
    (25.8, 181.0), (35.1, 177.6), (44.7, 174.7), (54.4, 172.7), (64.2, 171.5), (73.6, 168.2),
    (76.6, 177.7), (86.4, 176.2), (96.2, 175.0), (105.8, 172.4), (114.8, 168.1), (121.5, 160.9),
    (119.8, 170.7), (118.1, 180.5), (127.5, 183.6), (134.9, 177.0), (130.0, 168.3), (120.4, 170.7),
    (120.3, 160.8), (125.5, 152.4), (133.1, 158.8), (140.6, 152.4), (136.2, 143.5), (146.1, 142.6),
    (148.7, 152.2), (138.8, 153.1), (130.4, 158.5), (124.2, 166.2), (117.4, 173.5), (108.5, 177.8),
    (98.7, 176.1), (90.5, 170.5), (88.4, 160.7), (92.9, 151.8), (101.8, 147.6), (111.4, 144.8),
    (120.9, 142.1), (130.8, 141.2), (139.4, 136.1), (149.0, 133.8), (139.4, 136.3), (146.6, 129.4),
    (156.5, 128.4), (166.2, 126.6), (176.2, 126.5), (185.9, 128.5), (195.4, 131.7), (204.9, 134.6),
    (214.4, 137.2), (224.2, 139.3),
])


def test_clear_of_moves_the_segments_out_to_the_clearance() -> None:
    board = load_board("nist-atb3")
    pred = PhysicsPredictor(board)
    out = clear_of(_AGAINST_THE_ELLIPSE, pred.solids, pred.clearance_mm)
    moved = np.hypot(*(out - _AGAINST_THE_ELLIPSE).T)
    assert 0.0 < moved.max() <= pred.clearance_mm
    segs = shapely.linestrings(np.stack([out[:-1], out[1:]], axis=1))
    d = np.min([shapely.distance(g, segs) for g in pred.solids.geometries], axis=0)
    assert d.min() >= pred.clearance_mm - 1e-6
    again = clear_of(out, pred.solids, pred.clearance_mm)
    np.testing.assert_allclose(again, out, atol=1e-6)  # idempotent


def test_the_model_keeps_the_tunnel_of_a_cable_lying_against_a_component() -> None:
    # Laid as observed, the fresh model cable cuts into the ellipse; pushed out, it borrows
    # length from its end, which slides back out of C01: every move was predicted at cost
    # 21-25, the paper's next move (3 in the world) included, and a working lay was missed.
    board = load_board("nist-atb3")
    g = build_graph(board)
    goal_path = next(c.path_mm for c in curated_goals() if c.name == "goal_15")
    goal = encode_path(g, np.asarray(goal_path, dtype=np.float64))
    cur = encode_path(g, _AGAINST_THE_ELLIPSE)
    clip = (g.n_regions, g.n_regions + 1)  # C01's two entrances
    assert g.tunnel(clip[0]).component_id == "C01"
    assert cur.sequence == (14, 12, 5, 6, *clip, 8)
    raw = CableSim(board, _AGAINST_THE_ELLIPSE, params=MODEL_PARAMS)
    assert raw.threaded_tunnels() == ()  # the cause, in the simulator itself
    p = plan(g, cur, goal)
    assert p.cost == 4.0
    m = next_paper_move(p, cur)
    assert m is not None
    enc = encode_path(g, PhysicsPredictor(board)(cur.path_mm, m))
    assert any(enc.sequence[k:k + 2] == clip for k in range(len(enc.sequence) - 1))
    assert plan(g, enc, goal).cost <= 4.0
