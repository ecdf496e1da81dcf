"""Embedding the tile database and ground panoramas, with a resumable, verified cache.

:func:`embed_tiles` renders every tile of a world's grid (or a subset) and embeds it with the
aerial branch, in batches with a progress bar. With a cache folder the result is written as
``embeddings.npy`` ``(N_tiles, D)`` float32 plus ``meta.json`` (grid, world version, checkpoint
and weights sha256, dtype, size), in chunks saved atomically so an interrupted run resumes. A
cache whose metadata does not match the request is refused with :class:`EmbeddingCacheError`.

Default cache location: ``<data root>/cache/embeddings/<world version, preset, seed, config
sha>/<weights sha[:16]>-<size>px`` (:func:`default_cache_dir`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from tqdm.auto import tqdm

from wag.data.manifest import data_root
from wag.io import save_npy, write_json
from wag.nn.checkpoint import payload_sha256
from wag.nn.data import world_identity
from wag.nn.model import SiameseNet, to_input

if TYPE_CHECKING:  # for annotations only: this module needs no world code to import
    from wag.world.worldlike import WorldLike

CHUNK_TILES = 4096
CACHE_FORMAT = "wag-tile-embeddings-v1"

#: ``(todo, save, bar)``: embed each ``(chunk number, flat tile indices)`` of ``todo`` (the
#: chunks of :data:`CHUNK_TILES` tiles the cache lacks, in order) and call ``save(chunk, (n, D)
#: float32)`` as each one is done, advancing ``bar`` by its tiles (:func:`embed_tiles`).
ChunkRunner = Callable[[list[tuple[int, np.ndarray]], Callable[[int, np.ndarray], Any], Any], None]


class EmbeddingCacheError(ValueError):
    """An embedding cache that is corrupted or made for another world, grid or network."""


def model_identity(model: SiameseNet) -> dict[str, Any]:
    """``weights_sha256`` (of the parameters) and ``checkpoint_sha256`` (of the file, if known)."""
    return {
        "weights_sha256": payload_sha256(model.state_dict()),
        "checkpoint_sha256": getattr(model, "checkpoint_sha256", None),
    }


def aerial_width(model: Any) -> int:
    """The width of a network's aerial embedding row: ``D``, or ``K * D`` for a pose network
    (:class:`wag.nn.pose.PoseNet`: one ``D`` vector per heading bin, flattened)."""
    return int(model.config.dim) * int(getattr(model.config, "headings", 1))


def default_cache_dir(world: WorldLike, model: SiameseNet, size_px: int) -> Path:
    """The folder of the cached embeddings:
    ``<data root>/cache/embeddings/<version>-<preset>-s<seed>-<config sha>/<weights sha>-<size>px``
    """
    ident = model_identity(model)["weights_sha256"][:16]
    w = world_identity(world)
    name = (
        f"{w['world_version']}-{w['world_preset']}-s{w['world_seed']}-"
        f"{(w['world_config_sha256'] or 'na')[:12]}"
    )
    return data_root() / "cache" / "embeddings" / _safe(name) / f"{ident}-{size_px}px"


def _safe(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in s)


@torch.no_grad()
def _embed_batches(model: SiameseNet, branch, images: np.ndarray, batch: int) -> np.ndarray:
    """Run ``branch`` (``model.embed_aerial`` or ``model.embed_ground``) over uint8 NHWC images in
    eval mode, in batches; the model's train/eval mode is restored afterwards."""
    images = np.asarray(images)
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    out = [
        branch(to_input(images[k : k + batch], device)).float().cpu().numpy()
        for k in range(0, len(images), batch)
    ]
    model.train(was_training)
    return np.concatenate(out) if out else np.zeros((0, aerial_width(model)), np.float32)


def embed_aerial_images(model: SiameseNet, images: np.ndarray, batch: int = 256) -> np.ndarray:
    """``(B, S, S, 3)`` uint8 aerial images -> ``(B, D)`` float32 unit-norm embeddings."""
    return _embed_batches(model, model.embed_aerial, images, batch)


def embed_panoramas(model: SiameseNet, panos: np.ndarray, batch: int = 64) -> np.ndarray:
    """``(T, H, W, 3)`` uint8 north-aligned panoramas -> ``(T, D)`` float32 unit-norm embeddings."""
    return _embed_batches(model, model.embed_ground, panos, batch)


