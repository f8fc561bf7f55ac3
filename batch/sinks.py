"""Outputs: atomic file writes, the report and action tables, and the resume journal.

Tables are written with an explicit pyarrow schema, so a CSV or Parquet file has the same
column types whatever the data (zero rows, all-null columns). Every file is written to a
temporary file in the same directory, made 0644, fsynced and moved into place with
``os.replace``, so a reader sees the old file or the new one, never half of one.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from data.board import XY
from data.errors import InputError
from data.types import Action, BoardPose, Move, Sequence

#: One row of a table: column name -> value (None for null).
Row = dict[str, Any]

#: Mode of every file we write (``tempfile.mkstemp`` makes 0600 files).
FILE_MODE = 0o644


def write_atomic(path: str | Path, content: bytes | str) -> None:
    """Write ``content`` (text as UTF-8) to ``path`` atomically; make parent directories."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    data = content.encode("utf-8") if isinstance(content, str) else content
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fchmod(fh.fileno(), FILE_MODE)
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(target.parent)


def _fsync_dir(directory: Path) -> None:
    """Make a rename durable: fsync the directory (not possible everywhere)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# --- schemas ---------------------------------------------------------------------------------

_MS = [pa.field(n, pa.float64()) for n in ("detect_ms", "encode_ms", "plan_ms", "total_ms")]

#: One row per frame.
REPORT_SCHEMA = pa.schema([
    pa.field("source", pa.string(), nullable=False),
    pa.field("frame", pa.int64(), nullable=False),
    pa.field("name", pa.string()),  # the frame's per-frame files: actions/<name>.csv, ...
    pa.field("timestamp_ns", pa.int64()),
    pa.field("status", pa.string(), nullable=False),  # "ok" or a FailureReason value
    pa.field("error", pa.string()),
    pa.field("current_sequence", pa.string()),  # "-1 3 5 -1"
    pa.field("goal_sequence", pa.string()),
    pa.field("cost", pa.float64()),
    pa.field("n_actions", pa.int64()),
    pa.field("done", pa.bool_()),
    pa.field("next_action", pa.string()),
    pa.field("reversed", pa.bool_()),
    pa.field("planner", pa.string()),  # "paper" or "lookahead"
    pa.field("predicted_cost", pa.float64()),  # the lookahead's prediction after its move
    *_MS,
    pa.field("cable_length_mm", pa.float64()),
    pa.field("confidence", pa.float64()),
])

#: One row per planned action of a frame; mm in the board frame, px in the frame's image.
ACTIONS_SCHEMA = pa.schema([
    pa.field("source", pa.string(), nullable=False),
    pa.field("frame", pa.int64(), nullable=False),
    pa.field("step", pa.int64(), nullable=False),
    pa.field("kind", pa.string(), nullable=False),
    pa.field("i", pa.int64()),
    pa.field("j", pa.int64()),
    pa.field("region_from", pa.int64()),
    pa.field("region_to", pa.int64()),
    *(pa.field(f"{w}_{a}_{u}", pa.float64()) for u in ("mm", "px")
      for w in ("pick", "place") for a in ("x", "y")),
    pa.field("cost", pa.float64()),
    pa.field("fixed_before", pa.int64()),
    pa.field("fixed_after", pa.int64()),
    pa.field("fixed_before_x_mm", pa.float64()),
    pa.field("fixed_before_y_mm", pa.float64()),
    pa.field("fixed_after_x_mm", pa.float64()),
    pa.field("fixed_after_y_mm", pa.float64()),
    # the lookahead's move: its carry's way points "x,y;x,y" (mm) and predicted cost
    pa.field("via_mm", pa.string()),
    pa.field("predicted_cost", pa.float64()),
])


def sequence_text(seq: Sequence | None) -> str | None:
    """Return a sequence as the report writes it: ``"-1 3 5 -1"``."""
    return None if seq is None else " ".join(str(v) for v in seq)


def action_row(source: str, frame: int, action: Action, pose: BoardPose | None) -> Row:
    """Return an action's row of ``ACTIONS_SCHEMA``; pixel columns need the board ``pose``."""
    row: Row = {"source": source, "frame": frame, "step": action.step,
                "kind": action.kind.value, "i": action.i, "j": action.j,
                "region_from": action.region_from, "region_to": action.region_to,
                **_pick_place(action.pick_mm, action.place_mm, pose),
                "cost": action.cost, "fixed_before": action.fixed_before,
                "fixed_after": action.fixed_after}
    for name, pt in (("fixed_before", action.fixed_before_mm),
                     ("fixed_after", action.fixed_after_mm)):
        row[f"{name}_x_mm"] = None if pt is None else pt[0]
        row[f"{name}_y_mm"] = None if pt is None else pt[1]
    return row


