"""ROS bag frames: ROS1 ``.bag``, ROS2 bag directories and bare ``.db3`` / ``.mcap`` files.

Read with rosbags' ``AnyReader`` (ROS1 type names come back normalised, e.g.
``sensor_msgs/msg/Image``); one message is deserialised at a time, so a bag is never held in
memory. ``sensor_msgs/Image`` is converted here (``rosbags.image`` ignores ``step`` row
padding), ``sensor_msgs/CompressedImage`` is decoded with ``cv2.imdecode``. A reader is never
shared: every call opens its own, so workers in other processes can read the same bag.
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Iterator
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from batch.camera import CameraCalibration, calibration_from_camera_info
from batch.inputs import Frame, ImageArray, Source, SourceKind, decode_image_bytes, finish_frame
from data.errors import InputError

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
IMAGE_TYPES = frozenset({IMAGE_TYPE, COMPRESSED_TYPE})

#: What a broken bag raises inside rosbags and the libraries below it: caught per source.
_READ_ERRORS: tuple[type[BaseException], ...] = (
    OSError, ValueError, LookupError, EOFError, AssertionError, struct.error, sqlite3.Error)


@cache
def _reader_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as ReaderError1
    from rosbags.rosbag2 import ReaderError as ReaderError2
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    extra: tuple[type[BaseException], ...] = ()
    try:  # rosbags reads sqlite3 storage through apsw
        import apsw

        extra = (apsw.Error,)
    except ImportError:  # pragma: no cover - older rosbags use the standard sqlite3
        pass
    return (AnyReaderError, ReaderError1, ReaderError2, SerdeError, TypesysError,
            *_READ_ERRORS, *extra)


@cache
def _default_typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _open(path: str) -> Any:
    from rosbags.highlevel import AnyReader

    reader = AnyReader([Path(path)], default_typestore=_default_typestore())
    reader.open()
    return reader


# --- raw image conversion --------------------------------------------------------------------

#: encoding -> (channels, bytes per channel, OpenCV conversion to BGR or None).
_ENCODINGS: dict[str, tuple[int, int, int | None]] = {
    "bgr8": (3, 1, None),
    "8uc3": (3, 1, None),
    "rgb8": (3, 1, cv2.COLOR_RGB2BGR),
    "bgra8": (4, 1, cv2.COLOR_BGRA2BGR),
    "8uc4": (4, 1, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, 1, cv2.COLOR_RGBA2BGR),
    "mono8": (1, 1, cv2.COLOR_GRAY2BGR),
    "8uc1": (1, 1, cv2.COLOR_GRAY2BGR),
    "mono16": (1, 2, cv2.COLOR_GRAY2BGR),
    "16uc1": (1, 2, cv2.COLOR_GRAY2BGR),
    # OpenCV names a Bayer pattern by its second row's first two pixels (as cv_bridge maps)
    "bayer_rggb8": (1, 1, cv2.COLOR_BayerBG2BGR),
    "bayer_bggr8": (1, 1, cv2.COLOR_BayerRG2BGR),
    "bayer_gbrg8": (1, 1, cv2.COLOR_BayerGR2BGR),
    "bayer_grbg8": (1, 1, cv2.COLOR_BayerGB2BGR),
}


def image_from_raw(height: int, width: int, encoding: str, step: int, is_bigendian: bool,
                   data: bytes) -> ImageArray | str:
    """Convert the fields of a ``sensor_msgs/Image`` to BGR, honouring ``step`` padding.

    Args:
        data: ``height * step`` bytes, row-major; each row holds ``width`` pixels and then
            ``step - width * bytes_per_pixel`` padding bytes.

    Returns:
        (height, width, 3) uint8 BGR (16-bit grey scaled by 255/65535, byte order from
        ``is_bigendian``), or a reason string for an unknown encoding or bad sizes.
    """
    spec = _ENCODINGS.get(encoding.lower())
    if spec is None:
        known = ", ".join(sorted(_ENCODINGS))
        return f"unsupported Image encoding {encoding!r} (supported: {known})"
    channels, depth, code = spec
    row = width * channels * depth
    if height <= 0 or width <= 0:
        return f"bad Image size {width}x{height}"
    if step < row:
        return f"bad Image step {step} < width * bytes per pixel = {row}"
    if len(data) < height * step:
        return f"Image data has {len(data)} bytes, expected step * height = {height * step}"
    rows = np.frombuffer(data, dtype=np.uint8, count=height * step).reshape(height, step)
    px = np.ascontiguousarray(rows[:, :row])
    if depth == 2:
        v16 = px.view(">u2" if is_bigendian else "<u2").reshape(height, width)
        px = np.round(v16.astype(np.float64) / 257.0).astype(np.uint8)
    img = px.reshape(height, width, channels) if channels > 1 else px.reshape(height, width)
    out: ImageArray = np.ascontiguousarray(img if code is None else cv2.cvtColor(img, code))
    return out


def image_from_message(msg: Any, msgtype: str) -> ImageArray | str:
    """Convert a deserialised Image or CompressedImage message to (H, W, 3) uint8 BGR."""
    if msgtype == COMPRESSED_TYPE:
        fmt = str(msg.format)
        if "compresseddepth" in fmt.lower():
            return f"unsupported CompressedImage format {fmt!r}"
        return decode_image_bytes(np.asarray(msg.data, dtype=np.uint8).tobytes(),
                                  f"CompressedImage ({fmt or 'no format'})")
    return image_from_raw(int(msg.height), int(msg.width), str(msg.encoding), int(msg.step),
                          bool(msg.is_bigendian),
                          np.asarray(msg.data, dtype=np.uint8).tobytes())


def _stamp_ns(msg: Any, log_ns: int) -> int:
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is None:
        return log_ns
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns if ns > 0 else log_ns


# --- topics ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds, from its metadata (cheap: no message is read).

    Attributes:
        path: the bag.
        start_ns, end_ns: log time of the first message and after the last, ns.
        image_topics: image topic -> (message type, message count), sorted by topic.
        camera_info_topics: the CameraInfo topics, sorted.
    """

    path: str
    start_ns: int
    end_ns: int
    image_topics: dict[str, tuple[str, int]]
    camera_info_topics: tuple[str, ...]

    def pick_topic(self, topic: str | None) -> str:
        """Return the image topic to read: ``topic``, or the only one.

        Raises:
            InputError: when ``topic`` is not an image topic of the bag, when there is none,
                or when there are several and ``topic`` is None; the message lists them.
        """
        topics = sorted(self.image_topics)
        listed = ", ".join(topics) or "none"
        if topic is not None:
            if topic not in self.image_topics:
                raise InputError(f"{self.path}: no image topic {topic!r} (image topics: "
                                 f"{listed})")
            return topic
        if len(topics) != 1:
            if not topics:
                raise InputError(f"{self.path}: no sensor_msgs/Image or CompressedImage topic")
            raise InputError(f"{self.path}: several image topics, choose one with --topic: "
                             f"{listed}")
        return topics[0]

    def camera_info_for(self, image_topic: str) -> str | None:
        """Return the CameraInfo topic beside ``image_topic`` (the same namespace, or the
        only one in the bag), or None."""
        infos = self.camera_info_topics
        ns = image_topic.rsplit("/", 1)[0]
        while True:
            near = [t for t in infos if t.rsplit("/", 1)[0] == ns]
            if len(near) == 1:
                return near[0]
            if not ns:
                break
            ns = ns.rsplit("/", 1)[0]
        return infos[0] if len(infos) == 1 else None


