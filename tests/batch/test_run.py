"""``batch run`` end to end on rendered photos and a real ROS2 bag."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from batch.cli import main
from data.board import load_board
from data.synth import render_scene

BOARD = load_board("nist-atb3")
GOAL_PATH = [[-30, 200], [100, 200], [200, 180], [300, 220], [410, 200]]


def _scenes(folder: Path, n: int, seed: int = 3) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        scene = render_scene(BOARD, rng, size=(960, 540), difficulty=0.0, tunnels=0,
                             color="red")
        p = folder / f"scene_{k:02d}.jpg"
        p.write_bytes(scene.jpeg)
        out.append(p)
    return out


def _goal(tmp_path: Path, **extra: object) -> Path:
    p = tmp_path / "goal.json"
    p.write_text(json.dumps({"board": "nist-atb3", "goal": {"path_mm": GOAL_PATH},
                             "cable": {"color": "auto"}, **extra}))
    return p


@pytest.fixture(scope="module")
def images(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("imgs") / "images"
    _scenes(folder, 3)
    (folder / "notes.txt").write_text("not an image")
    (folder / "empty.png").write_bytes(b"")
    good = (folder / "scene_00.jpg").read_bytes()
    (folder / "sub").mkdir()
    (folder / "sub" / "truncated.jpg").write_bytes(good[: len(good) // 3])
    (folder / "broken.bag").write_bytes(b"")
    (folder / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    return folder


def _report(out: Path) -> list[dict[str, object]]:
    rows: list[dict[str, object]] = pq.read_table(out / "report.parquet").to_pylist()
    return rows


def test_run_writes_a_row_per_frame_and_the_outputs(images: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    status = main(["run", str(images), "--goal", str(_goal(tmp_path)), "--out", str(out),
                   "--workers", "1", "--overlays"])
    rows = _report(out)
    by_name = {Path(str(r["source"])).name: r for r in rows}
    assert set(by_name) == {"scene_00.jpg", "scene_01.jpg", "scene_02.jpg", "notes.txt",
                            "empty.png", "truncated.jpg", "broken.bag", "junk.mcap"}
    assert status == 3  # the bad files failed
    for bad in ("notes.txt", "empty.png", "truncated.jpg", "broken.bag", "junk.mcap"):
        assert by_name[bad]["status"] == "decode_error"
        assert by_name[bad]["error"]
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) >= 2
    for r in ok:
        stem = Path(str(r["source"])).stem
        assert (out / "actions" / f"{stem}.csv").is_file()
        actions = pq.read_table(out / "actions" / f"{stem}.parquet")
        assert actions.num_rows == r["n_actions"]
        assert (out / "overlays" / f"{stem}.png").is_file()
        assert isinstance(r["current_sequence"], str)
        assert r["goal_sequence"]
        assert (r["cost"] == 0) == bool(r["done"])
    info = json.loads((out / "run.json").read_text())
    assert info["counts"]["frames"] == 8
    assert "numpy" in info["versions"]
    assert "decode_error" in (out / "run.log").read_text()
    # The schema does not depend on the data.
    assert pq.read_schema(out / "report.parquet").field("cost").type == "double"


def test_rerun_skips_done_frames_and_force_redoes_them(images: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    goal = str(_goal(tmp_path))
    main(["run", str(images), "--goal", goal, "--out", str(out), "--workers", "1"])
    first = _report(out)
    main(["run", str(images), "--goal", goal, "--out", str(out), "--workers", "1"])
    info = json.loads((out / "run.json").read_text())
    assert info["counts"]["skipped_already_done"] == 8
    strip = [{k: v for k, v in r.items() if not k.endswith("_ms")} for r in first]
    assert [{k: v for k, v in r.items() if not k.endswith("_ms")} for r in _report(out)] == strip
    main(["run", str(images), "--goal", goal, "--out", str(out), "--workers", "1", "--force"])
    info = json.loads((out / "run.json").read_text())
    assert info["counts"]["skipped_already_done"] == 0
    assert len(_report(out)) == 8


def test_two_workers_give_the_same_report(images: Path, tmp_path: Path) -> None:
    goal = str(_goal(tmp_path))
    main(["run", str(images), "--goal", goal, "--out", str(tmp_path / "a"), "--workers", "1"])
    main(["run", str(images), "--goal", goal, "--out", str(tmp_path / "b"), "--workers", "2"])

    def strip(rows: list[dict[str, object]]) -> list[dict[str, object]]:
        return [{k: v for k, v in r.items() if not k.endswith("_ms")} for r in rows]

    assert strip(_report(tmp_path / "a")) == strip(_report(tmp_path / "b"))


def test_bad_goal_exits_2_before_any_frame(images: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    goal = tmp_path / "goal.json"
    goal.write_text(json.dumps({"board": "nist-atb3", "goal": {"path_mm": [[0, 0]]}}))
    out = tmp_path / "out"
    assert main(["run", str(images), "--goal", str(goal), "--out", str(out)]) == 2
    assert "$.goal.path_mm" in capsys.readouterr().err
    assert not (out / "report.csv").exists()


def test_missing_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(tmp_path / "nope"), "--goal", str(_goal(tmp_path)),
                 "--out", str(tmp_path / "out")]) == 2
    assert "nope" in capsys.readouterr().err


def test_sigkill_mid_run_then_rerun_gives_a_complete_report(tmp_path: Path) -> None:
    folder = tmp_path / "many"
    paths = _scenes(folder, 10, seed=11)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "batch", "run", str(folder), "--goal", str(_goal(tmp_path)),
           "--out", str(out), "--workers", "1", "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    manifest = out / "manifest.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if manifest.exists() and manifest.read_bytes().count(b"\n") >= 1:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "report.csv").exists()
    done_before = manifest.read_bytes().count(b"\n")
    assert 1 <= done_before < len(paths)
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert rerun.returncode in (0, 3), rerun.stderr
    rows = _report(out)
    keys = [(r["source"], r["frame"]) for r in rows]
    assert len(keys) == len(set(keys)) == len(paths)
    info = json.loads((out / "run.json").read_text())
    assert info["counts"]["skipped_already_done"] == done_before
    leftovers = [p for p in out.rglob("*") if p.name.startswith(".") or p.suffix == ".tmp"]
    assert not leftovers


def _write_bag(path: Path, images: list[np.ndarray]) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    img_t = ts.types["sensor_msgs/msg/Image"]
    header_t = ts.types["std_msgs/msg/Header"]
    time_t = ts.types["builtin_interfaces/msg/Time"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/camera/image", img_t.__msgtype__, typestore=ts)
        for k, img in enumerate(images):
            t_ns = 1_000_000_000 + k * 100_000_000
            h, w = img.shape[:2]
            msg = img_t(header=header_t(stamp=time_t(sec=t_ns // 10**9, nanosec=t_ns % 10**9),
                                        frame_id="cam"),
                        height=h, width=w, encoding="bgr8", is_bigendian=0, step=w * 3,
                        data=np.ascontiguousarray(img).reshape(-1))
            writer.write(conn, t_ns, ts.serialize_cdr(msg, img_t.__msgtype__))


def test_ros2_bag_frames_stream_into_the_report(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    imgs = [render_scene(BOARD, rng, size=(960, 540), difficulty=0.0, tunnels=0,
                         color="blue").image for _ in range(3)]
    bag = tmp_path / "bag"
    _write_bag(bag, imgs)
    out = tmp_path / "out"
    main(["run", str(bag), "--goal", str(_goal(tmp_path)), "--out", str(out),
          "--workers", "1"])
    rows = _report(out)
    assert [r["frame"] for r in rows] == [0, 1, 2]
    assert [r["timestamp_ns"] for r in rows] == [1_000_000_000, 1_100_000_000, 1_200_000_000]
    names = sorted(p.name for p in (out / "actions").glob("*.csv"))
    assert all(n.startswith("bag_") for n in names)
    assert sum(r["status"] == "ok" for r in rows) >= 2


def test_dask_local_cluster_gives_the_same_report(images: Path, tmp_path: Path) -> None:
    goal = str(_goal(tmp_path))
    main(["run", str(images), "--goal", goal, "--out", str(tmp_path / "a"), "--workers", "1"])
    status = main(["run", str(images), "--goal", goal, "--out", str(tmp_path / "d"),
                   "--workers", "2", "--executor", "dask"])
    assert status == 3  # the same bad files fail

    def strip(rows: list[dict[str, object]]) -> list[dict[str, object]]:
        return [{k: v for k, v in r.items() if not k.endswith("_ms")} for r in rows]

    assert strip(_report(tmp_path / "a")) == strip(_report(tmp_path / "d"))
    info = json.loads((tmp_path / "d" / "run.json").read_text())
    assert info["configuration"]["executor"] == "dask"


def _robot(tmp_path: Path, board_xyz_mm: list[float]) -> str:
    robot = json.loads((Path(__file__).parents[2] / "data" / "samples" / "robot.json")
                       .read_text())
    robot["board_pose"]["xyz_mm"] = board_xyz_mm
    (tmp_path / "robot.json").write_text(json.dumps(robot))
    return "robot.json"


def test_robot_scripts_are_written_checked_or_refused(images: Path, tmp_path: Path) -> None:
    from tests.batch.script_checker import check_script

    goal = _goal(tmp_path, robot=_robot(tmp_path, [-190.0, 130.0, 0.0]))
    out = tmp_path / "out"
    main(["run", str(images), "--goal", str(goal), "--out", str(out), "--workers", "1"])
    rows = _report(out)
    planned = [r for r in rows if r["status"] in ("ok", "unreachable") and r["n_actions"]]
    assert planned
    for r in planned:
        script = out / "urscript" / f"{r['name']}.script"
        assert script.is_file() == (r["status"] == "ok")
        if r["status"] == "ok":
            caps = {"movel": (1.2, 0.25), "movej": (1.4, 1.05)}
            assert check_script(script.read_text(), caps) == []

    far = tmp_path / "far"
    far.mkdir()
    goal = _goal(far, robot=_robot(far, [2000.0, 2000.0, 0.0]))
    out = tmp_path / "out_far"
    assert main(["run", str(images), "--goal", str(goal), "--out", str(out),
                 "--workers", "1"]) == 3
    rows = _report(out)
    assert {r["status"] for r in rows if r["n_actions"]} == {"unreachable"}
    assert all("reach" in str(r["error"]) or "workspace" in str(r["error"])
               for r in rows if r["status"] == "unreachable")
    assert not (out / "urscript").exists() or not any((out / "urscript").iterdir())


def test_lookahead_planner_writes_its_one_checked_move_per_frame(images: Path,
                                                                 tmp_path: Path) -> None:
    from tests.batch.script_checker import check_script

    goal = _goal(tmp_path, robot=_robot(tmp_path, [-190.0, 130.0, 0.0]))
    out = tmp_path / "out"
    main(["run", str(images), "--goal", str(goal), "--out", str(out), "--workers", "1",
          "--planner", "lookahead"])
    rows = [r for r in _report(out) if r["status"] == "ok"]
    assert len(rows) == 2  # two of the three scenes are found (as in the paper run)
    actions = pq.read_table(out / "actions.parquet").to_pylist()
    for r in rows:
        assert r["planner"] == "lookahead"
        assert not r["done"]
        assert r["n_actions"] == 1
        assert r["predicted_cost"] is not None
        assert r["predicted_cost"] >= 0
        (a,) = [a for a in actions if a["source"] == r["source"]]
        assert a["kind"] in ("paper", "free", "end", "stretch", "match", "thread", "lay",
                             "lay-start", "finish")
        assert str(r["next_action"]).startswith(f"{a['kind']}: pick")
        assert a["fixed_before_x_mm"] is None
        assert a["fixed_after_x_mm"] is None
        vias = [tuple(map(float, p.split(","))) for p in (a["via_mm"] or "").split(";") if p]
        text = (out / "urscript" / f"{r['name']}.script").read_text()
        caps = {"movel": (1.2, 0.25), "movej": (1.4, 1.05)}
        assert check_script(text, caps) == []
        moves = [ln for ln in text.splitlines() if ln.strip().startswith(("movel", "movej"))]
        assert len(moves) == 6 + len(vias)
    assert any(a["via_mm"] for a in actions)  # a lay or thread, carried along the goal
    run_json = json.loads((out / "run.json").read_text())
    assert run_json["configuration"]["planner"] == "lookahead"


def test_lookahead_planner_needs_the_goal_path(images: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    goal = tmp_path / "goal.json"
    goal.write_text(json.dumps({"board": "nist-atb3", "goal": {"sequence": [-1, 14, -1]}}))
    out = tmp_path / "out"
    assert main(["run", str(images), "--goal", str(goal), "--out", str(out),
                 "--planner", "lookahead"]) == 2
    assert "$.goal" in capsys.readouterr().err
    assert not (out / "report.csv").exists()


def test_fail_fast_stops_at_the_first_failed_frame(images: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["run", str(images), "--goal", str(_goal(tmp_path)), "--out", str(out),
                 "--workers", "1", "--fail-fast"]) == 3
    rows = _report(out)
    assert 1 <= len(rows) < 8  # the report holds what was done before the stop
    assert any(r["status"] != "ok" for r in rows)
    assert "fail-fast" in (out / "run.log").read_text()


def test_bag_with_two_image_topics_needs_topic(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    img_t = ts.types["sensor_msgs/msg/Image"]
    header_t = ts.types["std_msgs/msg/Header"]
    time_t = ts.types["builtin_interfaces/msg/Time"]
    img = render_scene(BOARD, np.random.default_rng(8), size=(640, 360), difficulty=0.0,
                       tunnels=0, color="red").image
    bag = tmp_path / "two"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        for topic in ("/left/image", "/right/image"):
            conn = writer.add_connection(topic, img_t.__msgtype__, typestore=ts)
            msg = img_t(header=header_t(stamp=time_t(sec=1, nanosec=0), frame_id="cam"),
                        height=360, width=640, encoding="bgr8", is_bigendian=0, step=640 * 3,
                        data=np.ascontiguousarray(img).reshape(-1))
            writer.write(conn, 1_000_000_000, ts.serialize_cdr(msg, img_t.__msgtype__))
    out = tmp_path / "out"
    assert main(["run", str(bag), "--goal", str(_goal(tmp_path)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "/left/image" in err
    assert "/right/image" in err
    assert main(["run", str(bag), "--goal", str(_goal(tmp_path)), "--out", str(out),
                 "--topic", "/right/image", "--workers", "1"]) in (0, 3)
    assert len(_report(out)) == 1


def test_goal_given_as_a_photo_is_traced_with_the_same_detection(images: Path,
                                                                 tmp_path: Path) -> None:
    scene = render_scene(BOARD, np.random.default_rng(22), size=(960, 540), difficulty=0.0,
                         tunnels=0, color="red")
    (tmp_path / "goal.jpg").write_bytes(scene.jpeg)
    goal = tmp_path / "goal.json"
    goal.write_text(json.dumps({"board": "nist-atb3", "goal": {"image": "goal.jpg"}}))
    out = tmp_path / "out"
    main(["run", str(images / "scene_00.jpg"), "--goal", str(goal), "--out", str(out),
          "--workers", "1"])
    (row,) = _report(out)
    assert row["status"] == "ok"
    assert isinstance(row["goal_sequence"], str)
    assert len(row["goal_sequence"].split()) >= 2
    # A photo without a cable cannot be a goal: refused before any frame, naming the field.
    (tmp_path / "goal.jpg").write_bytes((images / "notes.txt").read_bytes())
    assert main(["run", str(images), "--goal", str(goal), "--out", str(tmp_path / "o2")]) == 2
    assert not (tmp_path / "o2" / "report.csv").exists()
