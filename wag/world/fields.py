"""Per-point fields of a city plan: streets and the global features (lake, river, diagonals, rail).

Every function here is a pure, vectorised function of ground coordinates, so that any chunk,
window or resolution sees exactly the same city (features never disagree across chunk edges).
:func:`surface_classes` returns, for arrays of points, the class that the street grid and the
global features impose (``-1`` where the block content decides); the rasteriser and the route
planner both use it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from wag.world import pmath as pm
from wag.world.plan import CityPlan, seeded_rng
from wag.world.vocab import (
    BEACH,
    GRASS,
    MARK_W,
    MARK_Y,
    PLAZA,
    RAIL,
    RESIDENTIAL,
    ROAD,
    SIDEWALK,
    TRACK,
    WATER,
)


class GlobalFeatures:
    """Lake, river, diagonals and rail of one plan (all in ground ``x, y`` metres)."""

    def __init__(self, plan: CityPlan) -> None:
        self.plan = plan
        c = plan.c
        x0, y0, x1, y1 = plan.extent
        w, h = x1 - x0, y1 - y0
        rng = seeded_rng(plan.seed, 404)
        self.lake = bool(c["lake"])
        self.shore_base = x1 - 0.095 * w
        self.shore_terms = [
            (a, lam, rng.uniform(0, 2 * math.pi))
            for a, lam in ((0.012 * w, 0.27 * h), (0.006 * w, 0.11 * h), (0.0025 * w, 0.04 * h))
        ]
        self.park_w, self.drive_d = 250.0, 150.0
        self.river: list[tuple[np.ndarray, float]] = []
        if c["river"]:

            def wiggle(pts: list[tuple[float, float]], hw: float) -> tuple[np.ndarray, float]:
                p = np.array([(x0 + a * w, y0 + b * h) for a, b in pts])
                fine = [p[0]]
                for q0, q1 in zip(p[:-1], p[1:]):
                    for t in (0.25, 0.5, 0.75):
                        n = np.array([-(q1 - q0)[1], (q1 - q0)[0]]) / (pm.norm(q1 - q0) + 1e-9)
                        fine.append(q0 + t * (q1 - q0) + n * rng.normal(0, 60.0))
                    fine.append(q1)
                return np.array(fine), hw

            self.river = [
                wiggle([(0.94, 0.655), (0.80, 0.66), (0.66, 0.655)], 40.0),
                wiggle([(0.66, 0.655), (0.60, 0.78), (0.55, 0.90), (0.47, 1.02)], 28.0),
                wiggle(
                    [
                        (0.66, 0.655),
                        (0.645, 0.50),
                        (0.60, 0.36),
                        (0.40, 0.24),
                        (0.10, 0.12),
                        (-0.02, 0.08),
                    ],
                    32.0,
                ),
            ]
        self.diagonals: list[tuple[np.ndarray, np.ndarray]] = []
        core = np.array([x0 + c["core_xy_frac"][0] * w, y0 + c["core_xy_frac"][1] * h])
        for k in range(int(c["diagonals"])):
            ang = math.radians((-38.0, 215.0, 235.0, -20.0)[k % 4] + rng.normal(0, 4))
            d = np.array([pm.sin(ang), pm.cos(ang)])
            start = core + rng.normal(0, 300.0, 2)
            self.diagonals.append((start, start + d * 1.6 * max(w, h)))
        self.rails: list[tuple[np.ndarray, np.ndarray]] = []
        for k in range(int(c["rail_lines"])):
            if k % 2 == 0:
                yy = y0 + (0.28 + 0.2 * rng.random()) * h
                a, b = np.array([x0 - 500, yy]), np.array([x1 + 500, yy + rng.normal(0, 0.03 * h)])
            else:
                a = np.array([x0 + 0.05 * w, y0 - 500])
                b = core + np.array([-0.06 * w, -0.03 * h])
            self.rails.append((a, b))

    def shore_x(self, y: np.ndarray) -> np.ndarray:
        s = np.full_like(np.asarray(y, dtype=np.float64), self.shore_base)
        for a, lam, ph in self.shore_terms:
            s = s + a * pm.sin(2 * math.pi * y / lam + ph)
        return s


def _seg_dist(
    x: np.ndarray, y: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points to segment ``a-b`` and the signed offset along the normal."""
    d = b - a
    L2 = float(d[0] * d[0] + d[1] * d[1])
    t = np.clip(((x - a[0]) * d[0] + (y - a[1]) * d[1]) / L2, 0.0, 1.0)
    px, py = x - (a[0] + t * d[0]), y - (a[1] + t * d[1])
    return pm.hypot(px, py), (px * -d[1] + py * d[0]) / math.sqrt(L2)


