"""URScript programs for a plan's actions, written only after every target is checked.

A program is one ``def name(): ... end`` with no trailing call (a program sent to the
controller is run as it is). It sets the TCP and payload, then for each action: a fixed
message with the action's number, approach above the pick point, descend, grasp, lift to the
carry height, carry (through the move's way points, for the lookahead planner's moves),
descend at the place point, release, retreat. Poses are
``p[x, y, z, rx, ry, rz]`` in metres in the base frame with a fixed tool-down orientation.

Checks before writing: every target and points along every straight move between targets
have an inverse-kinematics solution (``ur_analytic_ik``, nominal kinematics, also checked
``REACH_MARGIN_MM`` further from the base axis), lie inside the workspace box, are at least
``BOARD_MARGIN_MM`` above the board surface; speeds are within the caps; every number is
finite. A failed check gives a :class:`Rejection` (the frame's status is ``unreachable``).
Only numbers reach the program: text in it is fixed here.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum
from functools import cache

import cv2
import numpy as np
import numpy.typing as npt
import ur_analytic_ik

from batch.robot import (
    BOARD_MARGIN_MM,
    SPEED_CAPS,
    IoGripper,
    Pose,
    RobotConfig,
    RobotModel,
    SocketGripper,
)
from data.board import XY
from data.errors import ScriptError
from data.types import Action, Failure, FailureReason, Move

FloatArray = npt.NDArray[np.float64]
XYZ = tuple[float, float, float]

#: Tool z axis along the base frame's -z: a half turn about x, as a rotation vector.
TOOL_DOWN_ROTVEC: XYZ = (math.pi, 0.0, 0.0)
#: Targets are also checked this much further from the base's z axis (nominal kinematics).
REACH_MARGIN_MM = 10.0
#: Straight moves are checked at points at most this far apart.
SEGMENT_STEP_MM = 20.0
#: The socket name used for a Robotiq gripper.
_SOCKET = "gripper"
_NAME_RE = re.compile(r"[a-z][a-z0-9_]{0,39}")
#: The words a program's messages may hold: a plan edit's kind or a planner move's label;
#: anything else is written as "move" (text from elsewhere never reaches a program).
_KIND_TEXT = frozenset({"replace", "remove", "insert", "paper", "free", "end", "stretch",
                        "match", "thread", "lay", "lay-start", "finish"})


class TargetName(StrEnum):
    """The targets of one action, in order."""

    APPROACH = "approach"
    PICK = "pick"
    LIFT = "lift"
    VIA = "via"  # a way point of the carry, at the carry height (planner moves only)
    CARRY = "carry"
    PLACE = "place"
    RETREAT = "retreat"


@dataclass(frozen=True)
class Target:
    """One tool position.

    Attributes:
        step: the action's step.
        name: which target of the action.
        board_mm: (x, y, z) in the board frame, mm (z above the surface).
        base_mm: (x, y, z) of the TCP in the robot base frame, mm.
    """

    step: int
    name: TargetName
    board_mm: XYZ
    base_mm: XYZ


@dataclass(frozen=True)
class Rejection:
    """Why no program was written: the action, target and check that failed."""

    step: int
    target: str
    base_mm: XYZ | None
    reason: str

    @property
    def failure(self) -> Failure:
        """Return the frame's failure: ``unreachable`` with this detail."""
        return Failure(FailureReason.UNREACHABLE, self.detail)

    @property
    def detail(self) -> str:
        """Return one line naming the action, the target and the reason."""
        at = "" if self.base_mm is None else \
            " at ({:.1f}, {:.1f}, {:.1f}) mm".format(*self.base_mm)
        return f"action {self.step} {self.target}{at}: {self.reason}"


@dataclass(frozen=True)
class Script:
    """A checked program: its text and the targets it moves through."""

    name: str
    text: str
    targets: tuple[Target, ...]


