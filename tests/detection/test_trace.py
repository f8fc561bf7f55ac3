"""Tracing rendered masks of known curves: one path per cable, straight through crossings."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pytest
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from data.types import Centreline
from detection import gaps
from detection.bending import path_bending, turn_cost
from detection.skeleton import build_graph
from detection.thinning import clean_mask, skeletonise
from detection.trace import PHOTO_MASKS, trace_mask

FloatArray = npt.NDArray[np.float64]
T = np.linspace(0.0, 1.0, 2000)
MASKS = Path(__file__).parent / "masks"


def sine() -> FloatArray:
    return np.stack([60 + 500 * T, 240 + 80 * np.sin(2 * np.pi * 1.2 * T)], axis=1)


def loop() -> FloatArray:
    """A curve that crosses itself once, at some 80 degrees (see ``self_crossing``)."""
    th = 2 * np.pi * T
    return np.stack([80 + 480 * T + 130 * np.sin(th), 330 - 100 * (1 - np.cos(th))], axis=1)


def self_crossing(c: FloatArray) -> FloatArray:
    """Return where a curve crosses itself: its closest pair of points far apart along it."""
    half = len(c) // 2
    d, j = cKDTree(c[half:]).query(c[: half - 200])
    i = int(np.argmin(d))
    out: FloatArray = 0.5 * (c[i] + c[half + j[i]])
    return out


def line(x0: float, y0: float, x1: float, y1: float, bow: float = 0.0) -> FloatArray:
    """A straight segment, bowed sideways by ``bow`` px at its middle."""
    p = np.stack([x0 + (x1 - x0) * T, y0 + (y1 - y0) * T], axis=1)
    n = np.array([-(y1 - y0), x1 - x0]) / np.hypot(x1 - x0, y1 - y0)
    out: FloatArray = p + bow * np.sin(np.pi * T)[:, None] * n
    return out


def render(curves: list[FloatArray], width: int, shape: tuple[int, int] = (480, 640)) -> (
        npt.NDArray[np.uint8]):
    m = np.zeros(shape, np.uint8)
    for c in curves:
        cv2.polylines(m, [np.round(c).astype(np.int32)], False, 255, width)
    return m


def length(c: FloatArray) -> float:
    return float(np.hypot(*np.diff(c, axis=0).T).sum())


def dist_to(curve: FloatArray, pts: FloatArray) -> FloatArray:
    d, _ = cKDTree(curve).query(pts)
    out: FloatArray = d
    return out


def covers(path: Centreline, curve: FloatArray, tol: float) -> bool:
    """Return whether the path follows the curve end to end (both ways within ``tol``)."""
    there = np.mean(dist_to(curve, path.points_px) <= tol)
    back = np.mean(dist_to(path.points_px, curve) <= tol)
    return bool(there >= 0.97 and back >= 0.97)


def assert_one_each(paths: list[Centreline], curves: list[FloatArray], tol: float) -> None:
    assert len(paths) == len(curves), [p.length_px for p in paths]
    for c in curves:
        assert sum(covers(p, c, tol) for p in paths) == 1


@pytest.mark.parametrize("width", [3, 8, 15, 25])
def test_single_curve_length_and_distance(width: int) -> None:
    c = sine()
    paths = trace_mask(render([c], width))
    assert len(paths) == 1
    p = paths[0]
    assert abs(p.length_px - length(c)) / length(c) < 0.05
    assert float(dist_to(c, p.points_px).mean()) < 1.0
    assert covers(p, c, max(2.0, width / 2))


def test_centreline_record() -> None:
    c = sine()
    (p,) = trace_mask(render([c], 6) > 0)  # bool masks as well as uint8
    assert p.points_px.dtype == np.float64
    assert p.points_px.shape[1] == 2
    assert p.points_mm is None
    assert p.length_mm is None
    assert 0.0 <= p.confidence <= 1.0
    # x is the column: the path runs from x = 60 to x = 560, within the 640-wide frame.
    ends = sorted([p.points_px[0, 0], p.points_px[-1, 0]])
    assert ends[0] == pytest.approx(60, abs=4)
    assert ends[1] == pytest.approx(560, abs=4)
    seg = np.diff(p.points_px, axis=0)
    assert float(np.hypot(*seg.T).max()) < 2.5  # ordered: consecutive points are neighbours


@pytest.mark.parametrize("width", [4, 10, 18])
def test_self_crossing_loop_is_one_path_through_the_crossing(width: int) -> None:
    c = loop()
    paths = trace_mask(render([c], width))
    assert len(paths) == 1
    p = paths[0]
    assert covers(p, c, max(3.0, width / 2))
    assert abs(p.length_px - length(c)) / length(c) < 0.05
    # The path passes the crossing twice: two separate runs of points near it.
    near = np.hypot(*(p.points_px - self_crossing(c)).T) < 6
    runs = np.count_nonzero(np.diff(near.astype(np.int8)) == 1) + int(near[0])
    assert runs == 2


@pytest.mark.parametrize("width", [3, 8, 16, 25])
def test_x_crossing_gives_two_straight_paths(width: int) -> None:
    a = line(60, 80, 580, 400, bow=20)
    b = line(60, 400, 580, 80, bow=-30)
    paths = trace_mask(render([a, b], width))
    assert_one_each(paths, [a, b], max(3.0, width / 2))


@pytest.mark.parametrize("angle_deg", [25, 45, 90])
def test_crossing_angles(angle_deg: float) -> None:
    t = np.deg2rad(angle_deg)
    a = line(100, 240, 540, 240)
    b = line(320 - 220 * np.cos(t), 240 - 220 * np.sin(t), 320 + 220 * np.cos(t),
             240 + 220 * np.sin(t))
    paths = trace_mask(render([a, b], 8))
    assert_one_each(paths, [a, b], 4.0)


def test_three_cables_two_crossings() -> None:
    a = line(40, 100, 600, 120, bow=15)
    b = line(40, 380, 600, 360, bow=-15)
    c = line(200, 20, 420, 460, bow=40)
    paths = trace_mask(render([a, b, c], 7))
    assert_one_each(paths, [a, b, c], 4.0)


def test_three_cables_crossing_near_one_point() -> None:
    a = line(60, 80, 580, 400)
    b = line(60, 400, 580, 80, bow=-30)
    c = line(320, 40, 320, 440, bow=40)
    paths = trace_mask(render([a, b, c], 8))
    assert_one_each(paths, [a, b, c], 4.0)


def test_touching_cables_stay_separate() -> None:
    w = 8
    a = np.stack([60 + 520 * T, 200 - 120 * (2 * T - 1) ** 2 + 120], axis=1)  # dips to y 320
    b = np.stack([60 + 520 * T, 330 + w + 120 * (2 * T - 1) ** 2 - 120], axis=1)
    m = render([a, b], w)
    n, _ = cv2.connectedComponents(m)
    assert n == 2  # the two cables touch: one component
    paths = trace_mask(m)
    assert_one_each(paths, [a, b], 4.0)


@pytest.mark.parametrize("gap", [8, 20, 35])
def test_gap_is_bridged(gap: int) -> None:
    c = sine()
    m = render([c], 7)
    x_gap = 300
    m[:, x_gap : x_gap + gap] = 0
    paths = trace_mask(m)
    assert len(paths) == 1
    assert covers(paths[0], c, 4.0)
    assert paths[0].confidence < 1.0


def test_separate_cables_are_not_bridged() -> None:
    a = line(60, 100, 300, 100)
    b = line(330, 300, 580, 300)  # 30 px beyond a's end in x, but 200 px away
    c = line(60, 200, 300, 200)
    d = line(320, 260, 560, 400)  # starts 20 px away at 35 degrees off: not a continuation
    paths = trace_mask(render([a, b, c, d], 6))
    assert_one_each(paths, [a, b, c, d], 3.0)


def _crossing(angle_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return a horizontal cable, one crossing it at (320, 240) at ``angle_deg``, and the
    crossing one's unit direction."""
    th = np.radians(angle_deg)
    u = np.array([np.cos(th), np.sin(th)])
    b = line(*(np.array([320, 240]) - 300 * u), *(np.array([320, 240]) + 300 * u))
    return line(60, 240, 580, 240), b, u


