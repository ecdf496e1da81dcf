"""Metro and country scale (issue 17, part 4): the similarity and the filter step as the map
grows from Chicago's 65,536 tiles to a metropolitan area's 1M and a small country's 16.8M.

    .venv/bin/python benchmarks/bench_scale.py            # 65k, 1M, 16.8M tiles (about 4 min,
                                                          # 15 GB of memory at the largest)
    .venv/bin/python benchmarks/bench_scale.py --sides 256 1024   # the two smaller maps

Random unit embeddings (D = 128), 60 m tiles, 100,000 particles from a 2.97 km Gaussian: see
:mod:`wag.studies.scale`. Medians of warm runs (the database in memory, caches as a filter loop
leaves them); printed, and written to ``runs/benchmarks/scale.json`` (``--out``) for notebook 05's
``fig_scale``. On 2 shared cores compare the rows side by side, not with another run.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import report
import torch

from wag.io import write_json
from wag.studies.scale import SIDES, measure_scale, scale_frame


def fits(side: int) -> bool:
    """Whether a map of ``side`` x ``side`` tiles fits in the memory available now: its float32
    embeddings, the int8 copy and its packed form (1.8 x the float32 bytes, measured: 15.1 GB
    at 4096), and 1 GB to spare. Says so when it does not."""
    need = 1.8 * side * side * 128 * 4 + 1e9
    try:
        with open("/proc/meminfo") as f:
            info = {k: int(v.split()[0]) * 1024 for k, v in (ln.split(":") for ln in f)}
        avail = info["MemAvailable"]
    except (OSError, KeyError, ValueError):
        return True  # not Linux: try it
    if need <= avail:
        return True
    print(
        f"skipping {side} x {side} tiles: needs about {need / 1e9:.1f} GB, "
        f"{avail / 1e9:.1f} GB free"
    )
    return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", type=int, nargs="+", default=list(SIDES), help="tiles per side")
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument("--steps", type=int, default=15, help="filter steps timed per size")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    ap.add_argument("--out", type=Path, default=Path("runs") / "benchmarks" / "scale.json")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(
        f"# bench_scale: sides {args.sides}, {args.particles} particles, torch {torch.__version__}"
        f", {args.threads} torch threads, load average {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    sides = [side for side in args.sides if fits(side)]
    rows = measure_scale(sides, n_particles=args.particles, steps=args.steps, progress=print)
    frame = scale_frame(rows)
    print(frame.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(
        "(ms: medians; filter_ms_*: one step with the similarity precomputed; step_ms_* adds "
        f"the similarity; load average at the end {os.getloadavg()[0]:.2f})"
    )
    write_json(args.out, {"rows": rows, "particles": args.particles, "threads": args.threads})
    print(f"wrote {args.out}")
    publish(frame, args, skipped=[s for s in args.sides if s not in sides])
    return 0


#: scale_frame's columns as the page shows them.
COLUMNS = {
    "n_tiles": "tiles",
    "area_km2": "area (km²)",
    "dtype": "dtype",
    "kernel": "kernel",
    "embeddings_mb": "embeddings (MB)",
    "similarity_ms": "similarity",
    "filter_ms_table": "filter, table",
    "filter_ms_particles": "filter, particles",
    "step_ms_table": "step, table",
    "step_ms_particles": "step, particles",
    "step_ms_occupied_exact": "step, occupied exact",
    "max_ms_ivf": "max(s), IVF",
    "step_ms_occupied_ivf": "step, occupied IVF",
    "index_mb": "index (MB)",
    "ivf_found_max": "IVF found the max",
}


def publish(frame, args: argparse.Namespace, skipped: list[int]) -> None:
    """The ``scale`` section of docs/benchmarks.md; quick when not every default size ran."""
    cols = [c for c in COLUMNS if c in frame.columns and frame[c].notna().any()]
    rows = [[row[c] for c in cols] for row in frame.to_dict("records")]
    notes = [
        "Times in ms. filter: one step with the similarity precomputed; step: with the "
        "similarity. table / particles: how the measurement is looked up (see "
        "`wag.studies.scale`); occupied: max(s) over the occupied tiles, exactly or by IVF."
    ]
    notes += [f"{side} x {side} tiles skipped: not enough free memory." for side in skipped]
    report.publish(
        report.Section(
            key="scale",
            command=report.command_line(),
            tables=[report.table([COLUMNS[c] for c in cols], rows)],
            state=f"Warm: random unit embeddings (D = 128) of 60 m tiles in memory, "
            f"{args.particles:,} particles from a 2.97 km Gaussian.",
            repeats=f"Medians over {args.steps} filter steps per size; {args.threads} torch "
            "threads.",
            notes=notes,
            quick=sorted(args.sides) != sorted(SIDES) or bool(skipped),
        )
    )


if __name__ == "__main__":
    sys.exit(main())
