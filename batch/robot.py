"""The robot file (``robot.json``): arm model, board pose, heights, speeds, gripper, limits.

Every field is validated and named by its JSON path in errors; unknown fields are refused,
so nothing but validated numbers (and a validated IPv4 literal) can reach a robot program.
Speeds and accelerations are capped at values safe for a tabletop task whatever the file says;
each cap gives a warning.

Frames: the robot base frame is the controller's ``base`` (metres in URScript, mm here); the
board frame is data.board's (mm, origin at the board's lower-left corner, z up out of the
board), placed in the base frame by ``board_pose``.
"""

from __future__ import annotations

import ipaddress
import json
import logging
import math
from dataclasses import dataclass
from enum import StrEnum
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from data.errors import ScriptError

FloatArray = npt.NDArray[np.float64]
XYZ = tuple[float, float, float]

log = logging.getLogger(__name__)


class RobotFileError(ScriptError, ValueError):
    """A robot file is invalid; the message names the JSON path of the bad field."""


class RobotModel(StrEnum):
    """The arms we generate programs for."""

    UR3 = "ur3"
    UR3E = "ur3e"
    UR5E = "ur5e"


#: Rated payload of each model, kg.
MAX_PAYLOAD_KG = {RobotModel.UR3: 3.0, RobotModel.UR3E: 3.0, RobotModel.UR5E: 5.0}

#: Lowest allowed pick height above the board surface, mm (the target checks use it too).
BOARD_MARGIN_MM = 1.0
#: Largest coordinate accepted anywhere in the file, mm (beyond any of these arms' reach).
MAX_COORD_MM = 3000.0
#: Largest TCP offset from the flange, mm.
MAX_TCP_MM = 300.0
#: Longest wait after a gripper command, s.
MAX_SETTLE_S = 5.0


@lru_cache(maxsize=64)
def _rpy_matrix(rpy_deg: XYZ) -> FloatArray:
    r, p, y = (math.radians(v) for v in rpy_deg)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]], dtype=np.float64)
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]], dtype=np.float64)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]], dtype=np.float64)
    out: FloatArray = rz @ ry @ rx
    out.setflags(write=False)  # cached: shared between callers
    return out


@dataclass(frozen=True)
class Pose:
    """A frame in another: origin (x, y, z) mm and roll, pitch, yaw in degrees.

    The rotation is R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes x, then y, then z), as
    URScript's ``rpy2rotvec``.
    """

    xyz_mm: XYZ
    rpy_deg: XYZ

    def rotation(self) -> FloatArray:
        """Return the (3, 3) float64 rotation matrix (read-only)."""
        return _rpy_matrix(self.rpy_deg)

    def matrix_m(self) -> FloatArray:
        """Return the (4, 4) float64 homogeneous transform, translation in metres."""
        T = np.eye(4)
        T[:3, :3] = self.rotation()
        T[:3, 3] = np.asarray(self.xyz_mm) / 1000.0
        return T


@dataclass(frozen=True)
class Heights:
    """Heights above the board surface, mm: approach/retreat, pick/place, carry."""

    approach_mm: float
    pick_mm: float
    carry_mm: float


@dataclass(frozen=True)
class Speeds:
    """Tool speed (mm/s) and acceleration (mm/s^2) for ``movel``; joint ones for ``movej``."""

    linear_mm_s: float
    accel_mm_s2: float
    joint_rad_s: float
    joint_accel_rad_s2: float


#: The caps applied whatever the file says (tabletop task near people).
SPEED_CAPS = Speeds(linear_mm_s=250.0, accel_mm_s2=1200.0, joint_rad_s=1.05,
                    joint_accel_rad_s2=1.4)
#: Used for a speed the file leaves out.
DEFAULT_SPEEDS = Speeds(linear_mm_s=100.0, accel_mm_s2=500.0, joint_rad_s=0.5,
                        joint_accel_rad_s2=0.8)


@dataclass(frozen=True)
class IoGripper:
    """A gripper on standard digital outputs 0-7.

    Closing sets ``close_output`` to ``close_high``; with a distinct ``open_output``, that one
    is set to the opposite first (and the other way round to open).
    """

    close_output: int
    open_output: int
    close_high: bool
    settle_s: float


