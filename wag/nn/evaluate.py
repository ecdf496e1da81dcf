"""Retrieval evaluation on the synthetic world and the validation statistics of the filter.

Queries are street locations of a held-out region (``test`` or ``val``), each rendered as a
ground panorama; its true database item is the grid tile it stands in. *Positive* queries lie in
the tile's central ``W/4`` box, *semi-positive* ones elsewhere in the tile
(:meth:`wag.geo.TileGrid.classify`). The database is the region's tiles (``database="split"``)
or the whole city grid (``database="city"``).

:func:`query_statistics` gives, per query, the cosine similarity to its own tile, the maximum
over the database, ``z = max - own`` (the paper's WAG measurement, Eq. gauss) and the Euclidean
distance ``sqrt(2 - 2 s)`` (the baseline's exponential model, Eq. exp): what a measurement-model
fit needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from wag.geo import POSITIVE, SEMI_POSITIVE
from wag.nn.embed import embed_panoramas, embed_tiles
from wag.nn.model import SiameseNet
from wag.retrieval import RetrievalResult, metrics_from_ranks, ranks_of_true, top1_tiles

KINDS = {"positive": POSITIVE, "semi_positive": SEMI_POSITIVE}


@dataclass(frozen=True)
class Queries:
    """Query locations and their panoramas.

    Attributes:
        xy: ``(Q, 2)`` float64 metres.
        kind: ``(Q,)`` int8 :data:`wag.geo.POSITIVE` or :data:`wag.geo.SEMI_POSITIVE`.
        tile: ``(Q,)`` int64 flat index of the tile each query stands in.
        panos: ``(Q, H, W, 3)`` uint8.
    """

    xy: np.ndarray
    kind: np.ndarray
    tile: np.ndarray
    panos: np.ndarray


def sample_queries(
    world,
    split: str,
    n_per_kind: int,
    seed: int,
    pano_hw: tuple[int, int],
    allowed_tiles: np.ndarray | None = None,
    capture: int | None = None,
    progress: bool = True,
) -> Queries:
    """``n_per_kind`` positive and ``n_per_kind`` semi-positive street queries in ``split``.

    Args:
        allowed_tiles: flat indices the queries must stand in (default: the split's tiles).
        capture: ground capture to render (default: the world's evaluation capture).
    """
    xy, kind = query_locations(world, split, n_per_kind, seed, allowed_tiles)
    kw = {} if capture is None else {"capture": capture}
    panos = np.stack(
        [
            world.render_panorama(p, size=tuple(pano_hw), **kw)
            for p in tqdm(xy, desc=f"render {split} queries", unit="pano", disable=not progress)
        ]
    )
    return Queries(xy=xy, kind=kind, tile=world.grid.index_of_xy(xy), panos=panos)


def query_locations(
    world, split: str, n_per_kind: int, seed: int, allowed_tiles: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The locations ``(Q, 2)`` and kinds ``(Q,)`` of :func:`sample_queries` (positives first),
    drawn from ``seed``; nothing rendered."""
    rng = np.random.default_rng([seed, 4242])
    allowed = np.asarray(
        world.tile_indices_of_split(split) if allowed_tiles is None else allowed_tiles
    )
    allowed_set = np.zeros(world.grid.n_tiles, bool)
    allowed_set[allowed] = True
    picked: dict[int, list[np.ndarray]] = {POSITIVE: [], SEMI_POSITIVE: []}
    counts = {POSITIVE: 0, SEMI_POSITIVE: 0}
    for _ in range(200):
        if min(counts.values()) >= n_per_kind:
            break
        xy = world.sample_street_xy(max(64, 4 * n_per_kind), rng, split=split)
        tile = world.grid.index_of_xy(xy)
        ok = tile >= 0
        ok[ok] = allowed_set[tile[ok]]
        kind = world.grid.classify(xy)
        for code in (POSITIVE, SEMI_POSITIVE):
            take = xy[ok & (kind == code)][: n_per_kind - counts[code]]
            picked[code].append(take)
            counts[code] += len(take)
    if min(counts.values()) < n_per_kind:
        raise RuntimeError(
            f"could not sample {n_per_kind} queries of each kind in split {split!r} "
            f"(got {counts}); lower n_per_kind"
        )
    xy = np.concatenate([np.concatenate(picked[POSITIVE]), np.concatenate(picked[SEMI_POSITIVE])])
    kind = np.repeat(np.array([POSITIVE, SEMI_POSITIVE], np.int8), n_per_kind)
    return xy, kind


@dataclass(frozen=True)
class QueryStats:
    """Per-query similarity statistics against a tile database (arrays of length Q)."""

    queries: Queries
    db_tiles: np.ndarray  # (N,) flat indices of the database
    rank: np.ndarray  # 0-based rank of the own tile, ties against the query
    top1_tile: np.ndarray  # flat index of the tile retrieved first (worst case under ties)
    sim_true: np.ndarray  # cosine similarity to the own tile
    sim_max: np.ndarray  # max over the database
    dist_true: np.ndarray  # Euclidean distance to the own tile's embedding

    @property
    def z(self) -> np.ndarray:
        """``max_j s^j - s^true``, the WAG measurement at the true tile."""
        return self.sim_max - self.sim_true


def query_statistics(
    world,
    model: SiameseNet,
    queries: Queries,
    db_tiles: np.ndarray,
    tile_embeddings: np.ndarray | None = None,
    progress: bool = True,
    cache_dir=None,
) -> QueryStats:
    """Embed queries (and, unless given, the database tiles) and rank every query's own tile.

    Ranks and top-1 tiles follow :mod:`wag.retrieval`: ties count against the query.
    """
    db_tiles = np.asarray(db_tiles, dtype=np.int64)
    if tile_embeddings is None:
        tile_embeddings, _ = embed_tiles(
            world,
            model,
            size_px=model.config.aerial_px,
            cache_dir=cache_dir,
            progress=progress,
            indices=db_tiles,
        )
    col = np.full(world.grid.n_tiles, -1, np.int64)
    col[db_tiles] = np.arange(len(db_tiles))
    true_col = col[queries.tile]
    if np.any(true_col < 0):
        raise ValueError(
            "some queries stand in tiles outside the database; "
            "sample them with allowed_tiles=db_tiles"
        )
    q = embed_panoramas(model, queries.panos)
    e = torch.from_numpy(tile_embeddings)
    ranks, top1, s_true, s_max = [], [], [], []
    for start in range(0, len(q), 256):
        sim = (torch.from_numpy(q[start : start + 256]) @ e.T).numpy()  # (b, N)
        tc = true_col[start : start + 256]
        # ties count against the query (wag.retrieval); a NaN similarity is refused there
        ranks.append(ranks_of_true(sim, tc))
        top1.append(top1_tiles(sim, tc, db_tiles, world.grid))
        s_true.append(sim[np.arange(len(tc)), tc])
        s_max.append(sim.max(axis=1))
    s_true_a = np.concatenate(s_true).astype(np.float64)
    return QueryStats(
        queries=queries,
        db_tiles=db_tiles,
        rank=np.concatenate(ranks).astype(np.int64),
        top1_tile=np.concatenate(top1),
        sim_true=s_true_a,
        sim_max=np.concatenate(s_max).astype(np.float64),
        dist_true=np.sqrt(np.clip(2.0 - 2.0 * s_true_a, 0.0, None)),
    )


def results_by_kind(stats: QueryStats, grid) -> dict[str, RetrievalResult]:
    out = {}
    for name, code in KINDS.items():
        m = stats.queries.kind == code
        out[name] = metrics_from_ranks(
            stats.rank[m], stats.top1_tile[m], stats.queries.tile[m], len(stats.db_tiles), grid
        )
    return out


#: A top-1 miss at least this many tiles (Chebyshev) from the true tile counts as far.
FAR_TILES = 5


def miss_breakdown(stats: QueryStats, grid) -> dict[str, dict[str, float]]:
    """Per query kind: mean similarity to the own tile (``sim_true``) and to the best tile
    (``sim_max``), and the share of top-1 misses lying :data:`FAR_TILES` or more tiles away
    (``far_miss_share``; NaN without misses). Separates an embedding that confuses neighbours
    from one that has lost global discrimination."""
    far = (
        np.max(
            np.abs(grid.ij_of_index(stats.top1_tile) - grid.ij_of_index(stats.queries.tile)), axis=1
        )
        >= FAR_TILES
    )
    miss = stats.rank > 0
    out = {}
    for name, code in KINDS.items():
        m = stats.queries.kind == code
        n_miss = int(np.sum(m & miss))
        out[name] = {
            "sim_true": float(np.mean(stats.sim_true[m])),
            "sim_max": float(np.mean(stats.sim_max[m])),
            "far_miss_share": float(np.sum(m & miss & far) / n_miss) if n_miss else float("nan"),
        }
    return out


def evaluate_retrieval(
    world,
    model: SiameseNet,
    split: str = "test",
    n_per_kind: int = 500,
    seed: int = 0,
    database: str = "split",
    progress: bool = True,
    cache_dir=None,
    queries: Queries | None = None,
) -> tuple[dict[str, RetrievalResult], QueryStats]:
    """Recall figures for positive and semi-positive queries of ``split``.

    Args:
        database: ``"split"`` (the split's tiles) or ``"city"`` (every tile of the grid).
        queries: reuse already rendered queries (e.g. to compare two networks on the same ones).
    """
    split_tiles = np.asarray(world.tile_indices_of_split(split), dtype=np.int64)
    if database == "split":
        db = split_tiles
    elif database == "city":
        db = np.arange(world.grid.n_tiles, dtype=np.int64)
    else:
        raise ValueError(f"database must be 'split' or 'city'; got {database!r}")
    if queries is None:
        queries = sample_queries(
            world, split, n_per_kind, seed, model.config.pano_hw, split_tiles, progress=progress
        )
    stats = query_statistics(
        world,
        model,
        queries,
        db,
        progress=progress,
        cache_dir=cache_dir if database == "city" else False,
    )
    return results_by_kind(stats, world.grid), stats


def evaluate_networks(
    world,
    models: dict[str, SiameseNet],
    split: str = "test",
    n_per_kind: int = 500,
    seed: int = 0,
    database: str = "split",
    progress: bool = True,
) -> dict[str, tuple[dict[str, RetrievalResult], QueryStats]]:
    """:func:`evaluate_retrieval` of several networks (by label) on one world, on the same
    queries: rendered once per panorama size, so every network answers the same panoramas."""
    queries: dict[tuple[int, int], Queries] = {}
    out = {}
    for label, model in models.items():
        hw = tuple(int(v) for v in model.config.pano_hw)
        if hw not in queries:
            queries[hw] = sample_queries(
                world,
                split,
                n_per_kind,
                seed,
                hw,
                world.tile_indices_of_split(split),
                progress=progress,
            )
        out[label] = evaluate_retrieval(
            world, model, split, n_per_kind, seed, database, progress=progress, queries=queries[hw]
        )
    return out


def pair_similarities(
    world,
    model: SiameseNet,
    split: str = "val",
    n_per_kind: int = 300,
    seed: int = 0,
    database: str = "split",
    progress: bool = True,
) -> dict[str, np.ndarray]:
    """Validation statistics for a measurement-model fit.

    Returns a dict of ``(Q,)`` arrays: ``xy`` ``(Q, 2)``, ``kind`` (1 positive, 2 semi-positive),
    ``sim_true`` (cosine similarity to the own tile), ``sim_max`` (max over the database),
    ``z`` (``sim_max - sim_true``), ``dist_true`` (Euclidean embedding distance to the own
    tile) and ``rank``.
    """
    _, stats = evaluate_retrieval(world, model, split, n_per_kind, seed, database, progress)
    return {
        "xy": stats.queries.xy,
        "kind": stats.queries.kind,
        "sim_true": stats.sim_true,
        "sim_max": stats.sim_max,
        "z": stats.z,
        "dist_true": stats.dist_true,
        "rank": stats.rank,
    }
