"""Drawing for synthetic scenes: table, board texture, components, cable and camera effects.

The board and its components are painted in a board texture (board frame, ``s`` px per mm,
texture row 0 at the board's top edge) and warped into the image with the camera
homography. The cable is drawn in the image, shaded as a cylinder. Tunnel components live
in a separate overlay texture that is composited after the cable, so they hide it.
Images are (H, W, 3) uint8 BGR; float work images are float32 in 0..255.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from data.board import (
    BoardSpec,
    Circle,
    Component,
    ComponentKind,
    Ellipse,
    Rect,
    shape_geometry,
    shape_outline,
)

FloatArray = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]
U8 = npt.NDArray[np.uint8]
BoolArray = npt.NDArray[np.bool_]

#: Cable colours by name, BGR.
CABLE_COLOURS: dict[str, tuple[int, int, int]] = {
    "red": (40, 40, 200), "blue": (190, 90, 30), "green": (60, 150, 40),
    "yellow": (40, 205, 225), "orange": (30, 120, 235), "black": (35, 35, 38),
    "white": (232, 232, 228), "purple": (150, 50, 120),
}
#: Component colours by kind, BGR; one is drawn per kind and scene.
_PALETTE: dict[str, list[tuple[int, int, int]]] = {
    "round": [(75, 75, 80), (40, 40, 42), (150, 90, 35), (60, 120, 160), (110, 110, 115)],
    "clip": [(40, 40, 42), (50, 50, 150), (140, 80, 30), (70, 70, 75)],
    "bridge": [(120, 122, 128), (60, 60, 64), (40, 90, 150)],
    "connector": [(35, 35, 35), (40, 90, 40), (120, 60, 30), (70, 70, 70)],
    "guide": [(70, 70, 75), (45, 45, 48), (30, 100, 170), (110, 60, 60)],
}
#: Component heights (mm) for the cast shadows.
_HEIGHT_MM = {"round": 20.0, "clip": 10.0, "bridge": 14.0, "connector": 12.0, "guide": 8.0}
#: Texture margin around the board, mm.
TEX_MARGIN_MM = 6.0


def _group(kind: ComponentKind) -> str:
    if kind in (ComponentKind.PEG, ComponentKind.POST, ComponentKind.OTHER):
        return "round"
    if kind in (ComponentKind.CLIP, ComponentKind.PASS):
        return "clip"
    return kind.value


@dataclass(frozen=True)
class Light:
    """A distant light: azimuth (rad, ccw from board +x) and elevation (rad above the board)."""

    azimuth: float
    elevation: float

    def shadow_mm(self, height_mm: float) -> FloatArray:
        """Return the (2,) board-frame offset (mm) of the shadow of a point ``height_mm`` up."""
        k = height_mm / math.tan(self.elevation)
        return -k * np.array([math.cos(self.azimuth), math.sin(self.azimuth)])


def tex_from_mm(board: BoardSpec, s: float) -> FloatArray:
    """Return the (3, 3) affine map board mm -> texture px (y flipped) at ``s`` px/mm."""
    m = TEX_MARGIN_MM
    return np.array([[s, 0.0, m * s], [0.0, -s, (board.height_mm + m) * s], [0.0, 0.0, 1.0]])


def _to_tex(A: FloatArray, pts: FloatArray) -> npt.NDArray[np.int32]:
    """Map (N, 2) mm to (N, 2) int32 texture px with 4 fractional bits (cv2 ``shift=4``)."""
    q = pts @ A[:2, :2].T + A[:2, 2]
    return np.rint(q * 16).astype(np.int32)


def table_texture(rng: np.random.Generator, size: tuple[int, int]) -> U8:
    """Return an (H, W, 3) uint8 table: wood grain (most often) or a plain mottled surface."""
    W, H = size
    n = math.ceil(math.hypot(W, H) / 4) + 2
    yy = np.arange(n, dtype=np.float32)[:, None]
    xx = np.arange(n, dtype=np.float32)[None, :]
    warp = cv2.resize(rng.normal(0.0, 1.0, (8, 6)).astype(np.float32), (n, n),
                      interpolation=cv2.INTER_CUBIC)
    streak = cv2.resize(rng.normal(0.0, 1.0, (n, max(2, n // 40))).astype(np.float32), (n, n),
                        interpolation=cv2.INTER_LINEAR)
    if rng.random() < 0.7:
        # Planks along x: growth rings bent by low- and mid-frequency noise, a brightness
        # and phase per plank, dark seams between planks, fibres along the grain.
        fine = cv2.resize(rng.normal(0.0, 1.0, (24, 18)).astype(np.float32), (n, n),
                          interpolation=cv2.INTER_CUBIC)
        plank_w = rng.uniform(25.0, 60.0)
        plank = np.floor(yy / plank_w)
        n_planks = int(plank.max()) + 1
        phase = rng.uniform(0, 2 * np.pi, n_planks).astype(np.float32)[plank.astype(int)]
        shade = rng.uniform(-0.12, 0.12, n_planks).astype(np.float32)[plank.astype(int)]
        period = rng.uniform(3.0, 9.0)
        bent = yy + 10.0 * warp + 2.0 * fine + 0.01 * xx * rng.uniform(-1, 1)
        ring = (0.5 + 0.5 * np.sin(2 * np.pi * bent / period + phase)) ** 3
        seam = np.abs(yy - (plank + 0.5) * plank_w) > 0.5 * plank_w - 0.6
        v = 0.55 + 0.3 * (1 - ring) + 0.12 * streak + shade - 0.35 * seam
        light = np.array(rng.choice([[120, 170, 205], [90, 135, 175], [150, 185, 210],
                                     [70, 100, 140]]), np.float32)
        dark = light * rng.uniform(0.45, 0.65)
    else:
        v = (0.5 + 0.15 * warp + 0.1 * streak) * np.ones_like(xx)
        light = np.array(rng.choice([[150, 150, 150], [90, 95, 100], [60, 60, 70]]),
                         np.float32)
        dark = light * 0.8
    v = np.clip(v, 0.0, 1.0)[..., None]
    small = np.clip(dark + (light - dark) * v, 0, 255).astype(np.uint8)
    rot = cv2.getRotationMatrix2D((n / 2, n / 2), rng.uniform(0, 180), 4.0)
    rot[:, 2] += np.array([W / 2, H / 2]) - np.array([n / 2, n / 2])
    out: U8 = np.asarray(cv2.warpAffine(small, rot, (W, H), flags=cv2.INTER_LINEAR,
                                        borderMode=cv2.BORDER_REFLECT), dtype=np.uint8)
    return out


def board_textures(board: BoardSpec, rng: np.random.Generator, s: float,
                   light: Light) -> tuple[U8, U8]:
    """Paint the board at ``s`` px/mm; return (base, overlay) (h, w, 4) uint8 BGRA textures.

    ``base`` holds the board surface, every component's shadow and the non-tunnel
    components; ``overlay`` holds the tunnel components only (alpha 0 elsewhere).
    """
    A = tex_from_mm(board, s)
    w = math.ceil((board.width_mm + 2 * TEX_MARGIN_MM) * s)
    h = math.ceil((board.height_mm + 2 * TEX_MARGIN_MM) * s)
    corners = np.array([[0.0, 0.0], [board.width_mm, 0.0],
                        [board.width_mm, board.height_mm], [0.0, board.height_mm]])
    board_px = _to_tex(A, corners)
    colour = np.array(rng.choice([[228, 228, 224], [214, 220, 224], [205, 214, 220],
                                  [222, 230, 235], [200, 200, 198]]), np.float32)
    # Surface: a plain light colour, faint low-frequency blotches and fine grain.
    blot = cv2.resize(rng.normal(0, 1, (6, 6)).astype(np.float32), (w, h),
                      interpolation=cv2.INTER_CUBIC)
    grain = np.empty((h, w), np.float32)
    cv2.setRNGSeed(int(rng.integers(2**31)))
    cv2.randn(grain, np.zeros(1), np.full(1, 2.0))
    # Darkening by the rim, the holes and the shadows, as one single-channel factor.
    rim = max(1, round(1.5 * s))
    edge = np.zeros((h, w), np.uint8)
    cv2.polylines(edge, [board_px], True, 255, rim * 2, cv2.LINE_AA, shift=4)
    factor = 1.0 - (0.12 / 255.0) * edge.astype(np.float32)
    if rng.random() < 0.5:  # a grid of mounting holes
        pitch = float(rng.choice([20.0, 25.0, 30.0]))
        r_hole = rng.uniform(1.2, 2.2)
        xs = np.arange(pitch / 2, board.width_mm, pitch)
        ys = np.arange(pitch / 2, board.height_mm, pitch)
        holes = np.zeros((h, w), np.uint8)
        for c in _to_tex(A, np.array([(x, y) for x in xs for y in ys])):
            cv2.circle(holes, (int(c[0]), int(c[1])), round(r_hole * s * 16), 255, -1,
                       cv2.LINE_AA, shift=4)
        factor *= 1.0 - (0.55 / 255.0) * holes.astype(np.float32)
    # Soft cast shadows of every component (tunnels too: their shadow falls on the board).
    shadow = np.zeros((h, w), np.uint8)
    for comp in board.components:
        foot = np.asarray(shape_geometry(comp.shape).exterior.coords)
        off = light.shadow_mm(_HEIGHT_MM[_group(comp.kind)])
        hull = cv2.convexHull(_to_tex(A, np.concatenate([foot, foot + off])))
        cv2.fillPoly(shadow, [hull], 255, cv2.LINE_AA, shift=4)
    soft = cv2.GaussianBlur(shadow, (0, 0), max(1.0, 2.5 * s)).astype(np.float32)
    factor *= 1.0 - (rng.uniform(0.25, 0.45) / 255.0) * soft
    add = (3.0 * blot + grain) * factor
    surf = np.empty((h, w, 3), np.float32)
    for ch in range(3):
        surf[..., ch] = colour[ch] * factor + add

    base_mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(base_mask, [board_px], 255, cv2.LINE_AA, shift=4)
    # Components: a label image (0 = board, k = component k) coloured through a table.
    labels = np.zeros((h, w), np.uint8)
    lut = np.zeros((len(board.components) + 1, 3), np.float32)
    is_tunnel = np.zeros(len(board.components) + 1, bool)
    detail = np.zeros((h, w), np.uint8)
    gloss = np.zeros((h, w), np.uint8)
    colours = {g: np.array(p[int(rng.integers(len(p)))], np.float32) for g, p in _PALETTE.items()}
    towards = np.array([math.cos(light.azimuth), math.sin(light.azimuth)])
    for k, comp in enumerate(board.components, start=1):
        lut[k] = colours[_group(comp.kind)] * rng.uniform(0.92, 1.08)
        is_tunnel[k] = comp.tunnel is not None
        _draw_shape(labels, A, comp.shape, k, s)
        _draw_detail(detail, A, comp, s)
        if isinstance(comp.shape, Circle):  # a specular spot on round tops
            spot = Circle(tuple(np.asarray(comp.shape.center) + 0.35 * comp.shape.radius
                                * towards), 0.3 * comp.shape.radius)
            _draw_shape(gloss, A, spot, 255, s, aa=True)
    # One pixel wider, so that the anti-aliased rim outside a footprint has its colour.
    grown = cv2.dilate(labels, np.ones((3, 3), np.uint8))
    # Shade only the component pixels (a few per cent of the texture).
    at = np.flatnonzero(grown)
    lab = grown.reshape(-1)[at]
    gloss_f = cv2.GaussianBlur(gloss, (0, 0), max(1.0, 0.8 * s)).reshape(-1)[at]
    shade = _bevel_shade(labels, s, light, at)
    shade *= 1.0 - (0.35 / 255.0) * detail.reshape(-1)[at]
    comp_rgb = lut[lab] * shade[:, None] + (70.0 / 255.0) * gloss_f[:, None].astype(np.float32)
    tun = is_tunnel[lab]
    # Anti-aliased footprint edges: blend with the surface by the AA coverage.
    a_base = _aa_mask(board, A, s, tunnels=False, shape=(h, w)).reshape(-1)[at]
    a_base[tun] = 0.0
    base_bgra = np.empty((h, w, 4), np.uint8)
    flat = base_bgra.reshape(-1, 4)
    np.clip(surf, 0, 255, out=surf)
    base_bgra[..., :3] = surf
    sp = surf.reshape(-1, 3)[at]
    flat[at, :3] = np.clip(sp + (comp_rgb - sp) * a_base[:, None], 0, 255)
    base_bgra[..., 3] = base_mask
    a_over = _aa_mask(board, A, s, tunnels=True, shape=(h, w)).reshape(-1)[at]
    a_over[~tun] = 0.0
    over_bgra = np.zeros((h, w, 4), np.uint8)
    oflat = over_bgra.reshape(-1, 4)
    oflat[at, :3] = np.clip(comp_rgb, 0, 255)
    oflat[at, 3] = np.rint(255.0 * a_over)
    return base_bgra, over_bgra


def _aa_mask(board: BoardSpec, A: FloatArray, s: float, *, tunnels: bool,
             shape: tuple[int, int]) -> F32:
    m = np.zeros(shape, np.uint8)
    for comp in board.components:
        if (comp.tunnel is not None) == tunnels:
            _draw_shape(m, A, comp.shape, 255, s, aa=True)
    out: F32 = m.astype(np.float32) / 255.0
    return out


def _draw_shape(img: U8, A: FloatArray, shape: Circle | Rect | Ellipse, value: float, s: float,
                aa: bool = False, scale: float = 1.0, thickness: int = -1) -> None:
    """Fill (or outline) a component shape in texture px; ``scale`` shrinks it about its centre."""
    line = cv2.LINE_AA if aa else cv2.LINE_8
    c = _to_tex(A, np.array([shape.center]))[0]
    if isinstance(shape, Circle):
        cv2.circle(img, (int(c[0]), int(c[1])), round(shape.radius * scale * s * 16), value,
                   thickness, line, shift=4)
    elif isinstance(shape, Ellipse):
        k = scale * s * 16
        ax = (round(shape.semi_axes[0] * k), round(shape.semi_axes[1] * k))
        # The texture's y is flipped, so a ccw board angle is a clockwise-looking image angle.
        cv2.ellipse(img, (int(c[0]), int(c[1])), ax, -shape.angle_deg, 0, 360, value, thickness,
                    line, shift=4)
    else:
        w, hh = shape.size
        rect = Rect(shape.center, (w * scale, hh * scale), shape.angle_deg)
        pts = _to_tex(A, shape_outline(rect))
        if thickness < 0:
            cv2.fillPoly(img, [pts], value, line, shift=4)
        else:
            cv2.polylines(img, [pts], True, value, thickness, line, shift=4)


def _draw_detail(img: U8, A: FloatArray, comp: Component, s: float) -> None:
    """Draw the inner markings (slot, socket, groove) that make a kind recognisable."""
    shape = comp.shape
    if comp.tunnel is not None:
        a, b = (np.asarray(e, dtype=np.float64) for e in comp.tunnel.entrances)
        short = min(shape.size) if isinstance(shape, Rect) else 8.0
        pts = _to_tex(A, np.stack([a + 0.15 * (b - a), b - 0.15 * (b - a)]))
        cv2.line(img, tuple(int(v) for v in pts[0]), tuple(int(v) for v in pts[1]), 255,
                 max(1, round(0.3 * short * s)), cv2.LINE_AA, shift=4)
    elif isinstance(shape, Rect):
        _draw_shape(img, A, shape, 255, s, aa=True, scale=0.55)
    elif isinstance(shape, Ellipse):
        _draw_shape(img, A, shape, 255, s, aa=True, scale=0.55, thickness=max(1, round(s)))
    else:
        _draw_shape(img, A, shape, 160, s, aa=True, scale=0.45, thickness=max(1, round(0.8 * s)))


def _bevel_shade(mask: U8, s: float, light: Light, at: npt.NDArray[np.intp]) -> F32:
    """Return the (len(at),) float32 shading factor (1 on flat tops) at flat indices ``at``.

    The footprints in ``mask`` (non-zero) get a bevel about 1.2 mm wide, lit by ``light``.
    """
    bevel = max(1.5, 1.2 * s)
    dist = cv2.distanceTransform((mask > 0).astype(np.uint8), cv2.DIST_L2, 3)
    height = np.minimum(dist, bevel) * np.float32(1 / bevel)
    k = 2.0 * bevel / 8.0  # Sobel 3x3 sums 8 x the gradient
    nx = -k * cv2.Sobel(height, cv2.CV_32F, 1, 0, ksize=3).reshape(-1)[at]
    ny = -k * cv2.Sobel(height, cv2.CV_32F, 0, 1, ksize=3).reshape(-1)[at]
    # Texture y points down the board (-y), so the light's board y flips sign here.
    lx = math.cos(light.azimuth) * math.cos(light.elevation)
    ly = -math.sin(light.azimuth) * math.cos(light.elevation)
    lz = math.sin(light.elevation)
    lam = (nx * lx + ny * ly + lz) / np.sqrt(nx * nx + ny * ny + 1.0)
    out: F32 = np.clip(0.45 + 0.55 * lam / lz, 0.2, 1.3).astype(np.float32)
    return out


# --- cable -----------------------------------------------------------------------------------


def _pieces(path_px: FloatArray, radius_px: FloatArray) -> list[tuple[int, int]]:
    """Split a polyline where it comes back near itself; return (start, end) index ranges.

    Consecutive pieces share one segment; each piece is drawn over the ones before it, so
    at a crossing the later part of the cable lies on top.
    """
    n = len(path_px)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path_px, axis=0).T))])
    near = 2.0 * float(radius_px.max()) + 2.0
    pieces, start = [], 0
    for k in range(1, n):
        old = np.arange(start, k)
        old = old[cum[k] - cum[old] > 4.0 * near]
        if len(old) and float(np.min(np.hypot(*(path_px[old] - path_px[k]).T))) < near \
                and k - 2 > start:
            pieces.append((start, k - 1))
            start = k - 2
    pieces.append((start, n - 1))
    return pieces


def draw_cable(img: F32, path_px: FloatArray, radius_px: FloatArray,
               colour: tuple[int, int, int], light_px: FloatArray, elevation: float,
               rng: np.random.Generator) -> F32:
    """Draw a shaded cable into the (H, W, 3) float32 image in place; return its coverage.

    Args:
        path_px: (N, 2) float64 centreline, pixel (x, y).
        radius_px: (N,) float64 half-width at each point, pixels.
        light_px: (2,) unit direction towards the light in the image plane.

    Returns:
        (H, W) float32 coverage 0..1 of the cable.
    """
    H, W = img.shape[:2]
    cover = np.zeros((H, W), np.float32)
    base = np.array(colour, np.float32) * rng.uniform(0.9, 1.1)
    lz = math.sin(elevation)
    lxy = light_px * math.cos(elevation)
    half = np.array([lxy[0], lxy[1], lz + 1.0])
    half /= np.linalg.norm(half)
    gloss = rng.uniform(0.3, 1.0)
    for idx, (i0, i1) in enumerate(_pieces(path_px, radius_px)):
        pts, rad = path_px[i0:i1 + 1], radius_px[i0:i1 + 1]
        pad = float(rad.max()) + 3.0
        x0 = max(0, math.floor(float(pts[:, 0].min()) - pad))
        y0 = max(0, math.floor(float(pts[:, 1].min()) - pad))
        x1 = min(W, math.ceil(float(pts[:, 0].max()) + pad) + 1)
        y1 = min(H, math.ceil(float(pts[:, 1].max()) + pad) + 1)
        if x1 <= x0 or y1 <= y0:
            continue
        src = np.ones((y1 - y0, x1 - x0), np.uint8)
        seg = np.zeros((y1 - y0, x1 - x0), np.int32)
        loc = np.rint((pts - [x0, y0]) * 16).astype(np.int32)
        for j in range(len(loc) - 1):
            p, q = (int(loc[j, 0]), int(loc[j, 1])), (int(loc[j + 1, 0]), int(loc[j + 1, 1]))
            cv2.line(src, p, q, 0, 1, cv2.LINE_8, shift=4)
            cv2.line(seg, p, q, j + 1, 1, cv2.LINE_8, shift=4)
        _, labels = cv2.distanceTransformWithLabels(
            src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE, labelType=cv2.DIST_LABEL_PIXEL)
        zy, zx = np.nonzero(src == 0)
        lab = labels - 1
        sidx = np.clip(seg[zy, zx][lab] - 1, 0, len(pts) - 2)
        # Exact offset from the nearest segment (the raster only says which segment).
        gy, gx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
        p0, p1 = pts[sidx], pts[sidx + 1]
        d01 = p1 - p0
        rel_x, rel_y = gx - p0[..., 0], gy - p0[..., 1]
        seg_len = np.maximum(np.hypot(d01[..., 0], d01[..., 1]), 1e-6)
        t_raw = (rel_x * d01[..., 0] + rel_y * d01[..., 1]) / (seg_len * seg_len)
        tt = np.clip(t_raw, 0.0, 1.0)
        vx_px = rel_x - tt * d01[..., 0]
        vy_px = rel_y - tt * d01[..., 1]
        r = rad[sidx] + (rad[sidx + 1] - rad[sidx]) * tt
        dist = np.hypot(vx_px, vy_px)
        alpha = np.clip(r + 0.5 - dist, 0.0, 1.0).astype(np.float32)
        # The cable's two ends are cut flat at the centreline's ends (a round cap would
        # make the drawn cable longer than the true one by a radius at each end).
        beyond = np.full_like(dist, -1.0)  # signed distance (px) past an end, along it
        if i0 == 0:
            first = sidx == 0
            beyond[first] = -t_raw[first] * seg_len[first]
        if i1 == len(path_px) - 1:
            last = sidx == len(pts) - 2
            beyond[last] = np.maximum(beyond[last], (t_raw[last] - 1.0) * seg_len[last])
        alpha *= np.clip(0.5 - beyond, 0.0, 1.0).astype(np.float32)
        if idx > 0:  # the shared first segment belongs to the piece below
            alpha[sidx == 0] = 0.0
        vx, vy = vx_px / r, vy_px / r
        vv = np.minimum(vx * vx + vy * vy, 1.0)
        nz = np.sqrt(1.0 - vv)
        diff = np.maximum(0.0, vx * lxy[0] + vy * lxy[1] + nz * lz)
        spec = np.maximum(0.0, vx * half[0] + vy * half[1] + nz * half[2]) ** 24
        shaded = base * (0.3 + 0.8 * diff)[..., None] + (90.0 * gloss * spec)[..., None]
        roi = img[y0:y1, x0:x1]
        a = alpha[..., None]
        roi[...] = roi * (1 - a) + shaded.astype(np.float32) * a
        np.maximum(cover[y0:y1, x0:x1], alpha, out=cover[y0:y1, x0:x1])
    return cover


def cable_shadow(img: F32, path_px: FloatArray, radius_px: FloatArray, offset_px: FloatArray,
                 strength: float) -> None:
    """Darken the (H, W, 3) float32 image in place under the cable's soft shadow."""
    H, W = img.shape[:2]
    m = np.zeros((H, W), np.uint8)
    r = float(np.mean(radius_px))
    # The polyline's round caps reach a radius beyond its ends: trim it by that, so the
    # shadow ends where the cable's flat-cut ends do.
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path_px, axis=0).T))])
    s = np.linspace(min(r, cum[-1] / 2), max(cum[-1] - r, cum[-1] / 2), len(path_px))
    trimmed = np.stack([np.interp(s, cum, path_px[:, 0]), np.interp(s, cum, path_px[:, 1])],
                       axis=1)
    pts = np.rint((trimmed + offset_px) * 16).astype(np.int32)
    cv2.polylines(m, [pts], False, 255, max(1, round(2 * r)), cv2.LINE_AA, shift=4)
    soft = cv2.GaussianBlur(m, (0, 0), max(1.0, 0.6 * float(np.mean(radius_px))))
    img *= (1.0 - strength * soft.astype(np.float32) / 255.0)[..., None]


