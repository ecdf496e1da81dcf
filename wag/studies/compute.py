"""What one similarity costs on this machine (notebook 05, Fig. computation): the filter's
per-step similarity timed against random unit databases, beside the paper's figure.

:mod:`wag.figures.compute` holds the cost model (tiles, bytes and seconds per area) and draws it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from wag.config import merge
from wag.system.presets import PAPER_SIMILARITY_S_PER_TILE

#: The embedding sizes timed: the project's networks' (128) and the size the paper's storage
#: figures assume (4096: ``wag.figures.compute.PAPER_EMBED_DIM``; a test keeps the two equal).
TIMED_DIMS = (128, 4096)


def measure_seconds_per_similarity(
    make_scorer: Callable[[np.ndarray], Callable[[np.ndarray], np.ndarray]],
    n_tiles: int,
    dim: int,
    rng: np.random.Generator,
    repeats: int = 7,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Median seconds per tile of one query's similarity against a random unit database.

    Args:
        make_scorer: ``(n_tiles, dim) float32 tile embeddings -> (query (dim,) -> (n_tiles,))``,
            e.g. ``lambda e: TileEmbeddings(e).similarity`` (the filter's per-step similarity);
            building it (copies, conversions) is not timed.
        n_tiles, dim: database size and embedding size.
        rng: seeded generator for the random embeddings.
        repeats: timed calls after one warm-up; the median is returned, divided by ``n_tiles``.
        clock: the timer; ``time.thread_time`` (CPU time of this thread) is robust to other jobs
            preempting a shared machine when the scorer runs single-threaded in this thread.
    """
    if n_tiles < 1 or dim < 1 or repeats < 1:
        raise ValueError(
            f"n_tiles, dim and repeats must be positive; got {n_tiles}, {dim}, {repeats}"
        )
    tiles = rng.standard_normal((n_tiles, dim), dtype=np.float32)
    tiles /= np.linalg.norm(tiles, axis=1, keepdims=True)
    query = tiles[int(rng.integers(n_tiles))].copy()
    score = make_scorer(tiles)
    out = np.asarray(score(query))
    if out.shape != (n_tiles,):
        raise ValueError(
            f"the scorer must return ({n_tiles},) similarities; returned shape {out.shape}"
        )
    times = []
    for _ in range(repeats):
        t0 = clock()
        score(query)
        times.append(clock() - t0)
    return float(np.median(times)) / n_tiles


def measured_similarity_times(
    quick: bool, dims: tuple[int, ...] = TIMED_DIMS, seed: int = 0
) -> dict[int, float]:
    """Seconds per similarity on this machine with the filter's
    :class:`wag.tiles.similarity.TileEmbeddings` (float32), per embedding size: ``{dim: s}``.

    The database holds ``2^16 / (dim / 128)`` tiles (32 MB; a quarter of that in quick mode) so it
    fits in memory at any ``dim``. Timed single-threaded as CPU time of the calling thread
    (``time.thread_time``), median of repeats: wall time on a shared machine mostly measures the
    other jobs.
    """
    import torch

    from wag.tiles.similarity import TileEmbeddings

    rng = np.random.default_rng(seed)
    out = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for dim in dims:
            n = max(1024, (65536 * 128) // dim // (4 if quick else 1))
            out[dim] = measure_seconds_per_similarity(
                lambda e: TileEmbeddings(e).similarity,
                n,
                dim,
                rng,
                repeats=5 if quick else 21,
                clock=time.thread_time,
            )
    finally:
        torch.set_num_threads(threads)
    return out


def similarity_time_sources(quick: bool) -> dict[str, float]:
    """``{source: seconds per similarity}``: the paper's, then this machine's per embedding size."""
    sources = {"paper": PAPER_SIMILARITY_S_PER_TILE}
    sources.update(
        {f"this machine (1 thread), D={d}": s for d, s in measured_similarity_times(quick).items()}
    )
    return sources


#: :func:`run`'s settings: quick mode (a quarter of the tiles, fewer repeats).
DEFAULT_CONF: dict[str, Any] = {"quick": False}


def run(conf: Mapping[str, Any] | None = None) -> dict[str, float]:
    """:func:`similarity_time_sources` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.compute.run")
    return similarity_time_sources(c["quick"])
