"""Scale out on Ray: the tile database with Ray Data (here), experiment sweeps with Ray tasks
(:mod:`wag.distributed.sweep`).

Two jobs outgrow one machine, and both are embarrassingly parallel:

* **Embedding a tile database** (``wag embed WORLD CKPT --ray``, :class:`RayTileEmbedder`). The
  tile indices are a Ray dataset, one block per cache chunk of :data:`wag.nn.embed.CHUNK_TILES`
  tiles. On a cluster with GPUs, Ray Data tasks on the CPUs render or load each chunk
  (``map_batches``) and an actor pool embeds it, one network per actor and GPU; on a CPU-only
  cluster each actor renders and embeds its own chunks. Both embed a chunk in the local path's
  batches (:func:`wag.nn.embed._embed_range`). The driver saves each chunk atomically into the
  cache as it arrives, and :func:`wag.nn.embed.embed_tiles` assembles the same final file, with
  the same sha256, as a local run. A killed job keeps the chunks already saved; the next one
  embeds only the rest.
* **Sweeps** (``wag run ... --ray``, :class:`wag.distributed.sweep.RaySweep`): one Ray task per
  run, the local runner's files; each tile database shared through the object store.

Both need the data root (``$WAG_DATA``) and the outputs on storage every node mounts at the same
path (an NFS or cluster file system): the workers read the caches and write the runs there. A
node that lacks them fails its task with an error naming the path and the fix
(:func:`check_shared`); a run whose summary the driver cannot see afterwards says the same.

Ray is an optional extra: ``pip install -e '.[distributed]'`` (``make test`` installs it).
"""

from __future__ import annotations

import _thread
import argparse
import contextlib
import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wag.errors import UserError

INSTALL_HINT = "pip install -e '.[distributed]'"


def require_ray() -> Any:
    """The ``ray`` module, or a :class:`UserError` that says how to install it."""
    try:
        import ray
        import ray.data  # noqa: F401  (the [data] extra)
    except ImportError:
        raise UserError(
            f"--ray needs Ray, an optional extra: {INSTALL_HINT} (or pip install 'ray[data]')"
        ) from None
    return ray


#: Seconds ``--ray`` waits for a cluster at ``--address`` to answer (``--ray-timeout``); Ray's own
#: retries would go on for about ten minutes without a word.
CONNECT_TIMEOUT_S = 60.0
#: What a gRPC server (Ray's GCS, a Ray Client server) answers the HTTP/2 client preface with: a
#: SETTINGS frame (type 4).
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``host:port`` or ``ray://host:port`` address; ``None`` for the
    forms Ray resolves itself (``auto``, ``local``)."""
    rest = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]") or "127.0.0.1", int(port)


def _answers(host: str, port: int, timeout_s: float) -> str | None:
    """Why ``host:port`` is not a gRPC server that answers within ``timeout_s``; ``None`` if it
    answers the HTTP/2 preface with its SETTINGS frame."""
    deadline = time.monotonic() + timeout_s
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.sendall(_H2_PREFACE)
            head = b""
            while len(head) < 9:
                sock.settimeout(max(0.01, deadline - time.monotonic()))
                chunk = sock.recv(9 - len(head))
                if not chunk:
                    return "it closed the connection"
                head += chunk
    except TimeoutError:
        return f"no answer within {timeout_s:g} s"
    except OSError as exc:
        return exc.strerror or str(exc)
    return None if head[3] == 4 else "it does not speak gRPC"


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """A :class:`UserError` unless a Ray cluster answers at ``address`` within ``timeout_s``
    seconds (``auto`` and ``local`` are left to Ray). A loopback address that is refused is
    tried at this node's own address too, as Ray does."""
    hp = _host_port(address)
    if hp is None:
        return
    why = _answers(*hp, timeout_s)
    if why is not None and hp[0] in ("127.0.0.1", "localhost", "::1"):
        import ray.util

        if _answers(ray.util.get_node_ip_address(), hp[1], timeout_s) is None:
            return
    if why is not None:
        raise UserError(
            f"--address {address}: no Ray cluster answers there ({why}); start one with "
            "`ray start --head` and pass the address it prints (host:6379), or wait longer "
            "with --ray-timeout SECONDS"
        )


def connect(
    address: str | None = None,
    num_cpus: int | None = None,
    timeout_s: float = CONNECT_TIMEOUT_S,
) -> Any:
    """Connect to the Ray cluster at ``address`` (``host:port`` of ``ray start --head``, or
    ``auto``), or start a local one with ``num_cpus`` CPUs (default: all) when ``address`` is
    ``None`` and ``$RAY_ADDRESS`` is unset. Already connected: the same session is used.

    A cluster that does not answer within ``timeout_s`` seconds is a :class:`UserError`: the
    address is probed first (:func:`check_reachable`), then ``ray.init`` itself gets the rest
    of the time (checked in the main thread only, where it can be interrupted)."""
    ray = require_ray()
    if ray.is_initialized():
        return ray
    kwargs: dict[str, Any] = dict(
        include_dashboard=False, logging_level="ERROR", configure_logging=True
    )
    target = address or os.environ.get("RAY_ADDRESS")
    if not target:
        kwargs["num_cpus"] = num_cpus
    else:
        check_reachable(target, timeout_s)
    try:
        with _deadline(timeout_s if target else None) as late:
            ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
        where = target or "a new local instance"
        if late():
            with contextlib.suppress(Exception):
                ray.shutdown()  # whatever the interrupted ray.init left
        why = f"no answer within {timeout_s:g} s" if late() else " ".join(str(exc).split())[:300]
        raise UserError(
            f"--address {where}: could not connect to Ray ({why}); start a cluster with "
            "`ray start --head` and pass the address it prints (host:6379)"
        ) from None
    ctx = ray.data.DataContext.get_current()
    ctx.enable_progress_bars = False  # wag draws its own bar
    ctx.print_on_execution_start = False
    for name in ("ray.data", "ray.data._internal"):  # "execution finished", "bars disabled"
        logging.getLogger(name).setLevel(logging.ERROR)
    return ray


