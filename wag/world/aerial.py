"""Aerial renderer: orthophotos of rasterised layers under one capture.

A true orthophoto (no building lean): roofs coloured by material with per-building tone and
texture, roads with lane markings, sidewalks, tree crowns, water, parked cars of the capture,
and cast shadows computed from the height field and the capture's sun (a point is shadowed
when, walking towards the sun, some surface rises above the sun ray through it).
"""

from __future__ import annotations

import math

import numpy as np

from wag.world.capture import Capture, cars_present
from wag.world.colour import CAR_RGB, finish, surface_rgb
from wag.world.raster import Layers


def _shift(a: np.ndarray, dr: int, dc: int) -> np.ndarray:
    """``out[r, c] = a[r + dr, c + dc]`` (zero outside)."""
    H, W = a.shape
    out = np.zeros_like(a)
    r0, r1 = max(0, -dr), min(H, H - dr)
    c0, c1 = max(0, -dc), min(W, W - dc)
    if r1 > r0 and c1 > c0:
        out[r0:r1, c0:c1] = a[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
    return out


def shadow_mask(
    height: np.ndarray, res: float, cap: Capture, max_px: int = 256, n_steps: int = 24
) -> np.ndarray:
    """``(H, W)`` bool: pixels in the shadow of taller surfaces for the capture's sun.

    Tests ``n_steps`` distances (geometric, 1 px to the longest shadow, at most ``max_px``)
    along the horizontal direction towards the sun.
    """
    hmax = float(height.max()) if height.size else 0.0
    out = np.zeros(height.shape, bool)
    if hmax <= 0.5:
        return out
    tan_el = math.tan(math.radians(cap.sun_el_deg))
    k_max = min(hmax / tan_el / res, float(max_px))
    if k_max < 1:
        return out
    de, dn = cap.sun_dir
    for k in np.unique(np.rint(np.geomspace(1.0, k_max, n_steps))):
        dr, dc = int(round(-k * dn)), int(round(k * de))
        if dr == 0 and dc == 0:
            continue
        dist = math.hypot(dr, dc) * res
        out |= _shift(height, dr, dc) > height + (dist * tan_el + 0.3)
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
    sh = shadow_mask(layers.height, layers.res, cap, max_px=shadow_px)[r0 : r0 + h, c0 : c0 + w]
    lay = layers.crop(r0, c0, h, w)
    gr = (gr0 + r0 + np.arange(h))[:, None]
    gc = (gc0 + c0 + np.arange(w))[None, :]
    rgb = surface_rgb(lay.cls, lay.mat, lay.obj, gr, gc, cap)
    rgb[sh] *= np.array([0.50, 0.53, 0.60], np.float32)
    _draw_cars(rgb, lay, cap)
    return finish(rgb, cap, gr, gc)


def _draw_cars(rgb: np.ndarray, layers: Layers, cap: Capture) -> None:
    if not len(layers.cars):
        return
    cars = layers.cars[cars_present(layers.cars[:, 3], cap)]
    H, W = layers.shape
    x0, _, _, y1 = layers.bounds
    res = layers.res
    for x, y, along_x, h in cars:
        hx, hy = (2.2, 0.95) if along_x else (0.95, 2.2)
        c0, c1 = int(round((x - hx - x0) / res)), int(round((x + hx - x0) / res))
        r0, r1 = int(round((y1 - y - hy) / res)), int(round((y1 - y + hy) / res))
        c0, c1, r0, r1 = max(c0, 0), min(max(c1, c0 + 1), W), max(r0, 0), min(max(r1, r0 + 1), H)
        if c1 > c0 and r1 > r0:
            rgb[r0:r1, c0:c1] = CAR_RGB[int(h) % len(CAR_RGB)]
