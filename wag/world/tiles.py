"""Streaming the tile database and the city overview, chunk by chunk (optionally in workers).

Tiles are grouped by chunk so that each chunk is rasterised once; at most ``2 * workers``
chunk orthophotos are in flight, so the whole city never sits in memory.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from skimage.transform import downscale_local_mean
from tqdm.auto import tqdm

from wag.world import pmath as pm

_WORKER: dict = {}


def _init_worker(world_cls: type, preset: str, seed: int, config: dict) -> None:
    """Build the worker's copy of the world (``world_cls`` is pickled by reference: the worker
    imports it, so this module never imports :mod:`wag.world.world`)."""
    _WORKER["world"] = world_cls(preset, seed, config)


def _chunk_job(args: tuple[int, int, str | int]) -> np.ndarray:
    ci, cj, capture = args
    w = _WORKER["world"]
    img = w.chunk_ortho(ci, cj, capture)
    w.clear_cache()
    return img


def iter_chunk_orthos(
    world, chunks: list[tuple[int, int]], capture, workers: int = 1
) -> Iterator[tuple[tuple[int, int], np.ndarray]]:
    """Yield ``((ci, cj), ortho)`` for each chunk in order."""
    if workers <= 1:
        for ci, cj in chunks:
            yield (ci, cj), world.chunk_ortho(ci, cj, capture)
        return
    with ProcessPoolExecutor(
        workers,
        initializer=_init_worker,
        initargs=(type(world), world.preset, world.seed, world.config),
    ) as ex:
        pending = []
        it = iter(chunks)
        for key in it:
            pending.append((key, ex.submit(_chunk_job, (*key, capture))))
            if len(pending) >= 2 * workers:
                break
        while pending:
            key, fut = pending.pop(0)
            nxt = next(it, None)
            if nxt is not None:
                pending.append((nxt, ex.submit(_chunk_job, (*nxt, capture))))
            yield key, fut.result()


def iter_tiles(
    world, size_px: int = 64, indices=None, batch: int = 256, workers: int = 1, capture="aerial"
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Yield ``(flat indices (B,) int64, images (B, S, S, 3) uint8)`` batches of ``batch`` tiles
    (the last one shorter) of ``indices`` (default every tile), grouped by chunk: each chunk's
    orthophoto is rendered once (in ``workers`` processes when more than one)."""
    grid = world.grid
    idx = _check_tile_indices(grid.n_tiles, indices, batch)
    if idx.size == 0:
        return
    idx, i, j, groups = _chunk_groups(idx, grid.cols, world.chunk_tiles)
    orthos = iter_chunk_orthos(world, [(a, b) for a, b, _, _ in groups], capture, workers)
    chunks = (
        (idx[s:e], _tiles_of_chunk(world, img, i[s:e], j[s:e], size_px, capture))
        for (_, _, s, e), (_, img) in zip(groups, orthos)
    )
    yield from _rebatch(chunks, batch)


def _check_tile_indices(n_tiles: int, indices, batch: int) -> np.ndarray:
    """The flat tile indices (``None``: every tile) as int64, checked, and a positive batch."""
    idx = (
        np.arange(n_tiles, dtype=np.int64)
        if indices is None
        else np.asarray(indices, np.int64).ravel()
    )
    if idx.size and (idx.min() < 0 or idx.max() >= n_tiles):
        raise ValueError(f"tile indices must lie in [0, {n_tiles}); got {idx.min()}..{idx.max()}")
    if batch <= 0:
        raise ValueError(f"batch must be positive; got {batch}")
    return idx


