"""Ray on one machine (issue 17): tile-embedding throughput with 1 and 2 Ray workers against the
local path, and Ray's overhead per task for a sweep of tiny runs.

    .venv/bin/python benchmarks/bench_ray.py                 # 16,384 Chicago tiles, 40 tiny runs
    .venv/bin/python benchmarks/bench_ray.py --tiles 65536   # the whole Chicago grid

What it measures, on a local Ray instance with 2 CPUs (``ray.init(num_cpus=2)``, started once
and warm: its workers are reused):

* **embedding**: the first ``--tiles`` tiles of Chicago (world seed 0) rendered and embedded by
  the shipped trinomial network into an empty cache folder each time (cold caches, the case of
  a new world), by the local path (2 torch threads), then by Ray Data with 1 and 2 actors (one
  torch thread each, as Ray sets it). Tiles per second, the ratio to the local path, and
  whether the three files have the same sha256;
* **sweep**: ``--runs`` tiny runs (Singapore, 3 steps, 1,000 particles, no recording; the
  inputs cached), locally one after another and as Ray tasks. The overhead per task is the
  Ray sweep's wall time times its CPUs, minus the seconds the runs spent inside their tasks,
  over the number of runs; and the median round trip of an empty task.

Printed, and written to ``runs/benchmarks/ray.json`` (``--out``). Wall times on 2 shared cores are
noisy: compare the rows of one run side by side.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import report

from wag.io import write_json


def embedding(tiles: int, cpus: int) -> list[dict]:
    import numpy as np

    from wag.distributed import tile_runners
    from wag.nn.checkpoint import checkpoint_for
    from wag.nn.embed import embed_tiles
    from wag.world.world import world_for

    world = world_for("chicago", 0)
    model, _ = checkpoint_for("trinomial")
    px = model.config.aerial_px
    idx = np.arange(min(tiles, world.grid.n_tiles), dtype=np.int64)
    rows = []
    for label, workers in (("local", None), ("ray, 1 worker", 1), (f"ray, {cpus} workers", cpus)):
        with tempfile.TemporaryDirectory() as tmp:
            runner = None
            if workers is not None:
                runner = tile_runners(workers=workers)(world, "trinomial", model)
            t0 = time.perf_counter()
            e, _ = embed_tiles(
                world, model, px, cache_dir=Path(tmp), progress=False, indices=idx, runner=runner
            )
            sec = time.perf_counter() - t0
        rows.append(
            {
                "path": label,
                "tiles": len(idx),
                "seconds": sec,
                "tiles_per_s": len(idx) / sec,
                "sha256": hashlib.sha256(e.tobytes()).hexdigest(),
            }
        )
        print(f"  embedding, {label}: {len(idx) / sec:,.0f} tiles/s ({sec:.1f} s)", flush=True)
    for r in rows:
        r["vs_local"] = r["tiles_per_s"] / rows[0]["tiles_per_s"]
        r["same_file"] = r["sha256"] == rows[0]["sha256"]
    return rows


def sweep(n_runs: int, cpus: int) -> dict:
    import ray

    from wag.distributed import RaySweep
    from wag.experiments.runner import run_many

    over = {"max_steps": 3, "n_particles": 1000}
    seeds = list(range(n_runs))
    with tempfile.TemporaryDirectory() as tmp:
        kw = dict(overrides=over, rerun=False, progress=False, log=None, overwrite=True)
        run_many(["singapore"], ["wag"], [0], Path(tmp) / "warm", **kw)  # caches filled
        t0 = time.perf_counter()
        local = run_many(["singapore"], ["wag"], seeds, Path(tmp) / "local", **kw)
        t_local = time.perf_counter() - t0
        out = {"runs": n_runs, "local_s": t_local}
        for label in ("cold", "warm"):  # cold: new worker processes import wag and prepare
            t0 = time.perf_counter()
            done = run_many(
                ["singapore"], ["wag"], seeds, Path(tmp) / "ray", executor=RaySweep(), **kw
            )
            wall = time.perf_counter() - t0
            inside = sum(o.seconds for o in done)
            out[f"ray_{label}_s"] = wall
            out[f"overhead_per_task_{label}_ms"] = 1e3 * (wall * cpus - inside) / n_runs
        out["local_per_run_ms"] = 1e3 * sum(o.seconds for o in local) / n_runs

    @ray.remote(num_cpus=1)
    def empty() -> None:
        return None

    ray.get([empty.remote() for _ in range(20)])
    trips = []
    for _ in range(200):
        t0 = time.perf_counter()
        ray.get(empty.remote())
        trips.append(time.perf_counter() - t0)
    out["empty_task_round_trip_ms"] = 1e3 * statistics.median(trips)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiles", type=int, default=16_384, help="Chicago tiles to embed")
    ap.add_argument("--runs", type=int, default=40, help="tiny runs in the sweep")
    ap.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray instance")
    ap.add_argument("--out", type=Path, default=Path("runs") / "benchmarks" / "ray.json")
    args = ap.parse_args(argv)
    from wag.distributed import connect

    ray = connect(num_cpus=args.cpus)
    print(
        f"# bench_ray: ray {ray.__version__}, a local instance with {args.cpus} CPUs, "
        f"load average {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    rows = embedding(args.tiles, args.cpus)
    sw = sweep(args.runs, args.cpus)
    for r in rows:
        print(
            f"{r['path']:16s} {r['tiles_per_s']:8,.0f} tiles/s  {r['vs_local']:.2f} x local  "
            f"same file: {r['same_file']}"
        )
    print(
        f"sweep of {sw['runs']} tiny runs: local {sw['local_s']:.1f} s "
        f"({sw['local_per_run_ms']:.0f} ms a run), Ray {sw['ray_cold_s']:.1f} s cold / "
        f"{sw['ray_warm_s']:.1f} s warm; overhead per task {sw['overhead_per_task_cold_ms']:.0f} "
        f"ms cold / {sw['overhead_per_task_warm_ms']:.0f} ms warm; an empty task's round trip "
        f"{sw['empty_task_round_trip_ms']:.2f} ms (load average {os.getloadavg()[0]:.2f})"
    )
    write_json(args.out, {"embedding": rows, "sweep": sw, "cpus": args.cpus})
    print(f"wrote {args.out}")
    ray.shutdown()
    publish(rows, sw, args)
    return 0


def publish(rows: list[dict], sw: dict, args: argparse.Namespace) -> None:
    """The ``ray`` section of docs/benchmarks.md."""
    emb = [
        [
            r["path"],
            r["seconds"],
            f"{r['tiles_per_s']:,.0f}",
            f"{r['vs_local']:.2f} x",
            "yes" if r["same_file"] else "no",
        ]
        for r in rows
    ]
    sweep_rows = [
        ["local, one after another", sw["local_s"], f"{sw['local_per_run_ms']:.0f} ms a run"],
        [
            "Ray, cold workers",
            sw["ray_cold_s"],
            f"{sw['overhead_per_task_cold_ms']:.0f} ms overhead a task",
        ],
        [
            "Ray, warm workers",
            sw["ray_warm_s"],
            f"{sw['overhead_per_task_warm_ms']:.0f} ms overhead a task",
        ],
        ["an empty task's round trip", None, f"{sw['empty_task_round_trip_ms']:.2f} ms"],
    ]
    report.publish_tables(
        "ray",
        [
            report.table(
                ["embedding path", "time (s)", "tiles/s", "vs local", "same file"],
                emb,
                f"The first {rows[0]['tiles']:,} Chicago tiles rendered and embedded by "
                "`trinomial` into an empty cache folder (local: 2 torch threads; Ray actors: "
                "one thread each):",
            ),
            report.table(
                ["sweep", "wall (s)", "note"],
                sweep_rows,
                f"A sweep of {sw['runs']} tiny Singapore runs (3 steps, 1,000 particles):",
            ),
        ],
        state=f"A local Ray instance of {args.cpus} CPUs, started once; cold: new worker "
        "processes import wag; warm: workers reused. Embedding caches are cold.",
        repeats="One run of each; compare the rows side by side.",
        notes=["Ray's worker processes count as other jobs in the line above."],
        quick=args.tiles < 16_384 or args.runs < 40,
    )


if __name__ == "__main__":
    sys.exit(main())
