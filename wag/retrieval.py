"""Retrieval metrics: recall@k, recall@1 % and hit rate, for positive and semi-positive queries.

Pure functions of a similarity matrix; no I/O. A query's *true* database item is the tile it
stands in. Following VIGOR, recall@k is the fraction of queries whose true item ranks in the
top ``k``; recall@1 % uses ``k = ceil(N / 100)`` for a database of ``N`` items.

*Ties count against the query*, one rule for every figure: the rank of the true item is the
number of OTHER items at least as similar, and the item retrieved first is, among the items
tied for the highest similarity, the one farthest from the true tile (the worst case). A network
whose similarities have collapsed to one value therefore scores recall@1 = 0 (unless ``N = 1``),
not 1, and its hit rate is that of the worst tied item.

*Hit rate*: VIGOR counts a top-1 retrieval as a hit when the retrieved aerial image covers the
query location. On a grid of non-overlapping tiles only the true tile covers it, which would
make the hit rate equal recall@1; here a hit is therefore a top-1 tile that is the true tile or
one of its 8 neighbours (Chebyshev distance <= 1 in ``(row, col)``): the query lies within one
tile width of the retrieved tile's footprint, the error the particle filter can still absorb.
Under ties, a query is a hit only when every item tied for the top is within one tile. A query
whose true item ranks first is always a hit, so hit rate >= recall@1.

Similarities must be finite: a NaN or an infinity is refused with an error, as it would
otherwise rank arbitrarily (a NaN on the true item compares False with everything).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass

import numpy as np

from wag.geo import POSITIVE, SEMI_POSITIVE, TileGrid

KS = (1, 5, 10)


def _similarity_matrix(sim: np.ndarray) -> np.ndarray:
    """``sim`` as a ``(Q, N)`` finite float array (two reductions, no temporary array)."""
    sim = np.asarray(sim)
    if sim.ndim != 2:
        raise ValueError(f"sim must be a (Q, N) similarity matrix; got shape {sim.shape}")
    if not (np.issubdtype(sim.dtype, np.floating) or np.issubdtype(sim.dtype, np.integer)):
        raise ValueError(f"sim must hold real similarities; got dtype {sim.dtype}")
    # min and max are finite exactly when every value is (NaN and +-inf propagate into one)
    if sim.size and not (math.isfinite(sim.min()) and math.isfinite(sim.max())):
        bad = ~np.isfinite(sim)
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        raise ValueError(
            f"sim holds {int(bad.sum())} NaN or infinite similarities (first in query row {row}); "
            "recompute them from finite embeddings"
        )
    return sim


def _index_vector(x: np.ndarray, name: str, length: int, upper: int, what: str) -> np.ndarray:
    """``x`` as a ``(length,)`` int64 array of values in ``[0, upper)``, else a named error."""
    a = np.asarray(x)
    if a.shape != (length,):
        raise ValueError(f"{name} must have shape ({length},); got {a.shape}")
    if a.size and not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{name} must hold integer indices; got dtype {a.dtype}")
    a = a.astype(np.int64, copy=False)
    if a.size and (a.min() < 0 or a.max() >= upper):
        raise ValueError(
            f"{name} must index the {upper} {what}, in [0, {upper}); "
            f"got values in [{a.min()}, {a.max()}]"
        )
    return a


def ranks_of_true(sim: np.ndarray, true_col: np.ndarray) -> np.ndarray:
    """0-based rank of each query's true item, ties counted against the query.

    The rank is the number of OTHER database items whose similarity is ``>=`` the true item's,
    so a tie with the true item costs it a place: with ``N`` equal similarities the rank is
    ``N - 1``.

    Args:
        sim: ``(Q, N)`` finite float similarities (higher = more similar).
        true_col: ``(Q,)`` int column of each query's true item in ``[0, N)``.

    Returns:
        ``(Q,)`` int64 ranks (0 = retrieved first, alone).
    """
    sim = _similarity_matrix(sim)
    q, n = sim.shape
    true_col = _index_vector(true_col, "true_col", q, n, "database columns of sim")
    s_true = sim[np.arange(q), true_col]
    return np.count_nonzero(sim >= s_true[:, None], axis=1).astype(np.int64) - 1


def top1_tiles(
    sim: np.ndarray, true_col: np.ndarray, db_tile_index: np.ndarray, grid: TileGrid
) -> np.ndarray:
    """Flat grid index of the tile each query retrieves first, ties counted against the query.

    Among the items tied for the highest similarity, the one farthest (Chebyshev distance in
    ``(row, col)``) from the true tile is taken, the first such column if several are.

    Args:
        sim: ``(Q, N)`` finite float similarities.
        true_col: ``(Q,)`` int column of each query's true item.
        db_tile_index: ``(N,)`` int flat grid index of each database column.
        grid: the grid the flat indices refer to.

    Returns:
        ``(Q,)`` int64 flat tile indices.
    """
    sim = _similarity_matrix(sim)
    q, n = sim.shape
    true_col = _index_vector(true_col, "true_col", q, n, "database columns of sim")
    db = _index_vector(db_tile_index, "db_tile_index", n, grid.n_tiles, "tiles of the grid")
    if q == 0:
        return np.zeros(0, np.int64)
    best = np.argmax(sim, axis=1)
    s_max = sim[np.arange(q), best]
    top1 = db[best]
    tied = np.flatnonzero(np.count_nonzero(sim == s_max[:, None], axis=1) > 1)
    if tied.size:
        db_ij = grid.ij_of_index(db)
        true_ij = db_ij[true_col]
        for k in tied:
            cols = np.flatnonzero(sim[k] == s_max[k])
            far = np.max(np.abs(db_ij[cols] - true_ij[k]), axis=1)
            top1[k] = db[cols[np.argmax(far)]]
    return top1


def one_percent_k(n_database: int) -> int:
    """``k`` of recall@1 %: ``ceil(N / 100)`` for a database of ``N >= 1`` items."""
    if (
        isinstance(n_database, bool)
        or not isinstance(n_database, numbers.Integral)
        or n_database < 1
    ):
        raise ValueError(
            f"n_database must be the database size, an integer >= 1; got {n_database!r}"
        )
    return -(-int(n_database) // 100)


@dataclass(frozen=True)
class RetrievalResult:
    """Recall figures (fractions in ``[0, 1]``) over ``n_queries`` queries of one kind."""

    n_queries: int
    n_database: int
    recall_1: float
    recall_5: float
    recall_10: float
    recall_1pct: float
    hit_rate: float
    median_rank: float

    def to_dict(self) -> dict:
        return asdict(self)


def retrieval_metrics(
    sim: np.ndarray,
    true_col: np.ndarray,
    db_tile_index: np.ndarray,
    grid: TileGrid,
) -> RetrievalResult:
    """Recall@1/5/10, recall@1 %, hit rate and median rank (ties against the query).

    Args:
        sim: ``(Q, N)`` finite query-by-database similarities.
        true_col: ``(Q,)`` int column of each query's true tile.
        db_tile_index: ``(N,)`` int flat grid index of each database column, in
            ``[0, grid.n_tiles)`` (for the hit rate).
        grid: the grid the flat indices refer to.
    """
    sim = _similarity_matrix(sim)
    q, n = sim.shape
    db = _index_vector(db_tile_index, "db_tile_index", n, grid.n_tiles, "tiles of the grid")
    true_col = _index_vector(true_col, "true_col", q, n, "database columns of sim")
    ranks = ranks_of_true(sim, true_col)
    top1 = top1_tiles(sim, true_col, db, grid)
    return metrics_from_ranks(ranks, top1, db[true_col], n, grid)


def metrics_from_ranks(
    ranks: np.ndarray, top1_tile: np.ndarray, true_tile: np.ndarray, n_database: int, grid: TileGrid
) -> RetrievalResult:
    """The figures of :func:`retrieval_metrics` from per-query ranks (for block-wise evaluation).

    Args:
        ranks: ``(Q,)`` int 0-based rank of each query's true tile (:func:`ranks_of_true`).
        top1_tile: ``(Q,)`` int flat grid index of the tile retrieved first (:func:`top1_tiles`).
        true_tile: ``(Q,)`` int flat grid index of the true tile.
        n_database: database size ``N >= 1``.
    """
    k_1pct = one_percent_k(n_database)
    ranks = np.asarray(ranks)
    if ranks.ndim != 1:
        raise ValueError(f"ranks must be a (Q,) vector; got shape {ranks.shape}")
    q = ranks.shape[0]
    ranks = _index_vector(ranks, "ranks", q, int(n_database), "places of the database")
    top1_tile = _index_vector(top1_tile, "top1_tile", q, grid.n_tiles, "tiles of the grid")
    true_tile = _index_vector(true_tile, "true_tile", q, grid.n_tiles, "tiles of the grid")
    if q == 0:
        nan = float("nan")
        return RetrievalResult(0, int(n_database), nan, nan, nan, nan, nan, nan)
    hit = np.max(np.abs(grid.ij_of_index(top1_tile) - grid.ij_of_index(true_tile)), axis=1) <= 1
    r = {k: float(np.mean(ranks < k)) for k in KS}
    return RetrievalResult(
        n_queries=int(q),
        n_database=int(n_database),
        recall_1=r[1],
        recall_5=r[5],
        recall_10=r[10],
        recall_1pct=float(np.mean(ranks < k_1pct)),
        hit_rate=float(np.mean(hit)),
        median_rank=float(np.median(ranks)),
    )


def split_by_kind(kind: np.ndarray) -> dict[str, np.ndarray]:
    """``{"positive": mask, "semi_positive": mask}`` from :meth:`TileGrid.classify` codes."""
    kind = np.asarray(kind)
    return {"positive": kind == POSITIVE, "semi_positive": kind == SEMI_POSITIVE}


def format_table(results: dict[str, dict[str, RetrievalResult]]) -> str:
    """A plain-text table: one row per (network, query kind), recalls in percent."""
    w = max([12, *(len(n) for n in results)])
    head = (
        f"{'network':<{w}} {'queries':<14} {'n':>5} "
        f"{'R@1':>6} {'R@5':>6} {'R@10':>6} {'R@1%':>6} {'hit':>6}"
    )
    lines = [head, "-" * len(head)]
    for net, by_kind in results.items():
        for kind, r in by_kind.items():
            lines.append(
                f"{net:<{w}} {kind:<14} {r.n_queries:>5} "
                f"{100 * r.recall_1:6.1f} {100 * r.recall_5:6.1f} "
                f"{100 * r.recall_10:6.1f} {100 * r.recall_1pct:6.1f} {100 * r.hit_rate:6.1f}"
            )
    return "\n".join(lines)
