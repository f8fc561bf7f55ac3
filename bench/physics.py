"""Measure the cable simulator's speed; prints one JSON object. ``python bench/physics.py``.

Seeded: random cables on nist-atb3 (300-500 mm), each moved by random pick-and-place
actions (pick a random point of the cable, place it at a random board point), as the
closed-loop experiments do; plus the raw step rate of a 40-segment chain at rest.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

# Run as a script, this folder comes first on sys.path: bench/batch.py would shadow the
# batch package.
sys.path[:] = [p for p in sys.path if os.path.abspath(p) != os.path.dirname(__file__)]

from data.board import load_board
from data.sim import CableSim
from data.sim_random import random_cable_state


def main(n_cables: int = 10, n_actions: int = 8, seed: int = 0) -> dict[str, float]:
    """Run the benchmark and return its numbers (also printed as JSON)."""
    board = load_board("nist-atb3")
    rng = np.random.default_rng(seed)
    sim = CableSim(board, np.array([[0.0, 190.0], [400.0, 190.0]]))  # 40 segments
    t0 = time.perf_counter()
    sim.step(2000)
    raw = 2000 / (time.perf_counter() - t0)
    action_ms: list[float] = []
    action_steps: list[int] = []
    experiment_ms: list[float] = []
    init_ms: list[float] = []
    unsettled = 0
    overlapping = 0
    length_err = 0.0
    for _ in range(n_cables):
        length = float(rng.uniform(300.0, 500.0))
        path = random_cable_state(board, rng, length)
        t0 = time.perf_counter()
        sim = CableSim(board, path)
        init_ms.append((time.perf_counter() - t0) * 1000)
        t_exp = time.perf_counter()
        for _ in range(n_actions):
            pick = sim.path_mm()[int(rng.integers(0, sim.n_segments + 1))]
            rec = sim.pick_place((float(pick[0]), float(pick[1])),
                                 (float(rng.uniform(20, 360)), float(rng.uniform(20, 360))))
            action_ms.append(rec.wall_ms)
            action_steps.append(rec.steps)
            unsettled += not rec.settled
            overlapping += len(sim.overlaps())
        experiment_ms.append((time.perf_counter() - t_exp) * 1000)
        length_err = max(length_err, abs(sim.length_mm() - length) / length)
    total_steps = sum(action_steps)
    out = {
        "raw_steps_per_s_40_segments": round(raw),
        "action_steps_per_s": round(total_steps / (sum(action_ms) / 1000)),
        "action_ms_mean": round(float(np.mean(action_ms)), 1),
        "action_ms_max": round(float(np.max(action_ms)), 1),
        "action_steps_mean": round(float(np.mean(action_steps)), 1),
        "experiment_ms_mean": round(float(np.mean(experiment_ms)), 1),
        "actions_per_experiment": n_actions,
        "init_ms_mean": round(float(np.mean(init_ms)), 1),
        "unsettled_actions": unsettled,
        "overlapping_segments_after_actions": overlapping,
        "max_length_error": round(length_err, 4),
    }
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
