"""Plane-curve primitives and the cost of joining two cable arms (rc pixel coordinates).

Points and directions are (K, 2) / (2,) float64 (row, col) px; angles in radians. The
bending cost of a pairing is that of the cubic joining two arms (an arc costs less than an
S with the same turns); the width cost compares the arms' widths; ``off_mask`` measures how
much of that cubic runs over a mask's background; ``path_bending`` costs a route along the
skeleton the same way.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.ndimage import gaussian_filter1d

FloatArray = npt.NDArray[np.float64]

#: The weight of the squared log width ratio of two arms in their pairing cost.
WIDTH_WEIGHT = 4.0

#: The largest turn (rad) that an arm's curvature may bring to the chord of a pairing.
MAX_CURVE_TURN = 0.4


def arclen(rc: FloatArray) -> FloatArray:
    """Return the cumulative arc length (K,) of (K, 2) points, px, from 0."""
    if len(rc) < 2:
        return np.zeros(len(rc))
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rc, axis=0).T))])


def unit(v: FloatArray) -> FloatArray:
    """Return ``v`` scaled to length 1 (zeros when it is about zero)."""
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 1e-9 else np.zeros(2)


def angle(a: FloatArray, b: FloatArray) -> float:
    """Return the angle between two 2-vectors, rad, 0..pi."""
    return float(np.arccos(np.clip(float(np.dot(unit(a), unit(b))), -1.0, 1.0)))


def fit_direction(pts: FloatArray) -> FloatArray:
    """Return the unit direction of (K, 2) points ordered away from an end, pointing away."""
    if len(pts) < 2:
        return np.zeros(2)
    c = pts - pts.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    d = vt[0]
    if float(np.dot(pts[-1] - pts[0], d)) < 0:
        d = -d
    return np.asarray(d, np.float64)


def rotate(v: FloatArray, theta: float) -> FloatArray:
    """Return the 2-vector ``v`` turned by ``theta`` rad (from its first axis to its second)."""
    c, s = float(np.cos(theta)), float(np.sin(theta))
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def signed_angle(a: FloatArray, b: FloatArray) -> float:
    """Return the angle turning 2-vector ``a`` onto ``b``, rad, -pi..pi (sign as ``rotate``)."""
    return float(np.arctan2(a[0] * b[1] - a[1] * b[0], float(np.dot(a, b))))


def hermite(p0: FloatArray, d0: FloatArray, p1: FloatArray, d1: FloatArray) -> FloatArray:
    """Return interior points (about 1 px apart) of a cubic from p0 (heading d0) to p1.

    ``d1`` is the heading on arrival at p1. Both endpoints are excluded.
    """
    L = float(np.hypot(*(p1 - p0)))
    n = int(np.ceil(L))
    if n < 2:
        return np.zeros((0, 2))
    t = np.linspace(0.0, 1.0, n + 1)[1:-1, None]
    h00 = 2 * t**3 - 3 * t**2 + 1
    h10 = t**3 - 2 * t**2 + t
    h01 = -2 * t**3 + 3 * t**2
    h11 = t**3 - t**2
    out: FloatArray = h00 * p0 + h10 * L * d0 + h01 * p1 + h11 * L * d1
    return out


def off_mask(dt: npt.NDArray[np.float32], a0: FloatArray, h0: FloatArray, a1: FloatArray,
             h1: FloatArray) -> float:
    """Return the share (0-1) of the cubic from a0 heading h0 to a1 (heading h1) off the mask.

    ``dt`` is the mask's (H, W) distance transform, 0 on the background.
    """
    pts = hermite(a0, h0, a1, h1)
    return 1.0 - on_mask_share(dt, pts) if len(pts) else 0.0


def on_mask_share(dt: npt.NDArray[np.float32] | npt.NDArray[np.bool_], pts: FloatArray) -> float:
    """Return the share (0-1) of (K, 2) rc points (K > 0) on the mask, whose (H, W) distance
    transform ``dt`` (or the bool mask itself) is 0 on the background; points outside the image
    take the nearest pixel."""
    r = np.clip(np.rint(pts[:, 0]).astype(np.int64), 0, dt.shape[0] - 1)
    c = np.clip(np.rint(pts[:, 1]).astype(np.int64), 0, dt.shape[1] - 1)
    return float(np.mean(dt[r, c] > 0))


def turn_cost(a0: FloatArray, h0: FloatArray, a1: FloatArray, h1: FloatArray,
              k0: float = 0.0, k1: float = 0.0, *, cubic: bool = True,
              caps: tuple[float, float] = (MAX_CURVE_TURN, MAX_CURVE_TURN)) -> float:
    """Return the bending (rad^2) of going from a0 heading h0 to a1, arriving heading h1.

    With ``a`` the signed turn from h0 onto the chord and ``b`` from the chord into h1, the
    cubic that joins the two bends by ``a^2 - a b + b^2`` (times 4 / chord length): an arc
    (both turns one way) costs a third of an S with the same turns, so a cable curving
    through a crowded region is not swapped for an S through a neighbour's arm. With the
    signed curvatures ``k0`` and ``k1`` (1/px, in the direction of travel) of the cable
    before a0 and after a1, a cable that keeps bending expects the chord turned by half its
    turn along it (an arc's chord), up to ``caps`` (rad) at the two ends. ``cubic=False``:
    the sum of the squared turns, ``a^2 + b^2`` (an arc and an S cost the same).
    """
    chord = a1 - a0
    length = float(np.hypot(*chord))
    if length < 1.0:
        return angle(h0, h1) ** 2
    t0 = float(np.clip(0.5 * k0 * length, -caps[0], caps[0]))
    t1 = float(np.clip(0.5 * k1 * length, -caps[1], caps[1]))
    a = signed_angle(rotate(h0, t0), chord)
    b = signed_angle(chord, rotate(h1, -t1))
    return a * a - a * b + b * b if cubic else a * a + b * b


def path_bending(rc: FloatArray, hw: float) -> float:
    """Return the bending (rad^2) of a (K, 2) rc polyline, scaled as ``turn_cost``.

    The energy (the sum of squared curvature along it) times a quarter of its length, as
    the cubic's ``a^2 - a b + b^2`` is; resampled at 1 px and smoothed over the half width
    ``hw`` (px) first, so a skeleton's pixel steps and a junction's kink of under a width
    count little. Infinite for a polyline under 3 px.
    """
    s = arclen(rc)
    if len(rc) < 3 or float(s[-1]) < 3.0:
        return float("inf")
    t = np.arange(0.0, float(s[-1]), 1.0)
    pts = np.stack([np.interp(t, s, rc[:, 0]), np.interp(t, s, rc[:, 1])], axis=1)
    d = np.diff(gaussian_filter1d(pts, max(2.0, hw), axis=0, mode="nearest"), axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return float(np.sum(np.diff(heading) ** 2)) * float(s[-1]) / 4.0


def width_cost(hw_a: float, hw_b: float) -> float:
    """Return the cost (rad^2) of joining arms of half widths ``hw_a`` and ``hw_b`` (px).

    A cable's width is nearly constant: a 30 % difference costs about a 30 degree turn.
    """
    if hw_a <= 0 or hw_b <= 0:
        return 0.0
    return WIDTH_WEIGHT * float(np.log(hw_a / hw_b)) ** 2
