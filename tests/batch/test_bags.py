"""ROS bag frames: real bags written with rosbags in tmp_path (ROS1, ROS2 sqlite3 and mcap)."""

from __future__ import annotations

import sqlite3
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from batch.bags import bag_info, image_from_raw, split_bag
from batch.inputs import Frame, Source, SourceKind, iter_frames, iter_source_frames
from data.errors import InputError

TS1 = get_typestore(Stores.ROS1_NOETIC)
TS2 = get_typestore(Stores.ROS2_HUMBLE)
STORAGES = ("ros1", "sqlite3", "mcap")
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
INFO = "sensor_msgs/msg/CameraInfo"
T0 = 1_700_000_000_000_000_000
K = np.array([[90.0, 0.0, 40.0], [0.0, 90.0, 30.0], [0.0, 0.0, 1.0]])
D = np.array([-0.3, 0.1, 0.001, -0.002, 0.0])

Msg = tuple[str, str, int, Any]  # topic, type, log time ns, message


def make_image(seed: int = 0, w: int = 80, h: int = 60) -> np.ndarray:
    """Return an (h, w, 3) uint8 BGR image with structure (squares) and noise."""
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    for k in range(0, w, 16):
        cv2.rectangle(img, (k, 5), (k + 7, h - 5), (255, 255, 255), -1)
    return img




def grid_image(w: int = 80, h: int = 60, pitch: int = 8, width: int = 1) -> np.ndarray:
    """Return an (h, w, 3) uint8 grid of straight lines, ``pitch`` px apart."""
    img = np.full((h, w, 3), 30, np.uint8)
    for x in range(4, w, pitch):
        cv2.line(img, (x, 0), (x, h - 1), (255, 255, 255), width)
    for y in range(4, h, pitch):
        cv2.line(img, (0, y), (w - 1, y), (255, 255, 255), width)
    return img


def ts_of(ros1: bool) -> Any:
    return TS1 if ros1 else TS2


def header(ros1: bool, stamp_ns: int) -> Any:
    T = ts_of(ros1).types
    stamp = T["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    if ros1:
        return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="camera")
    return T["std_msgs/msg/Header"](stamp=stamp, frame_id="camera")


def raw_image(ros1: bool, bgr: np.ndarray, encoding: str, stamp_ns: int, pad: int = 0,
              bigendian: bool = False) -> Any:
    """Return a sensor_msgs/Image of ``bgr`` in ``encoding`` with ``pad`` bytes per row."""
    conv = {"bgr8": bgr, "rgb8": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            "bgra8": cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA),
            "rgba8": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA),
            "mono8": cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)}
    if encoding == "mono16":
        g16 = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.uint16) * 257
        px = g16.astype(">u2" if bigendian else "<u2").view(np.uint8)
    else:
        px = conv[encoding]
    h = bgr.shape[0]
    rows = px.reshape(h, -1)
    padded = np.concatenate([rows, np.full((h, pad), 0xAB, np.uint8)], axis=1)
    return ts_of(ros1).types[IMAGE](
        header=header(ros1, stamp_ns), height=h, width=bgr.shape[1], encoding=encoding,
        is_bigendian=int(bigendian), step=padded.shape[1],
        data=np.ascontiguousarray(padded).reshape(-1))


def compressed(ros1: bool, bgr: np.ndarray, fmt: str, stamp_ns: int) -> Any:
    ok, buf = cv2.imencode(f".{fmt}", bgr)
    assert ok
    return ts_of(ros1).types[COMPRESSED](header=header(ros1, stamp_ns), format=fmt,
                                         data=buf.reshape(-1))


def camera_info(ros1: bool, K_: np.ndarray, D_: np.ndarray, w: int, h: int) -> Any:
    T = ts_of(ros1).types
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                do_rectify=False)
    P = np.concatenate([K_, np.zeros((3, 1))], axis=1).reshape(-1)
    fields = {"K": K_.reshape(-1), "D": D_, "R": np.eye(3).reshape(-1), "P": P}
    if not ros1:
        fields = {k.lower(): v for k, v in fields.items()}
    return T[INFO](header=header(ros1, 0), height=h, width=w, distortion_model="plumb_bob",
                   binning_x=0, binning_y=0, roi=roi, **fields)


def write_bag(path: Path, storage: str, messages: list[Msg]) -> Path:
    """Write ``messages`` (built for this storage's ROS version) to a new bag; return it."""
    ros1 = storage == "ros1"
    ts = ts_of(ros1)
    path.parent.mkdir(parents=True, exist_ok=True)
    if ros1:
        path = path.with_suffix(".bag")
        writer: Any = Writer1(path)
    else:
        plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
        writer = Writer2(path, version=9, storage_plugin=plugin)
    with writer:
        conns: dict[str, Any] = {}
        for topic, msgtype, t_ns, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            data = ts.serialize_ros1(msg, msgtype) if ros1 else ts.serialize_cdr(msg, msgtype)
            writer.write(conns[topic], t_ns, data)
    return path


