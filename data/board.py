"""Board specs: components, their shapes and tunnels, in the board frame (mm).

Board frame: millimetres, origin at the board's lower-left corner, x to the right,
y up, z out of the board.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from enum import StrEnum
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from data.errors import BoardSpecError

XY = tuple[float, float]
FloatArray = npt.NDArray[np.float64]

#: How far (mm) a tunnel entrance may lie from its component's outline.
ENTRANCE_TOLERANCE_MM = 3.0
#: Vertices of the polygon inscribed in a circle or ellipse when the board is decomposed.
#: Coarse outlines give fewer regions and so shorter sequences (see docs/design.md).
CIRCLE_SIDES = 4
ELLIPSE_SIDES = 6


class ComponentKind(StrEnum):
    """What a component is; tunnels (the cable passes under or through) are marked apart."""

    PEG = "peg"
    POST = "post"
    CLIP = "clip"
    CONNECTOR = "connector"
    BRIDGE = "bridge"
    PASS = "pass"
    GUIDE = "guide"
    OTHER = "other"


@dataclass(frozen=True)
class Circle:
    """A round component: centre (x, y) mm and radius mm."""

    center: XY
    radius: float


@dataclass(frozen=True)
class Rect:
    """A rectangular component: centre (x, y) mm, size (w, h) mm, rotation deg counter-clockwise."""

    center: XY
    size: XY
    angle_deg: float = 0.0


@dataclass(frozen=True)
class Ellipse:
    """An elliptical component: centre (x, y) mm, semi-axes (a, b) mm, rotation of a, deg ccw."""

    center: XY
    semi_axes: XY
    angle_deg: float = 0.0


Shape = Circle | Rect | Ellipse


def shape_outline(shape: Shape, sides: int | None = None) -> FloatArray:
    """Return the shape's outline as an (N, 2) float64 array of (x, y), counter-clockwise.

    Rectangles give their four corners. Circles and ellipses give the inscribed polygon of
    ``sides`` vertices (default ``CIRCLE_SIDES`` / ``ELLIPSE_SIDES``); the polygon lies inside
    the true shape, so a cable outside the shape is outside the polygon.
    """
    cx, cy = shape.center
    if isinstance(shape, Rect):
        w, h = shape.size
        local = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
        angle = math.radians(shape.angle_deg)
    else:
        if isinstance(shape, Circle):
            n = sides or CIRCLE_SIDES
            a = b = shape.radius
            angle = 0.0
        else:
            n = sides or ELLIPSE_SIDES
            a, b = shape.semi_axes
            angle = math.radians(shape.angle_deg)
        t = np.arange(n) * (2 * math.pi / n)
        local = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    out: FloatArray = local @ rot.T + np.array([cx, cy])
    return out


def shape_geometry(shape: Shape) -> shapely.Geometry:
    """Return the true shape as a shapely polygon (circles and ellipses finely sampled)."""
    if isinstance(shape, Rect):
        return shapely.Polygon(shape_outline(shape))
    return shapely.Polygon(shape_outline(shape, sides=64))


@dataclass(frozen=True)
class Tunnel:
    """A component the cable can pass through, between its two entrance points (x, y) mm."""

    entrances: tuple[XY, XY]


@dataclass(frozen=True)
class Component:
    """One component of a board."""

    id: str
    kind: ComponentKind
    shape: Shape
    tunnel: Tunnel | None = None

    def outline(self) -> FloatArray:
        """Return the decomposition outline, (N, 2) float64 (x, y) mm, counter-clockwise."""
        return shape_outline(self.shape)


@dataclass(frozen=True)
class BoardSpec:
    """A board: its size in mm and its components, in file order."""

    name: str
    width_mm: float
    height_mm: float
    components: tuple[Component, ...]

    def component(self, component_id: str) -> Component:
        """Return the component with this id."""
        for comp in self.components:
            if comp.id == component_id:
                return comp
        raise KeyError(component_id)

    @property
    def tunnels(self) -> tuple[Component, ...]:
        """Return the components that are tunnels, in file order."""
        return tuple(c for c in self.components if c.tunnel is not None)

    def to_dict(self) -> dict[str, Any]:
        """Return the board as the JSON object ``board_from_dict`` reads."""
        return {
            "name": self.name,
            "width_mm": self.width_mm,
            "height_mm": self.height_mm,
            "components": [_component_to_dict(c) for c in self.components],
        }


def _component_to_dict(comp: Component) -> dict[str, Any]:
    shape = comp.shape
    sd: dict[str, Any]
    if isinstance(shape, Circle):
        sd = {"circle": {"center": list(shape.center), "radius": shape.radius}}
    elif isinstance(shape, Rect):
        sd = {"rect": {"center": list(shape.center), "size": list(shape.size),
                       "angle_deg": shape.angle_deg}}
    else:
        sd = {"ellipse": {"center": list(shape.center), "semi_axes": list(shape.semi_axes),
                          "angle_deg": shape.angle_deg}}
    out: dict[str, Any] = {"id": comp.id, "kind": comp.kind.value, "shape": sd}
    if comp.tunnel is not None:
        out["tunnel"] = {"entrances": [list(e) for e in comp.tunnel.entrances]}
    return out


# --- parsing -------------------------------------------------------------------------------


def _field(obj: Any, key: str, where: str) -> Any:
    if not isinstance(obj, dict):
        raise BoardSpecError(f"{where}: expected an object, got {obj!r}")
    if key not in obj:
        raise BoardSpecError(f"{where}: missing field {key!r}")
    return obj[key]


def _number(value: Any, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise BoardSpecError(f"{where}: expected a finite number, got {value!r}")
    if positive and value <= 0:
        raise BoardSpecError(f"{where}: expected a positive number, got {value!r}")
    return float(value)


def _pair(value: Any, where: str, positive: bool = False) -> XY:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise BoardSpecError(f"{where}: expected [x, y], got {value!r}")
    return (_number(value[0], f"{where}[0]", positive), _number(value[1], f"{where}[1]", positive))


def _shape_from_dict(obj: Any, where: str) -> Shape:
    if not isinstance(obj, dict) or len(obj) != 1:
        raise BoardSpecError(
            f"{where}: expected one of {{'circle', 'rect', 'ellipse'}}, got {obj!r}")
    ((kind, body),) = obj.items()
    w = f"{where}.{kind}"
    if kind == "circle":
        return Circle(_pair(_field(body, "center", w), f"{w}.center"),
                      _number(_field(body, "radius", w), f"{w}.radius", positive=True))
    if kind == "rect":
        return Rect(_pair(_field(body, "center", w), f"{w}.center"),
                    _pair(_field(body, "size", w), f"{w}.size", positive=True),
                    _number(body.get("angle_deg", 0.0), f"{w}.angle_deg"))
    if kind == "ellipse":
        return Ellipse(_pair(_field(body, "center", w), f"{w}.center"),
                       _pair(_field(body, "semi_axes", w), f"{w}.semi_axes", positive=True),
                       _number(body.get("angle_deg", 0.0), f"{w}.angle_deg"))
    raise BoardSpecError(
        f"{where}: unknown shape {kind!r}; expected one of 'circle', 'rect', 'ellipse'")


def _component_from_dict(obj: Any, where: str) -> Component:
    cid = _field(obj, "id", where)
    if not isinstance(cid, str) or not cid:
        raise BoardSpecError(f"{where}.id: expected a non-empty string, got {cid!r}")
    kind_s = obj.get("kind", "other")
    try:
        kind = ComponentKind(kind_s)
    except ValueError:
        valid = ", ".join(repr(k.value) for k in ComponentKind)
        raise BoardSpecError(f"{where}.kind: unknown kind {kind_s!r}; expected one of {valid}") \
            from None
    shape = _shape_from_dict(_field(obj, "shape", where), f"{where}.shape")
    tunnel = None
    if obj.get("tunnel") is not None:
        tw = f"{where}.tunnel"
        ents = _field(obj["tunnel"], "entrances", tw)
        if not isinstance(ents, list | tuple) or len(ents) != 2:
            raise BoardSpecError(f"{tw}.entrances: expected two [x, y] points, got {ents!r}")
        tunnel = Tunnel((_pair(ents[0], f"{tw}.entrances[0]"),
                         _pair(ents[1], f"{tw}.entrances[1]")))
    return Component(cid, kind, shape, tunnel)


def board_from_dict(obj: Any, source: str = "board") -> BoardSpec:
    """Parse and validate a board object.

    Raises:
        BoardSpecError: naming the field and the value, for a missing field, an unknown shape,
            a component off the board, two overlapping components, a duplicate id, or a
            tunnel entrance not on its component.
    """
    name = _field(obj, "name", source)
    if not isinstance(name, str) or not name:
        raise BoardSpecError(f"{source}.name: expected a non-empty string, got {name!r}")
    width = _number(_field(obj, "width_mm", source), f"{source}.width_mm", positive=True)
    height = _number(_field(obj, "height_mm", source), f"{source}.height_mm", positive=True)
    comps_raw = _field(obj, "components", source)
    if not isinstance(comps_raw, list):
        raise BoardSpecError(f"{source}.components: expected a list, got {comps_raw!r}")
    comps = tuple(_component_from_dict(c, f"{source}.components[{i}]")
                  for i, c in enumerate(comps_raw))
    board = BoardSpec(name, width, height, comps)
    _validate(board, source)
    return board


def _validate(board: BoardSpec, source: str) -> None:
    area = shapely.box(0.0, 0.0, board.width_mm, board.height_mm)
    geoms = [shape_geometry(c.shape) for c in board.components]
    seen: dict[str, int] = {}
    for i, (comp, geom) in enumerate(zip(board.components, geoms, strict=True)):
        where = f"{source}.components[{i}] (id {comp.id!r})"
        if comp.id in seen:
            raise BoardSpecError(
                f"{where}: duplicate id {comp.id!r}, also components[{seen[comp.id]}]")
        seen[comp.id] = i
        if not area.contains(geom):
            bx = tuple(round(v, 1) for v in geom.bounds)
            raise BoardSpecError(
                f"{where}.shape: component off the board: bounds {bx!r} not inside "
                f"[0, 0, {board.width_mm:g}, {board.height_mm:g}]")
        if comp.tunnel is not None:
            for k, ent in enumerate(comp.tunnel.entrances):
                d = geom.exterior.distance(shapely.Point(ent))
                if d > ENTRANCE_TOLERANCE_MM:
                    raise BoardSpecError(
                        f"{where}.tunnel.entrances[{k}]: entrance {list(ent)!r} is not on its "
                        f"component ({d:.1f} mm from its outline, tolerance "
                        f"{ENTRANCE_TOLERANCE_MM:g} mm)")
    if not geoms:
        return
    tree = shapely.STRtree(geoms)
    left, right = tree.query(geoms, predicate="intersects")
    for a, b in zip(left.tolist(), right.tolist(), strict=True):
        if a < b:
            ca, cb = board.components[a], board.components[b]
            raise BoardSpecError(
                f"{source}.components[{b}] (id {cb.id!r}): overlaps components[{a}] "
                f"(id {ca.id!r})")


# --- loading -------------------------------------------------------------------------------


def builtin_boards() -> list[str]:
    """Return the names of the built-in boards, sorted."""
    files = resources.files("data").joinpath("boards")
    return sorted(p.name.removesuffix(".json") for p in files.iterdir()
                  if p.name.endswith(".json"))


def load_board(name_or_path: str | Path, base: Path | None = None) -> BoardSpec:
    """Load a built-in board by name, or a board file by path (relative to ``base``).

    Raises:
        BoardSpecError: for an unknown name, an unreadable file, bad JSON or a bad board.
    """
    text: str
    source: str
    key = str(name_or_path)
    if key in builtin_boards() and not Path(key).suffix:
        source = key
        text = resources.files("data").joinpath("boards").joinpath(f"{key}.json").read_text("utf-8")
    else:
        path = Path(key)
        if base is not None and not path.is_absolute():
            path = base / path
        source = str(path)
        if not path.is_file():
            raise BoardSpecError(
                f"board {key!r}: no such file and not a built-in board "
                f"(built-in: {', '.join(builtin_boards())})")
        try:
            text = path.read_text("utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise BoardSpecError(f"{source}: cannot read board file: {err}") from err
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as err:
        raise BoardSpecError(f"{source}: not valid JSON: {err}") from err
    return board_from_dict(obj, source)
