"""Block generators: parcels, buildings, yards, parking, trees and car slots of one block.

Each district type has one generator; a generator receives the block interior in the warped
plane ``(u0, v0, u1, v1)`` (inside the sidewalks), a block generator ``rng`` and a district
generator ``drng`` (the same for every block of a district: the template's variation), and
appends rectangles and trees to an accumulator. Heights in metres; materials and classes from
:mod:`wag.world.vocab`.
"""

from __future__ import annotations

import numpy as np

from wag.world import pmath as pm
from wag.world import vocab as V


def _uni(rng: np.random.Generator, a: float, b: float) -> float:
    """Uniform draw between ``a`` and ``b`` (in either order; one draw)."""
    return a + (b - a) * rng.random()


def _h16(rng: np.random.Generator, n: int | None = None):
    """Random non-zero 16-bit object word(s)."""
    if n is None:
        return int(rng.random() * 65535) + 1
    return np.floor(rng.random(n) * 65535) + 1


def _cols(n: int, *cols) -> np.ndarray:
    """``(n, len(cols))`` float64 rows of columns given as length-``n`` arrays or scalars: the
    same array as ``np.stack`` of the columns (scalars repeated), without the temporaries."""
    out = np.empty((n, len(cols)))
    for j, c in enumerate(cols):
        out[:, j] = c
    return out


def _street_trees(acc, box, rng, spacing, prob, r_range, offset=1.1) -> None:
    """Trees in the parkway just outside the block interior, along its four sides."""
    u0, v0, u1, v1 = box
    for side in range(4):
        a, b = (v0, v1) if side < 2 else (u0, u1)
        n = int((b - a) / spacing)
        if n <= 0:
            continue
        pos = a + (np.arange(n) + 0.5) * (b - a) / n + rng.normal(0, 0.8, n)
        keep = rng.random(n) < prob
        r = r_range[0] + (r_range[1] - r_range[0]) * rng.random(n)
        h = 1.8 * r + 3 + 3 * rng.random(n)
        hs = _h16(rng, n)
        across = {
            0: u0 - offset - 1.5,
            1: u1 + offset + 1.5,
            2: v0 - offset - 1.5,
            3: v1 + offset + 1.5,
        }[side]
        cu, cv = (across, pos) if side < 2 else (pos, across)
        acc.trees(_cols(n, cu, cv, r, h, hs)[keep])


def _car_slots(plan, acc, anchor, rng) -> None:
    """Curb-side parking slots on the four streets around the block (6.5 m apart)."""
    bu, bv, nu, nv = anchor
    for k, along_u in ((bu, 0), (bu + nu, 0), (bv, 1), (bv + nv, 1)):
        hr, _ = plan.half_widths_of(k, "v" if along_u else "u")
        off = hr - 1.3
        if along_u:
            base, a, b = k * plan.sv, bu * plan.su + 20, (bu + nu) * plan.su - 20
        else:
            base, a, b = k * plan.su, bv * plan.sv + 20, (bv + nv) * plan.sv - 20
        side = off if k == (bu if not along_u else bv) else -off
        p = np.arange(a, b, 6.5)
        hs = _h16(rng, len(p))
        if along_u:
            acc.cars(_cols(len(p), p, base + side, 1.0, hs))
        else:
            acc.cars(_cols(len(p), base + side, p, 0.0, hs))


def _pick(rng, mats, w, n: int | None = None):
    """Material(s) drawn with weights ``w``."""
    cw = np.cumsum(np.asarray(w, dtype=np.float64))
    cw /= cw[-1]
    if n is None:
        return int(mats[min(int(np.searchsorted(cw, rng.random())), len(mats) - 1)])
    return np.asarray(mats)[np.minimum(np.searchsorted(cw, rng.random(n)), len(mats) - 1)]


