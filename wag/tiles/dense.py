"""Denser tile embeddings than the paper's one image per 60 m tile: the other side of the
accuracy-storage trade (issue 16, part 3; ``fig_frontier``).

A dense embedding is a lattice of aerial crops: cell ``(r, c)`` of a grid of ``stride_m`` cells
(same origin and extent as the world's tile grid) holds the embedding of the crop of
``footprint_m`` centred on the cell. The filter runs on the cell grid unchanged (a particle takes
the value of the cell it stands in, Eq. 4 over the cells):

* ``stride_m = footprint_m = tile_m``: the paper's non-overlapping tiles (the world's own tile
  embeddings, :func:`wag.tiles.cache.tile_embeddings`);
* ``stride_m < footprint_m = tile_m``: overlapping tiles, VIGOR's dense sampling that the paper
  argues against (30 m: 4 x the embeddings, 15 m: 16 x);
* ``stride_m = footprint_m < tile_m``: a finer non-overlapping grid (30 m tiles, 4 x), each crop
  of base-resolution pixels enlarged to the network's input (pixel doubling: the same imagery,
  less context).

Built block by block of cells (one window rendered per block, the crops cut from it), each block
saved in :func:`wag.tiles.cache.dense_folder`
(``<data root>/cache/experiments/dense/<world key>/<weights sha>-s<stride>-f<footprint>/``) with
its sha256 recorded beside it (a block that fails the check is rebuilt), so an interrupted build
resumes where it stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wag.geo import TileGrid
from wag.io import load_npy_bytes, read_checked, save_npy_checked

#: Cells per side of one block (a block's crops are cut from one window).
BLOCK_CELLS = 32


def cell_grid(grid: TileGrid, stride_m: float) -> TileGrid:
    """The grid of ``stride_m`` cells over ``grid``'s extent (``stride_m`` must divide the tile)."""
    k = grid.tile_m / float(stride_m)
    if not (k >= 1 and abs(k - round(k)) < 1e-9):
        raise ValueError(f"stride_m {stride_m} must divide the {grid.tile_m:g} m tile")
    k = int(round(k))
    return TileGrid(grid.origin_xy, float(stride_m), grid.rows * k, grid.cols * k)


def dense_embeddings(
    world: Any,
    model: Any,
    stride_m: float,
    footprint_m: float,
    progress: bool = True,
    folder: Path | None = None,
) -> tuple[TileGrid, np.ndarray]:
    """``(cell grid, (n_cells, D) float32 embeddings in flat cell order)``: the crop of
    ``footprint_m`` centred on every cell of :func:`cell_grid`, embedded with ``model``'s aerial
    branch (see the module doc); cached in ``folder`` and resumable by blocks
    (:func:`wag.tiles.cache.dense_folder`; ``None``: in memory)."""
    lattice = _Lattice.of(world, model, stride_m, footprint_m)
    grid = lattice.grid
    if folder is not None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
    nb_r, nb_c = math.ceil(grid.rows / BLOCK_CELLS), math.ceil(grid.cols / BLOCK_CELLS)
    blocks = [(br, bc) for br in range(nb_r) for bc in range(nb_c)]
    done = [  # a block that exists is checked when it is read (and rebuilt if it fails)
        folder is not None and (folder / f"block{br:03d}-{bc:03d}.npy").exists()
        for br, bc in blocks
    ]
    bar = _dense_bar(lattice, len(blocks), sum(done), progress and not all(done))
    out = None
    for (br, bc), ok in zip(blocks, done, strict=True):
        path = None if folder is None else folder / f"block{br:03d}-{bc:03d}.npy"
        r0, c0 = br * BLOCK_CELLS, bc * BLOCK_CELLS
        nr, nc = min(BLOCK_CELLS, grid.rows - r0), min(BLOCK_CELLS, grid.cols - c0)
        e = read_checked(path, load_npy_bytes, "dense database cache") if ok else None
        if e is None:
            e = lattice.embed_block(world, model, r0, c0, nr, nc)
            if path is not None:
                save_npy_checked(path, e)
            if bar is not None:
                bar.update(1)
        if out is None:
            out = np.empty((grid.rows, grid.cols, e.shape[-1]), dtype=np.float32)
        out[r0 : r0 + nr, c0 : c0 + nc] = e
    if bar is not None:
        bar.close()
    return grid, out.reshape(grid.n_tiles, -1)


