"""Routing speed: one routing step, encoding and decomposition. Prints JSON.

A routing step is ``routing.planner.plan`` on two encoded sequences: both directions, the
backtrace and the actions. The baseline, measured in the same run on the same pairs, is a
plain textbook pure-Python Levenshtein with backtrace, run in both directions too.

    python bench/routing.py [--repeat 2000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

# Run as a script, this file's folder comes first on sys.path and its name would shadow the
# routing package.
sys.path[:] = [p for p in sys.path if os.path.abspath(p) != os.path.dirname(__file__)]

from data.board import load_board
from data.types import OUTSIDE, RegionGraph
from routing.decompose import decompose
from routing.encode import encode_path
from routing.graph import build_graph
from routing.levenshtein import warm_up
from routing.planner import plan

SIZES = (13, 20, 50, 100)


def textbook(s: list[int], g: list[int]) -> tuple[int, list[tuple[str, int, int]]]:
    """Return the Levenshtein distance and one edit script, the textbook way."""
    n, m = len(s), len(g)
    d = [[0] * (m + 1) for _ in range(n + 1)]
    for i in range(n + 1):
        d[i][0] = i
    for j in range(m + 1):
        d[0][j] = j
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1,
                          d[i - 1][j - 1] + (s[i - 1] != g[j - 1]))
    ops = []
    i, j = n, m
    while i > 0 or j > 0:
        if i > 0 and j > 0 and d[i][j] == d[i - 1][j - 1] + (s[i - 1] != g[j - 1]):
            if s[i - 1] != g[j - 1]:
                ops.append(("replace", i - 1, j - 1))
            i, j = i - 1, j - 1
        elif i > 0 and d[i][j] == d[i - 1][j] + 1:
            ops.append(("remove", i - 1, j))
            i -= 1
        else:
            ops.append(("insert", i, j - 1))
            j -= 1
    return d[n][m], ops[::-1]


def textbook_both(s: list[int], g: list[int]) -> tuple[int, list[tuple[str, int, int]]]:
    """Return the cheaper of the forward and the reversed-goal textbook runs."""
    a, b = textbook(s, g), textbook(s, g[::-1])
    return a if a[0] <= b[0] else b


def random_walk(graph: RegionGraph, n: int, rng: np.random.Generator) -> tuple[int, ...]:
    """Return a walk of ``n`` vertices of G_s from outside to outside where possible."""
    seq = [OUTSIDE]
    while len(seq) < n:
        nbrs = [v for v in graph.neighbours(seq[-1]) if len(seq) < 2 or v != seq[-2]]
        seq.append(int(rng.choice(nbrs)))
    return tuple(seq)


def timed(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Return (median, p99) wall time in ms of ``fn`` over ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter_ns()
        fn()
        times.append((time.perf_counter_ns() - t) / 1e6)
    times.sort()
    return statistics.median(times), times[min(len(times) - 1, int(0.99 * len(times)))]


def random_path(rng: np.random.Generator, length_mm: float, board_mm: float) -> np.ndarray:
    """Return a smooth random polyline of about ``length_mm`` with 2 mm steps."""
    n = int(length_mm / 2.0)
    heading = np.cumsum(rng.normal(0, 0.08, n)) + rng.uniform(0, 2 * np.pi)
    start = rng.uniform(0.2 * board_mm, 0.8 * board_mm, 2)
    steps = 2.0 * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    return np.asarray(start + np.concatenate([[[0.0, 0.0]], np.cumsum(steps, axis=0)]))


def main() -> None:
    """Run the benchmark and print JSON."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    board = load_board("nist-atb3")

    t0 = time.perf_counter()
    decompose.cache_clear()
    build_graph.cache_clear()
    graph = build_graph(board)
    decompose_ms = (time.perf_counter() - t0) * 1e3
    warm_up()

    out: dict[str, Any] = {
        "board": board.name, "regions": graph.n_regions, "tunnel_vertices": len(graph.tunnels),
        "decompose_cold_ms": round(decompose_ms, 3), "cpu_count": os.cpu_count(),
        "repeat": args.repeat, "routing_step": {},
    }
    for n in SIZES:
        pairs = [(random_walk(graph, n, rng), random_walk(graph, n, rng)) for _ in range(50)]
        k = iter(range(10**9))

        def ours(pairs: list[Any] = pairs, k: Any = k) -> None:
            s, g = pairs[next(k) % len(pairs)]
            plan(graph, s, g)

        k2 = iter(range(10**9))

        def base(pairs: list[Any] = pairs, k: Any = k2) -> None:
            s, g = pairs[next(k) % len(pairs)]
            textbook_both(list(s), list(g))

        med, p99 = timed(ours, args.repeat)
        bmed, bp99 = timed(base, max(50, args.repeat // 10))
        out["routing_step"][str(n)] = {
            "median_ms": round(med, 4), "p99_ms": round(p99, 4),
            "textbook_median_ms": round(bmed, 4), "textbook_p99_ms": round(bp99, 4),
            "speedup_vs_textbook": round(bmed / med, 2),
        }

    paths = [random_path(rng, 500.0, board.width_mm) for _ in range(50)]
    k3 = iter(range(10**9))
    med, p99 = timed(lambda: encode_path(graph, paths[next(k3) % len(paths)]), args.repeat)
    out["encode_500mm_path"] = {"points": len(paths[0]), "median_ms": round(med, 4),
                                "p99_ms": round(p99, 4)}
    out["targets"] = {"routing_step_median_ms_le_20": 0.1, "routing_step_median_ms_100": 1.0,
                      "encode_500mm_ms": 1.0, "decompose_ms": 50.0}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
