"""Retrieval metrics: recall@k, recall@1 % and hit rate, for positive and semi-positive queries.

Pure functions of a similarity matrix; no I/O. A query's *true* database item is the tile it
stands in. Following VIGOR, recall@k is the fraction of queries whose true item ranks in the
top ``k``; recall@1 % uses ``k = ceil(N / 100)`` for a database of ``N`` items.

*Hit rate*: VIGOR counts a top-1 retrieval as a hit when the retrieved aerial image covers the
query location. On a grid of non-overlapping tiles only the true tile covers it, which would
make the hit rate equal recall@1; here a hit is therefore a top-1 tile that is the true tile or
one of its 8 neighbours (Chebyshev distance <= 1 in ``(row, col)``): the query lies within one
tile width of the retrieved tile's footprint, the error the particle filter can still absorb.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from wag.geo import POSITIVE, SEMI_POSITIVE, TileGrid

KS = (1, 5, 10)


def ranks_of_true(sim: np.ndarray, true_col: np.ndarray) -> np.ndarray:
    """0-based rank of each query's true item: the number of items strictly more similar.

    Args:
        sim: ``(Q, N)`` float similarities (higher = more similar).
        true_col: ``(Q,)`` int column of each query's true item in ``[0, N)``.

    Returns:
        ``(Q,)`` int64 ranks (0 = retrieved first). Ties count in the query's favour.
    """
    sim = np.asarray(sim)
    true_col = np.asarray(true_col, dtype=np.int64)
    if sim.ndim != 2 or true_col.shape != (sim.shape[0],):
        raise ValueError(
            f"sim must be (Q, N) and true_col (Q,); got {sim.shape} and {true_col.shape}"
        )
    if np.any((true_col < 0) | (true_col >= sim.shape[1])):
        raise ValueError(
            f"true_col must index the {sim.shape[1]} database columns; a value is out of range"
        )
    s_true = sim[np.arange(len(true_col)), true_col]
    return np.sum(sim > s_true[:, None], axis=1).astype(np.int64)


def one_percent_k(n_database: int) -> int:
    """``k`` of recall@1 %: ``ceil(N / 100)``, at least 1."""
    return max(1, math.ceil(n_database / 100))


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
    """Recall@1/5/10, recall@1 %, hit rate and median rank.

    Args:
        sim: ``(Q, N)`` query-by-database similarities.
        true_col: ``(Q,)`` column of each query's true tile.
        db_tile_index: ``(N,)`` int flat grid index of each database column (for the hit rate).
        grid: the grid the flat indices refer to.
    """
    sim = np.asarray(sim)
    n = sim.shape[1]
    db_tile_index = np.asarray(db_tile_index, dtype=np.int64)
    if db_tile_index.shape != (n,):
        raise ValueError(f"db_tile_index must have shape ({n},); got {db_tile_index.shape}")
    if sim.shape[0] == 0:
        return metrics_from_ranks(
            np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), n, grid
        )
    ranks = ranks_of_true(sim, true_col)
    top1 = db_tile_index[np.argmax(sim, axis=1)]
    return metrics_from_ranks(ranks, top1, db_tile_index[np.asarray(true_col)], n, grid)


def metrics_from_ranks(
    ranks: np.ndarray, top1_tile: np.ndarray, true_tile: np.ndarray, n_database: int, grid: TileGrid
) -> RetrievalResult:
    """The figures of :func:`retrieval_metrics` from per-query ranks (for block-wise evaluation).

    Args:
        ranks: ``(Q,)`` 0-based rank of each query's true tile.
        top1_tile: ``(Q,)`` flat grid index of the tile retrieved first.
        true_tile: ``(Q,)`` flat grid index of the true tile.
        n_database: database size ``N``.
    """
    ranks = np.asarray(ranks)
    q = len(ranks)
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
        recall_1pct=float(np.mean(ranks < one_percent_k(n_database))),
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
    head = f"{'network':<{w}} {'queries':<14} {'n':>5} {'R@1':>6} {'R@5':>6} {'R@10':>6} {'R@1%':>6} {'hit':>6}"
    lines = [head, "-" * len(head)]
    for net, by_kind in results.items():
        for kind, r in by_kind.items():
            lines.append(
                f"{net:<{w}} {kind:<14} {r.n_queries:>5} {100 * r.recall_1:6.1f} {100 * r.recall_5:6.1f} "
                f"{100 * r.recall_10:6.1f} {100 * r.recall_1pct:6.1f} {100 * r.hit_rate:6.1f}"
            )
    return "\n".join(lines)
