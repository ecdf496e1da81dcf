"""Speed, memory and accuracy of the grid (histogram) filter beside the particle filter.

Usage::

    .venv/bin/python benchmarks/bench_grid.py            # about 2 minutes on 2 cores
    .venv/bin/python benchmarks/bench_grid.py --quick    # fewer repetitions
    .venv/bin/python benchmarks/bench_grid.py --json out.json

All times are medians over steps interleaved round-robin across the variants (a noisy neighbour
on the shared cores slows them alike). Both filters are single-threaded, so the thread's CPU
time (``time.thread_time``, which a preemption by another process does not inflate) is what they
take on a quiet core; it is printed beside the wall-clock time. Measured on the Chicago grid
(256 x 256 tiles of 60 m) along a route of 250 m steps with 2 % odometry noise, from the paper's
prior (a 2.97 km Gaussian 1.3 km off), with a synthetic similarity per step. Nothing is
asserted; targets are printed.

Sections:
1. one step, grid filter at 1024 x 1024 cells (15 m, the default) and 256 x 256 (60 m, one cell
   per tile), particle filter at 100k and 1M particles: the filter's own phases (grid: predict,
   update, estimate; targets < 25 ms and < 2 ms; particles: predict, weight, estimate,
   resample), then the metrics callback (the same code for both), and the state's memory;
2. the predict convolution at 1024 x 1024: direct (banded sparse rows + ndimage columns) against
   a zero-padded real FFT, for the route's kernel and for a wide one, and ndimage on both axes;
3. grid step time against the number of cells (map area / cell^2);
4. accuracy against cell size and particle count on a Singapore-sized world (16 x 16 tiles of
   90 m, 100 steps, exact start, 5 % noise, synthetic similarity): distance of the mean and error
   in spread against the finest grid (1.5 m cells), every step;
5. (``--network``) the same on the singapore experiment with the shipped WAG network.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from collections.abc import Callable

import numpy as np
import report
import scipy
import scipy.ndimage as ndi

from wag.filter import GaussianModel, GridFilter, MotionModel, ParticleFilter
from wag.filter.lattice import band_matrix, convolve_direct, convolve_fft, discrete_gaussian
from wag.filter.metrics import MetricsCollector
from wag.geo import CHICAGO, SINGAPORE, TileGrid


def machine() -> dict[str, object]:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
    }


def route(grid: TileGrid, n: int, step_m: float, rng: np.random.Generator) -> np.ndarray:
    """``(n, 2)`` heading random walk of ``step_m`` steps, turned back 1 km from the edges."""
    x0, y0, x1, y1 = grid.bounds
    margin = min(1000.0, 0.2 * (x1 - x0))
    lo, hi = np.array([x0, y0]) + margin, np.array([x1, y1]) - margin
    p, heading = [lo + 0.3 * (hi - lo)], 0.5
    for _ in range(n - 1):
        heading += rng.normal(0.0, 0.35)
        while True:
            q = p[-1] + step_m * np.array([math.cos(heading), math.sin(heading)])
            if np.all((q >= lo) & (q <= hi)):
                break
            heading += 0.5
        p.append(q)
    return np.array(p)


def scenario(grid: TileGrid, n: int, step_m: float, frac: float, width_m: float, seed: int):
    """Truth ``(n, 2)``, noisy odometry ``(n - 1, 2)``, similarities ``(n, n_tiles)`` float32."""
    rng = np.random.default_rng(seed)
    truth = route(grid, n, step_m, rng)
    d = np.diff(truth, axis=0)
    odo = d + rng.normal(0.0, 1.0, d.shape) * frac * np.linalg.norm(d, axis=1, keepdims=True)
    c = grid.all_centers_xy()
    sims = np.empty((n, grid.n_tiles), dtype=np.float32)
    for t, xy in enumerate(truth):
        bump = np.exp(-np.sum((c - xy) ** 2, axis=1) / (2 * width_m**2))
        sims[t] = 0.3 + 0.5 * bump + 0.05 * rng.standard_normal(grid.n_tiles)
    return truth, odo, sims


def state_bytes(f: object) -> int:
    """Bytes of the numpy arrays a filter holds (its buffers and, for the PF, its workspace)."""
    total = 0
    for v in vars(f).values():
        if isinstance(v, np.ndarray):
            total += v.nbytes
        elif isinstance(v, tuple):
            total += sum(a.nbytes for a in v if isinstance(a, np.ndarray))
        elif hasattr(v, "__dict__") and not callable(v):
            total += sum(a.nbytes for a in vars(v).values() if isinstance(a, np.ndarray))
    return total


class TimedMetrics(MetricsCollector):
    """The metrics callback, also timing itself in CPU seconds (``timing_s["metrics_cpu"]``)."""

    def step(self, record) -> None:
        c0 = time.thread_time()
        super().step(record)
        record.timing_s["metrics_cpu"] = time.thread_time() - c0


def step_section(reps: int) -> dict[str, dict[str, float]]:
    grid = CHICAGO.grid
    truth, odo, sims = scenario(grid, reps + 3, 250.0, 0.02, 150.0, seed=0)
    mean0 = truth[0] + [1300.0 * math.cos(1.0), 1300.0 * math.sin(1.0)]
    meas, motion = GaussianModel(0.1), MotionModel(0.02)
    kw = {"compute_metrics": False, "copy_records": False}
    rng = np.random.default_rng
    filters: dict[str, object] = {
        "grid 1024 x 1024 (15 m)": GridFilter(grid, meas, motion, **kw),
        "grid 256 x 256 (60 m)": GridFilter(grid, meas, motion, cell_m=60.0, **kw),
        "particles 100k": ParticleFilter(grid, meas, motion, 100_000, rng=rng(0), **kw),
        "particles 1M": ParticleFilter(grid, meas, motion, 1_000_000, rng=rng(0), **kw),
    }
    for f in filters.values():
        f.callbacks.insert(0, TimedMetrics(grid.tile_m))  # first, as compute_metrics puts it
    times: dict[str, dict[str, list[float]]] = {k: {} for k in filters}
    for f in filters.values():
        f.init_gaussian(mean0, 2970.0)
        f.step(None, sims[0], truth[0])
    for t in range(1, reps + 1):
        for name, f in filters.items():
            c0 = time.thread_time()
            rec = f.step(odo[t - 1], sims[t], truth[t])
            cpu = time.thread_time() - c0
            times[name].setdefault("filter_cpu", []).append(cpu - rec.timing_s["metrics_cpu"])
            for phase, s in rec.timing_s.items():
                times[name].setdefault(phase, []).append(s)
    out = {}
    print(f"\n1. One step (ms, median over {reps} steps): the filter's phases (wall-clock), the")
    print("   filter's and the metrics callback's CPU time; memory of the filter's arrays")
    head = f"{'':26}{'predict':>9}{'update':>9}{'estimate':>9}{'resample':>9}{'filter':>9}"
    print(head + f"{'CPU':>8}{'metrics':>9}{'CPU':>8}{'MB':>8}  target (filter)")
    target = {"grid 1024 x 1024 (15 m)": "< 25 ms", "grid 256 x 256 (60 m)": "< 2 ms"}
    for name, f in filters.items():
        m = {k: 1e3 * float(np.median(v)) for k, v in times[name].items()}
        m["state_mb"] = state_bytes(f) / 1e6
        print(
            f"{name:26}{m['predict']:9.2f}{m['weight']:9.2f}{m['estimate']:9.2f}"
            f"{m.get('resample', 0.0):9.2f}{m['filter']:9.2f}{m['filter_cpu']:8.2f}"
            f"{m['metrics']:9.2f}{m['metrics_cpu']:8.2f}{m['state_mb']:8.1f}"
            f"  {target.get(name, '')}"
        )
        out[name] = m
    return out


def interleaved(fns: dict[str, Callable[[], object]], reps: int) -> dict[str, float]:
    """Median CPU ms of the calling thread per call (``<name> wall``: wall-clock ms),
    repetitions interleaved round-robin after one warm-up call each."""
    for f in fns.values():
        f()
    ts: dict[str, list[float]] = {k: [] for k in fns}
    ws: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(reps):
        for k, f in fns.items():
            c0, t0 = time.thread_time(), time.perf_counter()
            f()
            ws[k].append(time.perf_counter() - t0)
            ts[k].append(time.thread_time() - c0)
    out = {k: 1e3 * float(np.median(v)) for k, v in ts.items()}
    return out | {f"{k} wall": 1e3 * float(np.median(v)) for k, v in ws.items()}


def conv_section(reps: int) -> dict[str, dict[str, float]]:
    rng = np.random.default_rng(1)
    print("\n2. Predict convolution at 1024 x 1024 cells of 15 m (CPU ms, median)")
    out = {}
    for label, s_m in (("route step: 250 m at 2 % = 5 m", 5.0), ("wide: 120 m", 120.0)):
        kernel = discrete_gaussian((s_m / 15.0) ** 2)
        a = rng.random((1024, 1024))
        res = np.empty_like(a)
        tmp = np.empty_like(a)
        work = (np.empty((1024, 1024 + len(kernel) - 1)), np.empty((1024, 1024 + len(kernel) - 1)))

        def nd_both(kernel=kernel, a=a, res=res, tmp=tmp) -> None:
            ndi.correlate1d(a, kernel, axis=0, output=tmp, mode="constant")
            ndi.correlate1d(tmp, kernel, axis=1, output=res, mode="constant")

        fns = {
            "direct": lambda k=kernel, a=a, r=res, w=work: convolve_direct(a, k, 3, -5, r, w),
            "fft": lambda k=kernel, a=a, r=res: convolve_fft(a, k, 3, -5, out=r),
            "fft 2 threads": lambda k=kernel, a=a, r=res: convolve_fft(a, k, 3, -5, r, 2),
            "ndimage both axes": nd_both,
            "banded rows only": lambda k=kernel, a=a: band_matrix(k, 1024, 3) @ a,
        }
        m = interleaved(fns, max(3, reps // 3))
        # CPU of the calling thread, except for the threaded FFT: its wall-clock time
        shown = {k: v for k, v in m.items() if not k.endswith(" wall")}
        shown["fft 2 threads"] = m["fft 2 threads wall"]
        print(
            f"  {label} ({len(kernel)} taps): "
            + ", ".join(f"{k} {v:.1f}" for k, v in shown.items())
        )
        print(
            "    wall-clock: "
            + ", ".join(f"{k[:-5]} {v:.1f}" for k, v in m.items() if k.endswith(" wall"))
        )
        out[label] = m | {"taps": len(kernel)}
    return out


def scaling_section(reps: int) -> dict[str, float]:
    print(
        "\n3. Grid step (predict + update + estimate, no metrics; CPU) against the number of cells"
    )
    out = {}
    meas, motion = GaussianModel(0.1), MotionModel(0.02)
    for tiles, cell in ((256, 60.0), (256, 30.0), (256, 15.0), (512, 15.0)):
        grid = TileGrid((0.0, 0.0), 60.0, tiles, tiles)
        truth, odo, sims = scenario(grid, reps + 2, 250.0, 0.02, 150.0, seed=2)
        gf = GridFilter(grid, meas, motion, cell_m=cell, compute_metrics=False, copy_records=False)
        gf.init_gaussian(truth[0], 2970.0)
        ts = []
        for t in range(reps + 1):
            c0 = time.thread_time()
            gf.step(None if t == 0 else odo[t - 1], sims[t])
            ts.append(time.thread_time() - c0)
        ts = ts[1:]
        n = gf.rows * gf.cols
        ms = 1e3 * float(np.median(ts))
        area = grid.area_km2
        print(
            f"  {gf.rows:5d} x {gf.cols:<5d} cells ({area:.0f} km^2, {cell:g} m): {ms:7.2f} ms"
            f"  ({1e6 * ms / n:.1f} ns per cell)"
        )
        out[f"{gf.rows}x{gf.cols}"] = ms
    return out


def accuracy(
    grid: TileGrid,
    truth: np.ndarray,
    odo: np.ndarray,
    sims: np.ndarray,
    meas: GaussianModel,
    motion: MotionModel,
    cells: tuple[float, ...],
    particles: tuple[int, ...],
    seeds: int,
) -> dict[str, dict[str, float]]:
    """Distance of each filter's posterior mean to the finest grid's (``cells[0]``), and its
    spread's error, over every step (particle filters: every seed), from the exact start."""

    def summary(recs) -> tuple[np.ndarray, np.ndarray]:
        return (
            np.array([r.estimate_xy for r in recs]),
            np.array([r.metrics["spread_m"] for r in recs]),
        )

    runs = {}
    for cell in cells:
        gf = GridFilter(grid, meas, motion, cell_m=cell, copy_records=False)
        gf.init_at(truth[0])
        t0 = time.perf_counter()
        runs[f"grid {cell:g} m"] = ([summary(gf.run(odo, sims, truth))], time.perf_counter() - t0)
    for n in particles:
        per_seed, t0 = [], time.perf_counter()
        for seed in range(seeds):
            pf = ParticleFilter(grid, meas, motion, n, rng=np.random.default_rng(seed))
            pf.init_at(truth[0])
            per_seed.append(summary(pf.run(odo, sims, truth)))
        runs[f"particles {n:,}"] = (per_seed, (time.perf_counter() - t0) / seeds)
    ref_mean, ref_spread = runs[f"grid {cells[0]:g} m"][0][0]
    out = {}
    print(f"  {'':20}{'mean: median / max dist (m)':>30}{'spread: median / max |err| (m)':>32}")
    for name, (items, secs) in runs.items():
        d = np.concatenate([np.linalg.norm(m - ref_mean, axis=1) for m, _ in items])
        e = np.concatenate([np.abs(s - ref_spread) for _, s in items])
        print(
            f"  {name:20}{np.median(d):15.2f} / {d.max():6.2f}"
            f"{np.median(e):20.2f} / {e.max():6.2f}    {secs:.2f} s a run"
        )
        out[name] = {
            "mean_dist_median_m": float(np.median(d)),
            "mean_dist_max_m": float(d.max()),
            "spread_err_median_m": float(np.median(e)),
            "spread_err_max_m": float(e.max()),
            "seconds_per_run": secs,
        }
    return out