def move_row(source: str, frame: int, step: int, move: Move, predicted_cost: float,
             pose: BoardPose | None) -> Row:
    """Return a planner move's row of ``ACTIONS_SCHEMA`` (its ``kind`` is the move's label)."""
    return {"source": source, "frame": frame, "step": step, "kind": move.label,
            **_pick_place(move.pick_mm, move.place_mm, pose),
            "via_mm": ";".join(f"{x:.2f},{y:.2f}" for x, y in move.via_mm) or None,
            "predicted_cost": predicted_cost}


def _pick_place(pick: XY, place: XY, pose: BoardPose | None) -> Row:
    """Return the pick and place columns, mm, and px when the board ``pose`` is known."""
    row: Row = {"pick_x_mm": pick[0], "pick_y_mm": pick[1],
                "place_x_mm": place[0], "place_y_mm": place[1]}
    if pose is not None:
        px = pose.mm_to_px(np.array([pick, place], dtype=np.float64))
        row.update(pick_x_px=float(px[0, 0]), pick_y_px=float(px[0, 1]),
                   place_x_px=float(px[1, 0]), place_y_px=float(px[1, 1]))
    return row


# --- tables ----------------------------------------------------------------------------------


def _clean(value: Any) -> Any:
    """Map NaN to null: a float column's missing value is null in both formats."""
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def to_table(rows: Iterable[Mapping[str, Any]], schema: pa.Schema) -> pa.Table:
    """Build a table with exactly ``schema``'s columns and types from row dicts.

    Missing keys are null, NaN is null. Raises ValueError for a key the schema does not have
    or a null in a required column (bugs), and pyarrow's errors for a value of the wrong
    type.
    """
    rows = list(rows)
    names = set(schema.names)
    required = [f.name for f in schema if not f.nullable]
    for n, r in enumerate(rows):
        extra = set(r) - names
        if extra:
            raise ValueError(f"row {n}: unknown columns {sorted(extra)!r}")
        missing = [c for c in required if _clean(r.get(c)) is None]
        if missing:
            raise ValueError(f"row {n}: no value for required columns {missing!r}")
    cols = {f.name: pa.array([_clean(r.get(f.name)) for r in rows], type=f.type)
            for f in schema}
    return pa.Table.from_pydict(cols, schema=schema)


def table_csv_bytes(table: pa.Table) -> bytes:
    """Return the table as CSV (header, then rows; null as an empty field)."""
    buf = io.BytesIO()
    pacsv.write_csv(table, buf)
    return buf.getvalue()


def table_parquet_bytes(table: pa.Table) -> bytes:
    """Return the table as Parquet bytes, keeping its schema."""
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def write_table(rows: Iterable[Mapping[str, Any]], schema: pa.Schema,
                csv_path: str | Path | None = None,
                parquet_path: str | Path | None = None) -> pa.Table:
    """Write rows as CSV and/or Parquet with ``schema``, each file atomically."""
    table = to_table(rows, schema)
    if csv_path is not None:
        write_atomic(csv_path, table_csv_bytes(table))
    if parquet_path is not None:
        write_atomic(parquet_path, table_parquet_bytes(table))
    return table


def read_csv_table(path: str | Path, schema: pa.Schema) -> pa.Table:
    """Read a CSV this module wrote back with ``schema``'s types."""
    opts = pacsv.ConvertOptions(column_types=schema, strings_can_be_null=True)
    out: pa.Table = pacsv.read_csv(str(path), convert_options=opts)
    return out


# --- resume journal --------------------------------------------------------------------------

Key = tuple[str, int]


