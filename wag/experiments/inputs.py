"""Inputs of an experiment run on the synthetic world and the shipped checkpoints, cached on disk
(:func:`prepare_inputs`, what :func:`wag.experiments.loop.track_route` consumes):

* tile database: :func:`wag.tiles.cache.tile_embeddings` (:func:`wag.nn.embed.embed_tiles` per
  block, cached per world and network under ``<data root>/cache/embeddings/<world key>/``; each
  block is rendered once for every network that needs it, :func:`prewarm`), stored for the filter
  in the configured dtype;
* route queries (:func:`wag.tiles.cache.route_embeddings`): the route's panoramas rendered once
  per (world, route, size, capture) and their ground-branch embeddings once per network, under
  ``<data root>/cache/experiments/<world key>/``, in chunks written atomically (an interrupted
  preparation resumes); the world's map (:func:`wag.tiles.cache.map_image`, for the Rerun
  recordings and the figures) is cached there too. The world key
  (:func:`wag.tiles.cache.world_key`) names preset, seed, generator version and a hash of the
  world's configuration. Every file of these caches has its sha256 recorded beside it
  (:func:`wag.io.checked_path`) and checked on each read: one replaced, truncated or corrupted
  is rebuilt (:func:`wag.io.read_checked`), never used;
* measurement model (:func:`wag.system.fits.make_measurement`): WAG's Gaussian model with the
  configured sigma, or the baseline's exponential model whose beta is fitted by maximum
  likelihood (``1 / mean(d)``) on validation pairs of the Chicago world (the training city's
  held-out region, as the paper fits on VIGOR's validation set); the fit (and, for reference,
  the fitted Gaussian sigma) is cached per network. The fits of the shipped checkpoints ship in
  ``wag/system/measurement_fits.json`` (keyed by the checkpoint's sha256, written by
  ``wag fit-measurement``), so a fresh clone does not render the 600 validation panoramas
  again; a checkpoint not listed there is fitted on first use;
* the coarse-to-fine stage and the max-search index of the systems that have them
  (:func:`wag.system.fits.make_fine`, :func:`wag.system.build.make_max_index`).
"""

from __future__ import annotations

import contextlib
import functools
import time
import warnings
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from wag.experiments.loop import RunInputs
from wag.nn.checkpoint import checkpoint_for, checkpoint_sha256
from wag.system.build import embeddings_for, make_max_index
from wag.system.fits import check_fine_network, make_fine, make_measurement
from wag.tiles.cache import (
    VIEW_HW,
    RouteEmbeddings,
    map_image,
    route_embeddings,
    route_panoramas,
    route_queries,
    route_views,
    route_views_folder,
    tile_embeddings,
)
from wag.world.world import world_for

if TYPE_CHECKING:  # for annotations only: this module needs no world code to import
    from wag.world.worldlike import WorldLike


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
    timings: dict[str, float] = {}
    with _timed(timings, "load"):
        world = world_for(conf["world"]["preset"], conf["world"]["seed"])
        route = world.route(conf["route"])
        kidnap = None
        if conf.get("kidnap"):  # the truth jumps at kidnap.step, the odometry is not told
            from wag.world.kidnap import kidnapped

            kidnap = kidnapped(world, route, **conf["kidnap"])
            route = kidnap.route
        n = (
            len(route.xy)
            if conf["max_steps"] is None
            else min(int(conf["max_steps"]), len(route.xy))
        )
        model, ckpt_meta = checkpoint_for(conf["system"]["checkpoint"])
        if conf["system"].get("fine"):  # a fine network that does not suit the filter: now
            check_fine_network(conf, checkpoint_for(conf["system"]["fine"]["checkpoint"])[0])
    emb = conf["embedding"]
    with _timed(timings, "tile_embeddings"):
        grid, e = embeddings_for(conf, progress) if database is None else database
        tiles = _tile_database(_database_rows(e, model), emb["storage_dtype"])
    q, camera = _route_queries(conf, world, route, model, n, progress)
    panos = q.panoramas
    timings.update(q.seconds)
    view = functools.cache(  # rendered (once per route, then cached) only if a recording asks
        lambda: route_panoramas(world, route, VIEW_HW, emb["panorama_capture"], n, progress)
    )
    with _timed(timings, "measurement"):
        measurement, meas_info = make_measurement(conf["system"], progress)
    with _timed(timings, "fine"):
        # the fine network's queries are the run's own ground images (a pose filter's camera)
        fine = make_fine(
            conf, world, lambda m: _route_queries(conf, world, route, m, n, progress)[0], progress
        )
    with _timed(timings, "max_index"):
        max_index, max_info = make_max_index(conf, tiles)
    provenance = {
        **_sources(conf, world, route, model, ckpt_meta),
        "tile_embeddings": _database_facts(conf, world, model, grid, e, tiles),
        "measurement": meas_info,
        "fine": None if fine is None else fine[2],
        **({"max_search": max_info} if max_info is not None else {}),
        "prepare_s": timings,
    }
    provenance.update({} if camera is None else {"camera": camera_facts(camera)})
    if kidnap is not None:
        provenance["kidnap"] = kidnap.facts()
    return RunInputs(
        grid=grid,
        truth_xy=np.asarray(route.xy, dtype=np.float64)[:n],
        truth_heading_deg=camera_heading(conf, route, n),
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
        reported_xy=None if kidnap is None else kidnap.reported_xy[:n],
    )


