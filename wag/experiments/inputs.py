"""Inputs of an experiment run on the synthetic world and the shipped checkpoints, cached on disk.

* tile database: :func:`tile_database` (:func:`wag.nn.embed.embed_tiles` per block, cached per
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
import hashlib
import json
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wag.data.manifest import data_root
from wag.experiments.loop import RunInputs
from wag.io import (
    CacheError,
    checked_path,
    load_npy_bytes,
    load_npz_bytes,
    read_checked,
    save_npy_checked,
    sha256_file,
    write_json,
    write_json_checked,
)

if TYPE_CHECKING:  # for annotations only: this module needs no world code to import
    from wag.world.protocol import WorldLike

#: Route panoramas rendered (and embedded) per cache chunk.
CHUNK = 25
#: Validation pairs per kind (positive, semi-positive) for the measurement-model fit.
FIT_PAIRS_PER_KIND = 300
#: World whose validation split the measurement models are fitted on.
FIT_WORLD = "chicago"
#: Fits of the shipped checkpoints: ``{checkpoint sha256: fit}``.
SHIPPED_FITS = Path(__file__).with_name("measurement_fits.json")


def cache_root() -> Path:
    """``<data root>/cache/experiments``."""
    return data_root() / "cache" / "experiments"


def _safe(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in str(s))


@functools.lru_cache(maxsize=4)
def world_for(preset: str, seed: int = 0) -> WorldLike:
    """The synthetic world (memoised per process: plans are lazy, chunks are LRU-cached)."""
    from wag.world import load_world

    return load_world(preset, seed=int(seed))


@functools.lru_cache(maxsize=4)
def checkpoint_for(name: str) -> tuple[Any, dict[str, Any]]:
    """``(model, meta)`` of a shipped checkpoint (or a path), on the CPU, in eval mode."""
    from wag.nn import load_checkpoint

    return load_checkpoint(name, device="cpu")


def checkpoint_sha256(name: str) -> str:
    """sha256 of the checkpoint file (cheap to repeat: :func:`wag.io.sha256_file` memoises it on
    path, size, mtime and inode)."""
    from wag.nn.shipped import resolve_checkpoint_path

    return sha256_file(resolve_checkpoint_path(name))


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


# ---------------------------------------------------------------------------------------------
# Route panoramas and their embeddings
# ---------------------------------------------------------------------------------------------


def world_key(world: WorldLike) -> str:
    """``<preset>-seed<k>-<version>-<config hash>``: names a world's caches (the generator version
    alone is shared by every preset and seed)."""
    conf = json.dumps(getattr(world, "config", {}), sort_keys=True, default=str).encode()
    return _safe(
        f"{world.preset}-seed{world.seed}-{world.version}-{hashlib.sha256(conf).hexdigest()[:12]}"
    )


def _route_dir(world: WorldLike, route: Any, size: tuple[int, int], capture: int | None) -> Path:
    cap = "default" if capture is None else str(int(capture))
    return (
        cache_root() / world_key(world) / f"route-{_safe(route.name)}-{size[0]}x{size[1]}-cap{cap}"
    )


def map_image(
    world: WorldLike, size_px: int | None = None, render: bool = True
) -> np.ndarray | None:
    """``(H, W, 3)`` uint8 north-up map of the world, longest side about ``size_px`` (default
    :data:`MAP_PX`), cached as PNG under ``<cache root>/<world key>/map-<size_px>.png`` (the one
    map cache: runs and figures read it). At :data:`MAP_PX` it is assembled from the downsampled
    tiles that :func:`tile_database` kept while rendering (the same local mean of the same pixels
    as ``world.render_map``, which would render the whole city again: minutes for Chicago), else
    rendered with ``world.render_map``; ``render=False`` returns ``None`` instead of rendering."""
    from PIL import Image

    size_px = MAP_PX if size_px is None else int(size_px)
    path = cache_root() / world_key(world) / f"map-{size_px}.png"
    cached = read_checked(path, _load_png, "map cache")
    if cached is not None:
        return cached
    image = _map_from_strips(world) if size_px == MAP_PX else None
    if image is None:
        if not render:
            return None
        image = np.ascontiguousarray(world.render_map(size_px), dtype=np.uint8)
    with checked_path(path) as tmp:
        Image.fromarray(image).save(tmp, format="PNG")
    return image


def _load_png(data: bytes) -> np.ndarray:
    """``(H, W, 3)`` uint8 pixels of a PNG file's bytes."""
    import io

    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGB"))


