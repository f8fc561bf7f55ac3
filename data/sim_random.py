"""Random cable states for simulated experiments: a cable dropped on the board and settled."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import shapely

from data.board import BoardSpec, shape_geometry
from data.errors import SimulationError
from data.sim import CableSim
from data.sim_geometry import tunnel_geometry, tunnel_runs
from data.sim_types import SimParams

FloatArray = npt.NDArray[np.float64]

#: Step (mm) of the random walk that draws a dropped cable.
_WALK_STEP_MM = 5.0
#: Least share of a dropped cable's points that must lie on the board.
MIN_ON_BOARD = 0.6


def random_cable_path(board: BoardSpec, rng: np.random.Generator, length_mm: float,
                      *, clearance_mm: float = 3.5, max_tries: int = 500) -> FloatArray:
    """Draw a random, smoothly curved cable path of ``length_mm`` that avoids the components.

    The path starts anywhere on the board or up to a tenth of it beyond, bends like a dropped
    cable (a random walk of its heading with a random mean curvature), may hang partly off
    the board (at least ``MIN_ON_BOARD`` of it is on), does not cross itself, keeps
    ``clearance_mm`` from every solid component and crosses a tunnel only entrance to
    entrance.

    Returns:
        (N, 2) float64 polyline, board frame, mm, of length ``length_mm``.

    Raises:
        SimulationError: for a non-positive length or when no path fits in ``max_tries``.
    """
    if not length_mm > 0:
        raise SimulationError(f"length_mm: expected a positive length, got {length_mm!r}")
    w, h = board.width_mm, board.height_mm
    solids = shapely.union_all([shape_geometry(c.shape) for c in board.components
                                if c.tunnel is None]).buffer(clearance_mm)
    tunnels = [tunnel_geometry(c) for c in board.components if c.tunnel is not None]
    board_box = shapely.box(0.0, 0.0, w, h)
    n = max(2, math.ceil(length_mm / _WALK_STEP_MM))
    step = length_mm / n
    for _ in range(max_tries):
        start = rng.uniform([-0.1 * w, -0.1 * h], [1.1 * w, 1.1 * h])
        heading = rng.uniform(0.0, 2 * math.pi)
        bend = rng.uniform(-0.03, 0.03)
        turns = heading + np.cumsum(bend + rng.normal(0.0, 0.08, n))
        pts = np.concatenate([start[None], start + np.cumsum(
            step * np.stack([np.cos(turns), np.sin(turns)], axis=1), axis=0)])
        line = shapely.LineString(pts)
        if not line.is_simple or line.intersects(solids):
            continue
        if shapely.contains_xy(board_box, pts[:, 0], pts[:, 1]).mean() < MIN_ON_BOARD:
            continue
        if all(run.threaded for t in tunnels for run in tunnel_runs(pts, t)):
            out: FloatArray = pts
            return out
    raise SimulationError(f"no random cable of {length_mm!r} mm fits on board "
                          f"{board.name!r} in {max_tries!r} tries")


def random_cable_state(board: BoardSpec, rng: np.random.Generator, length_mm: float, *,
                       segment_mm: float = 10.0,
                       params: SimParams | None = None) -> FloatArray:
    """Drop a random cable of ``length_mm`` on the board and let it settle.

    Returns:
        (N, 2) float64 settled centreline (the simulator's segment joints), board mm; pass it
        to :class:`data.sim.CableSim` to start an experiment from it.
    """
    path = random_cable_path(board, rng, length_mm)
    sim = CableSim(board, path, segment_mm=segment_mm,
                   seed=int(rng.integers(0, 2**31)), params=params)
    return sim.path_mm()