def ground_camera(conf: dict[str, Any], model: Any) -> Any:
    """The :class:`wag.world.camera.Camera` whose images the run's network sees, or ``None``
    for the 360-degree panorama: a camera experiment's camera for a pose filter and for a planar
    system with ``system.ground_view: camera`` (``fov-agnostic``), at the pose network's input
    size (a panorama network's camera keeps the camera's own size: :func:`camera_embeddings`
    stretches its images)."""
    cam = conf.get("camera")
    system = conf["system"]
    wants = system.get("filter") == "pose" or system.get("ground_view") == "camera"
    if cam is None or not wants:
        return None
    from dataclasses import replace

    from wag.world.camera import Camera

    size = getattr(model.config, "ground_hw", None)
    camera = Camera.from_name(cam["name"], size=None if size is None else tuple(size))
    return replace(camera, mount_yaw_deg=float(cam["mount_yaw_deg"]))


def camera_facts(camera: Any) -> dict[str, Any]:
    """What a run's provenance records of its camera."""
    return {"name": camera.name, "size": list(camera.size), "mount_yaw_deg": camera.mount_yaw_deg}


def camera_heading(conf: dict[str, Any], route: Any, n: int | None = None) -> np.ndarray | None:
    """``(n,)`` true heading of the camera at the first ``n`` route points (all by default),
    degrees clockwise from north in ``[0, 360)``: the direction of travel plus the mounting yaw;
    ``None`` outside a camera experiment."""
    cam = conf.get("camera")
    if cam is None:
        return None
    h = np.asarray(route.heading_deg, dtype=np.float64)[:n]
    return np.mod(h + cam["mount_yaw_deg"], 360.0)


def _route_queries(
    conf: dict[str, Any], world: WorldLike, route: Any, model: Any, n: int, progress: bool
) -> tuple[RouteEmbeddings, Any]:
    """The route's query images and embeddings (:func:`route_embeddings` for the panorama,
    :func:`camera_embeddings` for a camera) and the camera (``None``: the panorama)."""
    capture = conf["embedding"]["panorama_capture"]
    camera = ground_camera(conf, model)
    if camera is None:
        return route_embeddings(world, route, model, n, capture, progress), None
    return camera_embeddings(world, route, model, camera, n, capture, progress), camera


def camera_embeddings(
    world: WorldLike,
    route: Any,
    model: Any,
    camera: Any,
    n: int,
    capture: int | None,
    progress: bool = True,
) -> RouteEmbeddings:
    """:func:`wag.tiles.cache.route_embeddings` for a camera: the route's views facing the
    direction of travel (:func:`wag.tiles.cache.route_views`) and their ground-branch
    embeddings, cached. A panorama network (``fov-agnostic``) gets each view stretched to its
    panorama input, as a user who swapped the camera and kept the network would feed it."""
    from wag.nn.embed import model_identity

    t0 = time.perf_counter()
    views = route_views(world, route, camera, route.heading_deg, capture, n, progress)
    t1 = time.perf_counter()
    inputs, key = views, model_identity(model)["weights_sha256"][:16]
    if getattr(model.config, "ground_hw", None) is None:  # a panorama network
        from wag.world.camera import stretch_to

        inputs, key = stretch_to(views, tuple(model.config.pano_hw)), key + "-stretched"
    folder = route_views_folder(world, route, camera, capture)
    emb = route_queries(model, key, inputs, folder)
    seconds = {"route_panoramas": t1 - t0, "route_queries": time.perf_counter() - t1}
    return RouteEmbeddings(emb, views, folder, seconds)


def _database_rows(e: np.ndarray, model: Any) -> np.ndarray:
    """The database's rows: a pose network's ``(n_tiles, K * D)`` cache as ``(n_tiles * K, D)``
    (row ``tile * K + k``: the tile seen with the camera at heading bin ``k``), else ``e``."""
    k = getattr(model.config, "headings", None)
    return e if k is None else e.reshape(e.shape[0] * int(k), -1)


@contextlib.contextmanager
def _timed(timings: dict[str, float], key: str) -> Iterator[None]:
    """``timings[key]``: the seconds the block took (not set when it raises)."""
    t0 = time.perf_counter()
    yield
    timings[key] = time.perf_counter() - t0


def _tile_database(e: np.ndarray, dtype: str) -> Any:
    """The filter's :class:`wag.tiles.similarity.TileEmbeddings` of ``e``, stored as ``dtype``."""
    from wag.tiles.similarity import TileEmbeddings

    with warnings.catch_warnings():  # one shared from Ray's object store is read-only: no copy
        warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
        return TileEmbeddings(e, dtype=dtype)


def _sources(
    conf: dict[str, Any], world: WorldLike, route: Any, model: Any, ckpt_meta: dict[str, Any]
) -> dict[str, Any]:
    """The provenance's ``world``, ``route`` and ``checkpoint``: what the run's inputs are."""
    from wag.nn.embed import model_identity

    return {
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
    }


def _database_facts(
    conf: dict[str, Any], world: WorldLike, model: Any, grid: Any, e: np.ndarray, tiles: Any
) -> dict[str, Any]:
    """The provenance's ``tile_embeddings``: the database's size, storage and cells."""
    return {
        "n_tiles": int(e.shape[0]),
        "dim": int(e.shape[1]),
        "storage_dtype": conf["embedding"]["storage_dtype"],
        "tile_px": int(model.config.aerial_px),
        **(
            {"panorama_hw": [int(v) for v in model.config.pano_hw]}
            if getattr(model.config, "headings", None) is None
            else {"ground_hw": list(model.config.ground_hw), "heading_bins": model.config.headings}
        ),
        "world_tile_m": float(world.grid.tile_m),
        "cell_m": float(grid.tile_m),
        "bytes": int(tiles.nbytes),
    }
