"""Components' cast shadows in a frame lit by one distant light (for contrast cables).

A white or grey cable is found by its contrast with the board, and a component's shadow
has that contrast too: merged with the cable it widens it or leads the trace round the
component. :func:`cast_shadows` finds them from the components' footprints alone.
"""

from __future__ import annotations

from typing import TypeVar

import cv2
import numpy as np
import numpy.typing as npt

_T = TypeVar("_T", bound=np.generic)

BoolArray = npt.NDArray[np.bool_]

#: Components' cast shadows (``cast_shadows``): the light directions tried, ...
_SHADOW_DIRS = 16
#: ... how far (px, half size) the far rims are moved out to tell the light direction, ...
_SHADOW_PROBE_PX = 4
#: ... the least share of dark pixels on a moved rim in the shadow, ...
_SHADOW_DARK = 0.35
#: ... at least this many times the share on the opposite side, ...
_SHADOW_SIDES = 3.0
#: ... and the longest shadow, as a share of the window's smaller side.
_SHADOW_REACH = 0.04


def shifted(a: npt.NDArray[_T], dx: int, dy: int) -> npt.NDArray[_T]:
    """Return the (H, W) ``a`` moved by (dx, dy) px, zero (False) where nothing moved in."""
    out = np.zeros_like(a)
    hgt, wid = a.shape
    if abs(dx) >= wid or abs(dy) >= hgt:
        return out
    out[max(0, dy):hgt + min(0, dy), max(0, dx):wid + min(0, dx)] = \
        a[max(0, -dy):hgt + min(0, -dy), max(0, -dx):wid + min(0, -dx)]
    return out


def cast_shadows(dark: BoolArray, exclude: BoolArray
                 ) -> tuple[BoolArray, tuple[float, float] | None]:
    """Return the components' cast shadows and the unit (x, y) direction they are cast in.

    The shadows are (H, W) bool pixels, empty when unsure. The direction, away from the
    light, is given whenever the components are clearly darker on one side, even where
    their shadows are too short or faint to cut (a high light); else it is None.

    The components are the pieces of ``exclude`` that do not touch the window's border (the
    rest is off the board). One distant light casts every shadow the same way: the
    direction (of ``_SHADOW_DIRS``) in which the components' far rims, moved a few px out,
    fall on the most ``dark`` pixels. Each component's shadow is its footprint swept that
    way for as long as its far rim, moved on, stays mostly dark (a component's height is
    not in the spec), at most ``_SHADOW_REACH`` of the window's smaller side. Worked at
    half size: a shadow is soft and wider than a few px.
    """
    ex = np.ascontiguousarray(exclude[::2, ::2]).view(np.uint8)
    dk = dark[::2, ::2]
    n, lab = cv2.connectedComponents(ex, connectivity=8)
    lab = np.asarray(lab, np.int32)
    edge = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    comp = np.where(np.isin(lab, edge), 0, lab).astype(np.int32)
    none = np.zeros(dark.shape, np.bool_)
    if n <= 1 or not comp.any():
        return none, None
    free = ex == 0
    fracs = []
    for k in range(_SHADOW_DIRS):
        ang = 2 * np.pi * k / _SHADOW_DIRS
        far = _far_rim(comp, float(np.cos(ang)), float(np.sin(ang)))
        moved = shifted(far, round(_SHADOW_PROBE_PX * np.cos(ang)),
                       round(_SHADOW_PROBE_PX * np.sin(ang)))
        at = (moved > 0) & free
        fracs.append(float(dk[at].mean()) if at.any() else 0.0)
    k = int(np.argmax(fracs))
    # the side facing the light is lit: a shadow is dark on one side only
    if fracs[k] < _SHADOW_SIDES * fracs[(k + _SHADOW_DIRS // 2) % _SHADOW_DIRS] or \
            fracs[k] <= 0.0:
        return none, None
    ang = 2 * np.pi * k / _SHADOW_DIRS
    ux, uy = float(np.cos(ang)), float(np.sin(ang))
    if fracs[k] < _SHADOW_DARK:  # short or faint shadows: the way they fall, but none cut
        return none, (ux, uy)
    far = _far_rim(comp, ux, uy)
    alive = np.ones(n, np.bool_)
    alive[0] = False
    out = np.zeros(comp.shape, np.bool_)
    reach = max(1, round(_SHADOW_REACH * min(dark.shape) / 2))
    for t in range(1, reach + 1):
        dx, dy = round(t * ux), round(t * uy)
        rim = shifted(far, dx, dy)
        at = (rim > 0) & free
        seen = np.bincount(rim[at], minlength=n)
        hit = np.bincount(rim[at], weights=dk[at], minlength=n)
        # a rim still under the grown component (nothing seen) goes on
        alive &= (seen == 0) | (hit >= _SHADOW_DARK * seen)
        if not alive.any():
            break
        out |= alive[shifted(comp, dx, dy)]
    out &= free
    big = np.repeat(np.repeat(out, 2, axis=0), 2, axis=1)[:dark.shape[0], :dark.shape[1]]
    full = none.copy()
    full[:big.shape[0], :big.shape[1]] = big
    return full, (ux, uy)


def _far_rim(comp: npt.NDArray[np.int32], ux: float, uy: float) -> npt.NDArray[np.int32]:
    """Return the labels of the components' pixels whose next pixel along (ux, uy) is not
    theirs (the rim facing that way), 0 elsewhere."""
    nxt = shifted(comp, -round(ux * 1.5), -round(uy * 1.5))
    return np.where(nxt != comp, comp, 0).astype(np.int32)
