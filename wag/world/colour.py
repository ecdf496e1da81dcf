"""Colours shared by the aerial and the panorama renderers.

One palette makes the two views agree: a material has a roof colour and a facade colour of
the same family (red brick roofs are brick-toned, glass towers blue-grey), every surface class
has one ground colour, and vegetation follows the capture's season. Colours are linear RGB in
``[0, 1]``; :func:`finish` applies a capture's colour balance, exposure, gamma, haze and
sensor noise and converts to uint8.
"""

from __future__ import annotations

import functools

import numpy as np

from wag.world import pmath as pm
from wag.world import vocab as V
from wag.world.capture import Capture, changed_mask

#: ground colour per surface class (vegetation classes are replaced by the season colour)
CLASS_RGB = np.zeros((V.N_CLASSES, 3), np.float32)
for _k, _c in {
    V.GRASS: (0.33, 0.45, 0.22),
    V.ROAD: (0.27, 0.27, 0.28),
    V.SIDEWALK: (0.64, 0.62, 0.58),
    V.MARK_W: (0.88, 0.88, 0.84),
    V.MARK_Y: (0.86, 0.72, 0.25),
    V.BUILDING: (0.5, 0.5, 0.5),
    V.WATER: (0.14, 0.27, 0.36),
    V.TREE: (0.18, 0.32, 0.14),
    V.RAIL: (0.45, 0.41, 0.36),
    V.PARKING: (0.36, 0.36, 0.37),
    V.YARD: (0.40, 0.46, 0.27),
    V.PLAZA: (0.68, 0.65, 0.60),
    V.BEACH: (0.82, 0.76, 0.60),
    V.ALLEY: (0.47, 0.46, 0.44),
    V.TRACK: (0.22, 0.19, 0.17),
    V.DIRT: (0.52, 0.47, 0.40),
    V.CAR: (0.5, 0.5, 0.52),
}.items():
    CLASS_RGB[_k] = _c

#: roof and facade colour per material (same family)
ROOF_RGB = np.array(
    [
        (0.50, 0.28, 0.22),
        (0.40, 0.31, 0.25),
        (0.62, 0.62, 0.60),
        (0.34, 0.42, 0.50),
        (0.21, 0.21, 0.22),
        (0.74, 0.75, 0.76),
        (0.70, 0.64, 0.53),
        (0.36, 0.36, 0.39),
        (0.84, 0.80, 0.70),
        (0.66, 0.33, 0.22),
        (0.44, 0.60, 0.62),
    ],
    np.float32,
)
FACADE_RGB = np.array(
    [
        (0.60, 0.28, 0.20),
        (0.46, 0.33, 0.24),
        (0.70, 0.69, 0.66),
        (0.30, 0.44, 0.56),
        (0.32, 0.31, 0.30),
        (0.86, 0.87, 0.87),
        (0.78, 0.70, 0.57),
        (0.62, 0.60, 0.56),
        (0.92, 0.88, 0.76),
        (0.80, 0.55, 0.42),
        (0.50, 0.70, 0.72),
    ],
    np.float32,
)
#: texture strength per class (fine grain, coarse mottling)
TEX_FINE = np.full(V.N_CLASSES, 0.06, np.float32)
TEX_COARSE = np.full(V.N_CLASSES, 0.05, np.float32)
for _k in (V.GRASS, V.YARD, V.TREE):
    TEX_FINE[_k], TEX_COARSE[_k] = 0.14, 0.16
for _k in (V.WATER,):
    TEX_FINE[_k], TEX_COARSE[_k] = 0.03, 0.08
for _k in (V.MARK_W, V.MARK_Y):
    TEX_FINE[_k] = 0.03

SUMMER_GRASS, DRY_GRASS = np.array([0.30, 0.46, 0.20]), np.array([0.52, 0.48, 0.28])
SUMMER_TREE, AUTUMN_TREE = np.array([0.16, 0.31, 0.12]), np.array([0.50, 0.34, 0.14])
CAR_RGB = np.array(
    [
        (0.85, 0.85, 0.86),
        (0.08, 0.08, 0.09),
        (0.55, 0.56, 0.58),
        (0.55, 0.10, 0.09),
        (0.12, 0.20, 0.45),
        (0.35, 0.35, 0.36),
        (0.75, 0.72, 0.60),
    ],
    np.float32,
)

_TEX = 509  # texture period in pixels (prime, so it never lines up with tiles)


def _textures() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(2024)
    fine = rng.uniform(-1.0, 1.0, (_TEX, _TEX)).astype(np.float32)
    coarse = pm.gaussian(rng.normal(0.0, 1.0, (_TEX, _TEX)), sigma=6, mode="wrap")
    coarse = (coarse / (np.abs(coarse).max() + 1e-9)).astype(np.float32)
    noise = rng.normal(0.0, 1.0, (_TEX, _TEX)).astype(np.float32)
    return np.stack([fine, coarse, noise])


TEXTURES = _textures()