@pytest.mark.parametrize(("angle_deg", "side", "width"),
                         [(20, -1.0, 12), (30, 1.0, 12), (40, -1.0, 12), (40, 1.0, 16),
                          (50, -1.0, 16)])
def test_cable_hidden_beside_a_crossing_is_bridged_through_the_other(
        angle_deg: float, side: float, width: int) -> None:
    # A disc hides cable b 30 px from where it crosses a: one half ends at the disc, the
    # other comes out of the gap inside a's band, so the gap's chord runs mostly on the mask.
    a, b, u = _crossing(angle_deg)
    m = render([a, b], width)
    disc = np.round(np.array([320, 240]) + side * 30 * u).astype(int)
    cv2.circle(m, (int(disc[0]), int(disc[1])), int(1.1 * width), 0, -1)
    paths = trace_mask(m)
    for c in (a, b):
        assert any(covers(p, c, width / 2) for p in paths)


@pytest.mark.parametrize(("angle_deg", "width", "radius_w"),
                         [(30, 10, 0.7), (35, 20, 1.0), (40, 14, 1.0), (50, 10, 0.7)])
def test_crossing_hidden_under_a_disc_is_bridged_straight(
        angle_deg: float, width: int, radius_w: float) -> None:
    # A disc over an acute crossing cuts its blob open on the obtuse sides: the acute
    # wedges left join each cable's arm to the other's in a V round the disc, no end is
    # left at the gap, and each V was traced as one path turning 130-150 degrees.
    a, b, _ = _crossing(angle_deg)
    m = render([a, b], width)
    cv2.circle(m, (320, 240), int(radius_w * width), 0, -1)
    assert_one_each(trace_mask(m), [a, b], width / 2)


@pytest.mark.parametrize(("width", "exit_deg"), [(6, 60), (8, 90), (10, 30)])
def test_tight_loop_is_not_cut_at_its_turn(width: int, exit_deg: float) -> None:
    # A ring 1.2 widths in radius turns its path by over 90 degrees within 1.5 widths, as
    # a V round a hidden crossing does; but its legs come back together at its own
    # crossing, so it stays one path (cut there, it was lost).
    c = ring_loop(1.2 * width, exit_deg, 150)
    paths = trace_mask(render([c], width))
    assert any(covers(p, c, max(3.0, width / 2)) for p in paths)


