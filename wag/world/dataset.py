"""Pair datasets drawn from the synthetic world (the :class:`wag.data.pairs.PairDataset` protocol).

Sample ``k`` of a dataset: a ground location on a street of the split (fixed at construction,
``locations_xy[k]``), its panorama from a ground capture drawn per sample (so ground images
also differ between each other), ``aerial_pos`` centred on the location with footprint
``tile_m``, and ``aerial_semi``: the grid tile containing the location when the location is
semi-positive in it (``wag.geo.TileGrid.classify``), else a tile-sized crop whose centre is
shifted so that the location falls in the semi-positive ring (offset uniform over the ring
``W/4 <= max(|dx|, |dy|) < W/2``). Everything is rendered on access from a generator seeded by
``(seed, split, k)``, so ``ds[k]`` is the same every time and in every process.

Rendering touches the chunk caches; :meth:`WorldPairDataset.chunk_order` gives an access order
that renders each chunk once (useful to precompute or cache a dataset).
"""

from __future__ import annotations

import zlib

import numpy as np

from wag.data.pairs import PairSample
from wag.geo import SEMI_POSITIVE
from wag.world.plan import seeded_rng


def semi_offset(rng: np.random.Generator, tile_m: float) -> np.ndarray:
    """``(2,)`` offset (location minus crop centre) uniform over the semi-positive ring."""
    while True:
        d = rng.uniform(-0.5, 0.5, 2) * tile_m
        if np.max(np.abs(d)) >= tile_m / 4:
            return d


#: How a dataset draws the conditions of its images (see :class:`WorldPairDataset`).
CAPTURE_MODES = ("world", "sample")


class WorldPairDataset:
    """``n`` ground/aerial samples of one split of a world (see module doc).

    Args:
        captures: ``"world"``: the world's aerial capture and one of its ``n_ground`` ground
            captures per sample; ``"sample"``: a fresh aerial and a fresh ground capture for
            every sample (``"aerial@K"`` / ``"ground@K"`` variants, drawn like the world's),
            so a network cannot learn one world's sun, colour and season.
        patches: ``(n_patches, patch_chunks)``: sample only inside that many chunk-aligned
            windows of the split (:func:`wag.world.splits.patch_boxes`), so rendering touches a
            few chunks of the city; ``None`` samples the whole split.
    """

    def __init__(
        self,
        world,
        split: str,
        n: int,
        aerial_px: int = 64,
        pano_size: tuple[int, int] = (64, 256),
        seed: int = 0,
        captures: str = "world",
        patches: tuple[int, int] | None = None,
    ) -> None:
        if captures not in CAPTURE_MODES:
            raise ValueError(f"captures must be one of {CAPTURE_MODES}; got {captures!r}")
        self.world = world
        self.split = split
        self.aerial_px = int(aerial_px)
        self.pano_size = (int(pano_size[0]), int(pano_size[1]))
        self.seed = int(seed)
        self.captures = captures
        self._salt = zlib.crc32(split.encode()) & 0x7FFFFFFF
        rng = seeded_rng(world.seed, 707, self.seed, self._salt)
        region = None
        if patches is not None:
            from wag.world.splits import patch_boxes

            prng = seeded_rng(world.seed, 709, self.seed, self._salt)
            region = patch_boxes(world, split, int(patches[0]), int(patches[1]), prng)
        self.region = region
        self.locations_xy = world.sample_street_xy(int(n), rng, split, region)
        self.footprint_m = float(world.grid.tile_m)

    def _variant(self, k: int) -> int:
        """The per-sample capture number of sample ``k`` (``captures="sample"``)."""
        return zlib.crc32(f"{self.seed}/{self._salt}/{int(k)}".encode()) & 0x7FFFFFFF

    def aerial_capture(self, k: int) -> str:
        """The aerial capture of sample ``k``'s images."""
        return "aerial" if self.captures == "world" else f"aerial@{self._variant(k)}"

    def __len__(self) -> int:
        return len(self.locations_xy)

    def __repr__(self) -> str:
        return (
            f"WorldPairDataset({self.world.preset!r}, split={self.split!r}, n={len(self)}, "
            f"aerial_px={self.aerial_px}, pano_size={self.pano_size})"
        )

    def chunk_order(self) -> np.ndarray:
        """Sample indices sorted by the chunk that holds each location."""
        w = self.world
        gr = np.floor((w.y1 - self.locations_xy[:, 1]) / w.res).astype(np.int64) // w.chunk_px
        gc = np.floor((self.locations_xy[:, 0] - w.x0) / w.res).astype(np.int64) // w.chunk_px
        return np.lexsort((gc, gr))

    def __getitem__(self, k: int) -> PairSample:
        if not -len(self) <= k < len(self):
            raise IndexError(f"sample {k} out of range for a dataset of {len(self)}")
        k = int(k) % len(self)
        w = self.world
        xy = self.locations_xy[k]
        rng = seeded_rng(w.seed, 808, self.seed, self._salt, k)
        capture: int | str = int(rng.integers(w.n_ground))
        aerial = self.aerial_capture(k)
        if self.captures == "sample":
            capture = f"ground@{self._variant(k)}"
        ground = w.render_panorama(xy, self.pano_size, capture)
        pos = w.render_aerial(xy, self.footprint_m, self.aerial_px, aerial)
        g = w.grid
        if int(g.classify(xy[None])[0]) == SEMI_POSITIVE:
            centre = g.center_xy_of_index(int(g.index_of_xy(xy[None])[0]))
        else:
            centre = xy - semi_offset(rng, self.footprint_m)
        semi = w.render_aerial(centre, self.footprint_m, self.aerial_px, aerial)
        return PairSample(
            ground=ground,
            aerial_pos=pos,
            aerial_semi=semi,
            xy=xy.copy(),
            semi_offset_xy=(xy - centre).astype(np.float64),
            footprint_m=self.footprint_m,
            key=f"{w.preset}-s{w.seed}-{self.split}-d{self.seed}-{k}",
        )
