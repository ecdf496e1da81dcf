"""Metro and country scale: what one filter step costs as the map grows (notebook 05,
``benchmarks/bench_scale.py``).

The map is a square grid of 60 m tiles with random unit embeddings (D = 128; the network is not
involved, only the sizes). For each size, measure:

- the similarity of one query against every tile, in each storage dtype (float32, bfloat16,
  int8 with per-row scales; :class:`wag.tiles.similarity.TileEmbeddings`);
- one 100,000-particle filter step (predict, weight, estimate, resample) with the measurement
  model evaluated either over every tile and gathered (``likelihood="table"``) or only at the
  particles' tiles after one pass for ``max(s)`` (``"particles"``; the same weights bit for bit,
  :class:`wag.filter.ParticleFilter`);
- the bytes each needs: the embeddings, and the per-tile table;
- the step that scores only the particles' tiles
  (:class:`wag.tiles.maxsearch.OccupiedSimilarity`) with ``max(s)`` from the full pass
  (``occupied_exact``) or from the inverted-file index (``occupied_ivf``,
  :class:`wag.tiles.maxsearch.MaxIndex`: its build time, bytes, tiles scanned, and whether it
  found the planted query's best tile). Needs FAISS (the ``scale`` extra); without it those
  columns are NaN.

The sizes of the paper's question: 65,536 tiles (Chicago, 236 km^2), 1,048,576 (a metropolitan
area, 3,800 km^2) and 16,777,216 (a small country, 60,000 km^2).

:func:`scale_rows` (and :func:`run`) give Fig. scale's rows: measured here on small maps (quick
mode), or read from ``bench_scale.py``'s output; :mod:`wag.figures.scale` draws them.
"""

from __future__ import annotations

import gc
import json
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wag.config import merge
from wag.studies import Noted

#: Tiles per side of the measured maps: Chicago, a metropolitan area, a small country.
SIDES = (256, 1024, 4096)
#: The storage dtypes measured.
DTYPES = ("float32", "bfloat16", "int8")
TILE_M = 60.0
DIM = 128


def random_unit_embeddings(
    n: int, dim: int, rng: np.random.Generator, block: int = 1 << 20
) -> np.ndarray:
    """``(n, dim)`` float32 random unit rows, made in blocks of rows (no float64 copy)."""
    out = np.empty((n, dim), dtype=np.float32)
    for i in range(0, n, block):
        e = out[i : i + block]
        rng.standard_normal(e.shape, dtype=np.float32, out=e)
        e /= np.linalg.norm(e, axis=1, keepdims=True)
    return out