def _map_from_strips(world: Any) -> np.ndarray | None:
    """The :data:`MAP_PX` map from the tile database's kept strips, ``None`` unless complete."""
    grid = world.grid
    p = MAP_PX // max(grid.rows, grid.cols)
    blocks = sorted((cache_root() / world_key(world) / f"map-strips-{p}px").glob("block*.npz"))
    if not blocks:
        return None
    canvas = np.zeros((grid.rows * p, grid.cols * p, 3), np.uint8)
    seen = np.zeros(grid.n_tiles, bool)
    for b in blocks:
        z = read_checked(b, load_npz_bytes, "map strip cache")
        if z is None:  # not verified: the map is rendered instead
            return None
        flat, small = z["flat"], z["small"]
        seen[flat] = True
        for k, t in enumerate(flat):
            i, j = divmod(int(t), grid.cols)
            canvas[i * p : (i + 1) * p, j * p : (j + 1) * p] = small[k]
    return canvas if seen.all() else None


def route_panoramas(
    world: WorldLike,
    route: Any,
    size: tuple[int, int],
    capture: int | None,
    n: int,
    progress: bool = True,
) -> np.ndarray:
    """``(n, H, W, 3)`` uint8 panoramas at the first ``n`` route points, rendered once and
    cached."""
    folder = _route_dir(world, route, size, capture)
    xy = np.asarray(route.xy, dtype=np.float64)[:n]
    key = hashlib.sha256(
        np.ascontiguousarray(np.asarray(route.xy, dtype=np.float64)).tobytes()
    ).hexdigest()
    meta_path = folder / "route.json"
    if meta_path.exists():
        try:
            found = json.loads(meta_path.read_text())
        except (OSError, ValueError) as exc:
            raise CacheError(
                f"route panorama cache {folder}: its route.json is unreadable ({exc}); delete "
                f"{folder} and rerun"
            ) from None
        if not isinstance(found, dict) or found.get("xy_sha256") != key:
            raise CacheError(
                f"route panorama cache {folder} was rendered for other route points; "
                "delete it and rerun"
            )
    else:
        write_json(
            meta_path,
            {
                "route": route.name,
                "world_version": str(world.version),
                "size": list(size),
                "capture": capture,
                "xy_sha256": key,
                "n_points": len(route.xy),
            },
        )
    kw = {} if capture is None else {"capture": int(capture)}
    parts = []
    bar = None
    for c, start in enumerate(range(0, n, CHUNK)):
        stop_full = min(start + CHUNK, len(route.xy))
        path = folder / f"pano{c:05d}.npy"
        part = read_checked(path, load_npy_bytes, "route panorama cache")
        if part is None:
            if bar is None and progress:
                from tqdm.auto import tqdm

                bar = tqdm(total=n, initial=start, desc=f"render route {route.name}", unit="pano")
            full_xy = np.asarray(route.xy, dtype=np.float64)[start:stop_full]
            part = np.stack([world.render_panorama(p, size=tuple(size), **kw) for p in full_xy])
            save_npy_checked(path, part)
            if bar is not None:
                bar.update(min(n, stop_full) - start)
        parts.append(part)
    if bar is not None:
        bar.close()
    return np.concatenate(parts)[: len(xy)]


