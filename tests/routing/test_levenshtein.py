"""The modified Levenshtein distance: examples, properties and independent oracles."""

from __future__ import annotations

import doctest

from hypothesis import given, settings
from hypothesis import strategies as st
from rapidfuzz.distance import Levenshtein

import routing.levenshtein as lev
from data.types import EditKind
from routing.levenshtein import NO_TUNNELS, align, apply_edits, edits_from_alignment, tunnel_cost

TUNNEL_MIN = 8  # in these tests ids >= 8 are tunnel entrances
seqs = st.lists(st.integers(min_value=-1, max_value=10), min_size=1, max_size=14).map(tuple)
plain = st.lists(st.integers(min_value=0, max_value=6), min_size=0, max_size=14).map(tuple)


def _reference(s: tuple[int, ...], g: tuple[int, ...], tunnel_min: int) -> int:
    """An independent, deliberately naive implementation of the paper's modified distance."""

    def cost(seq: tuple[int, ...], k: int) -> int:
        return 2 * min(k, len(seq) - 1 - k) + 1 if seq[k] >= tunnel_min else 1

    def neighbours(seq: tuple[int, ...], k: int) -> set[int]:
        return {seq[x] for x in (k - 1, k + 1) if 0 <= x < len(seq)}

    def match(i: int, j: int) -> bool:
        if s[i] != g[j]:
            return False
        if s[i] == -1:
            ns, ng = neighbours(s, i), neighbours(g, j)
            return (not ns and not ng) or bool(ns & ng)
        return True

    table = [[0] * (len(g) + 1) for _ in range(len(s) + 1)]
    for i in range(1, len(s) + 1):
        table[i][0] = table[i - 1][0] + cost(s, i - 1)
    for j in range(1, len(g) + 1):
        table[0][j] = table[0][j - 1] + cost(g, j - 1)
    for i in range(1, len(s) + 1):
        for j in range(1, len(g) + 1):
            sub = 0 if match(i - 1, j - 1) else max(cost(s, i - 1), cost(g, j - 1))
            table[i][j] = min(table[i - 1][j - 1] + sub, table[i - 1][j] + cost(s, i - 1),
                              table[i][j - 1] + cost(g, j - 1))
    return table[len(s)][len(g)]


def test_doctests() -> None:
    assert doctest.testmod(lev).failed == 0


def test_tunnel_cost_follows_the_paper() -> None:
    # 2 * min(i - 1, n - i) + 1 with 1-based i
    n = 7
    assert [tunnel_cost(i0, n) for i0 in range(n)] == [
        2 * min(i - 1, n - i) + 1 for i in range(1, n + 1)]


def test_outside_elements_match_only_with_a_shared_neighbour() -> None:
    # Same -1 at both ends and the same neighbours: a match.
    assert align((-1, 3, -1), (-1, 3, -1), bidirectional=False)[0] == 0
    # The cable leaves on another side (neighbour 4 instead of 3): the -1 cannot match.
    cost, _, ops = align((-1, 3, 5), (-1, 4, 5), bidirectional=False)
    assert cost == 2
    assert [int(r[0]) for r in ops] == [1, 1, 0]


def test_tunnel_in_the_middle_costs_more() -> None:
    # Inserting the tunnel entrance 9 at the middle of a 5-long goal costs 2*2+1 = 5.
    cost, _, ops = align((1, 2, 3, 4), (1, 2, 9, 3, 4), tunnel_min=TUNNEL_MIN,
                         bidirectional=False)
    assert cost == 5
    (edit,) = edits_from_alignment(ops)
    assert edit.kind is EditKind.INSERT
    assert (edit.i, edit.j, edit.cost) == (2, 2, 5.0)


def test_reverse_goal_is_used_when_cheaper() -> None:
    cost, rev, _ = align((1, 2, 3, 4), (4, 3, 2, 1))
    assert (cost, rev) == (0, True)
    cost_one_way, rev1, _ = align((1, 2, 3, 4), (4, 3, 2, 1), bidirectional=False)
    assert (cost_one_way, rev1) == (4, False)


@settings(max_examples=300, deadline=None)
@given(seqs, seqs)
def test_edits_turn_current_into_goal(s: tuple[int, ...], g: tuple[int, ...]) -> None:
    cost, rev, ops = align(s, g, tunnel_min=TUNNEL_MIN)
    matched = g[::-1] if rev else g
    edits = edits_from_alignment(ops)
    out = apply_edits(s, matched, edits)
    # -1 elements that were matched (not edited) may stand for a different -1 of the goal.
    assert len(out) == len(matched)
    assert all(a == b for a, b in zip(out, matched, strict=True))
    assert cost == sum(e.cost for e in edits)
    assert cost == min(_reference(s, g, TUNNEL_MIN), _reference(s, g[::-1], TUNNEL_MIN))


@settings(max_examples=300, deadline=None)
@given(seqs, seqs)
def test_cost_is_zero_only_for_matching_sequences(s: tuple[int, ...],
                                                  g: tuple[int, ...]) -> None:
    cost, rev, ops = align(s, g, tunnel_min=TUNNEL_MIN)
    matched = g[::-1] if rev else g
    if cost == 0:
        assert len(s) == len(matched)
        assert all(int(r[0]) == 0 for r in ops)
    else:
        assert edits_from_alignment(ops)
    assert align(s, s, tunnel_min=TUNNEL_MIN)[0] == 0


@settings(max_examples=300, deadline=None)
@given(plain, plain)
def test_plain_sequences_equal_textbook_levenshtein(s: tuple[int, ...],
                                                    g: tuple[int, ...]) -> None:
    if not s and not g:
        return
    expected = min(Levenshtein.distance(list(s), list(g)),
                   Levenshtein.distance(list(s), list(g[::-1])))
    assert align(s, g, tunnel_min=NO_TUNNELS)[0] == expected


def test_ties_break_deterministically() -> None:
    runs = {tuple(map(tuple, align((1, 2, 3, 4, 5), (5, 1, 4, 2))[2].tolist()))
            for _ in range(5)}
    assert len(runs) == 1
