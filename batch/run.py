"""``batch run``: every frame of the inputs through the pipeline, into resumable outputs.

Work is split into tasks (a few image files, or a range of a bag's frames); each task runs
in a worker (this process, a process pool, or a Dask cluster) that opens its own readers. The
parent journals each finished frame in the manifest, so a run killed at any point and started
again skips what is done and ends with a complete report.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from importlib import metadata
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from batch.bags import bag_info, split_bag
from batch.camera import CameraCalibration, load_camera_file
from batch.frames import TRACEBACK_KEY, FrameProcessor, RunConfig, RunPlanner, frame_name
from batch.html_report import write_html_report
from batch.inputs import Source, SourceKind, iter_source_frames, list_sources
from batch.progress import ProgressBar
from batch.sinks import Manifest, Row, write_atomic
from data.errors import InputError

log = logging.getLogger("batch")

#: Image files per task and bag frames per task.
IMAGES_PER_TASK = 2
BAG_FRAMES_PER_TASK = 50

EXIT_OK, EXIT_SOME_FAILED = 0, 3


class ExecutorKind(StrEnum):
    """Where tasks run."""

    PROCESS = "process"
    DASK = "dask"


@dataclass(frozen=True)
class RunOptions:
    """Options of one run, as the command line gives them."""

    inputs: tuple[str, ...]
    goal_file: str
    out_dir: str
    workers: int = 1
    executor: ExecutorKind = ExecutorKind.PROCESS
    scheduler: str | None = None
    force: bool = False
    fail_fast: bool = False
    overlays: bool = False
    planner: RunPlanner = RunPlanner.PAPER
    topic: str | None = None
    every: int = 1
    start_s: float | None = None
    stop_s: float | None = None
    camera_file: str | None = None
    progress: bool = False


@dataclass(frozen=True)
class Task:
    """Sources for one worker call, with the frames already done to skip."""

    sources: tuple[Source, ...]
    done: frozenset[tuple[str, int]] = field(default_factory=frozenset)


@dataclass(frozen=True)
class TaskContext:
    """Everything a worker needs besides the task (picklable)."""

    cfg: RunConfig
    root: str
    topic: str | None
    every: int
    start_s: float | None
    stop_s: float | None
    camera: CameraCalibration | None


@dataclass
class RunSummary:
    """Counts of a finished run."""

    frames: int = 0
    ok: int = 0
    failed: int = 0
    skipped: int = 0
    status_counts: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0
    exit_code: int = EXIT_OK


# --- workers -----------------------------------------------------------------------------------

_PROCESSORS: dict[RunConfig, FrameProcessor] = {}


def _processor(cfg: RunConfig) -> FrameProcessor:
    proc = _PROCESSORS.get(cfg)
    if proc is None:
        if not log.handlers:  # a worker process: the parent logs what its rows say
            log.addHandler(logging.NullHandler())
        import cv2

        cv2.setNumThreads(1)  # one core per worker
        proc = _PROCESSORS[cfg] = FrameProcessor(cfg)
    return proc


def run_task(ctx: TaskContext, task: Task) -> list[tuple[Row, list[Row]]]:
    """Process a task's frames in this process; return (report row, action rows) per frame."""
    proc = _processor(ctx.cfg)
    proc.start_task()
    out: list[tuple[Row, list[Row]]] = []
    for source in task.sources:
        for frame in _frames(ctx, source):
            if (frame.source, frame.index) in task.done:
                continue
            name = frame_name(frame.source, frame.index, ctx.root,
                              source.kind is SourceKind.BAG)
            out.append(proc.process(frame, name))
    return out


def _frames(ctx: TaskContext, source: Source) -> Iterator[Any]:
    try:
        yield from iter_source_frames(source, topic=ctx.topic, every=ctx.every,
                                      start_s=ctx.start_s, stop_s=ctx.stop_s,
                                      camera=ctx.camera)
    except InputError as err:  # e.g. a bag with several image topics: its one error row
        from batch.inputs import Frame

        yield Frame(source.path, source.frames[0] if source.frames else 0, None, None,
                    str(err))


