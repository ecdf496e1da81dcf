"""The synthetic world: one city plan, its chunk caches and every renderer behind one object.

>>> world = load_world("chicago", seed=0)          # doctest: +SKIP
>>> tile = world.render_tile(128, 128)              # (64, 64, 3) uint8, the tile's exact bounds
>>> pano = world.render_panorama(world.grid.center_xy_of_index(0))

The plan is evaluated lazily in chunks of ``chunk_tiles x chunk_tiles`` grid tiles, rasterised
at the base resolution ``tile_m / base_px_per_tile`` with a margin, and kept in an LRU cache;
an orthophoto per ``(chunk, capture)`` is cached too. Chunk ``(ci, cj)`` covers tiles
``ci*n .. ci*n+n-1`` (rows) by ``cj*n ..`` (columns); chunks outside the grid exist as well
(the city goes on past its grid), so windows near the edges render normally.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from wag.geo import GridPreset, LocalFrame, TileGrid, grid_preset
from wag.world import panorama, routes, splits, tiles
from wag.world import pmath as pm
from wag.world.aerial import ortho
from wag.world.camera import Camera
from wag.world.capture import Capture, capture_key, cars_present, is_variant, make_capture
from wag.world.chunks import (  # noqa: F401  (pack_layers, unpack_layers: re-exported)
    LRU,
    LocalLayers,
    PackedLayers,
    pack_layers,
    unique_cars_near,
    unique_rows,
    unpack_layers,
)
from wag.world.config import GENERATOR_VERSION, world_config
from wag.world.dataset import WorldPairDataset
from wag.world.fields import GlobalFeatures, surface_classes
from wag.world.plan import CityPlan
from wag.world.raster import Layers, rasterise
from wag.world.real import RealWorld
from wag.world.real_vigor import VigorWorld
from wag.world.worldlike import WorldLike


class World:
    """A deterministic synthetic city (see :func:`load_world`)."""

    def __init__(self, preset: str, seed: int, config: dict) -> None:
        self.preset = preset
        self.name = preset
        self.seed = int(seed)
        self.config = config
        self.version = GENERATOR_VERSION
        gp: GridPreset = grid_preset(config["grid"])
        self.grid: TileGrid = gp.grid
        self.frame: LocalFrame = gp.frame
        self.plan = CityPlan(config["plan"], self.grid, self.seed)
        self.features = GlobalFeatures(self.plan)
        r = config["render"]
        self.base_px = int(r["base_px_per_tile"])
        self.res = self.grid.tile_m / self.base_px  # metres per base pixel
        self.chunk_tiles = int(r["chunk_tiles"])
        self.chunk_px = self.chunk_tiles * self.base_px
        self.chunk_m = self.chunk_tiles * self.grid.tile_m
        self.margin_px = int(round(r["margin_m"] / self.res))
        x0, _, _, y1 = self.grid.bounds
        self._x0, self._y1 = x0, y1
        self._chunks = LRU(int(r["cache_chunks"]))  # PackedLayers with the margin
        self._orthos = LRU(int(r["cache_orthos"]))
        self._captures: dict[str, Capture] = {}
        self.n_ground = int(config["capture"]["n_ground"])

    def __repr__(self) -> str:
        return (
            f"World({self.preset!r}, seed={self.seed}, difficulty={self.difficulty}, "
            f"{self.grid.rows}x{self.grid.cols} tiles of {self.grid.tile_m:g} m, {self.version})"
        )

    @property
    def difficulty(self) -> float:
        return float(self.config["difficulty"])

    @property
    def x0(self) -> float:
        """West edge of the grid (east metres): the left edge of base-pixel column 0."""
        return self._x0

    @property
    def y1(self) -> float:
        """North edge of the grid (north metres): the top edge of base-pixel row 0."""
        return self._y1

    # -- captures -----------------------------------------------------------------------------
    def capture(self, capture: str | int = "aerial") -> Capture:
        """Conditions of ``capture``: ``"aerial"``, a ground index ``0 .. n_ground-1``, or a
        per-sample variant ``"aerial@K"`` / ``"ground@K"`` (:func:`wag.world.capture.capture_key`),
        drawn from ``capture.seed`` (default: the world seed)."""
        key = capture_key(capture)
        if key.startswith("ground") and "@" not in key and int(key[6:]) >= self.n_ground:
            raise ValueError(
                f"ground capture {capture} out of range: this world has "
                f"capture.n_ground = {self.n_ground}"
            )
        cap = self._captures.get(key)
        if cap is None:
            cap = make_capture(self.config["capture"], self.difficulty, self.capture_seed, capture)
            if "@" not in key:  # variants are cheap to draw and may be countless: not kept
                self._captures[key] = cap
        return cap

    @property
    def capture_seed(self) -> int:
        """Seed of the capture draws: ``capture.seed`` when set, else the world (layout) seed, so
        a layout can be seen under another world's conditions and the reverse."""
        s = self.config["capture"].get("seed")
        return self.seed if s is None else int(s)

    # -- chunks -------------------------------------------------------------------------------
    def chunk_bounds(
        self, ci: int, cj: int, margin: bool = True
    ) -> tuple[float, float, float, float]:
        m = self.margin_px * self.res if margin else 0.0
        x0 = self._x0 + cj * self.chunk_m
        y1 = self._y1 - ci * self.chunk_m
        return (x0 - m, y1 - self.chunk_m - m, x0 + self.chunk_m + m, y1 + m)

    def chunk(self, ci: int, cj: int) -> PackedLayers:
        """Base-resolution layers of chunk ``(ci, cj)`` including the margin, packed
        (:class:`wag.world.chunks.PackedLayers`: 8 bytes per pixel and the car slots; LRU
        cached, ``render.cache_chunks`` entries)."""
        key = (int(ci), int(cj))
        return self._chunks.get_or_make(
            key,
            lambda: PackedLayers(
                rasterise(self.plan, self.features, self.chunk_bounds(*key), self.res)
            ),
        )

    def chunk_layers(self, ci: int, cj: int) -> Layers:
        """Base-resolution layers of chunk ``(ci, cj)`` including the margin (unpacked afresh
        from the cached :meth:`chunk`)."""
        return self.chunk(ci, cj).unpack()

    def chunk_packed(self, ci: int, cj: int) -> np.ndarray:
        """``(chunk_px, chunk_px)`` uint64 packed layers of the chunk without its margin
        (:func:`pack_layers`; a read-only view of the cached :meth:`chunk`)."""
        m, n = self.margin_px, self.chunk_px
        return self.chunk(ci, cj).packed[m : m + n, m : m + n]

    def chunk_ortho(self, ci: int, cj: int, capture: str | int = "aerial") -> np.ndarray:
        """``(chunk_px, chunk_px, 3)`` uint8 orthophoto of chunk ``(ci, cj)`` (LRU cached)."""
        cap = self.capture(capture)

        def make() -> np.ndarray:
            m = self.margin_px
            return ortho(
                self.chunk_layers(ci, cj),
                cap,
                ci * self.chunk_px - m,
                cj * self.chunk_px - m,
                shadow_px=m,
                crop=(m, m, self.chunk_px, self.chunk_px),
            )

        return self._orthos.get_or_make((int(ci), int(cj), cap.key), make)

    def clear_cache(self) -> None:
        self._chunks.clear()
        self._orthos.clear()

    # -- aerial -------------------------------------------------------------------------------
    def _base_window(self, gr0: int, gc0: int, h: int, w: int, capture: str | int) -> np.ndarray:
        """Assemble base-resolution pixels ``[gr0, gr0+h) x [gc0, gc0+w)`` from chunk orthos
        (a per-sample capture variant is coloured for the window alone: :meth:`window_ortho`)."""
        if is_variant(capture):
            return self.window_ortho(gr0, gc0, h, w, capture)
        out = np.empty((h, w, 3), np.uint8)
        n = self.chunk_px
        for ci in range(gr0 // n, (gr0 + h - 1) // n + 1):
            for cj in range(gc0 // n, (gc0 + w - 1) // n + 1):
                img = self.chunk_ortho(ci, cj, capture)
                r0, r1 = max(gr0, ci * n), min(gr0 + h, (ci + 1) * n)
                c0, c1 = max(gc0, cj * n), min(gc0 + w, (cj + 1) * n)
                out[r0 - gr0 : r1 - gr0, c0 - gc0 : c1 - gc0] = img[
                    r0 - ci * n : r1 - ci * n, c0 - cj * n : c1 - cj * n
                ]
        return out

    def window_layers(self, gr0: int, gc0: int, h: int, w: int) -> Layers:
        """Base-resolution :class:`Layers` of global pixels ``[gr0, gr0+h) x [gc0, gc0+w)``,
        assembled from the chunks' packed layers (their parking slots included)."""
        out = np.empty((h, w), np.uint64)
        n = self.chunk_px
        cars = []
        for ci in range(gr0 // n, (gr0 + h - 1) // n + 1):
            for cj in range(gc0 // n, (gc0 + w - 1) // n + 1):
                packed = self.chunk_packed(ci, cj)
                cars.append(self.chunk(ci, cj))
                r0, r1 = max(gr0, ci * n), min(gr0 + h, (ci + 1) * n)
                c0, c1 = max(gc0, cj * n), min(gc0 + w, (cj + 1) * n)
                out[r0 - gr0 : r1 - gr0, c0 - gc0 : c1 - gc0] = packed[
                    r0 - ci * n : r1 - ci * n, c0 - cj * n : c1 - cj * n
                ]
        x0, y1 = self._x0 + gc0 * self.res, self._y1 - gr0 * self.res
        bounds = (x0, y1 - h * self.res, x0 + w * self.res, y1)
        return Layers(*unpack_layers(out), bounds, self.res, unique_cars_near(cars, bounds, 5.0))

    def window_ortho(self, gr0: int, gc0: int, h: int, w: int, capture: str | int) -> np.ndarray:
        """``(h, w, 3)`` uint8 orthophoto of global base pixels ``[gr0, gr0+h) x [gc0, gc0+w)``
        under ``capture``, coloured for this window alone (with the chunks' shadow margin), so a
        per-sample capture costs a window, not a chunk. Equals the chunk orthophotos' pixels."""
        m = self.margin_px
        lay = self.window_layers(gr0 - m, gc0 - m, h + 2 * m, w + 2 * m)
        return ortho(lay, self.capture(capture), gr0 - m, gc0 - m, shadow_px=m, crop=(m, m, h, w))

    def render_aerial(
        self, center_xy, footprint_m: float, size_px: int, capture: str | int = "aerial"
    ) -> np.ndarray:
        """``(S, S, 3)`` uint8 orthophoto, north up, of the square ``footprint_m`` wide centred
        on ``center_xy`` (east/north metres), ``S = size_px``.

        At the base resolution (``footprint_m / size_px == tile_m / 64``) it is a crop of the
        cached chunk orthophotos (the centre snapped to the nearest pixel corner, < 0.5 px);
        finer resolutions rasterise the plan afresh at that resolution; coarser ones
        downsample a base-resolution crop (``skimage.transform.resize`` with anti-aliasing, its
        kernel portable: :func:`wag.world.pmath.resize`).
        """
        cx, cy = float(center_xy[0]), float(center_xy[1])
        size_px = int(size_px)
        if size_px <= 0 or footprint_m <= 0:
            raise ValueError(
                f"size_px and footprint_m must be positive; got {size_px}, {footprint_m}"
            )
        res = footprint_m / size_px
        if abs(res - self.res) < 1e-9 * self.res:
            gc0 = int(round((cx - footprint_m / 2 - self._x0) / self.res))
            gr0 = int(round((self._y1 - (cy + footprint_m / 2)) / self.res))
            return self._base_window(gr0, gc0, size_px, size_px, capture)
        if res > self.res:
            nb = int(round(footprint_m / self.res))
            base = self.render_aerial((cx, cy), nb * self.res, nb, capture)
            img = pm.resize(base, (size_px, size_px), order=1)
            return np.clip(img + 0.5, 0, 255).astype(np.uint8)
        # finer than base: rasterise the vector plan at this resolution (with a shadow margin)
        m = int(math.ceil(min(float(self.config["render"]["margin_m"]), 200.0) / res))
        half = footprint_m / 2 + m * res
        b = (cx - half, cy - half, cx + half, cy + half)
        lay = rasterise(self.plan, self.features, b, res)
        gr0 = int(round((self._y1 - b[3]) / res))
        gc0 = int(round((b[0] - self._x0) / res))
        return ortho(
            lay, self.capture(capture), gr0, gc0, shadow_px=m, crop=(m, m, size_px, size_px)
        )

    def render_aerial_alone(
        self, center_xy, footprint_m: float, size_px: int, capture: str | int = "aerial"
    ) -> np.ndarray:
        """:meth:`render_aerial`, the window rasterised on its own instead of assembled from chunk
        orthophotos: the same pixels (up to parked cars straddling the window's margin), about
        20 ms for a 240 m window where each chunk not yet cached costs 150 to 400 ms. What the
        fine stage uses (:class:`wag.system.fine.CropLattice`), whose windows follow the
        agent across chunks it visits once. Other resolutions and per-sample capture variants go
        to :meth:`render_aerial`."""
        size_px = int(size_px)
        if size_px <= 0 or footprint_m <= 0:
            raise ValueError(
                f"size_px and footprint_m must be positive; got {size_px}, {footprint_m}"
            )
        res = footprint_m / size_px
        if abs(res - self.res) >= 1e-9 * self.res or is_variant(capture):
            return self.render_aerial(center_xy, footprint_m, size_px, capture)
        cx, cy = float(center_xy[0]), float(center_xy[1])
        gc0 = int(round((cx - footprint_m / 2 - self._x0) / res))
        gr0 = int(round((self._y1 - (cy + footprint_m / 2)) / res))
        m = self.margin_px
        b = (
            self._x0 + (gc0 - m) * res,
            self._y1 - (gr0 + size_px + m) * res,
            self._x0 + (gc0 + size_px + m) * res,
            self._y1 - (gr0 - m) * res,
        )
        lay = rasterise(self.plan, self.features, b, res)
        return ortho(
            lay, self.capture(capture), gr0 - m, gc0 - m, shadow_px=m, crop=(m, m, size_px, size_px)
        )

    def render_tile(
        self, i: int, j: int, size_px: int = 64, capture: str | int = "aerial"
    ) -> np.ndarray:
        """``(S, S, 3)`` uint8 image of grid tile ``(i, j)``: exactly the tile's bounds,
        north up."""
        if not (0 <= i < self.grid.rows and 0 <= j < self.grid.cols):
            raise ValueError(f"tile ({i}, {j}) is off the {self.grid.rows} x {self.grid.cols} grid")
        if int(size_px) == self.base_px:
            n = self.chunk_tiles
            img = self.chunk_ortho(i // n, j // n, capture)
            r, c = (i % n) * self.base_px, (j % n) * self.base_px
            return img[r : r + self.base_px, c : c + self.base_px].copy()
        return self.render_aerial(self.grid.center_xy((i, j)), self.grid.tile_m, size_px, capture)

    def iter_tiles(
        self,
        size_px: int = 64,
        indices=None,
        batch: int = 256,
        workers: int = 1,
        capture: str | int = "aerial",
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Stream tile images in chunk order: yields ``(flat_indices (B,) int64, (B,S,S,3) uint8)``.

        ``indices=None`` streams all tiles. ``workers > 1`` renders chunks in worker processes
        (each builds the same world; results are identical to ``workers=1``).
        """
        yield from tiles.iter_tiles(self, size_px, indices, batch, workers, capture)

    def render_map(
        self, size_px: int = 2048, capture: str | int = "aerial", workers: int = 1
    ) -> np.ndarray:
        """``(H, W, 3)`` uint8 overview of the whole grid extent, north up, longest side
        ``size_px`` (at most 4096)."""
        return tiles.render_map(self, size_px, capture, workers)

    # -- ground -------------------------------------------------------------------------------
    def render_panorama(
        self, xy, size: tuple[int, int] = (64, 256), capture: int | str = 0
    ) -> np.ndarray:
        """``(H, W, 3)`` uint8 360-degree panorama at ``xy`` from ground capture ``capture``.

        Conventions (:mod:`wag.world.panorama`): north-aligned, column 0 faces north, azimuth
        increases clockwise (east at ``W/4``), rows span elevation ``+E`` (top) to ``-E``
        (bottom) with ``E = render.pano_elevation_deg`` (45), horizon between the two middle
        rows; camera ``render.camera_height_m`` (2.5 m) above the street.
        """
        return panorama.render_panorama(self, xy, size, capture)

    def render_view(
        self, xy, heading_deg: float, camera: Camera, capture: int | str = 0
    ) -> np.ndarray:
        """``(H, W, 3)`` uint8 image of ``camera`` (:class:`wag.world.camera.Camera`) at ``xy``
        looking along ``heading_deg`` (clockwise from north) plus its mounting yaw, from ground
        capture ``capture``: the panorama's ray caster and capture
        (:func:`wag.world.panorama.render_view`). The 360-degree camera (``"pano"``) gives
        :meth:`render_panorama` at its size, north-aligned whatever the heading."""
        return panorama.render_view(self, xy, heading_deg, camera, capture)

    def cars_near(self, xy, radius_m: float, cap: Capture) -> np.ndarray:
        """``(K, 4)`` parked cars ``x, y, along_x, hash`` within ``radius_m`` of ``xy`` that
        stand there in capture ``cap`` (slots come from the chunk layers)."""
        x, y = float(xy[0]), float(xy[1])
        n = self.chunk_px
        gr = [math.floor((self._y1 - y + s * radius_m) / self.res) for s in (-1, 1)]
        gc = [math.floor((x - self._x0 + s * radius_m) / self.res) for s in (-1, 1)]
        # slots in overlapping chunk margins appear twice: unique_rows. Filtering first (a sorted
        # look-up in x, then the exact test) gives the same rows as filtering after it
        cars = np.concatenate(
            [np.zeros((0, 4))]
            + [
                self.chunk(ci, cj).cars_between(x - radius_m - 1.0, x + radius_m + 1.0)
                for ci in range(gr[0] // n, gr[1] // n + 1)
                for cj in range(gc[0] // n, gc[1] // n + 1)
            ]
        )
        near = (np.abs(cars[:, 0] - x) < radius_m) & (np.abs(cars[:, 1] - y) < radius_m)
        cars = unique_rows(cars[near])
        return cars[cars_present(cars[:, 3], cap)]

    def surface_class_at(self, xy: np.ndarray) -> np.ndarray:
        """``(N,)`` int16 class imposed by streets/global features at points (-1: block)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return surface_classes(self.plan, self.features, xy[:, 0], xy[:, 1], self.res)

    def local_layers(self, xy, radius_m: float) -> LocalLayers:
        """Base-resolution layers of the square ``2 radius_m`` wide around ``xy`` (read in
        place from the chunk caches), for fast point look-ups (:meth:`LocalLayers.at`)."""
        x, y = float(xy[0]), float(xy[1])
        rp = int(math.ceil(radius_m / self.res)) + 2
        gr_c = int(math.floor((self._y1 - y) / self.res))
        gc_c = int(math.floor((x - self._x0) / self.res))
        gr0, gc0, h = gr_c - rp, gc_c - rp, 2 * rp + 1
        n = self.chunk_px
        parts = {
            (ci, cj): self.chunk_packed(ci, cj)
            for ci in range(gr0 // n, (gr0 + h - 1) // n + 1)
            for cj in range(gc0 // n, (gc0 + h - 1) // n + 1)
        }
        return LocalLayers(parts, n, gr0, gc0, h, self.res, self._x0, self._y1)

    def sample_layers(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """Base-resolution layers at points: ``cls, height, mat, obj`` arrays of ``x``'s shape."""
        gr = np.floor((self._y1 - np.asarray(y)) / self.res).astype(np.int64)
        gc = np.floor((np.asarray(x) - self._x0) / self.res).astype(np.int64)
        n = self.chunk_px
        ci, cj = gr // n, gc // n
        cls = np.empty(gr.shape, np.uint8)
        hei = np.empty(gr.shape, np.float32)
        mat = np.empty(gr.shape, np.uint8)
        obj = np.empty(gr.shape, np.uint16)
        keys = ci * 100003 + cj
        for key in np.unique(keys):
            sel = keys == key
            a, b = int(ci[sel].flat[0]), int(cj[sel].flat[0])
            r = gr[sel] - a * n + self.margin_px
            c = gc[sel] - b * n + self.margin_px
            cls[sel], hei[sel], mat[sel], obj[sel] = unpack_layers(self.chunk(a, b).packed[r, c])
        return cls, hei, mat, obj

    # -- routes, splits, datasets -------------------------------------------------------------
    def route(self, name: str):
        """Route preset ``name`` (``C-1``, ``C-2``, ``C-3`` for Chicago; ``singapore``)."""
        return routes.preset_route(self, name)

    def drive(
        self,
        start_xy,
        length_m: float,
        spacing_m: float,
        rng: np.random.Generator,
        name: str = "drive",
    ):
        """A drive along the street graph from the intersection nearest ``start_xy``."""
        return routes.drive(self, start_xy, length_m, spacing_m, rng, name)

    @property
    def split_regions(self) -> dict[str, list[tuple[float, float, float, float]]]:
        return splits.split_regions(self)

    def tile_indices_of_split(self, split: str) -> np.ndarray:
        return splits.tile_indices_of_split(self, split)

    def test_tile_indices(self) -> np.ndarray:
        return self.tile_indices_of_split("test")

    def sample_street_xy(
        self, n: int, rng: np.random.Generator, split: str | None = None, region=None
    ) -> np.ndarray:
        return splits.sample_street_xy(self, n, rng, split, region)

    def pair_dataset(
        self,
        split: str,
        n: int,
        aerial_px: int = 64,
        pano_size: tuple[int, int] = (64, 256),
        seed: int = 0,
        captures: str = "world",
        patches: tuple[int, int] | None = None,
    ):
        """A :class:`wag.world.dataset.WorldPairDataset` of ``n`` samples of ``split``."""
        return WorldPairDataset(self, split, n, aerial_px, pano_size, seed, captures, patches)


def load_world(
    preset: str = "chicago",
    seed: int = 0,
    difficulty: float | None = None,
    overrides: dict | None = None,
) -> WorldLike:
    """Build the synthetic world ``preset`` (``chicago`` or ``singapore``) for ``seed``.

    ``difficulty=None`` keeps the preset default (see :mod:`wag.world.config`); ``overrides``
    is a nested dict merged strictly over the preset.

    Real imagery opens behind the same interface: ``real:NAME`` or ``real:PATH`` (a fetched area,
    :class:`wag.world.real.RealWorld`) and ``vigor:ROOT[:CITY]`` (a VIGOR city); ``seed``,
    ``difficulty`` and ``overrides`` do not apply to them.

    The world carries ``load_spec``, these arguments: what opens it again elsewhere (a Ray
    worker, :func:`wag.distributed.tiles.world_spec_of`).
    """
    if str(preset).startswith(("real:", "vigor:")):
        world = open_real_world(preset)
    else:
        world = World(preset, seed, world_config(preset, difficulty, overrides))
    world.load_spec = {
        "name": str(preset),
        "seed": int(seed),
        "difficulty": difficulty,
        "overrides": overrides,
    }
    return world


def open_real_world(spec: str | Path) -> RealWorld | VigorWorld:
    """A world from a spec: ``real:NAME`` / ``real:PATH`` (a fetched area, :class:`RealWorld`) or
    ``vigor:ROOT`` / ``vigor:ROOT:CITY`` (a VIGOR city, default Chicago, :class:`VigorWorld`)."""
    s = str(spec)
    if s.startswith("vigor:"):
        rest = s[len("vigor:") :]
        root, sep, city = rest.rpartition(":")
        return VigorWorld(root, city) if sep else VigorWorld(rest, "Chicago")
    return RealWorld.open(s)


def render_tile(world: World, grid: TileGrid, i: int, j: int, size_px: int = 64) -> np.ndarray:
    """Module-level form: tile ``(i, j)`` of ``grid`` (must be the world's grid)."""
    if grid != world.grid:
        raise ValueError(f"grid {grid} is not this world's grid {world.grid}; use world.grid")
    return world.render_tile(i, j, size_px)


@functools.lru_cache(maxsize=4)
def world_for(preset: str, seed: int = 0) -> WorldLike:
    """The world ``preset`` (:func:`load_world`), memoised per process (plans are lazy, chunks
    are LRU-cached)."""
    return load_world(preset, seed=int(seed))