@dataclass(frozen=True)
class Stroke:
    """One pick, carry and place a program executes, board frame, mm (x, y)."""

    step: int
    kind: str
    pick_mm: XY
    place_mm: XY
    via_mm: tuple[XY, ...] = ()


def strokes(actions: Iterable[Action | Move]) -> list[Stroke]:
    """Return plan actions (their steps) or planner moves (numbered in order) as strokes."""
    out = []
    for k, a in enumerate(actions):
        if isinstance(a, Action):
            out.append(Stroke(a.step, a.kind.value, a.pick_mm, a.place_mm))
        else:
            out.append(Stroke(k, a.label, a.pick_mm, a.place_mm, a.via_mm))
    return out


# --- geometry --------------------------------------------------------------------------------


def board_to_base_mm(robot: RobotConfig, points_mm: FloatArray) -> FloatArray:
    """Map (N, 3) board-frame points (mm) to (N, 3) base-frame points (mm)."""
    pose = robot.board_pose
    out: FloatArray = np.asarray(points_mm, dtype=np.float64) @ pose.rotation().T + \
        np.asarray(pose.xyz_mm)
    return out


def _height_above_board(robot: RobotConfig, base_mm: FloatArray) -> float:
    pose = robot.board_pose
    local = pose.rotation().T @ (np.asarray(base_mm) - np.asarray(pose.xyz_mm))
    return float(local[2])


def plan_targets(actions: Iterable[Stroke], robot: RobotConfig) -> list[Target]:
    """Return the targets of each stroke (six, and one per way point), board and base frames,
    in order."""
    h = robot.heights
    out: list[Target] = []
    for a in actions:
        (px, py), (qx, qy) = a.pick_mm, a.place_mm
        pts = [(TargetName.APPROACH, (px, py, h.approach_mm)),
               (TargetName.PICK, (px, py, h.pick_mm)),
               (TargetName.LIFT, (px, py, h.carry_mm)),
               *((TargetName.VIA, (vx, vy, h.carry_mm)) for vx, vy in a.via_mm),
               (TargetName.CARRY, (qx, qy, h.carry_mm)),
               (TargetName.PLACE, (qx, qy, h.pick_mm)),
               (TargetName.RETREAT, (qx, qy, h.approach_mm))]
        base = board_to_base_mm(robot, np.array([p for _, p in pts], dtype=np.float64))
        for (name, b), xyz in zip(pts, base, strict=True):
            out.append(Target(a.step, name, (float(b[0]), float(b[1]), float(b[2])),
                              (float(xyz[0]), float(xyz[1]), float(xyz[2]))))
    return out


@cache
def _tool_rotation() -> FloatArray:
    R, _ = cv2.Rodrigues(np.asarray(TOOL_DOWN_ROTVEC, dtype=np.float64))
    out: FloatArray = np.array(R, dtype=np.float64)
    out.setflags(write=False)  # cached: shared between callers
    return out


def _ik_model(model: RobotModel) -> object:
    return {RobotModel.UR3: ur_analytic_ik.ur3, RobotModel.UR3E: ur_analytic_ik.ur3e,
            RobotModel.UR5E: ur_analytic_ik.ur5e}[model]


def has_ik(robot: RobotConfig, base_mm: FloatArray) -> bool:
    """Return whether the TCP can reach ``base_mm`` ((3,) mm, base frame) tool-down."""
    T = np.eye(4)
    T[:3, :3] = _tool_rotation()
    T[:3, 3] = np.asarray(base_mm, dtype=np.float64) / 1000.0  # the solver works in metres
    sols = _ik_model(robot.model).inverse_kinematics_with_tcp(  # type: ignore[attr-defined]
        T, robot.tcp.matrix_m())
    return any(bool(np.all(np.isfinite(q))) for q in sols)