def _is_lattice(x: np.ndarray, y: np.ndarray) -> bool:
    """Whether the points are a pixel lattice: ``x`` a row ``(1, W)`` increasing eastwards and
    ``y`` a column ``(H, 1)`` decreasing southwards (the unwarped rasteriser's case)."""
    return (
        x.ndim == 2
        and y.ndim == 2
        and x.shape[0] == 1
        and y.shape[1] == 1
        and x.shape[1] > 1
        and y.shape[0] > 1
        and bool(np.all(np.diff(x[0]) > 0))
        and bool(np.all(np.diff(y[:, 0]) < 0))
    )


#: rows of a lattice strip in :func:`_seg_windows`
_STRIP = 32


def _seg_windows(
    x: np.ndarray, y: np.ndarray, a: np.ndarray, b: np.ndarray, reach: float, lattice: bool
) -> list[tuple[tuple, np.ndarray, np.ndarray]]:
    """The parts of the points ``x, y`` (broadcast together) that may lie within ``reach`` of
    segment ``a-b``: ``(index, x_part, y_part)``, ``index`` selecting the part of an array of the
    points' broadcast shape. Every point within ``reach`` is in some part (1 m to spare), so an
    elementwise test ``dist < r <= reach`` gives the same answer over the parts as over all points.

    On a lattice (:func:`_is_lattice`) the parts are strips of rows cut to the columns near the
    segment; otherwise all points form one part (``index = ...``)."""
    if not lattice:
        return [(..., x, y)]
    xr, yc = x[0], y[:, 0]
    d = b - a
    R = reach + 1.0
    out = []
    for r0 in range(0, len(yc), _STRIP):
        r1 = min(r0 + _STRIP, len(yc))
        lo, hi = float(yc[r1 - 1]) - R, float(yc[r0]) + R
        # the sub-segment with y in [lo, hi] (any point within reach of the strip lies on it)
        if d[1] == 0.0:
            if not lo <= a[1] <= hi:
                continue
            t0, t1 = 0.0, 1.0
        else:
            ta, tb = sorted(((lo - a[1]) / d[1], (hi - a[1]) / d[1]))
            t0, t1 = max(ta, 0.0), min(tb, 1.0)
            if t0 > t1:
                continue
        xa, xb = sorted((a[0] + t0 * d[0], a[0] + t1 * d[0]))
        c0 = int(np.searchsorted(xr, xa - R, side="left"))
        c1 = int(np.searchsorted(xr, xb + R, side="right"))
        if c1 > c0:
            out.append(((slice(r0, r1), slice(c0, c1)), x[:, c0:c1], y[r0:r1]))
    return out


def _poly_dist(x: np.ndarray, y: np.ndarray, pts: np.ndarray, reach: float) -> np.ndarray:
    """Distance of points to a polyline (inf where farther than ``reach`` from every segment)."""
    out = np.full(np.shape(x), np.inf)
    bx0, bx1, by0, by1 = np.min(x), np.max(x), np.min(y), np.max(y)
    for a, b in zip(pts[:-1], pts[1:]):
        if (
            min(a[0], b[0]) - reach > bx1
            or max(a[0], b[0]) + reach < bx0
            or min(a[1], b[1]) - reach > by1
            or max(a[1], b[1]) + reach < by0
        ):
            continue
        dist, _ = _seg_dist(x, y, a, b)
        np.minimum(out, dist, out=out)
    return out


