"""Curated goal routings on the built-in board nist-atb3, and the script that designs them.

Each goal is kept as ``data/curated/goal_NN.json``:
``{"name": ..., "length_mm": L, "path_mm": [[x, y], ...]}`` (board frame, mm). A design is a
short string of waypoints, e.g. ``"-20,240 C02+ P06n P07s 330,240"``: a point ``x,y``; a
peg ``<id><side>`` passed on side n, s, e, w, ne, nw, se or sw; a tunnel ``<id>+`` (from
entrance 0 to 1) or ``<id>-`` (from 1 to 0). The route is a centripetal Catmull-Rom spline
through the waypoints. Regenerate the files with ``python -m data.sim_curated``.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt
import shapely

from data.board import BoardSpec, Circle, load_board, shape_geometry
from data.errors import CableRoutingError
from data.sim_geometry import polyline_length, resample_polyline, tunnel_geometry, tunnel_runs

FloatArray = npt.NDArray[np.float64]

BOARD = "nist-atb3"
MIN_LENGTH_MM, MAX_LENGTH_MM = 300.0, 500.0
#: Clearance (mm) the designs keep from a peg's outline to the cable's centreline.
PEG_OFFSET_MM = 7.0
#: How far (mm) beyond each tunnel entrance the route runs straight along the tunnel.
TUNNEL_LEAD_MM = 12.0
#: Cable radius (mm) the goals are checked against.
CABLE_RADIUS_MM = 2.5

_SIDES = {"n": (0, 1), "s": (0, -1), "e": (1, 0), "w": (-1, 0), "ne": (1, 1), "nw": (-1, 1),
          "se": (1, -1), "sw": (-1, -1)}

#: The 30 designs, in goal order.
DESIGNS: tuple[str, ...] = (
    "-20,250 C02+ P06n P07s 330,240",
    "-20,300 P01s C02+ P13w 150,130",
    "340,390 P14e P04e C03- P08e 390,120",
    "110,390 P02e B01+ P03s P04s 360,260",
    "20,100 P09n E02s C01+ P11n 330,120",
    "200,-20 P10w C01+ E01nw P07e 300,200",
    "0,190 P05s P13s C01+ P11s 320,-10",
    "130,390 P02w C02- P05e 80,140",
    "260,230 B01- P02s P01n -20,330",
    "250,380 P14w B01- P06e P13e 240,170",
    "390,300 P04n C03- P07n P06s 100,230",
    "200,-20 K03n C01- E02n P05e 10,250",
    "380,60 P12n P11w C01- P09n 40,100",
    "60,380 P01e C02+ P13w C01+ 280,110",
    "40,60 P09s P10s C01- E02n 20,180",
    "100,20 P09e C01+ E01s P08s 390,170",
    "160,390 P02s B01+ C03+ 350,275",
    "390,230 P08n C03+ P03e 230,390",
    "250,390 P14e P04w C03- P08w 370,150",
    "-10,330 P01n P02s B01+ P03n 270,390",
    "30,330 C02+ P06s P07n C03+ 320,320",
    "180,390 P02w P01e C02+ P05n -10,190",
    "80,200 P13s P07w B01- P06w 110,260",
    "390,80 K02s P11s C01- P09n 40,60",
    "330,10 K03n C01- P09n 40,60",
    "120,40 P10n P11n C01- E02e 140,200",
    "390,10 P12s P11e E01w C01- 140,100",
    "200,200 P07s P08w C03+ P14w 240,390",
    "-10,270 C02+ B01+ P03s 330,340",
    "130,20 P10e C01+ E01n C03+ 305,295",
)


class CuratedGoalError(CableRoutingError, ValueError):
    """A curated design or file is invalid; the message names the goal and the problem."""


@dataclass(frozen=True, eq=False)
class CuratedGoal:
    """A hand-designed goal routing.

    Attributes:
        name: e.g. ``"goal_01"``.
        length_mm: the cable's length.
        path_mm: (N, 2) float64 centreline, board frame, mm.
    """

    name: str
    length_mm: float
    path_mm: FloatArray


def _waypoints(board: BoardSpec, design: str) -> FloatArray:
    """Return the (M, 2) waypoints of a design: points, tunnel leads and arcs around pegs."""
    items: list[tuple[str, FloatArray, FloatArray, float]] = []  # kind, point(s), centre, r
    for tok in design.split():
        if m := re.fullmatch(r"(-?\d+(?:\.\d+)?),(-?\d+(?:\.\d+)?)", tok):
            xy = np.array([[float(m[1]), float(m[2])]])
            items.append(("point", xy, xy[0], 0.0))
            continue
        if m := re.fullmatch(r"([A-Z]\d\d)([+-]|n|s|e|w|ne|nw|se|sw)", tok):
            comp = board.component(m[1])
            centre = np.asarray(comp.shape.center, dtype=np.float64)
            if m[2] in "+-":
                if comp.tunnel is None:
                    raise CuratedGoalError(f"design {design!r}: {comp.id!r} is not a tunnel")
                a, b = (np.asarray(e, dtype=np.float64) for e in comp.tunnel.entrances)
                if m[2] == "-":
                    a, b = b, a
                u = (b - a) / np.hypot(*(b - a))
                lead = np.stack([a - u * TUNNEL_LEAD_MM, a, b, b + u * TUNNEL_LEAD_MM])
                items.append(("tunnel", lead, centre, 0.0))
                continue
            side = np.asarray(_SIDES[m[2]], dtype=np.float64)
            side /= np.hypot(*side)
            geom = shape_geometry(comp.shape)
            reach = comp.shape.radius if isinstance(comp.shape, Circle) else max(
                math.dist(comp.shape.center, c) for c in geom.exterior.coords)
            off = reach + PEG_OFFSET_MM
            items.append(("peg", (centre + side * off)[None], centre, off))
            continue
        raise CuratedGoalError(f"design {design!r}: bad waypoint {tok!r}")
    pts: list[FloatArray] = []
    for k, (kind, xy, centre, off) in enumerate(items):
        if kind != "peg":
            pts.append(xy)
            continue
        # Pass the peg on an arc, turning the way the route goes from before to after it.
        before = items[k - 1][1][-1] if k > 0 else xy[0]
        after = items[k + 1][1][0] if k + 1 < len(items) else xy[0]
        rel = xy[0] - centre
        travel = after - before
        turn = 1.0 if rel[0] * travel[1] - rel[1] * travel[0] >= 0 else -1.0
        theta = math.atan2(rel[1], rel[0])
        angles = theta + turn * np.radians([-40.0, 0.0, 40.0])
        pts.append(centre + off * np.stack([np.cos(angles), np.sin(angles)], axis=1))
    return np.concatenate(pts)


def catmull_rom(points: FloatArray, samples: int = 12) -> FloatArray:
    """Return a centripetal Catmull-Rom spline through (M, 2) points, (K, 2) float64."""
    p = np.asarray(points, dtype=np.float64)
    ext = np.concatenate([2 * p[:1] - p[1:2], p, 2 * p[-1:] - p[-2:-1]])
    out = [p[:1]]
    for i in range(1, len(ext) - 2):
        p0, p1, p2, p3 = ext[i - 1], ext[i], ext[i + 1], ext[i + 2]
        t0 = 0.0
        t1 = t0 + max(np.hypot(*(p1 - p0)), 1e-6) ** 0.5
        t2 = t1 + max(np.hypot(*(p2 - p1)), 1e-6) ** 0.5
        t3 = t2 + max(np.hypot(*(p3 - p2)), 1e-6) ** 0.5
        t = np.linspace(t1, t2, samples + 1)[1:, None]
        a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
        a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
        a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
        b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
        b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
        out.append((t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2)
    res: FloatArray = np.concatenate(out)
    return res


def design_path(board: BoardSpec, design: str, step_mm: float = 5.0) -> FloatArray:
    """Return the (N, 2) float64 route (mm) of a design, resampled every ``step_mm``."""
    curve = catmull_rom(_waypoints(board, design))
    n = max(2, round(polyline_length(curve) / step_mm))
    return resample_polyline(curve, n)


def goal_problems(board: BoardSpec, path_mm: FloatArray,
                  tunnels: tuple[str, ...] = ()) -> list[str]:
    """Return what is wrong with a goal path (empty when it is valid).

    Checks: length in [300, 500] mm; no point within the cable radius of a solid component;
    each tunnel run threaded (entered and left through the mouths); each tunnel in
    ``tunnels`` passed through, within 3 mm of both of its entrances; not self-crossing.
    """
    p = np.asarray(path_mm, dtype=np.float64)
    out: list[str] = []
    length = polyline_length(p)
    if not MIN_LENGTH_MM <= length <= MAX_LENGTH_MM:
        out.append(f"length {length:.1f} mm not in [{MIN_LENGTH_MM:g}, {MAX_LENGTH_MM:g}]")
    line = shapely.LineString(p)
    if not line.is_simple:
        out.append("the path crosses itself")
    for comp in board.components:
        geom = shape_geometry(comp.shape)
        if comp.tunnel is None:
            d = float(line.distance(geom))
            if d < CABLE_RADIUS_MM:
                out.append(f"passes {d:.1f} mm from {comp.id!r} (< {CABLE_RADIUS_MM:g})")
            continue
        tun = tunnel_geometry(comp)
        runs = tunnel_runs(p, tun)
        if any(not r.threaded for r in runs):
            out.append(f"enters tunnel {comp.id!r} through a wall")
        if comp.id in tunnels:
            gaps = [float(line.distance(shapely.Point(e))) for e in comp.tunnel.entrances]
            if not runs or max(gaps) > 3.0:
                out.append(f"does not pass tunnel {comp.id!r} entrance to entrance "
                           f"(entrances {gaps[0]:.1f}, {gaps[1]:.1f} mm away)")
    return out


def design_tunnels(design: str) -> tuple[str, ...]:
    """Return the ids of the tunnels a design threads."""
    return tuple(m[1] for m in re.finditer(r"([A-Z]\d\d)[+-]", design))


def curated_goals(directory: Path | None = None) -> list[CuratedGoal]:
    """Load the curated goals (``goal_*.json``), sorted by name.

    Args:
        directory: where the files are; default the package's ``data/curated``.

    Raises:
        CuratedGoalError: for a file that is not a goal object, naming the file and field.
    """
    if directory is None:
        base = resources.files("data").joinpath("curated")
        files = sorted((p.name, p.read_text("utf-8")) for p in base.iterdir()
                       if p.name.startswith("goal_") and p.name.endswith(".json"))
    else:
        files = sorted((p.name, p.read_text("utf-8")) for p in directory.glob("goal_*.json"))
    return [_goal_from_json(name, text) for name, text in files]


def _goal_from_json(source: str, text: str) -> CuratedGoal:
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as err:
        raise CuratedGoalError(f"{source}: not valid JSON: {err}") from err
    if not isinstance(obj, dict):
        raise CuratedGoalError(f"{source}: expected an object, got {obj!r:.60}")
    for key in ("name", "length_mm", "path_mm"):
        if key not in obj:
            raise CuratedGoalError(f"{source}: missing field {key!r}")
    try:
        path = np.asarray(obj["path_mm"], dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise CuratedGoalError(f"{source}.path_mm: not a list of [x, y]: {err}") from err
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2 or not np.isfinite(path).all():
        raise CuratedGoalError(f"{source}.path_mm: expected (N >= 2, 2) finite points, got "
                               f"shape {path.shape!r}")
    length = obj["length_mm"]
    if isinstance(length, bool) or not isinstance(length, int | float) or length <= 0:
        raise CuratedGoalError(f"{source}.length_mm: expected a positive number, got "
                               f"{length!r}")
    return CuratedGoal(str(obj["name"]), float(length), path)


def write_curated(directory: Path) -> list[str]:
    """Design every goal of ``DESIGNS``, check it and write ``goal_NN.json``; return names.

    Raises:
        CuratedGoalError: naming the design and its problems, when one is invalid.
    """
    board = load_board(BOARD)
    directory.mkdir(parents=True, exist_ok=True)
    names = []
    for k, design in enumerate(DESIGNS, start=1):
        path = design_path(board, design)
        problems = goal_problems(board, path, design_tunnels(design))
        if problems:
            raise CuratedGoalError(f"design {k} {design!r}: {'; '.join(problems)}")
        name = f"goal_{k:02d}"
        obj = {"name": name, "design": design, "length_mm": round(polyline_length(path), 2),
               "path_mm": np.round(path, 2).tolist()}
        (directory / f"{name}.json").write_text(json.dumps(obj) + "\n", "utf-8")
        names.append(name)
    return names


if __name__ == "__main__":
    print(write_curated(Path(__file__).parent / "curated"))
