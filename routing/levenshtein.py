"""The modified Levenshtein distance of the paper (section IV), with backtrace.

The dynamic program is the textbook one with two changes: two outside (-1) elements match
only when they share a neighbour in their sequences, and editing a tunnel element at 1-based
position i of a sequence of length n costs 2 * min(i - 1, n - i) + 1 (the nearer cable end has
to be threaded out and back). The kernel is compiled with numba: a routing step must stay far
below a millisecond for sequences of a hundred elements.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from data.types import Edit, EditKind, Sequence

IntArray = npt.NDArray[np.int64]

_MATCH, _REPLACE, _REMOVE, _INSERT = 0, 1, 2, 3
_KINDS = {_REPLACE: EditKind.REPLACE, _REMOVE: EditKind.REMOVE, _INSERT: EditKind.INSERT}

#: A tunnel threshold that marks no vertex as a tunnel.
NO_TUNNELS = int(np.iinfo(np.int64).max)


def tunnel_cost(index: int, length: int) -> int:
    """Return the cost of editing a tunnel element at 0-based ``index`` of ``length``.

    >>> [tunnel_cost(i, 5) for i in range(5)]
    [1, 3, 5, 3, 1]
    """
    return 2 * min(index, length - 1 - index) + 1


@njit(cache=True, nogil=True)
def _costs(seq: IntArray, tunnel_min: int) -> IntArray:
    n = len(seq)
    out = np.ones(n, np.int64)
    for k in range(n):
        if seq[k] >= tunnel_min:
            out[k] = 2 * min(k, n - 1 - k) + 1
    return out


@njit(cache=True, nogil=True)
def _matches(s: IntArray, g: IntArray, i: int, j: int) -> bool:
    if s[i] != g[j]:
        return False
    if s[i] != -1:
        return True
    # Two outside elements match only when they share a neighbour in their sequences.
    n, m = len(s), len(g)
    if n == 1 and m == 1:
        return True
    for a in (i - 1, i + 1):
        if 0 <= a < n:
            for b in (j - 1, j + 1):
                if 0 <= b < m and s[a] == g[b]:
                    return True
    return False


@njit(cache=True, nogil=True)
def _fill(s: IntArray, g: IntArray, tunnel_min: int) -> IntArray:
    n, m = len(s), len(g)
    dc = _costs(s, tunnel_min)
    ic = _costs(g, tunnel_min)
    D = np.empty((n + 1, m + 1), np.int64)
    D[0, 0] = 0
    for i in range(1, n + 1):
        D[i, 0] = D[i - 1, 0] + dc[i - 1]
    for j in range(1, m + 1):
        D[0, j] = D[0, j - 1] + ic[j - 1]
    for i in range(1, n + 1):
        di = dc[i - 1]
        for j in range(1, m + 1):
            if _matches(s, g, i - 1, j - 1):
                best = D[i - 1, j - 1]
            else:
                best = D[i - 1, j - 1] + max(di, ic[j - 1])
            c = D[i - 1, j] + di
            if c < best:
                best = c
            c = D[i, j - 1] + ic[j - 1]
            if c < best:
                best = c
            D[i, j] = best
    return D


@njit(cache=True, nogil=True)
def _backtrace(s: IntArray, g: IntArray, D: IntArray, tunnel_min: int) -> IntArray:
    # Ties break in a fixed order: match, replace, remove, insert.
    dc = _costs(s, tunnel_min)
    ic = _costs(g, tunnel_min)
    i, j = len(s), len(g)
    ops = np.empty((i + j, 4), np.int64)
    k = 0
    while i > 0 or j > 0:
        if i > 0 and j > 0 and _matches(s, g, i - 1, j - 1) and D[i, j] == D[i - 1, j - 1]:
            ops[k, 0], ops[k, 1], ops[k, 2], ops[k, 3] = _MATCH, i - 1, j - 1, 0
            i -= 1
            j -= 1
        elif (i > 0 and j > 0 and not _matches(s, g, i - 1, j - 1)
              and D[i, j] == D[i - 1, j - 1] + max(dc[i - 1], ic[j - 1])):
            ops[k, 0], ops[k, 1], ops[k, 2] = _REPLACE, i - 1, j - 1
            ops[k, 3] = max(dc[i - 1], ic[j - 1])
            i -= 1
            j -= 1
        elif i > 0 and D[i, j] == D[i - 1, j] + dc[i - 1]:
            ops[k, 0], ops[k, 1], ops[k, 2], ops[k, 3] = _REMOVE, i - 1, j, dc[i - 1]
            i -= 1
        else:
            ops[k, 0], ops[k, 1], ops[k, 2], ops[k, 3] = _INSERT, i, j - 1, ic[j - 1]
            j -= 1
        k += 1
    return ops[:k][::-1].copy()


@njit(cache=True, nogil=True)
def _solve(s: IntArray, g: IntArray, tunnel_min: int,
           bidirectional: bool) -> tuple[int, bool, IntArray]:
    D = _fill(s, g, tunnel_min)
    cost = D[len(s), len(g)]
    rev = False
    if bidirectional:
        gr = g[::-1].copy()
        Dr = _fill(s, gr, tunnel_min)
        if Dr[len(s), len(g)] < cost:
            cost = Dr[len(s), len(g)]
            rev = True
            return cost, rev, _backtrace(s, gr, Dr, tunnel_min)
    return cost, rev, _backtrace(s, g, D, tunnel_min)


def align(current: Sequence, goal: Sequence, *, tunnel_min: int = NO_TUNNELS,
          bidirectional: bool = True) -> tuple[int, bool, IntArray]:
    """Return (cost, reversed, alignment) of the modified Levenshtein distance.

    Args:
        current, goal: vertex-id sequences.
        tunnel_min: vertex ids >= this are tunnel entrances (``graph.n_regions``).
        bidirectional: also match against the reversed goal; the cheaper wins (ties: forward).

    Returns:
        The cost, whether the goal was reversed, and the alignment as an (k, 4) int64 array of
        rows (op, i, j, cost), op 0 match, 1 replace, 2 remove, 3 insert, in sequence order.

    >>> align((1, 2, 3), (1, 3))[0]
    1
    >>> align((1, 2, 3), (3, 2, 1))[:2]
    (0, True)
    """
    s = np.asarray(current, dtype=np.int64)
    g = np.asarray(goal, dtype=np.int64)
    cost, rev, ops = _solve(s, g, int(tunnel_min), bidirectional)
    return int(cost), bool(rev), ops


def edits_from_alignment(ops: IntArray) -> tuple[Edit, ...]:
    """Return the edits (every row of the alignment that is not a match)."""
    return tuple(Edit(_KINDS[int(op)], int(i), int(j), float(c))
                 for op, i, j, c in ops.tolist() if op != _MATCH)


def apply_edits(current: Sequence, goal: Sequence, edits: tuple[Edit, ...]) -> Sequence:
    """Apply edits (indices into ``current`` and the matched ``goal``) and return the result.

    >>> cost, rev, ops = align((1, 2, 3), (1, 4, 3, 5))
    >>> apply_edits((1, 2, 3), (1, 4, 3, 5), edits_from_alignment(ops))
    (1, 4, 3, 5)
    """
    out: list[int | None] = list(current)
    inserts: dict[int, list[int]] = {}
    for e in edits:
        if e.kind is EditKind.REPLACE:
            out[e.i] = goal[e.j]
        elif e.kind is EditKind.REMOVE:
            out[e.i] = None
        else:
            inserts.setdefault(e.i, []).append(goal[e.j])
    result: list[int] = []
    for k in range(len(out) + 1):
        result.extend(inserts.get(k, []))
        v = out[k] if k < len(out) else None
        if v is not None:
            result.append(v)
    return tuple(result)


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the kernels, so the first call is fast."""
    align((0, 1, -1), (-1, 1, 0), tunnel_min=1)
