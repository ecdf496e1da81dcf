"""The similarity only where the particles are, and ``max(s)`` without reading the whole map.

The Gaussian measurement model (Eq. 4) weighs a particle by ``z = max(s) - s_k``. The particles
need ``s_k`` only on the tiles they occupy (at most one per particle), but ``max(s)`` is over the
whole map, so the exact step still reads every tile: 2.2 GB of int8 at country scale
(:mod:`wag.studies.scale`). Two ways to a step that does not:

* :class:`OccupiedSimilarity` is what :meth:`wag.filter.ParticleFilter.step` takes in place of
  the ``(n_tiles,)`` array: ``s_k`` computed on demand for the occupied tiles only
  (:meth:`wag.tiles.similarity.TileEmbeddings.similarity_at`), with a given ``max(s)``;
* :class:`MaxIndex` gives that maximum approximately: an inverted file (IVF) over the tile
  embeddings. FAISS clusters the tiles (spherical k-means) and finds a query's ``nprobe`` best
  clusters; the tiles of those clusters are then scored exactly from the stored embeddings. The
  value returned is a true similarity of a real tile, so it never exceeds ``max(s)``; it equals
  it whenever the best tile is in a probed cluster (always with ``nprobe = nlist``). The index
  stores only the centroids and one int32 list entry per tile (64 MB at 16.8M tiles), not a
  second copy of the embeddings.

``max_search="exact"`` keeps the full pass for the maximum (the same weights as the full
similarity, up to the float rounding of a gathered product). ``"ivf"`` is the approximation;
its cost on the estimate is measured on C-1 in the README ("From a city to a country").
FAISS (``faiss-cpu``) is an optional extra: ``pip install -e '.[scale]'``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import torch

from wag.errors import UserError
from wag.tiles.similarity import TileEmbeddings

INSTALL_HINT = "pip install -e '.[scale]'"
MAX_SEARCH = ("exact", "ivf")


def has_faiss() -> bool:
    """Whether FAISS (the ``scale`` extra) imports."""
    try:
        import faiss  # noqa: F401
    except ImportError:
        return False
    return True


def require_faiss() -> Any:
    """The ``faiss`` module, or a :class:`UserError` that says how to install it."""
    try:
        import faiss
    except ImportError:
        raise UserError(
            f"max_search='ivf' needs FAISS, an optional extra: {INSTALL_HINT}"
        ) from None
    return faiss


class OccupiedSimilarity:
    """The similarity of one query, evaluated only at the tiles asked for, and the map's maximum.

    Args:
        tiles: the tile embeddings (:class:`~wag.tiles.similarity.TileEmbeddings`).
        query: ``(D,)`` float32 unit query embedding.
        s_max: ``max(s)`` over the map (:meth:`MaxIndex.max`, or the full pass:
            ``tiles.similarity(query).max()``).
        full: the full ``(n_tiles,)`` similarity when the caller has it anyway (for the
            metrics and the Rerun heat map: the record's ``similarity``); the weights never
            read it.
    """

    def __init__(
        self,
        tiles: TileEmbeddings,
        query: np.ndarray,
        s_max: float,
        full: np.ndarray | None = None,
    ) -> None:
        self.tiles, self.query, self.s_max = tiles, np.asarray(query, np.float32), float(s_max)
        self.full = full
        self.n_tiles = tiles.n_tiles
        self.evaluated = 0  # distinct tiles scored by the last call of at()

    def at(self, idx: np.ndarray) -> np.ndarray:
        """``(N,) float32`` ``s`` at the flat tile indices ``idx`` (``-1``, off the map, reads
        0; the filter gives those particles no weight). Each distinct tile is scored once."""
        idx = np.asarray(idx, dtype=np.int64)
        t = torch.from_numpy(idx)
        uniq, inverse = torch.unique(t, return_inverse=True)
        u = uniq.numpy()
        start = 1 if len(u) and u[0] < 0 else 0
        vals = np.zeros(len(u), np.float32)
        vals[start:] = self.tiles.similarity_at(self.query, u[start:])
        self.evaluated = len(u) - start
        return vals[inverse.numpy()]


def exact_best(tiles: TileEmbeddings, query: np.ndarray, block: int = 1 << 18) -> tuple[float, int]:
    """``(s, tile)`` of the best tile, from the stored rows as :meth:`MaxIndex.max` scores them,
    a block of rows at a time (a reference for the index; few MB of temporaries)."""
    q = torch.from_numpy(np.ascontiguousarray(query, dtype=np.float32))
    best, tile = -math.inf, -1
    with torch.no_grad():
        for i in range(0, tiles.n_tiles, block):
            s = torch.mv(tiles.rows(i, i + block), q)
            k = int(torch.argmax(s))
            if float(s[k]) > best:
                best, tile = float(s[k]), i + k
    return best, tile


def default_nlist(n_tiles: int) -> int:
    """:class:`MaxIndex`'s default cluster count for ``n_tiles``: ``max(16, sqrt(n) / 4)``."""
    return max(16, int(math.sqrt(n_tiles) / 4))


class MaxIndex:
    """An approximate ``max(s)``: an inverted file over ``tiles``, scored exactly.

    Args:
        tiles: the tile embeddings (kept by reference: the lists index its rows).
        nlist: clusters (default ``max(16, sqrt(n) / 4)``: 64 for Chicago's 65,536 tiles, 1,024
            for 16.8M).
        nprobe: clusters scored per query (default 4: at Chicago scale 6 % of the tiles, at
            country scale 0.4 %).
        rng: draws the k-means training sample and seeds FAISS (deterministic).
        train_per_list: training rows per cluster (FAISS's advice is 39 to 256).
        block: rows assigned at a time while building (bounds the float32 temporaries).
    """

    def __init__(
        self,
        tiles: TileEmbeddings,
        nlist: int | None = None,
        nprobe: int = 4,
        rng: np.random.Generator | None = None,
        train_per_list: int = 64,
        block: int = 1 << 18,
    ) -> None:
        faiss = require_faiss()
        n, d = tiles.n_tiles, tiles.dim
        nlist = int(nlist or default_nlist(n))
        if not 1 <= nlist <= n:
            raise ValueError(f"nlist={nlist}: between 1 and the number of tiles ({n})")
        if not 1 <= int(nprobe) <= nlist:
            raise ValueError(f"nprobe={nprobe}: between 1 and nlist ({nlist})")
        rng = rng if rng is not None else np.random.default_rng(0)
        t0 = time.perf_counter()
        k = min(n, nlist * int(train_per_list))
        sample = np.sort(rng.choice(n, size=k, replace=False))
        x = tiles.rows(0, n)[torch.from_numpy(sample)] if n <= block else _gather(tiles, sample)
        km = faiss.Kmeans(d, nlist, niter=20, spherical=True, seed=int(rng.integers(2**31)))
        km.train(np.ascontiguousarray(x.numpy(), dtype=np.float32))
        centroids = np.ascontiguousarray(km.centroids, dtype=np.float32)
        coarse = faiss.IndexFlatIP(d)
        coarse.add(centroids)
        assign = np.empty(n, np.int32)
        for i in range(0, n, block):  # each tile to its best centroid
            rows = np.ascontiguousarray(tiles.rows(i, min(n, i + block)).numpy())
            _, a = coarse.search(rows, 1)
            assign[i : i + len(rows)] = a[:, 0]
        order = np.argsort(assign, kind="stable").astype(np.int32)
        counts = np.bincount(assign, minlength=nlist)
        self.offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.lists = order  # tiles of cluster c: lists[offsets[c]:offsets[c + 1]]
        self.tiles, self.coarse, self.centroids = tiles, coarse, centroids
        self.nlist, self.nprobe = nlist, int(nprobe)
        self.build_s = time.perf_counter() - t0
        self.scanned = 0  # tiles scored by the last call of max()

    def with_tiles(self, tiles: TileEmbeddings) -> MaxIndex:
        """The same clusters over another storage of the same rows (e.g. the int8 copy)."""
        if (tiles.n_tiles, tiles.dim) != (self.tiles.n_tiles, self.tiles.dim):
            raise ValueError(
                f"tiles are {tiles.n_tiles} x {tiles.dim}; the index was built on "
                f"{self.tiles.n_tiles} x {self.tiles.dim}"
            )
        out = object.__new__(MaxIndex)
        out.__dict__.update(self.__dict__)
        out.tiles, out.scanned = tiles, 0
        return out

    @property
    def nbytes(self) -> int:
        """Bytes the index adds to the tile embeddings: centroids, lists and offsets."""
        return self.centroids.nbytes + self.lists.nbytes + self.offsets.nbytes

    def candidates(self, query: np.ndarray, nprobe: int | None = None) -> np.ndarray:
        """The tiles of the query's ``nprobe`` best clusters (flat indices, int64)."""
        q = np.ascontiguousarray(np.asarray(query, np.float32).reshape(1, -1))
        _, best = self.coarse.search(q, int(nprobe or self.nprobe))
        parts = [self.lists[self.offsets[c] : self.offsets[c + 1]] for c in best[0] if c >= 0]
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)

    def max(self, query: np.ndarray, nprobe: int | None = None) -> tuple[float, int]:
        """``(s, tile)``: the best exact similarity among the candidates and its tile; a lower
        bound of ``max(s)``, equal to it when the best tile is among them."""
        cand = self.candidates(query, nprobe)
        self.scanned = len(cand)
        s = self.tiles.similarity_at(query, cand)
        k = int(np.argmax(s))
        return float(s[k]), int(cand[k])


def _gather(tiles: TileEmbeddings, rows: np.ndarray, block: int = 1 << 18) -> torch.Tensor:
    """``tiles``' sorted ``rows`` as float32, dequantised a block of rows at a time."""
    out, start = [], 0
    for i in range(0, tiles.n_tiles, block):
        stop = int(np.searchsorted(rows, i + block))
        if stop > start:
            out.append(tiles.rows(i, i + block)[torch.from_numpy(rows[start:stop] - i)])
        start = stop
    return torch.cat(out) if out else torch.zeros((0, tiles.dim))
