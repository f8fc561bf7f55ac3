"""Batch speed and memory: frames per second with 1 and 2 workers, peak memory by bag size.

Speed: ``--frames`` photo-like 1280x720 scenes of the built-in board (data.synth, fixed
seed) run through ``batch run`` with 1 and then 2 workers, wall time including start-up.
Memory: ROS2 (mcap) bags of ``--bag-frames`` CompressedImage frames (12 scenes, each held for
100 frames, as a camera that moves now and then) each run through
``batch run --workers 1`` in a child process; its peak resident set size is read from
``wait4``. Target: the 10,000-frame bag peaks less than 50 MB above the 1,000-frame one.
Prints JSON.

    python bench/batch.py [--frames 200] [--bag-frames 1000,10000] [--bag-size 640x360]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

# Run as a script, this file's folder comes first on sys.path and its name would shadow the
# batch package.
sys.path[:] = [p for p in sys.path if os.path.abspath(p) != os.path.dirname(__file__)]

from batch.run import RunOptions, run
from data.board import load_board
from data.synth import render_scene

ROOT = Path(__file__).resolve().parent.parent
GOAL = ROOT / "data" / "samples" / "goal.json"


def _fps(folder: Path, out: Path, workers: int) -> dict[str, float]:
    t = time.perf_counter()
    summary = run(RunOptions(inputs=(str(folder),), goal_file=str(GOAL), out_dir=str(out),
                             workers=workers))
    wall = time.perf_counter() - t
    return {"frames": summary.frames, "ok": summary.ok, "wall_s": round(wall, 3),
            "fps": round(summary.frames / wall, 3)}


def _write_bag(path: Path, n: int, size: tuple[int, int], seed: int) -> None:
    import cv2
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    msg_t = ts.types["sensor_msgs/msg/CompressedImage"]
    header_t = ts.types["std_msgs/msg/Header"]
    time_t = ts.types["builtin_interfaces/msg/Time"]
    board = load_board("nist-atb3")
    rng = np.random.default_rng(seed)
    jpegs = []
    for _ in range(12):
        img = render_scene(board, rng, size=size).image
        jpegs.append(np.frombuffer(cv2.imencode(".jpg", img)[1].tobytes(), np.uint8))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/camera/image/compressed", msg_t.__msgtype__,
                                     typestore=ts)
        for k in range(n):
            t_ns = 10**18 + k * 33_333_333
            stamp = time_t(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
            # A camera that moves now and then: the scene changes every 100 frames.
            msg = msg_t(header=header_t(stamp=stamp, frame_id="cam"), format="jpeg",
                        data=jpegs[(k // 100) % len(jpegs)])
            writer.write(conn, t_ns, ts.serialize_cdr(msg, msg_t.__msgtype__))


def _peak_rss_mb(bag: Path, out: Path) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "batch", "run", str(bag), "--goal", str(GOAL),
           "--out", str(out), "--workers", "1", "-q", "-q"]
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    return {"exit_status": os.waitstatus_to_exitcode(status),
            "peak_rss_mb": round(usage.ru_maxrss / 1024, 1), "wall_s": round(wall, 1)}


def main() -> None:
    """Run the benchmark and print JSON."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--bag-frames", default="1000,10000")
    ap.add_argument("--bag-size", default="640x360")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out: dict[str, Any] = {"cpu_count": os.cpu_count()}
    board = load_board("nist-atb3")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        if args.frames > 0:
            folder = d / "frames"
            folder.mkdir()
            rng = np.random.default_rng(args.seed)
            for k in range(args.frames):
                (folder / f"f{k:04d}.jpg").write_bytes(render_scene(board, rng).jpeg)
            one = _fps(folder, d / "out1", 1)
            two = _fps(folder, d / "out2", 2)
            out["speed"] = {"workers_1": one, "workers_2": two,
                            "ratio_2_vs_1": round(two["fps"] / one["fps"], 3),
                            "target_ratio": 1.7}
        if args.bag_frames:
            w, h = (int(v) for v in args.bag_size.split("x"))
            mem: dict[str, Any] = {}
            for n in (int(v) for v in args.bag_frames.split(",")):
                bag = d / f"bag{n}"
                _write_bag(bag, n, (w, h), args.seed)
                mem[str(n)] = _peak_rss_mb(bag, d / f"out_bag{n}")
            sizes = sorted(mem, key=int)
            if len(sizes) >= 2:
                mem["difference_mb"] = round(mem[sizes[-1]]["peak_rss_mb"]
                                             - mem[sizes[0]]["peak_rss_mb"], 1)
                mem["target_difference_mb"] = 50
            out["memory"] = mem
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