@pytest.mark.parametrize("width", [6, 12, 20])
def test_short_stub_is_pruned(width: int) -> None:
    c = sine()
    m = render([c], width)
    base = c[1000]
    tip = base + np.array([0.0, -float(width)])
    cv2.line(m, tuple(np.round(base).astype(int)), tuple(np.round(tip).astype(int)), 255,
             max(2, width // 3))
    paths = trace_mask(m)
    assert len(paths) == 1
    # Away from the tips (the path is extended to the mask's end, past the round cap's centre).
    pts = paths[0].points_px
    body = pts[(pts[:, 0] > c[0, 0] + 1) & (pts[:, 0] < c[-1, 0] - 1)]
    assert float(dist_to(c, body).max()) < max(2.5, width / 4)


def test_long_branch_is_kept() -> None:
    c = line(60, 240, 580, 240)
    stem = line(320, 240, 320, 60)
    paths = trace_mask(render([c, stem], 6))
    assert len(paths) == 2
    assert covers(paths[0], c, 3.0)


def test_skeleton_is_one_pixel_wide() -> None:
    m = render([loop(), line(60, 80, 580, 400)], 14) > 0
    clean, _ = clean_mask(m, min_area_px=20)
    sk = skeletonise(clean)
    blocks = sk[:-1, :-1] & sk[1:, :-1] & sk[:-1, 1:] & sk[1:, 1:]
    assert not blocks.any()
    assert sk.any()
    assert not (sk & ~clean).any()


@pytest.mark.parametrize("width", [4, 12])
def test_path_visits_every_skeleton_pixel(width: int) -> None:
    a = line(60, 80, 580, 400, bow=20)
    b = line(60, 400, 580, 80, bow=-30)
    m = render([a, b], width) > 0
    clean, dt = clean_mask(m, min_area_px=20)
    sk = skeletonise(clean)
    g = build_graph(sk, dt)
    assert len(g.edges) >= 4
    paths = trace_mask(m)
    rc = np.argwhere(sk)
    d = dist_to(np.concatenate([p.points_px for p in paths]), rc[:, ::-1].astype(float))
    assert float(np.percentile(d, 99)) <= max(2.0, width / 2)
    assert float(d.max()) <= width


def test_tapered_cable() -> None:
    c = sine()
    m = np.zeros((480, 640), np.uint8)
    pts = np.round(c).astype(np.int32)
    for k, chunk in enumerate(np.array_split(np.arange(len(pts)), 12)):
        seg = pts[chunk[0] : chunk[-1] + 2]
        cv2.polylines(m, [seg], False, 255, 3 + 2 * k)  # 3 .. 25 px
    paths = trace_mask(m)
    assert len(paths) == 1
    assert covers(paths[0], c, 6.0)
    assert abs(paths[0].length_px - length(c)) / length(c) < 0.05


def test_noisy_mask() -> None:
    rng = np.random.default_rng(7)
    c = loop()
    w = 14
    m = render([c], w)
    # Ragged boundary: random bites and bumps along the edge.
    for i in rng.integers(0, len(c), 120):
        off = rng.normal(0, w / 2, 2)
        cv2.circle(m, tuple(np.round(c[i] + off).astype(int)), int(rng.integers(1, 4)),
                   int(rng.choice([0, 255])), -1)
    # Holes inside the cable, away from its edge.
    for i in rng.integers(0, len(c), 25):
        cv2.circle(m, tuple(np.round(c[i]).astype(int)), 2, 0, -1)
    # Specks of background noise.
    for _ in range(40):
        x, y = rng.integers(0, 640), rng.integers(0, 480)
        cv2.circle(m, (int(x), int(y)), 1, 255, -1)
    paths = trace_mask(m)
    assert len(paths) == 1
    assert covers(paths[0], c, 5.0)
    assert abs(paths[0].length_px - length(c)) / length(c) < 0.05


def test_empty_and_bad_masks() -> None:
    assert trace_mask(np.zeros((100, 120), np.uint8)) == []
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        trace_mask(np.zeros((10, 10, 3), np.uint8))


@pytest.mark.parametrize("width", [8, 20, 36])
def test_cable_leaving_the_image_is_traced_to_the_border(width: int) -> None:
    a = line(-80, 300, 400, 100, bow=30)  # enters through the left border
    b = line(300, 200, 700, 420, bow=-20)  # leaves through the right border
    paths = trace_mask(render([a, b], width))
    inside = [c[(c[:, 0] >= 0) & (c[:, 0] <= 639)] for c in (a, b)]
    assert_one_each(paths, inside, max(3.0, width / 2))
    xs = sorted(float(x) for p in paths for x in (p.points_px[0, 0], p.points_px[-1, 0]))
    assert xs[0] < 1.0  # to the left border, not half a width (or a fork) inside it
    assert xs[-1] > 638.0


@pytest.mark.parametrize("width", [10, 24])
def test_path_reaches_a_square_cut_tip(width: int) -> None:
    m = np.zeros((480, 640), np.uint8)
    cv2.line(m, (100, 240), (560, 240), 255, width)
    m[:, :120] = 0  # square cut at x = 120
    m[:, 541:] = 0  # and at x = 540
    (p,) = trace_mask(m)
    ends = sorted([p.points_px[0, 0], p.points_px[-1, 0]])
    assert ends[0] == pytest.approx(120, abs=2.0)
    assert ends[1] == pytest.approx(540, abs=2.0)


@pytest.mark.parametrize("turn_deg", [45, 65])  # plus about 15 degrees under the discs
def test_gap_on_a_bend_is_bridged(turn_deg: float) -> None:
    # An arc of radius 130 px; a component hides the part where it turns by ``turn_deg``.
    th = np.linspace(-np.pi * 0.45, np.pi * 0.45, 2000)
    c = np.stack([320 + 130 * np.sin(th), 380 - 130 * np.cos(th)], axis=1)
    m = render([c], 9)
    half = np.deg2rad(turn_deg) / 2
    hidden = np.abs(th) < half
    for pt in c[hidden][::3]:
        cv2.circle(m, (int(pt[0]), int(pt[1])), 8, 0, -1)
    paths = trace_mask(m, max_gap_px=220.0)
    assert len(paths) == 1
    assert covers(paths[0], c, 5.0)
    assert paths[0].confidence < 1.0


def test_bent_ends_of_two_cables_are_not_bridged() -> None:
    # Two cables ending near each other turning in an S: not one cable bending under a gap.
    a = line(60, 200, 300, 200)
    b = line(330, 260, 580, 420)
    paths = trace_mask(render([a, b], 8))
    assert_one_each(paths, [a, b], 4.0)


# --- crossing regions (detection/crossings.py) -----------------------------------------------


@pytest.mark.parametrize(("angle_deg", "width"), [(20, 18), (25, 24), (30, 28)])
def test_thick_shallow_x_crossing(angle_deg: float, width: int) -> None:
    # Thinning splits a thick X at 20-30 degrees into two 3-way junctions several widths
    # apart; the crossing region holds both and pairs the four arms at once.
    t = np.deg2rad(angle_deg / 2)
    a = line(320 - 300 * np.cos(t), 240 - 300 * np.sin(t), 320 + 300 * np.cos(t),
             240 + 300 * np.sin(t))
    b = line(320 - 300 * np.cos(t), 240 + 300 * np.sin(t), 320 + 300 * np.cos(t),
             240 - 300 * np.sin(t))
    paths = trace_mask(render([a, b], width))
    assert_one_each(paths, [a, b], width / 2)


@pytest.mark.parametrize("width", [14, 22])
def test_three_thick_cables_through_one_blob(width: int) -> None:
    a = line(60, 240, 580, 240)
    b = line(320 - 260 * np.cos(np.pi / 3), 240 - 260 * np.sin(np.pi / 3),
             320 + 260 * np.cos(np.pi / 3), 240 + 260 * np.sin(np.pi / 3))
    c = line(320 + 260 * np.cos(np.pi / 3), 240 - 260 * np.sin(np.pi / 3),
             320 - 260 * np.cos(np.pi / 3), 240 + 260 * np.sin(np.pi / 3))
    m = render([a, b, c], width)
    cv2.circle(m, (320, 240), int(0.8 * width), 255, -1)  # a filled blob at the crossing
    paths = trace_mask(m)
    assert_one_each(paths, [a, b, c], width / 2)


@pytest.mark.parametrize("width", [6, 10])
def test_loop_crossed_by_another_cable(width: int) -> None:
    c = loop()
    # A straight cable through the loop's ring, away from the self-crossing.
    top = float(c[:, 1].min())
    d = line(60, top + 60, 580, top + 70)
    paths = trace_mask(render([c, d], width))
    assert_one_each(paths, [c, d], max(3.0, width / 2))
    (p,) = [q for q in paths if covers(q, c, max(3.0, width / 2))]
    near = np.hypot(*(p.points_px - self_crossing(c)).T) < 6
    runs = np.count_nonzero(np.diff(near.astype(np.int8)) == 1) + int(near[0])
    assert runs == 2  # the loop's cable passes its own crossing twice


@pytest.mark.parametrize("width", [6, 10])
def test_small_loop_beside_a_crossing_stays_on_its_cable(width: int) -> None:
    # A tight loop whose ends meet in one blob: both loop arms must be paired onward.
    th = 2 * np.pi * T
    c = np.stack([80 + 480 * T + 6 * width * np.sin(th),
                  300 - 3 * width * (1 - np.cos(th))], axis=1)
    paths = trace_mask(render([c], width))
    assert len(paths) == 1
    assert covers(paths[0], c, max(3.0, width / 2))


@pytest.mark.parametrize("width", [8, 12, 16])
def test_tight_trochoid_loop_is_one_path(width: int) -> None:
    # The tightest loop the bench draws: radius 2.5 widths over 1.2 radii of the cable; the
    # crossing splits into two junctions with the loop as a second edge between them.
    r = 2.5 * width
    s = T * 500
    th = 2 * np.pi * np.clip((s - 200) / (1.2 * r), 0, 1)
    c = np.stack([70 + s + np.sin(th) * 1.3 * r, 300 - (1 - np.cos(th)) * r], axis=1)
    paths = trace_mask(render([c], width))
    assert len(paths) == 1
    assert covers(paths[0], c, max(3.0, width / 2))


def ring_loop(radius: float, exit_deg: float, tail: float) -> FloatArray:
    """A cable coming down, once round a ring and off at ``exit_deg`` to the way it came.

    It joins the ring along a tangent and leaves it along another, so for small angles it
    runs along itself over a stretch: a lens of two junctions with the loop and the shared
    stretch between them. ``tail`` (px) is the length of the cable after the ring.
    """
    c = np.array([300.0, 240.0])
    a = np.linspace(0.0, 2 * np.pi + np.deg2rad(exit_deg), 1200)
    ring = c + radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    down = ring[0] + np.linspace(-150.0, 0.0, 300)[:-1, None] * np.array([0.0, 1.0])
    d = np.array([-np.sin(a[-1]), np.cos(a[-1])])
    out = ring[-1] + np.linspace(0.0, tail, max(3, int(2 * tail)))[1:, None] * d
    return np.concatenate([down, ring, out])


def passes(p: Centreline, at: FloatArray, radius: float) -> int:
    """Return how many separate times the path comes within ``radius`` px of ``at``."""
    near = np.hypot(*(p.points_px - at).T) < radius
    return int(np.count_nonzero(np.diff(near.astype(np.int8)) == 1) + int(near[0]))


@pytest.mark.parametrize(("radius_w", "exit_deg"), [(2.0, 25.0), (2.0, 60.0), (2.5, 40.0),
                                                    (3.0, 90.0)])
def test_shallow_self_crossing_runs_round_the_loop_and_twice_along_the_shared_stretch(
        radius_w: float, exit_deg: float) -> None:
    width = 8
    c = ring_loop(radius_w * width, exit_deg, 120.0)
    paths = trace_mask(render([c], width))
    assert len(paths) == 1, [p.length_px for p in paths]
    p = paths[0]
    assert covers(p, c, width / 2)
    assert abs(p.length_px - length(c)) / length(c) < 0.05
    # The stretch where it runs along itself (the ring's right-most point) is passed twice.
    assert passes(p, np.array([300.0 + radius_w * width, 240.0]), width / 2) == 2


@pytest.mark.parametrize(("exit_deg", "tail_w"), [(20.0, 3.0), (40.0, 2.5), (40.0, 4.0)])
def test_short_end_just_after_the_own_crossing_is_kept(exit_deg: float, tail_w: float) -> None:
    # The cable ends a few widths after crossing itself: not a spur, the path reaches it.
    width = 8
    c = ring_loop(2.5 * width, exit_deg, tail_w * width)
    paths = trace_mask(render([c], width))
    assert len(paths) == 1, [p.length_px for p in paths]
    p = paths[0]
    assert covers(p, c, width / 2)
    tip_d = min(float(np.hypot(*(e - c[-1]))) for e in (p.points_px[0], p.points_px[-1]))
    assert tip_d < 0.75 * width


@pytest.mark.parametrize("width", [12, 24])
def test_three_cables_in_a_triangle_of_crossings(width: int) -> None:
    # Three crossings two to four widths apart: each cable goes straight through all three.
    a = line(40, 200, 600, 200)
    apex = np.array([320.0, 235.0])
    curves = [a]
    for x in (300.0, 340.0):
        d = (apex - [x, 200.0]) / (apex[1] - 200.0)
        p0, p1 = np.array([x, 200.0]) + d * (20 - 200), np.array([x, 200.0]) + d * (460 - 200)
        curves.append(line(*p0, *p1))
    paths = trace_mask(render(curves, width))
    assert_one_each(paths, curves, width / 2)


def crossing_twice(width: float, radius_w: float, angle_deg: float) -> list[FloatArray]:
    """A straight cable and an arc of ``radius_w`` widths that crosses it twice at the angle.

    The arc rises 1.5 widths above the straight cable for 60 degrees on a radius of 3 widths:
    between the two crossings, about five widths apart, a gap of half a width separates them.
    """
    a = line(40, 240, 600, 240)
    th, r = np.deg2rad(angle_deg), radius_w * width
    phi = -np.pi / 2 + np.linspace(-2.5 * th, 2.5 * th, 2000)
    b = np.stack([320 + r * np.cos(phi), 240 + r * np.cos(th) + r * np.sin(phi)], axis=1)
    return [a, b]


@pytest.mark.parametrize("width", [14, 20])
def test_two_cables_crossing_twice_close_together(width: int) -> None:
    # The narrow gap between the two crossings is background, not a drop-out in one cable:
    # filled, it made one blob of both crossings and the arc came back cut or swapped.
    curves = crossing_twice(width, 3.0, 60.0)
    m = render(curves, width)
    _, labels = cv2.connectedComponents((m == 0).astype(np.uint8), connectivity=4)
    gap = int(labels[round(240 - 0.75 * width), 320])
    assert 0.5 * width**2 < np.sum(labels == gap) < 1.5 * width**2  # the gap is still there
    paths = trace_mask(m)
    assert_one_each(paths, curves, width / 2)


def test_small_drop_out_hole_is_filled() -> None:
    # A hole well inside one cable is a segmentation drop-out: the cable stays one path.
    c = line(40, 240, 600, 240)
    m = render([c], 20)
    cv2.circle(m, (320, 240), 6, 0, -1)  # 113 px, under half a width squared (200)
    (path,) = trace_mask(m)
    assert covers(path, c, 3.0)


@pytest.mark.parametrize(("width", "radius_w", "exit_deg"), [(8, 1.1, 60.0), (8, 1.2, 90.0),
                                                          (12, 1.1, 90.0), (12, 1.2, 60.0)])
def test_photo_mask_keeps_the_eye_of_a_small_loop(width: int, radius_w: float,
                                                  exit_deg: float) -> None:
    # The eye of a loop about a width across is below the photo masks' hole limit (1.5
    # widths squared); filled, the loop was a blob and the path cut across it.
    c = ring_loop(radius_w * width, exit_deg, 120.0)
    paths = trace_mask(render([c], width), params=PHOTO_MASKS)
    assert len(paths) == 1, [p.length_px for p in paths]
    assert covers(paths[0], c, width / 2)
    assert abs(paths[0].length_px - length(c)) / length(c) < 0.03


def test_photo_mask_still_fills_a_drop_out() -> None:
    # A drop-out lies within the cable's band: it is no eye, and is filled.
    c = line(40, 240, 600, 240)
    m = render([c], 20)
    cv2.circle(m, (320, 240), 8, 0, -1)  # about 0.5 widths squared, centre a half width deep
    (path,) = trace_mask(m, params=PHOTO_MASKS)
    assert covers(path, c, 3.0)


@pytest.mark.parametrize("width", [10, 18])
def test_two_cables_merging_to_the_border_are_both_traced(width: int) -> None:
    # Two cables come together at a shallow angle and run side by side off the image.
    off = 0.6 * width
    curves = []
    for sign in (-1.0, 1.0):
        x = np.arange(20.0, 640.0)
        y = 240 + sign * (off / 2 + np.clip(1 - (x - 20) / 300, 0, 1) ** 2 * 100)
        curves.append(np.stack([x, y], axis=1))
    paths = trace_mask(render(curves, width))
    assert_one_each(paths, curves, width / 2)
    for c in curves:  # each path keeps to its own cable along the shared stretch
        p = max(paths, key=lambda q: float(np.mean(dist_to(q.points_px, c) < width / 2)))
        shared = c[c[:, 0] > 400]
        assert float(dist_to(p.points_px, shared).max()) < 0.25 * width


def band(pts: list[tuple[float, float]]) -> FloatArray:
    """A polyline through ``pts``, about 1 px apart."""
    a = np.asarray(pts, np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(a, axis=0).T))])
    t = np.linspace(0.0, float(s[-1]), int(s[-1]))
    return np.stack([np.interp(t, s, a[:, 0]), np.interp(t, s, a[:, 1])], axis=1)


