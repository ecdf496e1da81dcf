"""Inputs of an experiment run on the synthetic world and the shipped checkpoints, cached on disk.

* tile database: :func:`tile_embeddings` (:func:`wag.nn.embed.embed_tiles` per block, cached per
  world and network under ``<data root>/cache/embeddings/<world key>/``; each block is rendered
  once for every network that needs it), stored for the filter in the configured dtype;
* route queries (:func:`route_embeddings`): the route's panoramas rendered once per (world,
  route, size, capture) and their ground-branch embeddings once per network, under
  ``<data root>/cache/experiments/<world key>/``, in chunks written atomically (an interrupted
  preparation resumes); the world's map (:func:`map_image`, for the Rerun recordings and the
  figures) is cached there too. The world key (:func:`world_key`) names preset, seed,
  generator version and a hash of the world's configuration. Every file of these caches has its
  sha256 recorded beside it (:func:`wag.io.checked_path`) and checked on each read: one replaced,
  truncated or corrupted is rebuilt (:func:`wag.io.read_checked`), never used;
* measurement model: WAG's Gaussian model with the configured sigma, or the baseline's
  exponential model whose beta is fitted by maximum likelihood (``1 / mean(d)``) on validation
  pairs of the Chicago world (the training city's held-out region, as the paper fits on VIGOR's
  validation set); the fit (and, for reference, the fitted Gaussian sigma) is cached per network.
  The fits of the shipped checkpoints ship in ``wag/experiments/measurement_fits.json`` (keyed by
  the checkpoint's sha256, written by ``wag fit-measurement``), so a fresh clone does not render
  the 600 validation panoramas again; a checkpoint not listed there is fitted on first use.
"""

from __future__ import annotations

import functools
import time
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from wag.experiments.loop import RunInputs
from wag.nn.checkpoint import checkpoint_for, checkpoint_sha256
from wag.system.build import embeddings_for, make_max_index
from wag.system.fits import make_fine, make_measurement
from wag.tiles.cache import VIEW_HW, map_image, route_embeddings, route_panoramas, tile_embeddings
from wag.world.world import world_for

if TYPE_CHECKING:  # for annotations only: this module needs no world code to import
    from wag.world.worldlike import WorldLike


# ---------------------------------------------------------------------------------------------
# Route panoramas and their embeddings
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# Tile database: rendered once for every network that needs it
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# Measurement model
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# The coarse-to-fine stage and denser databases (wag.system.fine, wag.tiles.dense)
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# Everything a run needs
# ---------------------------------------------------------------------------------------------


def prewarm(
    confs: list[dict[str, Any]],
    progress: bool = True,
    runner: Callable[[WorldLike, str, Any], Any] | None = None,
) -> None:
    """Build the tile databases of several run configurations, each world's tiles rendered once
    for all the networks the configurations use (what ``wag demo`` does first); ``runner`` as in
    :func:`tile_embeddings` (``wag run --ray`` embeds them on the cluster)."""
    by_world: dict[tuple[str, int], dict[str, Any]] = {}
    for c in confs:
        if c["system"].get("database"):  # a denser database builds its own (wag.tiles.dense)
            continue
        name = c["system"]["checkpoint"]
        by_world.setdefault((c["world"]["preset"], int(c["world"]["seed"])), {})[name] = (
            checkpoint_for(name)[0]
        )
    for (preset, seed), models in by_world.items():
        sizes = {int(m.config.aerial_px) for m in models.values()}
        for px in sizes:
            tile_embeddings(
                world_for(preset, seed),
                {k: m for k, m in models.items() if m.config.aerial_px == px},
                px,
                progress,
                runner,
            )


def prepare_inputs(
    conf: dict[str, Any], progress: bool = True, database: tuple[Any, np.ndarray] | None = None
) -> RunInputs:
    """Build (or load from the caches) what :func:`wag.experiments.loop.track_route` consumes.

    ``database``: the ``(grid, embeddings)`` of :func:`embeddings_for`, when the caller has it
    already (a Ray task gets it from the object store); by default it is built or loaded here.
    """
    from wag.nn.embed import model_identity
    from wag.tiles.similarity import TileEmbeddings

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    world = world_for(conf["world"]["preset"], conf["world"]["seed"])
    route = world.route(conf["route"])
    n = len(route.xy) if conf["max_steps"] is None else min(int(conf["max_steps"]), len(route.xy))
    model, ckpt_meta = checkpoint_for(conf["system"]["checkpoint"])
    timings["load"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    emb = conf["embedding"]
    tile_px = int(model.config.aerial_px)
    grid, e = embeddings_for(conf, progress) if database is None else database
    with warnings.catch_warnings():  # one shared from Ray's object store is read-only: no copy
        warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
        tiles = TileEmbeddings(e, dtype=emb["storage_dtype"])
    timings["tile_embeddings"] = time.perf_counter() - t0

    size = tuple(int(v) for v in model.config.pano_hw)
    q = route_embeddings(world, route, model, n, emb["panorama_capture"], progress)
    panos = q.panoramas
    timings.update(q.seconds)
    view = functools.cache(  # rendered (once per route, then cached) only if a recording asks
        lambda: route_panoramas(world, route, VIEW_HW, emb["panorama_capture"], n, progress)
    )

    t0 = time.perf_counter()
    measurement, meas_info = make_measurement(conf["system"], progress)
    timings["measurement"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    fine = make_fine(conf, world, route, n, progress)
    timings["fine"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    max_index, max_info = make_max_index(conf, tiles)
    timings["max_index"] = time.perf_counter() - t0

    provenance = {
        "world": {
            "preset": conf["world"]["preset"],
            "seed": conf["world"]["seed"],
            "version": str(world.version),
        },
        "route": {
            "name": route.name,
            "n_points": len(route.xy),
            "length_m": float(route.length_m),
            "spacing_m": float(route.spacing_m),
        },
        "checkpoint": {
            "name": conf["system"]["checkpoint"],
            "sha256": checkpoint_sha256(conf["system"]["checkpoint"]),
            "weights_sha256": model_identity(model)["weights_sha256"],
            "epoch": ckpt_meta.get("epoch"),
            "preset": ckpt_meta.get("preset"),
        },
        "tile_embeddings": {
            "n_tiles": int(e.shape[0]),
            "dim": int(e.shape[1]),
            "storage_dtype": emb["storage_dtype"],
            "tile_px": tile_px,
            "panorama_hw": list(size),
            "world_tile_m": float(world.grid.tile_m),
            "cell_m": float(grid.tile_m),
            "bytes": int(tiles.nbytes),
        },
        "measurement": meas_info,
        "fine": None if fine is None else fine[2],
        **({"max_search": max_info} if max_info is not None else {}),
        "prepare_s": timings,
    }
    return RunInputs(
        grid=grid,
        truth_xy=np.asarray(route.xy, dtype=np.float64)[:n],
        tiles=tiles,
        queries=q.embeddings,
        measurement=measurement,
        provenance=provenance,
        panorama=lambda t: panos[t],
        map_image=lambda: map_image(world),
        panorama_view=lambda t: view()[t],
        fine=None if fine is None else fine[0],
        fine_queries=None if fine is None else fine[1],
        max_index=max_index,
    )
