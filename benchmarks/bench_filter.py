"""Speed of the similarity kernel and the particle filter; accuracy cost of each storage dtype.

Usage::

    .venv/bin/python benchmarks/bench_filter.py               # full run, ~2-3 minutes on 2 cores
    .venv/bin/python benchmarks/bench_filter.py --quick       # fewer repetitions
    .venv/bin/python benchmarks/bench_filter.py --json out.json

Everything is a median over repetitions interleaved round-robin across the variants, so a noisy
neighbour on the shared cores slows all variants alike; ratios measured side by side are the
numbers to quote. Nothing here is asserted: the targets are printed next to the measurements.

Sections:
1. similarity of one query against 65,536 tiles per storage dtype, against the memory read
   bound (matrix bytes / bandwidth of the fastest plain read of an array of that size: a torch
   sum with 1 and 2 threads); target <= 1.5 x bound;
2. localization accuracy per storage dtype on a synthetic embedding world (Chicago grid, 150
   steps of 250 m, the paper's initialisation), same filter seeds for every dtype;
3. one 100k-particle filter step (predict, weight, estimate, resample) alone; target < 6 ms;
4. a whole 150-step Chicago run from cached embeddings (similarity + filter + metrics, no
   logging) with 1 and 2 torch threads, and the filter step measured inside that loop;
   target < 3 s, i.e. >= 64 x faster than the paper's 1.28 s per step for the similarity alone;
5. references: the filter step written the obvious way (plain numpy, float64, no
   preallocation, binary-search resampling) and filterpy's systematic resampling, as ratios.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import report
import torch
from scipy.ndimage import gaussian_filter, map_coordinates

from wag.filter import GaussianModel, MotionModel, ParticleFilter
from wag.filter.metrics import summarize
from wag.filter.resampling import Workspace, systematic
from wag.geo import CHICAGO, TileGrid
from wag.tiles.similarity import TileEmbeddings

PAPER_SIMILARITY_S_PER_STEP = 1.28  # the paper's Chicago similarity time per step


def cpu_summary() -> dict[str, object]:
    """The CPU's model and vector extensions (Linux ``/proc/cpuinfo``), and the kernels torch
    and numpy dispatch to: what the similarity ratios depend on."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name") and model in ("", "x86_64"):
                model = line.split(":", 1)[1].strip()
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pass
    wanted = ("sse4_2", "avx", "fma", "avx2", "avx512f", "avx512bw", "avx512_vnni", "amx_tile")
    out: dict[str, object] = {
        "model": model,
        "vector_extensions": [f for f in wanted if f in flags],
    }
    try:
        out["torch_capability"] = torch.backends.cpu.get_cpu_capability()
    except AttributeError:  # pragma: no cover - older torch
        pass
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as feats

        out["numpy_avx512"] = bool(feats.get("AVX512_SKX"))
    except ImportError:  # pragma: no cover
        pass
    return out


def kernel_note(te: TileEmbeddings) -> str:
    """Which kernel computes the similarity, and for int8 its error measured when it was built
    (largest |similarity - exact| against float64 with the stored matrix)."""
    if te.kernel_error is None:
        return te.kernel
    return f"{te.kernel} (max error {te.kernel_error:.2g})"


def interleaved(
    fns: dict[str, Callable[[], object]], reps: int, warmup: int = 2
) -> tuple[dict[str, float], dict[str, float]]:
    """Median seconds per call of each function, repetitions interleaved round-robin.

    Returns ``(wall, cpu)``: wall-clock medians and medians of the calling thread's CPU time
    (``time.thread_time``), which a preemption by another process on the shared cores does not
    inflate (it excludes torch's worker threads, so quote it only for single-threaded code).
    """
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(warmup):
        for f in fns.values():
            f()
    for _ in range(reps):
        for k, f in fns.items():
            c0, t0 = time.thread_time(), time.perf_counter()
            f()
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.thread_time() - c0)
    return {k: float(np.median(v)) for k, v in wall.items()}, {
        k: float(np.median(v)) for k, v in cpu.items()
    }


def with_threads(n: int, f: Callable[[], object]) -> Callable[[], object]:
    def g() -> object:
        torch.set_num_threads(n)
        return f()

    return g


# ---------------------------------------------------------------------------------------------
# Synthetic embedding world: spatially correlated tile embeddings, queries interpolated at the
# true position plus noise, so neighbouring tiles are semi-positives as in the paper.
# ---------------------------------------------------------------------------------------------