def _info_of(path: str, reader: Any) -> BagInfo:
    images: dict[str, tuple[str, int]] = {}
    infos: list[str] = []
    for name, ti in sorted(reader.topics.items()):
        if ti.msgtype in IMAGE_TYPES:
            images[name] = (ti.msgtype, int(ti.msgcount))
        elif ti.msgtype == CAMERA_INFO_TYPE:
            infos.append(name)
    count = int(reader.message_count)
    start = int(reader.start_time) if count else 0
    end = int(reader.end_time) if count else 0
    return BagInfo(path, start, end, images, tuple(infos))


def bag_info(path: str) -> BagInfo:
    """Open a bag's metadata and return what it holds.

    Raises:
        InputError: when the bag cannot be opened (missing, corrupt, truncated, empty file).
    """
    try:
        reader = _open(path)
    except _reader_errors() as err:
        raise InputError(f"{path}: cannot open bag: {err}") from err
    try:
        return _info_of(path, reader)
    finally:
        reader.close()


def split_bag(source: Source, frames_per_shard: int, topic: str | None = None) -> list[Source]:
    """Split a bag source into sources of at most ``frames_per_shard`` frame indices each.

    A bag that cannot be opened or whose topic is unclear is returned whole (reading it then
    gives the error frame or raises). Other sources are returned as they are.
    """
    if source.kind is not SourceKind.BAG or frames_per_shard < 1:
        return [source]
    try:
        info = bag_info(source.path)
        n = info.image_topics[info.pick_topic(topic)][1]
    except InputError:
        return [source]
    lo, hi = source.frames if source.frames is not None else (0, n)
    hi = min(hi, n)
    return [replace(source, frames=(a, min(a + frames_per_shard, hi)))
            for a in range(lo, hi, frames_per_shard)] or [replace(source, frames=(lo, lo))]


