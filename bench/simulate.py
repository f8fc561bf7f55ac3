"""Benchmark: the closed-loop protocol with the paper, lay and lookahead planners; prints JSON.

    python bench/simulate.py [N] [SEED] [WORKERS]    # defaults: 200 0 2 (the paper's protocol)
"""

from __future__ import annotations

import json
import os
import sys
import time

# Run as a script, this folder comes first on sys.path: bench/batch.py would shadow the
# batch package.
sys.path[:] = [p for p in sys.path if os.path.abspath(p) != os.path.dirname(__file__)]

from batch.cmd_simulate import summarize
from batch.simulate import Perception, PlannerKind, protocol, run_all


def main() -> None:
    """Run the experiments and print the summary as one JSON object."""
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    workers = int(sys.argv[3]) if len(sys.argv) > 3 else 2
    planners = [PlannerKind.PAPER, PlannerKind.LAY, PlannerKind.LOOKAHEAD]
    exps = [e for pk in planners for e in protocol(n, seed, "both", pk, Perception.STATE)]
    t0 = time.perf_counter()
    results = run_all(exps, workers)
    out = {"experiments": n, "seed": seed, "workers": workers,
           "wall_s": round(time.perf_counter() - t0, 1), **summarize(results, planners)}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
