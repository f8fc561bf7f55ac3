"""Open the false rings of a crossing resolution: a cable's tip that lies in its own band.

A cable has two ends, so a pairing that closes a ring of lanes with no free end is wrong
somewhere. It happens when a cable comes back and its tip lies alongside another stretch of
itself at a crossing region (round a peg, or through its own loop): the two cables in one
band show as one arm, the region pairs the cables that enter it together and the cable that
really goes on along the band is left unpaired, the end of a separate piece. When a ring
passes through a region with such an unpaired arm, that arm takes over one of the ring's two
arms there (the one it joins with least extra bending); the other becomes the tip.
Coordinates are ``rc`` (row, col) pixels, float64.
"""

from __future__ import annotations

import numpy as np

from detection.crossings import Resolution, pair_costs
from detection.lanes import Lane

#: The most extra bending (rad^2) accepted to open a ring: what joining the unpaired arm
#: costs beyond the pairing of the ring it replaces.
MAX_OPEN_COST = 4.0


def rings(res: Resolution) -> list[list[Lane]]:
    """Return the closed rings of lanes, each as the lanes it enters, in order."""
    seen: set[tuple[int, int]] = set()  # (edge id, lane), walked either way
    out = []
    for eid in sorted(res.lanes):
        for copy in range(res.lanes[eid]):
            start: Lane = (eid, 0, copy)
            if (eid, copy) in seen:
                continue
            ring, lane = [], start
            while (lane[0], lane[2]) not in seen:
                seen.add((lane[0], lane[2]))
                ring.append(lane)
                nxt = res.link.get((lane[0], 1 - lane[1], lane[2]))
                if nxt is None or nxt[0] not in res.lanes:
                    break
                lane = nxt
            else:
                if lane == start:
                    out.append(ring)
    return out


def open_rings(res: Resolution, *, cubic: bool = True) -> int:
    """Open every ring that passes a region where an arm is left unpaired; edit ``res.link``.

    Call it on the resolution of a graph whose regions are cut (``res.lanes`` holds the
    edges left). ``cubic``: pairings cost the joining cubic's bending, as in ``resolve``.

    Returns:
        How many rings were opened.
    """
    double = {eid for eid, n in res.lanes.items() if n == 2}
    region_of = {lane: i for i, reg in enumerate(res.regions) for lane in reg}
    opened = 0
    for ring in rings(res):
        best: tuple[float, Lane, Lane, Lane] | None = None
        for lane in ring:
            x = (lane[0], 1 - lane[1], lane[2])  # the ring leaves along x into y
            y = res.link[x]
            r = region_of.get(x)
            if r is None or region_of.get(y) != r:
                continue
            for a in res.regions[r]:
                if a in res.link or a[0] not in res.lanes:
                    continue
                cost = pair_costs([a, x, y], res.geoms, double, cubic)
                for keep, free, c in ((x, y, cost[0, 1]), (y, x, cost[0, 2])):
                    extra = float(c - cost[1, 2])
                    if keep[0] != a[0] and extra < MAX_OPEN_COST and (
                            best is None or extra < best[0]):
                        best = (extra, a, keep, free)
        if best is None:
            continue
        extra, a, keep, free = best
        del res.link[free]
        res.link[a], res.link[keep] = keep, a
        res.conf[a] = res.conf[keep] = 0.5 + 0.5 * float(np.clip(MAX_OPEN_COST - extra, 0, 1))
        opened += 1
    return opened
