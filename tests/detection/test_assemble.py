"""Assembly of traced pieces: one global chain over all the pieces of a cable."""

from __future__ import annotations

import numpy as np

from detection.assemble import Piece, assemble

SIZE = (380.0, 380.0)


def _piece(x0: float, x1: float, y: float = 190.0) -> Piece:
    xs = np.linspace(x0, x1, max(2, int(x1 - x0) + 1))
    return Piece(np.stack([xs, np.full_like(xs, y)], axis=1), 0.9)


def test_short_pieces_among_many_long_ones_are_in_the_chain() -> None:
    # One straight cable in 14 pieces: six of 20 mm on each side, two of 14 mm in the middle
    # with 11 mm gaps around them. Without the two short ones the middle gap (61 mm) is too
    # long to cross the open board, so the cable is one path only when they are chained too.
    pieces, x = [], 20.0
    for _ in range(6):
        pieces.append(_piece(x, x + 20.0))
        x += 22.0
    x += 9.0
    for _ in range(2):
        pieces.append(_piece(x, x + 14.0))
        x += 25.0
    for _ in range(6):
        pieces.append(_piece(x, x + 20.0))
        x += 22.0
    paths = assemble(pieces, SIZE, [])
    assert len(paths) == 1
    assert abs(paths[0].length - (x - 2.0 - 20.0)) < 1e-6
    xs = paths[0].mm[:, 0]
    assert bool(np.all(np.diff(xs) > 0) or np.all(np.diff(xs) < 0))


def test_a_tunnel_joint_beats_a_short_covered_gap() -> None:
    # Pieces entering both mouths of a tunnel are joined through it, end to end.
    a = Piece(np.array([[100.0, 100.0], [160.0, 100.0]]), 0.9)
    b = Piece(np.array([[212.0, 100.0], [300.0, 100.0]]), 0.9)
    paths = assemble([a, b], SIZE, [((165.0, 100.0), (215.0, 100.0))])
    assert len(paths) == 1
    assert paths[0].length > 195.0


def test_an_end_at_one_mouth_joins_a_piece_beyond_the_other_one() -> None:
    # The stretch past the far mouth was lost: the gap (108 mm) is longer than any gap on
    # the board, but 50 mm of it run inside the tunnel; the 55 mm beyond it are judged alone.
    tunnel = ((165.0, 100.0), (215.0, 100.0))
    a = Piece(np.array([[60.0, 100.0], [162.0, 100.0]]), 0.9)
    b = Piece(np.array([[270.0, 100.0], [350.0, 100.0]]), 0.9)
    paths = assemble([a, b], SIZE, [tunnel])
    assert len(paths) == 1
    xs = paths[0].mm[:, 0]
    assert {165.0, 215.0} <= set(xs.tolist())  # through both mouths
    # 70 mm of open board beyond the far mouth is too long a gap, tunnel or not
    far = Piece(np.array([[285.0, 100.0], [365.0, 100.0]]), 0.9)
    assert len(assemble([a, far], SIZE, [tunnel])) == 2
    # nor does a cable leave a mouth turning back by more than MAX_BEND_DEG (107 deg here)
    back = Piece(np.array([[200.0, 150.0], [370.0, 150.0]]), 0.9)
    assert len(assemble([a, back], SIZE, [tunnel])) == 2



def test_pieces_that_leave_the_board_far_apart_are_one_cable_through_the_outside() -> None:
    # A cable comes onto the board at the left edge, leaves it, runs 160 mm along the table
    # and comes back 160 mm further along the same edge (board scene 152 of seed 2026: one
    # cable, found as two comparable ones). Both pieces' edge ends leave the board.
    a = Piece(np.array([[40.0, 30.0], [20.0, 30.0], [0.0, 30.0]]), 0.9, [False, True])
    b = Piece(np.array([[0.0, 190.0], [25.0, 190.0], [45.0, 190.0]]), 0.9, [True, False])
    paths = assemble([a, b], SIZE, [])
    assert len(paths) == 1
    assert paths[0].length > 85.0
    assert paths[0].leaves == [False, False]  # both ends on the board, the middle outside
    assert float(paths[0].mm[:, 0].min()) < 0.0
    # the same two pieces 300 mm apart along the board's edge: two cables
    far = Piece(np.array([[0.0, 330.0], [25.0, 330.0], [45.0, 330.0]]), 0.9, [True, False])
    assert len(assemble([a, far], SIZE, [])) == 2