def route_queries(model: Any, weights_key: str, panos: np.ndarray, folder: Path) -> np.ndarray:
    """``(n, D)`` float32 ground-branch embeddings of ``panos``, cached per chunk and network
    (each chunk checked against its recorded sha256, and recomputed when it fails)."""
    from wag.nn.embed import embed_panoramas

    out = []
    for c, start in enumerate(range(0, len(panos), CHUNK)):
        part = panos[start : start + CHUNK]
        path = folder / f"query{c:05d}-{weights_key}.npy"
        e = read_checked(path, load_npy_bytes, "route query cache")
        if e is None or len(e) < len(part):  # a chunk cached for a shorter prefix is recomputed
            e = embed_panoramas(model, part).astype(np.float32)
            if len(part) == CHUNK or start + len(part) == len(panos):
                save_npy_checked(path, e)
        out.append(e[: len(part)])
    return np.concatenate(out)


@dataclass(frozen=True)
class RouteEmbeddings:
    """A route's query panoramas and their embeddings, from :func:`route_embeddings`.

    Attributes:
        embeddings: ``(n, D)`` float32 L2-normalised ground-branch embeddings.
        panoramas: ``(n, H, W, 3)`` uint8 panoramas at the first ``n`` route points.
        folder: the cache folder of both.
        seconds: ``{"route_panoramas": s, "route_queries": s}`` wall time of each part.
    """

    embeddings: np.ndarray
    panoramas: np.ndarray
    folder: Path
    seconds: dict[str, float]


def route_embeddings(
    world: Any,
    route: Any,
    model: Any,
    n: int,
    capture: int | None = None,
    progress: bool = True,
) -> RouteEmbeddings:
    """The panoramas of the first ``n`` points of ``route`` at the network's input size and their
    embeddings, rendered and embedded once, through the cache that experiment runs use."""
    from wag.nn.embed import model_identity

    size = tuple(int(v) for v in model.config.pano_hw)
    t0 = time.perf_counter()
    panos = route_panoramas(world, route, size, capture, n, progress)
    t1 = time.perf_counter()
    folder = _route_dir(world, route, size, capture)
    weights_key = model_identity(model)["weights_sha256"][:16]
    emb = route_queries(model, weights_key, panos, folder)
    seconds = {"route_panoramas": t1 - t0, "route_queries": time.perf_counter() - t1}
    return RouteEmbeddings(emb, panos, folder, seconds)


# ---------------------------------------------------------------------------------------------
# Tile database: rendered once for every network that needs it
# ---------------------------------------------------------------------------------------------

#: Worker processes rendering the synthetic world's chunk orthophotos for the tile database
#: (the network embeds in the main process meanwhile; the pixels do not depend on it).
TILE_WORKERS = 2
#: Tiles per block of the tile database (16 grid rows of Chicago: one row of world chunks).
TILE_BLOCK = 4096
#: Longest side of the world map logged to Rerun, pixels.
MAP_PX = 2048
#: ``(H, W)`` of the larger render of each query's view logged to Rerun for people, pixels.
VIEW_HW = (128, 512)


class _ReplayWorld:
    """A world whose ``iter_tiles`` replays the last request's images, so that several networks
    embed each block of tiles from one rendering (one block in memory: 4096 tiles, 50 MB at
    64 px)."""

    def __init__(self, world: WorldLike, on_render: Any = None) -> None:
        self._world = world
        self.grid, self.version = world.grid, world.version
        self._key: tuple | None = None
        self._batches: list[tuple[np.ndarray, np.ndarray]] = []
        self._on_render = on_render  # called with (flat, images) of every freshly rendered batch
        self.workers = TILE_WORKERS

    def __getattr__(self, name: str) -> Any:  # preset, seed, config, ...: those of the world
        return getattr(self._world, name)

    def iter_tiles(self, size_px: int = 64, indices: Any = None, batch: int = 256, **kw: Any):
        idx = np.asarray(indices, dtype=np.int64)
        key = (
            int(size_px),
            int(batch),
            hashlib.sha256(idx.tobytes()).hexdigest(),
            tuple(sorted(kw.items())),
        )
        if key != self._key:
            self._key, self._batches = key, []
            if self.workers > 1 and hasattr(self._world, "chunk_ortho"):  # the synthetic world
                kw = {**kw, "workers": self.workers}  # same pixels, chunks rendered in parallel
            for flat, images in self._world.iter_tiles(
                size_px=size_px, indices=idx, batch=batch, **kw
            ):
                self._batches.append((flat, images))
                if self._on_render is not None:
                    self._on_render(flat, images)
                yield flat, images
            return
        yield from self._batches


