"""Ray-cast camera views of the training pairs, for the pose-aware network (:mod:`wag.nn.pose`).

:func:`wag.nn.pose_data.pinhole_from_panoramas` makes a limited-FOV view of a cached panorama by
bilinear reprojection: cheap, any heading, but smoother than the camera image a robot gets
(``world.render_view``, the ray caster's own point samples). Measured on chicago seed 0 with
``rewag-fov90`` trained on reprojections only: the same 100 positive queries rank their tile at
a median 136 of 2304 when reprojected and 398 when ray cast. So training also shows the network
ray-cast views: :func:`pair_views` renders one view per training sample (at a heading, and for a
range camera a field of view, drawn from the seed; a fresh ground capture of the world's), cached
per world under ``<data root>/cache/views/`` (atomic, checked blocks like the pair cache).

A view stays valid under the pair augmentation's rigid motions about the location: turning the
world (and the camera with it) by ``k`` quarter turns keeps the image and adds ``90 k`` to the
heading; mirroring it east-west mirrors the image and negates the heading
(:func:`augment_view`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from wag.data.manifest import data_root
from wag.data.pairs import PairSample
from wag.io import checked_path, load_npz_bytes, read_checked, write_json
from wag.nn.data import WORLD_OFFSET_M, load_world_from_spec, split_worlds, world_identity
from wag.world.camera import Camera


def views_cache_dir() -> Path:
    return data_root() / "cache" / "views"


def world_of_sample(xy: np.ndarray) -> np.ndarray:
    """The world index of each sample of a multi-world pair set (``(N, 2)`` locations moved by
    ``i`` :data:`wag.nn.data.WORLD_OFFSET_M` for world ``i``)."""
    return np.floor((np.asarray(xy, np.float64)[:, 0] + WORLD_OFFSET_M / 2) / WORLD_OFFSET_M)


def _world_views(world, xy: np.ndarray, camera: Camera, seed: int, progress: bool) -> dict:
    """``{"image", "heading_deg", "fov_deg"}`` of one view per location ``xy`` (local metres) in
    ``world``, rendered in chunk order; heading, field of view and capture from ``seed``."""
    rng = np.random.default_rng([seed, int(world.seed), 3131])
    n = len(xy)
    heading = rng.uniform(0.0, 360.0, n)
    lo, hi = camera.fov_range if camera.fov_range is not None else (camera.fov_deg,) * 2
    fov = rng.uniform(lo, hi, n) if hi > lo else np.full(n, float(lo))
    capture = rng.integers(0, 2**31 - 1, n)
    cell = float(world.chunk_px * world.res)
    order = np.lexsort((np.floor(xy[:, 0] / cell), np.floor(-xy[:, 1] / cell)))
    image = np.zeros((n, *camera.size, 3), np.uint8)
    for k in tqdm(order, desc=f"views {world.preset} {world.seed}", disable=not progress):
        cam = Camera("pinhole", float(fov[k]), camera.size)
        image[k] = world.render_view(xy[k], float(heading[k]), cam, f"ground@{int(capture[k])}")
    return {"image": image, "heading_deg": heading, "fov_deg": fov}


def _cached_world_views(spec: dict, xy: np.ndarray, camera_name: str, seed: int, progress: bool):
    """:func:`_world_views` of one world, from its checked cache file or rendered and saved."""
    world = load_world_from_spec(spec)
    camera = Camera.from_name(camera_name)
    xy = np.ascontiguousarray(xy, np.float64)
    key = {
        **world_identity(world),
        "camera": camera_name,
        "size": list(camera.size),
        "seed": int(seed),
        "locations_sha256": hashlib.sha256(xy.tobytes()).hexdigest(),
    }
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    folder = views_cache_dir() / f"{world.preset}-{world.seed}-{camera_name}-{digest}"
    path = folder / "views.npz"
    arrays = read_checked(path, load_npz_bytes, "camera view cache")
    if arrays is None:
        arrays = _world_views(world, xy, camera, seed, progress)
        with checked_path(path, suffix=".npz") as tmp:
            np.savez(tmp, **arrays)
        write_json(folder / "key.json", key)
    return arrays


def pair_views(
    ds, data_conf: dict, split: str, camera_name: str, progress: bool = True, workers: int = 1
) -> dict[str, np.ndarray]:
    """One ray-cast view per sample of the pair set ``ds`` (``wag.nn.data.world_pairs`` of
    ``data_conf``'s ``split``): ``{"image" (N, H, W, 3) uint8, "heading_deg" (N,), "fov_deg"
    (N,)}``, rendered per world (``workers`` processes) or read from the cache."""
    specs = split_worlds(data_conf, split)
    w_of = world_of_sample(ds.locations_xy).astype(np.int64)
    if w_of.min() < 0 or w_of.max() >= len(specs):
        raise ValueError(f"pair set {ds.name}: its locations name worlds outside {split}'s")
    seed = int(data_conf["seed"]) + {"train": 0, "val": 1, "test": 2}[split]
    jobs = [(i, specs[i], ds.locations_xy[w_of == i] - i * WORLD_OFFSET_M) for i in np.unique(w_of)]
    if workers > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(min(workers, len(jobs))) as ex:
            futs = [
                ex.submit(_cached_world_views, s, xy, camera_name, seed, False) for _, s, xy in jobs
            ]
            parts = [f.result() for f in tqdm(futs, desc=f"views {split}", disable=not progress)]
    else:
        parts = [_cached_world_views(s, xy, camera_name, seed, progress) for _, s, xy in jobs]
    out: dict[str, np.ndarray] = {}
    for (i, _, _), arrays in zip(jobs, parts, strict=True):
        for key, v in arrays.items():
            if key not in out:
                out[key] = np.zeros((len(w_of), *v.shape[1:]), v.dtype)
            out[key][w_of == i] = v
    return out


def augment_view(
    image: np.ndarray, heading_deg: float, aerials: list[np.ndarray], k: int, flip: bool
) -> tuple[np.ndarray, float, list[np.ndarray]]:
    """A rigid motion of the world about the location applied to a camera view and its aerial
    images (module docstring): first mirror east-west (``flip``: the image mirrored, the
    heading negated, the aerials ``a[:, ::-1]``), then ``k`` quarter turns clockwise (heading
    ``+ 90 k``, aerials ``np.rot90(a, -k)``), as :func:`wag.nn.batches.rotate_views`."""
    out = list(aerials)
    if flip:
        image = image[:, ::-1]
        heading_deg = -heading_deg
        out = [a[:, ::-1] for a in out]
    if k % 4:
        heading_deg = heading_deg + 90.0 * (k % 4)
        out = [np.rot90(a, -(k % 4), axes=(0, 1)) for a in out]
    return (
        np.ascontiguousarray(image),
        float(heading_deg % 360.0),
        [np.ascontiguousarray(a) for a in out],
    )


@dataclass
class PoseSample:
    """A training pair with its ray-cast camera view (``(H, W, 3)`` uint8) and that view's
    heading (degrees)."""

    pair: PairSample
    view: np.ndarray
    view_heading_deg: float


class ViewPairs:
    """A pair set whose samples come with their ray-cast views (:func:`pair_views`): item ``k``
    is a :class:`PoseSample`; every other attribute (``locations_xy``, ``footprint_m``,
    ``worlds``...) is the pair set's."""

    def __init__(self, ds, views: dict[str, np.ndarray]) -> None:
        if len(views["image"]) != len(ds):
            raise ValueError(f"views: {len(views['image'])} images for {len(ds)} pairs")
        self.ds, self.views = ds, views

    def __len__(self) -> int:
        return len(self.ds)

    def __getattr__(self, name: str):
        if name in ("ds", "views"):
            raise AttributeError(name)
        return getattr(self.ds, name)

    def __getitem__(self, k: int) -> PoseSample:
        return PoseSample(self.ds[k], self.views["image"][k], float(self.views["heading_deg"][k]))


def with_views(datasets: tuple, conf: dict, progress: bool = True) -> tuple:
    """``(train, val)`` pair sets as :class:`ViewPairs` with the ray-cast views of
    ``data.camera`` (rendered with ``data.workers`` processes, or read from the cache)."""
    d = conf["data"]
    workers = int(d.get("workers") or 1)
    return tuple(
        ViewPairs(ds, pair_views(ds, d, split, d["camera"], progress, workers))
        for ds, split in zip(datasets, ("train", "val"), strict=True)
    )