def _check_point(robot: RobotConfig, p: FloatArray) -> str | None:
    if not np.all(np.isfinite(p)):
        return "not a finite position"
    lo, hi = np.asarray(robot.workspace_min_mm), np.asarray(robot.workspace_max_mm)
    if np.any(p < lo) or np.any(p > hi):
        return (f"outside the workspace box min {list(robot.workspace_min_mm)!r} max "
                f"{list(robot.workspace_max_mm)!r} mm")
    z = _height_above_board(robot, p)
    if z < BOARD_MARGIN_MM:
        return f"{z:.1f} mm above the board surface, below the {BOARD_MARGIN_MM:g} mm margin"
    if not has_ik(robot, p):
        return f"out of reach of the {robot.model.value}: no inverse-kinematics solution"
    r = math.hypot(float(p[0]), float(p[1]))
    if r > 0:
        out = p.copy()
        out[:2] *= (r + REACH_MARGIN_MM) / r
        if not has_ik(robot, out):
            return (f"within {REACH_MARGIN_MM:g} mm of the {robot.model.value}'s reach "
                    f"(no solution {REACH_MARGIN_MM:g} mm further out)")
    return None


def check_speeds(robot: RobotConfig) -> str | None:
    """Return why the speeds are unsafe (above a cap, not positive, not finite), or None."""
    s = robot.speeds
    for name in ("linear_mm_s", "accel_mm_s2", "joint_rad_s", "joint_accel_rad_s2"):
        v = float(getattr(s, name))
        cap = float(getattr(SPEED_CAPS, name))
        if not math.isfinite(v) or v <= 0 or v > cap:
            return f"speeds.{name} {v!r} is not in (0, {cap:g}]"
    return None


def check_targets(robot: RobotConfig, targets: list[Target]) -> Rejection | None:
    """Check every target and the straight moves between them; return the first failure."""
    bad = check_speeds(robot)
    if bad is not None:
        return Rejection(-1, "speeds", None, bad)
    prev: Target | None = None
    for t in targets:
        p = np.asarray(t.base_mm, dtype=np.float64)
        why = _check_point(robot, p)
        if why is not None:
            return Rejection(t.step, t.name.value, t.base_mm, why)
        if prev is not None:
            q = np.asarray(prev.base_mm, dtype=np.float64)
            n = math.ceil(float(np.linalg.norm(p - q)) / SEGMENT_STEP_MM)
            for k in range(1, n):
                mid = q + (p - q) * (k / n)
                why = _check_point(robot, mid)
                if why is not None:
                    return Rejection(t.step, f"move {prev.name.value}->{t.name.value}",
                                     (float(mid[0]), float(mid[1]), float(mid[2])), why)
        prev = t
    return None


# --- text ------------------------------------------------------------------------------------


def _n(v: float) -> str:
    """Format a number for the program; a non-finite one is a bug (checked before)."""
    if not math.isfinite(v):
        raise ScriptError(f"non-finite number {v!r} would reach the program")
    s = f"{v:.6f}"
    return "0.000000" if s == "-0.000000" else s


def _pose_text(xyz_mm: Iterable[float], rotvec: Iterable[float]) -> str:
    vals = [v / 1000.0 for v in xyz_mm] + list(rotvec)
    return "p[" + ", ".join(_n(v) for v in vals) + "]"


def _rotvec(pose: Pose) -> XYZ:
    rv, _ = cv2.Rodrigues(pose.rotation())
    r = np.asarray(rv, dtype=np.float64).reshape(3)
    return (float(r[0]), float(r[1]), float(r[2]))


def _gripper_setup(robot: RobotConfig) -> list[str]:
    g = robot.gripper
    if isinstance(g, SocketGripper):
        return [f'if not socket_open("{g.host}", {g.port}, "{_SOCKET}"):',
                '  textmsg("cable routing: cannot open the gripper socket")',
                "  halt",
                "end",
                f'socket_send_line("SET ACT 1", "{_SOCKET}")',
                f'socket_send_line("SET GTO 1", "{_SOCKET}")',
                f'socket_send_line("SET SPE {g.speed}", "{_SOCKET}")',
                f'socket_send_line("SET FOR {g.force}", "{_SOCKET}")',
                f"sleep({_n(g.settle_s)})"]
    return []