def tile_database_folder(world: WorldLike, model: Any, tile_px: int) -> Path:
    """Where :func:`tile_database` caches ``model``'s embeddings of ``world`` (its blocks under
    it): ``<data root>/cache/embeddings/<world key>/<weights sha>-<px>px``."""
    from wag.nn.embed import default_cache_dir

    base = default_cache_dir(world, model, tile_px)
    return base.parent.parent / world_key(world) / base.name


def tile_database(
    world: WorldLike,
    models: dict[str, Any],
    tile_px: int,
    progress: bool = True,
    runner: Callable[[WorldLike, str, Any], Any] | None = None,
) -> dict[str, np.ndarray]:
    """``{name: (n_tiles, D) float32}`` tile embeddings of ``world`` for each network, rendered
    block by block (:data:`TILE_BLOCK` tiles) once for all of them and embedded with
    :func:`wag.nn.embed.embed_tiles` into one verified cache folder per (network, block) under
    ``<data root>/cache/embeddings/<world key>/<weights sha>-<px>px/block<k>`` (resumable).

    ``runner``: ``(world, name, model) -> ChunkRunner`` that embeds the missing chunks elsewhere
    (:func:`wag.distributed.tile_runners`, on Ray); the same files."""
    from wag.nn.embed import embed_tiles

    grid = world.grid
    n = grid.n_tiles
    mosaic_px = MAP_PX // max(grid.rows, grid.cols)
    strips: dict[str, list] = {"flat": [], "small": []}
    make_strips = mosaic_px >= 1 and tile_px % mosaic_px == 0 and tile_px // mosaic_px > 1

    def on_render(flat: np.ndarray, images: np.ndarray) -> None:  # the map as a by-product
        if make_strips:
            f = tile_px // mosaic_px
            small = images.reshape(len(images), mosaic_px, f, mosaic_px, f, 3).mean(axis=(2, 4))
            strips["flat"].append(np.asarray(flat, dtype=np.int64))
            strips["small"].append(np.clip(small + 0.5, 0, 255).astype(np.uint8))

    replay = _ReplayWorld(world, on_render)
    strip_dir = cache_root() / world_key(world) / f"map-strips-{mosaic_px}px"
    folders = {}
    for name, model in models.items():
        folders[name] = tile_database_folder(world, model, tile_px)
    parts: dict[str, list[np.ndarray]] = {name: [] for name in models}
    blocks = [
        np.arange(start, min(n, start + TILE_BLOCK), dtype=np.int64)
        for start in range(0, n, TILE_BLOCK)
    ]
    cached = sum(  # one bar over every (tile, network) pair; its ETA counts the ones still to do
        len(idx)
        for b, idx in enumerate(blocks)
        for name in models
        if (folders[name] / f"block{b:03d}" / "embeddings.npy").exists()
    )
    bar = None
    if progress and cached < n * len(models):
        from tqdm.auto import tqdm

        bar = tqdm(
            total=n * len(models),
            initial=cached,
            desc=f"tile database: {n:,} tiles x {len(models)} network(s) ({', '.join(models)})",
            unit="tile",
        )
    for b, idx in enumerate(blocks):
        for name, model in models.items():
            folder = folders[name] / f"block{b:03d}"
            e, _ = embed_tiles(
                replay,
                model,
                size_px=tile_px,
                cache_dir=folder,
                progress=False,
                indices=idx,
                bar=bar,
                runner=None if runner is None else runner(world, name, model),
            )
            parts[name].append(e)
        if strips["flat"]:
            flat, small = np.concatenate(strips["flat"]), np.concatenate(strips["small"])
            with checked_path(strip_dir / f"block{b:03d}.npz", suffix=".npz") as tmp:
                np.savez(tmp, flat=flat, small=small)
            strips["flat"], strips["small"] = [], []
    if bar is not None:
        bar.close()
    return {name: np.concatenate(p) for name, p in parts.items()}