@pytest.mark.parametrize(("width", "crossers"), [(12, (320.0,)), (16, (320.0,)),
                                                 (16, (260.0, 380.0))])
def test_two_cables_in_one_band_through_a_crossing_are_each_one_path(
        width: int, crossers: tuple[float, ...]) -> None:
    # Two cables come together, run side by side in one band through the crossings of one or
    # two others, and part again: the band's edges carry both, and each comes back whole.
    curves = [band([(0, 120), (180, 240 - width / 2), (460, 240 - width / 2), (639, 120)]),
              band([(0, 360), (180, 240 + width / 2), (460, 240 + width / 2), (639, 360)])]
    curves += [band([(x, 0), (x, 479)]) for x in crossers]
    paths = trace_mask(render(curves, width))
    assert_one_each(paths, curves, width / 2)


@pytest.mark.parametrize("angle_deg", [8, 15])
def test_shallow_exit_is_traced_to_where_the_centre_leaves(angle_deg: float) -> None:
    # The cable leaves through the bottom border at a shallow angle: it touches the border
    # along several widths, and the path must still follow it to where its centre leaves.
    width = 16
    t = np.deg2rad(angle_deg)
    exit_x = 420.0
    c = line(exit_x - 400 * np.cos(t), 479 - 400 * np.sin(t), exit_x + 60 * np.cos(t),
             479 + 60 * np.sin(t))
    paths = trace_mask(render([c], width))
    inside = c[c[:, 1] <= 479]
    assert_one_each(paths, [inside], width / 2)
    ends = [pt for p in paths for pt in (p.points_px[0], p.points_px[-1])]
    far = max(ends, key=lambda pt: float(pt[0]))
    assert float(np.hypot(*(far - inside[-1]))) < width / 2