def frames_of(path: Path, **kw: Any) -> list[Frame]:
    return list(iter_frames([str(path)], **kw))


def gray_bgr(bgr: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)


# --- encodings -------------------------------------------------------------------------------


ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "mono16")


@pytest.mark.parametrize("storage", STORAGES)
def test_raw_encodings_with_padded_step(tmp_path: Path, storage: str) -> None:
    ros1 = storage == "ros1"
    img = make_image()
    msgs: list[Msg] = [(f"/cam/{e}", IMAGE, T0 + k, raw_image(ros1, img, e, T0 + 7, pad=3 + k))
                       for k, e in enumerate(ENCODINGS)]
    msgs.append(("/cam/mono16be", IMAGE, T0 + 9,
                 raw_image(ros1, img, "mono16", T0 + 7, pad=2, bigendian=True)))
    bag = write_bag(tmp_path / "b", storage, msgs)
    info = bag_info(str(bag))
    assert sorted(info.image_topics) == sorted(m[0] for m in msgs)
    for topic, *_ in msgs:
        (frame,) = frames_of(bag, topic=topic)
        assert frame.error is None, (topic, frame.error)
        assert frame.image is not None
        assert frame.image.dtype == np.uint8
        expected = gray_bgr(img) if "mono" in topic else img
        np.testing.assert_array_equal(frame.image, expected, err_msg=topic)
        assert frame.timestamp_ns == T0 + 7  # the header stamp
        assert frame.source == str(bag)
        assert frame.index == 0


