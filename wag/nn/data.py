"""Training and validation pair datasets, by source, with an on-disk render cache.

:func:`build_pair_dataset` turns the ``data`` section of a training configuration into a
:class:`~wag.data.pairs.PairDataset`. Sources are registered in :data:`SOURCES`:

* ``world``: the synthetic world (:func:`wag.world.load_world`); samples are rendered once and
  cached under ``<data root>/cache/pairs/`` in chunks written atomically, so an interrupted
  render resumes where it stopped and later runs (the trinomial preset) reuse it.
* ``vigor``: VIGOR in its released layout under ``data.root`` (protocol ``data.protocol``),
  :func:`wag.data.vigor.vigor_pair_dataset`; images are read per sample, not cached;
* further sources register a builder ``fn(data_conf, split) -> PairDataset`` with
  :func:`register_source`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm.auto import tqdm

from wag.data.manifest import data_root
from wag.data.pairs import PairDataset
from wag.io import atomic_path
from wag.nn.batches import ArrayPairs, stack_samples

if TYPE_CHECKING:  # for annotations only: this module needs no world code to import
    from wag.world.protocol import WorldLike

SOURCES: dict[str, Callable[[dict, str], PairDataset]] = {}
CHUNK = 256
#: samples per part of a large pair set (see :func:`world_pairs`)
PART = 4096


def register_source(name: str, builder: Callable[[dict, str], PairDataset]) -> None:
    """Make ``data.source: <name>`` build datasets with ``builder(data_conf, split)``."""
    SOURCES[name] = builder


def _vigor_source(data_conf: dict, split: str) -> PairDataset:
    from wag.data.vigor import vigor_pair_dataset  # VIGOR in its released layout (data.root)

    return vigor_pair_dataset(data_conf, split)


register_source("vigor", _vigor_source)


def build_pair_dataset(data_conf: dict, split: str, progress: bool = True) -> PairDataset:
    """The ``split`` (``train`` | ``val`` | ``test``) dataset described by ``data_conf``."""
    source = data_conf.get("source", "world")
    if source == "world":
        return world_pairs(data_conf, split, progress=progress)
    if source not in SOURCES:
        raise ValueError(
            f"unknown data.source {source!r}; valid sources: {sorted(['world', *SOURCES])}"
        )
    return SOURCES[source](data_conf, split)


def load_world_from_conf(world_conf: dict) -> WorldLike:
    from wag.world import load_world

    return load_world(
        world_conf["name"],
        seed=int(world_conf["seed"]),
        difficulty=world_conf.get("difficulty"),
        overrides=world_conf.get("overrides"),
    )


def world_pairs(
    data_conf: dict, split: str, progress: bool = True, world: WorldLike | None = None
) -> ArrayPairs:
    """Render (or load from the cache) ``n_<split>`` pairs of the synthetic world.

    ``data_conf`` keys used: ``world`` (``name``, ``seed``, ``difficulty``, ``overrides``),
    ``n_train`` / ``n_val`` / ``n_test``, ``aerial_px``, ``pano_hw``, ``seed``, ``pos_jitter_frac``
    (re-centre each positive aerial image so the location lies uniformly in the central box
    ``|d| < frac W``; 0 keeps the dataset's exactly centred image).

    A set of more than :data:`PART` samples is the concatenation of parts of :data:`PART`
    samples, part ``p`` being the world's pair dataset with seed ``seed + 1000 p``: growing
    ``n`` keeps (and reuses the cache of) the samples already rendered.
    """
    world = world if world is not None else load_world_from_conf(data_conf["world"])
    n = int(data_conf[f"n_{split}"])
    aerial_px = int(data_conf["aerial_px"])
    pano_hw = tuple(int(v) for v in data_conf["pano_hw"])
    seed = int(data_conf["seed"]) + {"train": 0, "val": 1, "test": 2}[split]
    jitter = float(data_conf.get("pos_jitter_frac") or 0.0)
    parts = []
    footprint = None
    for p, start in enumerate(range(0, n, PART)):
        arrays, footprint = _render_part(
            world,
            split,
            min(PART, n - start),
            seed + 1000 * p,
            aerial_px,
            pano_hw,
            jitter,
            progress,
        )
        parts.append(arrays)
    out = {k: np.concatenate([a[k] for a in parts]) for k in parts[0]}
    return ArrayPairs(
        out["ground"],
        out["aerial_pos"],
        out["aerial_semi"],
        out["xy"],
        out["semi_offset_xy"],
        footprint_m=float(footprint),
        name=f"{split}",
        world_version=world.version,
        world_identity=world_identity(world),
    )


def _render_part(
    world,
    split: str,
    n: int,
    seed: int,
    aerial_px: int,
    pano_hw: tuple[int, int],
    jitter: float,
    progress: bool,
) -> tuple[dict[str, np.ndarray], float]:
    key = {
        **world_identity(world),
        "split": split,
        "n": n,
        "aerial_px": aerial_px,
        "pano_hw": list(pano_hw),
        "seed": seed,
        "pos_jitter_frac": jitter,
    }
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    folder = data_root() / "cache" / "pairs" / f"{split}-n{n}-{digest}"
    ds = world.pair_dataset(split, n, aerial_px=aerial_px, pano_size=pano_hw, seed=seed)
    # render in the world's chunk order (each city chunk is built about once), in blocks saved
    # atomically; a block file records the sample indices it holds
    order = np.asarray(
        ds.chunk_order() if hasattr(ds, "chunk_order") else np.arange(n), dtype=np.int64
    )
    out: dict[str, np.ndarray] = {}
    bar = tqdm(total=n, desc=f"pairs {split} (seed {seed})", unit="pair", disable=not progress)
    for b, start in enumerate(range(0, n, CHUNK)):
        idx = order[start : start + CHUNK]
        path = folder / f"block{b:05d}.npz"
        if path.exists():
            with np.load(path) as z:
                arrays = {k: z[k] for k in z.files}
            if not np.array_equal(arrays.get("index"), idx):
                raise ValueError(
                    f"pair cache block {path} holds other samples than expected (the world changed "
                    f"without a new version?); delete {folder} and rerun"
                )
        else:
            samples = [ds[int(k)] for k in idx]
            g, ap, asemi, xy, off = stack_samples(samples)
            if jitter > 0:
                ap = np.stack(
                    [
                        _jittered_positive(world, s, int(k), seed, jitter, aerial_px)
                        for k, s in zip(idx, samples)
                    ]
                )
            arrays = {
                "index": idx,
                "ground": g,
                "aerial_pos": ap,
                "aerial_semi": asemi,
                "xy": xy,
                "semi_offset_xy": off,
            }
            with atomic_path(path, suffix=".npz") as tmp:
                np.savez(tmp, **arrays)
        for k, v in arrays.items():
            if k == "index":
                continue
            if k not in out:
                out[k] = np.empty((n, *v.shape[1:]), v.dtype)
            out[k][idx] = v
        bar.update(len(idx))
    bar.close()
    if not (folder / "key.json").exists():
        from wag.io import write_json

        write_json(folder / "key.json", key)
    return out, float(ds.footprint_m)


def _jittered_positive(
    world: WorldLike, sample, k: int, seed: int, frac: float, px: int
) -> np.ndarray:
    """The positive aerial image re-centred so the location sits uniformly in ``|d| < frac W``.

    With ``frac = 0.25`` the location is anywhere in the central box, the paper's (and VIGOR's)
    definition of a positive pair; the grid tiles of the database are such positives.
    """
    rng = np.random.default_rng([seed, k, 5151])
    d = rng.uniform(-frac, frac, 2) * sample.footprint_m
    return world.render_aerial(np.asarray(sample.xy) - d, sample.footprint_m, px)


def world_identity(world: WorldLike) -> dict:
    """What makes two worlds render the same pixels: generator version, preset, seed, config."""
    conf = getattr(world, "config", None)
    conf_sha = (
        hashlib.sha256(json.dumps(conf, sort_keys=True, default=str).encode()).hexdigest()
        if conf
        else None
    )
    return {
        "world_version": str(world.version),
        "world_preset": getattr(world, "preset", None),
        "world_seed": getattr(world, "seed", None),
        "world_config_sha256": conf_sha,
    }


def pairs_cache_dir() -> Path:
    return data_root() / "cache" / "pairs"
