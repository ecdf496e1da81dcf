"""City plans: the vector description of a synthetic city, evaluated lazily by block.

A plan is deterministic from ``(config, seed)``. Its parts:

* **Street grid** in a warped plane ``(u, v)``: N-S streets every ``street_u_m`` (``u = k SU``),
  E-W streets every ``street_v_m``; every ``arterial_every_*``-th is a wide arterial. The map
  to the ground is ``x = u + A sin(2 pi v / L + p1)``, ``y = v + A sin(2 pi u / L + p2)``
  (``A = warp_m``; ``A = 0`` for Chicago, so ``(u, v) = (x, y)``; Singapore's streets curve).
* **Districts**: the cells between arterials. Each takes a type (downtown core, mid-rise,
  residential templates A/B/C, industrial, park; Singapore: HDB slabs, condos, landed houses,
  parks, business park; the training styles: Manhattan-like towers and walk-ups with a central
  park, Seattle-like detached houses in wooded yards and forested greenbelts on curving streets,
  San Francisco-like row houses with a long park) from a zoning rule plus a seeded draw.
  Residential districts reuse a few templates with small seeded variations, so many
  neighbourhoods look alike.
* **Global features** (pure functions of ``x, y``, so chunks always agree): the lake with an
  irregular shore and its lakefront park and drive, the river with bridges, diagonal avenues,
  rail corridors. See :mod:`wag.world.fields`.
* **Blocks**: the content of one block (parcels, buildings with footprint, height, material,
  yards, parking, trees, curb-side car slots) from a generator seeded by ``(seed, block)``.
  :func:`block_features` returns it as arrays in ``(u, v)``; :mod:`wag.world.raster` warps and
  rasterises it.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from wag.geo import TileGrid
from wag.world import blocks
from wag.world import pmath as pm
from wag.world.vocab import (
    BUSINESS,
    CONDO,
    CORE,
    DETACHED,
    FOREST,
    HDB,
    INDUSTRIAL,
    LANDED,
    MIDRISE,
    PARK,
    RES_A,
    RES_B,
    RES_C,
    ROWHOUSE,
    TOWER,
    WALKUP,
)

#: zoning of the training styles, by the distance ``d`` to the core (in core radii) and the
#: district's draw ``r``: ``(core_d, core type; mid_d, type A if r < mid_r else type B; the
#: green type (r < park_frac); then industry (r < park_frac + industrial_frac); else type hi if
#: r > res_r else type lo)``
STYLE_ZONES = {
    # towers in the core, walk-ups around it, a few parks and a waterfront industry
    "manhattan": (0.6, TOWER, 1.3, TOWER, 0.35, WALKUP, PARK, MIDRISE, 0.85, WALKUP),
    # a small core, then detached houses in wooded yards cut by forested greenbelts
    "seattle": (0.5, CORE, 1.0, MIDRISE, 0.6, CORE, FOREST, RES_C, 0.85, DETACHED),
    # a downtown, then row houses block after block, hardly a tree
    "sanfrancisco": (0.5, CORE, 1.0, MIDRISE, 0.5, CORE, PARK, ROWHOUSE, 0.85, ROWHOUSE),
}

#: big parks spanning several districts, per style: ``(districts along u, along v, u range of the
#: first district as fractions of the grid, v range)``; their place is drawn from the world seed
BIG_PARKS = {
    "manhattan": (3, 4, (0.35, 0.55), (0.35, 0.5)),  # a Central Park: 750 m x 3.2 km
    "sanfrancisco": (6, 1, (0.05, 0.2), (0.3, 0.6)),  # a Golden Gate Park: 4 km x 600 m
}

_OFF = 1 << 20  # makes negative indices valid seed words
#: blocks whose content :meth:`CityPlan.block_features` keeps (a chunk touches about 90)
BLOCK_CACHE = 2048


def seeded_rng(*words: int) -> np.random.Generator:
    """A generator seeded by integer words (negative values allowed)."""
    return np.random.default_rng([int(w) + _OFF for w in words])


@dataclass
class BlockFeatures:
    """Vector content of some blocks, in the warped plane ``(u, v)``, metres.

    ``rects`` ``(N, 4)`` float64 ``u0, v0, u1, v1``; ``rect_cls`` ``(N,)`` uint8 class;
    ``rect_h`` ``(N,)`` float32 height (m, 0 for flat ground); ``rect_mat`` ``(N,)`` uint8;
    ``rect_hash`` ``(N,)`` uint16 per-object random word (tone, change draws). Later rows are
    drawn over earlier ones. ``trees`` ``(M, 4)`` float64 ``u, v, radius_m, height_m``;
    ``tree_hash`` ``(M,)`` uint16. ``cars`` ``(K, 4)`` float64 ``u, v, along_u (0/1), hash``:
    parking slots (whether a car stands there depends on the capture).
    """

    rects: np.ndarray
    rect_cls: np.ndarray
    rect_h: np.ndarray
    rect_mat: np.ndarray
    rect_hash: np.ndarray
    trees: np.ndarray
    tree_hash: np.ndarray
    cars: np.ndarray

    @staticmethod
    def concat(parts: list[BlockFeatures]) -> BlockFeatures:
        if not parts:
            return BlockFeatures(
                np.zeros((0, 4)),
                np.zeros(0, np.uint8),
                np.zeros(0, np.float32),
                np.zeros(0, np.uint8),
                np.zeros(0, np.uint16),
                np.zeros((0, 4)),
                np.zeros(0, np.uint16),
                np.zeros((0, 4)),
            )
        return BlockFeatures(
            *(
                np.concatenate([getattr(p, f) for p in parts])
                for f in (
                    "rects",
                    "rect_cls",
                    "rect_h",
                    "rect_mat",
                    "rect_hash",
                    "trees",
                    "tree_hash",
                    "cars",
                )
            )
        )


class _Acc:
    """Accumulates features of one block, in order: single rows are gathered in lists and
    flushed as one array before each array of rows, so that :meth:`done` concatenates a few
    arrays (equal to building the arrays row by row)."""

    def __init__(self) -> None:
        self._rows: dict[str, list] = {"r": [], "t": [], "c": []}  # pending single rows
        self._parts: dict[str, list] = {"r": [], "t": [], "c": []}  # arrays, in order

    def _flush(self, kind: str) -> None:
        if self._rows[kind]:
            self._parts[kind].append(np.array(self._rows[kind], dtype=np.float64))
            self._rows[kind] = []

    def _append(self, kind: str, arr: np.ndarray) -> None:
        self._flush(kind)
        if len(arr):
            self._parts[kind].append(arr)

    def rect(self, u0, v0, u1, v1, cls, h=0.0, mat=0, hsh=0) -> None:
        if u1 - u0 > 0.2 and v1 - v0 > 0.2:
            self._rows["r"].append((u0, v0, u1, v1, cls, h, mat, hsh))

    def rects(self, arr: np.ndarray) -> None:
        """Append rows ``(u0, v0, u1, v1, cls, h, mat, hash)`` at once."""
        arr = np.asarray(arr, dtype=np.float64).reshape(-1, 8)
        ok = (arr[:, 2] - arr[:, 0] > 0.2) & (arr[:, 3] - arr[:, 1] > 0.2)
        self._append("r", arr[ok])

    def trees(self, arr: np.ndarray) -> None:
        """Append rows ``(u, v, r, h, hash)`` at once."""
        self._append("t", np.asarray(arr, dtype=np.float64).reshape(-1, 5))

    def cars(self, arr: np.ndarray) -> None:
        self._append("c", np.asarray(arr, dtype=np.float64).reshape(-1, 4))

    def tree(self, u, v, r, h, hsh) -> None:
        self._rows["t"].append((u, v, r, h, hsh))

    def car(self, u, v, along_u, hsh) -> None:
        self._rows["c"].append((u, v, along_u, hsh))

    def _array(self, kind: str, width: int) -> np.ndarray:
        self._flush(kind)
        parts = self._parts[kind]
        if not parts:
            return np.zeros((0, width))
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def done(self) -> BlockFeatures:
        r, t, c = self._array("r", 8), self._array("t", 5), self._array("c", 4)
        return BlockFeatures(
            r[:, :4],
            r[:, 4].astype(np.uint8),
            r[:, 5].astype(np.float32),
            r[:, 6].astype(np.uint8),
            r[:, 7].astype(np.uint16),
            t[:, :4],
            t[:, 4].astype(np.uint16),
            c,
        )


class CityPlan:
    """The street grid, the districts and the block generators of one city.

    Args:
        plan_conf: the ``plan`` section of a world configuration.
        grid: the city's tile grid (its extent bounds the zoning rule).
        seed: world seed.
    """

    def __init__(self, plan_conf: dict, grid: TileGrid, seed: int) -> None:
        self.c = plan_conf
        self.grid = grid
        self.seed = int(seed)
        self.style = plan_conf["style"]
        self.su = float(plan_conf["street_u_m"])
        self.sv = float(plan_conf["street_v_m"])
        self.au = int(plan_conf["arterial_every_u"])
        self.av = int(plan_conf["arterial_every_v"])
        self.du = self.su * self.au  # district size (between arterials)
        self.dv = self.sv * self.av
        rng = seeded_rng(self.seed, 17)
        self.warp_a = float(plan_conf["warp_m"])
        self.warp_l = float(plan_conf["warp_wavelength_m"])
        self.warp_p = rng.uniform(0, 2 * math.pi, 4)
        x0, y0, x1, y1 = grid.bounds
        self.extent = (x0, y0, x1, y1)
        # district table over the grid extent (+2 districts margin); outside: computed lazily
        self._dist_cache: dict[tuple[int, int], int] = {}
        # block contents, shared by the chunks whose margins overlap (least recently used out)
        self._block_cache: OrderedDict[tuple[int, int, int, int], BlockFeatures] = OrderedDict()
        self.big_park: tuple[int, int, int, int] | None = None  # du0, dv0, du1, dv1 (half-open)
        if self.style in BIG_PARKS:
            nu, nv, fu, fv = BIG_PARKS[self.style]
            prng = seeded_rng(self.seed, 19)
            du0 = int(((x1 - x0) * prng.uniform(*fu) + x0) // self.du)
            dv0 = int(((y1 - y0) * prng.uniform(*fv) + y0) // self.dv)
            self.big_park = (du0, dv0, du0 + nu, dv0 + nv)

    # -- warp ---------------------------------------------------------------------------------
    def warp(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Warped plane -> ground ``(x, y)`` metres."""
        if self.warp_a == 0.0:
            return u, v
        a, k, p = self.warp_a, 2 * math.pi / self.warp_l, self.warp_p
        x = u + a * pm.sin(k * v + p[0]) + 0.4 * a * pm.sin(1.7 * k * v + p[2])
        y = v + a * pm.sin(k * u + p[1]) + 0.4 * a * pm.sin(1.3 * k * u + p[3])
        return x, y

    def unwarp(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ground ``(x, y)`` -> warped plane, by fixed-point iteration (contraction for
        ``2 pi A / L < 0.5``; 8 iterations reach < 1e-3 m)."""
        if self.warp_a == 0.0:
            return x, y
        a, k, p = self.warp_a, 2 * math.pi / self.warp_l, self.warp_p
        u, v = x, y
        for _ in range(8):
            u_new = x - a * pm.sin(k * v + p[0]) - 0.4 * a * pm.sin(1.7 * k * v + p[2])
            v = y - a * pm.sin(k * u + p[1]) - 0.4 * a * pm.sin(1.3 * k * u + p[3])
            u = u_new
        return u, v

    # -- streets ------------------------------------------------------------------------------
    def half_widths(self, k: np.ndarray, along: str) -> tuple[np.ndarray, np.ndarray]:
        """Half carriageway and half right-of-way (m) of N-S (``along='u'``) or E-W streets."""
        every = self.au if along == "u" else self.av
        art = np.mod(k, every) == 0
        c = self.c
        return (
            np.where(art, c["arterial_road_m"] / 2, c["local_road_m"] / 2),
            np.where(art, c["arterial_row_m"] / 2, c["local_row_m"] / 2),
        )

    def half_widths_of(self, k: int, along: str) -> tuple[float, float]:
        """:meth:`half_widths` of one street ``k`` (an int), as floats."""
        every = self.au if along == "u" else self.av
        c = self.c
        if int(k) % every == 0:
            return c["arterial_road_m"] / 2, c["arterial_row_m"] / 2
        return c["local_road_m"] / 2, c["local_row_m"] / 2

    def district_of_uv(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.floor(u / self.du).astype(np.int64), np.floor(v / self.dv).astype(np.int64)

    def district_type(self, du: int, dv: int) -> int:
        """Type of district ``(du, dv)`` (zoning rule + seeded draw); cached."""
        key = (int(du), int(dv))
        t = self._dist_cache.get(key)
        if t is None:
            t = self._zone(*key)
            self._dist_cache[key] = t
        return t

    def district_types(self, du: np.ndarray, dv: np.ndarray, dtype=np.int64) -> np.ndarray:
        """Vectorised :meth:`district_type` over integer arrays (broadcast together), of
        ``dtype`` (the types fit in a uint8: an eighth of the memory traffic of int64)."""
        du = np.asarray(du)
        dv = np.asarray(dv)
        if du.size == 0:
            return np.zeros(du.shape, dtype)
        a0, b0 = int(du.min()), int(dv.min())
        table = np.array(
            [
                [self.district_type(a, b) for b in range(b0, int(dv.max()) + 1)]
                for a in range(a0, int(du.max()) + 1)
            ],
            dtype=dtype,
        )
        return table[du - a0, dv - b0]

    def _zone(self, du: int, dv: int) -> int:
        c = self.c
        rng = seeded_rng(self.seed, 101, du, dv)
        r = rng.random()
        x0, y0, x1, y1 = self.extent
        uc, vc = (du + 0.5) * self.du, (dv + 0.5) * self.dv
        cx = x0 + c["core_xy_frac"][0] * (x1 - x0)
        cy = y0 + c["core_xy_frac"][1] * (y1 - y0)
        d = pm.hypot(uc - cx, vc - cy) / c["core_radius_m"]
        if self.big_park is not None:
            a0, b0, a1, b1 = self.big_park
            if a0 <= du < a1 and b0 <= dv < b1:
                return PARK
        if self.style in STYLE_ZONES:
            core_d, core_t, mid_d, mid_a, mid_r, mid_b, green, res_hi, res_r, res_lo = STYLE_ZONES[
                self.style
            ]
            if d < core_d:
                return core_t
            if d < mid_d:
                return mid_a if r < mid_r else mid_b
            if r < c["park_frac"]:
                return green
            if r < c["park_frac"] + c["industrial_frac"]:
                return INDUSTRIAL
            return res_hi if r > res_r else res_lo
        if self.style == "singapore":
            if d < 0.6:
                return BUSINESS
            if r < c["park_frac"]:
                return PARK
            return (HDB, HDB, CONDO, LANDED, HDB, CONDO)[int(rng.integers(6))]
        if d < 0.55:
            return CORE
        if d < 1.0:
            return CORE if r < 0.45 else MIDRISE
        if d < 1.6:
            return MIDRISE if r < 0.55 else RES_B
        if r < c["park_frac"]:
            return PARK
        if r < c["park_frac"] + c["industrial_frac"]:
            return INDUSTRIAL
        # residential templates: the same three everywhere (look-alike neighbourhoods)
        return (RES_A, RES_A, RES_B, RES_B, RES_C)[int(rng.integers(5))]

    def street_present(self, k: np.ndarray, dtype: np.ndarray, along: str) -> np.ndarray:
        """Whether street ``k`` exists inside districts of type ``dtype`` (parks drop their
        local streets, industrial districts every other one: larger blocks)."""
        every = self.au if along == "u" else self.av
        art = np.mod(k, every) == 0
        big = (dtype == INDUSTRIAL) | (dtype == BUSINESS)
        drop = (dtype == PARK) | (dtype == FOREST) | (big & (np.mod(np.mod(k, every), 2) == 1))
        return art | ~drop

    # -- blocks -------------------------------------------------------------------------------
    def anchor(self, bu: int, bv: int) -> tuple[int, int, int, int]:
        """The merged block containing base block ``(bu, bv)``: ``(bu0, bv0, nu, nv)``."""
        du, dv = bu // self.au, bv // self.av
        t = self.district_type(du, dv)
        if t in (PARK, FOREST):
            return du * self.au, dv * self.av, self.au, self.av
        if t in (INDUSTRIAL, BUSINESS):
            lu, lv = bu % self.au, bv % self.av
            bu0 = bu - (lu % 2)
            bv0 = bv - (lv % 2)
            nu = 2 if bu0 + 1 < (du + 1) * self.au else 1
            nv = 2 if bv0 + 1 < (dv + 1) * self.av else 1
            return bu0, bv0, nu, nv
        return bu, bv, 1, 1

    def blocks_in_uv(
        self, u0: float, v0: float, u1: float, v1: float
    ) -> list[tuple[int, int, int, int]]:
        """Merged blocks intersecting a ``(u, v)`` rectangle."""
        out = set()
        for bu in range(int(math.floor(u0 / self.su)), int(math.floor(u1 / self.su)) + 1):
            for bv in range(int(math.floor(v0 / self.sv)), int(math.floor(v1 / self.sv)) + 1):
                out.add(self.anchor(bu, bv))
        return sorted(out)

    def block_interior(self, a: tuple[int, int, int, int]) -> tuple[float, float, float, float]:
        bu, bv, nu, nv = a
        _, hw_w = self.half_widths_of(bu, "u")
        _, hw_e = self.half_widths_of(bu + nu, "u")
        _, hw_s = self.half_widths_of(bv, "v")
        _, hw_n = self.half_widths_of(bv + nv, "v")
        return (
            bu * self.su + hw_w,
            bv * self.sv + hw_s,
            (bu + nu) * self.su - hw_e,
            (bv + nv) * self.sv - hw_n,
        )

    def block_features(self, a: tuple[int, int, int, int]) -> BlockFeatures:
        """Vector content of merged block ``a`` (deterministic from seed and block; the last
        :data:`BLOCK_CACHE` blocks are kept, since neighbouring chunks share their margins'
        blocks). The arrays are shared: read them, do not write."""
        key = tuple(int(k) for k in a)
        bf = self._block_cache.get(key)
        if bf is not None:
            self._block_cache.move_to_end(key)
            return bf
        bf = self._make_block(key)
        self._block_cache[key] = bf
        if len(self._block_cache) > BLOCK_CACHE:
            self._block_cache.popitem(last=False)
        return bf

    def _make_block(self, a: tuple[int, int, int, int]) -> BlockFeatures:
        bu, bv, nu, nv = a
        rng = seeded_rng(self.seed, 202, bu, bv)
        t = self.district_type(bu // self.au, bv // self.av)
        drng = seeded_rng(self.seed, 303, bu // self.au, bv // self.av)  # district variation
        acc = _Acc()
        blocks.generate(self, t, self.block_interior(a), a, rng, drng, acc)
        return acc.done()
