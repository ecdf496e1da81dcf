"""The tile embeddings of ``wag embed WORLD CKPT --ray`` on Ray Data (:class:`RayTileEmbedder`,
made per world and network by :func:`tile_runners`).

The tile indices are a Ray dataset, one block per cache chunk of :data:`wag.nn.embed.CHUNK_TILES`
tiles. On a cluster with GPUs, Ray Data tasks on the CPUs render or load each chunk
(``map_batches``, :func:`_render_chunk`) and an actor pool embeds it, one network per actor and
GPU; on a CPU-only cluster each actor renders and embeds its own chunks. Both embed a chunk in
the local path's batches (:func:`wag.nn.embed.embed_yielded`). The driver saves each chunk
atomically into the cache as it arrives, and :func:`wag.nn.embed.embed_tiles` assembles the same
final file, with the same sha256, as a local run. A killed job keeps the chunks already saved;
the next one embeds only the rest.

Every worker rebuilds the world from its spec (:func:`world_spec_of`) and loads the network by
name, and checks both against the driver's identity (:class:`EmbedJob`): a node with another
wag or other checkpoints fails its task with an error that says so. The data root must be on
storage every node mounts at the same path (:mod:`wag.distributed.cluster`).
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wag.distributed.cluster import CONNECT_TIMEOUT_S, cluster_size, connect
from wag.errors import UserError

#: A worker process's worlds by spec (the render tasks of stage one reuse them).
_WORLDS: dict[str, Any] = {}


def _world(spec: dict, expect: dict) -> Any:
    """The world of ``spec`` in this worker process, built once and checked against the
    driver's checksum (``expect``)."""
    from wag.nn.data import load_world_from_spec, world_identity

    key = json.dumps(spec, sort_keys=True, default=str)
    if key not in _WORLDS:
        os.environ.update(expect.get("env", {}))
        world = load_world_from_spec(spec)
        _same(world_identity(world), expect, ("world_version", "world_config_sha256"), spec)
        _WORLDS.clear()  # one world at a time: its chunk caches hold memory
        _WORLDS[key] = world
    return _WORLDS[key]


def _same(found: dict, expect: dict, keys: Sequence[str], what: Any) -> None:
    """A :class:`UserError` unless this node's identity ``found`` is the driver's ``expect`` at
    each of ``keys`` (``what``: the world's spec or the checkpoint, for the message)."""
    for k in keys:
        if found.get(k) != expect.get(k):
            raise UserError(
                f"node {socket.gethostname()}: {k} is {found.get(k)!r} here but "
                f"{expect.get(k)!r} on the driver ({what}); install the same wag and "
                "checkpoints on every node"
            )


@dataclass(frozen=True)
class EmbedJob:
    """What every worker of one tile-embedding job needs: the world's spec (rebuilt there,
    :func:`wag.nn.data.load_world_from_spec`), the network's name or path (loaded there), the
    driver's identity of both (``world_version``, ``world_config_sha256``, ``weights_sha256``,
    checked there) with ``env`` to set, and the image size and batch of the local path."""

    world_spec: dict
    checkpoint: str
    expect: dict
    size_px: int
    batch: int = 256


def _render_chunk(rows: dict[str, np.ndarray], job: EmbedJob) -> dict[str, np.ndarray]:
    """Stage one of the two-stage pipeline (a Ray Data task on a CPU): one chunk's tile images,
    in the batches the world yields them (``group``), which the actor then embeds as they are
    (:func:`wag.nn.embed.embed_yielded`)."""
    world = _world(job.world_spec, job.expect)
    tiles, images, groups = [], [], []
    chunk = np.asarray(rows["tile"], dtype=np.int64)
    batches = world.iter_tiles(size_px=job.size_px, indices=chunk, batch=job.batch)
    for g, (flat, img) in enumerate(batches):
        tiles.append(np.asarray(flat, dtype=np.int64))
        images.append(np.asarray(img))
        groups.append(np.full(len(flat), g, dtype=np.int32))
    return {
        "tile": np.concatenate(tiles),
        "image": np.concatenate(images),
        "group": np.concatenate(groups),
        "order": chunk,  # the chunk's own order, for the reply
    }