class Manifest:
    """An append-only JSONL journal of completed frames under the output directory.

    Each line is ``{"source": .., "frame": .., "report": {report row}, "actions": [rows]}``,
    appended with flush + fsync once the frame's own files are written. Re-opened after a
    crash (even a SIGKILL mid-line) it reads back every whole line: a torn last line is
    dropped (and cut off the file before the next append), and a frame journaled twice keeps
    its last entry. Only each frame's key and the offset of its line are kept in memory; the
    rows are streamed from the file when the tables are written, so memory does not grow
    with the number of frames. Use as a context manager, or call :meth:`close`.
    """

    FILENAME = "manifest.jsonl"
    #: Rows per batch when tables are streamed out.
    BATCH_ROWS = 2048

    def __init__(self, out_dir: str | Path) -> None:
        self.path = Path(out_dir) / self.FILENAME
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._offsets: dict[Key, int] = {}
        self.torn_lines = 0
        good = self._load()
        self._fh = self.path.open("ab")
        if good < self._fh.tell():  # drop a torn tail so the next line starts clean
            self._fh.truncate(good)
            self._fh.seek(good)
        os.chmod(self.path, FILE_MODE)

    def _load(self) -> int:
        """Index the journal; return the byte offset after the last whole line."""
        if not self.path.exists():
            return 0
        size = self.path.stat().st_size
        good = 0
        with self.path.open("rb") as fh:
            for line in fh:
                if not line.endswith(b"\n"):
                    self.torn_lines += 1
                    break
                try:
                    entry = json.loads(line)
                    key = (str(entry["source"]), int(entry["frame"]))
                except (ValueError, KeyError, TypeError) as err:
                    if good + len(line) == size:
                        self.torn_lines += 1
                        break
                    raise InputError(f"{self.path}: bad journal line at byte {good}: {err}") \
                        from err
                self._offsets[key] = good
                good += len(line)
        return good

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Close the journal file."""
        if not self._fh.closed:
            self._fh.close()

    def __contains__(self, key: object) -> bool:
        return key in self._offsets

    def __len__(self) -> int:
        return len(self._offsets)

    def done(self) -> set[Key]:
        """Return the (source, frame) keys already journaled."""
        return set(self._offsets)

    def append(self, report: Row, actions: list[Row] | None = None) -> None:
        """Journal a completed frame: one line, flushed and fsynced before returning."""
        key = (str(report["source"]), int(report["frame"]))
        entry = {"source": key[0], "frame": key[1], "report": _clean_row(report),
                 "actions": [_clean_row(a) for a in actions or []]}
        line = json.dumps(entry, allow_nan=False, separators=(",", ":"),
                          default=_json_default) + "\n"
        offset = self._fh.tell()
        self._fh.write(line.encode("utf-8"))
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._offsets[key] = offset

    def entries(self) -> Iterator[dict[str, Any]]:
        """Yield the journaled entries, the last one per (source, frame), sorted by that key."""
        self._fh.flush()
        with self.path.open("rb") as fh:
            for key in sorted(self._offsets):
                fh.seek(self._offsets[key])
                entry: dict[str, Any] = json.loads(fh.readline())
                yield entry

    def report_rows(self) -> list[Row]:
        """Return the journaled report rows, one per (source, frame), sorted by that key."""
        return [e["report"] for e in self.entries()]

    def action_rows(self) -> list[Row]:
        """Return the journaled action rows, sorted by (source, frame, step)."""
        return [a for e in self.entries() for a in e["actions"]]

    def write_tables(self, out_dir: str | Path) -> tuple[pa.Table, int]:
        """Write ``report.csv/.parquet`` and ``actions.csv/.parquet`` from the journal.

        The files are written in batches of ``BATCH_ROWS`` rows, so the actions (which can
        be many) are never all in memory. Returns the report table and the number of action
        rows written.
        """
        d = Path(out_dir)
        reports = _stream_table((e["report"] for e in self.entries()), REPORT_SCHEMA,
                                d / "report.csv", d / "report.parquet", self.BATCH_ROWS)
        actions = _stream_table((a for e in self.entries() for a in e["actions"]),
                                ACTIONS_SCHEMA, d / "actions.csv", d / "actions.parquet",
                                self.BATCH_ROWS)
        return pq.read_table(reports), pq.ParquetFile(actions).metadata.num_rows


def _stream_table(rows: Iterable[Mapping[str, Any]], schema: pa.Schema, csv_path: Path,
                  parquet_path: Path, batch_rows: int) -> Path:
    """Write rows to CSV and Parquet in batches, each file atomically; return the Parquet."""
    fd_c, tmp_c = tempfile.mkstemp(prefix=f".{csv_path.name}.", dir=csv_path.parent)
    fd_p, tmp_p = tempfile.mkstemp(prefix=f".{parquet_path.name}.", dir=parquet_path.parent)
    os.close(fd_c)
    os.close(fd_p)
    try:
        with pacsv.CSVWriter(tmp_c, schema) as cw, pq.ParquetWriter(tmp_p, schema) as pw:
            batch: list[Mapping[str, Any]] = []
            for row in rows:
                batch.append(row)
                if len(batch) >= batch_rows:
                    t = to_table(batch, schema)
                    cw.write_table(t)
                    pw.write_table(t)
                    batch.clear()
            t = to_table(batch, schema)
            cw.write_table(t)
            pw.write_table(t)
        for tmp, final in ((tmp_c, csv_path), (tmp_p, parquet_path)):
            os.chmod(tmp, FILE_MODE)
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, final)
        _fsync_dir(parquet_path.parent)
    finally:
        for tmp in (tmp_c, tmp_p):
            if os.path.exists(tmp):
                os.unlink(tmp)
    return parquet_path


def _clean_row(row: Mapping[str, Any]) -> Row:
    return {k: _clean(v) for k, v in row.items()}


def _json_default(value: Any) -> Any:
    """Serialise numpy scalars (a detection result may hand them over)."""
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"cannot journal {value!r} ({type(value).__name__})")
