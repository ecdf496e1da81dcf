"""Speed of the pose particle filter (x, y, heading) beside the 2-D particle filter.

Usage::

    .venv/bin/python benchmarks/bench_pose_filter.py            # about 3 minutes on 2 cores
    .venv/bin/python benchmarks/bench_pose_filter.py --quick    # fewer repetitions
    .venv/bin/python benchmarks/bench_pose_filter.py --json out.json --publish
    .venv/bin/python benchmarks/bench_pose_filter.py --only database   # section 3 alone

Issue 28's case: N = 100,000 particles on the Chicago grid (256 x 256 = 65,536 tiles of 60 m),
K = 16 heading bins (a 1,048,576-cell pose-aware similarity), from the paper's 2.97 km prior and
an unknown heading, body-frame odometry of 250 m steps with turns. The similarity is given
(random numbers, a few reused) in sections 1 and 2, which give the filter's share of the target
of 50 ms a step; section 3 times the whole step, the similarity over the K x tiles database
included.

Sections:

1. one warm step (medians over steps interleaved round-robin across the variants, so that a
   noisy neighbour slows them alike): the phases (predict, weight, estimate, resample; wall ms),
   the filter's total wall and CPU time (``time.thread_time``: what a preemption by another
   process does not inflate) and its ratio to the 2-D filter's, for the 2-D filter, the pose
   filter with the likelihood table over all ``n_tiles K`` cells, over the particles' cells only,
   and with linear heading interpolation; beside them the cold step: the first step after
   construction and initialisation (page faults of fresh buffers included), once per variant;
2. the pose filter's warm step against K (8, 16, 32) and N (100k, 1M);
3. the whole step (bench_pose_database.py): the similarity over a random 65,536 K x 128 database
   (``TileEmbeddings``, float32, bfloat16 and int8 with its checked kernel) into the pose
   filter, for K = 1, 8, 16: the database's bytes and build time, the similarity (2 torch
   threads; and 1 thread, CPU time) and the filter, medians interleaved across the variants,
   ratios to K = 1 (how storage and time grow with K).

Nothing is asserted; the target is printed. ``--publish`` writes the section ``pose`` of
docs/benchmarks.md (through report.py); without it nothing is written but ``--json``.
"""

from __future__ import annotations

import argparse
import json
import time

import bench_pose_database
import numpy as np
import report

from wag.filter import (
    GaussianModel,
    MotionModel,
    ParticleFilter,
    PoseMotionModel,
    PoseParticleFilter,
)
from wag.geo import CHICAGO

N, K, TARGET_MS = 100_000, 16, 50.0


def inputs(n_tiles: int, k: int, reps: int, seed: int = 0):
    """Four reused similarities ``(4, n_tiles, k)`` float32 and the odometry of ``reps`` steps:
    pose rows (250 m forward, a little sideways, turns of up to 30 degrees) and their east/north
    equivalents for the 2-D filter."""
    rng = np.random.default_rng(seed)
    sims = rng.uniform(0.2, 0.9, (4, n_tiles, k)).astype(np.float32)
    pose = np.column_stack(
        [250 + rng.normal(0, 5, reps), rng.normal(0, 2, reps), rng.uniform(-30, 30, reps)]
    )
    heading = np.radians(np.cumsum(pose[:, 2]))
    xy = np.column_stack([pose[:, 0] * np.sin(heading), pose[:, 0] * np.cos(heading)])
    return sims, pose, xy


def make(kind: str, n: int, k: int, seed: int = 0):
    """One filter of the bench, initialised from the paper's prior 1.3 km off the map centre."""
    grid = CHICAGO.grid
    kw = {"rng": np.random.default_rng(seed), "compute_metrics": False, "copy_records": False}
    meas = GaussianModel(0.1)
    if kind == "2-D":
        f = ParticleFilter(grid, meas, MotionModel(0.02), n, **kw)
    else:
        mode, interp = {
            "pose table": ("table", "nearest"),
            "pose particles": ("particles", "nearest"),
            "pose linear": ("particles", "linear"),
        }[kind]
        f = PoseParticleFilter(
            grid, meas, PoseMotionModel(0.02, 1.0), n, k, interp, likelihood=mode, **kw
        )
    x0, y0, x1, y1 = grid.bounds
    f.init_gaussian(np.array([(x0 + x1) / 2 + 1300.0, (y0 + y1) / 2]), 2970.0)
    return f


def one_step(f, t: int, sims, pose, xy) -> tuple[dict[str, float], float]:
    """One step of ``f`` (step ``t`` of the route; ``t = 0`` has no odometry): the record's
    timings and the thread's CPU seconds."""
    s = sims[t % len(sims)]
    c0 = time.thread_time()
    if isinstance(f, PoseParticleFilter):
        rec = f.step(None if t == 0 else pose[t - 1], s)
    else:
        rec = f.step(None if t == 0 else xy[t - 1], s[:, 0])
    return dict(rec.timing_s), time.thread_time() - c0


def medians(rows: list[tuple[dict[str, float], float]]) -> dict[str, float]:
    keys = rows[0][0].keys()
    out = {k: 1e3 * float(np.median([r[0][k] for r in rows])) for k in keys}
    out["cpu"] = 1e3 * float(np.median([r[1] for r in rows]))
    return out


