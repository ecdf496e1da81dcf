"""Benchmark of the synthetic world: tile streaming, panoramas (cold, route, warm), pair sets.

    .venv/bin/python benchmarks/bench_world.py                 # everything (5-6 min, 2 cores)
    .venv/bin/python benchmarks/bench_world.py --quick         # a smaller run, under a minute
    .venv/bin/python benchmarks/bench_world.py --only cold route   # some parts

Prints a table of medians with the bounds of the world issue: all 65,536 Chicago tiles at 64 px
in under 3 minutes on 2 cores (streaming), one warm 64 x 256 panorama in under 20 ms (checked on
CPU time, which other jobs on shared cores do not inflate as much). Each panorama cost is labelled
with the state of the chunk caches:

* **cold**: a fresh world and a random street point, so the panorama builds the chunk layers
  it needs (1 to 4 chunks);
* **route**: the panoramas of route C-1 in order from a fresh world, at the network's input size,
  as the demo renders them (the mean per panorama: a route keeps entering new chunks);
* **warm**: the chunks already built (the streaming and training-time figure).

The pair-set rows render a multi-world training set the old way (the world's own captures,
samples over the whole training region, one process) and the new way (the ``baseline`` training
preset's ``data.captures``, ``data.patches``, ``data.workers``), each into a fresh data root, and
extrapolate to the preset's ``data.n_train`` pairs over all its worlds (linearly in the number
of worlds; the rows say from what). CPU seconds count this process and its workers, and do not
depend on other jobs sharing the cores; wall seconds do.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import tempfile
import time

import numpy as np
import report

from wag.world import load_world

PARTS = ("tiles", "cold", "route", "warm", "pairs")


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


def _timed(fn) -> tuple[float, float]:
    """Wall and CPU (this process) milliseconds of ``fn()``."""
    t, c = time.perf_counter(), time.process_time()
    fn()
    return 1000 * (time.perf_counter() - t), 1000 * (time.process_time() - c)


def bench_cold(preset: str, n: int, seed: int = 1000) -> tuple[float, float]:
    """Median wall and CPU ms of one 64 x 256 panorama at a random street point of a fresh world,
    the chunk caches emptied before each (so it builds the chunk layers it needs)."""
    w = load_world(preset, seed)
    w.render_panorama(w.sample_street_xy(1, np.random.default_rng(99))[0])  # imports, tables
    xy = w.sample_street_xy(n, np.random.default_rng(0))
    times = []
    for p in xy:
        w.clear_cache()
        times.append(_timed(lambda p=p: w.render_panorama(p, (64, 256), 0)))
    return tuple(statistics.median(v) for v in zip(*times))


def bench_route(
    preset: str, route: str, n: int | None, size: tuple[int, int]
) -> tuple[float, float, int]:
    """Mean wall and CPU ms per panorama of the first ``n`` points of ``route`` (all: None) in
    order, from a fresh world (seed 0), and the number of panoramas."""
    w = load_world(preset, 0)
    xy = np.asarray(w.route(route).xy, dtype=np.float64)[:n]
    wall, cpu = _timed(lambda: [w.render_panorama(p, size, 0) for p in xy])
    return wall / len(xy), cpu / len(xy), len(xy)


def bench_warm(preset: str, repeats: int) -> tuple[float, float, float, float]:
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


def bench_pairs(n_worlds: int, per_world: int, old: bool) -> tuple[float, float, dict]:
    """Wall and CPU seconds to render ``n_worlds x per_world`` training pairs of the ``baseline``
    preset's first worlds into a fresh data root (cold caches), the old way (``old``: captures
    ``"world"``, no patches, one process) or the preset's way; and the preset's data section."""
    from wag.nn.data import split_worlds, world_pairs
    from wag.nn.train import train_config

    full = train_config("baseline")["data"]
    specs = split_worlds(full, "train")[:n_worlds]
    groups = [  # one group per world, keeping the preset's difficulty draw for it
        {"name": s["name"], "seeds": [s["seed"]], "difficulty": s.get("difficulty")}
        | ({"overrides": s["overrides"]} if s.get("overrides") else {})
        for s in specs
    ]
    conf = {**full, "worlds": groups, "n_train": n_worlds * per_world}
    if old:
        conf.update(captures="world", patches=None, workers=1)
    root = tempfile.mkdtemp(prefix="wag-bench-pairs-")
    before = os.environ.get("WAG_DATA")
    os.environ["WAG_DATA"] = root
    try:
        t, c = time.perf_counter(), _cpu_s()
        world_pairs(conf, "train", progress=False)
        return time.perf_counter() - t, _cpu_s() - c, full
    finally:
        shutil.rmtree(root, ignore_errors=True)
        if before is None:
            os.environ.pop("WAG_DATA", None)
        else:
            os.environ["WAG_DATA"] = before


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--preset", default="chicago", choices=["chicago", "singapore"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="a smaller run (about a minute)")
    ap.add_argument("--only", nargs="+", choices=PARTS, default=list(PARTS), help="parts to run")
    ap.add_argument(
        "--chunks", type=int, default=None, help="only the first N chunks (default: whole grid)"
    )
    ap.add_argument("--repeats", type=int, default=40, help="warm panoramas / samples timed")
    ap.add_argument("--cold", type=int, default=12, help="cold panoramas timed")
    ap.add_argument("--route-steps", type=int, default=None, help="route points (default: all)")
    ap.add_argument(
        "--pair-worlds", type=int, default=2, help="worlds of the pair-set subset (both ways)"
    )
    ap.add_argument("--pairs", type=int, default=None, help="pairs per world (default: preset's)")
    ap.add_argument(
        "--tile-runs", type=int, default=1, help="repeated tile streaming runs (median)"
    )
    return ap


def apply_quick(a: argparse.Namespace) -> None:
    """``--quick``: the sizes not given on the command line made small."""
    a.chunks = a.chunks or 8
    a.repeats, a.cold = min(a.repeats, 16), min(a.cold, 4)
    a.route_steps = a.route_steps or 30
    a.pairs = a.pairs or 16


Row = tuple[str, str, str, str]


def tiles_rows(a: argparse.Namespace) -> list[Row]:
    """Tile streaming (median of ``--tile-runs``), its whole-grid time and CPU time."""
    runs = [bench_tiles(a.preset, a.workers, a.chunks) for _ in range(a.tile_runs)]
    dt, count, full, cpu = (statistics.median(v) for v in zip(*runs))
    return [
        (
            "tiles streamed (64 px)",
            f"{int(count)} in {dt:.1f} s",
            f"{count / dt:.0f} tiles/s",
            "",
        ),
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
    ]


def cold_row(a: argparse.Namespace) -> Row:
    """A cold panorama's median."""
    wall, cpu = bench_cold(a.preset, a.cold)
    return (
        "cold panorama 64 x 256 (median)",
        f"{wall:.0f} ms / {cpu:.0f} ms CPU",
        f"{a.cold} points",
        "fresh chunks",
    )