@dataclass(frozen=True)
class _Lattice:
    """The cells of a dense embedding and their crops in pixels: ``crop_px`` per footprint,
    ``step_px`` per stride, enlarged ``scale`` times to the network's input."""

    grid: TileGrid
    stride_m: float
    footprint_m: float
    crop_px: int
    step_px: int
    scale: int

    @classmethod
    def of(cls, world: Any, model: Any, stride_m: float, footprint_m: float) -> _Lattice:
        """The lattice of ``stride_m`` cells and ``footprint_m`` crops over ``world`` at
        ``model``'s input resolution; a :class:`ValueError` unless both are whole pixels and the
        footprint divides the tile."""
        grid = cell_grid(world.grid, stride_m)
        px = int(model.config.aerial_px)
        res = world.grid.tile_m / px  # metres per pixel of the network's input at the tile size
        crop_px = int(round(footprint_m / res))
        step_px = int(round(stride_m / res))
        if abs(crop_px * res - footprint_m) > 1e-6 or abs(step_px * res - stride_m) > 1e-6:
            raise ValueError(
                f"stride_m {stride_m} and footprint_m {footprint_m} must be whole pixels of "
                f"{res:g} m"
            )
        if px % crop_px:
            raise ValueError(
                f"footprint_m {footprint_m} must divide the tile ({world.grid.tile_m} m)"
            )
        return cls(grid, stride_m, footprint_m, crop_px, step_px, px // crop_px)

    def embed_block(self, world: Any, model: Any, r0: int, c0: int, nr: int, nc: int) -> np.ndarray:
        """``(nr, nc, D)`` embeddings of the block of cells from row ``r0``, column ``c0``: one
        window rendered, the crops cut from it."""
        from wag.nn.embed import embed_aerial_images

        stride_m, footprint_m, crop_px, step_px = (
            self.stride_m,
            self.footprint_m,
            self.crop_px,
            self.step_px,
        )
        x_min, _, _, y_max = self.grid.bounds
        # the window's north-west corner: the first cell's centre less half a footprint
        side = max(nr, nc)
        fp = (side - 1) * stride_m + footprint_m
        cx = x_min + (c0 + 0.5) * stride_m - footprint_m / 2 + fp / 2
        cy = y_max - (r0 + 0.5) * stride_m + footprint_m / 2 - fp / 2
        size = (side - 1) * step_px + crop_px
        window = world.render_aerial(np.array([cx, cy]), fp, size)
        v = np.lib.stride_tricks.sliding_window_view(window, (crop_px, crop_px, 3))
        crops = v[::step_px, ::step_px, 0][:nr, :nc].reshape(nr * nc, crop_px, crop_px, 3)
        if self.scale > 1:  # the same pixels at the network's input size
            crops = crops.repeat(self.scale, axis=1).repeat(self.scale, axis=2)
        return embed_aerial_images(model, np.ascontiguousarray(crops)).reshape(nr, nc, -1)


def _dense_bar(lattice: _Lattice, total: int, done: int, show: bool) -> Any:
    """The bar over a dense embedding's blocks, from the ``done`` ones; ``None`` unless ``show``."""
    if not show:
        return None
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        initial=done,
        desc=f"dense database: {lattice.grid.n_tiles:,} crops of {lattice.footprint_m:g} m "
        f"every {lattice.stride_m:g} m",
        unit="block",
    )