def _median_ms(fn: Callable[[], Any], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def measure_scale(
    sides: Sequence[int] = SIDES,
    dtypes: Sequence[str] = DTYPES,
    n_particles: int = 100_000,
    steps: int = 15,
    repeats: int = 15,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    approx: bool = True,
) -> list[dict[str, Any]]:
    """One row per (side, dtype) with ``n_tiles``, ``area_km2``, ``dtype``, ``kernel``,
    ``similarity_ms`` (median of ``repeats``), ``embeddings_mb``, and per likelihood mode
    ``filter_ms_table`` / ``filter_ms_particles`` (median over ``steps`` steps, the similarity
    precomputed) and ``table_mb``; ``step_ms_*`` = similarity + filter. The particles start as
    the paper's Chicago prior (a 2.97 km Gaussian) in the middle of the map."""
    say = progress or (lambda _msg: None)
    rows: list[dict[str, Any]] = []
    for side in sides:
        rows += _measure_map(int(side), dtypes, n_particles, steps, repeats, seed, say, approx)
    return rows


def _random_map(side: int, seed: int, say: Callable[[str], None]) -> tuple[Any, Any, Any]:
    """A ``side`` x ``side`` map of 60 m tiles: its random unit embeddings, a query near the
    middle tile's embedding, and the grid."""
    from wag.geo import TileGrid

    n = side * side
    rng = np.random.default_rng([seed, n])
    say(f"{n:,} tiles: random embeddings")
    emb = random_unit_embeddings(n, DIM, rng)
    q = emb[n // 2 + side // 2] + 0.05 * rng.standard_normal(DIM).astype(np.float32)
    q /= np.linalg.norm(q)
    return emb, q, TileGrid((0.0, 0.0), TILE_M, side, side)


def _measure_map(
    side: int,
    dtypes: Sequence[str],
    n_particles: int,
    steps: int,
    repeats: int,
    seed: int,
    say: Callable[[str], None],
    approx: bool,
) -> list[dict[str, Any]]:
    """:func:`measure_scale`'s rows of one map, one per storage dtype."""
    import torch

    from wag.tiles.maxsearch import MaxIndex, has_faiss
    from wag.tiles.similarity import TileEmbeddings

    n = side * side
    emb, q, grid = _random_map(side, seed, say)
    # the filter sees float32 similarities whatever the storage: one timing per size
    s = TileEmbeddings(torch.from_numpy(emb)).similarity(q)
    filter_ms, table_mb = {}, {}
    for mode in ("table", "particles"):
        say(f"{n:,} tiles: filter step, likelihood={mode}")
        filter_ms[mode], table_mb[mode] = _filter_step_cost(grid, s, mode, n_particles, steps, seed)
    index = None
    if approx and has_faiss():
        say(f"{n:,} tiles: inverted-file index for max(s)")
        index = MaxIndex(TileEmbeddings(torch.from_numpy(emb)), rng=np.random.default_rng(seed))
    rows = []
    for dtype in dtypes:
        say(f"{n:,} tiles: {dtype} database")
        db = TileEmbeddings(torch.from_numpy(emb), dtype)
        sim_ms = _median_ms(lambda db=db, q=q: db.similarity(q), repeats)
        occ = _occupied_costs(
            grid, db, q, index, sim_ms, n_particles, steps, repeats, seed, float(s.max())
        )
        rows.append(
            {
                "side": side,
                "n_tiles": n,
                "area_km2": grid.area_km2,
                "dtype": dtype,
                "kernel": db.kernel,
                "similarity_ms": sim_ms,
                "embeddings_mb": db.nbytes / 1e6,
                **{f"filter_ms_{m}": v for m, v in filter_ms.items()},
                **{f"table_mb_{m}": v for m, v in table_mb.items()},
                **{f"step_ms_{m}": sim_ms + v for m, v in filter_ms.items()},
                **occ,
            }
        )
        del db
        gc.collect()
    del emb, s
    gc.collect()
    return rows


def _filter_step_cost(
    grid: Any, s: np.ndarray | Callable[[], Any], mode: str, n_particles: int, steps: int, seed: int
) -> tuple[float, float]:
    """Median ms of one filter step on similarity ``s`` with ``likelihood=mode``, and the MB of
    its per-tile table. The particles start as the paper's Chicago prior, a 2.97 km Gaussian
    near the middle of the map."""
    from wag.filter import GaussianModel, MotionModel, ParticleFilter

    pf = ParticleFilter(
        grid,
        GaussianModel(0.1),
        MotionModel(0.02),
        n_particles=n_particles,
        rng=np.random.default_rng(seed),
        compute_metrics=False,
        copy_records=False,
        likelihood=mode,
    )
    centre = np.array([grid.width_m / 2, grid.height_m / 2])
    pf.init_gaussian(centre + np.array([900.0, -1000.0]), 2970.0)
    sim = s if callable(s) else (lambda: s)  # a lazy similarity is made afresh each step
    pf.step(None, sim())  # warm-up
    u = np.array([200.0, 150.0])
    return _median_ms(lambda: pf.step(u, sim()), steps), pf.table_nbytes / 1e6


def _occupied_costs(
    grid: Any,
    db: Any,
    q: np.ndarray,
    index: Any,
    sim_ms: float,
    n_particles: int,
    steps: int,
    repeats: int,
    seed: int,
    s_max: float,
) -> dict[str, float]:
    """The occupied-tiles step's columns (module docstring): NaN without an index."""
    from wag.tiles.maxsearch import OccupiedSimilarity

    filter_ms = _filter_step_cost(
        grid, lambda: OccupiedSimilarity(db, q, s_max), "particles", n_particles, steps, seed
    )[0]
    out = {
        "filter_ms_occupied": filter_ms,
        "step_ms_occupied_exact": sim_ms + filter_ms,
        **dict.fromkeys(
            ("max_ms_ivf", "step_ms_occupied_ivf", "index_mb", "index_build_s", "ivf_scanned"),
            float("nan"),
        ),
        "ivf_found_max": float("nan"),
    }
    if index is None:
        return out
    from wag.tiles.maxsearch import exact_best

    idx = index.with_tiles(db)
    max_ms = _median_ms(lambda: idx.max(q), repeats)
    _, found = idx.max(q)
    _, exact = exact_best(db, q)
    out.update(
        max_ms_ivf=max_ms,
        step_ms_occupied_ivf=max_ms + filter_ms,
        index_mb=idx.nbytes / 1e6,
        index_build_s=idx.build_s,
        ivf_scanned=float(idx.scanned),
        ivf_found_max=float(found == exact),
    )
    return out


def scale_frame(rows: list[dict[str, Any]]) -> Any:
    """The rows as a table (pandas), one line per size and dtype."""
    import pandas as pd

    cols = [
        "n_tiles",
        "area_km2",
        "dtype",
        "kernel",
        "embeddings_mb",
        "similarity_ms",
        "filter_ms_table",
        "filter_ms_particles",
        "step_ms_table",
        "step_ms_particles",
        "step_ms_occupied_exact",
        "max_ms_ivf",
        "step_ms_occupied_ivf",
        "index_mb",
        "ivf_found_max",
    ]
    return pd.DataFrame(rows).reindex(columns=cols)


#: The quick mode's maps (tiles per side): seconds, for tests and smoke checks.
QUICK_SCALE_SIDES = (64, 128, 256)


def scale_rows(quick: bool, runs_dir: Path) -> tuple[list[dict], str]:
    """Fig. scale's measurements and a note saying where they come from: quick mode measures
    three small maps; full mode reads ``RUNS/benchmarks/scale.json`` (``bench_scale.py``: 65k to
    16.8M tiles, minutes and 15 GB), else measures the two maps that fit any laptop."""
    path = Path(runs_dir) / "benchmarks" / "scale.json"
    if quick:
        rows = measure_scale(QUICK_SCALE_SIDES, n_particles=2_000, steps=3, repeats=3)
        return rows, "Quick mode: small maps and 2,000 particles."
    if path.is_file():
        return json.loads(path.read_text())["rows"], (
            f"From {path} (benchmarks/bench_scale.py): random unit embeddings (D = 128), 60 m "
            "tiles, 100,000 particles; medians on 2 cores."
        )
    rows = measure_scale((256, 1024))
    return rows, (
        "Measured here on 65,536 and 1,048,576 tiles; run benchmarks/bench_scale.py for the "
        "16.8M-tile map (15 GB of memory)."
    )


#: :func:`run`'s settings: quick mode, the runs folder (where ``benchmarks/scale.json`` is read).
DEFAULT_CONF: dict[str, Any] = {"quick": False, "runs_dir": "runs"}


def run(conf: Mapping[str, Any] | None = None) -> Noted:
    """:func:`scale_rows` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.scale.run")
    return Noted(*scale_rows(c["quick"], Path(c["runs_dir"])))