def _chunk_groups(
    idx: np.ndarray, cols: int, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int, int, int]]]:
    """The tiles ``idx`` sorted by chunk (stable), their rows ``i`` and columns ``j``, and one
    ``(ci, cj, start, end)`` group per chunk of ``n x n`` tiles (a run of the sorted tiles)."""
    i, j = np.divmod(idx, cols)
    ckey = (i // n) * (cols // n + 1) + (j // n)
    order = np.argsort(ckey, kind="stable")
    idx, i, j, ckey = idx[order], i[order], j[order], ckey[order]
    starts = np.flatnonzero(np.r_[True, ckey[1:] != ckey[:-1]])
    groups = [
        (int(i[s] // n), int(j[s] // n), s, e) for s, e in zip(starts, np.r_[starts[1:], len(idx)])
    ]
    return idx, i, j, groups


def _tiles_of_chunk(
    world, img: np.ndarray, i: np.ndarray, j: np.ndarray, size_px: int, capture
) -> np.ndarray:
    """``(len(i), S, S, 3)`` uint8 images of tiles ``(i, j)`` of one chunk, cut from its
    orthophoto ``img`` (resized down to ``S``; rendered afresh when ``S`` is larger)."""
    S = size_px
    n, b = world.chunk_tiles, world.base_px
    out = np.empty((len(i), S, S, 3), np.uint8)
    for k in range(len(i)):
        r, c = (i[k] % n) * b, (j[k] % n) * b
        t = img[r : r + b, c : c + b]
        if S != b:
            t = (
                world.render_tile(int(i[k]), int(j[k]), S, capture)
                if S > b
                else np.clip(
                    pm.resize(t, (S, S), order=1) + 0.5,
                    0,
                    255,
                ).astype(np.uint8)
            )
        out[k] = t
    return out


def _rebatch(
    chunks: Iterator[tuple[np.ndarray, np.ndarray]], batch: int
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """``(indices, images)`` of ``batch`` tiles at a time from per-chunk pairs (the last
    batch shorter)."""
    buf_idx: list[np.ndarray] = []
    buf_img: list[np.ndarray] = []
    filled = 0
    for ids, tiles in chunks:
        buf_idx.append(ids)
        buf_img.append(tiles)
        filled += len(tiles)
        while filled >= batch:
            ai, am = np.concatenate(buf_idx), np.concatenate(buf_img)
            yield ai[:batch], am[:batch]
            buf_idx, buf_img = [ai[batch:]], [am[batch:]]
            filled -= batch
    if filled:
        yield np.concatenate(buf_idx), np.concatenate(buf_img)


def render_map(world, size_px: int = 2048, capture="aerial", workers: int = 1) -> np.ndarray:
    """Overview of the grid extent: each chunk orthophoto downsampled by an integer factor
    (local mean), assembled, then resized to ``size_px`` on the longest side."""
    if not (16 <= int(size_px) <= 4096):
        raise ValueError(f"size_px must be in [16, 4096]; got {size_px}")
    grid = world.grid
    n = world.chunk_tiles
    nci, ncj = -(-grid.rows // n), -(-grid.cols // n)
    full_h, full_w = grid.rows * world.base_px, grid.cols * world.base_px
    f = max(1, int(np.floor(max(full_h, full_w) / size_px)))
    while world.chunk_px % f:
        f -= 1
    cp = world.chunk_px // f
    canvas = np.zeros((nci * cp, ncj * cp, 3), np.uint8)
    chunks = [(a, b) for a in range(nci) for b in range(ncj)]
    bar = tqdm(  # shown only past 2 s: the Chicago map takes minutes, Singapore's a moment
        iter_chunk_orthos(world, chunks, capture, workers),
        total=len(chunks),
        desc=f"render the map ({size_px} px, every tile)",
        unit="chunk",
        delay=2.0,
        leave=False,
    )
    for (a, b), img in bar:
        small = downscale_local_mean(img, (f, f, 1))
        canvas[a * cp : (a + 1) * cp, b * cp : (b + 1) * cp] = np.clip(small + 0.5, 0, 255).astype(
            np.uint8
        )
    canvas = canvas[: full_h // f, : full_w // f]
    scale = size_px / max(canvas.shape[:2])
    if abs(scale - 1.0) > 1e-6:
        # anti-aliased when shrinking (skimage's rule), with the portable kernel
        out = pm.resize(
            canvas, (round(canvas.shape[0] * scale), round(canvas.shape[1] * scale)), order=1
        )
        canvas = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    return canvas