#: Residential templates: lot frontage, house depth, setback (m), height range (m), street tree
#: and yard tree probabilities.
_RES_TEMPLATES = {
    V.RES_A: (9.5, 15.0, 6.0, (5.0, 7.5), 0.80, 0.30),
    V.RES_B: (8.0, 21.0, 4.0, (9.0, 12.0), 0.55, 0.20),
    V.RES_C: (12.5, 12.0, 8.0, (6.0, 9.0), 0.90, 0.45),
}
#: Residential house materials and their weights.
_RES_MATERIALS = {
    V.RES_A: ([V.BRICK_RED, V.BRICK_BROWN, V.SHINGLE], [5, 4, 1]),
    V.RES_B: ([V.BRICK_BROWN, V.BRICK_RED, V.STONE, V.TAR], [4, 3, 2, 1]),
    V.RES_C: ([V.SHINGLE, V.BRICK_RED, V.STONE], [5, 2, 1]),
}


def _residential(plan, t, box, anchor, rng, drng, acc) -> None:
    """Houses of template ``t`` on lots along both sides of a central alley, garages on the
    alley, yard trees behind the houses and street trees around the block."""
    u0, v0, u1, v1 = box
    # template parameters with the district's small variation
    front, depth, setback, height, tree_p, yard_tree = _RES_TEMPLATES[t]
    front *= _uni(drng, 0.9, 1.1)
    mats = _RES_MATERIALS[t]
    acc.rect(u0, v0, u1, v1, V.YARD)
    uc = 0.5 * (u0 + u1)
    acc.rect(uc - 2.5, v0, uc + 2.5, v1, V.ALLEY)
    n = max(1, int((v1 - v0) / front))
    lot = (v1 - v0) / n
    a = v0 + np.arange(n) * lot
    b = a + lot
    for west in (True, False):
        h0, h1, built = _houses(acc, rng, west, (u0, u1), a, b, (depth, setback, height), mats)
        _garages_and_yard_trees(acc, rng, west, uc, a, b, (h0, h1), built, yard_tree)
    _street_trees(acc, box, rng, 9.0, tree_p, (2.5, 4.5))


def _houses(acc, rng, west: bool, us, a, b, shape, mats):
    """The houses of one side (``west`` or east) of lots ``[a, b)`` along ``v``, ``shape`` the
    template's ``(depth, setback, height range)``; a few lots stay vacant. Returns the houses'
    ``u`` extent ``(h0, h1)`` and which lots are ``built``."""
    u0, u1 = us
    depth, setback, height = shape
    n = len(a)
    built = rng.random(n) >= 0.04  # a few vacant lots
    gap = 1.0 + 1.2 * rng.random(n)
    d = depth * (0.85 + 0.3 * rng.random(n))
    h = height[0] + (height[1] - height[0]) * rng.random(n)
    m = _pick(rng, *mats, n=n)
    hs = _h16(rng, n)
    if west:
        h0, h1 = u0 + setback, u0 + setback + d
    else:
        h0, h1 = u1 - setback - d, u1 - setback
    acc.rects(_cols(n, h0, a + gap / 2, h1, b - gap / 2, V.BUILDING, h, m, hs)[built])
    return h0, h1, built


def _garages_and_yard_trees(acc, rng, west: bool, uc, a, b, house, built, yard_tree) -> None:
    """Garages on the alley (at ``uc``) behind most built lots of one side, and yard trees
    between the houses (``u`` extent ``house``) and the alley."""
    h0, h1 = house
    n = len(a)
    gar = built & (rng.random(n) < 0.6)  # garages on the alley
    g0 = uc - 2.5 - 6.5 if west else uc + 2.5 + 0.5
    acc.rects(
        _cols(
            n,
            g0,
            a + 1.0,
            g0 + 6.0,
            np.minimum(b - 0.5, a + 7.0),
            V.BUILDING,
            3.0,
            V.TAR,
            _h16(rng, n),
        )[gar]
    )
    yt = built & (rng.random(n) < yard_tree)
    uu = (h1 + uc - 9) / 2 if west else (h0 + uc + 9) / 2
    r = 2.5 + 2.0 * rng.random(n)
    acc.trees(
        _cols(
            n,
            uu + rng.normal(0, 2, n),
            (a + b) / 2,
            r,
            2 * r + 3 + 2 * rng.random(n),
            _h16(rng, n),
        )[yt]
    )