# ---------------------------------------------------------------------------------------------
# Measurement model
# ---------------------------------------------------------------------------------------------


def shipped_fits() -> dict[str, dict[str, Any]]:
    """``{checkpoint sha256: fit}`` from :data:`SHIPPED_FITS` (empty if absent)."""
    return json.loads(SHIPPED_FITS.read_text()) if SHIPPED_FITS.exists() else {}


def fit_worlds(checkpoint: str) -> list[tuple[str, int]]:
    """``[(preset, seed), ...]``: the worlds a network's measurement models are fitted on, its
    validation worlds (never an experiment world: DESIGN.md, "Worlds for training and worlds for
    experiments"). A checkpoint that records none falls back to :data:`FIT_WORLD` seed 0."""
    from wag.nn.checkpoint import checkpoint_worlds

    _, meta = checkpoint_for(checkpoint)
    worlds = [(str(w["preset"]), int(w["seed"])) for w in checkpoint_worlds(meta)["val"]]
    return worlds or [(FIT_WORLD, 0)]


def validation_pairs(
    model: Any,
    worlds: list[tuple[str, int]],
    n_per_kind: int,
    progress: bool = True,
    queries: dict | None = None,
) -> dict[str, np.ndarray]:
    """Pair statistics (:func:`wag.nn.evaluate.query_statistics`) of ``n_per_kind`` positive and
    semi-positive queries shared evenly between ``worlds``, each world's queries in its ``val``
    split against that split's tiles; the arrays of all worlds concatenated, plus ``world`` (the
    index of each query's world). ``queries`` caches rendered queries across networks."""
    from wag.nn.evaluate import query_statistics, sample_queries

    hw = tuple(int(v) for v in model.config.pano_hw)
    parts = []
    shares = [
        n_per_kind // len(worlds) + (i < n_per_kind % len(worlds)) for i in range(len(worlds))
    ]
    for w, ((preset, seed), n) in enumerate(zip(worlds, shares, strict=True)):
        if n == 0:
            continue
        world = world_for(preset, seed)
        db = np.asarray(world.tile_indices_of_split("val"), dtype=np.int64)
        key = (preset, seed, n, hw)
        q = (queries or {}).get(key)
        if q is None:
            q = sample_queries(world, "val", n, 0, hw, db, progress=progress)
            if queries is not None:
                queries[key] = q
        st = query_statistics(world, model, q, db, progress=progress, cache_dir=False)
        parts.append(
            {
                "xy": q.xy,
                "kind": q.kind,
                "sim_true": st.sim_true,
                "sim_max": st.sim_max,
                "z": st.z,
                "dist_true": st.dist_true,
                "rank": st.rank,
                "world": np.full(len(q.xy), w),
            }
        )
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def measurement_fit(
    checkpoint: str, progress: bool = True, use_shipped: bool = True, compute: bool = True
) -> dict[str, Any] | None:
    """Maximum-likelihood fits on validation pairs of the network's validation worlds
    (:func:`fit_worlds`), cached per network:
    ``{"beta": 1/mean(d), "sigma": sqrt(mean(z^2)), "n_pairs", "mean_d", "worlds", "source", ...}``
    (``source``: shipped, cache or computed). ``compute=False`` returns ``None`` instead of
    fitting."""
    from wag.filter.measurement import fit_exponential_beta, fit_gaussian_sigma

    sha = checkpoint_sha256(checkpoint)
    worlds = fit_worlds(checkpoint)
    keys = [world_key(world_for(p, k)) for p, k in worlds]
    wkey = keys[0] if len(keys) == 1 else hashlib.sha256("|".join(keys).encode()).hexdigest()[:16]
    shipped = shipped_fits().get(sha) if use_shipped else None
    if (
        shipped is not None
        and shipped.get("world_key") == wkey
        and shipped.get("n_pairs") == 2 * FIT_PAIRS_PER_KIND
    ):
        return {**shipped, "source": "shipped"}
    path = cache_root() / "measurement" / f"{sha[:16]}-{wkey}-n{FIT_PAIRS_PER_KIND}.json"
    cached = read_checked(path, json.loads, "measurement fit cache")
    if isinstance(cached, dict):
        return {**cached, "source": "cache"}
    if not compute:
        return None
    model, _ = checkpoint_for(checkpoint)
    t0 = time.perf_counter()
    stats = validation_pairs(model, worlds, FIT_PAIRS_PER_KIND, progress)
    d, z = np.asarray(stats["dist_true"]), np.asarray(stats["z"])
    fit = {
        "checkpoint": checkpoint,
        "checkpoint_sha256": sha,
        "world": worlds[0][0],
        "worlds": [list(w) for w in worlds],
        "world_key": wkey,
        "split": "val",
        "database": "split",
        "n_pairs": int(len(d)),
        "beta": fit_exponential_beta(d),
        "mean_d": float(d.mean()),
        "sigma": fit_gaussian_sigma(z),
        "mean_z": float(z.mean()),
        "seconds": time.perf_counter() - t0,
    }
    write_json_checked(path, fit)
    return {**fit, "source": "computed"}