def synthetic_world(grid: TileGrid, dim: int, steps: int, noise: float, seed: int):
    rng = np.random.default_rng(seed)
    field = rng.standard_normal((grid.rows, grid.cols, dim)).astype(np.float32)
    field = gaussian_filter(field, sigma=(0.8, 0.8, 0), mode="wrap")
    tiles = field.reshape(-1, dim)
    tiles = tiles / np.linalg.norm(tiles, axis=1, keepdims=True)
    # route: heading random walk, 250 m steps, reflected off the edges (1 km margin)
    x0, y0, x1, y1 = grid.bounds
    lo, hi = np.array([x0, y0]) + 1000, np.array([x1, y1]) - 1000
    truth = [rng.uniform(lo, hi)]
    heading = rng.uniform(0, 2 * math.pi)
    for _ in range(steps - 1):
        heading += rng.normal(0, 0.35)
        nxt = truth[-1] + 250.0 * np.array([math.cos(heading), math.sin(heading)])
        if np.any(nxt < lo) or np.any(nxt > hi):
            heading += math.pi
            nxt = truth[-1] + 250.0 * np.array([math.cos(heading), math.sin(heading)])
        truth.append(nxt)
    truth = np.array(truth)
    # query: the field bilinearly interpolated at the continuous tile coordinate, plus noise
    ci = (y1 - truth[:, 1]) / grid.tile_m - 0.5
    cj = (truth[:, 0] - x0) / grid.tile_m - 0.5
    q = np.stack(
        [map_coordinates(field[:, :, d], [ci, cj], order=1, mode="wrap") for d in range(dim)],
        axis=1,
    )
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    q = q + noise * rng.standard_normal(q.shape) / math.sqrt(dim)
    q = (q / np.linalg.norm(q, axis=1, keepdims=True)).astype(np.float32)
    odo_true = np.diff(truth, axis=0)
    odo = odo_true + 0.02 * np.linalg.norm(odo_true, axis=1, keepdims=True) * rng.standard_normal(
        odo_true.shape
    )
    direction = rng.uniform(0, 2 * math.pi)
    init_mean = truth[0] + 1300.0 * np.array([math.cos(direction), math.sin(direction)])
    return tiles.astype(np.float32), q, truth, odo, init_mean


def run_once(
    grid, tiles: TileEmbeddings, queries, truth, odo, init_mean, n, seed, sigma=0.1, sim_times=None
):
    """One whole run (similarity per step + filter + metrics); returns (wall seconds, records)."""
    pf = ParticleFilter(
        grid,
        GaussianModel(sigma),
        MotionModel(0.02),
        n_particles=n,
        rng=np.random.default_rng(seed),
    )
    pf.init_gaussian(init_mean, 2970.0)

    def similarity(t: int) -> np.ndarray:
        t0 = time.perf_counter()
        s = tiles.similarity(queries[t])
        if sim_times is not None:
            sim_times.append(time.perf_counter() - t0)
        return s

    c0, t0 = time.process_time(), time.perf_counter()
    recs = pf.run(odo, similarity, truth=truth, keep="summary")
    return time.perf_counter() - t0, time.process_time() - c0, recs


# ---------------------------------------------------------------------------------------------
# The obvious filter step (reference)
# ---------------------------------------------------------------------------------------------


def obvious_step(particles, odo, s, grid, sigma, rng):
    n = len(particles)
    particles = particles + odo + rng.normal(0, 0.02 * np.linalg.norm(odo), (n, 2))
    idx = grid.index_of_xy(particles)
    z = s.max() - s[idx]
    ll = np.where(idx >= 0, -0.5 * (z / sigma) ** 2, -np.inf)
    w = np.exp(ll - ll.max())
    w = w / w.sum()
    est = (w[:, None] * particles).sum(axis=0)
    ess = 1.0 / np.sum(w**2)
    cdf = np.cumsum(w)
    parents = np.searchsorted(cdf, (np.arange(n) + rng.random()) / n)
    return particles[np.minimum(parents, n - 1)], est, ess