def _midrise(plan, t, box, anchor, rng, drng, acc) -> None:
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.PLAZA)
    uc = 0.5 * (u0 + u1)
    acc.rect(uc - 2.5, v0, uc + 2.5, v1, V.ALLEY)
    for west in (True, False):
        v = v0
        while v < v1 - 4:
            f = min(_uni(rng, 12, 32), v1 - v)
            hs = _h16(rng)
            ea, eb = (u0, uc - 3.5) if west else (uc + 3.5, u1)
            if rng.random() < 0.12:
                acc.rect(ea, v, eb, v + f, V.PARKING)
            else:
                floors = int(rng.integers(2, 8))
                m = _pick(
                    rng, [V.BRICK_BROWN, V.BRICK_RED, V.CONCRETE, V.STONE, V.TAR], [3, 3, 2, 2, 2]
                )
                acc.rect(ea, v + 0.3, eb, v + f - 0.3, V.BUILDING, floors * 3.6 + 1.0, m, hs)
            v += f
    _street_trees(acc, box, rng, 12.0, 0.35, (2.5, 4.0))


def _core(plan, t, box, anchor, rng, drng, acc) -> None:
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.PLAZA)
    x0, y0, x1, y1 = plan.extent
    cx = x0 + plan.c["core_xy_frac"][0] * (x1 - x0)
    cy = y0 + plan.c["core_xy_frac"][1] * (y1 - y0)
    d = pm.hypot(0.5 * (u0 + u1) - cx, 0.5 * (v0 + v1) - cy) / plan.c["core_radius_m"]
    n = int(rng.integers(1, 4))
    cuts = np.sort(rng.uniform(0.25, 0.75, n - 1)) if n > 1 else np.zeros(0)
    edges = np.concatenate([[v0], v0 + cuts * (v1 - v0), [v1]])
    for a, b in zip(edges[:-1], edges[1:]):
        if rng.random() < 0.1:
            acc.rect(u0 + 4, a + 4, u1 - 4, b - 4, V.GRASS)
            for _ in range(6):
                acc.tree(_uni(rng, u0 + 8, u1 - 8), _uni(rng, a + 6, b - 6), 3.0, 9.0, _h16(rng))
            continue
        m = _pick(rng, [V.GLASS, V.CONCRETE, V.STONE, V.METAL, V.BRICK_BROWN], [5, 3, 3, 2, 1])
        h = float(np.clip(rng.lognormal(pm.log(45 + 110 * pm.exp(-1.5 * d)), 0.45), 18, 320))
        s = _uni(rng, 1.5, 5.0)
        hs = _h16(rng)
        if h > 60 and rng.random() < 0.6:  # podium and tower
            acc.rect(u0 + s, a + s, u1 - s, b - s, V.BUILDING, _uni(rng, 14, 24), m, hs)
            tw, tl = (u1 - u0) * _uni(rng, 0.45, 0.7), (b - a) * _uni(rng, 0.45, 0.7)
            tu, tv = _uni(rng, u0 + s, u1 - s - tw), _uni(rng, a + s, b - s - tl)
            acc.rect(tu, tv, tu + tw, tv + tl, V.BUILDING, h, m, hs)
        else:
            acc.rect(u0 + s, a + s, u1 - s, b - s, V.BUILDING, h, m, hs)
    _street_trees(acc, box, rng, 10.0, 0.3, (2.0, 3.5))