@dataclass(frozen=True)
class SocketGripper:
    """A Robotiq gripper driven through its socket on the controller (ASCII ``SET`` lines)."""

    host: str  # a validated IPv4 literal
    port: int
    speed: int  # 0-255
    force: int  # 0-255
    settle_s: float


Gripper = IoGripper | SocketGripper


@dataclass(frozen=True)
class RobotConfig:
    """A validated robot file. Workspace box corners are base frame, mm."""

    model: RobotModel
    board_pose: Pose
    heights: Heights
    speeds: Speeds
    gripper: Gripper
    tcp: Pose
    payload_kg: float
    payload_cog_mm: XYZ
    workspace_min_mm: XYZ
    workspace_max_mm: XYZ


# --- parsing ---------------------------------------------------------------------------------


def _obj(value: Any, where: str, allowed: set[str], required: set[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise RobotFileError(f"{where}: expected an object, got {value!r}")
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise RobotFileError(f"{where}.{unknown[0]}: unknown field (allowed: "
                             f"{', '.join(sorted(allowed))})")
    missing = sorted(required - set(value))
    if missing:
        raise RobotFileError(f"{where}: missing field {missing[0]!r}")
    return value


def _num(value: Any, where: str, lo: float = -math.inf, hi: float = math.inf,
         lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise RobotFileError(f"{where}: expected a finite number, got {value!r}")
    v = float(value)
    if v < lo or (lo_open and v <= lo) or v > hi:
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise RobotFileError(f"{where}: {value!r} is out of range {rng}")
    return v


def _int(value: Any, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise RobotFileError(f"{where}: expected an integer in [{lo}, {hi}], got {value!r}")
    return value


def _xyz(value: Any, where: str, limit: float) -> XYZ:
    if not isinstance(value, list) or len(value) != 3:
        raise RobotFileError(f"{where}: expected [x, y, z], got {value!r}")
    x, y, z = (_num(v, f"{where}[{k}]", -limit, limit) for k, v in enumerate(value))
    return (x, y, z)


def _pose(value: Any, where: str, limit: float) -> Pose:
    obj = _obj(value, where, {"xyz_mm", "rpy_deg"}, {"xyz_mm", "rpy_deg"})
    return Pose(_xyz(obj["xyz_mm"], f"{where}.xyz_mm", limit),
                _xyz(obj["rpy_deg"], f"{where}.rpy_deg", 360.0))


def _heights(value: Any, where: str) -> Heights:
    obj = _obj(value, where, {"approach", "pick", "carry"}, {"approach", "pick", "carry"})
    pick = _num(obj["pick"], f"{where}.pick", BOARD_MARGIN_MM, 500.0)
    approach = _num(obj["approach"], f"{where}.approach", pick, 500.0)
    carry = _num(obj["carry"], f"{where}.carry", pick, 500.0)
    return Heights(approach, pick, carry)


def _speeds(value: Any, where: str, warnings: list[str]) -> Speeds:
    names = ("linear_mm_s", "accel_mm_s2", "joint_rad_s", "joint_accel_rad_s2")
    obj = _obj(value if value is not None else {}, where, set(names), set())
    out: dict[str, float] = {}
    for n in names:
        v = _num(obj.get(n, getattr(DEFAULT_SPEEDS, n)), f"{where}.{n}", 0.0, lo_open=True)
        cap = float(getattr(SPEED_CAPS, n))
        if v > cap:
            warnings.append(f"{where}.{n}: {v:g} capped at {cap:g}")
            v = cap
        out[n] = v
    return Speeds(**out)


def _gripper(value: Any, where: str) -> Gripper:
    if not isinstance(value, dict) or "type" not in value:
        raise RobotFileError(f"{where}: expected an object with 'type', got {value!r}")
    kind = value["type"]
    if kind == "io":
        obj = _obj(value, where, {"type", "close_output", "open_output", "close_high",
                                  "settle_s"}, {"close_output"})
        close = _int(obj["close_output"], f"{where}.close_output", 0, 7)
        open_ = _int(obj.get("open_output", close), f"{where}.open_output", 0, 7)
        high = obj.get("close_high", True)
        if not isinstance(high, bool):
            raise RobotFileError(f"{where}.close_high: expected true or false, got {high!r}")
        return IoGripper(close, open_, high,
                         _num(obj.get("settle_s", 0.5), f"{where}.settle_s", 0.0, MAX_SETTLE_S))
    if kind == "robotiq-socket":
        obj = _obj(value, where, {"type", "host", "port", "speed", "force", "settle_s"},
                   set())
        host = obj.get("host", "127.0.0.1")
        try:
            addr = ipaddress.IPv4Address(host) if isinstance(host, str) else None
        except ValueError:
            addr = None
        if addr is None:
            raise RobotFileError(f"{where}.host: expected an IPv4 address literal such as "
                                 f"'127.0.0.1', got {host!r}")
        return SocketGripper(str(addr), _int(obj.get("port", 63352), f"{where}.port", 1, 65535),
                             _int(obj.get("speed", 255), f"{where}.speed", 0, 255),
                             _int(obj.get("force", 100), f"{where}.force", 0, 255),
                             _num(obj.get("settle_s", 1.0), f"{where}.settle_s", 0.0,
                                  MAX_SETTLE_S))
    raise RobotFileError(f"{where}.type: unknown gripper {kind!r}; expected one of 'io', "
                         f"'robotiq-socket'")


_TOP = {"model", "board_pose", "heights", "speeds", "gripper", "tcp", "payload_kg",
        "payload_cog_mm", "workspace_mm"}


def robot_from_dict(obj: Any, source: str = "robot") -> tuple[RobotConfig, list[str]]:
    """Validate a robot object; return it and the warnings (capped speeds).

    Raises:
        RobotFileError: naming the JSON path, for a missing, unknown or bad field.
    """
    top = _obj(obj, source, _TOP, {"model", "board_pose", "heights", "gripper",
                                   "workspace_mm"})
    try:
        model = RobotModel(top["model"])
    except ValueError:
        valid = ", ".join(repr(m.value) for m in RobotModel)
        raise RobotFileError(f"{source}.model: unknown model {top['model']!r}; expected one "
                             f"of {valid}") from None
    warnings: list[str] = []
    ws = _obj(top["workspace_mm"], f"{source}.workspace_mm", {"min", "max"}, {"min", "max"})
    wmin = _xyz(ws["min"], f"{source}.workspace_mm.min", MAX_COORD_MM)
    wmax = _xyz(ws["max"], f"{source}.workspace_mm.max", MAX_COORD_MM)
    if not all(a < b for a, b in zip(wmin, wmax, strict=True)):
        raise RobotFileError(f"{source}.workspace_mm: min {list(wmin)!r} must be below max "
                             f"{list(wmax)!r} on every axis")
    tcp_raw = top.get("tcp", {"xyz_mm": [0, 0, 0], "rpy_deg": [0, 0, 0]})
    config = RobotConfig(
        model=model,
        board_pose=_pose(top["board_pose"], f"{source}.board_pose", MAX_COORD_MM),
        heights=_heights(top["heights"], f"{source}.heights"),
        speeds=_speeds(top.get("speeds"), f"{source}.speeds", warnings),
        gripper=_gripper(top["gripper"], f"{source}.gripper"),
        tcp=_pose(tcp_raw, f"{source}.tcp", MAX_TCP_MM),
        payload_kg=_num(top.get("payload_kg", 0.0), f"{source}.payload_kg", 0.0,
                        MAX_PAYLOAD_KG[model]),
        payload_cog_mm=_xyz(top.get("payload_cog_mm", [0, 0, 0]), f"{source}.payload_cog_mm",
                            MAX_TCP_MM),
        workspace_min_mm=wmin,
        workspace_max_mm=wmax,
    )
    for w in warnings:
        log.warning("%s", w)
    return config, warnings


def load_robot(path: str | Path) -> tuple[RobotConfig, list[str]]:
    """Read and validate a ``robot.json``; return it and the warnings (capped speeds).

    Raises:
        RobotFileError: for an unreadable file, bad JSON, or a bad field (named by path).
    """
    p = Path(path)
    try:
        text = p.read_text("utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise RobotFileError(f"{p}: cannot read robot file: {err}") from err
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as err:
        raise RobotFileError(f"{p}: bad JSON: {err}") from err
    return robot_from_dict(obj, str(p))