@dataclass
class Scene:
    """What every section measures on: the grid, the tile embeddings and the route (queries,
    truth, noisy odometry, the initial mean), and the exact float64 similarities."""

    grid: TileGrid
    tiles: np.ndarray
    queries: np.ndarray
    truth: np.ndarray
    odo: np.ndarray
    init_mean: np.ndarray
    exact: np.ndarray
    top1: float


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--dim", type=int, default=128, help="embedding dimension D")
    ap.add_argument("--n-particles", type=int, default=100_000)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument(
        "--query-noise",
        type=float,
        default=3.0,
        help="synthetic query noise (sets retrieval difficulty)",
    )
    ap.add_argument("--accuracy-seeds", type=int, default=3)
    ap.add_argument(
        "--embeddings",
        nargs=3,
        metavar=("TILES_NPY", "QUERIES_NPY", "TRUTH_NPY"),
        help="use real cached embeddings instead of the synthetic world: "
        "(65536, D) tile embeddings in Chicago flat tile order, (T, D) route queries, "
        "(T, 2) true positions in metres",
    )
    ap.add_argument("--json", help="also write the results to this JSON file")
    ap.add_argument(
        "--sections",
        default="similarity,accuracy,step,run",
        help="comma-separated subset of similarity, accuracy, step (with the references), run",
    )
    ap.add_argument(
        "--no-passive-child",
        action="store_true",
        help="skip re-running section 4 in a child process with OMP_WAIT_POLICY=PASSIVE",
    )
    return ap


def print_header(results: dict[str, object]) -> None:
    """The sizes, library versions, threads and load, then the CPU and its kernels."""
    print(
        f"# bench_filter: {results['n_tiles']} tiles x D={results['dim']}, "
        f"{results['n_particles']} particles, "
        f"torch {torch.__version__}, numpy {np.__version__}, "
        f"{torch.get_num_threads()} torch threads available, load average {os.getloadavg()[0]:.2f}"
    )
    cpu = results["cpu"]
    print(
        f"# CPU: {cpu['model']}; vector extensions {' '.join(cpu['vector_extensions'])}; "
        f"torch dispatches {cpu.get('torch_capability', '?')}, "
        f"numpy AVX-512 {'on' if cpu.get('numpy_avx512') else 'off'}"
    )


def load_scene(args: argparse.Namespace, grid: TileGrid) -> Scene:
    """The synthetic world, or the real cached embeddings of ``--embeddings`` (then ``args.steps``
    becomes the route's length); with the exact similarities and their top-1 retrieval."""
    tiles_np, queries, truth, odo, init_mean = synthetic_world(
        grid, args.dim, args.steps, args.query_noise, seed=0
    )
    if args.embeddings:
        tiles_np, queries, truth = (np.load(f) for f in args.embeddings)
        tiles_np = (tiles_np / np.linalg.norm(tiles_np, axis=1, keepdims=True)).astype(np.float32)
        queries = (queries / np.linalg.norm(queries, axis=1, keepdims=True)).astype(np.float32)
        truth = np.asarray(truth, dtype=np.float64)
        if tiles_np.shape[0] != grid.n_tiles or len(queries) != len(truth):
            raise SystemExit(
                f"--embeddings: need ({grid.n_tiles}, D) tiles and as many queries as truth rows; "
                f"got {tiles_np.shape}, {queries.shape}, {truth.shape}"
            )
        rng = np.random.default_rng(0)
        odo_true = np.diff(truth, axis=0)
        odo = odo_true + 0.02 * np.linalg.norm(
            odo_true, axis=1, keepdims=True
        ) * rng.standard_normal(odo_true.shape)
        a = rng.uniform(0, 2 * math.pi)
        init_mean = truth[0] + 1300.0 * np.array([math.cos(a), math.sin(a)])
        args.steps = len(truth)
        print(f"# real embeddings: D={tiles_np.shape[1]}, {len(truth)} steps")
    exact = queries.astype(np.float64) @ tiles_np.T.astype(np.float64)
    top1 = float(np.mean(np.argmax(exact, axis=1) == grid.index_of_xy(truth)))
    return Scene(grid, tiles_np, queries, truth, odo, init_mean, exact, top1)


def build_databases(tiles_np: np.ndarray) -> dict[str, TileEmbeddings]:
    """The tile database in every storage dtype (and float32's row layout); prints the int8
    kernels' build-time checks."""
    db = {
        "float32": TileEmbeddings(tiles_np, "float32"),
        # the (n_tiles, D) layout, for comparison: MKL's dot-product form, slow on AMD
        "float32-rows": TileEmbeddings(tiles_np, "float32", layout="rows"),
        "bfloat16": TileEmbeddings(tiles_np, "bfloat16"),
        "int8-row": TileEmbeddings(tiles_np, "int8", "row"),
        "int8-global": TileEmbeddings(tiles_np, "int8", "global"),
    }
    for name, te in db.items():
        if te.dtype == "int8":
            print(f"# {name} kernel, checked at build time: " + "; ".join(te.kernel_checks))
    return db