def _industrial(plan, t, box, anchor, rng, drng, acc) -> None:
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.DIRT)
    n = int(rng.integers(1, 4))
    edges = (
        np.concatenate([[v0], np.sort(v0 + 40 + (v1 - v0 - 80) * rng.random(n - 1)), [v1]])
        if n > 1
        else np.array([v0, v1])
    )
    for a, b in zip(edges[:-1], edges[1:]):
        m = _pick(rng, [V.METAL, V.CONCRETE, V.TAR], [4, 3, 2])
        bu0 = u0 + _uni(rng, 4, 12)
        bu1 = u1 - _uni(rng, 20, 50)
        acc.rect(bu1, a + 2, u1 - 2, b - 2, V.PARKING)
        acc.rect(bu0, a + 5, bu1 - 4, b - 5, V.BUILDING, _uni(rng, 7, 14), m, _h16(rng))
        for _ in range(int(rng.integers(0, 6))):  # rooftop units
            ru, rv = _uni(rng, bu0 + 5, bu1 - 12), _uni(rng, a + 10, b - 14)
            acc.rect(ru, rv, ru + 4, rv + 6, V.BUILDING, 16.0, V.METAL, _h16(rng))
        for _ in range(int(rng.integers(0, 8))):  # trailers in the yard
            pu, pv = _uni(rng, bu1 + 2, u1 - 5), _uni(rng, a + 4, b - 16)
            acc.car(pu, pv, 0, _h16(rng))
    _street_trees(acc, box, rng, 14.0, 0.15, (2.5, 4.0))


def _park(plan, t, box, anchor, rng, drng, acc) -> None:
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.GRASS)
    uc, vc = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    acc.rect(uc - 2, v0, uc + 2, v1, V.PLAZA)  # paths
    acc.rect(u0, vc - 2, u1, vc + 2, V.PLAZA)
    if rng.random() < 0.5:  # pond
        pu, pv = _uni(rng, u0 + 80, uc - 120), _uni(rng, v0 + 80, vc - 120)
        acc.rect(pu, pv, pu + _uni(rng, 60, 140), pv + _uni(rng, 40, 100), V.WATER)
    if rng.random() < 0.7:  # ball field
        fu, fv = _uni(rng, uc + 20, u1 - 120), _uni(rng, v0 + 20, vc - 100)
        acc.rect(fu, fv, fu + 90, fv + 70, V.GRASS)
        acc.rect(fu, fv, fu + 30, fv + 30, V.DIRT)
    for _ in range(int(rng.integers(6, 12))):  # tree clusters
        cu, cv = _uni(rng, u0, u1), _uni(rng, v0, v1)
        for _ in range(int(rng.integers(8, 30))):
            r = _uni(rng, 3, 6)
            acc.tree(cu + rng.normal(0, 25), cv + rng.normal(0, 25), r, 2 * r + 5, _h16(rng))
    _street_trees(acc, box, rng, 9.0, 0.8, (3.0, 5.0))


def _scatter_trees(acc, box, rng, count: tuple[int, int], r_max: float, h_extra: float) -> None:
    """Trees scattered uniformly over ``box`` (3 m inset): ``count`` = integer range of the number,
    crown radius uniform in ``[3, r_max)`` m, height ``2 r + h_extra`` m. Draw order is fixed
    (count, then per tree radius, u, v, hash) so the rendered pixels are reproducible."""
    u0, v0, u1, v1 = box
    for _ in range(int(rng.integers(*count))):
        r = _uni(rng, 3, r_max)
        acc.tree(
            _uni(rng, u0 + 3, u1 - 3), _uni(rng, v0 + 3, v1 - 3), r, 2 * r + h_extra, _h16(rng)
        )


