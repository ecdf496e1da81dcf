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


#: scale_frame's columns as the page shows them: the full pass, then the occupied tiles.
EXACT = {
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
}
OCCUPIED = {
    "n_tiles": "tiles",
    "dtype": "dtype",
    "step_ms_occupied_exact": "step, exact max(s)",
    "max_ms_ivf": "max(s) by IVF",
    "step_ms_occupied_ivf": "step, IVF max(s)",
    "index_mb": "index (MB)",
    "ivf_found_max": "IVF found the best tile",
}


def frame_table(frame, columns: dict[str, str], caption: str) -> report.Table | None:
    """The columns of ``frame`` that hold a value, as a table (None when none do)."""
    cols = [c for c in columns if c in frame.columns and frame[c].notna().any()]
    if len(cols) <= 2:
        return None
    rows = [[cell(c, row[c]) for c in cols] for row in frame.to_dict("records")]
    return report.table([columns[c] for c in cols], rows, caption)


def cell(col: str, v: object) -> object:
    """A value as the page shows it: whether IVF found the best tile as yes / no."""
    if col == "ivf_found_max" and v == v:  # not NaN
        return "yes" if v == 1 else "no"
    return v


def publish(frame, args: argparse.Namespace, skipped: list[int]) -> None:
    """The ``scale`` section of docs/benchmarks.md; quick when not every default size ran."""
    tables = [
        frame_table(
            frame,
            EXACT,
            "The similarity of one query against every tile, and one filter step (ms). filter: "
            "the similarity precomputed; step: with it. table: the measurement model over every "
            "tile, then gathered; particles: only at the particles' tiles (the same weights):",
        ),
        frame_table(
            frame,
            OCCUPIED,
            "The step that scores only the particles' tiles (ms), with max(s) from the full "
            "pass or from the inverted-file index (`wag.tiles.maxsearch`; needs FAISS):",
        ),
    ]
    notes = []
    notes += [f"{side} x {side} tiles skipped: not enough free memory." for side in skipped]
    report.publish_tables(
        "scale",
        [t for t in tables if t is not None],
        state=f"Warm: random unit embeddings (D = 128) of 60 m tiles in memory, "
        f"{args.particles:,} particles from a 2.97 km Gaussian.",
        repeats=f"Medians over {args.steps} filter steps per size; {args.threads} torch threads.",
        notes=notes,
        quick=sorted(args.sides) != sorted(SIDES) or bool(skipped),
    )


if __name__ == "__main__":
    sys.exit(main())