def embed_tiles(
    world: WorldLike,
    model: SiameseNet,
    size_px: int = 64,
    cache_dir: Path | str | None | bool = None,
    progress: bool = True,
    indices: np.ndarray | None = None,
    batch: int = 256,
    bar: Any = None,
    runner: ChunkRunner | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Embed grid tiles of ``world`` with the aerial branch, with one progress bar over all the
    tiles (its ETA counts only the tiles still to embed: cached chunks start it further on).

    Args:
        world: any :class:`wag.world.WorldLike` (it uses ``grid``, ``version``, ``iter_tiles``).
        model: the Siamese network (its ``aerial_px`` must equal ``size_px``).
        size_px: tile image side in pixels.
        cache_dir: folder of the cache; ``None`` = the default folder under the data root;
            ``False`` = no cache (compute in memory).
        indices: flat tile indices to embed (default: every tile, in flat order).
        batch: tiles rendered and embedded at once.
        bar: an open progress bar (``tqdm``) to advance by one per tile embedded here, instead
            of drawing one (the caller counts the cached tiles); ``progress`` is then ignored.
        runner: embeds the chunks the cache lacks somewhere else (:data:`ChunkRunner`, e.g.
            :class:`wag.distributed.tiles.RayTileEmbedder`), saving each through the callback it
            is given (atomically, checked); the chunks are then read back, so the final file is
            the one the local path writes. With a cache folder only.

    Returns:
        ``(E, meta)``: ``E`` ``(len(indices), D)`` float32 L2-normalised rows in the order of
        ``indices``; ``meta`` the cache metadata (``indices_sha256`` identifies the subset).
    """
    if size_px != model.config.aerial_px:
        raise ValueError(
            f"size_px={size_px} but the network takes {model.config.aerial_px} px aerial images"
        )
    idx = (
        np.arange(world.grid.n_tiles, dtype=np.int64)
        if indices is None
        else np.asarray(indices, dtype=np.int64)
    )
    meta = _tiles_meta(world, model, size_px, idx)
    if cache_dir is False:
        if runner is not None:
            raise ValueError("embed_tiles(runner=...) writes a cache: give a cache_dir")
        with _own_bar(bar, len(idx), 0, progress) as b:
            return _embed_range(world, model, idx, size_px, batch, b), meta
    folder = _cache_folder(world, model, size_px, cache_dir, indices is not None, meta)
    final, meta_path = folder / "embeddings.npy", folder / "meta.json"
    if meta_path.exists():
        _check_meta(meta_path, meta)
    else:
        write_json(meta_path, {**meta, "complete": False})
    if final.exists():
        return _load_final(final, meta_path, meta), meta
    parts = _embed_chunks(world, model, idx, meta, folder, size_px, batch, progress, bar, runner)
    return _write_final(folder, parts, meta), meta


def _tiles_meta(world: WorldLike, model: SiameseNet, size_px: int, idx: np.ndarray) -> dict:
    """The cache metadata of embedding the tiles ``idx`` of ``world`` with ``model``."""
    return {
        "format": CACHE_FORMAT,
        "grid": world.grid.to_dict(),
        **world_identity(world),
        **model_identity(model),
        "model_config": model.config.to_dict(),
        "size_px": int(size_px),
        "dtype": "float32",
        "dim": aerial_width(model),
        "n_tiles": int(len(idx)),
        "indices_sha256": hashlib.sha256(idx.tobytes()).hexdigest(),
    }


def _cache_folder(
    world: WorldLike,
    model: SiameseNet,
    size_px: int,
    cache_dir: Path | str | None | bool,
    subset: bool,
    meta: dict,
) -> Path:
    """``cache_dir``, or the default folder (with a ``subset-<sha>`` folder for a subset)."""
    if cache_dir not in (None, True):
        return Path(cache_dir)
    folder = default_cache_dir(world, model, size_px)
    return folder / f"subset-{meta['indices_sha256'][:16]}" if subset else folder


def _embed_chunks(
    world: WorldLike,
    model: SiameseNet,
    idx: np.ndarray,
    meta: dict,
    folder: Path,
    size_px: int,
    batch: int,
    progress: bool,
    bar: Any,
    runner: ChunkRunner | None,
) -> list[np.ndarray]:
    """The chunks of :data:`CHUNK_TILES` tiles of ``idx``, each from its checked part file in
    ``folder`` or embedded (by ``runner``, else here) and saved to it, in order."""
    chunks = [idx[start : start + CHUNK_TILES] for start in range(0, len(idx), CHUNK_TILES)]
    parts_at = [folder / f"part{c:05d}.npy" for c in range(len(chunks))]
    cached = sum(len(sub) for sub, part in zip(chunks, parts_at) if part.exists())
    parts = []
    with _own_bar(bar, len(idx), cached, progress) as b:
        if runner is not None:  # the missing chunks elsewhere (wag.distributed), then from disk
            todo = [(c, sub) for c, sub in enumerate(chunks) if not parts_at[c].exists()]
            runner(todo, lambda c, e: save_npy(parts_at[c], _checked_part(e, chunks[c], meta)), b)
        for sub, part in zip(chunks, parts_at):
            if part.exists():
                e = _checked_part(np.load(part), sub, meta, part, folder)
            else:
                e = _embed_range(world, model, sub, size_px, batch, b)
                save_npy(part, e)
            parts.append(e)
    return parts


def _write_final(folder: Path, parts: list[np.ndarray], meta: dict) -> np.ndarray:
    """Join the chunks into ``embeddings.npy``, mark ``meta.json`` complete (with the sha256) and
    remove the part files."""
    emb = np.concatenate(parts) if parts else np.zeros((0, meta["dim"]), np.float32)
    save_npy(folder / "embeddings.npy", emb)
    write_json(
        folder / "meta.json",
        {**meta, "complete": True, "embeddings_sha256": hashlib.sha256(emb.tobytes()).hexdigest()},
    )
    for c in range(len(parts)):
        (folder / f"part{c:05d}.npy").unlink(missing_ok=True)
    return emb


@contextlib.contextmanager
def _own_bar(bar: Any, total: int, done: int, progress: bool) -> Iterator[Any]:
    """``bar`` as it is, or a bar of ``total`` tiles starting at ``done`` (closed on exit)."""
    if bar is not None:
        yield bar
        return
    own = tqdm(total=total, initial=done, desc="embed tiles", unit="tile", disable=not progress)
    try:
        yield own
    finally:
        own.close()


def _embed_range(
    world: WorldLike, model, idx: np.ndarray, size_px: int, batch: int, bar: Any
) -> np.ndarray:
    """``(len(idx), D)`` embeddings of the tiles ``idx``, advancing ``bar`` per batch."""
    batches = world.iter_tiles(size_px=size_px, indices=idx, batch=batch)
    return embed_yielded(model, idx, batches, batch, bar)


def embed_yielded(
    model: SiameseNet, idx: np.ndarray, batches: Any, batch: int, bar: Any
) -> np.ndarray:
    """``(len(idx), D)`` embeddings of the tiles ``idx`` from ``batches``, the
    ``(flat indices, images)`` pairs a world's ``iter_tiles`` yields for them, each embedded as
    it comes (so a chunk rendered elsewhere, :mod:`wag.distributed.tiles`, embeds as it would
    here), advancing ``bar`` per batch."""
    out = np.zeros((len(idx), aerial_width(model)), np.float32)
    pos = {int(t): k for k, t in enumerate(idx)}
    for flat, images in batches:
        rows = [pos[int(t)] for t in flat]
        out[rows] = embed_aerial_images(model, images, batch)
        bar.update(len(flat))
    return out


def _checked_part(
    e: np.ndarray, sub: np.ndarray, meta: dict, part: Path | None = None, folder: Path | None = None
) -> np.ndarray:
    """``e`` if it is a ``(len(sub), D)`` float32 chunk, else :class:`EmbeddingCacheError`."""
    if e.shape != (len(sub), meta["dim"]) or e.dtype != np.float32:
        where = f"embedding cache part {part}" if part is not None else "an embedded chunk"
        fix = f"; delete {folder} and rerun" if folder is not None else ""
        raise EmbeddingCacheError(
            f"{where} has shape {e.shape} {e.dtype}, expected ({len(sub)}, {meta['dim']}) "
            f"float32{fix}"
        )
    return e


def _check_meta(meta_path: Path, expected: dict) -> None:
    try:
        found = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise EmbeddingCacheError(
            f"embedding cache metadata {meta_path} is unreadable ({exc}); delete "
            f"{meta_path.parent} and rerun"
        ) from None
    diff = [k for k in expected if found.get(k) != expected[k]]
    if diff:
        k = diff[0]
        raise EmbeddingCacheError(
            f"embedding cache {meta_path.parent} was made for another {k}: "
            f"cache has {found.get(k)!r}, "
            f"this request {expected[k]!r}; use another cache folder or delete this one"
        )


def _load_final(final: Path, meta_path: Path, meta: dict) -> np.ndarray:
    found = json.loads(meta_path.read_text())
    try:
        emb = np.load(final)
    except (OSError, ValueError) as exc:
        raise EmbeddingCacheError(
            f"embedding cache {final} is unreadable ({exc}); delete {final.parent} and rerun"
        ) from None
    if emb.shape != (meta["n_tiles"], meta["dim"]) or emb.dtype != np.float32:
        raise EmbeddingCacheError(
            f"embedding cache {final} has shape {emb.shape} {emb.dtype}, expected "
            f"({meta['n_tiles']}, {meta['dim']}) float32; delete {final.parent} and rerun"
        )
    sha = found.get("embeddings_sha256")
    if sha is not None and hashlib.sha256(emb.tobytes()).hexdigest() != sha:
        raise EmbeddingCacheError(
            f"embedding cache {final} does not match its recorded sha256 (corrupted); "
            f"delete {final.parent} and rerun"
        )
    return emb