def texture(
    kind: int, gr: np.ndarray, gc: np.ndarray, offset: tuple[int, int] = (0, 0)
) -> np.ndarray:
    """Texture ``kind`` (0 fine, 1 coarse, 2 gaussian noise) at global pixel indices.

    ``gr, gc`` broadcast together; a column ``(H, 1)`` and a row ``(1, W)`` take a fast path.
    """
    t = TEXTURES[kind]
    gr, gc = np.asarray(gr), np.asarray(gc)
    if gr.ndim == 2 and gc.ndim == 2 and gr.shape[1] == 1 and gc.shape[0] == 1:
        return t[(gr[:, 0] + offset[0]) % _TEX][:, (gc[0] + offset[1]) % _TEX]
    return t[(gr + offset[0]) % _TEX, (gc + offset[1]) % _TEX]


def vegetation(cap: Capture) -> tuple[np.ndarray, np.ndarray]:
    s = cap.season
    return (1 - s) * SUMMER_GRASS + s * DRY_GRASS, (1 - s) * SUMMER_TREE + s * AUTUMN_TREE


def materials_in_capture(mat: np.ndarray, obj: np.ndarray, cap: Capture) -> np.ndarray:
    """Building materials as seen in this capture (changed buildings take another one)."""
    ch = changed_mask(obj, cap)
    if not ch.any():
        return mat
    out = mat.copy()
    out[ch] = (
        mat[ch].astype(np.int64) + 1 + (obj[ch].astype(np.int64) % (V.N_MATERIALS - 1))
    ) % V.N_MATERIALS
    return out


TONE_AMP = np.zeros(V.N_CLASSES, np.float32)
TONE_AMP[V.BUILDING], TONE_AMP[V.TREE] = 0.32, 0.30


def palette(cap: Capture, roof: bool = True) -> np.ndarray:
    """``(N_CLASSES + N_MATERIALS, 3)`` float32: class colours (vegetation in the capture's
    season), then the roof (or facade) colour of each material."""
    grass, tree = vegetation(cap)
    lut = np.concatenate([CLASS_RGB, ROOF_RGB if roof else FACADE_RGB]).copy()
    lut[V.GRASS], lut[V.YARD], lut[V.TREE] = grass, grass * 1.08, tree
    return lut


def surface_rgb(
    cls: np.ndarray,
    mat: np.ndarray,
    obj: np.ndarray,
    gr: np.ndarray,
    gc: np.ndarray,
    cap: Capture,
    roof: bool = True,
) -> np.ndarray:
    """``(..., 3)`` float32 linear colour of surfaces seen from above (roofs for buildings).

    ``gr, gc``: global pixel indices (row southwards, column eastwards) for textures;
    per-object tone from ``obj``; changed buildings of the capture take another material.
    """
    key = cls.astype(np.int16)
    b = cls == V.BUILDING
    if b.any():
        key[b] = V.N_CLASSES + materials_in_capture(mat[b], obj[b], cap)
    # np.take: the same gathers as fancy indexing, several times faster on large windows
    rgb = np.take(palette(cap, roof), key, axis=0)
    f = np.take(TONE_AMP, cls) * ((obj & 255).astype(np.float32) * (1.0 / 255.0) - 0.5)
    f += 1.0
    t = np.take(TEX_FINE, cls)
    t *= texture(0, gr, gc)
    f += t
    t = np.take(TEX_COARSE, cls)
    t *= texture(1, gr // 2, gc // 2)
    f += t
    rgb *= f[..., None]
    return rgb


@functools.lru_cache(maxsize=64)
def _gamma_lut(gamma: float, haze: float, c: int, noisy: bool) -> np.ndarray:
    """The camera's gamma-and-haze table of channel ``c`` (read-only, one per capture): float32
    levels before the sensor noise, or rounded uint8 when there is none."""
    lv = np.arange(256, dtype=np.float32) / 255.0
    haze_rgb = np.array([0.75, 0.78, 0.82], np.float32)
    lut = pm.power(lv, gamma) * (1.0 - haze) + haze * haze_rgb[c]
    lut = lut * 255.0 + (0.0 if noisy else 0.5)
    out = lut if noisy else np.clip(lut, 0, 255).astype(np.uint8)
    out.flags.writeable = False
    return out


def finish(rgb: np.ndarray, cap: Capture, gr: np.ndarray, gc: np.ndarray) -> np.ndarray:
    """Apply the capture's camera to linear colours -> uint8: colour balance and exposure,
    then gamma and haze (a per-channel lookup table), then sensor noise."""
    scale = (255.0 * cap.exposure) * np.asarray(cap.gain, np.float32)
    q = np.empty(rgb.shape, np.uint8)
    np.multiply(rgb, scale, out=rgb)  # in place: the same values as clip(rgb * scale + 0.5)
    rgb += 0.5
    np.clip(rgb, 0, 255, out=rgb)
    q[...] = rgb
    out = np.empty(rgb.shape, np.float32) if cap.noise_std > 0 else np.empty(rgb.shape, np.uint8)
    for c in range(3):
        lut = _gamma_lut(float(cap.gamma), float(cap.haze), c, cap.noise_std > 0)
        out[..., c] = lut[q[..., c]]
    if cap.noise_std <= 0:
        return out
    noise = texture(2, gr, gc, cap.noise_offset)
    noise *= cap.noise_std
    out += noise[..., None]
    out += 0.5
    np.clip(out, 0, 255, out=out)
    return out.astype(np.uint8)
