"""Robot files and URScript generation: validation, caps, target checks, program structure."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from batch.robot import (
    SPEED_CAPS,
    Heights,
    RobotConfig,
    RobotFileError,
    Speeds,
    load_robot,
    robot_from_dict,
)
from batch.urscript import Rejection, Script, TargetName, generate_script, has_ik
from data.errors import ScriptError
from data.types import Action, EditKind, FailureReason, Move
from tests.batch.script_checker import check_script

CAPS = {"movel": (SPEED_CAPS.accel_mm_s2 / 1000.0, SPEED_CAPS.linear_mm_s / 1000.0),
        "movej": (SPEED_CAPS.joint_accel_rad_s2, SPEED_CAPS.joint_rad_s)}

ROBOT: dict[str, Any] = {
    "model": "ur3e",
    "board_pose": {"xyz_mm": [150.0, -100.0, 0.0], "rpy_deg": [0.0, 0.0, 0.0]},
    "heights": {"approach": 60.0, "pick": 5.0, "carry": 30.0},
    "speeds": {"linear_mm_s": 100, "accel_mm_s2": 500, "joint_rad_s": 0.5,
               "joint_accel_rad_s2": 0.8},
    "gripper": {"type": "robotiq-socket", "host": "127.0.0.1", "port": 63352},
    "tcp": {"xyz_mm": [0.0, 0.0, 150.0], "rpy_deg": [0.0, 0.0, 0.0]},
    "payload_kg": 0.9,
    "workspace_mm": {"min": [-500.0, -500.0, -10.0], "max": [500.0, 500.0, 400.0]},
}

ACTIONS = [
    Action(0, EditKind.REPLACE, 1, 2, 1.0, 3, 4, (20.0, 30.0), (150.0, 180.0)),
    Action(1, EditKind.INSERT, 2, 3, 1.0, None, 5, (100.0, 100.0), (10.0, 190.0),
           fixed_before=1, fixed_before_mm=(5.0, 5.0)),
]

POSE_RE = re.compile(r"p\[([^\]]*)\]")


def robot(**changes: Any) -> dict[str, Any]:
    """Return a deep copy of the robot dict with top-level fields replaced."""
    d = copy.deepcopy(ROBOT)
    d.update(changes)
    return d


def config(**changes: Any) -> RobotConfig:
    cfg, _ = robot_from_dict(robot(**changes))
    return cfg


def script_of(cfg: RobotConfig, actions: list[Action] = ACTIONS) -> Script:
    out = generate_script(actions, cfg)
    assert isinstance(out, Script), out
    problems = check_script(out.text, CAPS)
    assert problems == [], problems
    return out


def motion_poses(text: str) -> list[list[float]]:
    """Return the poses of every movel/movej in order, as lists of six floats (m, rad)."""
    out = []
    for line in text.splitlines():
        if line.strip().startswith(("movel(", "movej(")):
            m = POSE_RE.search(line)
            assert m is not None
            out.append([float(v) for v in m.group(1).split(",")])
    return out


# --- generation ------------------------------------------------------------------------------


def test_script_moves_through_the_targets_in_metres() -> None:
    cfg = config()
    s = script_of(cfg)
    poses = motion_poses(s.text)
    assert len(poses) == len(s.targets) == 6 * len(ACTIONS)
    for pose, t in zip(poses, s.targets, strict=True):
        np.testing.assert_allclose(np.array(pose[:3]) * 1000.0, t.base_mm, atol=1e-3)
        np.testing.assert_allclose(pose[3:], [math.pi, 0.0, 0.0], atol=1e-6)
    # board (x, y) + board_pose offset; heights above the surface (board at z = 0)
    first = s.targets[1]
    assert first.name is TargetName.PICK
    np.testing.assert_allclose(first.base_mm, (20.0 + 150.0, 30.0 - 100.0, 5.0))
    lines = [ln.strip() for ln in s.text.splitlines()]
    assert lines[0] == "def cable_routing():"
    assert lines[-1] == "end"
    assert [ln.split("(")[0] for ln in lines if ln.startswith("move")][:2] == ["movej", "movel"]
    assert any(ln.startswith("set_tcp(p[0.000000, 0.000000, 0.150000") for ln in lines)
    assert any(ln.startswith("set_target_payload(0.900000") for ln in lines)
    # grasp between descending to the pick and lifting, release before the retreat
    i_pick = lines.index(next(ln for ln in lines if "0.005000" in ln))
    assert lines[i_pick + 1] == 'socket_send_line("SET POS 255", "gripper")'


def test_a_planner_move_is_carried_through_its_way_points_without_its_holds() -> None:
    cfg = config()
    vias = ((60.0, 60.0), (90.0, 120.0), (120.0, 150.0))
    move = Move((20.0, 30.0), (150.0, 180.0), ((5.0, 5.0),), "lay", via_mm=vias)
    s = script_of(cfg, [move])
    assert [t.name.value for t in s.targets] == [
        "approach", "pick", "lift", "via", "via", "via", "carry", "place", "retreat"]
    poses = motion_poses(s.text)
    assert len(poses) == len(s.targets)
    carry = [t.board_mm for t in s.targets if t.name in (TargetName.VIA, TargetName.CARRY)]
    assert [c[:2] for c in carry] == [*vias, (150.0, 180.0)]
    assert len({c[2] for c in carry}) == 1  # all at the carry height
    assert 'textmsg("cable routing: lay, action ", 0)' in s.text
    # a way point out of the workspace is refused, naming it
    far = generate_script([dataclasses.replace(move, via_mm=((60.0, 60.0), (900.0, 0.0)))],
                          cfg)
    assert isinstance(far, Rejection)
    assert far.target.startswith(("via", "move lift->via", "move via->via"))
    # a label that is not one of the planner's words never reaches the program
    odd = generate_script([dataclasses.replace(move, label='x"); halt(); textmsg("')], cfg)
    assert isinstance(odd, Script)
    assert "halt()" not in odd.text
    assert "x\"" not in odd.text
    assert 'textmsg("cable routing: move, action ", 0)' in odd.text


def test_board_rotation_and_tilt_map_points_into_the_base_frame() -> None:
    cfg = config(board_pose={"xyz_mm": [250.0, 0.0, 20.0], "rpy_deg": [0.0, 0.0, 90.0]})
    s = script_of(cfg, ACTIONS[:1])
    pick = next(t for t in s.targets if t.name is TargetName.PICK)
    # yaw 90: board x -> base y, board y -> base -x
    np.testing.assert_allclose(pick.base_mm, (250.0 - 30.0, 20.0, 25.0), atol=1e-9)


@pytest.mark.parametrize(("gripper", "close_lines"), [
    ({"type": "io", "close_output": 2, "close_high": False},
     ["set_standard_digital_out(2, False)"]),
    ({"type": "io", "close_output": 0, "open_output": 1},
     ["set_standard_digital_out(1, False)", "set_standard_digital_out(0, True)"]),
])
def test_io_gripper(gripper: dict[str, Any], close_lines: list[str]) -> None:
    s = script_of(config(gripper=gripper))
    lines = [ln.strip() for ln in s.text.splitlines()]
    assert "socket_open" not in s.text
    i = next(k for k, ln in enumerate(lines) if "0.005000" in ln)  # first descend to pick
    assert lines[i + 1:i + 1 + len(close_lines)] == close_lines


def test_only_fixed_text_and_numbers_reach_the_script(tmp_path: Path) -> None:
    d = robot()
    path = tmp_path / "robot.json"
    path.write_text(json.dumps(d), "utf-8")
    cfg, _ = load_robot(path)
    s = script_of(cfg)
    strings = set(re.findall(r'"[^"]*"', s.text))
    allowed = {'"127.0.0.1"', '"gripper"', '"SET ACT 1"', '"SET GTO 1"', '"SET SPE 255"',
               '"SET FOR 100"', '"SET POS 255"', '"SET POS 0"', '"cable routing: done"',
               '"cable routing: cannot open the gripper socket"',
               '"cable routing: replace, action "', '"cable routing: insert, action "'}
    assert strings <= allowed


@pytest.mark.parametrize(("field", "value"), [
    ("name", 'x")\nsocket_open("10.0.0.1", 1, "a'),
    ("gripper", {"type": "robotiq-socket", "host": '127.0.0.1", 1, "x"):\n  halt\nend\n'}),
    ("gripper", {"type": "robotiq-socket", "host": "gripper.local"}),
    ("gripper", {"type": "io", "close_output": 0, "label": "ignored?"}),
])
def test_strings_from_the_robot_file_are_refused(field: str, value: Any) -> None:
    with pytest.raises(RobotFileError, match=re.escape(f"robot.{field}")):
        robot_from_dict(robot(**{field: value}))


# --- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(("changes", "path"), [
    ({"model": "ur10"}, "robot.model"),
    ({"board_pose": {"xyz_mm": [1, 2], "rpy_deg": [0, 0, 0]}}, "robot.board_pose.xyz_mm"),
    ({"board_pose": {"xyz_mm": [1, 2, math.nan], "rpy_deg": [0, 0, 0]}},
     r"robot.board_pose.xyz_mm\[2\]"),
    ({"heights": {"approach": 60, "pick": -5, "carry": 30}}, "robot.heights.pick"),
    ({"heights": {"approach": 2, "pick": 5, "carry": 30}}, "robot.heights.approach"),
    ({"speeds": {"linear_mm_s": 0}}, "robot.speeds.linear_mm_s"),
    ({"speeds": {"joint_rad_s": True}}, "robot.speeds.joint_rad_s"),
    ({"gripper": {"type": "io", "close_output": 9}}, "robot.gripper.close_output"),
    ({"gripper": {"type": "vacuum"}}, "robot.gripper.type"),
    ({"gripper": {"type": "robotiq-socket", "port": 70000}}, "robot.gripper.port"),
    ({"payload_kg": 4.0}, "robot.payload_kg"),
    ({"workspace_mm": {"min": [0, 0, 0], "max": [100, -1, 100]}}, "robot.workspace_mm"),
    ({"tcp": {"xyz_mm": [0, 0, 900], "rpy_deg": [0, 0, 0]}}, r"robot.tcp.xyz_mm\[2\]"),
])
def test_bad_fields_are_named_by_json_path(changes: dict[str, Any], path: str) -> None:
    with pytest.raises(RobotFileError, match=path):
        robot_from_dict(robot(**changes))


def test_missing_field_and_bad_json(tmp_path: Path) -> None:
    d = robot()
    del d["workspace_mm"]
    with pytest.raises(RobotFileError, match="missing field 'workspace_mm'"):
        robot_from_dict(d)
    bad = tmp_path / "robot.json"
    bad.write_text("{not json", "utf-8")
    with pytest.raises(ScriptError, match="bad JSON"):
        load_robot(bad)


def test_speeds_are_capped_with_warnings() -> None:
    cfg, warnings = robot_from_dict(robot(speeds={
        "linear_mm_s": 2000, "accel_mm_s2": 9000, "joint_rad_s": 3.0,
        "joint_accel_rad_s2": 1.0}))
    assert cfg.speeds == Speeds(SPEED_CAPS.linear_mm_s, SPEED_CAPS.accel_mm_s2,
                                SPEED_CAPS.joint_rad_s, 1.0)
    assert len(warnings) == 3
    assert any("linear_mm_s" in w and "2000" in w for w in warnings)
    script_of(cfg)  # the checker verifies every a= and v= against the caps


def test_uncapped_speeds_are_rejected_before_writing() -> None:
    cfg = dataclasses.replace(config(), speeds=Speeds(900.0, 500.0, 0.5, 0.8))
    out = generate_script(ACTIONS, cfg)
    assert isinstance(out, Rejection)
    assert "linear_mm_s" in out.reason


# --- target checks ---------------------------------------------------------------------------


def test_board_two_metres_away_is_unreachable() -> None:
    cfg = config(board_pose={"xyz_mm": [2000.0, 0.0, 0.0], "rpy_deg": [0.0, 0.0, 0.0]},
                 workspace_mm={"min": [-2500, -2500, -100], "max": [2500, 2500, 500]})
    out = generate_script(ACTIONS, cfg)
    assert isinstance(out, Rejection)
    assert out.failure.reason is FailureReason.UNREACHABLE
    assert out.step == 0
    assert out.target == "approach"
    assert "inverse-kinematics" in out.reason
    assert "action 0 approach at (2020.0, 30.0, 60.0) mm" in out.failure.detail


@pytest.mark.parametrize(("model", "reach_mm"), [("ur3", 500.0), ("ur3e", 500.0),
                                                 ("ur5e", 850.0)])
def test_reach_is_checked_in_metres(model: str, reach_mm: float) -> None:
    cfg = config(model=model, payload_kg=0.5,
                 workspace_mm={"min": [-1500, -1500, -100], "max": [1500, 1500, 500]})
    assert has_ik(cfg, np.array([300.0, 0.0, 30.0]))
    assert has_ik(cfg, np.array([0.0, -0.8 * reach_mm, 30.0]))
    assert not has_ik(cfg, np.array([0.0, -1.3 * reach_mm, 30.0]))
    assert not has_ik(cfg, np.array([0.3, 0.0, 30.0]))  # 0.3 mm: on the base axis


def test_target_below_the_board_is_rejected() -> None:
    cfg = dataclasses.replace(config(), heights=Heights(60.0, -5.0, 30.0))
    out = generate_script(ACTIONS, cfg)
    assert isinstance(out, Rejection)
    assert out.target == "pick"
    assert "above the board surface" in out.reason


def test_target_outside_the_workspace_is_rejected() -> None:
    cfg = config(workspace_mm={"min": [0, -500, -10], "max": [280, 500, 400]})
    out = generate_script(ACTIONS, cfg)  # the first place point is at base x = 300 mm
    assert isinstance(out, Rejection)
    assert out.step == 0
    assert out.target == "carry"
    assert "workspace" in out.reason


def test_a_straight_move_through_the_unreachable_core_is_rejected() -> None:
    cfg = config(board_pose={"xyz_mm": [-300.0, -50.0, 0.0], "rpy_deg": [0.0, 0.0, 0.0]})
    across = [Action(0, EditKind.REPLACE, 1, 1, 1.0, 1, 2, (10.0, 50.0), (590.0, 50.0))]
    out = generate_script(across, cfg)
    assert isinstance(out, Rejection)
    assert out.target == "move lift->carry"
    assert out.base_mm is not None
    assert abs(out.base_mm[0]) < 150.0


def test_non_finite_action_point_is_rejected() -> None:
    bad = [dataclasses.replace(ACTIONS[0], place_mm=(math.nan, 10.0))]
    out = generate_script(bad, config())
    assert isinstance(out, Rejection)
    assert "finite" in out.reason


def test_bad_program_name_is_a_script_error() -> None:
    with pytest.raises(ScriptError, match="program name"):
        generate_script(ACTIONS, config(), name='x(): halt\nend\n"')


# --- the checker itself ----------------------------------------------------------------------


def good_text() -> str:
    return script_of(config()).text


@pytest.mark.parametrize(("edit", "expected"), [
    (lambda t: t + "cable_routing()\n", "after the program's end"),
    (lambda t: t.rsplit("end", 1)[0], "unclosed blocks"),
    (lambda t: t.replace("sleep(", "system(", 1), "unknown function 'system'"),
    (lambda t: t.replace(", 3.141593, 0.000000, 0.000000]", ", 3.141593, 0.000000]", 1),
     "pose with 5 numbers"),
    (lambda t: t.replace("0.060000", "nan", 1), "pose element is not a number literal"),
    (lambda t: t.replace("sleep(1.000000)", "sleep(nan)", 1), "unknown identifier 'nan'"),
    (lambda t: t.replace("0.060000", "1e999", 1), "non-finite number"),
    (lambda t: t + "def other():\nend\n", "after the program's end"),
    (lambda t: t.replace("  halt\n", "  else:\n  halt\n").replace("if not", "while not"),
     "else outside an if block"),
    (lambda t: t.replace("v=0.100000", "v=2.000000", 1), "v=2.000000 not in"),
    (lambda t: t.replace('"gripper")', '"grip\'per")', 1), "unexpected character"),
    (lambda t: t.replace('"SET ACT 1"', '"SET ACT 1\\n"', 1), "unexpected character"),
    (lambda t: t.replace("movel(", "movel((", 1), "unbalanced brackets"),
])
def test_checker_catches_a_broken_script(edit: Any, expected: str) -> None:
    broken = edit(good_text())
    problems = check_script(broken, CAPS)
    assert any(expected in p for p in problems), problems


def test_checker_needs_exactly_one_def() -> None:
    assert any("exactly one def" in p for p in check_script("textmsg(1)\n"))