def _hdb(plan, t, box, anchor, rng, drng, acc) -> None:
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.GRASS)
    along_u = rng.random() < 0.5
    L = (u1 - u0) if along_u else (v1 - v0)
    W = (v1 - v0) if along_u else (u1 - u0)
    n = max(1, int(W // 38))
    for k in range(n):
        w0 = (v0 if along_u else u0) + 8 + k * (W - 16) / n
        w1 = w0 + _uni(rng, 12, 16)
        l0 = (u0 if along_u else v0) + _uni(rng, 6, 14)
        l1 = l0 + min(L - 20, _uni(rng, 45, 80))
        m = _pick(rng, [V.PASTEL, V.CONCRETE, V.TEAL, V.TERRACOTTA], [6, 2, 1, 1])
        h = float(rng.integers(12, 25)) * 2.9
        hs = _h16(rng)
        if along_u:
            acc.rect(l0, w0, l1, w1, V.BUILDING, h, m, hs)
        else:
            acc.rect(w0, l0, w1, l1, V.BUILDING, h, m, hs)
    if rng.random() < 0.5:
        acc.rect(u1 - 40, v0 + 6, u1 - 6, v0 + 40, V.PARKING)
    _scatter_trees(acc, box, rng, (15, 35), 6, 6)
    _street_trees(acc, box, rng, 7.0, 0.95, (3.5, 6.0))


def _condo(plan, t, box, anchor, rng, drng, acc) -> None:
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.GRASS)
    acc.rect(
        0.5 * (u0 + u1) - 12,
        0.5 * (v0 + v1) - 6,
        0.5 * (u0 + u1) + 12,
        0.5 * (v0 + v1) + 6,
        V.WATER,
    )
    m = _pick(rng, [V.GLASS, V.PASTEL, V.CONCRETE], [3, 3, 2])
    for cu, cv in ((0.25, 0.25), (0.75, 0.75), (0.25, 0.75), (0.75, 0.25))[
        : int(rng.integers(2, 5))
    ]:
        pu, pv = u0 + cu * (u1 - u0), v0 + cv * (v1 - v0)
        s = _uni(rng, 10, 15)
        acc.rect(pu - s, pv - s, pu + s, pv + s, V.BUILDING, _uni(rng, 50, 120), m, _h16(rng))
    _scatter_trees(acc, box, rng, (20, 40), 5.5, 5)
    _street_trees(acc, box, rng, 7.0, 0.95, (3.5, 6.0))


def _landed(plan, t, box, anchor, rng, drng, acc) -> None:
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.YARD)
    for row in range(2):
        a = u0 + 4 if row == 0 else 0.5 * (u0 + u1) + 4
        for v in np.arange(v0 + 2, v1 - 12, 13.0):
            m = _pick(rng, [V.TERRACOTTA, V.PASTEL, V.SHINGLE], [5, 2, 1])
            acc.rect(
                a, v, a + _uni(rng, 14, 20), v + 10.5, V.BUILDING, _uni(rng, 7, 11), m, _h16(rng)
            )
            if rng.random() < 0.5:
                r = _uni(rng, 2.5, 4.0)
                acc.tree(a + 27, v + 5, r, 2 * r + 4, _h16(rng))
    _street_trees(acc, box, rng, 7.0, 0.95, (3.5, 6.0))


def _business(plan, t, box, anchor, rng, drng, acc) -> None:
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.PLAZA)
    n = int(rng.integers(2, 4))
    for k in range(n):
        a = u0 + 6 + k * (u1 - u0 - 12) / n
        b = a + (u1 - u0 - 12) / n - 10
        m = _pick(rng, [V.GLASS, V.CONCRETE, V.METAL, V.TEAL], [4, 3, 2, 1])
        acc.rect(a, v0 + 10, b, v1 - _uni(rng, 10, 40), V.BUILDING, _uni(rng, 25, 80), m, _h16(rng))
    _scatter_trees(acc, box, rng, (10, 25), 5, 5)
    _street_trees(acc, box, rng, 7.0, 0.95, (3.5, 6.0))


def _core_distance(plan, box) -> float:
    """Distance of a block's centre to the city core, in core radii."""
    u0, v0, u1, v1 = box
    x0, y0, x1, y1 = plan.extent
    cx = x0 + plan.c["core_xy_frac"][0] * (x1 - x0)
    cy = y0 + plan.c["core_xy_frac"][1] * (y1 - y0)
    return float(pm.hypot(0.5 * (u0 + u1) - cx, 0.5 * (v0 + v1) - cy) / plan.c["core_radius_m"])


