"""What the rest of wag needs of a world: the :class:`WorldLike` protocol.

Three classes implement it by shape alone (no common base class): the synthetic
:class:`wag.world.World`, a fetched area :class:`wag.world.real.RealWorld` and a VIGOR city
:class:`wag.world.real_vigor.VigorWorld`. The tile database, the embeddings, the pair datasets and
the experiments take any of them; :func:`wag.world.load_world` opens each from its name.

``isinstance(world, WorldLike)`` checks that every member below exists (not their signatures).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol, runtime_checkable

import numpy as np

from wag.geo import LocalFrame, TileGrid


@runtime_checkable
class WorldLike(Protocol):
    """A world: a tile grid with aerial images, street panoramas, routes and splits.

    Attributes:
        name: how the world was opened (``"chicago"``, ``"real:AREA"``, ``"vigor:Chicago"``).
        preset: the preset or area name (in cache keys).
        seed: the world seed (0 for real imagery).
        version: identifies the pixels: the generator version, or a hash of the imagery's index.
        config: the world's resolved configuration (a plain dict; hashed into cache keys).
        grid: the tile grid; flat tile order ``i * cols + j``.
        frame: the local east/north frame of the grid (metres about a lat/lon origin).
        split_regions: split name -> list of ``(x0, y0, x1, y1)`` boxes, metres.
    """

    name: str
    preset: str
    seed: int
    version: str
    config: dict
    grid: TileGrid
    frame: LocalFrame
    split_regions: dict[str, list[tuple[float, float, float, float]]]

    def render_tile(self, i: int, j: int, size_px: int = 64) -> np.ndarray:
        """``(S, S, 3)`` uint8 north-up image of tile ``(i, j)``, ``S = size_px``."""
        ...

    def render_aerial(
        self, center_xy: np.ndarray, footprint_m: float, size_px: int, capture: str = "aerial"
    ) -> np.ndarray:
        """``(S, S, 3)`` uint8 north-up window ``footprint_m`` metres wide about ``center_xy``."""
        ...

    def render_panorama(
        self, xy: np.ndarray, size: tuple[int, int] = (64, 256), capture: int = 0
    ) -> np.ndarray:
        """``(H, W, 3)`` uint8 north-aligned 360-degree panorama at ``xy`` (east/north metres)."""
        ...

    def iter_tiles(
        self, size_px: int = 64, indices: np.ndarray | None = None, batch: int = 256
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Yields ``(flat indices (B,) int64, images (B, S, S, 3) uint8)``."""
        ...

    def render_map(self, size_px: int = 2048) -> np.ndarray:
        """``(H, W, 3)`` uint8 north-up overview of the grid, longest side ``size_px``."""
        ...

    def route(self, name: str) -> Any:
        """The route ``name`` (a :class:`wag.world.Route`: ``xy`` ``(T, 2)`` metres, ...)."""
        ...

    def sample_street_xy(self, n: int, rng: np.random.Generator, split: str = "test") -> np.ndarray:
        """``(n, 2)`` float64 street positions in ``split`` (east/north metres)."""
        ...

    def tile_indices_of_split(self, split: str) -> np.ndarray:
        """``(K,)`` int64 flat indices of the tiles of ``split``."""
        ...

    def test_tile_indices(self) -> np.ndarray:
        """``(K,)`` int64 flat indices of the test tiles (the localisation database)."""
        ...

    def pair_dataset(self, split: str, n: int, **kwargs: Any) -> Any:
        """``n`` ground/aerial training pairs of ``split`` (a
        :class:`wag.data.pairs.PairDataset`)."""
        ...