def route_row(a: argparse.Namespace) -> Row:
    """Route C-1's panoramas at the network's size, in order from a fresh world."""
    wall, cpu, n = bench_route("chicago", "C-1", a.route_steps, (32, 128))
    return (
        "route C-1 panorama 32 x 128 (mean)",
        f"{wall:.0f} ms / {cpu:.0f} ms CPU",
        f"{n} in order",
        "fresh world",
    )


def warm_rows(a: argparse.Namespace) -> list[Row]:
    """A warm panorama and a warm pair sample, of the preset and of Singapore."""
    rows = []
    for preset in dict.fromkeys([a.preset, "singapore"]):
        pano_ms, sample_ms, pano_cpu, sample_cpu = bench_warm(preset, a.repeats)
        rows += [
            (
                f"warm panorama 64 x 256, {preset}",
                f"{pano_ms:.1f} ms / {pano_cpu:.1f} ms CPU",
                f"{a.repeats} runs",
                "< 20 ms CPU" + (" ok" if pano_cpu < 20 else " MISSED"),
            ),
            (
                f"warm pair sample 64 px, {preset}",
                f"{sample_ms:.1f} ms / {sample_cpu:.1f} ms CPU",
                f"{a.repeats} runs",
                "aim < 10 ms CPU",
            ),
        ]
    return rows