# --- the run -----------------------------------------------------------------------------------


def _tasks(sources: list[Source], topic: str | None, done: set[tuple[str, int]]) -> list[Task]:
    tasks: list[Task] = []
    images: list[Source] = []

    def flush() -> None:
        if images:
            d = frozenset(k for k in done if k[0] in {s.path for s in images})
            tasks.append(Task(tuple(images), d))
            images.clear()

    for s in sources:
        if s.kind is SourceKind.BAG:
            flush()
            d = frozenset(k for k in done if k[0] == s.path)
            tasks.extend(Task((part,), d) for part in split_bag(s, BAG_FRAMES_PER_TASK, topic))
        else:
            images.append(s)
            if len(images) >= IMAGES_PER_TASK:
                flush()
    flush()
    return tasks


def _check_topics(sources: list[Source]) -> None:
    """Refuse, before any frame, a bag with several image topics when none was chosen.

    Raises:
        InputError: naming the bag and listing its image topics.
    """
    for s in sources:
        if s.kind is not SourceKind.BAG:
            continue
        try:
            info = bag_info(s.path)
        except InputError:
            continue  # an unreadable bag gets its error row when its frames are read
        if len(info.image_topics) > 1:
            info.pick_topic(None)  # raises, listing the topics


def _root(inputs: tuple[str, ...]) -> str:
    """Return the folder frame names are relative to: the inputs' common folder."""

    def folder(p: Path) -> Path:
        # A ROS2 bag is a folder, but it names its frames as a file would.
        is_bag_dir = p.is_dir() and (p / "metadata.yaml").is_file()
        return p.resolve() if p.is_dir() and not is_bag_dir else p.resolve().parent

    dirs = [str(folder(Path(p))) for p in inputs if Path(p).exists()]
    return os.path.commonpath(dirs) if dirs else os.getcwd()


