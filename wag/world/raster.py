"""Rasterise a city plan over any window at any ground resolution into capture-free layers.

Layers (all ``(H, W)``, row 0 at the window's north edge, column 0 at its west edge, pixel
``(r, c)`` centred at ``x = x0 + (c + 0.5) res``, ``y = y1 - (r + 0.5) res``):

* ``cls`` uint8 surface class (:mod:`wag.world.plan`),
* ``height`` float32 metres above ground (buildings, tree crowns),
* ``mat`` uint8 building material,
* ``obj`` uint16 per-object random word (tone jitter, per-capture change draws).

Buildings, yards and parks are polygons: axis-aligned rectangles when the plan has no warp
(exact pixel-centre test by slicing), warped quadrilaterals through
``skimage.draw.polygon`` otherwise. Tree crowns are stamped as domes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wag.world.fields import GlobalFeatures, global_trees, surface_classes
from wag.world.plan import BlockFeatures, CityPlan
from wag.world.vocab import BUILDING, GRASS, PARKING, RAIL, ROAD, TRACK, TREE, WATER


@dataclass
class Layers:
    """Rasterised plan over ``bounds = (x0, y0, x1, y1)`` at ``res`` m/px (see module doc).

    ``cars`` ``(K, 4)`` float64: ``x, y, along_x (0/1), hash`` parking slots in the window
    (whether a car stands there is decided per capture).
    """

    cls: np.ndarray
    height: np.ndarray
    mat: np.ndarray
    obj: np.ndarray
    bounds: tuple[float, float, float, float]
    res: float
    cars: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.cls.shape

    def crop(self, r0: int, c0: int, h: int, w: int) -> Layers:
        x0, _, _, y1 = self.bounds
        nb = (
            x0 + c0 * self.res,
            y1 - (r0 + h) * self.res,
            x0 + (c0 + w) * self.res,
            y1 - r0 * self.res,
        )
        sl = (slice(r0, r0 + h), slice(c0, c0 + w))
        return Layers(
            self.cls[sl], self.height[sl], self.mat[sl], self.obj[sl], nb, self.res, self.cars
        )


def window_shape(bounds: tuple[float, float, float, float], res: float) -> tuple[int, int]:
    x0, y0, x1, y1 = bounds
    return int(round((y1 - y0) / res)), int(round((x1 - x0) / res))


def features_in(
    plan: CityPlan, bounds: tuple[float, float, float, float], pad: float = 30.0
) -> BlockFeatures:
    """Vector content of every block that may touch ``bounds`` (ground metres)."""
    x0, y0, x1, y1 = bounds
    m = 1.5 * plan.warp_a + pad
    xs = np.array([x0, x1, x0, x1, 0.5 * (x0 + x1)])
    ys = np.array([y0, y0, y1, y1, 0.5 * (y0 + y1)])
    u, v = plan.unwarp(xs, ys)
    anchors = plan.blocks_in_uv(u.min() - m, v.min() - m, u.max() + m, v.max() + m)
    return BlockFeatures.concat([plan.block_features(a) for a in anchors])


def rasterise(
    plan: CityPlan, feats: GlobalFeatures, bounds: tuple[float, float, float, float], res: float
) -> Layers:
    """Layers of the plan over ``bounds`` at ``res`` metres per pixel."""
    if res <= 0:
        raise ValueError(f"res must be positive metres per pixel; got {res}")
    x0, y0, x1, y1 = bounds
    H, W = window_shape(bounds, res)
    bf = features_in(plan, bounds)
    xs = x0 + (np.arange(W) + 0.5) * res
    ys = y1 - (np.arange(H) + 0.5) * res
    # 1. block rectangles, in order (later over earlier). They are axis-aligned rectangles of
    #    the warped plane: rasterised there exactly (pixel-centre test), then, for a warped
    #    plan, resampled to the ground through the inverse warp (nearest neighbour).
    uv = None
    if plan.warp_a == 0.0:
        cls, height, mat, obj = _empty_layers(H, W)
        _fill_rects(bf, (x0, y0, x1, y1), res, cls, height, mat, obj)
    else:
        (cls, height, mat, obj), uv = _warped_rects(plan, bf, bounds, res)
    # 2. streets and global features override block content
    s = surface_classes(plan, feats, xs[None, :], ys[:, None], res, uv=uv)
    over = s >= 0
    cls[over] = s[over].astype(np.uint8)
    height[over] = 0.0
    mat[over] = 0
    obj[over] = 0
    # 3. tree crowns (domes), not on roads, rail or water
    _plant_trees(plan, feats, bf, bounds, res, cls, height, obj)
    # 4. car slots (drawn per capture)
    cars = _car_slots(plan, feats, bf, bounds, res)
    cls[(cls == PARKING) & (height > 0)] = BUILDING
    return Layers(cls, height, mat, obj, (x0, y0, x1, y1), float(res), cars)


def _empty_layers(h: int, w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(h, w)`` layers before any block: grass, no height, material or object word."""
    return (
        np.full((h, w), GRASS, np.uint8),
        np.zeros((h, w), np.float32),
        np.zeros((h, w), np.uint8),
        np.zeros((h, w), np.uint16),
    )


