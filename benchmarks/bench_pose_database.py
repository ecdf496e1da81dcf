"""One whole pose step: the K x tiles similarity plus the pose particle filter's step.

Usage::

    .venv/bin/python benchmarks/bench_pose_database.py            # about two minutes on 2 cores
    .venv/bin/python benchmarks/bench_pose_database.py --quick    # fewer steps
    .venv/bin/python benchmarks/bench_pose_database.py --ks 1 16 --dtypes float32 int8

Issue 28's speed target: a filter step with K headings at N = 100,000 particles and 65,536 tiles
takes at most 50 ms on 2 cores, similarity included, the K x tiles database built with the
2-D filter's kernels and int8 path. Here the database is :class:`wag.tiles.TileEmbeddings`
over ``65,536 K`` rows of D = 128 (row ``tile * K + k``, the pose network's layout), random
unit vectors seeded per K, stored as float32, bfloat16 or int8 (one scale per row; the int8
kernel chosen by its build-time check against the exact product). The query is a stored row
(a planted true cell near the prior's centre) plus noise, at a cosine of about 0.89 with it. The
values do not change the time; this is about time.

Per K and storage: the database's bytes and build time (quantisation and the int8 kernel's
check included), then ``reps`` warm steps interleaved round-robin across all the variants (a
noisy neighbour slows them alike), each the similarity ``TileEmbeddings.similarity(q)`` with
torch's 2 threads, reshaped to ``(n_tiles, K)``, fed to ``PoseParticleFilter.step`` (body-frame
odometry of 250 m steps with turns, the paper's prior, unknown heading, likelihood ``auto``).
Beside it the similarity with one thread, wall and CPU (``time.thread_time``, which a
preemption does not inflate), and the filter's CPU time (the filter is single-threaded).

Imported by bench_pose_filter.py (its section 3, in the ``pose`` section of
docs/benchmarks.md); run alone it prints and writes ``--json``, never the page.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import report
import torch

from wag.filter import GaussianModel, PoseMotionModel, PoseParticleFilter
from wag.geo import CHICAGO
from wag.tiles.similarity import TileEmbeddings

N, DIM, TARGET_MS = 100_000, 128, 50.0
KS, DTYPES = (1, 8, 16), ("float32", "bfloat16", "int8")
PRIOR_OFFSET_M, PRIOR_SIGMA_M = 1300.0, 2970.0


def database(n_tiles: int, k: int, seed: int = 0) -> np.ndarray:
    """``(n_tiles k, D)`` float32 unit rows, random (seeded), filled in blocks of tiles."""
    rng = np.random.default_rng(seed + 1000 * k)
    e = np.empty((n_tiles * k, DIM), np.float32)
    step = 1 << 17
    for i in range(0, len(e), step):
        block = rng.standard_normal((min(step, len(e) - i), DIM), dtype=np.float32)
        block /= np.linalg.norm(block, axis=1, keepdims=True)
        e[i : i + step] = block
    return e


def planted_queries(e: np.ndarray, k: int, n: int = 4, seed: int = 0) -> np.ndarray:
    """``(n, D)`` unit queries, each the row of the true cell (the tile at the prior's centre,
    bin ``3 mod K``) plus noise of half its norm: cosine about 0.89 with it."""
    grid = CHICAGO.grid
    x0, y0, x1, y1 = grid.bounds
    tile = int(grid.index_of_xy(np.array([[(x0 + x1) / 2 + PRIOR_OFFSET_M, (y0 + y1) / 2]]))[0])
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((n, DIM))
    q = e[tile * k + 3 % k].astype(np.float64) + 0.5 * g / np.linalg.norm(g, axis=1)[:, None]
    return (q / np.linalg.norm(q, axis=1)[:, None]).astype(np.float32)


def odometry(reps: int, seed: int = 0) -> np.ndarray:
    """``(reps, 3)`` body-frame rows: 250 m forward, a little sideways, turns up to 30 deg."""
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [250 + rng.normal(0, 5, reps), rng.normal(0, 2, reps), rng.uniform(-30, 30, reps)]
    )


def pose_filter(k: int, n: int = N, seed: int = 0) -> PoseParticleFilter:
    """The pose filter of the bench, initialised from the paper's prior, heading unknown."""
    grid = CHICAGO.grid
    f = PoseParticleFilter(
        grid, GaussianModel(0.1), PoseMotionModel(0.02, 1.0), n, k,
        rng=np.random.default_rng(seed), compute_metrics=False, copy_records=False,
    )  # fmt: skip
    x0, y0, x1, y1 = grid.bounds
    f.init_gaussian(np.array([(x0 + x1) / 2 + PRIOR_OFFSET_M, (y0 + y1) / 2]), PRIOR_SIGMA_M)
    return f


