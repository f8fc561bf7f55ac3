"""Tunnel wraps: a cable that runs through a goal tunnel after coming round its component.

Threaded from the wrong side, the cable's middle lies past the component's far end and the
thread takes it round the component into the mouth: the passage is in the sequence, but the
regions beside it are not the goal's, and a one-step move seldom undoes it. The lookahead
judges a thread that makes such a wrap as a failed one (``routing.lookahead``).
"""

from __future__ import annotations

from data.types import RegionGraph

#: Charged to a thread predicted to wrap the cable round a goal tunnel's component
#: (:func:`wrapped_tunnels`): more than a thread gains, so it is judged as a failed one. The
#: wrap costs two or three edits, but a one-step move seldom undoes it (seed 1 exp 191: the
#: cable's middle lay past the clip's far end; threaded, it came round the clip and under its
#: wall into the mouth, and no move lowered the cost for ten actions; laid first, the thread
#: that followed took it through from the goal's side).
WRAP_COST = 20.0
#: Elements either side of a tunnel passage searched for the region of its other mouth.
WRAP_WINDOW = 3
#: Cable elements that must lie beyond the wrap (an end curled round a clip is easily moved).
WRAP_BODY = 2


def wrapped_tunnels(graph: RegionGraph, seq: tuple[int, ...], goal: tuple[int, ...]) -> int:
    """Return how many goal tunnels the cable runs through after coming round their component.

    A passage ``a b`` through a tunnel is wrapped when, within ``WRAP_WINDOW`` elements
    before ``a``, the cable visits the region of ``b``'s mouth (it came round the component
    from the far mouth) where the goal's same passage does not, with at least ``WRAP_BODY``
    elements of cable beyond; or the same after ``b`` for ``a``'s region.

    >>> from data.board import load_board
    >>> from routing.graph import build_graph
    >>> g = build_graph(load_board("nist-atb3"))  # C01's mouths 27, 28 lie in regions 6, 8
    >>> goal = (-1, 0, 2, 4, 8, 28, 27, 6, 11, 12, 16, 14)
    >>> wrapped_tunnels(g, (24, 20, 17, 15, 9, 8, 4, 6, 27, 28, 8), goal)
    1
    >>> wrapped_tunnels(g, (14, 16, 12, 11, 6, 27, 28, 8, 4, 2, 0, -1), goal)
    0
    """
    n = 0
    for k in range(len(seq) - 1):
        a, b = seq[k], seq[k + 1]
        if not (graph.is_tunnel(a) and graph.tunnel(a).twin == b):
            continue
        ra, rb = graph.tunnel(a).region, graph.tunnel(b).region
        before = [i for i in range(max(0, k - WRAP_WINDOW), k) if seq[i] == rb]
        after = [i for i in range(k + 2, min(len(seq), k + 2 + WRAP_WINDOW)) if seq[i] == ra]
        found = []
        for gs in (goal, goal[::-1]):
            for j in range(len(gs) - 1):
                if gs[j] == a and gs[j + 1] == b:
                    g_before, g_after = gs[max(0, j - WRAP_WINDOW):j], gs[j + 2:j + 2 + WRAP_WINDOW]
                    found.append((bool(before) and rb not in g_before and before[0] >= WRAP_BODY)
                                 or (bool(after) and ra not in g_after
                                     and len(seq) - 1 - after[-1] >= WRAP_BODY))
        n += bool(found) and all(found)
    return n