def _warped_rects(
    plan: CityPlan, bf: BlockFeatures, bounds: tuple[float, float, float, float], res: float
) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, np.ndarray]]:
    """The block rectangles of a warped plan: painted on the plane over the window's inverse
    warp, then looked up per ground pixel. Returns the four layers and the ``(u, v)`` plane
    coordinates of the pixel centres."""
    x0, _, _, y1 = bounds
    H, W = window_shape(bounds, res)
    # the warp is smooth: invert it on a coarse lattice, interpolate
    step = max(1, int(8.0 / res))
    cu, cv = plan.unwarp(
        *np.meshgrid(
            x0 + (np.arange(0, W + step, step) + 0.5) * res,
            y1 - (np.arange(0, H + step, step) + 0.5) * res,
        )
    )
    fr, fc = np.arange(H) / step, np.arange(W) / step
    uv = (_bilinear(cu, fr, fc), _bilinear(cv, fr, fc))
    ub = (
        float(uv[0].min()) - 2 * res,
        float(uv[1].min()) - 2 * res,
        float(uv[0].max()) + 2 * res,
        float(uv[1].max()) + 2 * res,
    )
    h2, w2 = window_shape(ub, res)
    ub = (ub[0], ub[3] - h2 * res, ub[0] + w2 * res, ub[3])
    lay = _empty_layers(h2, w2)
    _fill_rects(bf, ub, res, *lay)
    # nearest-neighbour look-up of each ground pixel's plane position (an index gather)
    rr = np.clip(np.floor((ub[3] - uv[1]) / res).astype(np.int64), 0, h2 - 1)
    cc = np.clip(np.floor((uv[0] - ub[0]) / res).astype(np.int64), 0, w2 - 1)
    return tuple(a[rr, cc] for a in lay), uv


def _plant_trees(
    plan: CityPlan,
    feats: GlobalFeatures,
    bf: BlockFeatures,
    bounds: tuple[float, float, float, float],
    res: float,
    cls: np.ndarray,
    height: np.ndarray,
    obj: np.ndarray,
) -> None:
    """Stamp the blocks' and the lakefront's tree crowns near the window into the layers, in
    place, except where a road, rail or water lies under a tree's centre."""
    x0, y0, x1, y1 = bounds
    trees = np.zeros((0, 5))
    if len(bf.trees):
        tx, ty = plan.warp(bf.trees[:, 0], bf.trees[:, 1])
        trees = np.stack(
            [tx, ty, bf.trees[:, 2], bf.trees[:, 3], bf.tree_hash.astype(np.float64)], 1
        )
    trees = np.concatenate([trees, global_trees(plan, feats, bounds)])
    if len(trees):
        pad = trees[:, 2] + res
        keep = (
            (trees[:, 0] > x0 - pad)
            & (trees[:, 0] < x1 + pad)
            & (trees[:, 1] > y0 - pad)
            & (trees[:, 1] < y1 + pad)
        )
        trees = trees[keep]
    if len(trees):
        sc = surface_classes(plan, feats, trees[:, 0], trees[:, 1], res)
        trees = trees[~np.isin(sc, (ROAD, WATER, RAIL, TRACK))]
        _stamp_trees(trees, cls, height, obj, bounds, res)


def _car_slots(
    plan: CityPlan,
    feats: GlobalFeatures,
    bf: BlockFeatures,
    bounds: tuple[float, float, float, float],
    res: float,
) -> np.ndarray:
    """``(K, 4)`` parking slots (``x, y, along_x, hash``) within 5 m of the window, on a road
    or on block content."""
    x0, y0, x1, y1 = bounds
    cars = np.zeros((0, 4))
    if len(bf.cars):
        cx, cy = plan.warp(bf.cars[:, 0], bf.cars[:, 1])
        inside = (cx > x0 - 5) & (cx < x1 + 5) & (cy > y0 - 5) & (cy < y1 + 5)
        cars = np.stack([cx, cy, bf.cars[:, 2], bf.cars[:, 3]], 1)[inside]
        if len(cars):
            sc = surface_classes(plan, feats, cars[:, 0], cars[:, 1], res)
            cars = cars[(sc == ROAD) | (sc == -1)]
    return cars