def build(ks, dtypes) -> dict[tuple[int, str], dict]:
    """Each variant's database, queries, filter and build facts (bytes, seconds, kernel)."""
    n_tiles = CHICAGO.grid.n_tiles
    out = {}
    for k in ks:
        e = database(n_tiles, k)
        queries = planted_queries(e, k)
        for dtype in dtypes:
            t0 = time.perf_counter()
            db = TileEmbeddings(e, dtype=dtype)
            built = time.perf_counter() - t0
            out[k, dtype] = {
                "db": db, "queries": queries, "filter": pose_filter(k),
                "bytes": db.nbytes, "build_s": built, "kernel": db.kernel,
                "kernel_error": db.kernel_error,
            }  # fmt: skip
        del e
    return out


def similarity(db: TileEmbeddings, q: np.ndarray, threads: int) -> tuple[np.ndarray, float, float]:
    """``db.similarity(q)`` with ``threads`` torch threads: ``(values, wall s, thread CPU s)``."""
    torch.set_num_threads(threads)
    c0, t0 = time.thread_time(), time.perf_counter()
    s = db.similarity(q)
    return s, time.perf_counter() - t0, time.thread_time() - c0


def one_step(v: dict, t: int, odo: np.ndarray, threads: int) -> dict[str, float]:
    """Step ``t`` of a variant (``t = 0``: no odometry): similarity with ``threads`` threads
    into the filter, and beside it the similarity with one thread (not used)."""
    k = v["filter"].n_bins
    q = v["queries"][t % len(v["queries"])]
    t0 = time.perf_counter()
    s, sim_wall, _ = similarity(v["db"], q, threads)
    c0 = time.thread_time()
    rec = v["filter"].step(None if t == 0 else odo[t - 1], s.reshape(-1, k))
    cpu = time.thread_time() - c0
    total = time.perf_counter() - t0
    _, one_wall, one_cpu = similarity(v["db"], q, 1)
    return {
        "sim": sim_wall, "filter": rec.timing_s["filter"], "filter_cpu": cpu, "step": total,
        "sim_1t": one_wall, "sim_1t_cpu": one_cpu,
    }  # fmt: skip


def measure(variants: dict[tuple[int, str], dict], reps: int, threads: int = 2) -> dict:
    """Medians (ms) over ``reps`` warm steps interleaved round-robin (the start rotating) across
    the variants, after one untimed first step each; ratios to K = 1 of the same storage."""
    odo = odometry(reps + 1)
    keys = list(variants)
    for key in keys:
        one_step(variants[key], 0, odo, threads)
    steps: dict[tuple[int, str], list[dict[str, float]]] = {key: [] for key in keys}
    for t in range(1, reps + 1):
        for j in range(len(keys)):
            key = keys[(j + t) % len(keys)]
            steps[key].append(one_step(variants[key], t, odo, threads))
    res = {}
    for key, rs in steps.items():
        m = {name: 1e3 * float(np.median([r[name] for r in rs])) for name in rs[0]}
        v = variants[key]
        m.update({n: v[n] for n in ("bytes", "build_s", "kernel", "kernel_error")})
        m.update(K=key[0], storage=key[1], likelihood=v["filter"].likelihood)
        m["step_cpu"] = m["sim_1t_cpu"] + m["filter_cpu"]
        res[key] = m
    for m in res.values():
        base = res.get((1, m["storage"]))
        for name in ("bytes", "step", "sim_1t_cpu", "step_cpu"):
            m[f"{name}_ratio"] = m[name] / base[name] if base else float("nan")
    return res


HEADS = [
    "K", "storage", "kernel", "database (MB)", "bytes / K=1", "build (s)",
    "similarity, 2 threads", "filter", "step", "step / K=1",
    "similarity, 1 thread (CPU)", "its / K=1", "filter (CPU)", "step on one core (CPU)",
    "its / K=1", f"step <= {TARGET_MS:g} ms", f"on one core <= {TARGET_MS:g} ms",
]  # fmt: skip


def rows(res: dict) -> list[list[object]]:
    """The table's rows, one per variant (``res`` from :func:`measure` or :func:`section`)."""
    return [
        [m["K"], m["storage"], m["kernel"], m["bytes"] / 1e6, m["bytes_ratio"], m["build_s"],
         m["sim"], m["filter"], m["step"], m["step_ratio"], m["sim_1t_cpu"],
         m["sim_1t_cpu_ratio"], m["filter_cpu"], m["step_cpu"], m["step_cpu_ratio"],
         "yes" if m["step"] <= TARGET_MS else "no", "yes" if m["step_cpu"] <= TARGET_MS else "no"]
        for m in res.values()
    ]  # fmt: skip