@pytest.mark.parametrize("storage", STORAGES)
def test_compressed_images(tmp_path: Path, storage: str) -> None:
    ros1 = storage == "ros1"
    img = make_image(1)
    bag = write_bag(tmp_path / "c", storage, [
        ("/png", COMPRESSED, T0, compressed(ros1, img, "png", T0)),
        ("/jpeg", COMPRESSED, T0 + 1, compressed(ros1, img, "jpeg", T0 + 1)),
    ])
    (png,) = frames_of(bag, topic="/png")
    np.testing.assert_array_equal(png.image, img)
    (jpg,) = frames_of(bag, topic="/jpeg")
    assert jpg.image is not None
    assert jpg.image.shape == img.shape
    assert np.mean(np.abs(jpg.image.astype(int) - img.astype(int))) < 40  # lossy, not garbage


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
def test_bayer_mosaics_give_their_colour(pattern: str) -> None:
    """A flat colour sampled through a Bayer mosaic demosaics back to that colour."""
    b, g, r = 40, 120, 220
    value = {"r": r, "g": g, "b": b}
    h, w = 8, 10
    mosaic = np.zeros((h, w), np.uint8)
    for k, ch in enumerate(pattern):  # 2x2 cell: row 0 = pattern[0:2], row 1 = pattern[2:4]
        mosaic[k // 2::2, k % 2::2] = value[ch]
    out = image_from_raw(h, w, f"bayer_{pattern}8", w, False, mosaic.tobytes())
    assert not isinstance(out, str)
    np.testing.assert_allclose(out[2:-2, 2:-2].reshape(-1, 3).mean(axis=0), (b, g, r), atol=2)


def test_raw_conversion_rejects_bad_fields() -> None:
    data = bytes(10 * 4 * 3)
    assert "unsupported Image encoding 'yuv422'" in str(
        image_from_raw(4, 10, "yuv422", 30, False, data))
    assert "step" in str(image_from_raw(4, 10, "rgb8", 20, False, data))
    assert "expected step * height" in str(image_from_raw(4, 10, "rgb8", 40, False, data))


def test_header_stamp_zero_falls_back_to_log_time(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "z", "sqlite3",
                    [("/i", IMAGE, T0 + 5, raw_image(False, make_image(), "bgr8", 0))])
    (frame,) = frames_of(bag)
    assert frame.timestamp_ns == T0 + 5


# --- topics and thinning ---------------------------------------------------------------------


def ten_frames(tmp_path: Path, storage: str = "sqlite3") -> Path:
    ros1 = storage == "ros1"
    msgs: list[Msg] = []
    for k in range(10):
        t = T0 + k * 100_000_000  # 10 Hz
        msgs.append(("/cam/image", IMAGE, t, raw_image(ros1, make_image(k), "bgr8", t)))
        msgs.append(("/other/points", "std_msgs/msg/String", t + 1,
                     ts_of(ros1).types["std_msgs/msg/String"](data="not an image")))
    return write_bag(tmp_path / "ten", storage, msgs)


def test_several_image_topics_need_a_topic(tmp_path: Path) -> None:
    img = make_image()
    bag = write_bag(tmp_path / "two", "mcap", [
        ("/left/image", IMAGE, T0, raw_image(False, img, "bgr8", T0)),
        ("/right/image", COMPRESSED, T0 + 1, compressed(False, img, "png", T0 + 1)),
    ])
    with pytest.raises(InputError, match="/left/image, /right/image"):
        frames_of(bag)
    (right,) = frames_of(bag, topic="/right/image")
    np.testing.assert_array_equal(right.image, img)
    (missing,) = frames_of(bag, topic="/nope")
    assert missing.error is not None
    assert "/left/image, /right/image" in missing.error


@pytest.mark.parametrize("storage", ["ros1", "sqlite3"])
def test_every_start_stop(tmp_path: Path, storage: str) -> None:
    bag = ten_frames(tmp_path, storage)
    assert [f.index for f in frames_of(bag)] == list(range(10))
    assert [f.index for f in frames_of(bag, every=3)] == [0, 3, 6, 9]
    assert [f.index for f in frames_of(bag, start_s=0.25, stop_s=0.65)] == [3, 4, 5, 6]
    assert [f.index for f in frames_of(bag, every=2, start_s=0.25)] == [4, 6, 8]
    for f in frames_of(bag, every=4):
        np.testing.assert_array_equal(f.image, make_image(f.index))
    with pytest.raises(InputError, match="every"):
        frames_of(bag, every=0)
    with pytest.raises(InputError, match="stop_s"):
        frames_of(bag, start_s=0.5, stop_s=0.2)


def test_frame_ranges_shard_a_bag_in_fresh_readers(tmp_path: Path) -> None:
    bag = ten_frames(tmp_path, "mcap")
    (src,) = [Source(str(bag), SourceKind.BAG)]
    shards = split_bag(src, 4)
    assert [s.frames for s in shards] == [(0, 4), (4, 8), (8, 10)]
    whole = [(f.index, f.timestamp_ns) for f in iter_source_frames(src, every=3)]
    # each shard opens its own reader; interleave them to show none shares state
    its = [iter_source_frames(s, every=3) for s in shards]
    parts: list[list[tuple[int, int | None]]] = [[] for _ in its]
    for _ in range(4):
        for k, it in enumerate(its):
            f = next(it, None)
            if f is not None:
                parts[k].append((f.index, f.timestamp_ns))
    assert [p for part in parts for p in part] == whole == [
        (k, T0 + k * 100_000_000) for k in (0, 3, 6, 9)]
    one = list(iter_source_frames(replace(src, frames=(5, 6))))
    assert [f.index for f in one] == [5]
    np.testing.assert_array_equal(one[0].image, make_image(5))


# --- broken bags -----------------------------------------------------------------------------


def test_broken_bags_give_error_frames(tmp_path: Path) -> None:
    good = ten_frames(tmp_path / "g", "ros1")
    data = good.read_bytes()
    mcap = ten_frames(tmp_path / "m", "mcap")
    mcap_file = next(mcap.glob("*.mcap"))
    (tmp_path / "zero.bag").write_bytes(b"")
    (tmp_path / "zero.db3").write_bytes(b"")
    (tmp_path / "zero.mcap").write_bytes(b"")
    (tmp_path / "trunc.bag").write_bytes(data[: len(data) // 2])
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + b"\x00\xff" * 300)
    (tmp_path / "trunc.mcap").write_bytes(mcap_file.read_bytes()[:-200])
    names = ["zero.bag", "zero.db3", "zero.mcap", "trunc.bag", "junk.bag", "trunc.mcap"]
    frames = list(iter_frames([str(tmp_path / n) for n in names] + [str(good)]))
    bad = frames[: len(names)]
    assert [Path(f.source).name for f in bad] == names
    for f in bad:
        assert f.image is None, f.source
        assert f.index == 0
        assert f.error is not None
        assert "cannot open bag" in f.error
    assert [f.index for f in frames[len(names):]] == list(range(10))  # the run went on


def test_a_corrupt_message_gives_one_error_frame(tmp_path: Path) -> None:
    bag = ten_frames(tmp_path, "sqlite3")
    db = next(bag.glob("*.db3"))
    con = sqlite3.connect(db)
    try:
        (topic_id,) = con.execute("SELECT id FROM topics WHERE name = '/cam/image'").fetchone()
        rows = con.execute("SELECT id FROM messages WHERE topic_id = ? ORDER BY timestamp",
                           (topic_id,)).fetchall()
        con.execute("UPDATE messages SET data = ? WHERE id = ?", (b"\x00\x01\x00\x00xx",
                                                                  rows[4][0]))
        con.commit()
    finally:
        con.close()
    frames = frames_of(bag)
    assert [f.index for f in frames] == list(range(10))
    assert [f.index for f in frames if f.error] == [4]
    assert all(f.image is not None for f in frames if f.index != 4)


def test_a_bag_without_image_topics_gives_an_error_frame(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "s", "sqlite3", [
        ("/chatter", "std_msgs/msg/String", T0, TS2.types["std_msgs/msg/String"](data="hi"))])
    (frame,) = frames_of(bag)
    assert frame.error is not None
    assert "no sensor_msgs/Image" in frame.error


# --- camera info -----------------------------------------------------------------------------


@pytest.mark.parametrize("storage", ["ros1", "sqlite3"])
def test_camera_info_topic_undistorts_frames(tmp_path: Path, storage: str) -> None:
    ros1 = storage == "ros1"
    img = grid_image()
    h, w = img.shape[:2]
    D2 = D * 0.5
    bag = write_bag(tmp_path / "ci", storage, [
        ("/cam/image_raw", IMAGE, T0, raw_image(ros1, img, "bgr8", T0)),
        ("/cam/camera_info", INFO, T0 + 10, camera_info(ros1, K, D, w, h)),
        ("/cam/image_raw", IMAGE, T0 + 20, raw_image(ros1, img, "bgr8", T0 + 20)),
        ("/cam/camera_info", INFO, T0 + 30, camera_info(ros1, K, D2, w, h)),
        ("/cam/image_raw", IMAGE, T0 + 40, raw_image(ros1, img, "bgr8", T0 + 40)),
    ])
    f0, f1, f2 = frames_of(bag)
    assert f0.camera is None
    assert not f0.undistorted
    np.testing.assert_array_equal(f0.image, img)
    assert f1.undistorted
    assert f1.camera is not None
    np.testing.assert_allclose(f1.camera.K, K)
    np.testing.assert_array_equal(f1.image, cv2.undistort(img, K, D))
    assert f2.camera is not None
    np.testing.assert_allclose(f2.camera.D, D2)  # the latest info applies
    np.testing.assert_array_equal(f2.image, cv2.undistort(img, K, D2))
    # a camera file given by the user overrides the topic
    yaml = tmp_path / "cam.yaml"
    yaml.write_text(
        f"image_width: {w}\nimage_height: {h}\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
        f"  data: [{', '.join(map(str, K.reshape(-1)))}]\ndistortion_model: plumb_bob\n"
        f"distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n",
        "utf-8")
    for f in frames_of(bag, camera_file=str(yaml)):
        assert not f.undistorted
        np.testing.assert_array_equal(f.image, img)


def test_undistortion_straightens_a_distorted_grid(tmp_path: Path) -> None:
    """Distort a straight grid with D, record it, and check the reader makes lines straight."""
    w, h = 160, 120
    K2 = np.array([[120.0, 0.0, 80.0], [0.0, 120.0, 60.0], [0.0, 0.0, 1.0]])
    D3 = np.array([-0.25, 0.05, 0.0, 0.0, 0.0])
    straight = cv2.GaussianBlur(grid_image(w, h, pitch=16, width=3), (5, 5), 1.5)
    # forward-distort: for each distorted pixel find where it comes from in the ideal image
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(pts, K2, D3, P=K2).reshape(h, w, 2).astype(np.float32)
    distorted = cv2.remap(straight, ideal[..., 0], ideal[..., 1], cv2.INTER_LINEAR)
    bag = write_bag(tmp_path / "g", "mcap", [
        ("/camera_info", INFO, T0, camera_info(False, K2, D3, w, h)),
        ("/image", IMAGE, T0 + 1, raw_image(False, distorted, "bgr8", T0 + 1)),
    ])
    (frame,) = frames_of(bag)
    assert frame.undistorted
    assert frame.image is not None

    def error(img: np.ndarray) -> float:
        return float(np.mean(np.abs(img[20:-20, 20:-20].astype(int) -
                                    straight[20:-20, 20:-20].astype(int))))

    assert error(distorted) > 20.0  # the distortion is strong
    assert error(frame.image) < 0.2 * error(distorted)


def test_camera_info_of_another_size_gives_error_frames(tmp_path: Path) -> None:
    img = make_image()
    bag = write_bag(tmp_path / "s", "sqlite3", [
        ("/camera_info", INFO, T0, camera_info(False, K, D, 640, 480)),
        ("/image", IMAGE, T0 + 1, raw_image(False, img, "bgr8", T0 + 1)),
    ])
    (frame,) = frames_of(bag)
    assert frame.error is not None
    assert "640x480" in frame.error
    assert "80x60" in frame.error
