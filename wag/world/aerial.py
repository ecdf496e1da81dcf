"""Aerial renderer: orthophotos of rasterised layers under one capture.

A true orthophoto (no building lean): roofs coloured by material with per-building tone and
texture, roads with lane markings, sidewalks, tree crowns, water, parked cars of the capture,
and cast shadows computed from the height field and the capture's sun (a point is shadowed
when, walking towards the sun, some surface rises above the sun ray through it).
"""

from __future__ import annotations

import math

import numpy as np

from wag.world import pmath as pm
from wag.world.capture import Capture, cars_present
from wag.world.colour import CAR_RGB, finish, surface_rgb
from wag.world.raster import Layers


def shadow_mask(
    height: np.ndarray,
    res: float,
    cap: Capture,
    max_px: int = 256,
    n_steps: int = 24,
    crop: tuple[int, int, int, int] | None = None,
) -> np.ndarray:
    """``(H, W)`` bool: pixels in the shadow of taller surfaces for the capture's sun.

    Tests ``n_steps`` distances (geometric, 1 px to the longest shadow, at most ``max_px``)
    along the horizontal direction towards the sun; beyond the window's edge the surface counts
    as flat ground. ``crop = (r0, c0, h, w)``: the ``(h, w)`` mask of that part of the window
    only (the rest still casts shadows into it), equal to the same crop of the whole mask.
    """
    H, W = height.shape
    r0, c0, h, w = crop if crop is not None else (0, 0, H, W)
    hmax = float(height.max()) if height.size else 0.0
    out = np.zeros((h, w), bool)
    if hmax <= 0.5:
        return out
    tan_el = pm.tan(math.radians(cap.sun_el_deg))
    k_max = min(hmax / tan_el / res, float(max_px))
    if k_max < 1:
        return out
    de, dn = cap.sun_dir
    own = height[r0 : r0 + h, c0 : c0 + w]
    for k in np.unique(np.rint(np.geomspace(1.0, k_max, n_steps))):
        dr, dc = int(round(-k * dn)), int(round(k * de))
        if dr == 0 and dc == 0:
            continue
        dist = pm.hypot(dr, dc) * res
        # out[i, j] |= height[r0 + i + dr, c0 + j + dc] (0 off the window) > own[i, j] + thr
        thr = dist * tan_el + 0.3
        ia, ib = max(0, -r0 - dr), min(h, H - r0 - dr)
        ja, jb = max(0, -c0 - dc), min(w, W - c0 - dc)
        if ib > ia and jb > ja:
            src = height[r0 + ia + dr : r0 + ib + dr, c0 + ja + dc : c0 + jb + dc]
            out[ia:ib, ja:jb] |= src > own[ia:ib, ja:jb] + thr
        ia, ib, ja, jb = max(ia, 0), max(ib, ia), max(ja, 0), max(jb, ja)
        for rs, cs in (
            (slice(0, ia), slice(0, w)),
            (slice(ib, h), slice(0, w)),
            (slice(ia, ib), slice(0, ja)),
            (slice(ia, ib), slice(jb, w)),
        ):
            if rs.stop > rs.start and cs.stop > cs.start:
                out[rs, cs] |= 0.0 > own[rs, cs] + thr
    return out


def ortho(
    layers: Layers,
    cap: Capture,
    gr0: int,
    gc0: int,
    shadow_px: int = 256,
    crop: tuple[int, int, int, int] | None = None,
) -> np.ndarray:
    """``(h, w, 3)`` uint8 orthophoto of ``layers`` under ``cap``.

    ``gr0, gc0``: global pixel index of the layers' top-left pixel (textures and noise are
    tied to the ground, so overlapping windows agree). ``crop = (r0, c0, h, w)`` colours only
    that part of the window (the rest serves as margin for shadows); default: all of it.
    """
    H, W = layers.shape
    r0, c0, h, w = crop if crop is not None else (0, 0, H, W)
    sh = shadow_mask(layers.height, layers.res, cap, max_px=shadow_px, crop=(r0, c0, h, w))
    lay = layers.crop(r0, c0, h, w)
    gr = (gr0 + r0 + np.arange(h))[:, None]
    gc = (gc0 + c0 + np.arange(w))[None, :]
    rgb = surface_rgb(lay.cls, lay.mat, lay.obj, gr, gc, cap)
    rgb[sh] *= np.array([0.50, 0.53, 0.60], np.float32)
    _draw_cars(rgb, lay, cap)
    return finish(rgb, cap, gr, gc)


def _draw_cars(rgb: np.ndarray, layers: Layers, cap: Capture) -> None:
    """Paint the capture's parked cars as boxes 4.4 x 1.9 m (pixel bounds rounded half to even,
    at least one pixel), later cars over earlier ones."""
    if not len(layers.cars):
        return
    cars = layers.cars[cars_present(layers.cars[:, 3], cap)]
    if not len(cars):
        return
    H, W = layers.shape
    x0, _, _, y1 = layers.bounds
    res = layers.res
    x, y, along = cars[:, 0], cars[:, 1], cars[:, 2] != 0
    hx, hy = np.where(along, 2.2, 0.95), np.where(along, 0.95, 2.2)
    c0 = np.rint((x - hx - x0) / res).astype(np.int64)
    c1 = np.rint((x + hx - x0) / res).astype(np.int64)
    r0 = np.rint((y1 - y - hy) / res).astype(np.int64)
    r1 = np.rint((y1 - y + hy) / res).astype(np.int64)
    c1, r1 = np.minimum(np.maximum(c1, c0 + 1), W), np.minimum(np.maximum(r1, r0 + 1), H)
    c0, r0 = np.maximum(c0, 0), np.maximum(r0, 0)
    ok = (c1 > c0) & (r1 > r0)
    if not ok.any():
        return
    k = np.nonzero(ok)[0]  # painting order
    c0, c1, r0, r1 = c0[k], c1[k], r0[k], r1[k]
    # every pixel of every box (a box padded to the largest one, padding masked out)
    dr = np.arange(int((r1 - r0).max()))
    dc = np.arange(int((c1 - c0).max()))
    rr = r0[:, None, None] + dr[None, :, None]
    cc = c0[:, None, None] + dc[None, None, :]
    inside = (rr < r1[:, None, None]) & (cc < c1[:, None, None])
    pix = np.broadcast_to(rr * W + cc, inside.shape)[inside]
    car = np.broadcast_to(np.arange(len(k))[:, None, None], inside.shape)[inside]
    # the last box over a pixel colours it
    order = np.lexsort((car, pix))
    pix, car = pix[order], car[order]
    last = np.append(pix[1:] != pix[:-1], True)
    colour = CAR_RGB[cars[k, 3].astype(np.int64) % len(CAR_RGB)]
    pix = pix[last]
    rgb[pix // W, pix % W] = colour[car[last]]
