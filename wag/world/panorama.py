"""Panorama renderer: a height-field ray caster producing 360-degree equirectangular images.

Conventions (the :class:`wag.data.pairs.PairSample` ones):

* north-aligned: column ``c`` looks at azimuth ``360 c / W`` degrees, clockwise from north
  (column 0 north, ``W/4`` east, ``W/2`` south, ``3W/4`` west);
* row ``r`` looks at elevation ``E (1 - 2 (r + 0.5) / H)`` degrees: ``+E`` at the top,
  ``-E`` at the bottom, the horizon between rows ``H/2 - 1`` and ``H/2`` (``E = 45`` by
  default, ``render.pano_elevation_deg``);
* the camera stands ``render.camera_height_m`` (2.5 m) above the ground at ``xy``.

Algorithm: for each column, the height field is sampled at ``K`` distances (geometric, 0.6 m
to ``render.pano_range_m``); the elevation angle of each sample's top is
``atan((h - cam) / d)`` and its running maximum over distance is the skyline seen so far. The
ray of row elevation ``e`` first meets a surface at the first sample whose running maximum
reaches ``e`` (facade, tree or ground); rows above the whole skyline see the sky. Facades take
their building's material colour (the same family as its roof from above), windows by floor,
and shading from the facade normal (height-field gradient) and the capture's sun.
"""

from __future__ import annotations

import functools
import math
import zlib
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from wag.world import pmath as pm
from wag.world import vocab as V
from wag.world.capture import changed_mask, is_ground
from wag.world.colour import (
    CAR_RGB,
    FACADE_RGB,
    finish,
    materials_in_capture,
    surface_rgb,
    texture,
    vegetation,
)

if TYPE_CHECKING:
    from wag.world.camera import Camera

_SKY_ZENITH = np.array([0.36, 0.54, 0.84], np.float32)
_SKY_HORIZON = np.array([0.80, 0.85, 0.90], np.float32)
_WINDOW = np.array([0.13, 0.16, 0.20], np.float32)