def similarity_timings(
    db: dict[str, TileEmbeddings], q0: torch.Tensor, reps: int
) -> tuple[dict[str, float], dict[str, float]]:
    """Section 1's medians: each database's similarity and a plain read of as many bytes, with
    1 and 2 threads, all interleaved."""
    fns: dict[str, Callable[[], object]] = {}
    for name, te in db.items():
        for th in (1, 2):
            fns[f"{name}@{th}"] = with_threads(th, lambda te=te: te.similarity(q0))
    for nbytes in sorted({te.nbytes for te in db.values()}):
        arr = torch.ones(nbytes // 4, dtype=torch.float32)
        for th in (1, 2):
            fns[f"read{nbytes}@{th}"] = with_threads(th, lambda arr=arr: arr.sum())
    return interleaved(fns, reps)


def similarity_row(name: str, te: TileEmbeddings, t: dict, tc: dict) -> dict[str, object]:
    """One dtype's row of section 1 (milliseconds, the ratios to the read bound)."""
    key = f"read{te.nbytes}"
    read = min(t[f"{key}@1"], t[f"{key}@2"])
    best = min(t[f"{name}@1"], t[f"{name}@2"])
    return {
        "dtype": name,
        "kernel": te.kernel,
        "kernel_error": te.kernel_error,
        "mb": te.nbytes / 2**20,
        "t1_ms": t[f"{name}@1"] * 1e3,
        "t2_ms": t[f"{name}@2"] * 1e3,
        "read1_ms": t[f"{key}@1"] * 1e3,
        "read2_ms": t[f"{key}@2"] * 1e3,
        "bound_ms": read * 1e3,
        "wall_ratio": best / read,
        "cpu1_ms": tc[f"{name}@1"] * 1e3,
        "read_cpu1_ms": tc[f"{key}@1"] * 1e3,
        "cpu_ratio": tc[f"{name}@1"] / tc[f"{key}@1"],
    }


def section_similarity(db: dict[str, TileEmbeddings], queries: np.ndarray, reps: int) -> list:
    """1. One query's similarity per dtype against the memory read bound, then 32 queries in
    one call; returns the rows."""
    print(
        "\n## 1. similarity of one query against the database (median ms), "
        "read bound = bytes / fastest read"
    )
    t, tc = similarity_timings(db, torch.from_numpy(queries[0]), reps)
    rows = []
    print(
        "wall: 1 and 2 torch threads; "
        "CPU: the 1-thread runs' thread CPU time (robust to preemption);"
    )
    print("bound: the matrix bytes over the fastest read of an array of that size (torch sum)")
    print(
        f"{'dtype':<12}{'MB':>6}{'1thr':>8}{'2thr':>8}{'read1':>8}{'read2':>8}{'wall/bound':>11}"
        f"{'1thr CPU':>10}{'read CPU':>10}{'CPU/bound':>10}  (target <= 1.5)"
    )
    for name, te in db.items():
        r = similarity_row(name, te, t, tc)
        read = min(t[f"read{te.nbytes}@1"], t[f"read{te.nbytes}@2"])
        rows.append(r)
        print(
            f"{name:<12}{r['mb']:6.1f}{r['t1_ms']:8.3f}{r['t2_ms']:8.3f}{r['read1_ms']:8.3f}{r['read2_ms']:8.3f}"
            f"{r['wall_ratio']:11.2f}{r['cpu1_ms']:10.3f}{r['read_cpu1_ms']:10.3f}{r['cpu_ratio']:10.2f}"
            f"  {kernel_note(te)}, {te.nbytes / read / 1e9:.1f} GB/s read"
        )
    qb = queries[:32]
    fns = {name: with_threads(1, lambda te=te: te.similarities(qb)) for name, te in db.items()}
    tb, tbc = interleaved(fns, max(5, reps // 4))
    print(
        "batched, 32 queries in one call (1 thread, thread CPU per query, ms): "
        + "  ".join(f"{name} {tbc[name] * 1e3 / len(qb):.3f}" for name in db)
        + "   (kernels as above)"
    )
    for r in rows:
        r["batched_cpu_ms_per_query"] = tbc[r["dtype"]] * 1e3 / len(qb)
    return rows


def accuracy_row(name: str, te: TileEmbeddings, scene: Scene, n: int, seeds: int) -> dict:
    """One dtype's similarity error against float64 and its filter runs' mean errors."""
    grid, truth, exact = scene.grid, scene.truth, scene.exact
    s = te.similarities(scene.queries).astype(np.float64)
    ds = np.abs(s - exact).max()
    dz = np.abs((s.max(1, keepdims=True) - s) - (exact.max(1, keepdims=True) - exact)).max()
    t1 = float(np.mean(np.argmax(s, axis=1) == grid.index_of_xy(truth)))
    sums = [
        summarize(
            run_once(grid, te, scene.queries, truth, scene.odo, scene.init_mean, n, seed)[2],
            tile_m=grid.tile_m,
        )
        for seed in range(seeds)
    ]
    return {
        "dtype": name,
        "max_abs_ds": float(ds),
        "max_abs_dz": float(dz),
        "avg_error_m": float(np.mean([x["avg_error_m"] for x in sums])),
        "final_error_m": float(np.mean([x["final_error_m"] for x in sums])),
        "convergence_steps": [x["convergence_step"] for x in sums],
        "top1": t1,
        "kernel": te.kernel,
        "kernel_error": te.kernel_error,
    }


def section_accuracy(
    db: dict[str, TileEmbeddings], scene: Scene, args: argparse.Namespace
) -> list[dict]:
    """2. Localization accuracy per storage dtype, the same filter seeds for every dtype."""
    print(
        f"\n## 2. localization accuracy per storage dtype "
        f"(synthetic world, {args.steps} steps, top-1 retrieval "
        f"{100 * scene.top1:.0f} %, {args.accuracy_seeds} filter seeds, same seeds for every dtype)"
    )
    torch.set_num_threads(1)
    acc = []
    print(
        f"{'dtype':<12}{'max|ds|':>10}{'max|dz|':>10}{'avg err m':>11}{'final err m':>13}"
        f"{'conv step':>11}{'top-1 %':>9}"
    )
    for name, te in db.items():
        if name == "float32-rows":  # float32's other layout: the same values to rounding
            continue
        r = accuracy_row(name, te, scene, args.n_particles, args.accuracy_seeds)
        acc.append(r)
        print(
            f"{name:<12}{r['max_abs_ds']:10.4f}{r['max_abs_dz']:10.4f}{r['avg_error_m']:11.1f}"
            f"{r['final_error_m']:13.1f}{str(r['convergence_steps']):>11}{100 * r['top1']:9.1f}"
            f"  {kernel_note(te)}"
        )
    return acc


def step_functions(
    db: dict[str, TileEmbeddings], scene: Scene, n: int, phases: dict[str, list[float]]
) -> dict[str, Callable[[], object]]:
    """Section 3's timed calls: our filter step (its phases appended to ``phases``), the obvious
    numpy step on the same similarities, our systematic resampling and filterpy's."""
    grid = scene.grid
    sims = db["float32"].similarities(scene.queries[:20])
    u = scene.odo[0]
    pf = ParticleFilter(
        grid,
        GaussianModel(0.1),
        MotionModel(0.02),
        n_particles=n,
        rng=np.random.default_rng(0),
        copy_records=False,
        compute_metrics=False,
    )
    pf.init_gaussian(scene.truth[0], 2970.0)
    k = [0]

    def pf_step() -> None:  # odometry alternates in sign so that the cloud stays on the map
        rec = pf.step(u * (-1) ** k[0], sims[k[0] % 20])
        k[0] += 1
        for key, v in rec.timing_s.items():
            phases.setdefault(key, []).append(v)

    rng_obv = np.random.default_rng(0)
    state = {"p": pf.particles_xy.astype(np.float64)}

    def obv() -> None:
        state["p"], _, _ = obvious_step(
            state["p"], u * (-1) ** k[0], sims[k[0] % 20], grid, 0.1, rng_obv
        )

    w = np.random.default_rng(1).gamma(1.0, size=n)
    w /= w.sum()
    ws = Workspace(n)
    rng_r = np.random.default_rng(2)
    out = np.empty(n, dtype=np.int64)
    fns = {
        "step": pf_step,
        "obvious": obv,
        "systematic": lambda: systematic(w, rng_r, out=out, work=ws),
    }
    try:
        from filterpy.monte_carlo import systematic_resample

        np.random.seed(0)  # noqa: NPY002  filterpy draws from numpy's global generator (reference only)
        fns["filterpy"] = lambda: systematic_resample(w)
    except ImportError:
        print("(filterpy is not installed: its reference is skipped)")
    return fns


PHASES = ("predict", "weight", "estimate", "resample")


def section_step(
    db: dict[str, TileEmbeddings], scene: Scene, n: int, reps: int
) -> tuple[dict[str, float], dict[str, float], dict[str, float]]:
    """3. One filter step alone, with its references timed in the same round-robin; returns the
    wall and thread-CPU medians (for section 5) and the step's entry of the results."""
    print(f"\n## 3. one filter step with {n} particles alone (median ms; similarity precomputed)")
    phases: dict[str, list[float]] = {}
    fns = step_functions(db, scene, n, phases)
    t, tc = interleaved(fns, reps * 2)
    ph = {key: 1e3 * float(np.median(v)) for key, v in phases.items()}
    phase_sum = sum(ph[key] for key in PHASES)
    print(
        f"step: wall {t['step'] * 1e3:.3f}   thread CPU {tc['step'] * 1e3:.3f}   "
        f"sum of per-phase medians {phase_sum:.3f}   (target < 6 ms)"
    )
    print("   phases: " + "  ".join(f"{key} {ph[key]:.3f}" for key in PHASES))
    alone = {"wall": t["step"] * 1e3, "thread_cpu": tc["step"] * 1e3, "phase_sum": phase_sum, **ph}
    return t, tc, alone


def run_row(name: str, te: TileEmbeddings, th: int, scene: Scene, args: argparse.Namespace):
    """Section 4's medians of whole runs (2 or 3 seeds) of one dtype with ``th`` torch
    threads."""
    torch.set_num_threads(th)
    walls, cpus, filt, simt = [], [], [], []
    for rep in range(2 if args.quick else 3):
        wall, cpu, recs = run_once(
            scene.grid,
            te,
            scene.queries,
            scene.truth,
            scene.odo,
            scene.init_mean,
            args.n_particles,
            seed=rep,
            sim_times=simt,
        )
        walls.append(wall)
        cpus.append(cpu)
        filt += [r.timing_s["filter"] for r in recs]
    wall, cpu = float(np.median(walls)), float(np.median(cpus))
    return {
        "dtype": name,
        "threads": th,
        "run_s": wall,
        "process_cpu_s": cpu,
        "filter_ms": 1e3 * float(np.median(filt)),
        "similarity_ms": 1e3 * float(np.median(simt)),
        "x_paper": PAPER_SIMILARITY_S_PER_STEP * args.steps / wall,
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "default"),
        "kernel": te.kernel,
        "kernel_error": te.kernel_error,
    }


def passive_child(args: argparse.Namespace, dim: int) -> list[dict]:
    """Section 4 again in a child process with ``OMP_WAIT_POLICY=PASSIVE``: its rows, marked
    (printed, and returned as read from the child's JSON)."""
    import json
    import tempfile

    out = tempfile.NamedTemporaryFile(suffix=".json", delete=False).name
    cmd = [
        sys.executable,
        __file__,
        "--sections",
        "run",
        "--no-passive-child",
        "--dim",
        str(dim),
        "--steps",
        str(args.steps),
        "--n-particles",
        str(args.n_particles),
        "--query-noise",
        str(args.query_noise),
        "--json",
        out,
    ]
    try:
        child = subprocess.run(
            cmd + (["--quick"] if args.quick else []),
            capture_output=True,
            text=True,
            env={**os.environ, "OMP_WAIT_POLICY": "PASSIVE", "WAG_BENCH_REPORT": "0"},
            check=True,
        )
        with open(out) as f:
            rows = json.load(f)["run"]
    finally:
        os.unlink(out)
    for line in child.stdout.splitlines():
        if line.startswith(("float32", "int8")):
            print(line + "   (OMP_WAIT_POLICY=PASSIVE)")
    return rows


def section_run(db: dict[str, TileEmbeddings], scene: Scene, args: argparse.Namespace) -> list:
    """4. Whole runs from cached embeddings, float32 and int8, 1 and 2 threads (and again in a
    passive-waiting child unless told not to)."""
    print(
        f"\n## 4. whole {args.steps}-step Chicago run from cached embeddings "
        "(similarity + filter + metrics, no logging)"
    )
    runs = []
    print(
        f"{'dtype':<12}{'threads':>8}{'run s':>8}{'CPU s':>8}{'sim ms/step':>13}"
        f"{'filter ms/step':>16}{'x paper':>9}"
    )
    for name in ("float32", "int8-row"):
        for th in (1, 2):
            r = run_row(name, db[name], th, scene, args)
            runs.append(r)
            print(
                f"{name:<12}{th:8d}{r['run_s']:8.2f}{r['process_cpu_s']:8.2f}"
                f"{r['similarity_ms']:13.2f}{r['filter_ms']:16.2f}{r['x_paper']:9.0f}"
                f"  {kernel_note(db[name])}"
            )
    if not args.no_passive_child and os.environ.get("OMP_WAIT_POLICY", "").upper() != "PASSIVE":
        runs += passive_child(args, scene.tiles.shape[1])
    print(
        "(target: run < 3 s, x paper >= 64; "
        "'x paper' = 1.28 s x steps / run time, the paper's similarity alone)"
    )
    return runs


def section_references(t: dict[str, float], tc: dict[str, float]) -> dict[str, dict]:
    """5. The obvious numpy step and filterpy's resampling against ours, from section 3's
    round-robin."""
    print("\n## 5. references (median ms, ratio = reference / ours)")
    print(
        f"{'':<22}{'wall ref':>10}{'wall ours':>11}{'ratio':>7}"
        f"{'CPU ref':>10}{'CPU ours':>10}{'ratio':>7}"
    )
    pairs = [("obvious numpy step", "obvious", "step")]
    if "filterpy" in t:
        pairs.append(("filterpy systematic", "filterpy", "systematic"))
    refs = {}
    for label, ref, ours in pairs:
        print(
            f"{label:<22}{t[ref] * 1e3:10.3f}{t[ours] * 1e3:11.3f}{t[ref] / t[ours]:7.1f}"
            f"{tc[ref] * 1e3:10.3f}{tc[ours] * 1e3:10.3f}{tc[ref] / tc[ours]:7.1f}"
        )
        refs[ref] = {
            "wall_ms": t[ref] * 1e3,
            "ours_wall_ms": t[ours] * 1e3,
            "cpu_ms": tc[ref] * 1e3,
            "ours_cpu_ms": tc[ours] * 1e3,
        }
    return refs


def main() -> None:
    args = build_parser().parse_args()
    sections = set(args.sections.split(","))
    reps = 15 if args.quick else 40
    grid = CHICAGO.grid
    results: dict[str, object] = {
        "machine": platform.processor() or platform.machine(),
        "cpu": cpu_summary(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "n_tiles": grid.n_tiles,
        "dim": args.dim,
        "n_particles": args.n_particles,
    }
    print_header(results)
    scene = load_scene(args, grid)
    db = build_databases(scene.tiles)
    if "similarity" in sections:
        results["similarity"] = section_similarity(db, scene.queries, reps)
    if "accuracy" in sections:
        results["accuracy"] = section_accuracy(db, scene, args)
    if "step" in sections:
        t, tc, results["step_alone_ms"] = section_step(db, scene, args.n_particles, reps)
    if "run" in sections:
        results["run"] = section_run(db, scene, args)
    if "step" in sections:
        results["references"] = section_references(t, tc)
    results["load_average_end"] = os.getloadavg()[0]
    print(
        f"\n(load average at the end: {os.getloadavg()[0]:.2f}; "
        "on 2 shared cores, compare ratios, not absolute times)"
    )
    if args.json:
        from wag.io import write_json

        write_json(args.json, results)
    publish(results, args, reps)


def similarity_table(rows: list[dict]) -> report.Table:
    """Section 1 as a table."""
    return report.table(
        [
            "dtype",
            "MB",
            "1 thread (ms)",
            "2 threads (ms)",
            "read bound (ms)",
            "wall / bound",
            "CPU / bound",
            "32 queries (ms/query)",
            "kernel",
        ],
        [
            [
                r["dtype"],
                r["mb"],
                r["t1_ms"],
                r["t2_ms"],
                r["bound_ms"],
                r["wall_ratio"],
                r["cpu_ratio"],
                r.get("batched_cpu_ms_per_query"),
                kernel_cell(r),
            ]
            for r in rows
        ],
        "1. One query's similarity against the 65,536 tiles, against the memory read bound "
        "(the matrix bytes over the fastest plain read of as many bytes; target wall / bound "
        "<= 1.5). CPU: the 1-thread runs' thread CPU time. 32 queries: one call, 1 thread:",
    )


def kernel_cell(r: dict) -> str:
    err = r.get("kernel_error")
    return r["kernel"] if err is None else f"{r['kernel']} (max error {err:.2g})"


def accuracy_table(rows: list[dict], args: argparse.Namespace) -> report.Table:
    """Section 2 as a table."""
    return report.table(
        [
            "dtype",
            "max abs ds",
            "max abs dz",
            "average error (m)",
            "final error (m)",
            "convergence steps",
            "top-1 (%)",
        ],
        [
            [
                r["dtype"],
                f"{r['max_abs_ds']:.4f}",
                f"{r['max_abs_dz']:.4f}",
                r["avg_error_m"],
                r["final_error_m"],
                ", ".join(map(str, r["convergence_steps"])),
                100 * r["top1"],
            ]
            for r in rows
        ],
        f"2. Localisation accuracy per storage dtype on a synthetic embedding world "
        f"({args.steps} steps, filter seeds 0-{args.accuracy_seeds - 1}, the same for every "
        "dtype):",
    )


def step_tables(results: dict) -> list[report.Table]:
    """Sections 3 and 5 as tables."""
    st = results["step_alone_ms"]
    out = [
        report.table(
            ["wall (ms)", "thread CPU (ms)", *PHASES, "target"],
            [[st["wall"], st["thread_cpu"], *(st[k] for k in PHASES), "< 6 ms"]],
            f"3. One {results['n_particles']:,}-particle filter step alone, similarity "
            "precomputed, and its phases (ms):",
        )
    ]
    refs = results.get("references", {})
    labels = {"obvious": "the obvious numpy step", "filterpy": "filterpy's systematic resampling"}
    rows = [
        [
            labels[k],
            r["wall_ms"],
            r["ours_wall_ms"],
            f"{r['wall_ms'] / r['ours_wall_ms']:.1f} x",
            f"{r['cpu_ms'] / r['ours_cpu_ms']:.1f} x",
        ]
        for k, r in refs.items()
    ]
    if rows:
        out.append(
            report.table(
                ["reference", "reference (ms)", "ours (ms)", "wall ratio", "CPU ratio"],
                rows,
                "5. References timed in the same round-robin (ratio: reference over ours):",
            )
        )
    return out


def run_table(rows: list[dict], args: argparse.Namespace) -> report.Table:
    """Section 4 as a table."""
    return report.table(
        [
            "dtype",
            "torch threads",
            "OpenMP wait",
            "run (s)",
            "CPU (s)",
            "similarity (ms/step)",
            "filter (ms/step)",
            "vs the paper",
        ],
        [
            [
                r["dtype"],
                r["threads"],
                r["omp_wait_policy"],
                r["run_s"],
                r["process_cpu_s"],
                r["similarity_ms"],
                r["filter_ms"],
                f"{r['x_paper']:.0f} x",
            ]
            for r in rows
        ],
        f"4. A whole {args.steps}-step Chicago run from cached embeddings (similarity, filter, "
        f"metrics; no logging). Target: under 3 s. 'vs the paper': "
        f"{PAPER_SIMILARITY_S_PER_STEP} s x steps (the paper's similarity alone) over the run:",
    )


def publish(results: dict, args: argparse.Namespace, reps: int) -> None:
    """The ``filter`` section of docs/benchmarks.md."""
    tables = []
    if "similarity" in results:
        tables.append(similarity_table(results["similarity"]))
    if "accuracy" in results:
        tables.append(accuracy_table(results["accuracy"], args))
    steps = step_tables(results) if "step_alone_ms" in results else []
    tables += steps[:1]
    if "run" in results:
        tables.append(run_table(results["run"], args))
    tables += steps[1:]
    cpu = results["cpu"]
    report.publish_tables(
        "filter",
        tables,
        state=f"Warm: the database in memory, {results['n_tiles']:,} tiles x "
        f"D = {results['dim']}"
        + ("; real cached embeddings." if args.embeddings else "; synthetic embeddings.")
        + f" torch dispatches {cpu.get('torch_capability', '?')}.",
        repeats=f"{report.medians(reps, 'repetitions')} (steps: {2 * reps}; runs: "
        f"{2 if args.quick else 3}), interleaved round-robin across the variants.",
        quick=args.quick,
    )


if __name__ == "__main__":
    main()
