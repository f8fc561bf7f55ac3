"""``batch trace``: called through ``batch.cli.main`` on image files written in tmp_path."""

from __future__ import annotations

import json
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import pytest
from scipy.spatial import cKDTree

from batch.annotate import FILE_OFFSET
from batch.cli import main
from tests.batch.dm_reader import DATUMARO_SCRIPT, datumaro_python

FloatArray = npt.NDArray[np.float64]
T = np.linspace(0.0, 1.0, 2000)


def loop() -> FloatArray:
    """A cable that crosses itself once."""
    th = 2 * np.pi * T
    return np.stack([80 + 480 * T + 130 * np.sin(th), 330 - 100 * (1 - np.cos(th))], axis=1)


def write(path: Path, img: npt.NDArray[np.uint8]) -> Path:
    assert cv2.imwrite(str(path), img)
    return path


def mask_file(tmp_path: Path, curves: list[FloatArray], width: int = 8) -> Path:
    m = np.zeros((480, 640), np.uint8)
    for c in curves:
        cv2.polylines(m, [np.round(c).astype(np.int32)], False, 255, width)
    return write(tmp_path / "mask.png", m)


def test_mask_json_self_crossing_loop_is_one_path(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    c = loop()
    path = mask_file(tmp_path, [c])
    assert main(["trace", str(path), "--mask", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"paths", "time_ms"}
    assert len(doc["paths"]) == 1
    (p,) = doc["paths"]
    assert set(p) == {"points_px", "length_px", "confidence"}
    pts = np.asarray(p["points_px"], np.float64)
    assert pts.ndim == 2
    assert pts.shape[1] == 2
    d, _ = cKDTree(c).query(pts)
    assert float(d.max()) < 4.0  # x, y in pixels, following the drawn curve
    true_len = float(np.hypot(*np.diff(c, axis=0).T).sum())
    assert abs(p["length_px"] - true_len) / true_len < 0.05
    assert 0.0 <= p["confidence"] <= 1.0
    assert doc["time_ms"] >= 0.0


def test_mask_json_lists_paths_longest_first(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = np.stack([60 + 520 * T, 80 + 320 * T], axis=1)
    b = np.stack([200 + 200 * T, 400 - 300 * T], axis=1)
    path = mask_file(tmp_path, [b, a])
    assert main(["trace", str(path), "--mask", "--json"]) == 0
    lengths = [p["length_px"] for p in json.loads(capsys.readouterr().out)["paths"]]
    assert len(lengths) == 2
    assert lengths[0] > lengths[1]


def _two_cables(values: tuple[object, object], shape: tuple[int, ...],
                dtype: type = np.uint8, background: object = 0) -> npt.NDArray[np.generic]:
    """Draw two crossing cables 14 px wide, each in its own value, on ``background``."""
    img = np.full(shape, background, dtype)
    a = np.stack([60 + 520 * T, 240 + 120 * np.sin(6 * T)], axis=1)
    b = np.stack([320 + 100 * np.sin(5 * T), 30 + 420 * T], axis=1)
    for c, v in zip((a, b), values, strict=True):
        cv2.polylines(img, [np.round(c).astype(np.int32)], False, v, 14)
    return img


MASK_ENCODINGS = {
    "binary": ("mask.png", _two_cables((255, 255), (480, 640))),
    "zero-one": ("mask.png", _two_cables((1, 1), (480, 640))),
    "label map": ("mask.png", _two_cables((1, 2), (480, 640))),
    "16 bit label map": ("mask.png", _two_cables((300, 1200), (480, 640), np.uint16)),
    "16 bit scaled grey": ("mask.png", _two_cables((255 * 257, 128 * 257), (480, 640),
                                                   np.uint16)),
    "16 bit": ("mask.png", _two_cables((65535, 65535), (480, 640), np.uint16)),
    "colour instances": ("mask.png", _two_cables(((0, 0, 255), (255, 0, 0)), (480, 640, 3))),
    "black on white": ("mask.png", _two_cables(((0, 0, 0), (0, 0, 0)), (480, 640, 3),
                                               background=(255, 255, 255))),
    "colours on white": ("mask.png", _two_cables(((0, 0, 255), (255, 0, 0)), (480, 640, 3),
                                                 background=(255, 255, 255))),
    "one colour on grey": ("mask.png", _two_cables(((0, 200, 0), (0, 200, 0)), (480, 640, 3),
                                                   background=(128, 128, 128))),
    "jpeg": ("mask.jpg", _two_cables((255, 255), (480, 640))),
    "dark on light": ("mask.png", _two_cables((0, 0), (480, 640), background=255)),
    "alpha": ("mask.png", _two_cables(((255, 255, 255, 255),) * 2, (480, 640, 4),
                                      background=(255, 255, 255, 0))),
}


@pytest.mark.parametrize("encoding", list(MASK_ENCODINGS))
def test_mask_encodings_give_both_cables(
        encoding: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    name, img = MASK_ENCODINGS[encoding]
    path = tmp_path / name
    assert cv2.imwrite(str(path), img)
    assert main(["trace", str(path), "--mask", "--json"]) == 0
    lengths = [p["length_px"] for p in json.loads(capsys.readouterr().out)["paths"]]
    # the two drawn cables (717 and 547 px along their centrelines), each one path
    assert len(lengths) == 2
    assert lengths[0] == pytest.approx(717, abs=15)
    assert lengths[1] == pytest.approx(547, abs=15)


def test_several_images_one_json_line_each_and_a_bad_one_does_not_stop_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    one = mask_file(tmp_path, [loop()])
    two = write(tmp_path / "two.png", _two_cables((255, 255), (480, 640)))
    bad = tmp_path / "bad.png"
    bad.write_text("not an image")
    assert main(["trace", str(one), str(bad), str(two), "--mask", "--json"]) == 3
    captured = capsys.readouterr()
    docs = [json.loads(line) for line in captured.out.splitlines()]
    assert [d["image"] for d in docs] == [str(one), str(bad), str(two)]
    assert [len(d.get("paths", [])) for d in docs] == [1, 0, 2]
    assert repr(str(bad)) in docs[1]["error"]
    assert repr(str(bad)) in captured.err
    assert main(["trace", str(one), str(two), "--mask"]) == 0
    text = capsys.readouterr().out
    assert f"{one}: 1 path(s)" in text
    assert f"{two}: 2 path(s)" in text


def test_photo_text_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    img = np.full((480, 640, 3), (150, 160, 170), np.uint8)
    cv2.polylines(img, [np.round(loop()).astype(np.int32)], False, (40, 40, 210), 9)
    path = write(tmp_path / "photo.jpg", img)
    assert main(["trace", str(path), "--color", "red"]) == 0
    out = capsys.readouterr().out
    assert "1 path(s)" in out
    assert "length" in out
    assert main(["trace", str(path), "--color", "blue", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["paths"] == []


def test_unreadable_file_is_an_error_naming_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "not-an-image.png"
    bad.write_text("hello")
    assert main(["trace", str(bad), "--mask"]) == 2
    assert repr(str(bad)) in capsys.readouterr().err
    missing = tmp_path / "missing.png"
    assert main(["trace", str(missing)]) == 2
    assert repr(str(missing)) in capsys.readouterr().err


def test_bad_colour_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path / "photo.png", np.zeros((50, 60, 3), np.uint8))
    assert main(["trace", str(path), "--color", "mauve"]) == 2
    assert "'mauve'" in capsys.readouterr().err


def _side_by_side(values: tuple[object, object], shape: tuple[int, ...]
                  ) -> tuple[npt.NDArray[np.generic], list[FloatArray]]:
    """Two 12 px cables that meet, lie touching side by side for 200 px and part again."""
    img = np.zeros(shape, np.uint8)
    x = 40 + 560 * T
    a = np.stack([x, 240 - 120 * np.clip((220 - x) / 180, 0, 1) + 6 + 0 * x], axis=1)
    b = np.stack([x, 240 + 120 * np.clip((x - 420) / 180, 0, 1) - 6
                  + 120 * np.clip((220 - x) / 180, 0, 1)], axis=1)
    for c, v in zip((a, b), values, strict=True):
        cv2.polylines(img, [np.round(c).astype(np.int32)], False, v, 12)
    return img, [a, b]


@pytest.mark.parametrize("encoding", ["label map", "colour instances"])
def test_mask_instances_are_traced_one_by_one(
        encoding: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Lying touching side by side, the two cables are one band in their union, which no
    # tracer separates; their labels (or colours) do.
    values, shape = (((1, 2), (480, 640)) if encoding == "label map"
                     else (((0, 200, 255), (255, 120, 0)), (480, 640, 3)))
    img, cables = _side_by_side(values, shape)
    path = write(tmp_path / "mask.png", img)
    assert main(["trace", str(path), "--mask", "--json"]) == 0
    paths = [np.asarray(p["points_px"]) for p in json.loads(capsys.readouterr().out)["paths"]]
    assert len(paths) == 2
    assert all(_follows(paths, c) for c in cables)
    # traced as one mask, the band is not split right
    binary = (np.asarray(img).reshape(480, 640, -1).max(axis=2) > 0).astype(np.uint8) * 255
    assert main(["trace", str(write(tmp_path / "binary.png", binary)), "--mask", "--json"]) == 0
    union = [np.asarray(p["points_px"]) for p in json.loads(capsys.readouterr().out)["paths"]]
    assert not all(_follows(union, c) for c in cables)


def _follows(paths: list[FloatArray], c: FloatArray) -> bool:
    """Whether one path runs along the curve from end to end (within 6 px, its kinks cut)."""
    return any(cKDTree(c).query(p)[0].max() < 6.0 and cKDTree(p).query(c)[0].max() < 8.0
               for p in paths)



def _traced_to_cvat(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                    ) -> tuple[Path, dict[str, Any]]:
    """Trace two masks in two folders and an unreadable file with --json --cvat; return the
    CVAT file and the JSON documents by image file name.

    The layout is a CVAT task's: ``annotations.xml`` beside the ``images`` folder.
    """
    images = tmp_path / "images"
    (images / "a").mkdir(parents=True)
    (images / "b").mkdir()
    one = mask_file(images / "a", [loop()])
    two = write(images / "b" / "two.png", _two_cables((255, 255), (480, 640)))
    bad = images / "b" / "bad.png"
    bad.write_text("not an image")
    out = tmp_path / "annotations.xml"
    assert main(["trace", str(one), str(bad), str(two), "--mask", "--json",
                 "--cvat", str(out)]) == 3
    docs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    return out, {Path(d["image"]).name: d for d in docs}


def test_cvat_file_holds_every_path_of_every_image_read(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, docs = _traced_to_cvat(tmp_path, capsys)
    images = ET.parse(out).getroot().findall("image")
    # named relative to the images' common folder; the unreadable file is left out
    assert [(i.get("name"), i.get("width"), i.get("height")) for i in images] == [
        ("a/mask.png", "640", "480"), ("b/two.png", "640", "480")]
    for img, name in zip(images, ("mask.png", "two.png"), strict=True):
        lines = img.findall("polyline")
        paths = docs[name]["paths"]
        assert [el.get("label") for el in lines] == ["cable"] * len(paths)
        for el, p in zip(lines, paths, strict=True):
            pts = np.array([xy.split(",") for xy in el.get("points", "").split(";")], float)
            np.testing.assert_allclose(pts - FILE_OFFSET, p["points_px"], atol=0.01)
            conf = {a.get("name"): a.text for a in el.findall("attribute")}["confidence"]
            assert float(conf or "nan") == pytest.approx(p["confidence"], abs=1e-3)


def test_datumaro_reads_the_traced_cvat_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    python = datumaro_python()
    out, _ = _traced_to_cvat(tmp_path, capsys)
    res = subprocess.run([python, "-c", DATUMARO_SCRIPT, str(out)], capture_output=True,
                         text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    items = json.loads(res.stdout.strip().splitlines()[-1])["items"]
    assert {k: [(a["type"], a["label"]) for a in v] for k, v in items.items()} == {
        "a/mask": [("polyline", "cable")], "b/two": [("polyline", "cable")] * 2}