def _poly_parts(
    x: np.ndarray, y: np.ndarray, pts: np.ndarray, reach: float, lattice: bool
) -> list[tuple[tuple, np.ndarray]]:
    """``(index, dist)`` parts of the points within ``reach`` of a polyline (see
    :func:`_seg_windows`): ``dist`` is the distance to the polyline wherever it is below
    ``reach`` (as :func:`_poly_dist` gives it), and at least ``reach`` elsewhere in the part."""
    bx0, bx1, by0, by1 = np.min(x), np.max(x), np.min(y), np.max(y)
    near = [
        (a, b)
        for a, b in zip(pts[:-1], pts[1:])
        if not (
            min(a[0], b[0]) - reach > bx1
            or max(a[0], b[0]) + reach < bx0
            or min(a[1], b[1]) - reach > by1
            or max(a[1], b[1]) + reach < by0
        )
    ]
    if not near:
        return []
    if not lattice:
        return [(..., _poly_dist(*np.broadcast_arrays(x, y), pts, reach))]
    # strips of rows: each strip keeps the distance of its columns near some segment
    parts = []
    for r0 in range(0, y.shape[0], _STRIP):
        r1 = min(r0 + _STRIP, y.shape[0])
        wins = [w for a, b in near for w in _seg_windows(x, y[r0:r1], a, b, reach, True)]
        if not wins:
            continue
        c0 = min(w[0][1].start for w in wins)
        c1 = max(w[0][1].stop for w in wins)
        dist = np.full((r1 - r0, c1 - c0), np.inf)
        for a, b in near:
            for (_, cs), xp, yp in _seg_windows(x[:, c0:c1], y[r0:r1], a, b, reach, True):
                sub = dist[:, cs]
                np.minimum(sub, _seg_dist(xp, yp, a, b)[0], out=sub)
        parts.append(((slice(r0, r1), slice(c0, c1)), dist))
    return parts


def _where_mod_below(mask: np.ndarray, a: np.ndarray, period: float, below: float) -> np.ndarray:
    """``mask & (np.mod(a, period) < below)``, the modulo taken only where ``mask`` holds (``a``
    broadcasts to ``mask``'s shape; the same values, without a costly modulo of every point)."""
    out = mask.copy()
    out[mask] = np.mod(np.broadcast_to(a, mask.shape)[mask], period) < below
    return out