def ship_fit(checkpoint: str, progress: bool = True) -> dict[str, Any]:
    """Fit (or read the cached fit of) ``checkpoint`` and record it in :data:`SHIPPED_FITS`, in
    place of an earlier fit recorded under the same checkpoint name (a retrained network)."""
    fit = {
        k: v
        for k, v in measurement_fit(checkpoint, progress, use_shipped=False).items()
        if k != "source"
    }
    # a retrained network (same name, new weights) replaces its predecessor's fit
    fits = {
        k: v
        for k, v in shipped_fits().items()
        if v.get("checkpoint") != fit.get("checkpoint") or k == fit["checkpoint_sha256"]
    }
    fits[fit["checkpoint_sha256"]] = fit
    write_json(SHIPPED_FITS, fits)
    return fit


def make_measurement(system: dict[str, Any], progress: bool = True) -> tuple[Any, dict[str, Any]]:
    """The system's measurement model and what to record about it (value used, fitted values)."""
    from wag.filter.measurement import ExponentialModel, GaussianModel, NoMeasurement

    meas = system["measurement"]
    if meas["kind"] == "none":  # dead reckoning alone (system odometry)
        return NoMeasurement(), {"kind": "none"}
    if meas["kind"] == "gaussian":  # the paper's sigma; the fitted one is reported when known
        fit = measurement_fit(system["checkpoint"], progress, compute=False)
        return GaussianModel(sigma=float(meas["sigma"])), {
            "kind": "gaussian",
            "sigma": float(meas["sigma"]),
            "fit": fit,
        }
    fit = measurement_fit(system["checkpoint"], progress) if meas["beta"] == "fit" else None
    beta = float(fit["beta"]) if fit is not None else float(meas["beta"])
    return ExponentialModel(beta=beta), {"kind": "exponential", "beta": beta, "fit": fit}


# ---------------------------------------------------------------------------------------------
# The coarse-to-fine stage and denser databases (wag.experiments.fine, wag.experiments.dense)
# ---------------------------------------------------------------------------------------------


