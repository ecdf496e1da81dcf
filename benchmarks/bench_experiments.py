r"""End-to-end numbers of the experiments.

1. Speed: a whole Chicago run (150 steps, 100,000 particles, 65,536 tiles) from cached tile and
   route embeddings, without logging, timed end to end (similarity GEMV + filter + metrics per
   step), and its ratio to the paper's 1.28 s per step for the similarity alone.
2. Storage dtype: the same experiment with the tile database stored as float32, bfloat16 and
   int8: per-step similarity time and what it does to localization accuracy (median final and
   average error over seeds).

    .venv/bin/python benchmarks/bench_experiments.py                 # both, on the synthetic world
    .venv/bin/python benchmarks/bench_experiments.py --only speed --repeats 3
    .venv/bin/python benchmarks/bench_experiments.py --only dtype --seeds 0-4 \
        --experiments chicago-c1
    .venv/bin/python benchmarks/bench_experiments.py --synthetic     # a random database
                                                                     # (no world, no network)

Timings are medians over repeats measured side by side in one process (the machine is shared).
Results are printed and written to ``runs/benchmarks/experiments.json`` (``--out``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import report

from wag.experiments import RunInputs, make_config, parse_seeds, track_route
from wag.experiments.runner import initial_distribution
from wag.system.presets import PAPER_SIMILARITY_S_PER_STEP_CHICAGO, STORAGE_DTYPES
from wag.system.seeding import filter_rng, scenario_rng


def synthetic_inputs(
    conf: dict, n_steps: int = 150, dim: int = 128, dtype: str = "float32"
) -> RunInputs:
    """A random unit-vector database over the Chicago grid and a 150-step route whose queries are
    the true tile's vector plus noise: the full-size workload without a world or a network."""
    from wag.filter.measurement import GaussianModel
    from wag.geo import CHICAGO

    grid = CHICAGO.grid
    rng = np.random.default_rng(0)
    e = rng.standard_normal((grid.n_tiles, dim)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    heading = np.repeat(np.arange(n_steps // 10 + 1) * np.pi / 2, 10)[:n_steps]
    xy = np.cumsum(np.c_[np.cos(heading), np.sin(heading)] * 250.0, axis=0) + [7000.0, 7000.0]
    q = e[grid.index_of_xy(xy)] + 0.1 * rng.standard_normal((n_steps, dim)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    from wag.tiles.similarity import TileEmbeddings

    return RunInputs(
        grid, xy, TileEmbeddings(e, dtype=dtype), q.astype(np.float32), GaussianModel(0.1)
    )


def one_run(inputs: RunInputs, conf: dict, seed: int = 0):
    from wag.world import odometry

    truth = np.asarray(inputs.truth_xy)
    odo = odometry(
        truth, conf["odometry_noise_frac"], scenario_rng(conf["experiment"], seed, "odometry")
    )
    init = initial_distribution(conf, truth[0], seed)
    t0 = time.perf_counter()
    steps = track_route(
        inputs, odo, init, conf, filter_rng(conf["experiment"], conf["system"]["name"], seed)
    )
    return time.perf_counter() - t0, steps


def prepare_dtypes(
    args: argparse.Namespace, ckpt: dict
) -> dict[str, tuple[dict, RunInputs, float]]:
    """Per storage dtype: its configuration, its run inputs (synthetic, or from the caches) and
    the seconds they took to load."""
    prepared = {}
    for dtype in args.dtypes:
        c = make_config("chicago-c1", "wag", {"embedding": {"storage_dtype": dtype}, **ckpt})
        t0 = time.perf_counter()
        if args.synthetic:
            inputs = synthetic_inputs(c, dtype=dtype)
        else:
            from wag.experiments.inputs import prepare_inputs

            inputs = prepare_inputs(c, progress=False)  # from the caches now
        prepared[dtype] = (c, inputs, time.perf_counter() - t0)
    return prepared


def speed_row(c: dict, inputs: RunInputs, load_s: float, runs: list) -> dict:
    """One dtype's row from its timed runs: medians of the loop and of the per-step similarity
    and filter times, the speed-up over the paper's similarity, the first run's final error."""
    loops = [t for t, _ in runs]
    sims = [float(st["t_similarity_s"].median()) for _, st in runs]
    filt = [float(st["t_filter_s"].median()) for _, st in runs]
    n = len(inputs.truth_xy)
    loop = statistics.median(loops)
    per_step = loop / n
    return {
        "n_steps": n,
        "n_tiles": inputs.grid.n_tiles,
        "n_particles": c["n_particles"],
        "load_from_cache_s": load_s,
        "loop_s_median": loop,
        "loop_s_all": loops,
        "per_step_ms": 1e3 * per_step,
        "similarity_ms_median": 1e3 * statistics.median(sims),
        "filter_ms_median": 1e3 * statistics.median(filt),
        "speedup_vs_paper_similarity": PAPER_SIMILARITY_S_PER_STEP_CHICAGO / per_step,
        "final_error_m": float(runs[0][1]["error_m"].iloc[-1]),
    }


def print_speed(dtype: str, row: dict, repeats: int) -> None:
    """One dtype's speed line."""
    print(
        f"[speed {dtype:>8}] {row['n_steps']} steps, {row['n_particles']} particles, "
        f"{row['n_tiles']} tiles: "
        f"loop {row['loop_s_median']:.2f} s (median of {repeats}), "
        f"{row['per_step_ms']:.1f} ms/step "
        f"(similarity {row['similarity_ms_median']:.1f} ms, "
        f"filter {row['filter_ms_median']:.1f} ms); "
        f"{row['speedup_vs_paper_similarity']:.0f}x faster than the paper's "
        f"{PAPER_SIMILARITY_S_PER_STEP_CHICAGO} s/step for the similarity alone; "
        f"inputs from cache {row['load_from_cache_s']:.2f} s",
        flush=True,
    )


def bench_speed(args: argparse.Namespace) -> dict:
    """Whole Chicago runs per storage dtype, repeats interleaved round-robin (a noisy neighbour
    slows every dtype alike); the first preparation (embedding and caching) timed apart."""
    ckpt = {"system": {"checkpoint": args.checkpoint}}
    conf = make_config("chicago-c1", "wag", ckpt)
    out: dict = {
        "paper_similarity_s_per_step": PAPER_SIMILARITY_S_PER_STEP_CHICAGO,
        "by_dtype": {},
        "checkpoint": args.checkpoint,
    }
    t0 = time.perf_counter()
    if not args.synthetic:
        from wag.experiments.inputs import prepare_inputs

        prepare_inputs(conf, progress=True)  # embeds and caches on the first call
    out["prepare_first_s"] = time.perf_counter() - t0
    prepared = prepare_dtypes(args, ckpt)
    runs: dict[str, list] = {d: [] for d in args.dtypes}
    for _ in range(args.repeats):  # round-robin: a noisy neighbour slows every dtype alike
        for dtype in args.dtypes:
            c, inputs, _ = prepared[dtype]
            runs[dtype].append(one_run(inputs, c))
    for dtype in args.dtypes:
        row = speed_row(*prepared[dtype], runs[dtype])
        out["by_dtype"][dtype] = row
        print_speed(dtype, row, args.repeats)
    return out


def bench_dtype(args: argparse.Namespace) -> dict:
    """Localization accuracy per storage dtype: the same experiments and seeds, runs under
    ``--runs-dir/dtype-<dtype>`` (reused when up to date)."""
    from wag.experiments.runner import run_many
    from wag.experiments.table import aggregate, load_summaries

    seeds = parse_seeds(args.seeds)
    out: dict = {"experiments": args.experiments, "seeds": seeds, "rows": []}
    for dtype in args.dtypes:
        runs = Path(args.runs_dir) / f"dtype-{dtype}"
        t0 = time.perf_counter()
        run_many(
            args.experiments,
            ["wag"],
            seeds,
            runs,
            {"embedding": {"storage_dtype": dtype}},
            rerun=False,
            progress=False,
            log=lambda s: None,
        )
        took = time.perf_counter() - t0
        df = load_summaries(runs, args.experiments)
        for _, r in aggregate(df).iterrows():
            sub = df[df["experiment"] == r["experiment"]]
            row = {
                "dtype": dtype,
                "experiment": r["experiment"],
                "n_seeds": int(r["n_seeds"]),
                "n_converged": int(r["n_converged"]),
                "final_error_m_median": r["final_error_m_median"],
                "average_error_m_median": r["average_error_m_median"],
                "convergence_step_median": r["convergence_step_median"],
                "loop_s_median": float(sub["loop_s"].median()),
                "wall_s": took,
            }
            out["rows"].append(row)
            print(
                f"[dtype {dtype:>8}] {r['experiment']}: "
                f"{row['n_converged']}/{row['n_seeds']} converged, "
                f"median final {row['final_error_m_median']:.1f} m, "
                f"average {row['average_error_m_median']:.1f} m, "
                f"convergence step {row['convergence_step_median']}, "
                f"loop {row['loop_s_median']:.2f} s",
                flush=True,
            )
    return out


def publish(results: dict, args: argparse.Namespace) -> None:
    """The ``experiments`` section of docs/benchmarks.md: speed per dtype, accuracy per dtype."""
    tables = []
    if "speed" in results:
        sp = results["speed"]
        rows = [
            [
                d,
                r["loop_s_median"],
                r["per_step_ms"],
                r["similarity_ms_median"],
                r["filter_ms_median"],
                f"{r['speedup_vs_paper_similarity']:.0f} x",
            ]
            for d, r in sp["by_dtype"].items()
        ]
        r0 = next(iter(sp["by_dtype"].values()))
        where = (
            "a random database" if args.synthetic else f"cached embeddings of `{args.checkpoint}`"
        )
        tables.append(
            report.table(
                [
                    "tile dtype",
                    "run (s)",
                    "per step (ms)",
                    "similarity (ms)",
                    "filter (ms)",
                    "vs the paper",
                ],
                rows,
                f"A whole Chicago run ({r0['n_steps']} steps, {r0['n_particles']:,} particles, "
                f"{r0['n_tiles']:,} tiles) from {where}, no logging; 'vs the paper': its "
                f"{PAPER_SIMILARITY_S_PER_STEP_CHICAGO} s per step for the similarity alone "
                "over our whole step:",
            )
        )
    if "dtype" in results:
        rows = [
            [
                r["dtype"],
                r["experiment"],
                f"{r['n_converged']}/{r['n_seeds']}",
                r["final_error_m_median"],
                r["average_error_m_median"],
                r["convergence_step_median"],
                r["loop_s_median"],
            ]
            for r in results["dtype"]["rows"]
        ]
        tables.append(
            report.table(
                [
                    "tile dtype",
                    "experiment",
                    "converged",
                    "final error (m)",
                    "average error (m)",
                    "convergence step",
                    "run (s)",
                ],
                rows,
                f"Accuracy per storage dtype, `wag` system, seeds {args.seeds} (medians):",
            )
        )
    report.publish_tables(
        "experiments",
        tables,
        state="Warm: tile and route embeddings from the cache (the first preparation "
        "is timed apart).",
        repeats=f"{report.medians(args.repeats, 'runs')} per dtype, interleaved round-robin; "
        f"{args.threads} torch threads.",
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--only", choices=["speed", "dtype"], default=None)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--dtypes", nargs="+", default=list(STORAGE_DTYPES), choices=STORAGE_DTYPES)
    p.add_argument(
        "--synthetic", action="store_true", help="speed on a random database (no world, no network)"
    )
    p.add_argument("--experiments", nargs="+", default=["chicago-c1", "chicago-c2", "chicago-c3"])
    p.add_argument("--seeds", default="0-4")
    p.add_argument("--runs-dir", default="runs/bench")
    p.add_argument("--out", type=Path, default=Path("runs") / "benchmarks" / "experiments.json")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument(
        "--checkpoint", default="trinomial", help="network of the speed runs (default trinomial)"
    )
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    results: dict = {"argv": sys.argv[1:]}
    if args.only in (None, "speed"):
        results["speed"] = bench_speed(args)
    if args.only in (None, "dtype") and not args.synthetic:
        results["dtype"] = bench_dtype(args)
    from wag.io import write_json

    write_json(args.out, results)
    print(f"wrote {args.out}")
    publish(results, args)
    print(
        json.dumps({k: v for k, v in results.items() if k != "argv"}, indent=1, default=str)[:2000]
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