def surface_classes(
    plan: CityPlan,
    feats: GlobalFeatures,
    x: np.ndarray,
    y: np.ndarray,
    res: float = 0.5,
    uv: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Class imposed by streets and global features at points ``x, y`` (any equal shapes).

    Returns int16 of the same shape: a class id, or ``-1`` where the block content decides.
    ``res`` (m/px) widens painted lines to at least one pixel. ``uv``: the warped-plane
    coordinates of the points when the caller has them (else :meth:`CityPlan.unwarp`).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    shape = np.broadcast_shapes(x.shape, y.shape)
    out = np.full(shape, -1, dtype=np.int16)
    if plan.warp_a != 0.0:
        x, y = np.broadcast_arrays(x, y)
    u, v = uv if uv is not None else plan.unwarp(x, y)
    mw = max(0.3, 0.55 * res)
    road, bridge = _paint_streets(plan, u, v, mw, out, bool(feats.river))
    near = _near_points(x, y)
    # the linear features touch a thin band of a window: on a pixel lattice, only the parts
    # near each segment are computed (elementwise the same arithmetic, so the same pixels)
    lattice = _is_lattice(x, y)
    _paint_rails(out, feats, x, y, road, res, near, lattice)
    _paint_diagonals(out, feats, x, y, mw, bridge, near, lattice)
    for pts, hw in feats.river:
        for ix, dist in _poly_parts(x, y, pts, hw + 10.0, lattice):
            o, no_bridge = out[ix], ~bridge[ix]
            o[(dist < hw + 7.0) & no_bridge] = PLAZA
            o[(dist < hw) & no_bridge] = WATER
    _paint_lake(out, feats, x, y, mw, lattice)
    return out


def _paint_streets(
    plan: CityPlan,
    u: np.ndarray,
    v: np.ndarray,
    mw: float,
    out: np.ndarray,
    river: bool,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Paint the street grid at plane points ``u, v`` into ``out`` (sidewalks, verge grass,
    roads, lane markings, crosswalks; ``mw`` the half width of a painted line). Returns the
    road mask and, with a ``river``, where it stays dry (the bridges; else ``None``)."""
    du, dv = plan.district_of_uv(u, v)
    dt = plan.district_types(du, dv, np.uint8)
    res_dt = dt == RESIDENTIAL[0]
    for t in RESIDENTIAL[1:]:
        res_dt |= dt == t

    ku = np.rint(u / plan.su).astype(np.int64)
    kv = np.rint(v / plan.sv).astype(np.int64)
    su_, sv_ = np.abs(u - ku * plan.su), np.abs(v - kv * plan.sv)
    hr_u, hw_u = plan.half_widths(ku, "u")
    hr_v, hw_v = plan.half_widths(kv, "v")
    pu = plan.street_present(ku, dt, "u")
    pv = plan.street_present(kv, dt, "v")
    art_u, art_v = np.mod(ku, plan.au) == 0, np.mod(kv, plan.av) == 0
    road_u, road_v = pu & (su_ < hr_u), pv & (sv_ < hr_v)
    row_u, row_v = pu & (su_ < hw_u), pv & (sv_ < hw_v)
    road, row = road_u | road_v, row_u | row_v
    park_u = row_u & ~art_u & res_dt & (su_ >= hr_u) & (su_ < hr_u + 2.2)
    park_v = row_v & ~art_v & res_dt & (sv_ >= hr_v) & (sv_ < hr_v + 2.2)
    out[row] = SIDEWALK
    out[(park_u | park_v) & ~road] = GRASS
    out[road] = ROAD
    # lane markings (not inside intersections) and crosswalks at arterials
    only_u, only_v = road_u & ~row_v, road_v & ~row_u
    lane_u = np.abs(su_ - hr_u / 2) < mw
    lane_v = np.abs(sv_ - hr_v / 2) < mw
    out[_where_mod_below(only_u & art_u & lane_u, v, 12.0, 5.0)] = MARK_W
    out[_where_mod_below(only_v & art_v & lane_v, u, 12.0, 5.0)] = MARK_W
    out[only_u & art_u & (su_ < mw)] = MARK_Y
    out[only_v & art_v & (sv_ < mw)] = MARK_Y
    art = art_u | art_v
    cross_u = _where_mod_below(road_u & row_v & ~road_v & art, u, 1.8, 0.9)
    cross_v = _where_mod_below(road_v & row_u & ~road_u & art, v, 1.8, 0.9)
    out[cross_u | cross_v] = MARK_W
    bridge = None  # where the river stays dry: bridges, and the diagonals' carriageways
    if river:
        bridge = (road_u & (art_u | (np.mod(ku, 2) == 0))) | (
            road_v & (art_v | (np.mod(kv, 2) == 0))
        )
    return road, bridge


#: ``near(a, b)``: whether the segment ``a -> b`` may touch the points (:func:`_near_points`)
Near = Callable[[np.ndarray, np.ndarray], bool]


def _near_points(x: np.ndarray, y: np.ndarray) -> Near:
    """``near(a, b)``: whether the segment ``a -> b`` passes within reach (half the diagonal
    plus 20 m) of the points' centre."""
    cx, cy = float(np.mean(x)), float(np.mean(y))
    half = 0.5 * pm.hypot(float(np.ptp(x)), float(np.ptp(y))) + 20.0

    def near(a: np.ndarray, b: np.ndarray) -> bool:
        d, _ = _seg_dist(np.array(cx), np.array(cy), a, b)
        return float(d) < half

    return near


def _paint_rails(
    out: np.ndarray,
    feats: GlobalFeatures,
    x: np.ndarray,
    y: np.ndarray,
    road: np.ndarray,
    res: float,
    near: Near,
    lattice: bool,
) -> None:
    """Paint the rail corridors (13 m half width, two tracks) into ``out``, under the roads."""
    for a, b in feats.rails:
        if not near(a, b):
            continue
        for ix, xp, yp in _seg_windows(x, y, a, b, 13.0, lattice):
            dist, off = _seg_dist(xp, yp, a, b)
            on = dist < 13.0
            if on.any():
                o = out[ix]
                rail = on & ~road[ix]
                o[rail] = RAIL
                tr = rail & (
                    np.minimum(np.abs(np.abs(off) - 3.0), np.abs(np.abs(off) - 8.0))
                    < max(0.8, 0.5 * res)
                )
                o[tr] = TRACK


def _paint_diagonals(
    out: np.ndarray,
    feats: GlobalFeatures,
    x: np.ndarray,
    y: np.ndarray,
    mw: float,
    bridge: np.ndarray | None,
    near: Near,
    lattice: bool,
) -> None:
    """Paint the diagonal avenues (sidewalks to 15 m, road to 9.5 m, a yellow centre line)
    into ``out``; their carriageways join ``bridge`` (the river stays dry under them)."""
    for a, b in feats.diagonals:
        if not near(a, b):
            continue
        for ix, xp, yp in _seg_windows(x, y, a, b, 15.0, lattice):
            dist, _ = _seg_dist(xp, yp, a, b)
            if (dist < 15.0).any():
                o = out[ix]
                o[(dist < 15.0) & ~np.isin(o, (ROAD, MARK_W, MARK_Y))] = SIDEWALK
                o[dist < 9.5] = ROAD
                o[dist < mw] = MARK_Y
                if bridge is not None:
                    bridge[ix] |= dist < 9.5


def _paint_lake(
    out: np.ndarray, feats: GlobalFeatures, x: np.ndarray, y: np.ndarray, mw: float, lattice: bool
) -> None:
    """Paint the lakefront (park, path, the lake-shore drive, beach, water) into ``out`` where
    the points reach it."""
    amp = sum(a for a, _, _ in feats.shore_terms)
    if feats.lake and float(np.max(x)) > feats.shore_base - amp - feats.park_w - 1.0:
        sx = feats.shore_x(y)
        ix = ...
        if lattice:  # every class below lies where d < park_w: skip the columns west of that
            c0 = int(np.searchsorted(x[0], float(np.min(sx)) - feats.park_w - 1.0, side="left"))
            ix, x, y = (slice(None), slice(c0, None)), x[:, c0:], y
        o = out[ix]
        d = sx - x
        lakefront = d < feats.park_w
        o[lakefront] = GRASS
        o[lakefront & (np.abs(d - feats.drive_d - 80.0) < 2.5)] = PLAZA  # path
        drive = np.abs(d - feats.drive_d) < 12.0
        o[drive] = ROAD
        o[drive & (np.abs(d - feats.drive_d) < mw)] = MARK_Y
        o[drive & (np.abs(np.abs(d - feats.drive_d) - 6.0) < mw) & (np.mod(y, 12.0) < 5.0)] = MARK_W
        o[(d < 35.0)] = BEACH
        o[d < 0.0] = WATER


def global_trees(
    plan: CityPlan, feats: GlobalFeatures, bounds: tuple[float, float, float, float]
) -> np.ndarray:
    """Trees of the lakefront park inside ``bounds``: ``(M, 5)`` x, y, radius, height, hash."""
    if not feats.lake:
        return np.zeros((0, 5))
    x0, y0, x1, y1 = bounds
    if x1 < feats.shore_base - 600 or x0 > feats.shore_base + 600:
        return np.zeros((0, 5))
    step = 16.0
    ia = np.arange(math.floor(x0 / step) - 1, math.ceil(x1 / step) + 1)
    ib = np.arange(math.floor(y0 / step) - 1, math.ceil(y1 / step) + 1)
    A, B = np.meshgrid(ia, ib, indexing="ij")
    h = _hash2(A.ravel(), B.ravel(), plan.seed)
    px = (A.ravel() + (h & 1023) / 1024.0) * step
    py = (B.ravel() + ((h >> 10) & 1023) / 1024.0) * step
    keep = ((h >> 20) & 255) < 90
    d = feats.shore_x(py) - px
    keep &= ((d > 45) & (d < feats.drive_d - 18)) | (
        (d > feats.drive_d + 18) & (d < feats.park_w - 8)
    )
    r = 3.0 + ((h >> 28) & 7) * 0.5
    return np.stack([px, py, r, 7.0 + r * 1.6, (h & 0xFFFF).astype(np.float64)], 1)[keep]


def _hash2(a: np.ndarray, b: np.ndarray, seed: int) -> np.ndarray:
    """A 32-bit integer hash of two integer arrays and a seed (uint64 array, low 32 bits used)."""
    m = np.uint64(0xFFFFFFFF)
    h = (
        (a.astype(np.int64).astype(np.uint64) * np.uint64(73856093))
        ^ (b.astype(np.int64).astype(np.uint64) * np.uint64(19349663))
        ^ np.uint64((seed * 83492791) & 0xFFFFFFFF)
    )
    h &= m
    h ^= h >> np.uint64(16)
    h = (h * np.uint64(0x45D9F3B)) & m
    h ^= h >> np.uint64(16)
    h = (h * np.uint64(0x45D9F3B)) & m
    h ^= h >> np.uint64(16)
    return h