# --- camera effects ---------------------------------------------------------------------------


def lighting_gain(rng: np.random.Generator, size: tuple[int, int], difficulty: float) -> F32:
    """Return an (H, W, 3) float32 gain: exposure, tint, a linear gradient and vignetting."""
    W, H = size
    w, h = max(2, W // 8), max(2, H // 8)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    u, v = (xx - w / 2) / (w / 2), (yy - h / 2) / (h / 2)
    ang = rng.uniform(0, 2 * math.pi)
    grad = 1.0 + rng.uniform(0.05, 0.1 + 0.3 * difficulty) * (math.cos(ang) * u
                                                               + math.sin(ang) * v)
    vig = 1.0 - rng.uniform(0.0, 0.15 + 0.3 * difficulty) * (u * u + v * v) / 2
    gain = (grad * vig * rng.uniform(0.85, 1.1)).astype(np.float32)
    tint = rng.uniform(0.94, 1.06, 3).astype(np.float32)
    small = gain[..., None] * tint[None, None, :]
    out: F32 = cv2.resize(small, (W, H), interpolation=cv2.INTER_LINEAR)
    return out


def camera_effects(img: F32, rng: np.random.Generator, difficulty: float) -> tuple[U8, bytes]:
    """Blur, add sensor noise and JPEG-compress the (H, W, 3) float32 image.

    Returns:
        The (H, W, 3) uint8 BGR decoded image and the JPEG bytes it decodes from.
    """
    sigma = rng.uniform(0.0, 0.4 + 1.2 * difficulty)
    if sigma > 0.25:
        img = np.asarray(cv2.GaussianBlur(img, (0, 0), sigma), dtype=np.float32)
    noise = rng.uniform(1.0, 2.0 + 6.0 * difficulty)
    # OpenCV's generator is several times faster than numpy's here; seed it from ours.
    cv2.setRNGSeed(int(rng.integers(2**31)))
    # Luminance noise per pixel, colour noise at half resolution (as demosaicing leaves it).
    H, W = img.shape[:2]
    lum = np.empty((H, W), np.float32)
    cv2.randn(lum, np.zeros(1), np.full(1, noise))
    chroma = np.empty((H // 2, W // 2, 3), np.float32)
    cv2.randn(chroma, np.zeros(1), np.full(1, 0.5 * noise))
    img += lum[..., None]
    img += cv2.resize(chroma, (W, H), interpolation=cv2.INTER_NEAREST)
    out = np.clip(img, 0, 255, out=img).astype(np.uint8)
    quality = int(rng.integers(60, 96))
    ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    dec: U8 = np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR), dtype=np.uint8)
    return dec, buf.tobytes()
