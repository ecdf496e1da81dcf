"""Run every benchmark of the project, one after the other, each in its own process.

Usage::

    .venv/bin/python benchmarks/run_all.py            # everything (about 15-25 minutes on 2 cores)
    .venv/bin/python benchmarks/run_all.py filter nn  # a selection

Each script prints its own table of medians and side-by-side ratios; nothing is asserted.
Running them in separate processes keeps one benchmark's threads and caches from skewing
another's numbers.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: name -> arguments; the order runs cheap, cache-filling benchmarks first.
BENCHMARKS: dict[str, list[str]] = {
    "world": ["bench_world.py"],
    "filter": ["bench_filter.py"],
    "nn": ["bench_nn.py", "--full"],
    "rerun": ["bench_rerun.py"],
    "experiments": ["bench_experiments.py", "--only", "speed"],
    "localize": ["bench_localize.py"],
    "grid": ["bench_grid.py"],
    "scale": ["bench_scale.py"],
    "fine": ["bench_fine.py"],
    "ray": ["bench_ray.py"],
}


def main(argv: list[str]) -> int:
    names = argv or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        print(f"unknown benchmark(s) {unknown}; valid: {list(BENCHMARKS)}", file=sys.stderr)
        return 2
    failed = []
    for name in names:
        script, *args = BENCHMARKS[name]
        print(f"\n===== {name}: {script} {' '.join(args)} =====", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, str(HERE / script), *args])
        print(f"===== {name}: exit {rc} after {time.perf_counter() - t0:.0f} s =====", flush=True)
        if rc:
            failed.append(name)
    if failed:
        print(f"failed: {failed}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