def accuracy_section(seeds: int) -> dict[str, dict[str, float]]:
    print("\n4. Accuracy on a Singapore-sized world, synthetic similarity, against 1.5 m cells")
    grid = SINGAPORE.grid
    truth, odo, sims = scenario(grid, 100, 50.0, 0.05, 120.0, seed=7)
    return accuracy(
        grid, truth, odo, sims, GaussianModel(0.1), MotionModel(0.05),
        (1.5, 3.0, 7.5, 22.5, 90.0), (1_000, 10_000, 100_000), seeds,
    )  # fmt: skip


def network_section(seeds: int) -> dict[str, dict[str, float]]:
    """The Singapore experiment itself (its world, route, odometry of seed 0 and the shipped WAG
    network): the particle filter's posterior mean against the exact one."""
    from wag.experiments import make_config, scenario_rng
    from wag.experiments.inputs import prepare_inputs
    from wag.world import odometry

    print("\n5. The singapore experiment with the shipped WAG network, against 1.5 m cells")
    conf = make_config("singapore", "wag")
    inputs = prepare_inputs(conf)
    truth = np.asarray(inputs.truth_xy, dtype=np.float64)
    odo = odometry(truth, conf["odometry_noise_frac"], scenario_rng("singapore", 0, "odometry"))
    sims = np.stack([inputs.tiles.similarity(q) for q in inputs.queries])
    return accuracy(
        inputs.grid, truth, odo, sims, inputs.measurement,
        MotionModel(conf["odometry_noise_frac"]), (1.5, 3.0, 9.0, 22.5),
        (10_000, 100_000, 1_000_000), seeds,
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", help="also write the numbers to this file")
    ap.add_argument(
        "--network",
        action="store_true",
        help="also section 5: the singapore experiment with the shipped network (renders and "
        "embeds the Singapore world the first time, about a minute)",
    )
    args = ap.parse_args()
    reps = 10 if args.quick else 30
    info = machine()
    print("machine:", json.dumps(info))
    res = {
        "machine": info,
        "step": step_section(reps),
        "convolution": conv_section(reps),
        "scaling": scaling_section(max(5, reps // 3)),
        "accuracy": accuracy_section(2 if args.quick else 4),
    }
    if args.network:
        res["network"] = network_section(2 if args.quick else 4)
    res["machine"]["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(
        "\nload average before / after:", info["load_average"], res["machine"]["load_average_after"]
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    publish(res, args, reps)


def step_table(step: dict[str, dict[str, float]]) -> report.Table:
    target = {"grid 1024 x 1024 (15 m)": "< 25 ms", "grid 256 x 256 (60 m)": "< 2 ms"}
    rows = [
        [
            name,
            m["predict"],
            m["weight"],
            m["estimate"],
            m.get("resample"),
            m["filter"],
            m["filter_cpu"],
            m["metrics"],
            m["state_mb"],
            target.get(name, ""),
        ]
        for name, m in step.items()
    ]
    return report.table(
        [
            "filter",
            "predict",
            "update",
            "estimate",
            "resample",
            "filter",
            "filter CPU",
            "metrics",
            "state (MB)",
            "target (filter)",
        ],
        rows,
        "1. One step on the Chicago grid (ms; the phases wall-clock, then the filter's CPU "
        "time, the metrics callback, the memory of the filter's arrays):",
    )


def conv_table(conv: dict[str, dict[str, float]]) -> report.Table:
    names = ("direct", "fft", "fft 2 threads", "ndimage both axes", "banded rows only")
    rows = []
    for label, m in conv.items():
        shown = {k: m[k] for k in names} | {"fft 2 threads": m["fft 2 threads wall"]}
        rows.append([f"{label} ({m['taps']} taps)", *(shown[k] for k in names)])
    return report.table(
        ["kernel", *names],
        rows,
        "2. The predict convolution at 1024 x 1024 cells of 15 m (CPU ms; the threaded FFT: "
        "wall ms):",
    )


def scaling_table(scaling: dict[str, float]) -> report.Table:
    rows = []
    for cells, ms in scaling.items():
        r, c = (int(x) for x in cells.split("x"))
        rows.append([f"{r:,} x {c:,}", ms, f"{1e6 * ms / (r * c):.1f}"])
    return report.table(
        ["cells", "step CPU (ms)", "ns per cell"],
        rows,
        "3. Grid step (predict, update, estimate; no metrics) against the number of cells:",
    )


def accuracy_table(acc: dict[str, dict[str, float]], caption: str) -> report.Table:
    rows = [
        [
            name,
            m["mean_dist_median_m"],
            m["mean_dist_max_m"],
            m["spread_err_median_m"],
            m["spread_err_max_m"],
            m["seconds_per_run"],
        ]
        for name, m in acc.items()
    ]
    return report.table(
        [
            "filter",
            "mean: median dist (m)",
            "mean: max dist (m)",
            "spread: median err (m)",
            "spread: max err (m)",
            "s a run",
        ],
        rows,
        caption,
    )


def publish(res: dict, args: argparse.Namespace, reps: int) -> None:
    """The ``grid`` section of docs/benchmarks.md."""
    tables = [
        step_table(res["step"]),
        conv_table(res["convolution"]),
        scaling_table(res["scaling"]),
        accuracy_table(
            res["accuracy"],
            "4. Accuracy on a Singapore-sized world (16 x 16 "
            "tiles of 90 m, 100 steps, synthetic similarity) against 1.5 m "
            "cells:",
        ),
    ]
    if "network" in res:
        tables.append(
            accuracy_table(
                res["network"],
                "5. The singapore experiment with the shipped WAG network, against 1.5 m cells:",
            )
        )
    report.publish_tables(
        "grid",
        tables,
        state="Warm: a synthetic similarity per step, along a route of 250 m steps with "
        "2 % odometry noise, from the paper's prior. Both filters are single-threaded.",
        repeats=f"{report.medians(reps, 'steps')}, interleaved round-robin across the filters.",
        quick=args.quick,
    )


if __name__ == "__main__":
    main()