def _tower(plan, t, box, anchor, rng, drng, acc) -> None:
    """Manhattan-like block: long and narrow (``u``), built wall to wall with towers whose
    height falls off from the core, some on podiums, an occasional plaza."""
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.PLAZA)
    d = _core_distance(plan, box)
    vc = 0.5 * (v0 + v1)
    u = u0
    while u < u1 - 6:
        w = min(_uni(rng, 16, 45), u1 - u)
        if rng.random() < 0.06:  # a plaza with a few trees
            for _ in range(3):
                acc.tree(
                    _uni(rng, u + 3, u + w - 3), _uni(rng, v0 + 4, v1 - 4), 2.5, 8.0, _h16(rng)
                )
            u += w
            continue
        m = _pick(rng, [V.GLASS, V.STONE, V.CONCRETE, V.BRICK_BROWN, V.METAL], [4, 3, 3, 2, 1])
        h = float(np.clip(rng.lognormal(pm.log(40 + 130 * pm.exp(-1.2 * d)), 0.5), 20, 380))
        hs = _h16(rng)
        halves = ((v0, v1),) if rng.random() < 0.5 else ((v0, vc - 0.3), (vc + 0.3, v1))
        for a, b in halves:
            if h > 80 and rng.random() < 0.5:  # podium and a set-back tower
                acc.rect(u + 0.3, a, u + w - 0.3, b, V.BUILDING, _uni(rng, 15, 30), m, hs)
                s = _uni(rng, 2.0, 5.0)
                acc.rect(u + s, a + s, u + w - s, b - s, V.BUILDING, h, m, hs)
            else:
                acc.rect(u + 0.3, a, u + w - 0.3, b, V.BUILDING, h, m, hs)
            h = float(np.clip(h * _uni(rng, 0.5, 1.2), 20, 380))
        u += w
    _street_trees(acc, box, rng, 12.0, 0.25, (2.0, 3.0))


def _lots(a0: float, a1: float, front: float) -> tuple[int, float, np.ndarray]:
    """``(n, lot, starts)``: the side ``[a0, a1)`` cut into ``n`` equal lots of about ``front``."""
    n = max(1, int((a1 - a0) / front))
    lot = (a1 - a0) / n
    return n, lot, a0 + np.arange(n) * lot


def _walkup(plan, t, box, anchor, rng, drng, acc) -> None:
    """Manhattan-like walk-ups: narrow brick buildings of four to six floors, wall to wall along
    both long sides of the block, around a strip of back yards."""
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.YARD)
    n, lot, a = _lots(u0, u1, _uni(drng, 6.5, 9.0))
    depth = min(0.4 * (v1 - v0), _uni(drng, 17, 21))
    for south in (True, False):
        built = rng.random(n) >= 0.03
        h = (4 + rng.integers(0, 3, n)) * 3.3 + 1.0
        m = _pick(rng, [V.BRICK_BROWN, V.BRICK_RED, V.STONE, V.CONCRETE], [5, 4, 2, 1], n=n)
        d = depth * (0.9 + 0.2 * rng.random(n))
        b0, b1 = (v0, v0 + d) if south else (v1 - d, v1)
        acc.rects(_cols(n, a + 0.1, b0, a + lot - 0.1, b1, V.BUILDING, h, m, _h16(rng, n))[built])
        yt = rng.random(n) < 0.15
        r = 2.0 + 1.5 * rng.random(n)
        acc.trees(
            _cols(
                n, a + lot / 2, 0.5 * (v0 + v1) + rng.normal(0, 2, n), r, 2 * r + 4, _h16(rng, n)
            )[yt]
        )
    _street_trees(acc, box, rng, 9.0, 0.45, (2.0, 3.5))


def _rowhouse(plan, t, box, anchor, rng, drng, acc) -> None:
    """San Francisco-like row houses: narrow pastel houses of two or three floors with no gap
    between them, facing the long sides of the block, small back yards, few trees."""
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.YARD)
    n, lot, a = _lots(u0, u1, _uni(drng, 7.0, 8.5))
    for south in (True, False):
        setback = 0.5 + 1.5 * rng.random(n)
        d = np.minimum(_uni(drng, 18, 24) * (0.9 + 0.2 * rng.random(n)), 0.45 * (v1 - v0))
        h = _uni(drng, 7.5, 9.0) + 3.2 * rng.integers(0, 2, n) + 1.5 * rng.random(n)
        m = _pick(rng, [V.PASTEL, V.STONE, V.TERRACOTTA, V.SHINGLE], [6, 3, 1, 1], n=n)
        b0, b1 = (v0 + setback, v0 + setback + d) if south else (v1 - setback - d, v1 - setback)
        acc.rects(_cols(n, a + 0.05, b0, a + lot - 0.05, b1, V.BUILDING, h, m, _h16(rng, n)))
        yt = rng.random(n) < 0.08
        acc.trees(_cols(n, a + lot / 2, 0.5 * (v0 + v1), 2.5, 7.0, _h16(rng, n))[yt])
    _street_trees(acc, box, rng, 10.0, 0.15, (1.8, 2.8))