def run(opts: RunOptions) -> RunSummary:
    """Run the batch; return the summary (its ``exit_code`` is 0 or 3).

    Raises:
        GoalError, InputError, BoardSpecError: before any frame runs.
    """
    t0 = time.perf_counter()
    out = Path(opts.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(out / "run.log", encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    try:
        return _run(opts, out, t0)
    finally:
        log.removeHandler(handler)
        handler.close()


def _run(opts: RunOptions, out: Path, t0: float) -> RunSummary:
    cfg = RunConfig(goal_file=str(Path(opts.goal_file).resolve()), out_dir=str(out.resolve()),
                    overlays=opts.overlays, planner=opts.planner)
    if opts.workers < 1:
        raise InputError(f"--workers: expected a positive integer, got {opts.workers!r}")
    _PROCESSORS.clear()  # files may have changed since an earlier run in this process
    _processor(cfg)  # loads and checks the goal, board and robot before any frame (and logs
    # what loading the robot file capped)
    camera = load_camera_file(opts.camera_file) if opts.camera_file else None
    sources = list_sources(list(opts.inputs))
    if opts.topic is None:
        _check_topics(sources)
    ctx = TaskContext(cfg, _root(opts.inputs), opts.topic, opts.every, opts.start_s,
                      opts.stop_s, camera)
    log.info("run: %d sources, goal %s, out %s, %d workers (%s)", len(sources),
             opts.goal_file, out, opts.workers, opts.executor.value)

    summary = RunSummary()
    with Manifest(out) as manifest:
        done = set() if opts.force else manifest.done()
        summary.skipped = len(done)
        tasks = _tasks(sources, opts.topic, done)
        progress = ProgressBar(None, "frames", enabled=opts.progress)
        stop = False

        def collect(results: list[tuple[Row, list[Row]]]) -> bool:
            n_bad = 0
            for row, actions in results:
                tb = row.pop(TRACEBACK_KEY, None)
                if row["status"] != "ok":
                    log.warning("%s frame %d: %s: %s%s", row["source"], row["frame"],
                                row["status"], row.get("error"), f"\n{tb}" if tb else "")
                manifest.append(row, actions)
                n_bad += row["status"] != "ok"
            progress.update(len(results) - n_bad, n_bad)
            return n_bad > 0 and opts.fail_fast

        if opts.executor is ExecutorKind.DASK:
            stop = _run_dask(ctx, tasks, opts, collect)
        elif opts.workers == 1:
            for task in tasks:
                if collect(run_task(ctx, task)):
                    stop = True
                    break
        else:
            stop = _run_pool(ctx, tasks, opts.workers, collect)
        progress.close()
        if stop:
            log.warning("stopped at the first failed frame (--fail-fast)")
        report, _n_actions = manifest.write_tables(out)

    statuses = report.column("status").to_pylist()
    summary.frames = len(statuses)
    for s in statuses:
        summary.status_counts[s] = summary.status_counts.get(s, 0) + 1
    summary.ok = summary.status_counts.get("ok", 0)
    summary.failed = summary.frames - summary.ok
    summary.wall_s = time.perf_counter() - t0
    summary.exit_code = EXIT_OK if summary.failed == 0 and not stop else EXIT_SOME_FAILED
    _write_run_json(out, opts, summary)
    write_html_report(out)
    log.info("done: %d frames, %d ok, %d failed, %.1f s", summary.frames, summary.ok,
             summary.failed, summary.wall_s)
    return summary


def _run_pool(ctx: TaskContext, tasks: list[Task], workers: int,
              collect: Callable[[list[tuple[Row, list[Row]]]], bool]) -> bool:
    # Not a plain fork: OpenCV's and numba's threads do not survive one. A fork server that
    # has imported the pipeline (no threads started yet) starts workers fast.
    mp = get_context("forkserver")
    mp.set_forkserver_preload(["batch.frames"])
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp) as pool:
        pending: set[Future[list[tuple[Row, list[Row]]]]] = {
            pool.submit(run_task, ctx, t) for t in tasks}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                if collect(fut.result()):
                    for p in pending:
                        p.cancel()
                    return True
    return False


def _run_dask(ctx: TaskContext, tasks: list[Task], opts: RunOptions,
              collect: Callable[[list[tuple[Row, list[Row]]]], bool]) -> bool:
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if opts.scheduler is None:
        cluster = LocalCluster(n_workers=opts.workers, threads_per_worker=1,
                               dashboard_address=None, processes=True)
    client = Client(opts.scheduler or cluster)
    try:
        futures = [client.submit(run_task, ctx, t, pure=False) for t in tasks]
        for fut in as_completed(futures):
            if collect(fut.result()):
                client.cancel(futures)
                return True
        return False
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _version(pkg: str) -> str | None:
    try:
        return metadata.version(pkg)
    except metadata.PackageNotFoundError:
        return None


def _write_run_json(out: Path, opts: RunOptions, summary: RunSummary) -> None:
    info = {
        "inputs": list(opts.inputs), "goal": opts.goal_file,
        "configuration": {k: (v.value if isinstance(v, StrEnum) else v)
                          for k, v in asdict(opts).items() if k not in ("inputs",)},
        "versions": {"python": platform.python_version(),
                     **{p: _version(p) for p in ("cable-routing-batch", "numpy",
                                                 "opencv-python-headless", "scikit-image",
                                                 "shapely", "pyarrow", "rosbags", "numba")}},
        "counts": {"frames": summary.frames, "ok": summary.ok, "failed": summary.failed,
                   "skipped_already_done": summary.skipped, "status": summary.status_counts},
        "wall_s": round(summary.wall_s, 3),
    }
    write_atomic(out / "run.json", json.dumps(info, indent=1) + "\n")