def pano_angles(size: tuple[int, int], elevation_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth ``(W,)`` and elevation ``(H,)`` radians of the pixel centres (see module doc)."""
    H, W = size
    az = 2.0 * math.pi * np.arange(W) / W
    el = math.radians(elevation_deg) * (1.0 - 2.0 * (np.arange(H) + 0.5) / H)
    return az, el


@functools.lru_cache(maxsize=16)
def _angle_tables(H: int, W: int, elevation_deg: float) -> tuple[np.ndarray, ...]:
    """``(az, el, sin az, cos az, tan el)`` of a panorama size, computed once (read-only)."""
    az, el = pano_angles((H, W), elevation_deg)
    sa, ca = pm.sincos(az)
    out = (az, el, sa, ca, pm.tan(el))
    for a in out:
        a.flags.writeable = False
    return out


def render_panorama(
    world, xy, size: tuple[int, int] = (64, 256), capture: int | str = 0
) -> np.ndarray:
    """``(H, W, 3)`` uint8 panorama at ``xy`` from ground capture ``capture`` (module doc)."""
    H, W = _pano_size(size, capture)
    _, el, sa, ca, tan_el = _angle_tables(H, W, float(world.config["render"]["pano_elevation_deg"]))
    return _render(world, xy, capture, sa, ca, el, tan_el)


def render_view(
    world, xy, heading_deg: float, camera: Camera, capture: int | str = 0
) -> np.ndarray:
    """``(H, W, 3)`` uint8 image of ``camera`` (:class:`wag.world.camera.Camera`) at ``xy``
    facing ``heading_deg`` (clockwise from north; plus the camera's mounting yaw), from ground
    capture ``capture``: the same ray caster, layers and capture as :func:`render_panorama`.
    The 360-degree camera is exactly :func:`render_panorama` at its size (north-aligned,
    whatever the heading)."""
    if camera.kind == "panorama":
        return render_panorama(world, xy, camera.size, capture)
    _pano_size((2, 4), capture)  # a ground capture
    sa, ca, el, tan_el = _view_tables(camera, heading_deg)
    return _render(world, xy, capture, sa, ca, el, tan_el)


def view_rays(world, xy, heading_deg: float, camera: Camera, capture: int | str = 0) -> Rays:
    """What :func:`render_view` traces before shading: the sampled layers along every column's
    ray and each pixel's hit (:class:`Rays`), for tests and diagnostics."""
    if camera.kind == "panorama":
        H, W = _pano_size(camera.size, capture)
        r = world.config["render"]
        _, el, sa, ca, _ = _angle_tables(H, W, float(r["pano_elevation_deg"]))
        el = np.broadcast_to(el[None, :], (W, H))
    else:
        _pano_size((2, 4), capture)
        sa, ca, el, _ = _view_tables(camera, heading_deg)
    x, y = float(xy[0]), float(xy[1])
    loc = world.local_layers((x, y), float(world.config["render"]["pano_range_m"]) + 4.0)
    return _trace(world, loc, world.capture(capture), x, y, sa, ca, el)


def _view_tables(camera: Camera, heading_deg: float) -> tuple[np.ndarray, ...]:
    """``(sin az, cos az)`` ``(W,)`` and elevation, ``tan`` elevation ``(W, H)`` of a pinhole
    camera's rays at ``heading_deg``."""
    az, el = camera.angles(heading_deg)
    el = np.ascontiguousarray(el.T)  # (W, H): the renderer's ray-major order
    sa, ca = pm.sincos(az)
    return sa, ca, el, pm.tan(el)


class Rays(NamedTuple):
    """The rays of one view: ``d`` ``(K,)`` sample distances (m), the layers ``cls, hei, mat,
    obj`` ``(W, K)`` sampled at ``xy + d (sin az, cos az)`` as the capture sees them (changed
    buildings, parked cars), ray elevations ``el`` (``(W, H)`` radians, or the panorama's
    ``(H,)``), and per pixel ``(W, H)``: ``k_hit`` the first sample met (``K``: sky),
    ``is_tree`` whether it is a crown, ``hit_cls`` the class seen there (TREE for a crown,
    GRASS under one, else the sampled class)."""

    d: np.ndarray
    cls: np.ndarray
    hei: np.ndarray
    mat: np.ndarray
    obj: np.ndarray
    el: np.ndarray
    k_hit: np.ndarray
    is_tree: np.ndarray
    hit_cls: np.ndarray


def _trace(world, loc, cap, x: float, y: float, sa, ca, el) -> Rays:
    """Sample the layers along each column's ray (``sa, ca`` ``(W,)``) and cast the rows
    (``el`` ``(H,)`` shared or ``(W, H)`` per ray) through them (module doc)."""
    r = world.config["render"]
    K = int(r["pano_samples"])
    d = np.geomspace(0.6, float(r["pano_range_m"]), K)
    X = x + sa[:, None] * d[None, :]
    Y = y + ca[:, None] * d[None, :]
    cls, hei, mat, obj = _ray_layers(world, loc, cap, x, y, X, Y, d)
    k_hit, is_tree = cast(hei, cls == V.TREE, d, el, float(r["camera_height_m"]))
    kk = np.minimum(k_hit, K - 1)
    wi = np.broadcast_to(np.arange(len(sa))[:, None], kk.shape)
    hc = cls[wi, kk]
    hc = np.where(is_tree, V.TREE, np.where(hc == V.TREE, V.GRASS, hc))
    return Rays(d, cls, hei, mat, obj, el, k_hit, is_tree, hc)


def _render(world, xy, capture, sa, ca, el, tan_el) -> np.ndarray:
    """``(H, W, 3)`` uint8 image of the rays ``(sin az, cos az)`` ``(W,)`` at elevations
    ``el`` (``tan_el`` its tangent): ``(H,)`` rows shared by all columns (the panorama) or
    ``(W, H)`` one per ray."""
    W = len(sa)
    r = world.config["render"]
    cam = float(r["camera_height_m"])
    cap = world.capture(capture)
    x, y = float(xy[0]), float(xy[1])
    loc = world.local_layers((x, y), float(r["pano_range_m"]) + 4.0)
    rays = _trace(world, loc, cap, x, y, sa, ca, el)
    K = len(rays.d)
    sky = rays.k_hit >= K
    kk = np.minimum(rays.k_hit, K - 1)
    wi = np.broadcast_to(np.arange(W)[:, None], kk.shape)
    hm, ho = rays.mat[wi, kk], rays.obj[wi, kk]
    dist = rays.d[kk]
    z = cam + dist * (tan_el if tan_el.ndim == 2 else tan_el[None, :])
    px, py = x + sa[:, None] * dist, y + ca[:, None] * dist
    gr = np.floor(-py / world.res).astype(np.int64)
    gc = np.floor(px / world.res).astype(np.int64)
    rgb = _shade_hits(loc, cap, _Hits(sky, rays.hit_cls, hm, ho, z, px, py, gr, gc), sa, ca, r)
    # aerial perspective, then the sky
    fog = (1.0 - pm.exp(-dist / (900.0 / (1.0 + 4.0 * cap.haze))))[..., None].astype(np.float32)
    rgb = np.where(sky[..., None], _sky(el, cap, W), rgb * (1 - fog) + fog * _SKY_HORIZON)
    img = np.ascontiguousarray(rgb.transpose(1, 0, 2))  # (H, W, 3)
    H = img.shape[0]
    word = int(capture) if not isinstance(capture, str) else zlib.crc32(capture.encode()) & 0xFFFF
    rr = np.arange(H)[:, None] + 7919 * (word + 1)
    cc = np.arange(W)[None, :] + int(gc[0, 0])
    return finish(img, cap, rr, cc)


def _pano_size(size: tuple[int, int], capture: int | str) -> tuple[int, int]:
    """``(H, W)`` of a panorama (even ``H >= 2``, ``W >= 4``) from a ground ``capture``."""
    H, W = int(size[0]), int(size[1])
    if H < 2 or W < 4 or H % 2:
        raise ValueError(f"panorama size must be (H, W) with even H >= 2 and W >= 4; got {size}")
    if not is_ground(capture):
        raise ValueError(
            f"panoramas come from ground captures (an int index or 'ground@K'); got {capture!r}"
        )
    return H, W


def _ray_layers(world, loc, cap, x: float, y: float, X: np.ndarray, Y: np.ndarray, d: np.ndarray):
    """The layers ``(cls, hei, mat, obj)`` sampled along the rays at points ``X, Y`` (``(W, K)``,
    distances ``d``) as capture ``cap`` sees them: changed buildings at their other height,
    its parked cars in place."""
    cls, hei, mat, obj = loc.at(X, Y)
    ch = changed_mask(obj, cap) & (cls == V.BUILDING)
    if ch.any():  # changed buildings: another height in this capture
        hei = hei.copy()
        hei[ch] *= np.where(obj[ch] & 1, 1.6, 0.55).astype(np.float32)
    _add_cars(world, cap, x, y, X, Y, d, cls, hei, mat)
    return cls, hei, mat, obj


class _Hits(NamedTuple):
    """What each ray ``(W, H)`` met: ``sky`` (nothing), else the class, material and object word
    of the surface, its height ``z`` (m), ground position ``px, py`` and base-pixel ``gr, gc``."""

    sky: np.ndarray
    cls: np.ndarray
    mat: np.ndarray
    obj: np.ndarray
    z: np.ndarray
    px: np.ndarray
    py: np.ndarray
    gr: np.ndarray
    gc: np.ndarray


def _shade_hits(loc, cap, hit: _Hits, sa: np.ndarray, ca: np.ndarray, r: dict) -> np.ndarray:
    """``(W, H, 3)`` float32 colour of every ray's hit (cars, ground, facades, trees; the sky
    rays stay 0)."""
    sky, hc, hm, ho, z, px, py, gr, gc = hit
    W, H = hc.shape
    rgb = np.zeros((W, H, 3), np.float32)
    car = ~sky & (hc == V.CAR)
    if car.any():  # body colour, a dark window band, sun from above
        body = CAR_RGB[hm[car] % len(CAR_RGB)] * 0.9
        glass = (z[car] > 0.95) & (z[car] < 1.4)
        body[glass] = (0.10, 0.12, 0.15)
        rgb[car] = body
    ground = ~sky & (hc != V.BUILDING) & (hc != V.TREE) & (hc != V.CAR)
    if ground.any():
        rgb[ground] = surface_rgb(hc[ground], hm[ground], ho[ground], gr[ground], gc[ground], cap)
        rgb[ground] *= _ground_light(loc, px[ground], py[ground], cap)[:, None]
    fac = ~sky & (hc == V.BUILDING)
    if fac.any():
        rgb[fac] = _facades(loc, cap, px[fac], py[fac], z[fac], hm[fac], ho[fac], sa, ca, fac, r)
    tree = ~sky & (hc == V.TREE)
    if tree.any():
        _, leaf = vegetation(cap)
        tone = 0.8 + 0.35 * ((ho[tree] & 255) / 255.0)
        grain = 1.0 + 0.3 * texture(
            0,
            gr[tree] * 3 + np.arange(W * H).reshape(W, H)[tree] % 7,
            gc[tree] * 3 + (z[tree] * 3).astype(np.int64),
        )
        rgb[tree] = (leaf[None, :] * (tone * grain)[:, None]).astype(np.float32)
    return rgb


def cast(
    height: np.ndarray,
    tree: np.ndarray,
    d: np.ndarray,
    el: np.ndarray,
    cam: float,
    crown_base: float = 0.45,
) -> tuple[np.ndarray, np.ndarray]:
    """The ray caster's inner loop over a sampled height field.

    Args:
        height: ``(W, K)`` float32 surface height (m) at ``K`` distances along each column.
        tree: ``(W, K)`` bool: the sample is a tree crown (solid only between
            ``crown_base * h`` and ``h``, so one sees under it; only rising rays meet crowns).
        d: ``(K,)`` increasing distances (m); el: ray elevations (rad), ``(H,)`` rows shared by
            every column (the panorama) or ``(W, H)`` one per ray (a pinhole camera, whose
            elevation varies along a row); cam: camera height (m).

    Returns:
        ``k_hit`` ``(W, H)`` int64: index of the first sample each ray meets (``K``: sky), and
        ``is_tree`` ``(W, H)`` bool: that hit is a crown.
    """
    K = len(d)
    W = height.shape[0]
    el = np.asarray(el)
    per_ray = el.ndim == 2
    solid = np.where(tree, 0.0, height.astype(np.float64))
    sky_line = np.maximum.accumulate(pm.arctan2(solid - cam, d[None, :]), axis=1)  # (W, K)
    # each row of sky_line is sorted: one searchsorted over all columns (offset 4 rad apart)
    off = 4.0 * np.arange(W)[:, None]
    flat = (sky_line + off).ravel()
    query = (el if per_ray else el[None, :]) + off
    k_solid = (
        np.searchsorted(flat, query.ravel(), side="left").reshape(W, -1) - K * np.arange(W)[:, None]
    )
    is_tree = np.zeros(k_solid.shape, bool)
    _crown_hits(height, tree, d, el, cam, crown_base, k_solid, is_tree)
    return k_solid, is_tree


def _crown_hits(height, tree, d, el, cam, crown_base, k_solid, is_tree) -> None:
    """Rays that meet a tree crown before their solid hit (:func:`cast`): ``k_solid`` becomes
    the nearest crown sample and ``is_tree`` True there, in place."""
    per_ray = el.ndim == 2
    rising = el > 0  # crowns start above the camera: only rising rays meet them
    up = np.nonzero(rising.any(axis=0) if per_ray else rising)[0]
    tw, tk = np.nonzero(tree)  # tree samples, ordered by column then distance
    if not (len(up) and len(tw)):
        return
    hh = height[tw, tk][:, None]
    if per_ray:  # (M, U): each sample with its own column's rays
        z = cam + d[tk][:, None] * pm.tan(el[:, up])[tw]
        hit = (z <= hh) & (z >= crown_base * hh) & rising[:, up][tw]
    else:
        z = cam + d[tk][:, None] * pm.tan(el[up])[None, :]  # (M, U)
        hit = (z <= hh) & (z >= crown_base * hh)
    hit &= tk[:, None] < k_solid[:, up][tw]
    # per column and rising row, the nearest crown sample hit: the samples of a column are
    # consecutive rows of ``hit``, ordered by distance, so a segment minimum finds it
    M = len(tw)
    starts = np.flatnonzero(np.r_[True, tw[1:] != tw[:-1]])
    rows = np.arange(M, dtype=np.int32)[:, None]
    first = np.minimum.reduceat(np.where(hit, rows, np.int32(M)), starts, axis=0)
    ci, ui = np.nonzero(first < M)
    if len(ci):
        kw = tw[starts[ci]]
        k_solid[kw, up[ui]] = tk[first[ci, ui]]
        is_tree[kw, up[ui]] = True


def _add_cars(
    world,
    cap,
    x: float,
    y: float,
    X: np.ndarray,
    Y: np.ndarray,
    d: np.ndarray,
    cls: np.ndarray,
    hei: np.ndarray,
    mat: np.ndarray,
    radius: float = 60.0,
    car_h: float = 1.5,
) -> None:
    """Put this capture's parked cars (within ``radius``) into the sampled layers, in place:
    boxes ``car_h`` high of class CAR, colour index in ``mat``."""
    cars = world.cars_near((x, y), radius + 5.0, cap)
    if not len(cars):
        return
    res = world.res
    n = int(math.ceil(radius / res)) + 4
    cmap = np.zeros((2 * n + 1, 2 * n + 1), np.int16)
    r0, c0 = math.floor((world.y1 - y) / res) - n, math.floor((x - world.x0) / res) - n
    for cx, cy, along_x, h in cars:
        hx, hy = (2.2, 0.95) if along_x else (0.95, 2.2)
        a = int(round((world.y1 - cy - hy) / res)) - r0
        b = int(round((world.y1 - cy + hy) / res)) - r0
        e = int(round((cx - hx - world.x0) / res)) - c0
        f = int(round((cx + hx - world.x0) / res)) - c0
        cmap[max(a, 0) : max(b, a + 1), max(e, 0) : max(f, e + 1)] = 1 + int(h) % len(CAR_RGB)
    near = d < radius
    rr = np.floor((world.y1 - Y[:, near]) / res).astype(np.int64) - r0
    cc = np.floor((X[:, near] - world.x0) / res).astype(np.int64) - c0
    ok = (rr >= 0) & (rr <= 2 * n) & (cc >= 0) & (cc <= 2 * n)
    val = np.where(ok, cmap[np.clip(rr, 0, 2 * n), np.clip(cc, 0, 2 * n)], 0)
    on = (val > 0) & np.isin(cls[:, near], (V.ROAD, V.PARKING, V.MARK_W, V.MARK_Y))
    sub_c, sub_h, sub_m = cls[:, near], hei[:, near], mat[:, near]
    sub_c[on], sub_h[on], sub_m[on] = V.CAR, car_h, (val[on] - 1).astype(np.uint8)
    cls[:, near], hei[:, near], mat[:, near] = sub_c, sub_h, sub_m


def _facades(loc, cap, px, py, z, mat, obj, sa, ca, fac, r) -> np.ndarray:
    """Facade colour at hit points: material, tone, windows by floor, sun shading."""
    m = materials_in_capture(mat, obj, cap)
    tone = 0.84 + 0.32 * ((obj & 255).astype(np.float32) / 255.0)
    base = FACADE_RGB[m] * tone[:, None]
    # facade normal from the height-field gradient (points out of the building)
    e = 1.6
    n = len(px)
    _, hs, _, _ = loc.at(
        np.concatenate([px + e, px - e, px, px]), np.concatenate([py, py, py + e, py - e])
    )
    nx, ny = -(hs[:n] - hs[n : 2 * n]), -(hs[2 * n : 3 * n] - hs[3 * n :])
    nn = pm.hypot(nx, ny)
    wi = np.nonzero(fac)[0]
    rx, ry = -sa[wi], -ca[wi]
    nx = np.where(nn > 0, nx / np.maximum(nn, 1e-6), rx)
    ny = np.where(nn > 0, ny / np.maximum(nn, 1e-6), ry)
    sd = cap.sun_dir
    lam = 0.58 + 0.42 * np.clip(nx * sd[0] + ny * sd[1], 0.0, 1.0) * pm.cos(
        math.radians(cap.sun_el_deg)
    )
    # windows: columns along the facade, rows by floor
    t = px * -ny + py * nx
    floor_m = float(r["floor_m"])
    glass = m == V.GLASS
    period = np.where(glass, 1.6, 3.2)
    fu = np.mod(t / period, 1.0)
    fz = np.mod(z / floor_m, 1.0)
    win = (fu > 0.22) & (fu < 0.78) & (fz > 0.3) & (fz < 0.82) & (z > 1.0)
    win |= glass & (fz > 0.12) & (z > 0.5)
    win &= bool(r["windows"])
    out = base * lam[:, None]
    wcol = np.where(
        glass[:, None], FACADE_RGB[V.GLASS] * 0.8 + 0.1, _WINDOW * (1.0 + 0.6 * lam[:, None])
    )
    out[win] = (wcol[win] * (0.9 + 0.2 * ((obj[win] >> 8) & 7) / 7.0)[:, None]).astype(np.float32)
    return out.astype(np.float32)


def _ground_light(loc, px: np.ndarray, py: np.ndarray, cap) -> np.ndarray:
    """Sunlit 1.0 or shadowed 0.55 for ground points (sun ray test on the height field)."""
    tan_el = pm.tan(math.radians(cap.sun_el_deg))
    de, dn = cap.sun_dir
    steps = np.array([2.0, 6.0, 15.0, 35.0, 80.0])
    _, h, _, _ = loc.at(px[None, :] + steps[:, None] * de, py[None, :] + steps[:, None] * dn)
    shade = (h > (steps * tan_el)[:, None]).any(axis=0)
    return np.where(shade, 0.55, 1.0).astype(np.float32)


def _sky(el: np.ndarray, cap, W: int) -> np.ndarray:
    """``(W, H, 3)`` sky at elevations ``el`` (``(H,)`` or ``(W, H)``): horizon-to-zenith
    gradient, greyer with haze."""
    t = np.clip(el / (math.pi / 2), 0.0, 1.0)
    t = t[None, :, None] if t.ndim == 1 else t[..., None]
    zen = _SKY_ZENITH * (1 - 2 * cap.haze) + 2 * cap.haze * _SKY_HORIZON
    sky = (1 - t) * _SKY_HORIZON + t * zen
    return np.broadcast_to(sky, (W, el.shape[-1], 3)).astype(np.float32)
