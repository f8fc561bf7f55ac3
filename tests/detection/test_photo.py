"""Tracing photos without a board: the cables of every colour, and of the table's own hue."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from detection.photo import trace_image, trace_large_mask
from detection.pieces import fill_slits
from tests.detection.drawing import BLUE, RED, T, board, curve, dense, draw

FloatArray = npt.NDArray[np.float64]


def test_trace_image_follows_the_cable() -> None:
    img = board()
    c = curve()
    draw(img, c, RED)
    paths = trace_image(img, "auto")
    assert len(paths) == 1
    d, _ = cKDTree(c).query(paths[0].points_px)
    assert float(d.mean()) < 1.5
    assert trace_image(board(), "red") == []


def _table(bgr: tuple[int, int, int], seed: int = 4) -> npt.NDArray[np.uint8]:
    """A plain table in one colour, lit unevenly from the left, with sensor noise."""
    rng = np.random.default_rng(seed)
    light = 0.75 + 0.35 * np.arange(640) / 640
    img = np.full((480, 640, 3), bgr, np.float64) * light[None, :, None]
    return np.clip(img + rng.normal(0, 5, img.shape), 0, 255).astype(np.uint8)


def _covers(paths: list[FloatArray], c: FloatArray) -> bool:
    """Whether one path follows the 12 px wide curve from end to end.

    Within 1.5 px on average and 7 px at most (the drawn line's round caps reach 6 px past
    the curve's ends), and no point of the curve farther than 8 px from it.
    """
    for p in paths:
        d_path, _ = cKDTree(c).query(p)
        d_curve, _ = cKDTree(p).query(c)
        if d_path.mean() < 1.5 and d_path.max() < 7.0 and d_curve.max() < 8.0:
            return True
    return False


def test_trace_image_traces_cables_of_several_colours() -> None:
    # Three cables crossing one another: each colour is traced on its own, and the red one's
    # short stretch between the two crossing over it is kept.
    img = _table((150, 150, 150))
    curves = [np.stack([60 + 520 * T, 240 + 120 * np.sin(6 * T)], axis=1),
              np.stack([320 + 100 * np.sin(5 * T), 30 + 420 * T], axis=1),
              np.stack([80 + 480 * T, 60 + 380 * T ** 2], axis=1)]
    for c, bgr in zip(curves, [RED, BLUE, (40, 160, 40)], strict=True):
        draw(img, c, bgr, width=12)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 3
    assert all(_covers(paths, c) for c in curves)
    assert len(trace_image(img, "blue")) == 1


def test_trace_image_finds_a_cable_of_the_tables_hue() -> None:
    # An orange cable on a brown table: the orange class takes in the whole table, so the
    # cable is found by its colour standing out of the table's.
    img = _table((80, 120, 160))
    c = curve()
    draw(img, c, (0, 120, 255), width=12)
    assert trace_image(img, "orange") == []
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 1
    assert _covers(paths, c)


def _big_photo(scale: int, width: int) -> tuple[npt.NDArray[np.uint8], list[FloatArray]]:
    """Three cables crossing on a grey table, drawn ``scale`` times the 640 x 480 size."""
    img = _table((150, 150, 150))
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    curves = [scale * np.stack([60 + 520 * T, 240 + 120 * np.sin(6 * T)], axis=1),
              scale * np.stack([320 + 100 * np.sin(5 * T), 30 + 420 * T], axis=1),
              scale * np.stack([80 + 480 * T, 60 + 380 * T ** 2], axis=1)]
    for c, bgr in zip(curves, [RED, BLUE, (40, 160, 40)], strict=True):
        draw(img, c, bgr, width=width)
    return img, curves


def test_a_large_photo_is_traced_at_the_working_size_in_its_own_pixels() -> None:
    # 3840 x 2880 (11 MP, 4-6 s at full size) is traced at 1280 x 960; the paths are in the
    # photo's pixels, within a pixel of the 30 px wide cables on average (0.93 px, with
    # pixel centres mapped as the resize puts them; scaled only by the size, 1.19 px).
    img, curves = _big_photo(6, 30)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 3
    errors = [min(float(cKDTree(c).query(p)[0].mean()) for p in paths) for c in curves]
    assert np.mean(errors) < 1.0
    assert max(errors) < 1.5
    for c in curves:
        assert min(float(cKDTree(p).query(c)[0].max()) for p in paths) < 4.0


def test_cables_too_thin_at_the_working_size_are_traced_at_the_photos_own() -> None:
    # 3 px wide in a 2560 x 1920 photo: 1.5 px at the working size, where no cable is found.
    img, curves = _big_photo(4, 3)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 3
    assert all(_covers(paths, c) for c in curves)


def test_a_large_mask_is_traced_shrunk_in_its_own_pixels() -> None:
    # A 3840 x 2880 mask of three crossing 30 px cables (1.2 s at full size here) is traced
    # at 1280 x 960: one path per cable, within a pixel of it in the mask's own pixels.
    img, curves = _big_photo(6, 30)
    mask = np.zeros(img.shape[:2], np.uint8)
    for c in curves:
        cv2.polylines(mask, [np.round(c).astype(np.int32)], False, 1, 30)
    paths = [p.points_px for p in trace_large_mask(mask > 0)]
    assert len(paths) == 3
    for c in curves:
        assert min(float(cKDTree(c).query(p)[0].mean()) for p in paths) < 1.0
        assert min(float(cKDTree(p).query(c)[0].max()) for p in paths) < 4.0


def test_a_shiny_cables_highlight_does_not_split_it() -> None:
    # A black cable with a bright specular stripe along its middle: the black class is two
    # strips with a slit between them (two paths, one each side, before the slits were
    # filled).
    img = _table((150, 150, 150))
    c = curve()
    draw(img, c, (30, 30, 30), width=12)
    cv2.polylines(img, [np.round(c[40:-40]).astype(np.int32)], False, (200, 200, 200), 2,
                  cv2.LINE_AA)
    paths = [p.points_px for p in trace_image(cv2.GaussianBlur(img, (0, 0), 0.7), "auto")]
    assert len(paths) == 1
    assert _covers(paths, c)


def test_fill_slits_keeps_a_loops_eye_and_the_table_between_two_cables() -> None:
    def line(pts: FloatArray, width: int, value: int, out: npt.NDArray[np.uint8]) -> None:
        cv2.polylines(out, [np.round(pts).astype(np.int32)], False, value, width)

    c = curve()
    slit = np.zeros((480, 640), np.uint8)
    line(c, 12, 1, slit)
    line(c[40:-40], 3, 0, slit)  # a highlight's slit
    along = np.round(c[40:-40:50]).astype(np.int64)
    assert not (slit > 0)[along[:, 1], along[:, 0]].any()
    assert fill_slits(slit > 0)[along[:, 1], along[:, 0]].all()
    # A loop with a narrow eye (7 x 21 px), and two cables crossing twice, up to 8 px apart
    # between: holes, but not slits.
    th = 2 * np.pi * np.clip((T - 0.4) / 0.2, 0, 1)
    loop = np.stack([80 + 480 * T + 30 * np.sin(th), 270 - 30 * np.cos(th)], axis=1)
    base = np.stack([70 + 500 * T, 240 + 40 * np.sin(2 * np.pi * T)], axis=1)
    lens = np.stack([0 * T, 10 * np.sin(np.pi * (T - 0.2) / 0.6)], axis=1)
    for cables in ([loop], [base + lens, base - lens]):
        mask = np.zeros((480, 640), np.uint8)
        for cable in cables:
            line(cable, 12, 1, mask)
        _, labels, stats, _ = cv2.connectedComponentsWithStats(1 - mask, connectivity=4)
        holes = [k for k in range(2, len(stats)) if stats[k, cv2.CC_STAT_AREA] >= 50]
        assert holes  # (and the drawing's pinholes, which are filled)
        filled = fill_slits(mask > 0)
        assert not any(filled[labels == k].any() for k in holes)


def test_trace_image_takes_a_close_up_of_a_thick_cable() -> None:
    # 44 px wide in a 640x480 photo (9 % of its smaller side): a close-up, not a blob.
    img = _table((150, 150, 150))
    c = np.stack([40 + 560 * T, 240 + 60 * np.sin(2 * np.pi * T)], axis=1)
    draw(img, c, BLUE, width=44)
    for colour in ("blue", "auto"):
        paths = [p.points_px for p in trace_image(img, colour)]
        assert len(paths) == 1, colour
        d, _ = cKDTree(c).query(paths[0])
        assert float(d.mean()) < 3.0, colour


def test_a_warm_cable_on_a_brown_table_is_traced_by_its_colour() -> None:
    # Yellow's loose window (shaded stretches) takes in the brown table round the cable:
    # grown by it the mask is three times the cable, so the cable's own class is kept.
    img = _table((95, 125, 160))
    c = curve()
    draw(img, c, (30, 170, 230), width=14)
    paths = [p.points_px for p in trace_image(img, "yellow")]
    assert len(paths) == 1
    d, _ = cKDTree(c).query(paths[0])
    assert float(d.mean()) < 1.5


def test_a_short_thick_cable_with_a_loop_is_no_blob() -> None:
    # 24 px wide, leaving the photo on the left and curling round once: its hull is 1.9
    # times its area, under the board pipeline's 2 (a board with holes is not hollow).
    img = _table((150, 150, 150))
    s = np.linspace(0.0, 1.0, 2000)
    th = 2 * np.pi * np.clip((s - 0.4) / 0.5, 0.0, 1.0)
    c = np.stack([-20 + 220 * s + 70 * np.sin(th), 200 + 60 * s - 70 * (1 - np.cos(th))],
                 axis=1)
    draw(img, c, (40, 150, 40), width=24)
    paths = trace_image(img, "green")
    assert len(paths) == 1
    d, _ = cKDTree(paths[0].points_px).query(c[c[:, 0] >= 0])
    assert float(np.percentile(d, 97)) < 6.0


def test_a_cable_under_a_wide_one_of_another_colour_is_one_path() -> None:
    # The blue cable, 44 px wide, crosses over the red one at about 30 degrees: red's own
    # mask is cut by a gap of about 90 px, longer than the tracer bridges over background;
    # blue's pixels may hide it.
    img = _table((150, 150, 150))
    red = np.stack([40 + 560 * T, 240 + 30 * np.sin(2 * np.pi * T)], axis=1)
    blue = np.stack([60 + 520 * T, 90 + 300 * T], axis=1)
    draw(img, red, RED, width=12)
    draw(img, blue, BLUE, width=44)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 2
    assert _covers(paths, red)


def test_a_cable_cut_short_by_four_others_over_it_is_found() -> None:
    # The green cable lies under four cables of other colours, 90 px apart: in its colour
    # class it is five pieces at most 5 widths long, none cable-like alone.
    img = _table((150, 150, 150))
    green = np.stack([320 + 20 * np.sin(3 * T), 480 * T], axis=1)
    over = [np.stack([40 + 560 * T, y + 15 * np.sin(4 * T)], axis=1)
            for y in (95, 185, 275, 365)]
    draw(img, green, (40, 150, 40), width=20)
    for c, bgr in zip(over, [RED, BLUE, (30, 170, 230), (150, 50, 140)], strict=True):
        draw(img, c, bgr, width=24)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 5
    assert _covers(paths, green)


def test_a_white_board_with_holes_is_no_cable() -> None:
    # A white board frame, 420 x 330 px with 40 holes, on a dark table: thin bars round
    # holes, with a hull 1.3-1.5 times its area; a cable's loops leave it a hole or two.
    img = _table((60, 60, 65))
    cv2.rectangle(img, (110, 75), (530, 405), (235, 235, 235), -1)
    for x in range(140, 520, 48):
        for y in range(105, 400, 60):
            cv2.rectangle(img, (x, y), (x + 30, y + 38), (60, 60, 65), -1)
    assert trace_image(img, "auto") == []


# A red cable turning under a wider blue one along a shallow stretch (bench/trace.py
# --photo --mixed, 640x480 seed 0, the 2-3 group's scene 2, simplified to 1 px).
TURNS_UNDER = [[40, 292], [66, 307], [89, 317], [110, 325], [131, 328], [151, 329], [171, 325],
               [188, 319], [204, 309], [215, 299], [225, 287], [232, 273], [238, 257],
               [244, 226], [247, 156], [251, 138], [257, 122], [267, 106], [280, 93], [295, 84],
               [313, 80], [331, 81], [349, 86], [364, 97], [378, 112], [387, 127], [394, 144],
               [417, 219], [425, 235], [434, 250]]
OVER_IT = [[0, 241], [63, 276], [92, 289], [123, 298], [153, 301], [170, 300], [185, 296],
           [201, 291], [217, 283], [245, 264], [292, 222], [312, 206], [336, 193], [362, 185],
           [378, 183], [394, 183], [410, 185], [425, 190], [456, 205], [496, 233]]


def test_a_cable_turning_under_one_of_another_colour_comes_back_whole() -> None:
    img = _table((150, 150, 150))
    red, blue = dense(TURNS_UNDER), dense(OVER_IT)
    draw(img, red, RED, width=16)
    draw(img, blue, BLUE, width=24)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 2  # three before: the red cable in two pieces
    for c, tol in ((red, 8.0), (blue, 12.0)):  # half a width: bench/trace.py's test
        assert any(np.mean(cKDTree(c).query(p)[0] <= tol) >= 0.97
                   and np.mean(cKDTree(p).query(c)[0] <= tol) >= 0.97 for p in paths)


def test_a_cable_under_a_clip_standing_out_of_the_table_is_one_path() -> None:
    # A dark clip, 70 px along the cable, lies over it: the gap is longer than the tracer
    # bridges over the table, but the clip stands out of the table and may hide the cable
    # (as a tunnel on a task board does), by a named colour and by ``auto`` alike.
    img = _table((150, 150, 150))
    red = np.stack([40 + 560 * T, 240 + 40 * np.sin(2 * np.pi * T)], axis=1)
    draw(img, red, RED, width=10)
    clip = cv2.boxPoints(((320.0, 240.0), (70.0, 28.0), -24.0))
    cv2.fillPoly(img, [np.round(clip).astype(np.int32)], (60, 60, 60))
    for color in ("red", "auto"):
        paths = [p.points_px for p in trace_image(img, color)]
        assert len(paths) == 1, color
        seen = red[np.hypot(red[:, 0] - 320, red[:, 1] - 240) > 40]
        d, _ = cKDTree(paths[0]).query(seen)
        assert float(d.max()) < 6.0, color


def test_a_short_block_of_the_cables_colour_is_no_cable() -> None:
    # A red clip, 3.5 times as long as wide, beside a red cable: a short piece of a cable's
    # colour is kept only where it ends at another colour's cable (the stretch of a cable
    # between two crossing over it), not on its own.
    img = _table((150, 150, 150))
    red = np.stack([40 + 560 * T, 300 + 40 * np.sin(2 * np.pi * T)], axis=1)
    draw(img, red, RED, width=10)
    clip = cv2.boxPoints(((320.0, 120.0), (56.0, 16.0), 20.0))
    cv2.fillPoly(img, [np.round(clip).astype(np.int32)], RED)
    paths = [p.points_px for p in trace_image(img, "auto")]
    assert len(paths) == 1
    assert _covers(paths, red)
