"""Input frames: find the sources among the given paths and stream their frames lazily.

A source is one image file, one ROS bag (ROS1 ``.bag``, a ROS2 bag directory with
``metadata.yaml``, or a bare ``.db3`` / ``.mcap`` file) or one file that is neither (it gives
one error frame). Every frame is a :class:`Frame`; a file that cannot be decoded gives a frame
with ``error`` set and the run goes on. Only a path that does not exist at all raises.

The orchestrator shards work by source, and a bag also by a range of frame indices: each
worker calls :func:`iter_source_frames` on its own sources, which opens a fresh reader.
"""

from __future__ import annotations

import glob
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from batch.camera import CameraCalibration, load_camera_file, undistort
from data.errors import InputError

ImageArray = npt.NDArray[np.uint8]

#: Suffixes (lower case) read as images with OpenCV.
IMAGE_SUFFIXES = frozenset({".png", ".jpg", ".jpeg", ".jpe", ".bmp", ".tif", ".tiff"})
#: Suffixes (lower case) of bag files.
BAG_SUFFIXES = frozenset({".bag", ".db3", ".mcap"})
#: Files a ROS2 bag directory holds besides its storage files.
_ROS2_METADATA = "metadata.yaml"


class SourceKind(StrEnum):
    """What a source is."""

    IMAGE = "image"
    BAG = "bag"
    OTHER = "other"  # neither: it gives one error frame


@dataclass(frozen=True)
class Source:
    """One input to read frames from.

    Attributes:
        path: the file or the ROS2 bag directory, as found (not resolved).
        kind: image, bag, or other.
        frames: for a bag, the half-open range ``(start, stop)`` of frame indices to read
            (indices count the image messages of the topic from the bag's start); None for
            all of them.
    """

    path: str
    kind: SourceKind
    frames: tuple[int, int] | None = None