def _fill_rects(
    bf: BlockFeatures,
    bounds: tuple[float, float, float, float],
    res: float,
    cls: np.ndarray,
    height: np.ndarray,
    mat: np.ndarray,
    obj: np.ndarray,
) -> None:
    """Paint the feature rectangles (plane coordinates) into layers over ``bounds``: pixels
    whose centres lie inside ``[u0, u1) x [v0, v1)``, later rectangles over earlier ones."""
    if not len(bf.rects):
        return
    x0, _, _, y1 = bounds
    H, W = cls.shape
    c0 = np.clip(np.ceil((bf.rects[:, 0] - x0) / res - 0.5), 0, W).astype(np.int64)
    c1 = np.clip(np.ceil((bf.rects[:, 2] - x0) / res - 0.5), 0, W).astype(np.int64)
    r0 = np.clip(np.ceil((y1 - bf.rects[:, 3]) / res - 0.5), 0, H).astype(np.int64)
    r1 = np.clip(np.ceil((y1 - bf.rects[:, 1]) / res - 0.5), 0, H).astype(np.int64)
    for k in np.nonzero((c1 > c0) & (r1 > r0))[0]:
        sl = (slice(r0[k], r1[k]), slice(c0[k], c1[k]))
        cls[sl] = bf.rect_cls[k]
        height[sl] = bf.rect_h[k]
        mat[sl] = bf.rect_mat[k]
        obj[sl] = bf.rect_hash[k]


def _bilinear(a: np.ndarray, fr: np.ndarray, fc: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of lattice values ``a`` at fractional rows ``fr`` x columns ``fc``."""
    r0 = np.minimum(fr.astype(np.int64), a.shape[0] - 2)
    c0 = np.minimum(fc.astype(np.int64), a.shape[1] - 2)
    tr, tc = (fr - r0)[:, None], (fc - c0)[None, :]
    a00, a01 = a[r0][:, c0], a[r0][:, c0 + 1]
    a10, a11 = a[r0 + 1][:, c0], a[r0 + 1][:, c0 + 1]
    return (a00 * (1 - tc) + a01 * tc) * (1 - tr) + (a10 * (1 - tc) + a11 * tc) * tr


def _stamp_trees(
    trees: np.ndarray,
    cls: np.ndarray,
    height: np.ndarray,
    obj: np.ndarray,
    bounds: tuple[float, float, float, float],
    res: float,
) -> None:
    """Stamp dome-shaped crowns: height ``h (0.7 + 0.3 sqrt(1 - (d/r)^2))`` inside radius r."""
    H, W = cls.shape
    x0, _, _, y1 = bounds
    rc = (y1 - trees[:, 1]) / res - 0.5
    cc = (trees[:, 0] - x0) / res - 0.5
    rpx = trees[:, 2] / res
    for rq in np.unique(np.ceil(rpx).astype(np.int64)):
        sel = np.ceil(rpx).astype(np.int64) == rq
        off = np.arange(-rq, rq + 1)
        dr, dc = np.meshgrid(off, off, indexing="ij")
        dr, dc = dr.ravel(), dc.ravel()
        R = np.rint(rc[sel])[:, None].astype(np.int64) + dr[None]
        C = np.rint(cc[sel])[:, None].astype(np.int64) + dc[None]
        d2 = ((R - rc[sel][:, None]) ** 2 + (C - cc[sel][:, None]) ** 2) / (rpx[sel][:, None] ** 2)
        ok = (d2 < 1.0) & (R >= 0) & (R < H) & (C >= 0) & (C < W)
        hh = (trees[sel, 3][:, None] * (0.7 + 0.3 * np.sqrt(np.clip(1.0 - d2, 0.0, 1.0)))).astype(
            np.float32
        )
        oo = np.broadcast_to(trees[sel, 4][:, None].astype(np.uint16), hh.shape)
        R, C, hh, oo = R[ok], C[ok], hh[ok], oo[ok]
        # keep the higher surface; order so that the highest write wins
        order = np.argsort(hh, kind="stable")
        R, C, hh, oo = R[order], C[order], hh[order], oo[order]
        win = hh > height[R, C]
        R, C, hh, oo = R[win], C[win], hh[win], oo[win]
        not_water = cls[R, C] != WATER
        R, C, hh, oo = R[not_water], C[not_water], hh[not_water], oo[not_water]
        height[R, C] = hh
        cls[R, C] = TREE
        obj[R, C] = oo


def pixel_of_xy(
    bounds: tuple[float, float, float, float], res: float, x: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Row/column (float) of points in a window (pixel centres at integers)."""
    x0, _, _, y1 = bounds
    return (y1 - np.asarray(y)) / res - 0.5, (np.asarray(x) - x0) / res - 0.5
