"""What a run's configuration assembles on the tile side: its inputs' fingerprint (checkpoint
sha256, world key: :func:`fingerprint`), the tile embeddings it scores (the world's cached tile
embeddings or a denser lattice: :func:`embeddings_for`) and its approximate ``max(s)`` index
(:func:`make_max_index`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from wag.nn.checkpoint import checkpoint_for, checkpoint_sha256
from wag.tiles.cache import dense_folder, tile_embeddings, world_key
from wag.world.world import world_for

if TYPE_CHECKING:  # for annotations only: this module needs no world code to import
    pass


def fingerprint(conf: dict[str, Any]) -> dict[str, Any]:
    """What identifies a run's inputs besides its config: the checkpoint's sha256, the world's
    version."""
    world = world_for(conf["world"]["preset"], conf["world"]["seed"])
    out = {
        "checkpoint_sha256": checkpoint_sha256(conf["system"]["checkpoint"]),
        "world": world_key(world),
    }
    fine = conf["system"].get("fine")
    if fine:  # the coarse-to-fine stage's network
        out["fine_checkpoint_sha256"] = checkpoint_sha256(fine["checkpoint"])
    return out


def make_max_index(conf: dict[str, Any], tiles: Any) -> tuple[Any, dict[str, Any] | None]:
    """The approximate ``max(s)`` index of a system with ``system.max_search``
    (:class:`wag.tiles.maxsearch.MaxIndex` over the run's database, its k-means seeded by the
    world), and what the summary records of it; ``(None, None)`` for the exact systems."""
    ms = conf["system"].get("max_search")
    if not ms:
        return None, None
    from wag.system.schema import check_nprobe
    from wag.system.seeding import rng_for
    from wag.tiles.maxsearch import MaxIndex

    nlist = check_nprobe(ms, tiles.n_tiles)  # a real world's map is known only here
    rng = rng_for("max_index", conf["world"]["preset"], int(conf["world"]["seed"]))
    index = MaxIndex(tiles, nlist=nlist, nprobe=int(ms["nprobe"]), rng=rng)
    info = {
        **ms,
        "nlist": index.nlist,
        "index_bytes": int(index.nbytes),
        "build_s": round(index.build_s, 3),
    }
    return index, info


def embeddings_for(conf: dict[str, Any], progress: bool = True) -> tuple[Any, np.ndarray]:
    """``(grid, (n_cells, D) float32)``: the run's database, the world's tile database
    (:func:`tile_embeddings`) or a denser one (:func:`wag.tiles.dense.dense_embeddings`) with
    its cell grid, built or loaded from the caches."""
    world = world_for(conf["world"]["preset"], conf["world"]["seed"])
    name = conf["system"]["checkpoint"]
    model, _ = checkpoint_for(name)
    db = conf["system"].get("database")
    if db:  # a denser database than one image per tile
        from wag.tiles.dense import dense_embeddings

        stride, footprint = float(db["stride_m"]), float(db["footprint_m"])
        folder = dense_folder(world, model, stride, footprint)
        return dense_embeddings(world, model, stride, footprint, progress, folder)
    return world.grid, tile_embeddings(world, {name: model}, int(model.config.aerial_px), progress)[
        name
    ]
