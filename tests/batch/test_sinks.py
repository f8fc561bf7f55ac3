"""Sinks: atomic writes, declared table schemas, and the resume journal."""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from batch.sinks import (
    ACTIONS_SCHEMA,
    REPORT_SCHEMA,
    Manifest,
    action_row,
    read_csv_table,
    sequence_text,
    write_atomic,
    write_table,
)
from data.errors import InputError
from data.types import Action, BoardPose, EditKind

ACTION = Action(0, EditKind.REPLACE, 3, 4, 1.0, 7, 9, (10.0, 20.0), (30.5, 40.25),
                fixed_before=2, fixed_before_mm=(1.0, 2.0))


def report(source: str, frame: int, **kw: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"source": source, "frame": frame, "status": "ok",
                           "timestamp_ns": 1_700_000_000_000_000_000 + frame}
    row.update(kw)
    return row


def test_write_atomic_replaces_whole_files_with_mode_0644(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "out.txt"
    write_atomic(target, "first")
    write_atomic(target, b"second")
    assert target.read_bytes() == b"second"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.txt"]  # no temp left


def test_write_atomic_leaves_the_old_file_when_writing_fails(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    write_atomic(target, "old")
    with pytest.raises(TypeError):
        write_atomic(target, 12345)  # type: ignore[arg-type]
    assert target.read_text("utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


@pytest.mark.parametrize("rows", [
    [],
    [report("a.png", 0)],  # every nullable column null
    [report("a.png", 0, cost=2.0, n_actions=2, done=False, reversed=True,
            current_sequence="-1 3 5 -1", detect_ms=1.5, cable_length_mm=math.nan),
     report("b.png", 0, status="no_cable", error="no cable found")],
])
def test_tables_keep_the_declared_schema(tmp_path: Path, rows: list[dict[str, Any]]) -> None:
    write_table(rows, REPORT_SCHEMA, tmp_path / "r.csv", tmp_path / "r.parquet")
    back = pq.read_table(tmp_path / "r.parquet")
    assert back.schema.equals(REPORT_SCHEMA)
    assert back.num_rows == len(rows)
    csv = read_csv_table(tmp_path / "r.csv", REPORT_SCHEMA)
    # CSV carries no nullability: compare names and types
    assert [(f.name, f.type) for f in csv.schema] == [(f.name, f.type) for f in REPORT_SCHEMA]
    assert csv.to_pylist() == back.to_pylist()
    if rows and len(rows) > 1:
        assert back.column("cable_length_mm").to_pylist()[0] is None  # NaN -> null
        assert back.column("current_sequence").to_pylist() == ["-1 3 5 -1", None]
    # tables from different batches (one empty, one all-null) combine
    other = pq.read_table(tmp_path / "r.parquet")
    assert pa.concat_tables([back, other]).schema.equals(REPORT_SCHEMA)


def test_table_rejects_unknown_columns_and_missing_required(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown columns"):
        write_table([report("a", 0, colour="red")], REPORT_SCHEMA)
    with pytest.raises((pa.ArrowInvalid, pa.ArrowTypeError, ValueError)):
        write_table([{"source": "a", "frame": 0}], REPORT_SCHEMA, tmp_path / "x.csv")
    assert not (tmp_path / "x.csv").exists()


def test_action_rows_and_texts() -> None:
    H = np.array([[2.0, 0.0, 5.0], [0.0, -2.0, 100.0], [0.0, 0.0, 1.0]])
    pose = BoardPose(np.zeros((4, 2)), H)
    row = action_row("a.png", 3, ACTION, pose)
    t = write_table([row, action_row("a.png", 3, ACTION, None)], ACTIONS_SCHEMA)
    assert t.schema.equals(ACTIONS_SCHEMA)
    got = t.to_pylist()[0]
    assert (got["pick_x_px"], got["pick_y_px"]) == (25.0, 60.0)
    assert (got["place_x_px"], got["place_y_px"]) == (66.0, 19.5)
    assert (got["fixed_before_x_mm"], got["fixed_after_x_mm"]) == (1.0, None)
    assert t.to_pylist()[1]["pick_x_px"] is None
    assert sequence_text((-1, 3, 5, -1)) == "-1 3 5 -1"


def test_manifest_resumes_skipping_done_frames(tmp_path: Path) -> None:
    acts = [action_row("a.bag", 1, ACTION, None)]
    with Manifest(tmp_path) as m:
        m.append(report("a.bag", 0))
        m.append(report("a.bag", 1, cost=np.float64(1.0), n_actions=np.int64(1)), acts)
    with Manifest(tmp_path) as m:
        assert m.done() == {("a.bag", 0), ("a.bag", 1)}
        assert ("a.bag", 1) in m
        assert ("a.bag", 2) not in m
        m.append(report("a.bag", 2))
        report_t, n_actions = m.write_tables(tmp_path)
    assert report_t.column("frame").to_pylist() == [0, 1, 2]
    assert report_t.column("n_actions").to_pylist() == [None, 1, None]
    assert n_actions == 1
    actions_t = pq.read_table(tmp_path / "actions.parquet")
    assert actions_t.schema.equals(ACTIONS_SCHEMA)
    assert actions_t.column("frame").to_pylist() == [1]
    assert pq.read_table(tmp_path / "report.parquet").schema.equals(REPORT_SCHEMA)
    assert stat.S_IMODE((tmp_path / "manifest.jsonl").stat().st_mode) == 0o644


def test_manifest_ignores_a_torn_last_line_and_appends_cleanly(tmp_path: Path) -> None:
    with Manifest(tmp_path) as m:
        m.append(report("a.png", 0))
        m.append(report("b.png", 0))
    journal = tmp_path / "manifest.jsonl"
    whole = journal.read_bytes()
    line = json.dumps({"source": "c.png", "frame": 0, "report": report("c.png", 0),
                       "actions": []}).encode()
    journal.write_bytes(whole + line[: len(line) // 2])  # killed while writing c.png
    with Manifest(tmp_path) as m:
        assert m.torn_lines == 1
        assert m.done() == {("a.png", 0), ("b.png", 0)}
        m.append(report("c.png", 0))
    with Manifest(tmp_path) as m:
        assert m.torn_lines == 0
        assert [r["source"] for r in m.report_rows()] == ["a.png", "b.png", "c.png"]
    assert journal.read_bytes().startswith(whole)
    assert journal.read_bytes().count(b"\n") == 3


def test_manifest_collapses_duplicates_keeping_the_last(tmp_path: Path) -> None:
    with Manifest(tmp_path) as m:
        m.append(report("b.png", 0, status="no_cable"))
        m.append(report("a.png", 0))
        m.append(report("b.png", 0, status="ok", cost=3.0))  # the frame was redone
    with Manifest(tmp_path) as m:
        rows = m.report_rows()
        assert len(m) == 2
    assert [(r["source"], r["status"], r.get("cost")) for r in rows] == [
        ("a.png", "ok", None), ("b.png", "ok", 3.0)]


def test_manifest_refuses_a_corrupt_middle_line(tmp_path: Path) -> None:
    with Manifest(tmp_path) as m:
        m.append(report("a.png", 0))
    journal = tmp_path / "manifest.jsonl"
    journal.write_bytes(b"{garbage\n" + journal.read_bytes())
    with pytest.raises(InputError, match="bad journal line at byte 0"):
        Manifest(tmp_path)


def test_manifest_survives_sigkill_of_a_writer(tmp_path: Path) -> None:
    """A child appends frames forever; SIGKILL it and reopen: every line read is whole."""
    import signal
    import subprocess
    import sys
    import time

    code = (
        "import sys\nfrom batch.sinks import Manifest\n"
        "m = Manifest(sys.argv[1])\nk = 0\n"
        "while True:\n"
        "    m.append({'source': 's', 'frame': k, 'status': 'ok', 'error': 'x' * 5000})\n"
        "    k += 1\n"
        "    if k == 20: print('go', flush=True)\n")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], env=env,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "go"
        time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
    with Manifest(tmp_path) as m:
        frames = sorted(f for _, f in m.done())
    assert len(frames) >= 20
    assert frames == list(range(len(frames)))