@dataclass(frozen=True, eq=False)
class Frame:
    """One frame of one source.

    Attributes:
        source: the source path (``Source.path``).
        index: the frame number within the source (0 for an image file; for a bag the index
            of the image message on its topic, counted from the bag's start, before thinning).
        timestamp_ns: the header stamp of the image message (the bag's log time when the
            stamp is zero), integer nanoseconds; None for image files.
        image: (H, W, 3) uint8 BGR, undistorted when ``undistorted``; None when ``error``.
        error: why the frame could not be decoded, or None.
        camera: the calibration that applies to the frame, or None.
        undistorted: whether ``image`` was undistorted with ``camera``.
    """

    source: str
    index: int
    timestamp_ns: int | None
    image: ImageArray | None
    error: str | None = None
    camera: CameraCalibration | None = None
    undistorted: bool = False

    def __post_init__(self) -> None:
        img = self.image
        if img is not None and (img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3):
            raise ValueError(f"Frame.image must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
        if (img is None) == (self.error is None):
            raise ValueError(f"Frame needs exactly one of image and error, got error "
                             f"{self.error!r} and image {'set' if img is not None else None}")

    @property
    def ok(self) -> bool:
        """Return whether the frame has an image."""
        return self.error is None and self.image is not None


def _is_ros2_dir(p: Path) -> bool:
    return p.is_dir() and (p / _ROS2_METADATA).is_file()


def _classify(p: Path) -> SourceKind:
    if _is_ros2_dir(p):
        return SourceKind.BAG
    suffix = p.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        return SourceKind.IMAGE
    if suffix in BAG_SUFFIXES:
        return SourceKind.BAG
    return SourceKind.OTHER


def _walk(root: Path) -> list[Path]:
    """Return the sources under a directory, recursively, sorted by path."""
    if _is_ros2_dir(root):
        return [root]
    out: list[Path] = []
    for entry in sorted(root.iterdir(), key=lambda e: e.name):
        if entry.is_dir():
            out.extend(_walk(entry))
        elif entry.is_file() and not entry.name.startswith("."):
            out.append(entry)
    return out


def list_sources(inputs: list[str]) -> list[Source]:
    """Expand files, directories (recursively, sorted) and globs into sources, cheaply.

    Nothing is opened: a file is classified by its suffix (a directory holding
    ``metadata.yaml`` is a ROS2 bag). Files found inside directories and globs are kept when
    they are images, bags or anything else (non-image files give error frames later);
    hidden files are skipped. A source listed twice is kept once, at its first place.

    Raises:
        InputError: for a path that does not exist, or a glob that matches nothing.
    """
    found: list[Path] = []
    for item in inputs:
        p = Path(item)
        if glob.has_magic(item) and not p.exists():
            matches = sorted(glob.glob(item, recursive=True))
            if not matches:
                raise InputError(f"input {item!r}: the pattern matches no file")
            for m in matches:
                mp = Path(m)
                found.extend(_walk(mp) if mp.is_dir() else [mp])
        elif not p.exists():
            raise InputError(f"input {item!r}: no such file or directory")
        elif p.is_dir():
            found.extend(_walk(p))
        else:
            found.append(p)
    seen: set[str] = set()
    sources: list[Source] = []
    for p in found:
        key = os.path.normpath(os.path.abspath(p))
        if key in seen:
            continue
        seen.add(key)
        sources.append(Source(str(p), _classify(p)))
    return sources


# --- image files -----------------------------------------------------------------------------


def _jpeg_truncated(data: bytes) -> bool:
    """Return whether JPEG data lacks its end-of-image marker (libjpeg only warns)."""
    return b"\xff\xd9" not in data[-64:]


def decode_image_bytes(data: bytes, what: str) -> ImageArray | str:
    """Decode an encoded image (PNG, JPEG, BMP, TIFF, ...) to BGR, or return why not.

    Returns:
        (H, W, 3) uint8 BGR (grey images are expanded, 16-bit ones scaled to 8 bits), or a
        reason string for empty, truncated or undecodable data.
    """
    if not data:
        return f"{what}: empty (zero bytes)"
    if data[:3] == b"\xff\xd8\xff" and _jpeg_truncated(data):
        return f"{what}: truncated JPEG (no end-of-image marker)"
    buf = np.frombuffer(data, dtype=np.uint8)
    try:
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    except cv2.error as err:
        return f"{what}: cannot decode: {str(err).strip()}"
    if img is None or img.ndim != 3 or img.shape[2] != 3 or img.size == 0:
        return f"{what}: cannot decode (not an image OpenCV reads, or corrupt)"
    out: ImageArray = np.ascontiguousarray(img, dtype=np.uint8)
    return out


def read_image_file(path: str) -> ImageArray | str:
    """Read one image file to (H, W, 3) uint8 BGR, or return why not."""
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        return f"cannot read: {err.strerror or err}"
    return decode_image_bytes(data, Path(path).suffix.lstrip(".").lower() or "file")


def finish_frame(frame: Frame, camera: CameraCalibration | None) -> Frame:
    """Attach ``camera`` to a decoded frame and undistort its image with it."""
    if frame.image is None or camera is None:
        return frame
    out = undistort(frame.image, camera)
    if isinstance(out, str):
        return Frame(frame.source, frame.index, frame.timestamp_ns, None, out, camera, False)
    return Frame(frame.source, frame.index, frame.timestamp_ns, out, None, camera,
                 out is not frame.image)


# --- streaming -------------------------------------------------------------------------------


def _check_thinning(every: int, start_s: float | None, stop_s: float | None) -> None:
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise InputError(f"every: expected a positive integer, got {every!r}")
    for name, v in (("start_s", start_s), ("stop_s", stop_s)):
        if v is not None and (not math.isfinite(v) or v < 0):
            raise InputError(f"{name}: expected a finite number >= 0, got {v!r}")
    if start_s is not None and stop_s is not None and stop_s <= start_s:
        raise InputError(f"stop_s {stop_s!r} must be after start_s {start_s!r}")


def iter_source_frames(source: Source, *, topic: str | None = None, every: int = 1,
                       start_s: float | None = None, stop_s: float | None = None,
                       camera: CameraCalibration | None = None) -> Iterator[Frame]:
    """Stream the frames of one source, opening a fresh reader (safe in a worker process).

    Args:
        source: from :func:`list_sources` (``source.frames`` limits a bag to a range).
        topic: the bag's image topic; None picks the single image topic.
        every: keep bag frames whose index is a multiple of ``every``.
        start_s, stop_s: keep bag frames logged in ``[start_s, stop_s)`` seconds after the
            bag's start.
        camera: a calibration for every frame (it overrides a bag's CameraInfo topic).

    Raises:
        InputError: for a bag with several image topics and no ``topic``, or bad arguments.
    """
    _check_thinning(every, start_s, stop_s)
    if source.kind is SourceKind.BAG:
        # bags imports this module for Frame, so it is imported here, not at the top.
        from batch.bags import iter_bag_frames

        yield from iter_bag_frames(source, topic=topic, every=every, start_s=start_s,
                                   stop_s=stop_s, camera=camera)
        return
    if source.kind is SourceKind.OTHER:
        suffix = Path(source.path).suffix or "(no suffix)"
        yield Frame(source.path, 0, None, None, f"not an image or a bag: {suffix}")
        return
    img = read_image_file(source.path)
    if isinstance(img, str):
        yield Frame(source.path, 0, None, None, img)
        return
    yield finish_frame(Frame(source.path, 0, None, img), camera)


def iter_frames(inputs: list[str], *, topic: str | None = None, every: int = 1,
                start_s: float | None = None, stop_s: float | None = None,
                camera_file: str | None = None) -> Iterator[Frame]:
    """Stream every frame of every input, in source order; one message in memory at a time.

    ``camera_file`` (ROS calibration YAML) applies to every frame; without it a bag's
    CameraInfo topic is used; without either, frames are used as they are.

    Raises:
        InputError: for a path that does not exist, a bad camera file, bad arguments, or a
            bag with several image topics and no ``topic``.
    """
    _check_thinning(every, start_s, stop_s)
    camera = load_camera_file(camera_file) if camera_file is not None else None
    for source in list_sources(inputs):
        yield from iter_source_frames(source, topic=topic, every=every, start_s=start_s,
                                      stop_s=stop_s, camera=camera)