def _detached(plan, t, box, anchor, rng, drng, acc) -> None:
    """Seattle-like detached houses: shingled houses set back in big lots, several tall
    conifers per yard, a street tree almost everywhere; no alley."""
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.YARD)
    uc = 0.5 * (u0 + u1)
    n, lot, a = _lots(v0, v1, _uni(drng, 14.0, 18.0))
    for west in (True, False):
        w = 9.0 + 3.0 * rng.random(n)
        dd = 10.0 + 4.0 * rng.random(n)
        setback = 6.0 + 3.0 * rng.random(n)
        c = a + lot / 2 + rng.normal(0, 1.0, n)
        h = 6.0 + 3.5 * rng.random(n)
        m = _pick(rng, [V.SHINGLE, V.STONE, V.BRICK_RED, V.CONCRETE], [6, 1, 1, 1], n=n)
        h0, h1 = (u0 + setback, u0 + setback + dd) if west else (u1 - setback - dd, u1 - setback)
        acc.rects(_cols(n, h0, c - w / 2, h1, c + w / 2, V.BUILDING, h, m, _h16(rng, n)))
        for _ in range(3):  # up to three conifers per yard, in the back
            keep = rng.random(n) < 0.6
            r = 2.5 + 3.0 * rng.random(n)
            tu = (h1 + uc) / 2 if west else (h0 + uc) / 2
            acc.trees(
                _cols(
                    n,
                    tu + rng.normal(0, 4, n),
                    a + lot * rng.random(n),
                    r,
                    2.4 * r + 8 + 4 * rng.random(n),
                    _h16(rng, n),
                )[keep]
            )
    _street_trees(acc, box, rng, 8.0, 0.85, (3.0, 5.5))


def _forest(plan, t, box, anchor, rng, drng, acc) -> None:
    """A forested greenbelt: tall trees almost everywhere, one trail."""
    u0, v0, u1, v1 = box
    acc.rect(u0, v0, u1, v1, V.GRASS)
    acc.rect(u0, 0.5 * (v0 + v1) - 1.5, u1, 0.5 * (v0 + v1) + 1.5, V.DIRT)
    n = int((u1 - u0) * (v1 - v0) / 220.0)
    r = 3.5 + 3.5 * rng.random(n)
    acc.trees(
        _cols(
            n,
            u0 + (u1 - u0) * rng.random(n),
            v0 + (v1 - v0) * rng.random(n),
            r,
            2.4 * r + 9 + 6 * rng.random(n),
            _h16(rng, n),
        )
    )
    _street_trees(acc, box, rng, 8.0, 0.9, (3.5, 6.0))


GENERATORS = {
    V.RES_A: _residential,
    V.RES_B: _residential,
    V.RES_C: _residential,
    V.MIDRISE: _midrise,
    V.CORE: _core,
    V.INDUSTRIAL: _industrial,
    V.PARK: _park,
    V.HDB: _hdb,
    V.CONDO: _condo,
    V.LANDED: _landed,
    V.BUSINESS: _business,
    V.TOWER: _tower,
    V.WALKUP: _walkup,
    V.ROWHOUSE: _rowhouse,
    V.DETACHED: _detached,
    V.FOREST: _forest,
}


def generate(
    plan, t: int, box, anchor, rng: np.random.Generator, drng: np.random.Generator, acc
) -> None:
    """Append the content of one block of district type ``t`` to ``acc``."""
    u0, v0, u1, v1 = box
    if u1 - u0 < 10 or v1 - v0 < 10:
        acc.rect(u0, v0, u1, v1, V.PLAZA)
        return
    GENERATORS[t](plan, t, box, anchor, rng, drng, acc)
    if t not in (V.PARK, V.FOREST):
        _car_slots(plan, acc, anchor, rng)