class _TileEmbedder:
    """One Ray Data actor with one network (on the actor's GPU if it has one). A batch is one
    cache chunk: its tile indices (``rendered=False``: the actor renders them too) or its
    images from :func:`_render_chunk`. Either way the local path's own function embeds them, in
    the world's batches; the reply is the chunk's embeddings in the chunk's order."""

    def __init__(self, job: EmbedJob, rendered: bool = False):
        from wag.nn.checkpoint import load_checkpoint
        from wag.nn.embed import model_identity

        os.environ.update(job.expect.get("env", {}))
        self.job, self.rendered = job, bool(rendered)
        device = "cuda" if _has_cuda() else "cpu"
        self.model, _ = load_checkpoint(job.checkpoint, device=device)
        _same(model_identity(self.model), job.expect, ("weights_sha256",), job.checkpoint)

    def __call__(self, rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        from wag.nn.embed import embed_yielded

        job = self.job
        if not self.rendered:
            order = np.asarray(rows["tile"], dtype=np.int64)
            world = _world(job.world_spec, job.expect)
            batches = world.iter_tiles(size_px=job.size_px, indices=order, batch=job.batch)
        else:
            order = np.asarray(rows["order"], dtype=np.int64)
            tiles, groups, images = rows["tile"], rows["group"], rows["image"]
            sel = [np.flatnonzero(groups == g) for g in np.unique(groups)]  # in the world's order
            batches = ((tiles[k], images[k]) for k in sel)
        e = embed_yielded(self.model, order, batches, job.batch, _NoBar())
        return {"tile": order, "embedding": e}


class _NoBar:
    """The progress bar of an actor: none (the driver draws the job's bar)."""

    def update(self, n: int) -> None:
        pass


def _has_cuda() -> bool:
    """Whether this process sees a CUDA GPU (torch imported only here, on the actor)."""
    import torch

    return bool(torch.cuda.is_available())


class RayTileEmbedder:
    """A :data:`wag.nn.embed.ChunkRunner` on Ray Data: ``embed_tiles(..., runner=this)``.

    Args:
        job: what the workers build and check (:class:`EmbedJob`).
        workers: actors in the pool (default: one per GPU, else one per CPU of the cluster).
        stages: ``1``: each actor renders and embeds its chunk (a CPU cluster: no images
            through the object store, and no render task waiting for a CPU the actors hold);
            ``2``: rendering or loading in Ray Data tasks on the CPUs, the network in actors on
            the GPUs (``num_cpus=0``), so the GPUs never render; ``"auto"``: 2 when the
            cluster has GPUs. Both embed each chunk in the local path's batches.
        address, num_cpus, timeout_s: the cluster (:func:`wag.distributed.cluster.connect`),
            joined only when a chunk is missing.
    """

    def __init__(
        self,
        job: EmbedJob,
        workers: int | None = None,
        stages: int | str = "auto",
        address: str | None = None,
        num_cpus: int | None = None,
        timeout_s: float = CONNECT_TIMEOUT_S,
    ) -> None:
        if stages not in (1, 2, "auto"):
            raise ValueError(f"stages must be 1, 2 or 'auto'; got {stages!r}")
        self.job, self.workers, self.stages = job, workers, stages
        self.address, self.num_cpus, self.timeout_s = address, num_cpus, timeout_s
        self.stats: dict[str, Any] = {}

    def __call__(self, todo: list[tuple[int, np.ndarray]], save: Callable, bar: Any) -> None:
        if not todo:  # nothing to embed: no cluster needed
            return
        ray = connect(self.address, self.num_cpus, self.timeout_s)
        from wag.nn.embed import CHUNK_TILES

        cpus, gpus = cluster_size(ray)
        n = self.workers or (gpus or max(1, cpus))
        n = max(1, min(int(n), len(todo)))
        stages = (2 if gpus else 1) if self.stages == "auto" else int(self.stages)
        first = {int(sub[0]): (c, len(sub)) for c, sub in todo}
        # the tile indices are the dataset: one block per chunk, so a batch is a whole chunk and
        # its images are embedded in the local path's batches
        ds = ray.data.from_numpy([sub for _, sub in todo]).rename_columns({"data": "tile"})
        if stages == 2:  # render (or load) on the CPUs, embed on the GPUs
            ds = ds.map_batches(
                _render_chunk, fn_kwargs={"job": self.job}, batch_size=CHUNK_TILES, num_cpus=1
            )
        ds = ds.map_batches(
            _TileEmbedder,
            fn_constructor_kwargs={"job": self.job, "rendered": stages == 2},
            batch_size=CHUNK_TILES,
            compute=ray.data.ActorPoolStrategy(size=n),
            num_cpus=0 if stages == 2 else 1,
            num_gpus=1 if gpus else 0,
        )
        t0 = time.perf_counter()
        done = 0
        for out in ds.iter_batches(batch_size=None, batch_format="numpy"):
            tiles, e = np.asarray(out["tile"]), np.asarray(out["embedding"], dtype=np.float32)
            start = int(tiles[0])
            if start not in first or first[start][1] != len(tiles):
                raise RuntimeError(
                    f"Ray Data returned a batch of {len(tiles)} tiles from tile {start}, not a "
                    "whole chunk; rerun (the chunks saved so far are kept)"
                )
            c, _ = first[start]
            save(c, e)
            bar.update(len(tiles))
            done += len(tiles)
        self.stats = {
            "workers": n,
            "stages": stages,
            "tiles": done,
            "seconds": time.perf_counter() - t0,
        }


def world_spec_of(world: Any) -> dict:
    """The spec that rebuilds ``world`` on a worker: its ``load_spec`` (what
    :func:`wag.world.load_world` opened), else, for a world built another way, a synthetic
    preset's name, seed and difficulty. The actors check the rebuilt world's checksum against
    the driver's."""
    if isinstance(getattr(world, "load_spec", None), dict):
        return dict(world.load_spec)
    return {
        "name": getattr(world, "preset", None),
        "seed": int(getattr(world, "seed", 0) or 0),
        "difficulty": getattr(world, "difficulty", None),
        "overrides": None,
    }


def tile_runners(
    address: str | None = None,
    num_cpus: int | None = None,
    workers: int | None = None,
    batch: int = 256,
    stages: int | str = "auto",
    timeout_s: float = CONNECT_TIMEOUT_S,
) -> Callable[[Any, str, Any], RayTileEmbedder]:
    """``(world, checkpoint name or path, model) -> RayTileEmbedder``, the ``runner`` of
    :func:`wag.tiles.cache.tile_embeddings` and :func:`wag.experiments.inputs.prewarm` (and of
    :func:`wag.nn.embed.embed_tiles`, called with the world, the name and the network): each
    world's tiles embedded on the Ray cluster (joined only when a chunk is missing)."""
    from wag.nn.data import world_identity
    from wag.nn.embed import model_identity

    def runner(world: Any, name: str, model: Any) -> RayTileEmbedder:
        env = {"WAG_DATA": os.environ["WAG_DATA"]} if "WAG_DATA" in os.environ else {}
        expect = {**world_identity(world), **model_identity(model), "env": env}
        job = EmbedJob(world_spec_of(world), str(name), expect, model.config.aerial_px, batch)
        return RayTileEmbedder(job, workers, stages, address, num_cpus, timeout_s)

    return runner