def section(reps: int, ks=KS, dtypes=DTYPES) -> dict:
    """Build, measure and print; returns the results keyed ``"K 16 int8"``."""
    t0 = time.perf_counter()
    variants = build(ks, dtypes)
    print(f"\n3. One whole step (similarity + pose filter), N = {N:,}, 65,536 tiles x K headings,")
    print(f"   D = {DIM} (databases built in {time.perf_counter() - t0:.0f} s; ms, median over")
    print(f"   {reps} steps interleaved; similarity with 2 torch threads into the filter)")
    res = measure(variants, reps)
    print("   wall: sim (2 threads), filter, step; CPU: sim1 (1 thread), fcpu (filter), cpu1")
    print("   (their sum: the step on one core); x1: ratio to K = 1 of the same storage")
    print(
        f"{'K':>3} {'storage':9}{'kernel':15}{'MB':>7}{'x1':>5}{'build s':>8}{'sim':>7}"
        f"{'filter':>7}{'step':>7}{'x1':>5}{'sim1':>7}{'x1':>5}{'fcpu':>7}{'cpu1':>7}{'x1':>5}"
        "  <=50 (wall, cpu1)"
    )
    for r in rows(res):
        print(
            f"{r[0]:3} {r[1]:9}{r[2]:15}{r[3]:7.1f}{r[4]:5.1f}{r[5]:8.2f}{r[6]:7.2f}{r[7]:7.2f}"
            f"{r[8]:7.2f}{r[9]:5.2f}{r[10]:7.2f}{r[11]:5.2f}{r[12]:7.2f}{r[13]:7.2f}{r[14]:5.2f}"
            f"  {r[15]}, {r[16]}"
        )
    return {f"K {k} {dtype}": m for (k, dtype), m in res.items()}


def table(res: dict) -> report.Table:
    """The section's table from :func:`section`'s results."""
    return report.table(
        HEADS,
        rows(res),
        f"3. One whole step, the similarity over the 65,536 x K database plus the pose filter "
        f"(N = {N:,}; ms, medians; target {TARGET_MS:g} ms). Similarity and filter: wall, the "
        "similarity with 2 torch threads; step: the two as timed together; the one-thread "
        "similarity and the filter also as the calling thread's CPU time, which preemption by "
        "other jobs does not inflate, and their sum, the step on one core. Ratios to K = 1 of "
        "the same storage:",
    )


def notes(res: dict) -> list[str]:
    """The section's notes, from the numbers: how storage and time grow with K, the target."""
    by = {(m["K"], m["storage"]): m for m in res.values()}
    ks = sorted({m["K"] for m in res.values()})
    out = []
    for dtype in DTYPES:
        got = [by[k, dtype] for k in ks if (k, dtype) in by]
        if len(got) < 2 or got[0]["K"] != 1:
            continue
        lo, hi = got[0], got[-1]
        row_bytes = lo["bytes"] / 65536
        out.append(
            f"{dtype}: {lo['bytes'] / 1e6:.1f} MB per heading bin ({row_bytes:.0f} bytes a row), "
            f"{hi['bytes'] / 1e6:.0f} MB at K = {hi['K']}; from K = 1 to {hi['K']} "
            f"the one-thread similarity takes {hi['sim_1t_cpu_ratio']:.1f} times as long "
            f"({lo['sim_1t_cpu']:.1f} to {hi['sim_1t_cpu']:.1f} ms CPU), the filter "
            f"{hi['filter_cpu'] / lo['filter_cpu']:.2f} times ({lo['filter_cpu']:.1f} to "
            f"{hi['filter_cpu']:.1f} ms CPU); the step on one core {hi['step_cpu']:.1f} ms "
            f"({'within' if hi['step_cpu'] <= TARGET_MS else 'over'} {TARGET_MS:g} ms), "
            f"with 2 threads on the shared cores {hi['step']:.1f} ms wall"
            + (
                f"; the int8 kernel {hi['kernel']}, max error {hi['kernel_error']:.2g} against "
                "the exact product on its build-time check."
                if hi["kernel_error"] is not None
                else "."
            )
        )
    out.append(
        "The similarity reads the whole database, so it grows about linearly with K; the "
        "filter gathers the N particles' cells whatever their number, so it hardly grows. "
        "The wall columns (2 torch threads) are slowed by other jobs on the shared cores (the "
        "section's first line says how busy they were); the CPU columns much less (they "
        "still share the memory bandwidth and caches with those jobs)."
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps")
    ap.add_argument("--ks", type=int, nargs="+", default=list(KS), help="heading bins K")
    ap.add_argument("--dtypes", nargs="+", default=list(DTYPES), choices=DTYPES)
    ap.add_argument("--json", help="also write the numbers to this file")
    args = ap.parse_args()
    print("machine:", report.machine())
    res = section(10 if args.quick else 30, args.ks, args.dtypes)
    print("\n".join(f"- {line}" for line in notes(res)))
    print(f"other jobs used {report.other_jobs_cores() or 0:.1f} of the cores meanwhile")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    main()
