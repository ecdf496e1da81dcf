"""Training and validation pair datasets, by source, with an on-disk render cache.

:func:`build_pair_dataset` turns the ``data`` section of a training configuration into a
:class:`~wag.data.pairs.PairDataset`. Sources are registered in :data:`SOURCES`:

* ``world``: the synthetic world (:func:`wag.world.load_world`); samples are rendered once and
  cached under ``<data root>/cache/pairs/`` in chunks written atomically (each checked against its
  recorded sha256 when read: :func:`wag.io.read_checked`), so an interrupted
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
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm.auto import tqdm

from wag.config import ConfigError
from wag.data.manifest import data_root
from wag.data.pairs import PairDataset
from wag.io import checked_path, load_npz_bytes, read_checked
from wag.nn.batches import ArrayPairs, stack_samples

if TYPE_CHECKING:  # for annotations only: this module needs no world code to import
    from wag.world.worldlike import WorldLike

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


#: Training and validation worlds use world seeds from here up; every world an experiment runs in
#: (seed 0, the default, and any seed below this) is unseen by the networks (DESIGN.md, "Worlds
#: for training and worlds for experiments").
TRAIN_SEED_MIN = 1000


def expand_seeds(spec: Any) -> list[int]:
    """World seeds of a group: an int, a list of ints, or ``"lo-hi"`` (inclusive)."""
    if isinstance(spec, bool):
        raise ConfigError(f"world seeds must be integers, a list or 'lo-hi'; got {spec!r}")
    if isinstance(spec, int):
        return [spec]
    if isinstance(spec, str):
        lo, sep, hi = spec.partition("-")
        try:
            seeds = list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
        except ValueError:
            raise ConfigError(f"world seeds {spec!r}: use an int, a list or 'lo-hi'") from None
        if not seeds:
            raise ConfigError(f"world seeds {spec!r} name no seed (hi < lo)")
        return seeds
    if (
        isinstance(spec, list | tuple)
        and spec
        and all(isinstance(v, int) and not isinstance(v, bool) for v in spec)
    ):
        return [int(v) for v in spec]
    raise ConfigError(
        f"world seeds must be an int, a non-empty list of ints or 'lo-hi'; got {spec!r}"
    )


def world_specs(groups: Any, where: str = "data.worlds") -> list[dict]:
    """The worlds of a list of groups ``{name, seeds, difficulty, overrides}``, one dict per
    world ``{name, seed, difficulty, overrides}``. ``difficulty`` is ``None`` (the preset's), a
    number, or ``[lo, hi]``: spread evenly over the group's seeds, in order."""
    if not isinstance(groups, list | tuple) or not groups:
        raise ConfigError(f"{where} must be a non-empty list of world groups; got {groups!r}")
    out = []
    for g, group in enumerate(groups):
        if not isinstance(group, dict) or "name" not in group:
            raise ConfigError(f"{where}[{g}] must be a mapping with a 'name'; got {group!r}")
        unknown = set(group) - {"name", "seeds", "seed", "difficulty", "overrides"}
        if unknown:
            raise ConfigError(
                f"{where}[{g}] has unknown keys {sorted(unknown)}; "
                "valid: name, seeds, difficulty, overrides"
            )
        seeds = expand_seeds(group.get("seeds", group.get("seed", TRAIN_SEED_MIN)))
        diff = group.get("difficulty")
        for i, seed in enumerate(seeds):
            d = diff
            if isinstance(diff, list | tuple):
                if len(diff) != 2:
                    raise ConfigError(f"{where}[{g}].difficulty must be a number or [lo, hi]")
                d = float(diff[0]) + (float(diff[1]) - float(diff[0])) * (i + 0.5) / len(seeds)
            out.append(
                {
                    "name": str(group["name"]),
                    "seed": int(seed),
                    "difficulty": None if d is None else float(d),
                    "overrides": group.get("overrides"),
                }
            )
    return out


def check_training_worlds(specs: list[dict], where: str = "data.worlds") -> None:
    """Refuse training or validation worlds with a seed below :data:`TRAIN_SEED_MIN`."""
    low = [f"{s['name']}:{s['seed']}" for s in specs if int(s["seed"]) < TRAIN_SEED_MIN]
    if low:
        raise ConfigError(
            f"{where} holds world seeds below {TRAIN_SEED_MIN} ({', '.join(low)}): those are the "
            f"experiment worlds, never trained on; use seeds {TRAIN_SEED_MIN} and above"
        )


def split_worlds(data_conf: dict, split: str) -> list[dict]:
    """The worlds that the ``split`` samples come from: ``data.worlds`` for train and test,
    ``data.val_worlds`` (default: ``data.worlds``) for val."""
    groups = data_conf["worlds"]
    where = "data.worlds"
    if split == "val" and data_conf.get("val_worlds") is not None:
        groups, where = data_conf["val_worlds"], "data.val_worlds"
    specs = world_specs(groups, where)
    check_training_worlds(specs, where)
    return specs


def load_world_from_spec(spec: dict) -> WorldLike:
    """The synthetic world of one spec ``{name, seed, difficulty, overrides}``."""
    from wag.world import load_world

    return load_world(
        spec["name"],
        seed=int(spec["seed"]),
        difficulty=spec.get("difficulty"),
        overrides=spec.get("overrides"),
    )


def _shares(n: int, k: int) -> list[int]:
    return [n // k + (1 if i < n % k else 0) for i in range(k)]


#: Chebyshev offset (metres) between the locations of consecutive worlds of a multi-world set,
#: so batches never treat samples of two different worlds as overlapping.
WORLD_OFFSET_M = 1.0e7


def world_pairs(
    data_conf: dict, split: str, progress: bool = True, world: WorldLike | None = None
) -> ArrayPairs:
    """Render (or load from the cache) ``n_<split>`` pairs of the synthetic worlds.

    ``data_conf`` keys used: ``worlds`` / ``val_worlds`` (:func:`split_worlds`; the samples are
    shared evenly between the worlds), ``n_train`` / ``n_val`` / ``n_test``, ``aerial_px``,
    ``pano_hw``, ``seed``, ``pos_jitter_frac`` (re-centre each positive aerial image so the
    location lies uniformly in the central box ``|d| < frac W``; 0 keeps the dataset's exactly
    centred image), ``captures`` and ``patches`` (:class:`wag.world.dataset.WorldPairDataset`),
    ``workers`` (worlds rendered in parallel processes). ``world`` (a loaded world) replaces
    the configured worlds.

    A world's share of more than :data:`PART` samples is the concatenation of parts of
    :data:`PART` samples, part ``p`` being the world's pair dataset with seed ``seed + 1000 p``:
    growing ``n`` keeps (and reuses the cache of) the samples already rendered. Every part is
    cached on its own, so adding worlds keeps the parts already rendered.
    """
    n = int(data_conf[f"n_{split}"])
    specs = [None] if world is not None else split_worlds(data_conf, split)
    jobs = [
        (w, spec, count)
        for w, (spec, count) in enumerate(zip(specs, _shares(n, len(specs)), strict=True))
        if count > 0
    ]
    bar = tqdm(
        total=n,
        desc=f"pairs {split} ({len(jobs)} worlds)",
        unit="pair",
        disable=not progress or len(jobs) < 2,
    )
    workers = int(data_conf.get("workers") or 1)
    if workers > 1 and len(jobs) > 1:
        results = _shares_in_processes(data_conf, split, jobs, workers, bar)
    else:
        inner = progress and len(jobs) < 2
        results = {}
        for w, spec, count in jobs:
            results[w] = _world_share(data_conf, split, spec, count, inner, world)
            bar.update(count)
    bar.close()
    return _joined_worlds([results[w] for w, _, _ in jobs], split)


def _shares_in_processes(
    data_conf: dict, split: str, jobs: list[tuple[int, Any, int]], workers: int, bar: Any
) -> dict[int, tuple[dict, float, dict]]:
    """:func:`_world_share` of every job ``(w, spec, count)`` in ``workers`` processes (no inner
    progress bars), keyed by ``w``; ``bar`` advances as each world's share comes in."""
    from concurrent.futures import ProcessPoolExecutor, as_completed

    results: dict[int, tuple[dict, float, dict]] = {}
    with ProcessPoolExecutor(min(workers, len(jobs))) as ex:
        futs = {
            ex.submit(_world_share, data_conf, split, spec, count, False): (w, count)
            for w, spec, count in jobs
        }
        for fut in as_completed(futs):
            w, count = futs[fut]
            results[w] = fut.result()
            bar.update(count)
    return results


def _joined_worlds(parts: list[tuple[dict, float, dict]], split: str) -> ArrayPairs:
    """One :class:`ArrayPairs` of the worlds' shares ``(arrays, footprint_m, identity)``, in
    order, each world's locations moved by its own :data:`WORLD_OFFSET_M` (so the batch sampler
    keeps the worlds apart)."""
    out = {k: np.concatenate([p[0][k] for p in parts]) for k in parts[0][0]}
    offsets = np.concatenate(
        [np.full(len(p[0]["xy"]), i * WORLD_OFFSET_M) for i, p in enumerate(parts)]
    )
    xy = out["xy"] + offsets[:, None]
    footprints = {p[1] for p in parts}
    ids = [p[2] for p in parts]
    return ArrayPairs(
        out["ground"],
        out["aerial_pos"],
        out["aerial_semi"],
        xy,
        out["semi_offset_xy"],
        footprint_m=float(max(footprints)),
        name=f"{split}",
        world_version=ids[0]["world_version"],
        world_identity=ids[0] if len(ids) == 1 else {"worlds": ids},
        worlds=[
            {
                "preset": i["world_preset"],
                "seed": i["world_seed"],
                "difficulty": i.get("world_difficulty"),
            }
            for i in ids
        ],
    )


def _world_share(
    data_conf: dict, split: str, spec: dict | None, count: int, progress: bool, world: Any = None
) -> tuple[dict[str, np.ndarray], float, dict]:
    """``(arrays, footprint_m, identity)`` of one world's ``count`` samples (cached parts)."""
    world = world if world is not None else load_world_from_spec(spec)
    aerial_px = int(data_conf["aerial_px"])
    pano_hw = tuple(int(v) for v in data_conf["pano_hw"])
    seed = int(data_conf["seed"]) + {"train": 0, "val": 1, "test": 2}[split]
    jitter = float(data_conf.get("pos_jitter_frac") or 0.0)
    style = {"captures": data_conf.get("captures") or "world", "patches": data_conf.get("patches")}
    parts = []
    footprint = None
    for p, start in enumerate(range(0, count, PART)):
        arrays, footprint = _render_part(
            world,
            split,
            min(PART, count - start),
            seed + 1000 * p,
            aerial_px,
            pano_hw,
            jitter,
            progress,
            **style,
        )
        parts.append(arrays)
    out = {k: np.concatenate([a[k] for a in parts]) for k in parts[0]}
    ident = {**world_identity(world), "world_difficulty": getattr(world, "difficulty", None)}
    return out, float(footprint), ident


def _render_part(
    world,
    split: str,
    n: int,
    seed: int,
    aerial_px: int,
    pano_hw: tuple[int, int],
    jitter: float,
    progress: bool,
    captures: str = "world",
    patches: Any = None,
) -> tuple[dict[str, np.ndarray], float]:
    """``(arrays, footprint_m)`` of ``n`` pairs of ``world`` drawn with ``seed``, rendered in
    blocks of :data:`CHUNK` samples cached under the part's key, or read back from that cache."""
    key = {
        **world_identity(world),
        "split": split,
        "n": n,
        "aerial_px": aerial_px,
        "pano_hw": list(pano_hw),
        "seed": seed,
        "pos_jitter_frac": jitter,
    }
    ds = world.pair_dataset(
        split,
        n,
        aerial_px=aerial_px,
        pano_size=pano_hw,
        seed=seed,
        captures=captures,
        patches=None if patches is None else tuple(patches),
    )
    if captures != "world" or patches is not None:  # keys of caches made before these options
        key.update(_style_key(ds, captures, patches))
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    folder = data_root() / "cache" / "pairs" / f"{split}-n{n}-{digest}"
    # render in the world's chunk order (each city chunk is built about once), in blocks saved
    # atomically with their sha256 recorded beside them (a block replaced, truncated or without
    # its record is rendered again, never trained on); a block file records its sample indices
    order = np.asarray(
        ds.chunk_order() if hasattr(ds, "chunk_order") else np.arange(n), dtype=np.int64
    )
    out: dict[str, np.ndarray] = {}
    bar = tqdm(total=n, desc=f"pairs {split} (seed {seed})", unit="pair", disable=not progress)
    for b, start in enumerate(range(0, n, CHUNK)):
        idx = order[start : start + CHUNK]
        arrays = _cached_or_rendered_block(
            ds, idx, folder / f"block{b:05d}.npz", folder, seed, jitter, aerial_px
        )
        _place_block(out, arrays, idx, n)
        bar.update(len(idx))
    bar.close()
    if not (folder / "key.json").exists():
        from wag.io import write_json

        write_json(folder / "key.json", key)
    return out, float(ds.footprint_m)


def _style_key(ds, captures: str, patches: Any) -> dict:
    """The cache key's entries for ``captures`` and ``patches`` other than the defaults (with the
    sha256 of the sampled locations)."""
    xy = np.ascontiguousarray(ds.locations_xy, dtype=np.float64)
    return {
        "captures": captures,
        "patches": None if patches is None else list(patches),
        "locations_sha256": hashlib.sha256(xy.tobytes()).hexdigest(),
    }


def _cached_or_rendered_block(
    ds, idx: np.ndarray, path: Path, folder: Path, seed: int, jitter: float, aerial_px: int
) -> dict[str, np.ndarray]:
    """The block of samples ``idx`` from its checked cache file ``path``, or rendered and saved
    there; a cached block of other samples is a ``ValueError``."""
    arrays = read_checked(path, load_npz_bytes, "training pair cache")
    if arrays is not None:
        if not np.array_equal(arrays.get("index"), idx):
            raise ValueError(
                f"pair cache block {path} holds other samples than expected (the world changed "
                f"without a new version?); delete {folder} and rerun"
            )
        return arrays
    arrays = _render_block(ds, idx, seed, jitter, aerial_px)
    with checked_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)
    return arrays


def _render_block(
    ds, idx: np.ndarray, seed: int, jitter: float, aerial_px: int
) -> dict[str, np.ndarray]:
    """The samples ``idx`` of ``ds`` as arrays (with ``index``), positives re-centred by
    ``jitter`` (:func:`_jittered_positive`) when it is above 0."""
    samples = [ds[int(k)] for k in idx]
    g, ap, asemi, xy, off = stack_samples(samples)
    if jitter > 0:
        ap = np.stack(
            [
                _jittered_positive(ds, s, int(k), seed, jitter, aerial_px)
                for k, s in zip(idx, samples)
            ]
        )
    return {
        "index": idx,
        "ground": g,
        "aerial_pos": ap,
        "aerial_semi": asemi,
        "xy": xy,
        "semi_offset_xy": off,
    }


def _place_block(out: dict[str, np.ndarray], arrays: dict, idx: np.ndarray, n: int) -> None:
    """Write a block's arrays (all but ``index``) into rows ``idx`` of ``out``'s ``(n, ...)``
    arrays, making each at its first block."""
    for k, v in arrays.items():
        if k == "index":
            continue
        if k not in out:
            out[k] = np.empty((n, *v.shape[1:]), v.dtype)
        out[k][idx] = v


def _jittered_positive(ds, sample, k: int, seed: int, frac: float, px: int) -> np.ndarray:
    """The positive aerial image re-centred so the location sits uniformly in ``|d| < frac W``,
    in the sample's own aerial capture.

    With ``frac = 0.25`` the location is anywhere in the central box, the paper's (and VIGOR's)
    definition of a positive pair; the grid tiles of the database are such positives.
    """
    rng = np.random.default_rng([seed, k, 5151])
    d = rng.uniform(-frac, frac, 2) * sample.footprint_m
    capture = ds.aerial_capture(k) if hasattr(ds, "aerial_capture") else "aerial"
    return ds.world.render_aerial(np.asarray(sample.xy) - d, sample.footprint_m, px, capture)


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
