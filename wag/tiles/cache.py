"""The embedding caches on disk: the tiles' embeddings per world and network, and a route's
query panoramas and their embeddings, which every experiment run, ``wag embed`` and the figures
read.

* tile embeddings (:func:`tile_embeddings`): :func:`wag.nn.embed.embed_tiles` per block of
  :data:`TILE_BLOCK` tiles, cached per world and network under ``<data root>/cache/embeddings/
  <world key>/`` (:func:`tile_embeddings_folder`); each block is rendered once for every network
  that needs it (:class:`_ReplayWorld`), and the downsampled tiles are kept on the way for the
  world's map;
* route queries (:func:`route_embeddings`): the route's panoramas rendered once per (world,
  route, size, capture) (:func:`route_panoramas`) and their ground-branch embeddings once per
  network (:func:`route_queries`), under ``<data root>/cache/experiments/<world key>/``
  (:func:`cache_root`), in chunks of :data:`CHUNK` written atomically (an interrupted
  preparation resumes); the world's map (:func:`map_image`, for the Rerun recordings and the
  figures) is cached there too;
* the folder of a world's denser embeddings (:func:`dense_folder`, made by
  :func:`wag.tiles.dense.dense_embeddings`).

The world key (:func:`world_key`) names preset, seed, generator version and a hash of the
world's configuration. Every file of these caches has its sha256 recorded beside it
(:func:`wag.io.checked_path`) and checked on each read: one replaced, truncated or corrupted is
rebuilt (:func:`wag.io.read_checked`), never used.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wag.data.manifest import data_root
from wag.io import (
    CacheError,
    checked_path,
    load_npy_bytes,
    load_npz_bytes,
    read_checked,
    save_npy_checked,
    write_json,
)

if TYPE_CHECKING:  # for annotations only: this module needs no world code to import
    from wag.world.worldlike import WorldLike


#: Route panoramas rendered (and embedded) per cache chunk.
CHUNK = 25


def cache_root() -> Path:
    """``<data root>/cache/experiments``."""
    return data_root() / "cache" / "experiments"


def _safe(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in str(s))


def world_key(world: WorldLike) -> str:
    """``<preset>-seed<k>-<version>-<config hash>``: names a world's caches (the generator version
    alone is shared by every preset and seed)."""
    conf = json.dumps(getattr(world, "config", {}), sort_keys=True, default=str).encode()
    return _safe(
        f"{world.preset}-seed{world.seed}-{world.version}-{hashlib.sha256(conf).hexdigest()[:12]}"
    )


def _route_dir(
    world: WorldLike, route: Any, size: tuple[int, int], capture: int | None, camera: str = ""
) -> Path:
    cap = "default" if capture is None else str(int(capture))
    cam = f"-{_safe(camera)}" if camera else ""  # a panorama's folder keeps its old name
    return (
        cache_root()
        / world_key(world)
        / f"route-{_safe(route.name)}{cam}-{size[0]}x{size[1]}-cap{cap}"
    )


def map_image(
    world: WorldLike, size_px: int | None = None, render: bool = True
) -> np.ndarray | None:
    """``(H, W, 3)`` uint8 north-up map of the world, longest side about ``size_px`` (default
    :data:`MAP_PX`), cached as PNG under ``<cache root>/<world key>/map-<size_px>.png`` (the one
    map cache: runs and figures read it). At :data:`MAP_PX` it is assembled from the downsampled
    tiles that :func:`tile_embeddings` kept while rendering (the same local mean of the same pixels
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
    """The :data:`MAP_PX` map from the strips that :func:`tile_embeddings` kept
    (:class:`_MapStrips`), ``None`` unless complete."""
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
    _check_route_meta(folder, world, route, size, capture)
    kw = {} if capture is None else {"capture": int(capture)}

    def render(k: int) -> np.ndarray:
        return world.render_panorama(route.xy[k], size=tuple(size), **kw)

    return _route_images(folder, "pano", route, n, render, progress)


def route_views(
    world: WorldLike,
    route: Any,
    camera: Any,
    heading_deg: np.ndarray,
    capture: int | None,
    n: int,
    progress: bool = True,
) -> np.ndarray:
    """``(n, H, W, 3)`` uint8 images of ``camera`` (:class:`wag.world.camera.Camera`) at the
    first ``n`` route points, facing ``heading_deg`` (the route's direction of travel; the camera
    adds its mounting yaw), rendered once and cached beside the route's panoramas."""
    size = tuple(int(v) for v in camera.size)
    heading = np.asarray(heading_deg, dtype=np.float64)
    if heading.shape != (len(route.xy),):
        raise ValueError(
            f"heading_deg must give one heading per route point ({len(route.xy)}); got "
            f"shape {heading.shape}"
        )
    folder = route_views_folder(world, route, camera, capture)
    _check_route_meta(folder, world, route, size, capture, heading)
    kw = {} if capture is None else {"capture": int(capture)}

    def render(k: int) -> np.ndarray:
        return world.render_view(route.xy[k], float(heading[k]), camera, **kw)

    return _route_images(folder, "view", route, n, render, progress)


def route_views_folder(world: WorldLike, route: Any, camera: Any, capture: int | None) -> Path:
    """The cache folder of :func:`route_views` (the camera's views, their query embeddings)."""
    size = tuple(int(v) for v in camera.size)
    return _route_dir(world, route, size, capture, f"{camera.name}-yaw{camera.mount_yaw_deg:g}")


def _route_images(
    folder: Path, prefix: str, route: Any, n: int, render: Any, progress: bool
) -> np.ndarray:
    """The first ``n`` images ``render(k)`` of the route points, in chunks of :data:`CHUNK`
    cached as ``<folder>/<prefix><c>.npy`` (each checked; a missing or bad one rendered again)."""
    parts = []
    bar = None
    for c, start in enumerate(range(0, n, CHUNK)):
        stop_full = min(start + CHUNK, len(route.xy))
        path = folder / f"{prefix}{c:05d}.npy"
        part = read_checked(path, load_npy_bytes, f"route {prefix} cache")
        if part is None:
            if bar is None and progress:
                from tqdm.auto import tqdm

                bar = tqdm(total=n, initial=start, desc=f"render route {route.name}", unit=prefix)
            part = np.stack([render(k) for k in range(start, stop_full)])
            save_npy_checked(path, part)
            if bar is not None:
                bar.update(min(n, stop_full) - start)
        parts.append(part)
    if bar is not None:
        bar.close()
    return np.concatenate(parts)[: min(n, len(route.xy))]


def _check_route_meta(
    folder: Path,
    world: WorldLike,
    route: Any,
    size: tuple[int, int],
    capture: int | None,
    heading_deg: np.ndarray | None = None,
) -> None:
    """A route image cache's ``route.json``: written for a new cache, else checked to be of
    the same route points (their sha256, with the headings for a camera's views; a
    :class:`~wag.io.CacheError` if not, or unreadable)."""
    h = hashlib.sha256(np.ascontiguousarray(np.asarray(route.xy, dtype=np.float64)).tobytes())
    if heading_deg is not None:
        h.update(np.ascontiguousarray(np.asarray(heading_deg, dtype=np.float64)).tobytes())
    key = h.hexdigest()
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


#: Worker processes rendering the synthetic world's chunk orthophotos for the tile embeddings
#: (the network embeds in the main process meanwhile; the pixels do not depend on it).
TILE_WORKERS = 2


#: Tiles per block of the tile embeddings (16 grid rows of Chicago: one row of world chunks).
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


def tile_embeddings_folder(world: WorldLike, model: Any, tile_px: int) -> Path:
    """Where :func:`tile_embeddings` caches ``model``'s embeddings of ``world`` (its blocks under
    it): ``<data root>/cache/embeddings/<world key>/<weights sha>-<px>px``."""
    from wag.nn.embed import default_cache_dir

    base = default_cache_dir(world, model, tile_px)
    return base.parent.parent / world_key(world) / base.name


def tile_embeddings(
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
    (:func:`wag.distributed.tiles.tile_runners`, on Ray); the same files."""
    from wag.nn.embed import embed_tiles

    n = world.grid.n_tiles
    strips = _MapStrips(world, tile_px)
    replay = _ReplayWorld(world, strips.on_render)
    folders = {}
    for name, model in models.items():
        folders[name] = tile_embeddings_folder(world, model, tile_px)
    parts: dict[str, list[np.ndarray]] = {name: [] for name in models}
    blocks = [
        np.arange(start, min(n, start + TILE_BLOCK), dtype=np.int64)
        for start in range(0, n, TILE_BLOCK)
    ]
    bar = _tile_bar(n, models, blocks, folders, progress)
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
        strips.save(b)
    if bar is not None:
        bar.close()
    out = {name: np.concatenate(p) for name, p in parts.items()}
    spot_check(world, models, tile_px, out, folders)
    return out


#: Tiles :func:`spot_check` embeds afresh, once per database folder and process.
SPOT_TILES = 4
#: Largest ``|difference|`` :func:`spot_check` allows between a cached row and the tile's fresh
#: embedding (unit rows: the same image embedded in another batch size or on another CPU's
#: kernels, or on a GPU in TF32, differs by 1e-6 to 1e-4; another tile's row by 0.1 or more).
SPOT_TOL = 1e-2
_SPOT_CHECKED: set[str] = set()


def spot_check(
    world: WorldLike,
    models: dict[str, Any],
    tile_px: int,
    embeddings: dict[str, np.ndarray],
    folders: dict[str, Path],
) -> None:
    """Check tile databases against the exact path: :data:`SPOT_TILES` tiles (drawn from a
    generator seeded by the world's key) rendered once and embedded afresh by each network must
    give their cached rows within :data:`SPOT_TOL`, else :class:`wag.nn.embed.EmbeddingCacheError`
    naming the folder to delete. The checksums catch a corrupted file; this catches rows that
    belong to other tiles (a cache written outside :func:`wag.nn.embed.embed_tiles`, say by a
    script that took the tiles in the order it asked for, where ``iter_tiles`` yields them in
    chunk order). Once per folder and process."""
    from wag.nn.embed import EmbeddingCacheError, embed_aerial_images

    todo = [
        name
        for name in models
        if str(Path(folders[name]).resolve()) not in _SPOT_CHECKED and len(embeddings[name])
    ]
    if not todo:
        return
    n = len(embeddings[todo[0]])
    seed = int.from_bytes(hashlib.sha256(world_key(world).encode()).digest()[:8], "little")
    idx = np.sort(np.random.default_rng(seed).choice(n, min(SPOT_TILES, n), replace=False))
    for flat, images in world.iter_tiles(size_px=tile_px, indices=idx, batch=len(idx)):
        rows = np.asarray(flat, np.int64)
        for name in todo:
            fresh = embed_aerial_images(models[name], images)
            diff = np.abs(fresh - embeddings[name][rows]).max(axis=1)
            bad = np.flatnonzero(diff > SPOT_TOL)
            if len(bad):
                raise EmbeddingCacheError(
                    f"tile database {folders[name]}: the cached row of tile {int(rows[bad[0]])} "
                    f"differs from the tile's fresh embedding by up to {float(diff[bad[0]]):.3g} "
                    f"(allowed {SPOT_TOL:g}), on {len(bad)} of {len(rows)} tiles checked; its "
                    f"rows belong to other tiles or another network. Delete {folders[name]} and "
                    "rerun to rebuild it"
                )
    _SPOT_CHECKED.update(str(Path(folders[name]).resolve()) for name in todo)


class _MapStrips:
    """The world's map as a by-product of the tile rendering: each rendered tile averaged down to
    the :data:`MAP_PX` map's scale (:meth:`on_render`), saved once per block of tiles
    (:meth:`save`) under ``<cache root>/<world key>/map-strips-<px>px/``, where
    :func:`_map_from_strips` assembles the map. Nothing is kept when the tile size is not a
    multiple of the map's tile."""

    def __init__(self, world: WorldLike, tile_px: int) -> None:
        grid = world.grid
        self.mosaic_px = MAP_PX // max(grid.rows, grid.cols)
        self.tile_px = tile_px
        self.enabled = (
            self.mosaic_px >= 1 and tile_px % self.mosaic_px == 0 and tile_px // self.mosaic_px > 1
        )
        self.folder = cache_root() / world_key(world) / f"map-strips-{self.mosaic_px}px"
        self.flat: list[np.ndarray] = []
        self.small: list[np.ndarray] = []

    def on_render(self, flat: np.ndarray, images: np.ndarray) -> None:
        """Keep the local mean of each freshly rendered tile (``_ReplayWorld``'s callback)."""
        if self.enabled:
            p, f = self.mosaic_px, self.tile_px // self.mosaic_px
            small = images.reshape(len(images), p, f, p, f, 3).mean(axis=(2, 4))
            self.flat.append(np.asarray(flat, dtype=np.int64))
            self.small.append(np.clip(small + 0.5, 0, 255).astype(np.uint8))

    def save(self, b: int) -> None:
        """Write the strips kept since the last block as block ``b`` (checked), and forget them."""
        if self.flat:
            flat, small = np.concatenate(self.flat), np.concatenate(self.small)
            with checked_path(self.folder / f"block{b:03d}.npz", suffix=".npz") as tmp:
                np.savez(tmp, flat=flat, small=small)
            self.flat, self.small = [], []


def _tile_bar(
    n: int,
    models: dict[str, Any],
    blocks: list[np.ndarray],
    folders: dict[str, Path],
    progress: bool,
) -> Any:
    """One bar over every (tile, network) pair, starting at the blocks already cached (so its
    ETA counts the ones still to do); ``None`` without ``progress`` or when all are cached."""
    cached = sum(
        len(idx)
        for b, idx in enumerate(blocks)
        for name in models
        if (folders[name] / f"block{b:03d}" / "embeddings.npy").exists()
    )
    if not (progress and cached < n * len(models)):
        return None
    from tqdm.auto import tqdm

    return tqdm(
        total=n * len(models),
        initial=cached,
        desc=f"tile database: {n:,} tiles x {len(models)} network(s) ({', '.join(models)})",
        unit="tile",
    )


def dense_folder(world: WorldLike, model: Any, stride_m: float, footprint_m: float) -> Path:
    """Where :func:`wag.tiles.dense.dense_embeddings` keeps a world's dense embeddings for a
    network: ``<cache root>/dense/<world key>/<weights sha>-s<stride>-f<footprint>/`` (under
    :func:`cache_root`)."""
    from wag.nn.embed import model_identity

    sha = model_identity(model)["weights_sha256"][:16]
    return cache_root() / "dense" / world_key(world) / f"{sha}-s{stride_m:g}-f{footprint_m:g}"
