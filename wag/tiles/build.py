"""Making a tile database file from a world and a checkpoint (``wag embed WORLD CKPT --out``).

The embeddings come through the experiments' tile cache (:func:`wag.tiles.cache.
tile_embeddings`: rendered block by block, resumable), so ``wag run`` and a database made by
``wag embed --out`` hold the very same numbers, for synthetic worlds, ``real:`` areas and
``vigor:`` cities alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from wag.nn.checkpoint import checkpoint_for, checkpoint_sha256
from wag.nn.embed import model_identity
from wag.tiles.cache import map_image, tile_embeddings, world_key
from wag.tiles.database import (
    TileDatabase,
    database_meta,
    load_tile_database,
    png_bytes,
    save_tile_database,
)


def world_facts(world: Any) -> dict[str, Any]:
    """The ``world`` entry of a database's meta: name, preset, seed, version and cache key."""
    return {
        "name": str(getattr(world, "name", world.preset)),
        "preset": str(world.preset),
        "seed": int(world.seed),
        "version": str(world.version),
        "key": world_key(world),
    }


def world_database(
    world: Any,
    checkpoint: str,
    model: Any,
    embeddings: np.ndarray | None = None,
    progress: bool = True,
) -> TileDatabase:
    """The tile database of ``world`` in memory, with the meta that ``wag embed --out`` writes:
    ``model``'s (loaded from ``checkpoint``) tile embeddings from the tile cache, or the given
    ``(n_tiles, D)`` float32 ``embeddings`` (the caller checks their shape)."""
    name = str(checkpoint)
    if embeddings is None:
        e = tile_embeddings(world, {name: model}, int(model.config.aerial_px), progress)[name]
    else:
        e = np.ascontiguousarray(embeddings, dtype=np.float32)
    frame = getattr(world, "frame", None)
    ident = {
        "name": name,
        "sha256": checkpoint_sha256(checkpoint),
        "weights_sha256": model_identity(model)["weights_sha256"],
    }
    meta = database_meta(world.grid, frame, world_facts(world), ident, model.config.to_dict(), e)
    return TileDatabase(e, world.grid, frame, meta)


def build_tile_database(
    world: Any,
    checkpoint: str,
    out: str | Path,
    progress: bool = True,
    with_map: bool = True,
) -> TileDatabase:
    """Embed every tile of ``world`` with ``checkpoint`` (a shipped name or a path) and write the
    database file ``out`` (:mod:`wag.tiles.database`); returns it as read back.

    ``with_map`` also stores the world's north-up map (assembled from the tile rendering where
    the cache kept it, else rendered: seconds for a small world)."""
    model, _ = checkpoint_for(checkpoint)
    db = world_database(world, checkpoint, model, progress=progress)
    image = map_image(world) if with_map else None
    save_tile_database(out, db.embeddings, db.meta, None if image is None else png_bytes(image))
    return load_tile_database(out)