def test_pairing_cost_follows_an_arm_that_keeps_bending() -> None:
    # Two arms ahead, on arcs of radius 20 px turning either way: from a straight heading the
    # two cost the same; an arm that bends towards +col (positive curvature) continues into
    # the arc on that side at almost no cost.
    k, s = 0.05, 10.0
    a0, h0 = np.zeros(2), np.array([1.0, 0.0])
    ends = {}
    for sign in (1.0, -1.0):
        th = sign * k * s
        pos = np.array([np.sin(abs(th)), sign * (1 - np.cos(th))]) / k
        ends[sign] = (pos, np.array([np.cos(th), np.sin(th)]))
    (pl, hl), (pr, hr) = ends[1.0], ends[-1.0]
    assert turn_cost(a0, h0, pl, hl) == pytest.approx(turn_cost(a0, h0, pr, hr))
    bend_left = turn_cost(a0, h0, pl, hl, k0=k, k1=k)
    assert bend_left < 0.01
    assert bend_left < 0.1 * turn_cost(a0, h0, pr, hr, k0=k, k1=-k)


def test_a_mask_with_no_background_traces_without_blowing_up() -> None:
    # A component filling its whole window has no background pixel: the distance transform
    # must not come back as ~1e20 (sizes taken from it once took tens of GB).
    # Nor is a mask that is all foreground a cable: nothing in it is thin and long.
    for shape in [(60, 80), (480, 640)]:
        assert trace_mask(np.ones(shape, np.bool_)) == []
    blob = np.ones((60, 80), np.uint8)
    blob[0, 0] = blob[30, 5] = 0  # a few background pixels change nothing
    assert trace_mask(blob) == []
    band = np.zeros((60, 80), np.bool_)
    band[:, 30:50] = True  # touches the top and bottom edges only: unchanged behaviour
    (path,) = trace_mask(band)
    assert path.length_px == pytest.approx(60, abs=3)