def _gripper(robot: RobotConfig, close: bool) -> list[str]:
    g = robot.gripper
    if isinstance(g, SocketGripper):
        return [f'socket_send_line("SET POS {255 if close else 0}", "{_SOCKET}")',
                f"sleep({_n(g.settle_s)})"]
    assert isinstance(g, IoGripper)
    on = g.close_high if close else not g.close_high
    lines = []
    if g.open_output != g.close_output:
        other, first = (g.open_output, g.close_output) if close else \
            (g.close_output, g.open_output)
        lines.append(f"set_standard_digital_out({other}, {not g.close_high})")
        lines.append(f"set_standard_digital_out({first}, {g.close_high})")
    else:
        lines.append(f"set_standard_digital_out({g.close_output}, {on})")
    return [*lines, f"sleep({_n(g.settle_s)})"]


def render_script(robot: RobotConfig, actions: list[Stroke], targets: list[Target],
                  name: str) -> str:
    """Return the program text for checked targets (no checks here: see generate_script)."""
    s = robot.speeds
    tool = TOOL_DOWN_ROTVEC
    movel = f"a={_n(s.accel_mm_s2 / 1000.0)}, v={_n(s.linear_mm_s / 1000.0)}"
    movej = f"a={_n(s.joint_accel_rad_s2)}, v={_n(s.joint_rad_s)}"
    body = [f"# cable routing: {len(actions)} actions, generated by cable-routing-batch",
            f"set_tcp({_pose_text(robot.tcp.xyz_mm, _rotvec(robot.tcp))})",
            f"set_target_payload({_n(robot.payload_kg)}, "
            f"[{', '.join(_n(c / 1000.0) for c in robot.payload_cog_mm)}])",
            *_gripper_setup(robot),
            *_gripper(robot, close=False)]
    by_step: dict[int, list[Target]] = {}
    for t in targets:
        by_step.setdefault(t.step, []).append(t)
    for k, a in enumerate(actions):
        kind = a.kind if a.kind in _KIND_TEXT else "move"
        body.append(f'textmsg("cable routing: {kind}, action ", {int(a.step)})')
        for t in by_step[a.step]:
            pose = _pose_text(t.base_mm, tool)
            joint = k == 0 and t.name is TargetName.APPROACH
            body.append(f"movej({pose}, {movej})" if joint else f"movel({pose}, {movel})")
            if t.name in (TargetName.PICK, TargetName.PLACE):
                body += _gripper(robot, close=t.name is TargetName.PICK)
    if isinstance(robot.gripper, SocketGripper):
        body.append(f'socket_close("{_SOCKET}")')
    body.append('textmsg("cable routing: done")')
    return f"def {name}():\n" + "".join(f"  {line}\n" for line in body) + "end\n"


def generate_script(actions: Iterable[Action | Move], robot: RobotConfig,
                    name: str = "cable_routing") -> Script | Rejection:
    """Check every target of ``actions`` and return the program, or why it was refused.

    Args:
        actions: plan actions or planner moves, in execution order; their points in the
            board frame, mm. The moves' holds are not executed (one arm).
        name: the program's name, ``[a-z][a-z0-9_]*`` (checked: it is not input data).

    Raises:
        ScriptError: for a bad ``name`` (a bug in the caller).
    """
    if not _NAME_RE.fullmatch(name):
        raise ScriptError(f"program name {name!r} must match {_NAME_RE.pattern}")
    acts = strokes(actions)
    if len({a.step for a in acts}) != len(acts):
        raise ScriptError(f"action steps are not unique: {[a.step for a in acts]!r}")
    targets = plan_targets(acts, robot)
    bad = check_targets(robot, targets)
    if bad is not None:
        return bad
    return Script(name, render_script(robot, acts, targets, name), tuple(targets))