@contextlib.contextmanager
def _deadline(timeout_s: float | None) -> Iterator[Callable[[], bool]]:
    """Within the block, the main thread is interrupted after ``timeout_s`` seconds and the
    block's ``KeyboardInterrupt`` becomes ``TimeoutError`` (a real Ctrl-C stays one); yields
    whether the time ran out. ``None``, or another thread than the main one: no deadline.

    The interruption is a simulated SIGINT, which does nothing where SIGINT is ignored (a job
    started in the background by a shell without job control, ``nohup``): the block installs
    Python's own handler meanwhile, and puts the old one back after."""
    fired = threading.Event()
    timer = None
    restore = None  # the SIGINT disposition to put back, if the block replaced it
    if timeout_s is not None and threading.current_thread() is threading.main_thread():
        if signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, signal.SIG_DFL):
            restore = signal.signal(signal.SIGINT, signal.default_int_handler)

        def fire() -> None:
            fired.set()
            _thread.interrupt_main()

        timer = threading.Timer(timeout_s, fire)
        timer.daemon = True
        timer.start()
    try:
        yield fired.is_set
    except KeyboardInterrupt:
        if not fired.is_set():
            raise
        raise TimeoutError(f"no answer within {timeout_s:g} s") from None
    finally:
        if timer is not None:
            timer.cancel()
        if restore is not None:
            signal.signal(signal.SIGINT, restore)


def cluster_size(ray: Any) -> tuple[int, int]:
    """``(CPUs, GPUs)`` of the connected cluster."""
    res = ray.cluster_resources()
    return int(res.get("CPU", 0)), int(res.get("GPU", 0))


def check_shared(path: str | Path, what: str, write: bool = False) -> Path:
    """``path`` as it is on this node, or a :class:`UserError` saying that ``what`` must be on
    storage that every node of the cluster mounts at the same path."""
    p = Path(path)
    ok = p.is_dir() and (not write or os.access(p, os.W_OK))
    if not ok:
        state = "is not writable" if p.is_dir() else "does not exist"
        raise UserError(
            f"{what} {p} {state} on node {socket.gethostname()}: with --ray the data root "
            "($WAG_DATA) and --runs-dir must be on storage every node mounts at the same path "
            "(e.g. an NFS share); mount it there, or set them to such a path"
        )
    return p


def add_ray_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--ray``, ``--address`` and ``--ray-cpus`` (:mod:`wag.distributed.cluster`)."""
    p.add_argument(
        "--ray",
        action="store_true",
        help=f"{what} (the optional extra: pip install -e '.[distributed]'); the data root and "
        "the outputs must be on storage every node mounts at the same path",
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --ray: the cluster's address (host:6379 from `ray start --head`, or auto); "
        "default $RAY_ADDRESS, else a new local instance",
    )
    p.add_argument(
        "--ray-cpus",
        type=int,
        default=None,
        metavar="N",
        help="with --ray and no --address: CPUs of the local instance (default all)",
    )
    p.add_argument(
        "--ray-timeout",
        type=float,
        default=CONNECT_TIMEOUT_S,
        metavar="SECONDS",
        help=f"with --ray: how long the cluster at --address has to answer (default "
        f"{CONNECT_TIMEOUT_S:g})",
    )


def ray_settings(args: argparse.Namespace) -> dict | None:
    """The ``ray=`` argument of :func:`wag.experiments.runner.run_many` from the options, with
    Ray imported (a clear error if the extra is missing)."""
    if not args.ray:
        if args.address is not None or args.ray_cpus is not None:
            raise UserError("--address and --ray-cpus go with --ray")
        if args.ray_timeout != CONNECT_TIMEOUT_S:
            raise UserError("--ray-timeout goes with --ray")
        return None
    if args.ray_cpus is not None and (args.ray_cpus < 1 or args.address is not None):
        raise UserError(
            f"--ray-cpus {args.ray_cpus}: a positive number, for a local instance (no --address)"
        )
    timeout_s = args.ray_timeout
    if not (0 < timeout_s < float("inf")):
        raise UserError(f"--ray-timeout {timeout_s:g}: give a number of seconds > 0, e.g. 60")
    require_ray()
    target = args.address or os.environ.get("RAY_ADDRESS")
    if target:
        check_reachable(target, timeout_s)  # before any work
    return {"address": args.address, "num_cpus": args.ray_cpus, "timeout_s": timeout_s}


# ---------------------------------------------------------------------------------------------
# 1. The tile database on Ray Data
# ---------------------------------------------------------------------------------------------


#: A worker process's worlds by spec (the render tasks of stage one reuse them).
_WORLDS: dict[str, Any] = {}


def _world(spec: dict, expect: dict) -> Any:
    """The world of ``spec`` in this worker process, built once and checked against the
    driver's checksum (``expect``)."""
    import json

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
    def update(self, n: int) -> None:
        pass


def _has_cuda() -> bool:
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
        address, num_cpus, timeout_s: the cluster (:func:`connect`), joined only when a chunk
            is missing.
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
    :func:`wag.experiments.inputs.tile_embeddings` and ``prewarm`` (and of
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