def test_pairing_cost_prefers_an_arc_to_an_s() -> None:
    # The same two turns (0.4 rad onto the chord and off it) cost a third as much when both go
    # one way (the cable keeps curving) as when they go opposite ways (an S).
    a0, h0, a1 = np.zeros(2), np.array([np.cos(0.4), np.sin(0.4)]), np.array([10.0, 0.0])
    arc = turn_cost(a0, h0, a1, np.array([np.cos(0.4), -np.sin(0.4)]))
    s_bend = turn_cost(a0, h0, a1, h0)
    assert arc == pytest.approx(0.16, abs=1e-6)
    assert s_bend == pytest.approx(3 * arc)


@pytest.mark.parametrize("width", [17, 21])
def test_curving_cables_through_a_crowded_crossing_keep_their_arcs(width: int) -> None:
    # Three curving cables (from the trace benchmark, seed 1): the second and third cross each
    # other twice, shallowly, with the first crossing both close by. Costed on squared turns,
    # each crossing swapped them for an S through a neighbour's arm.
    ctrl = [[[1, 383], [76, 361], [123, 298], [139, 219], [162, 143], [222, 94], [300, 99],
             [370, 138], [443, 171], [522, 171], [546, 164]],
            [[638, 180], [558, 186], [479, 178], [402, 156], [329, 125], [255, 94], [177, 75],
             [97, 75], [47, 89]],
            [[85, 0], [97, 79], [128, 152], [199, 183], [276, 164], [351, 137], [429, 148],
             [482, 206], [510, 281], [519, 304]]]
    curves = []
    for pts in ctrl:
        t = np.linspace(0, len(pts) - 1, 40 * len(pts))
        curves.append(CubicSpline(np.arange(len(pts)), np.array(pts, np.float64), axis=0)(t))
    paths = trace_mask(render(curves, width))
    for c in curves[1:]:
        assert sum(covers(p, c, width / 2) for p in paths) == 1