def fine_fit(
    checkpoint: str, half_m: float, step_m: float, progress: bool = True, compute: bool = True
) -> dict[str, Any] | None:
    """The fine sigma of ``checkpoint`` with this lattice, fitted on its validation worlds
    (:func:`wag.experiments.inputs.fit_worlds`), cached: ``{"sigma", "n", "median_best_m",
    "worlds", "source", ...}``; ``compute=False`` returns ``None`` instead of fitting."""
    from wag.experiments.fine import FIT_OFFSET_M, FIT_QUERIES_PER_KIND, fit_z
    from wag.filter.measurement import fit_gaussian_sigma
    from wag.nn.evaluate import sample_queries

    sha = checkpoint_sha256(checkpoint)
    worlds = fit_worlds(checkpoint)
    keys = "|".join(world_key(world_for(p, k)) for p, k in worlds)
    wkey = hashlib.sha256(keys.encode()).hexdigest()[:16]
    name = f"{sha[:16]}-{wkey}-h{half_m:g}-s{step_m:g}-n{FIT_QUERIES_PER_KIND}.json"
    path = cache_root() / "fine" / name
    cached = read_checked(path, json.loads, "fine fit cache")
    if isinstance(cached, dict):
        return {**cached, "source": "cache"}
    if not compute:
        return None
    model, _ = checkpoint_for(checkpoint)
    hw = tuple(int(v) for v in model.config.pano_hw)
    t0 = time.perf_counter()
    zs, best = [], []
    share = [FIT_QUERIES_PER_KIND // len(worlds)] * len(worlds)
    share[0] += FIT_QUERIES_PER_KIND - sum(share)
    for w, ((preset, seed), n) in enumerate(zip(worlds, share, strict=True)):
        world = world_for(preset, seed)
        q = sample_queries(world, "val", n, 0, hw, progress=progress)
        r = fit_z(world, model, q.xy, q.panos, half_m, step_m, np.random.default_rng([w, 7]))
        zs.append(r["z"])
        best.append(r["best_m"])
    z, b = np.concatenate(zs), np.concatenate(best)
    fit = {
        "checkpoint": checkpoint,
        "checkpoint_sha256": sha,
        "worlds": [list(w) for w in worlds],
        "world_key": wkey,
        "split": "val",
        "half_m": float(half_m),
        "step_m": float(step_m),
        "offset_m": FIT_OFFSET_M,
        "n": int(len(z)),
        "sigma": fit_gaussian_sigma(z),
        "mean_z": float(z.mean()),
        "median_best_m": float(np.median(b)),
        "best_within_15m": float(np.mean(b <= 15.0 + 1e-9)),
        "seconds": time.perf_counter() - t0,
    }
    write_json_checked(path, fit)
    return {**fit, "source": "computed"}


def make_fine(
    conf: dict[str, Any], world: Any, route: Any, n: int, progress: bool = True
) -> tuple[Any, np.ndarray, dict[str, Any]] | None:
    """``(FineStage, fine query embeddings (n, D), what the summary records)`` for a run whose
    ``conf["system"]["fine"]`` is set; ``None`` otherwise."""
    from wag.experiments.fine import CropLattice
    from wag.filter.fine import FineGate
    from wag.filter.tracker import FineStage

    fine = conf["system"].get("fine")
    if not fine:
        return None
    model, _ = checkpoint_for(fine["checkpoint"])
    lattice = CropLattice(world, model, float(fine["half_m"]), float(fine["step_m"]))
    fit = None
    if fine["sigma"] == "fit":
        fit = fine_fit(fine["checkpoint"], float(fine["half_m"]), float(fine["step_m"]), progress)
        sigma = float(fit["sigma"])
    else:
        sigma = float(fine["sigma"])
    q = route_embeddings(world, route, model, n, conf["embedding"]["panorama_capture"], progress)
    gate = FineGate(float(fine["threshold"]), float(world.grid.tile_m))
    info = {
        "checkpoint": fine["checkpoint"],
        "checkpoint_sha256": checkpoint_sha256(fine["checkpoint"]),
        "half_m": lattice.half_m,
        "step_m": lattice.step_m,
        "side": lattice.side,
        "threshold": gate.threshold,
        "sigma": sigma,
        "fit": fit,
    }
    return FineStage(lattice, gate, sigma), q.embeddings, info


def dense_folder(world: WorldLike, model: Any, stride_m: float, footprint_m: float) -> Path:
    """Where :func:`wag.experiments.dense.dense_database` keeps a world's dense database for a
    network: ``<data root>/cache/dense/<world key>/<weights sha>-s<stride>-f<footprint>/``."""
    from wag.nn.embed import model_identity

    sha = model_identity(model)["weights_sha256"][:16]
    return cache_root() / "dense" / world_key(world) / f"{sha}-s{stride_m:g}-f{footprint_m:g}"


# ---------------------------------------------------------------------------------------------
# Everything a run needs
# ---------------------------------------------------------------------------------------------


def make_max_index(conf: dict[str, Any], tiles: Any) -> tuple[Any, dict[str, Any] | None]:
    """The approximate ``max(s)`` index of a system with ``system.max_search``
    (:class:`wag.maxsearch.MaxIndex` over the run's database, its k-means seeded by the world),
    and what the summary records of it; ``(None, None)`` for the exact systems."""
    ms = conf["system"].get("max_search")
    if not ms:
        return None, None
    from wag.experiments.presets import check_nprobe
    from wag.experiments.seeding import rng_for
    from wag.maxsearch import MaxIndex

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


def prewarm(
    confs: list[dict[str, Any]],
    progress: bool = True,
    runner: Callable[[WorldLike, str, Any], Any] | None = None,
) -> None:
    """Build the tile databases of several run configurations, each world's tiles rendered once
    for all the networks the configurations use (what ``wag demo`` does first); ``runner`` as in
    :func:`tile_database` (``wag run --ray`` embeds them on the cluster)."""
    by_world: dict[tuple[str, int], dict[str, Any]] = {}
    for c in confs:
        if c["system"].get("database"):  # a denser database builds its own (wag.experiments.dense)
            continue
        name = c["system"]["checkpoint"]
        by_world.setdefault((c["world"]["preset"], int(c["world"]["seed"])), {})[name] = (
            checkpoint_for(name)[0]
        )
    for (preset, seed), models in by_world.items():
        sizes = {int(m.config.aerial_px) for m in models.values()}
        for px in sizes:
            tile_database(
                world_for(preset, seed),
                {k: m for k, m in models.items() if m.config.aerial_px == px},
                px,
                progress,
                runner,
            )


def database_for(conf: dict[str, Any], progress: bool = True) -> tuple[Any, np.ndarray]:
    """``(grid, (n_cells, D) float32)``: the run's database, the world's tile database
    (:func:`tile_database`) or a denser one (:func:`wag.experiments.dense.dense_database`) with
    its cell grid, built or loaded from the caches."""
    world = world_for(conf["world"]["preset"], conf["world"]["seed"])
    name = conf["system"]["checkpoint"]
    model, _ = checkpoint_for(name)
    db = conf["system"].get("database")
    if db:  # a denser database than one image per tile
        from wag.experiments.dense import dense_database

        stride, footprint = float(db["stride_m"]), float(db["footprint_m"])
        folder = dense_folder(world, model, stride, footprint)
        return dense_database(world, model, stride, footprint, progress, folder)
    return world.grid, tile_database(world, {name: model}, int(model.config.aerial_px), progress)[
        name
    ]


def prepare_inputs(
    conf: dict[str, Any], progress: bool = True, database: tuple[Any, np.ndarray] | None = None
) -> RunInputs:
    """Build (or load from the caches) what :func:`wag.experiments.loop.localize` consumes.

    ``database``: the ``(grid, embeddings)`` of :func:`database_for`, when the caller has it
    already (a Ray task gets it from the object store); by default it is built or loaded here.
    """
    from wag.nn.embed import model_identity
    from wag.similarity import TileEmbeddings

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
    grid, e = database_for(conf, progress) if database is None else database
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
