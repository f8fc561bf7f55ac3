"""Image inputs, source listing and camera files: real files written in tmp_path."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from batch.camera import DistortionModel, load_camera_file
from batch.inputs import Source, SourceKind, iter_frames, list_sources
from data.errors import InputError

K = np.array([[100.0, 0.0, 40.0], [0.0, 100.0, 30.0], [0.0, 0.0, 1.0]])
D = np.array([-0.2, 0.05, 0.001, 0.0, 0.0])


def picture(seed: int = 0, w: int = 80, h: int = 60) -> np.ndarray:
    """Return an (h, w, 3) uint8 BGR picture: smooth colours with a few shapes."""
    ys, xs = np.mgrid[0:h, 0:w]
    img = np.stack([xs * 3 % 256, ys * 4 % 256, (xs + ys + seed * 40) % 256], axis=2)
    img = img.astype(np.uint8)
    cv2.circle(img, (w // 2, h // 2), 12, (20, 200, 60), -1)
    return img


def write(path: Path, img: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), img)
    return path


def camera_yaml(path: Path, w: int = 80, h: int = 60, model: str = "plumb_bob",
                d: str = "[-0.2, 0.05, 0.001, 0.0, 0.0]", k: str | None = None) -> Path:
    k = k or f"[{', '.join(str(v) for v in K.reshape(-1))}]"
    path.write_text(
        f"image_width: {w}\nimage_height: {h}\ncamera_name: test\ncamera_matrix:\n"
        f"  rows: 3\n  cols: 3\n  data: {k}\ndistortion_model: {model}\n"
        f"distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: {d}\n"
        "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
        , "utf-8")
    return path


# --- images ----------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".png", ".bmp", ".tif", ".tiff"])
def test_lossless_formats_round_trip(tmp_path: Path, suffix: str) -> None:
    img = picture()
    (frame,) = iter_frames([str(write(tmp_path / f"a{suffix}", img))])
    assert frame.error is None
    assert frame.index == 0
    assert frame.timestamp_ns is None
    np.testing.assert_array_equal(frame.image, img)


def test_jpeg_grey_and_16_bit_images(tmp_path: Path) -> None:
    img = picture()
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    write(tmp_path / "a.jpg", img)
    write(tmp_path / "b.png", grey)
    write(tmp_path / "c.png", grey.astype(np.uint16) * 257)
    jpg, g8, g16 = iter_frames([str(tmp_path)])
    assert jpg.image is not None
    assert jpg.image.shape == img.shape
    assert np.mean(np.abs(jpg.image.astype(int) - img.astype(int))) < 10
    for f in (g8, g16):
        assert f.image is not None
        assert f.image.shape == (60, 80, 3)
        assert f.image.dtype == np.uint8
        np.testing.assert_array_equal(f.image[..., 0], grey)


def test_bad_files_give_error_frames_and_the_run_goes_on(tmp_path: Path) -> None:
    img = picture()
    good = write(tmp_path / "z_good.png", img)
    png = good.read_bytes()
    ok, jpg = cv2.imencode(".jpg", img)
    assert ok
    (tmp_path / "empty.png").write_bytes(b"")
    (tmp_path / "trunc.png").write_bytes(png[: len(png) // 2])
    (tmp_path / "trunc.jpg").write_bytes(jpg.tobytes()[: jpg.size // 2])
    (tmp_path / "junk.jpeg").write_bytes(b"\x00not an image at all" * 20)
    (tmp_path / "notes.txt").write_text("hello", "utf-8")
    (tmp_path / "pretend.bmp").write_text("BM but not really", "utf-8")
    frames = list(iter_frames([str(tmp_path)]))
    names = [Path(f.source).name for f in frames]
    assert names == sorted(names)
    by_name = {Path(f.source).name: f for f in frames}
    for name in ("empty.png", "trunc.png", "trunc.jpg", "junk.jpeg", "notes.txt",
                 "pretend.bmp"):
        f = by_name[name]
        assert f.image is None, name
        assert f.error, name
        assert not f.ok
    assert "zero bytes" in (by_name["empty.png"].error or "")
    assert "truncated JPEG" in (by_name["trunc.jpg"].error or "")
    assert "not an image or a bag: .txt" in (by_name["notes.txt"].error or "")
    assert by_name["z_good.png"].ok


def test_missing_path_is_an_input_error(tmp_path: Path) -> None:
    write(tmp_path / "a.png", picture())
    with pytest.raises(InputError, match=r"nope\.png"):
        list_sources([str(tmp_path / "a.png"), str(tmp_path / "nope.png")])
    with pytest.raises(InputError, match="matches no file"):
        list_sources([str(tmp_path / "*.jpg")])


# --- listing ---------------------------------------------------------------------------------


def test_directories_recursively_sorted_globs_and_bags(tmp_path: Path) -> None:
    img = picture()
    for rel in ("b/2.png", "b/10.png", "a/x/1.jpg", "a/0.bmp", "c.tiff", ".hidden.png"):
        write(tmp_path / rel, img)
    (tmp_path / "bags" / "r2").mkdir(parents=True)
    (tmp_path / "bags" / "r2" / "metadata.yaml").write_text("x", "utf-8")
    (tmp_path / "bags" / "r2" / "r2_0.db3").write_bytes(b"")
    (tmp_path / "bags" / "one.bag").write_bytes(b"")
    (tmp_path / "bags" / "bare.MCAP").write_bytes(b"")
    rels = [str(Path(s.path).relative_to(tmp_path)) for s in list_sources([str(tmp_path)])]
    assert rels == ["a/0.bmp", "a/x/1.jpg", "b/10.png", "b/2.png", "bags/bare.MCAP",
                    "bags/one.bag", "bags/r2", "c.tiff"]
    kinds = {Path(s.path).name: s.kind for s in list_sources([str(tmp_path / "bags")])}
    assert kinds == {"bare.MCAP": SourceKind.BAG, "one.bag": SourceKind.BAG,
                     "r2": SourceKind.BAG}
    globbed = list_sources([str(tmp_path / "b" / "*.png"), str(tmp_path / "**" / "1.jpg")])
    assert [Path(s.path).name for s in globbed] == ["10.png", "2.png", "1.jpg"]
    # the same file twice is listed once
    twice = list_sources([str(tmp_path / "c.tiff"), str(tmp_path / "." / "c.tiff")])
    assert twice == [Source(str(tmp_path / "c.tiff"), SourceKind.IMAGE)]


# --- camera files ----------------------------------------------------------------------------


def test_camera_file_undistorts_image_frames(tmp_path: Path) -> None:
    img = picture()
    path = write(tmp_path / "a.png", img)
    cal = load_camera_file(camera_yaml(tmp_path / "cam.yaml"))
    assert (cal.width, cal.height, cal.model) == (80, 60, DistortionModel.PLUMB_BOB)
    np.testing.assert_allclose(cal.K, K)
    np.testing.assert_allclose(cal.D, D)
    (frame,) = iter_frames([str(path)], camera_file=str(tmp_path / "cam.yaml"))
    assert frame.undistorted
    assert frame.camera is not None
    np.testing.assert_array_equal(frame.image, cv2.undistort(img, K, D))
    (plain,) = iter_frames([str(path)])
    assert not plain.undistorted
    assert plain.camera is None
    np.testing.assert_array_equal(plain.image, img)


def test_camera_file_of_another_size_gives_an_error_frame(tmp_path: Path) -> None:
    path = write(tmp_path / "a.png", picture())
    yaml = camera_yaml(tmp_path / "cam.yaml", w=640, h=480)
    (frame,) = iter_frames([str(path)], camera_file=str(yaml))
    assert frame.image is None
    assert frame.error is not None
    assert "640x480" in frame.error


def test_equidistant_camera_file(tmp_path: Path) -> None:
    img = picture()
    path = write(tmp_path / "a.png", img)
    yaml = camera_yaml(tmp_path / "fish.yaml", model="equidistant",
                       d="[0.1, -0.05, 0.01, 0.0]").read_text("utf-8")
    (tmp_path / "fish.yaml").write_text(yaml.replace("cols: 5", "cols: 4"), "utf-8")
    (frame,) = iter_frames([str(path)], camera_file=str(tmp_path / "fish.yaml"))
    Dk = np.array([0.1, -0.05, 0.01, 0.0])
    m1, m2 = cv2.fisheye.initUndistortRectifyMap(K, Dk, np.eye(3), K, (80, 60), cv2.CV_16SC2)
    np.testing.assert_array_equal(frame.image, cv2.remap(img, m1, m2, cv2.INTER_LINEAR))


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"model": "kannala"}, "distortion_model"),
    ({"d": "[0.1, 0.2]"}, "distortion_coefficients.data"),
    ({"d": "[0.1, .nan, 0, 0, 0]"}, r"distortion_coefficients.data\[1\]"),
    ({"k": "[1, 2, 3]"}, "camera_matrix.data"),
    ({"k": "[0, 0, 40, 0, 100, 30, 0, 0, 1]"}, "camera_matrix"),
    ({"w": -5}, "image_width"),
])
def test_bad_camera_files_name_the_field(tmp_path: Path, kwargs: dict[str, object],
                                         field: str) -> None:
    yaml = camera_yaml(tmp_path / "cam.yaml", **kwargs)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=rf"cam.yaml: {field}"):
        load_camera_file(yaml)


def test_unreadable_camera_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_width: [1, 2\n", "utf-8")
    with pytest.raises(InputError, match=r"bad\.yaml: bad YAML"):
        load_camera_file(bad)
    (tmp_path / "missing.yaml").write_text("image_width: 80\nimage_height: 60\n", "utf-8")
    with pytest.raises(InputError, match="missing field 'camera_matrix'"):
        load_camera_file(tmp_path / "missing.yaml")
    with pytest.raises(InputError, match=r"nope\.yaml"):
        list(iter_frames([str(tmp_path)], camera_file=str(tmp_path / "nope.yaml")))
