"""``batch annotate``: CVAT / COCO / Label Studio pre-annotations and their import back.

Round trips run on scenes rendered with ``data.synth``, with their ground truth as the
annotation: ``import(export(truth))`` must give the truth back within rounding (rectangles
within the distance between a perspective quad and the rotated box CVAT stores). Real
readers check the files: pycocotools loads the COCO file, and datumaro (run in the
interpreter named by ``DATUMARO_PYTHON``, or this one when it has datumaro) the CVAT XML.
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from batch.ann_coco import coco_json
from batch.ann_cvat import cvat_xml
from batch.ann_import import import_annotations, read_cvat
from batch.ann_labelstudio import labeling_config, labelstudio_tasks
from batch.annotate import (
    FILE_OFFSET,
    ImageAnn,
    ann_from_truth,
    box_corners,
    detect_frames,
    rotated_box,
)
from batch.cli import main
from data.board import load_board
from data.errors import InputError
from data.synth import render_scene, scene_truth
from routing.encode import encode_path
from routing.graph import build_graph
from tests.batch.dm_reader import DATUMARO_SCRIPT, datumaro_python

BOARD = load_board("nist-atb3")
#: How far (px) a rect's corners may move when stored as a rotated box: a rectangle seen in
#: perspective is not quite a rectangle in the image.
BOX_TOL_PX = 0.6
ROUND_PX = 2e-3
#: datumaro keeps 2 decimals of CVAT coordinates.
DATUMARO_PX = 5e-3 + 1e-4


@pytest.fixture(scope="module")
def scenes(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]]]:
    """Three rendered scenes (tilted camera, with and without tunnels) and their truth."""
    d = tmp_path_factory.mktemp("scenes")
    graph = build_graph(BOARD)
    truths = []
    for k in range(3):
        scene = render_scene(BOARD, np.random.default_rng([7, k]), size=(640, 400),
                             difficulty=0.4, tunnels=k % 2)
        name = f"scene_{k}.jpg"
        (d / "images").mkdir(exist_ok=True)
        (d / "images" / name).write_bytes(scene.jpeg)
        t = scene_truth(scene)
        t["sequence"] = list(encode_path(graph, scene.path_mm).sequence)
        t["image"] = name
        truths.append(t)
    return d, truths


def _anns(truths: list[dict[str, Any]]) -> list[ImageAnn]:
    return [ann_from_truth(t, f"truth[{i}]") for i, t in enumerate(truths)]


def _angle_diff(a: float, b: float, period: float = 180.0) -> float:
    d = (a - b) % period
    return min(d, period - d)


def _assert_truth_close(got: dict[str, Any], want: dict[str, Any], rect_tol: float) -> None:
    assert got["image"] == want["image"]
    assert got["image_size"] == want["image_size"]
    assert got["board"] == want["board"]
    np.testing.assert_allclose(got["board_corners_px"], want["board_corners_px"], atol=ROUND_PX)
    assert [c["id"] for c in got["components"]] == [c["id"] for c in want["components"]]
    for g, w in zip(got["components"], want["components"], strict=True):
        assert (g["kind"], g["shape"], g["tunnel"]) == (w["kind"], w["shape"], w["tunnel"])
        if w["shape"] == "rect":
            np.testing.assert_allclose(g["corners_px"], w["corners_px"], atol=rect_tol)
            np.testing.assert_allclose(g["center_px"], w["center_px"], atol=max(rect_tol, 0.3))
        else:
            np.testing.assert_allclose(g["center_px"], w["center_px"], atol=ROUND_PX)
            np.testing.assert_allclose(g["semi_axes_px"], w["semi_axes_px"], atol=ROUND_PX)
            assert _angle_diff(g["angle_deg"], w["angle_deg"]) < 0.01
        if "entrances_px" in w:
            np.testing.assert_allclose(g["entrances_px"], w["entrances_px"], atol=0.01)
    np.testing.assert_allclose(got["cable"]["centreline_px"], want["cable"]["centreline_px"],
                               atol=ROUND_PX)
    np.testing.assert_allclose(got["cable"]["centreline_mm"], want["cable"]["centreline_mm"],
                               atol=0.02)
    assert got["cable"]["length_mm"] == pytest.approx(want["cable"]["length_mm"], rel=1e-4)
    assert got["sequence"] == want["sequence"]
    np.testing.assert_allclose(got["camera"]["H_mm_to_px"], want["camera"]["H_mm_to_px"],
                               rtol=1e-4, atol=1e-6)


def _imported(out: Path) -> dict[str, dict[str, Any]]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((out / "truth").glob("*.json"))}


# --- geometry --------------------------------------------------------------------------------


@pytest.mark.parametrize("hand", [1, -1])
@pytest.mark.parametrize("angle", [0.0, 33.0, 121.5, 270.0, 359.0])
def test_rotated_box_inverts_box_corners(angle: float, hand: int) -> None:
    corners = box_corners((50.0, 40.0), (30.0, 12.0), angle, hand)
    centre, size, a, h = rotated_box(corners)
    assert h == hand
    np.testing.assert_allclose(centre, (50.0, 40.0), atol=1e-9)
    np.testing.assert_allclose(size, (30.0, 12.0), atol=1e-9)
    assert _angle_diff(a, angle, 360.0) < 1e-9


# --- round trips -------------------------------------------------------------------------------


def test_cvat_round_trip(scenes: tuple[Path, list[dict[str, Any]]], tmp_path: Path) -> None:
    d, truths = scenes
    xml = d / "cvat.xml"
    xml.write_bytes(cvat_xml(_anns(truths)))
    written, warnings = import_annotations(xml, tmp_path)
    assert warnings == []
    assert [p.name for p in written] == [f"scene_{k}.json" for k in range(3)]
    got = _imported(tmp_path)
    for k, want in enumerate(truths):
        _assert_truth_close(got[f"scene_{k}"], want, BOX_TOL_PX)


def test_labelstudio_round_trip_with_a_corrected_annotation(
        scenes: tuple[Path, list[dict[str, Any]]], tmp_path: Path) -> None:
    d, truths = scenes
    tasks = labelstudio_tasks(_anns(truths))
    # a person corrected the first image: Label Studio stores it as an annotation next to
    # the prediction; the newest one not cancelled wins
    first = tasks[0]
    corrected = json.loads(json.dumps(first["predictions"][0]["result"]))
    cable = next(r for r in corrected if r.get("value", {}).get("polygonlabels") == ["cable"])
    cable["value"]["points"] = cable["value"]["points"][::-1]  # redrawn the other way round
    first["annotations"] = [{"result": [], "was_cancelled": True},
                            {"result": corrected, "was_cancelled": False}]
    path = d / "tasks.json"
    path.write_text(json.dumps(tasks))
    written, _warnings = import_annotations(path, tmp_path)
    assert [p.name for p in written] == [f"scene_{k}.json" for k in range(3)]
    got = _imported(tmp_path)
    for k, want in enumerate(truths):
        g = got[f"scene_{k}"]
        if k == 0:  # the corrected cable runs the other way: compare it reversed
            g["cable"]["centreline_px"] = g["cable"]["centreline_px"][::-1]
            g["cable"]["centreline_mm"] = g["cable"]["centreline_mm"][::-1]
            g["sequence"] = g["sequence"][::-1]
        _assert_truth_close(g, want, BOX_TOL_PX)


def test_labelstudio_task_without_regions_takes_the_image_size(
        scenes: tuple[Path, list[dict[str, Any]]], tmp_path: Path) -> None:
    d, truths = scenes
    tasks = labelstudio_tasks(_anns(truths))[:1]
    tasks[0]["predictions"][0]["result"] = [  # a frame the detector failed on, as written
        {"id": "failure", "from_name": "failure", "to_name": "image", "type": "choices",
         "value": {"choices": ["no_cable"]}}]
    path = d / "failed_ls.json"
    path.write_text(json.dumps(tasks))
    written, _ = import_annotations(path, tmp_path)
    (truth,) = [json.loads(p.read_text()) for p in written]
    assert truth["image_size"] == truths[0]["image_size"]  # from the file: no region has it


def test_malformed_labelstudio(scenes: tuple[Path, list[dict[str, Any]]],
                               tmp_path: Path) -> None:
    d, truths = scenes
    tasks = labelstudio_tasks(_anns(truths))
    bad = d / "bad_ls.json"
    t1 = json.loads(json.dumps(tasks))
    comp = t1[1]["predictions"][0]["result"][1]  # the first component's region
    comp["value"][comp["type"]] = ["widget"]
    bad.write_text(json.dumps(t1))
    _expect_error(bad, tmp_path / "o1", "$[1].predictions.result[1]", "'widget'")
    t2 = json.loads(json.dumps(tasks))
    del t2[2]["data"]["image"]
    bad.write_text(json.dumps(t2))
    _expect_error(bad, tmp_path / "o2", "$[2].data.image")
    t3 = json.loads(json.dumps(tasks))
    board = t3[0]["predictions"][0]["result"][0]
    board["value"]["points"] = board["value"]["points"][:3]
    bad.write_text(json.dumps(t3))
    _expect_error(bad, tmp_path / "o3", "$[0].predictions.result[0]", "4 corners")


# pycocotools 2.0.11's mask decoding calls np.array(copy=False) on numpy 2.4 (its own code)
@pytest.mark.filterwarnings(
    "ignore:__array__ implementation doesn't accept a copy keyword:DeprecationWarning")
def test_coco_round_trip_and_pycocotools(scenes: tuple[Path, list[dict[str, Any]]],
                                         tmp_path: Path) -> None:
    from pycocotools.coco import COCO

    d, truths = scenes
    path = d / "coco.json"
    path.write_bytes(coco_json(_anns(truths)))
    coco = COCO(str(path))
    cats = {c["name"]: c for c in coco.loadCats(coco.getCatIds())}
    assert {"board", "cable", "peg", "clip", "guide", "connector", "bridge"} <= set(cats)
    n_points = max(len(t["cable"]["centreline_px"]) for t in truths)
    assert len(cats["cable"]["keypoints"]) == n_points
    for k, t in enumerate(truths):
        img_id = coco.getImgIds()[k]
        assert coco.loadImgs(img_id)[0]["file_name"] == t["image"]
        anns = coco.loadAnns(coco.getAnnIds(imgIds=img_id))
        assert len(anns) == 1 + len(t["components"]) + 1
        comp = next(a for a in anns if a["category_id"] == cats["connector"]["id"])
        mask = coco.annToMask(comp)
        assert mask.shape == (t["image_size"][1], t["image_size"][0])
        assert abs(int(mask.sum()) - comp["area"]) <= 0.5 * comp["area"] + 10
        cable = next(a for a in anns if a["category_id"] == cats["cable"]["id"])
        kps = np.asarray(cable["keypoints"]).reshape(-1, 3)
        assert int((kps[:, 2] == 2).sum()) == len(t["cable"]["centreline_px"])
        np.testing.assert_allclose(kps[kps[:, 2] == 2, :2] - FILE_OFFSET,
                                   t["cable"]["centreline_px"], atol=ROUND_PX)
    import_annotations(path, tmp_path)
    got = _imported(tmp_path)
    for k, want in enumerate(truths):
        _assert_truth_close(got[f"scene_{k}"], want, ROUND_PX)


def test_datumaro_reads_cvat(scenes: tuple[Path, list[dict[str, Any]]]) -> None:
    python = datumaro_python()
    d, truths = scenes
    anns = _anns(truths)
    anns[1] = ImageAnn(anns[1].name, anns[1].size, anns[1].board, anns[1].board_corners_px,
                       anns[1].components, anns[1].centreline_px, anns[1].sequence, 0.5,
                       "ambiguous_cable", "two comparable cables")
    xml = d / "datumaro.xml"
    xml.write_bytes(cvat_xml(anns))
    res = subprocess.run([python, "-c", DATUMARO_SCRIPT, str(xml)], capture_output=True,
                         text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    for ann in anns:
        items = got["items"][Path(ann.name).stem]
        boards = [a for a in items if a["label"] == "board"]
        assert [a["type"] for a in boards] == ["polygon"]
        np.testing.assert_allclose(np.reshape(boards[0]["points"], (-1, 2)) - FILE_OFFSET,
                                   ann.board_corners_px, atol=DATUMARO_PX)
        (cable,) = (a for a in items if a["label"] == "cable")
        assert cable["type"] == "polyline"
        np.testing.assert_allclose(np.reshape(cable["points"], (-1, 2)) - FILE_OFFSET,
                                   ann.centreline_px, atol=DATUMARO_PX)
        assert cable["attributes"]["sequence"] == " ".join(map(str, ann.sequence or ()))
        conf = cable["attributes"]["confidence"]
        assert conf == ("" if ann.confidence is None else pytest.approx(ann.confidence))
        rects = {c.id: c for c in ann.components if c.shape == "rect"}
        boxes = {a["attributes"]["id"]: a for a in items if a["type"] == "rotated_bbox"}
        assert set(boxes) == set(rects)  # each box keeps its own attributes
        for cid, box in boxes.items():
            assert box["label"] == rects[cid].kind
            corners = box_corners((box["box"][0] - FILE_OFFSET, box["box"][1] - FILE_OFFSET),
                                  (box["box"][2], box["box"][3]), box["box"][4], -1)
            np.testing.assert_allclose(corners, rects[cid].corners_px, atol=BOX_TOL_PX)
        tags = [a for a in items if a["type"] == "label"]
        if ann.failure is not None:
            assert [t["label"] for t in tags] == ["detection_failed"]
            assert tags[0]["attributes"]["reason"] == ann.failure
        else:
            assert tags == []


def test_labelstudio_coordinates(scenes: tuple[Path, list[dict[str, Any]]]) -> None:
    _d, truths = scenes
    anns = _anns(truths)
    tasks = labelstudio_tasks(anns, url_prefix="/data/local-files/?d=images/")
    config = labeling_config()
    assert 'name="outline"' in config
    assert 'name="round"' in config
    for ann, task in zip(anns, tasks, strict=True):
        W, H = ann.size
        assert task["data"]["image"] == "/data/local-files/?d=images/" + ann.name
        res = task["predictions"][0]["result"]
        regions = {r["id"]: r for r in res if r["type"] != "textarea"}
        ids = {r["id"]: r["value"]["text"][0] for r in res if r["from_name"] == "component_id"}
        comps = {c.id: c for c in ann.components}
        assert sorted(ids.values()) == sorted(comps)
        for rid, cid in ids.items():
            r, c = regions[rid], comps[cid]
            v = r["value"]
            if c.shape == "rect":
                assert r["type"] == "rectanglelabels"
                assert v["rectanglelabels"] == [c.kind]
                # Label Studio turns the box about its top-left corner (x, y)
                t = math.radians(v["rotation"])
                u, n = np.array([math.cos(t), math.sin(t)]), np.array([-math.sin(t),
                                                                      math.cos(t)])
                tl = np.array([v["x"] * W / 100, v["y"] * H / 100]) - FILE_OFFSET
                w, h = v["width"] * W / 100, v["height"] * H / 100
                box = np.array([tl + h * n, tl + w * u + h * n, tl + w * u, tl])
                np.testing.assert_allclose(box, c.corners_px, atol=BOX_TOL_PX)
            else:
                assert r["type"] == "ellipselabels"
                assert c.semi_axes_px is not None
                np.testing.assert_allclose([v["x"] * W / 100 - FILE_OFFSET,
                                            v["y"] * H / 100 - FILE_OFFSET], c.center_px,
                                           atol=ROUND_PX)
                assert v["radiusX"] * W / 100 == pytest.approx(c.semi_axes_px[0], abs=ROUND_PX)
        (cable,) = (r for r in regions.values() if r["value"].get("polygonlabels") == ["cable"])
        pts = np.array(cable["value"]["points"]) * np.array([W, H]) / 100 - FILE_OFFSET
        np.testing.assert_allclose(pts, ann.centreline_px, atol=ROUND_PX)


# --- the command line ------------------------------------------------------------------------


def test_annotate_cli_with_a_failed_frame(scenes: tuple[Path, list[dict[str, Any]]],
                                          tmp_path: Path) -> None:
    d, _truths = scenes
    inputs = tmp_path / "in"
    inputs.mkdir()
    (inputs / "a.jpg").write_bytes((d / "images" / "scene_0.jpg").read_bytes())
    ok, grey = cv2.imencode(".png", np.full((300, 400, 3), 120, np.uint8))
    assert ok
    (inputs / "grey.png").write_bytes(grey.tobytes())
    out = tmp_path / "out"
    for fmt in ("cvat", "coco", "labelstudio"):
        assert main(["annotate", str(inputs), "--out", str(out), "--format", fmt]) == 0
    assert sorted(p.name for p in (out / "images").iterdir()) == ["a.jpg", "grey.png"]
    anns = {a.name: a for a in read_cvat(out / "annotations.xml")}
    assert set(anns) == {"a.jpg", "grey.png"}
    assert anns["grey.png"].failure is not None
    assert anns["grey.png"].centreline_px is None
    a = anns["a.jpg"]
    if a.failure is None:
        assert a.centreline_px is not None
        assert a.sequence
    assert a.board_corners_px is not None
    assert len(a.components) == len(BOARD.components)
    coco = json.loads((out / "annotations.json").read_text())
    assert [im["file_name"] for im in coco["images"]] == ["a.jpg", "grey.png"]
    assert "failure" in coco["images"][1]
    tasks = json.loads((out / "tasks.json").read_text())
    assert len(tasks) == 2
    assert (out / "labelstudio_config.xml").is_file()
    # the pre-annotation imports as it is
    assert main(["annotate", "--import", str(out / "annotations.xml"), "--out",
                 str(tmp_path / "imp")]) == 0
    assert sorted(p.name for p in (tmp_path / "imp" / "truth").iterdir()) == ["a.json",
                                                                             "grey.json"]


def test_a_failed_frame_keeps_the_layout_of_a_small_board_in_a_large_frame(
        tmp_path: Path) -> None:
    # A 1280 x 720 scene in the middle of a 3840 x 2160 frame, traced for a colour it does not
    # have: the detector finds the board in a crop round it, and the failed frame's
    # annotation keeps that board and its components (it had neither: the partial result was
    # searched for again in the whole frame shrunk to the working size, where the board is
    # too small).
    scene = render_scene(BOARD, np.random.default_rng([7, 0]))
    h, w = scene.image.shape[:2]
    top, left = (2160 - h) // 2, (3840 - w) // 2
    big = cv2.copyMakeBorder(scene.image, top, 2160 - h - top, left, 3840 - w - left,
                             cv2.BORDER_REPLICATE)
    path = tmp_path / "big.png"
    assert cv2.imwrite(str(path), big)
    wrong = "green" if scene.color != "green" else "red"
    (got,) = detect_frames([str(path)], BOARD, color=wrong)
    ann = got.ann
    assert ann.failure is not None
    assert ann.board_corners_px is not None
    truth = np.asarray(scene_truth(scene)["board_corners_px"]) + np.array([left, top], float)
    assert np.abs(ann.board_corners_px - truth).max() < 1.5
    assert all(c.detected for c in ann.components)


# --- bad input --------------------------------------------------------------------------------


def _cvat_file(scenes: tuple[Path, list[dict[str, Any]]]) -> str:
    _d, truths = scenes
    return cvat_xml(_anns(truths)).decode()


def _expect_error(path: Path, out: Path, *needles: str) -> None:
    with pytest.raises(InputError) as info:
        import_annotations(path, out)
    msg = str(info.value)
    assert str(path) in msg
    for n in needles:
        assert n in msg
    assert not (out / "truth").exists()  # nothing half-written


def test_malformed_xml(scenes: tuple[Path, list[dict[str, Any]]], tmp_path: Path) -> None:
    d, _ = scenes
    text = _cvat_file(scenes)
    bad = d / "truncated.xml"
    bad.write_text(text[: len(text) // 2])
    _expect_error(bad, tmp_path / "o1", "not well-formed XML", "line")
    bad.write_text(text.replace('points="', 'points="x', 1))
    _expect_error(bad, tmp_path / "o2", "scene_0.jpg", "<polygon label='board'>", "points")


def test_unknown_label_and_missing_image(scenes: tuple[Path, list[dict[str, Any]]],
                                         tmp_path: Path) -> None:
    d, _ = scenes
    text = _cvat_file(scenes)
    bad = d / "label.xml"
    bad.write_text(text.replace('<polyline label="cable"', '<polyline label="rope"', 1))
    _expect_error(bad, tmp_path / "o1", "unknown label 'rope'", "scene_0.jpg")
    bad.write_text(text.replace('name="scene_2.jpg"', 'name="gone.jpg"'))
    _expect_error(bad, tmp_path / "o2", "'gone.jpg'", "no such image file")
    bad.write_text(text.replace('<attribute name="id">K01</attribute>',
                                '<attribute name="id">K99</attribute>', 1))
    _expect_error(bad, tmp_path / "o3", "'K99'", "no component of this id")
    bad.write_text(text.replace('width="640"', 'width="641"', 1))
    _expect_error(bad, tmp_path / "o4", "640x400", "641x400")


def test_malformed_coco(scenes: tuple[Path, list[dict[str, Any]]], tmp_path: Path) -> None:
    d, truths = scenes
    doc = json.loads(coco_json(_anns(truths)))
    bad = d / "bad.json"
    bad.write_text(json.dumps(doc)[:-40])
    _expect_error(bad, tmp_path / "o1", "not valid JSON")
    doc2 = json.loads(json.dumps(doc))
    doc2["categories"][1]["name"] = "widget"
    bad.write_text(json.dumps(doc2))
    _expect_error(bad, tmp_path / "o2", "unknown label 'widget'", "$.categories[1]")
    doc3 = json.loads(json.dumps(doc))
    doc3["annotations"][5]["image_id"] = 99
    bad.write_text(json.dumps(doc3))
    _expect_error(bad, tmp_path / "o3", "$.annotations[5]", "image_id 99")
    doc4 = json.loads(json.dumps(doc))
    cable_id = next(c["id"] for c in doc4["categories"] if c["name"] == "cable")
    cable = next(a for a in doc4["annotations"] if a["category_id"] == cable_id)
    cable["polyline"] = [1.0, "x"]
    bad.write_text(json.dumps(doc4))
    _expect_error(bad, tmp_path / "o4", ".polyline")


def test_unknown_format(tmp_path: Path) -> None:
    p = tmp_path / "a.txt"
    p.write_text("hello")
    _expect_error(p, tmp_path / "o", "unknown annotation format '.txt'")


def test_bag_frames_are_saved_as_images(scenes: tuple[Path, list[dict[str, Any]]],
                                        tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    d, truths = scenes
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    bag = tmp_path / "run1"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        msgtype = "sensor_msgs/msg/CompressedImage"
        conn = writer.add_connection("/camera/image/compressed", msgtype, typestore=ts)
        for k in range(2):
            jpeg = (d / "images" / f"scene_{k}.jpg").read_bytes()
            t_ns = 1_700_000_000_000_000_000 + k * 10**8
            stamp = T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
            msg = T[msgtype](header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="cam"),
                             format="jpeg", data=np.frombuffer(jpeg, np.uint8))
            writer.write(conn, t_ns, ts.serialize_cdr(msg, msgtype))
    out = tmp_path / "out"
    assert main(["annotate", str(bag), "--out", str(out), "--format", "coco"]) == 0
    doc = json.loads((out / "annotations.json").read_text())
    names = [im["file_name"] for im in doc["images"]]
    assert names == ["run1_000000.jpg", "run1_000001.jpg"]
    for k, name in enumerate(names):
        img = cv2.imread(str(out / "images" / name))
        assert img is not None
        assert [img.shape[1], img.shape[0]] == truths[k]["image_size"]
    import_annotations(out / "annotations.json", tmp_path / "imp")
    assert sorted(p.name for p in (tmp_path / "imp" / "truth").iterdir()) == [
        "run1_000000.json", "run1_000001.json"]