def pairs_rows(a: argparse.Namespace) -> list[Row]:
    """The pair set the old way and the baseline preset's way, each extrapolated to the
    preset's worlds."""
    from wag.nn.data import split_worlds

    rows = []
    per = a.pairs or _per_world()
    for old in (True, False):
        wall, cpu, full = bench_pairs(a.pair_worlds, per, old)
        n_worlds = len(split_worlds(full, "train"))
        scale = n_worlds / a.pair_worlds
        workers = 1 if old else int(full["workers"])
        how = "old way" if old else "baseline way"
        rows += [
            (
                f"pair set {a.pair_worlds} worlds x {per}, {how}",
                f"{wall:.1f} s / {cpu:.1f} s CPU",
                f"{workers} process(es)",
                "cold caches",
            ),
            (
                f"  extrapolated: {n_worlds} x {per} pairs",
                f"{wall * scale / 60:.1f} min / {cpu * scale / 60:.1f} min CPU",
                f"x {scale:g} worlds",
                "" if per == _per_world() else f"preset: {_per_world()}/world",
            ),
        ]
    return rows


def rss_row() -> Row:
    """The peak resident memory of this process and its workers, against 4 GB."""
    rss = _peak_rss_mb()
    return (
        "peak RSS (max of process, workers)",
        f"{rss:.0f} MB",
        "",
        "< 4096 MB" + (" ok" if rss < 4096 else " MISSED"),
    )


def print_table(preset: str, rows: list[Row], load0: float) -> None:
    """The load at the start and now, then the rows as a Markdown table."""
    load = os.getloadavg()[0]
    print(
        f"bench_world: preset {preset}, load average {load0:.1f} at the start and "
        f"{load:.1f} at the end, on {os.cpu_count()} cores"
    )
    print(f"| {'measure':40s} | {'value':26s} | {'detail':16s} | {'bound':20s} |")
    print(f"|{'-' * 42}|{'-' * 28}|{'-' * 18}|{'-' * 22}|")
    for r in rows:
        print(f"| {r[0]:40s} | {r[1]:26s} | {r[2]:16s} | {r[3]:20s} |")


def main() -> int:
    a = build_parser().parse_args()
    if a.quick:
        apply_quick(a)
    rows = []
    load0 = os.getloadavg()[0]
    if "tiles" in a.only:
        rows += tiles_rows(a)
    if "cold" in a.only:
        rows.append(cold_row(a))
    if "route" in a.only and a.preset == "chicago":
        rows.append(route_row(a))
    if "warm" in a.only:
        rows += warm_rows(a)
    if "pairs" in a.only:
        rows += pairs_rows(a)
    rows.append(rss_row())
    print_table(a.preset, rows, load0)
    publish(a, rows)
    return 0


def publish(a: argparse.Namespace, rows: list[Row]) -> None:
    """The table as the ``world`` section of docs/benchmarks.md."""
    report.publish_tables(
        "world",
        [report.table(["measure", "value", "detail", "bound"], rows)],
        state="Cold: a fresh world builds the chunk layers a panorama needs; route: route "
        "C-1's panoramas in order from a fresh world; warm: chunks already built. The pair "
        "sets render into a fresh data root.",
        repeats="Panoramas and samples: medians (route: the mean). CPU time counts this "
        "process and its workers.",
        quick=a.quick,
    )


def _per_world() -> int:
    """Training pairs per world in the ``baseline`` preset."""
    from wag.nn.data import split_worlds
    from wag.nn.train import train_config

    d = train_config("baseline")["data"]
    return int(d["n_train"]) // len(split_worlds(d, "train"))


if __name__ == "__main__":
    raise SystemExit(main())