def step_section(reps: int) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    kinds = ("2-D", "pose table", "pose particles", "pose linear")
    sims, pose, xy = inputs(CHICAGO.grid.n_tiles, K, reps + 1)
    filters, cold = {}, {}
    for kind in kinds:  # cold: the first step of a fresh filter
        t0 = time.perf_counter()
        filters[kind] = make(kind, N, K)
        built = time.perf_counter() - t0
        timing, _ = one_step(filters[kind], 0, sims, pose, xy)
        cold[kind] = {"build_ms": 1e3 * built, "first_step_ms": 1e3 * timing["filter"]}
    warm: dict[str, list] = {k: [] for k in kinds}
    for t in range(1, reps + 1):
        for kind in kinds:
            warm[kind].append(one_step(filters[kind], t, sims, pose, xy))
    out = {k: medians(v) for k, v in warm.items()}
    base = out["2-D"]
    print(f"\n1. One warm step, N = {N:,}, {CHICAGO.grid.n_tiles:,} tiles, K = {K} (ms, median")
    print(f"   over {reps} steps; the phases wall-clock; ratio: filter CPU / the 2-D filter's)")
    print(
        f"{'':16}{'predict':>9}{'weight':>9}{'estimate':>9}{'resample':>9}{'filter':>9}"
        f"{'CPU':>8}{'ratio':>7}{'cold':>9}  target"
    )
    for kind, m in out.items():
        m["ratio"] = m["cpu"] / base["cpu"]
        print(
            f"{kind:16}{m['predict']:9.2f}{m['weight']:9.2f}{m['estimate']:9.2f}"
            f"{m['resample']:9.2f}{m['filter']:9.2f}{m['cpu']:8.2f}{m['ratio']:7.2f}"
            f"{cold[kind]['first_step_ms']:9.2f}  {'' if kind == '2-D' else f'< {TARGET_MS:g} ms'}"
        )
    return out, cold


def scaling_section(reps: int) -> dict[str, float]:
    print("\n2. The pose filter's warm step (filter CPU ms, median; likelihood 'auto') against")
    print("   K and N")
    out = {}
    for n in (100_000, 1_000_000):
        for k in (8, 16, 32):
            sims, pose, xy = inputs(CHICAGO.grid.n_tiles, k, reps + 1, seed=k)
            f = PoseParticleFilter(
                CHICAGO.grid, GaussianModel(0.1), PoseMotionModel(0.02, 1.0), n, k,
                rng=np.random.default_rng(0), compute_metrics=False, copy_records=False,
            )  # fmt: skip
            f.init_uniform()
            rows = [one_step(f, t, sims, pose, xy) for t in range(reps + 1)][1:]
            m = medians(rows)
            key = f"N {n:,}, K {k}"
            out[key] = m["cpu"]
            print(f"  {key:18} {m['cpu']:8.2f} ms   ({f.likelihood}, wall {m['filter']:.2f} ms)")
    return out


def publish(res: dict, args: argparse.Namespace, reps: int) -> None:
    """The ``pose`` section of docs/benchmarks.md (the sections that ran)."""
    tables = []
    if "step" in res:
        heads = ["filter", "predict", "weight", "estimate", "resample", "filter (wall)"]
        heads += ["filter CPU", "ratio to 2-D", "cold first step"]
        rows = [
            [k, m["predict"], m["weight"], m["estimate"], m["resample"], m["filter"], m["cpu"],
             m["ratio"], res["cold"][k]["first_step_ms"]]
            for k, m in res["step"].items()
        ]  # fmt: skip
        caption = (
            f"1. One step at N = {N:,}, 65,536 tiles, K = {K} (ms; the similarity excluded; "
            f"target for the pose filter with its similarity: {TARGET_MS:g} ms):"
        )
        tables.append(report.table(heads, rows, caption))
    if "scaling" in res:
        tables.append(
            report.table(
                ["case", "filter CPU (ms)"],
                [[k, v] for k, v in res["scaling"].items()],
                "2. The pose filter's step against K and N (likelihood 'auto'):",
            )
        )
    if "database" in res:
        tables.append(bench_pose_database.table(res["database"]))
    report.publish_tables(
        "pose",
        tables,
        state="Warm (the cold column: the first step of a fresh filter); the paper's prior, "
        "unknown heading; a given similarity per step (1, 2), or the similarity over a random "
        "K x tiles database with a planted true cell (3). The filter is single-threaded.",
        repeats=f"{report.medians(reps, 'steps')} in table 1, interleaved round-robin across "
        f"the filters; medians of {db_reps(args)} steps in table 3, interleaved across the "
        "variants.",
        notes=bench_pose_database.notes(res["database"]) if "database" in res else [],
        quick=args.quick,
    )


def db_reps(args: argparse.Namespace) -> int:
    return 10 if args.quick else 30


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", help="also write the numbers to this file")
    ap.add_argument("--publish", action="store_true", help="write docs/benchmarks.md's section")
    ap.add_argument(
        "--only",
        default="step,scaling,database",
        help="comma-separated subset of step (1), scaling (2), database (3)",
    )
    args = ap.parse_args()
    only = set(args.only.split(","))
    if only - {"step", "scaling", "database"}:
        ap.error(f"--only: unknown sections {sorted(only - {'step', 'scaling', 'database'})}")
    reps = 10 if args.quick else 40
    print("machine:", report.machine())
    res: dict = {}
    if "step" in only:
        res["step"], res["cold"] = step_section(reps)
    if "scaling" in only:
        res["scaling"] = scaling_section(max(5, reps // 4))
    if "database" in only:
        res["database"] = bench_pose_database.section(db_reps(args))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    if args.publish:
        publish(res, args, reps)


if __name__ == "__main__":
    main()