# --- streaming -------------------------------------------------------------------------------


def iter_bag_frames(source: Source, *, topic: str | None = None, every: int = 1,
                    start_s: float | None = None, stop_s: float | None = None,
                    camera: CameraCalibration | None = None) -> Iterator[Frame]:
    """Stream a bag's image frames, one message in memory at a time.

    Frame indices count the topic's image messages from the bag's start; a frame is kept
    when its index is in ``source.frames`` (if set), is a multiple of ``every``, and its log
    time is within ``[start_s, stop_s)`` seconds of the bag's start. The latest CameraInfo at
    or before a frame (on the topic beside the image topic) undistorts it, unless ``camera``
    is given.

    A bag that cannot be opened, has no image topic or lacks ``topic`` gives one error frame
    (index 0); a bag that breaks while read gives an error frame at the next index.

    Raises:
        InputError: for a bag with several image topics when ``topic`` is None.
    """
    path = source.path
    lo, hi = source.frames if source.frames is not None else (0, None)
    errors = _reader_errors()
    try:
        reader = _open(path)
    except errors as err:
        if lo == 0:
            yield Frame(path, 0, None, None, f"cannot open bag: {err}")
        return
    try:
        info = _info_of(path, reader)
        if topic is None and len(info.image_topics) > 1:
            info.pick_topic(None)  # raises, listing the topics
        try:
            chosen = info.pick_topic(topic)
        except InputError as err:
            if lo == 0:
                yield Frame(path, 0, None, None, str(err))
            return
        info_topic = None if camera is not None else info.camera_info_for(chosen)
        conns = [c for c in reader.connections if c.topic in (chosen, info_topic)]
        t0 = info.start_ns
        start_ns = None if start_s is None else t0 + round(start_s * 1e9)
        stop_ns = None if stop_s is None else t0 + round(stop_s * 1e9)
        yield from _stream(reader, conns, path, chosen, lo, hi, every, start_ns, stop_ns, camera)
    finally:
        reader.close()


def _stream(reader: Any, conns: list[Any], path: str, topic: str, lo: int, hi: int | None,
            every: int, start_ns: int | None, stop_ns: int | None,
            camera: CameraCalibration | None) -> Iterator[Frame]:
    errors = _reader_errors()
    info_errors: tuple[type[BaseException], ...] = (InputError, *errors)
    cal: CameraCalibration | None = camera
    cal_error: str | None = None
    index = 0
    messages = reader.messages(connections=conns)
    while hi is None or index < hi:
        try:
            item = next(messages, None)
        except errors as err:
            if index >= lo:
                yield Frame(path, index, None, None, f"bag read error after {index} image "
                            f"messages: {err}")
            return
        if item is None:
            return
        conn, t_ns, raw = item
        if conn.topic != topic:  # the CameraInfo topic: the latest message applies
            try:
                cal = calibration_from_camera_info(reader.deserialize(raw, conn.msgtype),
                                                   f"{path}:{conn.topic}")
                cal_error = None
            except info_errors as err:
                cal, cal_error = None, f"bad CameraInfo: {err}"
            continue
        i = index
        index += 1
        if i < lo or i % every or (start_ns is not None and t_ns < start_ns):
            continue
        if stop_ns is not None and t_ns >= stop_ns:
            return
        yield _frame(reader, conn, t_ns, raw, path, i, cal, cal_error)


def _frame(reader: Any, conn: Any, t_ns: int, raw: bytes, path: str, index: int,
           cal: CameraCalibration | None, cal_error: str | None) -> Frame:
    try:
        msg = reader.deserialize(raw, conn.msgtype)
    except _reader_errors() as err:
        return Frame(path, index, t_ns, None, f"cannot deserialise {conn.msgtype}: {err}")
    stamp = _stamp_ns(msg, t_ns)
    if cal_error is not None:
        return Frame(path, index, stamp, None, cal_error)
    img = image_from_message(msg, conn.msgtype)
    if isinstance(img, str):
        return Frame(path, index, stamp, None, img)
    return finish_frame(Frame(path, index, stamp, img), cal)
