"""How long the common commands take: a table measured by hand, and the demo timed here.

    .venv/bin/python benchmarks/bench_commands.py             # times `wag demo` (2-3 min)
    .venv/bin/python benchmarks/bench_commands.py --no-demo   # the hand-measured table only

Most commands take minutes to an hour, so their times were measured by hand and are kept in
:data:`BY_HAND`, with the machine they ran on. This script times ``wag demo`` itself, into a
temporary runs folder with the data root's caches as they are: a first call to fill the caches
(not reported), then one with the runs deleted and the caches kept, then the same again with
its runs reused (median of ``--repeats``).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import report

#: where :data:`BY_HAND` was measured.
HAND_MACHINE = "the development machine: AMD EPYC (AVX2, no AVX-512), 2 cores, 24 GiB"
#: (command, time, state); "quiet": nothing else ran, "shared": other jobs used the cores.
BY_HAND: tuple[tuple[str, str, str], ...] = (
    ("`make install` (fresh venv)", "about 2.5 min", "first install"),
    ("`make test` (763 tests, 8 skipped as root)", "9.1 min", "fresh clone, quiet"),
    ("`make test`", "14 min", "a figures job sharing the cores"),
    ("`make test-avx2`", "9.4 min", "fresh clone, quiet"),
    ("`make test-v2` (236 + 13 tests)", "2 min", "quiet"),
    ("`make docs` (notebooks in quick mode)", "2.5 min", "quiet; 17-41 s, notebooks cached"),
    ("`bash .ci/run`", "25.5 min", "fresh clone, quiet, `make docs` included"),
    ("`make demo`", "2.8 min, install included", "fresh clone and data root, quiet"),
    ("`make demo`", "8.4 min", "fresh clone and data root, shared"),
    ("`make demo` again", "about 4 s", "runs and caches reused"),
    ("`make demo`, runs deleted", "about 30 s", "caches kept"),
    (
        "`wag run chicago --system wag baseline no-trinomial --world-seeds 0-4 --seeds 0-2`",
        "2.8 min (135 runs)",
        "cached embeddings; a new world adds minutes",
    ),
    (
        "`wag run global --system wag baseline wag-grid baseline-grid --world-seeds 0-4 "
        "--seeds 0-1`",
        "6.5 min (120 runs)",
        "cached embeddings; a grid run about 4 s",
    ),
    ("`wag diagnose --world-seeds 0-4`", "22 min", "first time; seconds from the caches"),
    ("`wag sensitivity` (240 runs)", "7 min", "cached embeddings"),
    ("`wag offsets`", "about 30 s", "world 1900's chunks built once"),
    (
        "`wag run singapore --system wag-fine wag baseline no-trinomial odometry --seeds 0-9`",
        "4 min (50 runs)",
        "fresh data root; includes the fine sigma fit",
    ),
    (
        "`wag run chicago --system wag-fine --world-seeds 0-4 --seeds 0-2`",
        "6.8 min (45 runs)",
        "first run fits the fine sigma",
    ),
    (
        "`wag run chicago --system wag-overlap30 wag-tiles30 wag-overlap15 --seeds 0`",
        "about 15 min",
        "first time in a world; then 2 to 7 s a run",
    ),
    (
        "`wag run chicago-c1 -s wag wag-ivf --world-seeds 0-4 --seeds 0-9`",
        "about 4 min (100 runs)",
        "cached embeddings",
    ),
    ("`wag figures --only chicago --no-train --publish docs`", "about 25 min", "nothing cached"),
    ("`make checkpoints`", "about 70 min", "shared, `--set threads=1`"),
    (
        "`make checkpoints STYLES=manhattan,seattle,sanfrancisco,chicago NAME=multi`",
        "about 45 min",
        "shared",
    ),
    (
        "`make checkpoints STYLES=manhattan,seattle SEEDS=1000-1007 NAME=cross`",
        "about 11 min",
        "pairs cached by the four-style run",
    ),
    ("`make fine-checkpoint` (`multi-triplet`)", "18 min training", "after 20 min of pairs"),
    ("`make table-styles`", "about 4 min", "first time; about 1 min cached"),
    ("`make galleries` (five galleries)", "about 3 min", "the Chicago overview is most of it"),
    ("`wag snapshot`", "3 to 10 s a picture", "software Vulkan"),
)
#: what the cells leave out, as short notes under the table.
HAND_NOTES = (
    "The `wag run` lines were timed with `--no-rerun`.",
    "`make demo` from a fresh data root spends most of its time rendering and embedding "
    "Chicago's 65,536 tiles for both networks; its peak memory is 1.7 GB.",
    "The first `wag run` in an unseen world renders and embeds its tile database once for "
    "both networks: a few minutes per world. Later runs reuse it.",
    "`wag-fine` runs take 6 to 65 s each: the fine stage renders and embeds 169 crops a step. "
    "The fine sigma fit (10 to 41 s) runs once, then is cached.",
    "The dense databases of `wag-overlap30`, `wag-tiles30` and `wag-overlap15` take 3 to 5 "
    "minutes each (resumable by blocks); the 15 m one holds 0.5 GB of embeddings.",
    "`make checkpoints`: pair rendering 19 min; baseline 13, trinomial 8, triplet 7, InfoNCE "
    "12 min. Two torch threads on shared cores made one epoch take 7 minutes instead of under "
    "one, hence `--set threads=1`.",
    "`make fine-checkpoint` trains 6 epochs of 32,768 pairs on one thread; its 20 minutes of "
    "pair rendering (68 worlds of four styles) are shared with the `NAME=multi` checkpoints.",
)


#: the same runs on two CPU paths (by hand): (comparison, tile embeddings that differ,
#: convergence step, final error's largest difference, average error's largest difference).
CPU_PATHS: tuple[tuple[str, ...], ...] = (
    (
        "the old generator (numpy's AVX2 kernels) against the portable one",
        "710 of 65,536, by at most 1.7e-4",
        "the same for all 10 seeds (7 or 8)",
        "0.16 m (median 10.85 against 10.90 m)",
        "0.28 m (median 37.01 against 36.86 m)",
    ),
    (
        "the portable world: this CPU's own path against x86-64-v2 vector units",
        "–",
        "the same for all 10 seeds",
        "0.12 m (median 10.90 against 10.87 m)",
        "0.02 m",
    ),
)
CPU_PATHS_NOTES = (
    "Each row ran `wag run chicago-c1 --system wag --seeds 0-9 --no-rerun` both ways, each "
    "with its own data root, on an AMD EPYC with AVX2 and no AVX-512 (the CI machine, "
    "December 2026).",
    "The old generator: the world this CPU rendered before `wag.world.pmath`, one grey level "
    "off the AVX-512 bytes on one digest value. The portable one: what every CPU renders now.",
    "x86-64-v2: numpy, torch, MKL, OpenBLAS and oneDNN limited to x86-64-v2 (no AVX, no FMA); "
    "the tile database built once, natively.",
    "So a run's numbers depend on the CPU at the level of centimetres to a few decimetres (a "
    "resampling draw on the other side of a float32 rounding), and its convergence not at all.",
)


def cpu_paths_section() -> report.Section:
    """The hand-measured comparison of CPU paths, as its own section."""
    return report.Section(
        key="cpupaths",
        command="wag run chicago-c1 --system wag --seeds 0-9 --no-rerun",
        tables=[
            report.table(
                [
                    "comparison",
                    "tile embeddings that differ",
                    "convergence step",
                    "final error, largest difference",
                    "average error, largest difference",
                ],
                CPU_PATHS,
                "Measured by hand: the same ten runs on two paths.",
            )
        ],
        notes=list(CPU_PATHS_NOTES),
        timed=False,
    )


def wag_demo(runs_dir: Path) -> float:
    """Wall seconds of one ``wag demo`` into ``runs_dir`` (output hidden; fails loudly)."""
    wag = Path(sys.executable).with_name("wag")
    cmd = [str(wag) if wag.exists() else sys.executable, *([] if wag.exists() else ["-m", "wag"])]
    t0 = time.perf_counter()
    subprocess.run(
        [*cmd, "demo", "--runs-dir", str(runs_dir), "--quiet"], check=True, capture_output=True
    )
    return time.perf_counter() - t0


def demo_rows(repeats: int) -> list[list[object]]:
    """The demo with the runs deleted and the caches kept, then again with its runs reused."""
    root = Path(tempfile.mkdtemp(prefix="wag-bench-demo-"))
    try:
        wag_demo(root / "prime")  # fills the data root's caches if they are empty
        fresh = wag_demo(root / "runs")
        again = statistics.median(wag_demo(root / "runs") for _ in range(repeats))
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return [
        ["`wag demo`, runs deleted", f"{fresh:.0f} s", "caches kept, warm"],
        ["`wag demo` again", f"{again:.1f} s", f"runs reused, median of {repeats}"],
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-demo", action="store_true", help="do not time `wag demo`")
    ap.add_argument("--repeats", type=int, default=3, help="timed calls of the warm demo")
    args = ap.parse_args(argv)
    tables = []
    if not args.no_demo:
        rows = demo_rows(args.repeats)
        for r in rows:
            print(" | ".join(r))
        tables.append(report.table(["command", "time", "state"], rows, "Timed by this build:"))
    hand = report.table(
        ["command", "time", "state"], BY_HAND, f"Measured by hand on {HAND_MACHINE}:"
    )
    report.publish_tables(
        "commands",
        [*tables, hand],
        state="Warm means the data root's caches (tile databases, panoramas) are filled.",
        notes=list(HAND_NOTES),
        timed=not args.no_demo,
    )
    report.publish(cpu_paths_section())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