def tip_back_in_its_loop(tip_y: float, dx: float) -> FloatArray:
    """A cable down into a loop whose tip comes back alongside the loop's first stretch.

    It enters the loop at a crossing, turns down its right side, goes round, crosses itself
    where it came in and arches over the top to come down beside its first stretch, ending
    at ``tip_y`` (``dx`` px further out): the two lie in one band at the second crossing.
    """
    pts = np.array([(300, 40), (300, 120), (300, 200), (340, 235), (372, 262), (385, 310),
                    (375, 375), (325, 412), (272, 395), (250, 335), (262, 255), (300, 200),
                    (335, 168), (375, 175), (392 + dx, 205), (388 + dx, 240),
                    (386 + dx, tip_y)], np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    out: FloatArray = CubicSpline(s, pts, axis=0)(np.linspace(0.0, s[-1], 3000))
    return out


@pytest.mark.parametrize(("width", "tip_y", "dx", "photo"), [
    (11, 285.0, 0.0, False), (11, 285.0, 0.0, True), (9, 300.0, 0.0, True),
    (11, 305.0, 3.0, True)])
def test_a_tip_lying_in_its_own_band_does_not_close_a_ring(width: int, tip_y: float, dx: float,
                                                           photo: bool) -> None:
    # At the second crossing the tip and the stretch it lies along are one arm: the two
    # cables arriving there were paired into a ring and the way on left to a piece of its
    # own. A cable has two ends: the ring is opened, the cable traced as one path.
    c = tip_back_in_its_loop(tip_y, dx)
    paths = trace_mask(render([c], width), params=PHOTO_MASKS if photo else None)
    assert len(paths) == 1, [p.length_px for p in paths]
    p = paths[0]
    assert abs(p.length_px - length(c)) / length(c) < 0.06
    assert float(np.mean(dist_to(p.points_px, c) <= width / 2)) > 0.97
    assert float(np.mean(dist_to(c, p.points_px) <= width / 2)) > 0.95


@pytest.mark.parametrize("width", [20, 30])
def test_two_cables_leaving_the_image_side_by_side_are_both_traced(width: int) -> None:
    # Two cables come up from the bottom and leave through the top border touching: their
    # bands merge at the border into one, whose short stub out of the image is no spur.
    curves = []
    for sign in (-1.0, 1.0):
        y = 479 - 520 * T
        x = 320 + sign * (width / 2 + 60 * np.clip(y / 400, 0, 1) ** 2)
        curves.append(np.stack([x, y], axis=1))
    paths = trace_mask(render(curves, width))
    assert_one_each(paths, [c[c[:, 1] >= 0] for c in curves], width / 2)


@pytest.mark.parametrize("width", [6, 8])
def test_pairing_keeps_to_the_mask_at_a_hooked_crossing(width: int) -> None:
    # One cable makes a tight hook just where the other crosses it: by bending alone, the
    # two bounce off each other (each turns a corner of the crossing), but the curves that
    # join those arms cut across the background between the hook and the other cable.
    t = np.linspace(0.0, 4.0, 2000)
    spec = [[[103, 262], [262, 220], [349, 258], [414, 224], [601, 228]],
            [[415, 39], [304, 217], [314, 226], [269, 308], [154, 466]]]
    curves = [CubicSpline(np.arange(5), np.array(p, np.float64), axis=0)(t) for p in spec]
    paths = trace_mask(render(curves, width))
    assert_one_each(paths, curves, width / 2)


@pytest.mark.parametrize(("width", "exit_deg", "photo"), [(8, 40.0, False), (8, 40.0, True),
                                                          (10, 60.0, True)])
def test_a_blob_tip_just_past_the_own_crossing_is_reached(width: int, exit_deg: float,
                                                         photo: bool) -> None:
    # The cable ends in a blob two widths after crossing itself: the blob's short, wide
    # stub is no measure of the cable's width, so the crossing is still a lens and the
    # path runs round the loop and on along the shared stretch to the tip.
    c = ring_loop(2.5 * width, exit_deg, 2.0 * width)
    m = render([c], width)
    cv2.circle(m, (round(c[-1][0]), round(c[-1][1])), round(0.7 * width), 255, -1)
    paths = trace_mask(m, params=PHOTO_MASKS if photo else None)
    assert len(paths) == 1, [p.length_px for p in paths]
    tip_d = min(float(np.hypot(*(e - c[-1]))) for e in (paths[0].points_px[0],
                                                         paths[0].points_px[-1]))
    assert tip_d < width


def trochoid(width: float, span_r: float) -> FloatArray:
    """A cable along y = 150 with a trochoid loop of radius 2.5 widths, as the bench draws.

    The loop runs ``span_r`` radii of the cable, below it, from x of about 150; 1 px apart.
    """
    r = 2.5 * width
    span = int(span_r * r)
    s = np.arange(340.0)
    th = 2 * np.pi * np.clip((s - 150 + span // 2) / span, 0, 1)
    p = np.stack([30 + s + 1.3 * r * np.sin(th), 150 + r * (1 - np.cos(th))], axis=1)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    t = np.arange(0.0, arc[-1], 1.0)
    return np.stack([np.interp(t, arc, p[:, 0]), np.interp(t, arc, p[:, 1])], axis=1)


def line_past(c: FloatArray, angle_deg: float, off: float) -> FloatArray:
    """A straight cable across a 400x300 image at ``angle_deg``, ``off`` px beside the
    self-crossing of ``c`` (to its left looking along it)."""
    half = len(c) // 2
    d, j = cKDTree(c[half:]).query(c[: half - 20])
    i = int(np.argmin(d))
    at = 0.5 * (c[i] + c[half + j[i]])
    th = np.deg2rad(angle_deg)
    heading = np.array([np.cos(th), np.sin(th)])
    p = at + off * np.array([-heading[1], heading[0]]) + np.arange(-300.0, 300.0)[:, None] * heading
    keep = (p[:, 0] >= 0) & (p[:, 0] <= 399) & (p[:, 1] >= 0) & (p[:, 1] <= 299)
    out: FloatArray = p[keep]
    return out


@pytest.mark.parametrize("width", [8, 10, 12])
def test_a_loop_beside_a_crossing_keeps_bending_round_its_eye(width: int) -> None:
    # A cable crosses the loop two widths from its own crossing, and the two make one
    # region: taking the loop's arm on round its curve costs more than an arc of the usual
    # curvature cap, and the loop's cable turned off along the other one (both swapped).
    c = trochoid(width, 1.5)
    other = line_past(c, 120.0, 2.0 * width)
    paths = trace_mask(render([c, other], width, (300, 400)))
    assert_one_each(paths, [c, other], max(3.0, width / 2))


@pytest.mark.parametrize("width", [8, 12, 16])
def test_a_loop_along_another_cable_follows_the_skeleton_round_its_eye(width: int) -> None:
    # A cable crosses the loop's side three widths from its own crossing: one region, whose
    # cubic from the loop's arm on out of it cuts across the eye (off the mask) where the
    # skeleton goes round, and the two cables were swapped.
    c = trochoid(width, 3.0)
    other = line_past(c, 60.0, 2.9 * width)
    paths = trace_mask(render([c, other], width, (300, 400)))
    assert_one_each(paths, [c, other], max(3.0, width / 2))


def test_path_bending_of_an_arc_matches_the_cubic() -> None:
    # A route along the skeleton is costed as the cubic between its ends is: a quarter
    # circle of either radius costs (pi / 4)^2, like the cubic of two 45 degree turns (a
    # little less: the smoothing straightens the last half width at each end).
    for radius in (60.0, 150.0):
        th = np.linspace(0.0, np.pi / 2, 400)
        arc = radius * np.stack([np.cos(th), np.sin(th)], axis=1)
        cubic = turn_cost(arc[0], np.array([0.0, 1.0]), arc[-1], np.array([-1.0, 0.0]))
        assert path_bending(arc, 3.0) == pytest.approx(cubic, rel=0.15)


@pytest.mark.parametrize("bow", [30.0, 60.0])
def test_two_thick_cables_kissing_side_by_side_are_not_crossed(bow: float) -> None:
    # Two 24 px cables bow towards each other and overlap by 0.4 widths at the middle: a
    # band that never narrows to one width, where two cables crossing at its shallow angle
    # would. Both pairings bend about as little; the crossing one was taken (both swapped).
    width = 24
    sep = 2.0 * bow + 0.4 * width  # the centres' distance at the ends
    a = line(60, 240 - sep / 2, 580, 240 - sep / 2, bow=bow)
    b = line(60, 240 + sep / 2, 580, 240 + sep / 2, bow=-bow)
    assert_one_each(trace_mask(render([a, b], width)), [a, b], width / 2)


def test_hidden_pixels_must_match_the_mask() -> None:
    with pytest.raises(ValueError, match=r"hidden must have the mask's shape \(20, 30\)"):
        trace_mask(np.zeros((20, 30), bool), hidden=np.zeros((20, 31), bool))


def test_a_loop_lying_against_its_own_stem_is_traced_once() -> None:
    # A white cable's contrast mask from a board photo (bench/detection.py seed 2026, scene
    # 63, cropped round a small loop): the loop touches the stem as a lens whose outer arm
    # beyond it is a stub cut by a component. The lens doubles the shared edge; the lane no
    # pairing enters came back as the loop traced twice, once each way, cut off the cable.
    m = cv2.imread(str(MASKS / "lens_stub.png"), cv2.IMREAD_GRAYSCALE) > 127
    paths = trace_mask(m, params=PHOTO_MASKS)
    for i, a in enumerate(paths):  # no path lies along another
        for b in paths[:i]:
            assert float(np.max(cKDTree(b.points_px).query(a.points_px)[0])) > 3.0
    # the path of the stem (from the left edge, y 61) goes on all the way round the loop:
    # through every eighth of the turn round its centre (55, 50)
    stem = next(p for p in paths if min(abs(p.points_px[[0, -1], 1] - 61.0)) < 3.0)
    d = stem.points_px - np.array([55.0, 50.0])
    ring = d[(np.hypot(*d.T) > 6.0) & (np.hypot(*d.T) < 16.0)]
    eighths = np.floor((np.arctan2(ring[:, 1], ring[:, 0]) + np.pi) / (np.pi / 4)) % 8
    assert set(eighths.astype(int).tolist()) == set(range(8))


def test_a_gap_through_a_bend_counts_the_mask_along_the_bridge_not_the_chord() -> None:
    # A cable bending 90 degrees round a crossing region of radius 60 px, its ends either
    # side: the chord between them cuts across the inside of the bend, off the mask, but the
    # cubic the bridge draws follows the bend on it.
    th = np.linspace(0.0, np.pi / 2, 400)
    arc = np.stack([100 + 60 * np.cos(th), 100 + 60 * np.sin(th)], axis=1)  # (x, y)
    m = render([arc], 16, (240, 240)) > 0
    a, b = arc[0, ::-1], arc[-1, ::-1]  # rc
    da, db = np.array([1.0, 0.0]), np.array([0.0, 1.0])  # rc, out of each piece, into the gap
    chord = float(np.hypot(*(b - a)))
    on = gaps._on_mask(m, a, b, da, db)
    on_chord = gaps._on_mask(m, a, b)  # without the directions: the chord's share alone
    assert on_chord < 0.5 * chord
    assert on > 0.95 * chord


def test_hidden_pixels_that_hide_nothing_change_no_path() -> None:
    # Four cables of bench/trace.py (seed 0, mask 100), one bending through a crossing region
    # to a gap just beyond it: the gap is measured along the bridge's bend on the mask with
    # or without ``hidden`` (it was measured along the chord alone whenever ``hidden`` was
    # given, and the cable came back in two pieces).
    m = cv2.imread(str(MASKS / "bend_gap.png"), cv2.IMREAD_GRAYSCALE) > 127
    plain = trace_mask(m)
    covered = trace_mask(m, hidden=np.zeros_like(m))
    assert len(covered) == len(plain) == 3
    for a, b in zip(plain, covered, strict=True):
        np.testing.assert_allclose(a.points_px, b.points_px)
