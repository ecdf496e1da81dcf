"""Rerun logging budgets on a Chicago-sized run (issue 6).

A 150-step run of 100,000 particles on the 256 x 256 Chicago grid (60 m tiles), a 10,000-particle
subsample per step, a 64 x 256 panorama per step and a 4096 px JPEG map, run side by side with
and without the :class:`wag.rerun_log.RerunLogger`. Reports the file size (budget: under 40 MB)
and the logging overhead as the ratio of median wall times (budget: at most +25 % of the run;
``filter_only``, with the similarities precomputed, is the harshest case and is reported too).

    .venv/bin/python benchmarks/bench_rerun.py [--repeats 3] [--steps 150] [--keep DIR]

The run is what ``wag run`` does per step (:func:`wag.experiments.loop.track_route`): one
similarity ``s_t = E_tiles q_t`` over the 65,536-tile database (random unit embeddings, D = 128,
float32 :class:`wag.tiles.similarity.TileEmbeddings`; the query is its true tile's embedding plus
noise) and the filter step. The panoramas (64 x 256, synthetic) are made before timing, as from
a cache: a run that renders them only for the log pays that on top (see the report).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import report
import torch

from wag.filter import GaussianModel, MotionModel, ParticleFilter
from wag.geo import CHICAGO
from wag.rerun_log import RerunLogger
from wag.rerun_log.layout import clear_map_cache
from wag.tiles.similarity import TileEmbeddings

BUDGET_MB = 40.0
BUDGET_OVERHEAD = 0.25


def city_map(px: int, rng: np.random.Generator) -> np.ndarray:
    """``(px, px, 3)`` uint8 stand-in orthophoto: blocks of flat colour, streets, fine texture."""
    blocks = rng.integers(60, 200, size=(px // 32 + 1, px // 32 + 1, 3), dtype=np.uint8)
    img = np.repeat(np.repeat(blocks, 32, axis=0), 32, axis=1)[:px, :px].copy()
    img[::32, :] = 40
    img[:, ::32] = 40
    img = img.astype(np.int16) + rng.integers(-12, 13, size=(px, px, 1), dtype=np.int16)
    return np.clip(img, 0, 255).astype(np.uint8)


def scenario(n_steps: int, seed: int = 0) -> dict:
    grid = CHICAGO.grid
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = grid.bounds
    t = np.linspace(0.0, 1.0, n_steps)
    truth = np.stack(
        [x0 + (0.15 + 0.7 * t) * (x1 - x0), y0 + (0.5 + 0.3 * np.sin(4 * t)) * (y1 - y0)], axis=1
    )
    dim = 128
    emb = rng.standard_normal((grid.n_tiles, dim)).astype(np.float32)
    emb /= np.linalg.norm(emb, axis=1, keepdims=True)
    q = emb[grid.index_of_xy(truth)] + 0.08 * rng.standard_normal((n_steps, dim)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    base = np.linspace(0, 255, 256, dtype=np.float32)[None, :, None]
    panos = [
        {"panorama": np.clip(base + rng.normal(0, 20, (64, 256, 3)), 0, 255).astype(np.uint8)}
        for _ in range(n_steps)
    ]
    tiles = TileEmbeddings(emb)
    return {
        "grid": grid,
        "truth": truth,
        "odometry": np.diff(truth, axis=0),
        "tiles": tiles,
        "queries": q,
        "sims": tiles.similarities(q),
        "panos": panos,
        "map": city_map(4096, rng),
    }


def run_once(sc: dict, path: Path | None, n_particles: int, precomputed: bool = False) -> float:
    """Wall time of one run; ``precomputed`` feeds the similarities from memory (filter only)."""
    clear_map_cache()  # as in a fresh process: every logged run encodes its map
    callbacks = [RerunLogger(path)] if path is not None else []
    pf = ParticleFilter(
        sc["grid"],
        GaussianModel(sigma=0.1),
        MotionModel(noise_frac=0.02),
        n_particles=n_particles,
        rng=np.random.default_rng(1),
        callbacks=callbacks,
    )
    pf.init_gaussian(sc["truth"][0] + np.array([900.0, -1000.0]), 2970.0)
    meta = {
        "experiment": "bench",
        "system": "wag",
        "seed": 0,
        "config": {"bench": True},
        "grid": sc["grid"],
        "map_image": sc["map"],
        "tile_m": sc["grid"].tile_m,
    }
    t0 = time.perf_counter()
    sims = sc["sims"] if precomputed else (lambda t: sc["tiles"].similarity(sc["queries"][t]))
    pf.run(sc["odometry"], sims, sc["truth"], extras=sc["panos"], meta=meta)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument(
        "--keep", default=None, help="folder to keep the last .rrd in (default: a temporary folder)"
    )
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    sc = scenario(args.steps)
    result: dict = {
        "steps": args.steps,
        "particles": args.particles,
        "repeats": args.repeats,
        "budget": {"file_mb": BUDGET_MB, "overhead": BUDGET_OVERHEAD},
    }
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(args.keep) if args.keep else Path(tmp)
        path = out_dir / "bench" / "wag-seed0.rrd"
        for arm, precomputed in (("run", False), ("filter_only", True)):
            plain, logged = [], []
            run_once(sc, None, args.particles, precomputed)  # warm-up
            for _ in range(args.repeats):  # interleaved: drifts in machine load hit both alike
                plain.append(run_once(sc, None, args.particles, precomputed))
                logged.append(run_once(sc, path, args.particles, precomputed))
            result[arm] = {
                "median_s_without_logging": round(statistics.median(plain), 3),
                "median_s_with_logging": round(statistics.median(logged), 3),
                "overhead": round(statistics.median(logged) / statistics.median(plain) - 1.0, 4),
                "overhead_ms_per_step": round(
                    (statistics.median(logged) - statistics.median(plain)) / args.steps * 1e3, 2
                ),
            }
        result["file_mb"] = round(path.stat().st_size / 1e6, 2)
    result["ok"] = bool(
        result["file_mb"] < BUDGET_MB and result["run"]["overhead"] <= BUDGET_OVERHEAD
    )
    print(json.dumps(result, indent=2))
    publish(result, quick=args.repeats < 3 or args.steps < 150)
    return 0 if result["ok"] else 1


def publish(result: dict, quick: bool) -> None:
    """The ``rerun`` section of docs/benchmarks.md."""
    labels = {"run": "whole run", "filter_only": "filter only (similarities precomputed)"}
    rows = [
        [
            labels[arm],
            r["median_s_without_logging"],
            r["median_s_with_logging"],
            f"{100 * r['overhead']:+.0f} %",
            r["overhead_ms_per_step"],
        ]
        for arm, r in ((a, result[a]) for a in labels)
    ]
    report.publish_tables(
        "rerun",
        [
            report.table(
                [
                    "run",
                    "without logging (s)",
                    "with logging (s)",
                    "overhead",
                    "overhead (ms/step)",
                ],
                rows,
                f"A {result['steps']}-step Chicago run of {result['particles']:,} particles, "
                f"with and without the `RerunLogger` (budget: at most "
                f"+{100 * BUDGET_OVERHEAD:.0f} % on the whole run):",
            ),
            report.table(
                ["recording", "size (MB)", "budget"],
                [[".rrd file of one run", result["file_mb"], f"< {BUDGET_MB:.0f} MB"]],
            ),
        ],
        state="Warm: random unit embeddings in memory and panoramas made before timing, as "
        "from a cache; each logged run encodes its map, as a fresh process does.",
        repeats=f"{report.medians(result['repeats'], 'runs')} each way, interleaved.",
        quick=quick,
        notes=[
            "Within both budgets: "
            + ("yes." if result["ok"] else "no (the script exits with status 1).")
        ],
    )


if __name__ == "__main__":
    sys.exit(main())
