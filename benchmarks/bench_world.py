"""Benchmark of the synthetic world: tile database streaming, panoramas, pair samples, memory.

    .venv/bin/python benchmarks/bench_world.py                 # the whole Chicago grid, 2 workers
    .venv/bin/python benchmarks/bench_world.py --chunks 16     # a quick run on 16 chunks

Prints a table of medians (repeated runs) with the bounds of the world issue:
all 65,536 Chicago tiles at 64 px in under 3 minutes on 2 cores (streaming), one 64 x 256
panorama in under 20 ms. Peak RSS covers this process and its worker processes.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import time

import numpy as np

from wag.world import load_world


def _peak_rss_mb() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, kids) / 1024.0


def _cpu_s() -> float:
    a = resource.getrusage(resource.RUSAGE_SELF)
    b = resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def bench_tiles(preset: str, workers: int, n_chunks: int | None) -> tuple[float, int, float, float]:
    """Stream tiles of the first ``n_chunks`` chunks (all when None): wall seconds, tiles, the
    extrapolation to the whole grid, and the CPU seconds spent (this process and workers;
    on a shared machine, ``cpu / workers`` is the wall time the run needs with free cores)."""
    w = load_world(preset, 0)
    g = w.grid
    n = w.chunk_tiles
    idx = None
    if n_chunks is not None:
        keys = [(a, b) for a in range(g.rows // n) for b in range(g.cols // n)][:n_chunks]
        idx = np.concatenate(
            [
                ((a * n + np.arange(n))[:, None] * g.cols + b * n + np.arange(n)[None]).ravel()
                for a, b in keys
            ]
        )
    t = time.perf_counter()
    c0 = _cpu_s()
    count = 0
    checksum = 0
    for ii, imgs in w.iter_tiles(64, indices=idx, batch=256, workers=workers):
        count += len(ii)
        checksum ^= int(imgs[:, 0, 0, 0].sum())
    dt = time.perf_counter() - t
    return dt, count, dt * g.n_tiles / count, (_cpu_s() - c0) * g.n_tiles / count


def bench_panorama(preset: str, repeats: int) -> tuple[float, float, float, float]:
    """Median ms of one 64 x 256 panorama (caches warm) and of one pair sample: wall clock,
    then CPU time of this process (robust to other processes sharing the cores)."""
    w = load_world(preset, 0)
    rng = np.random.default_rng(0)
    split = "test"
    xy = w.sample_street_xy(repeats, rng, split)
    order = np.lexsort((xy[:, 0] // 960, xy[:, 1] // 960))
    xy = xy[order]
    for p in xy:  # warm the chunk caches
        w.render_panorama(p)
    times, cpu = [], []
    for k, p in enumerate(xy):
        t, c = time.perf_counter(), time.process_time()
        w.render_panorama(p, (64, 256), k % w.n_ground)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    ds = w.pair_dataset(split, repeats, seed=1)
    order = ds.chunk_order()
    for k in order:
        ds[int(k)]
    st, sc = [], []
    for k in order:
        t, c = time.perf_counter(), time.process_time()
        ds[int(k)]
        st.append(time.perf_counter() - t)
        sc.append(time.process_time() - c)
    return tuple(1000 * statistics.median(v) for v in (times, st, cpu, sc))


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--preset", default="chicago", choices=["chicago", "singapore"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--chunks", type=int, default=None, help="only the first N chunks (default: whole grid)"
    )
    ap.add_argument("--repeats", type=int, default=40, help="panoramas / samples timed")
    ap.add_argument(
        "--tile-runs", type=int, default=1, help="repeated tile streaming runs (median)"
    )
    a = ap.parse_args()
    runs = [bench_tiles(a.preset, a.workers, a.chunks) for _ in range(a.tile_runs)]
    dt, count, full, cpu = (statistics.median(v) for v in zip(*runs))
    pano_ms, sample_ms, pano_cpu, sample_cpu = bench_panorama(a.preset, a.repeats)
    rss = _peak_rss_mb()
    rows = [
        ("tiles streamed (64 px)", f"{int(count)} in {dt:.1f} s", f"{count / dt:.0f} tiles/s", ""),
        (
            "whole grid, extrapolated" if a.chunks else "whole grid",
            f"{full:.1f} s",
            f"{a.workers} workers",
            "< 180 s" + (" ok" if full < 180 else " MISSED"),
        ),
        (
            "whole grid, CPU time / workers",
            f"{cpu / a.workers:.1f} s",
            f"{cpu:.0f} CPU s",
            "(free cores)",
        ),
        (
            "panorama 64 x 256 (median wall)",
            f"{pano_ms:.1f} ms",
            f"{a.repeats} runs",
            "< 20 ms" + (" ok" if pano_ms < 20 else " MISSED"),
        ),
        (
            "panorama 64 x 256 (median CPU)",
            f"{pano_cpu:.1f} ms",
            f"{a.repeats} runs",
            "< 20 ms" + (" ok" if pano_cpu < 20 else " MISSED"),
        ),
        (
            "pair sample 64 px (median wall)",
            f"{sample_ms:.1f} ms",
            f"{a.repeats} runs",
            "aim < 10 ms",
        ),
        (
            "pair sample 64 px (median CPU)",
            f"{sample_cpu:.1f} ms",
            f"{a.repeats} runs",
            "aim < 10 ms",
        ),
        (
            "peak RSS (max of process, workers)",
            f"{rss:.0f} MB",
            "",
            "< 4096 MB" + (" ok" if rss < 4096 else " MISSED"),
        ),
    ]
    load = os.getloadavg()[0]
    print(
        f"bench_world: preset {a.preset}, load average {load:.1f} on {os.cpu_count()} cores at the end"
    )
    print(f"| {'measure':36s} | {'value':18s} | {'detail':14s} | {'bound':16s} |")
    print(f"|{'-' * 38}|{'-' * 20}|{'-' * 16}|{'-' * 18}|")
    for r in rows:
        print(f"| {r[0]:36s} | {r[1]:18s} | {r[2]:14s} | {r[3]:16s} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
