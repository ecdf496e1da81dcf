"""The coarse-to-fine stage's cost per step (issue 16: at most 300 ms a step on 2 CPU cores,
rendering included), and where the time goes.

    .venv/bin/python benchmarks/bench_fine.py                 # C-1 of world 0, 40 steps
    .venv/bin/python benchmarks/bench_fine.py --steps 150 --half 60 --step 10

The case a user meets: the lattice (default +-90 m in 15 m steps, 13 x 13 crops) centred on
successive points of a Chicago route, 233 m apart, so every step renders a new window in a new
place (cold for the world's chunk cache: a route visits each chunk once or twice). Per step:

* ``render``: the window under all the crops, rendered on its own
  (:meth:`wag.world.World.render_aerial_alone`);
* ``render_chunks``: the same window assembled from chunk orthophotos
  (:meth:`wag.world.World.render_aerial`), what it would cost without the window renderer
  (measured on a fresh world, then its chunks are dropped again);
* ``crops``: the crops cut from the window; ``embed``: the fine network's aerial branch on them;
* ``similarity``: the crops' embeddings against the query, and the lattice built;
* ``particles``: the fine log-likelihood at 100,000 particles (bilinear, Gaussian);
* ``grid``: the grid filter's fine update at its 15 m cells (1024 x 1024);
* ``stage``: :meth:`wag.filter.tracker.FineStage.measure` as the filter calls it (render, crops,
  embed, similarity), the number the 300 ms goal is about.

Medians over the steps; one process, torch with 2 threads. Written to
``runs/benchmarks/fine.json`` (``--out``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import report
import torch

from wag.io import write_json

if TYPE_CHECKING:
    from wag.filter.grid import GridFilter
    from wag.filter.tracker import FineStage
    from wag.nn import SiameseNet
    from wag.system.fine import CropLattice
    from wag.world.world import World


PARTS = ("render", "render_chunks", "crops", "embed", "similarity", "particles", "grid")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40, help="route points timed (default 40)")
    ap.add_argument("--half", type=float, default=90.0, help="lattice half-width, m (90)")
    ap.add_argument("--step", type=float, default=15.0, help="lattice step, m (15)")
    ap.add_argument("--network", default="triplet", help="the fine network (triplet)")
    ap.add_argument("--route", default="C-1")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    ap.add_argument("--out", type=Path, default=Path("runs") / "benchmarks" / "fine.json")
    return ap


@dataclass
class FineBench:
    """What every step is timed with: the world, the fine network, the lattice, the route points
    and their query embeddings, the grid filter, the fine stage, a fresh world (for the chunk
    orthophotos) and the noise generator."""

    world: World
    model: SiameseNet
    lattice: CropLattice
    pts: np.ndarray
    queries: np.ndarray
    grid_filter: GridFilter
    stage: FineStage
    fresh: World
    rng: np.random.Generator


def make_bench(args: argparse.Namespace) -> FineBench:
    """World 0, its route's points after the first, their panoramas embedded, the lattice."""
    from wag.filter.fine import FineGate
    from wag.filter.grid import GridFilter
    from wag.filter.measurement import GaussianModel
    from wag.filter.tracker import FineStage
    from wag.nn.checkpoint import checkpoint_for
    from wag.nn.embed import embed_panoramas
    from wag.system.fine import CropLattice
    from wag.world.world import world_for

    world = world_for("chicago", 0)
    model, _ = checkpoint_for(args.network)
    route = world.route(args.route)
    pts = np.asarray(route.xy, dtype=np.float64)[1 : args.steps + 1]
    lattice = CropLattice(world, model, args.half, args.step)
    panos = np.stack([world.render_panorama(p, size=tuple(model.config.pano_hw)) for p in pts])
    queries = embed_panoramas(model, panos)
    rng = np.random.default_rng(0)
    print(
        f"# bench_fine: {args.route} of world 0, {len(pts)} steps, lattice {lattice.side} x "
        f"{lattice.side} crops {lattice.step_m:g} m apart (+-{lattice.half_m:g} m), window "
        f"{lattice.size_px} px, network {args.network}, torch {torch.__version__}, "
        f"{args.threads} threads, load average {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    grid_filter = GridFilter(world.grid, GaussianModel(0.1), cell_m=15.0)
    stage = FineStage(lattice, FineGate(0.5, world.grid.tile_m), 0.04)
    fresh = world_for("chicago", 0)  # its own chunk cache, dropped after each window
    return FineBench(world, model, lattice, pts, queries, grid_filter, stage, fresh, rng)


def time_step(b: FineBench, k: int, p: np.ndarray) -> dict[str, float]:
    """Seconds of each part at route point ``k`` (``p``), the estimate drawn near it."""
    from wag.filter.fine import FineMeasurement
    from wag.nn.embed import embed_aerial_images

    lattice, rng = b.lattice, b.rng
    centre = p + rng.normal(0.0, 10.0, 2)  # a converged estimate near the agent
    t0 = time.perf_counter()
    c, window = lattice.window(centre)
    t1 = time.perf_counter()
    crops = lattice.crops(window)
    t2 = time.perf_counter()
    emb = embed_aerial_images(b.model, crops)
    t3 = time.perf_counter()
    m = FineMeasurement(
        c + [-lattice.half_m, lattice.half_m],
        lattice.step_m,
        (emb @ b.queries[k]).reshape(lattice.side, lattice.side),
        0.04,
    )
    t4 = time.perf_counter()
    particles = (p + rng.normal(0.0, 20.0, (100_000, 2))).astype(np.float32)
    t5 = time.perf_counter()
    m.log_likelihood_xy(particles)
    t6 = time.perf_counter()
    b.grid_filter.init_gaussian(p, 30.0)
    t7 = time.perf_counter()
    b.grid_filter.update_fine(m)
    t8 = time.perf_counter()
    b.fresh.render_aerial(c, lattice.footprint_m, lattice.size_px)
    t9 = time.perf_counter()
    b.fresh.clear_cache()
    t10 = time.perf_counter()
    b.stage.measure(b.queries[k], centre)
    t11 = time.perf_counter()
    return {
        "render": t1 - t0,
        "crops": t2 - t1,
        "embed": t3 - t2,
        "similarity": t4 - t3,
        "particles": t6 - t5,
        "grid": t8 - t7,
        "render_chunks": t9 - t8,
        "stage": t11 - t10,
    }


def print_report(med: dict[str, float], times: dict[str, list[float]]) -> None:
    """Each part's median and 90 % quantile, then the stage's sum and the comparisons."""
    for k, v in med.items():
        q90 = float(np.quantile(times[k], 0.9))
        print(f"{k:>14}: median {1e3 * v:7.1f} ms   q90 {1e3 * q90:7.1f} ms")
    parts = med["render"] + med["crops"] + med["embed"] + med["similarity"]
    print(
        f"fine stage a step (render + crops + embed + similarity): {1e3 * parts:.0f} ms "
        f"(measured as one call: {1e3 * med['stage']:.0f} ms); the particle filter's fine "
        f"weights add {1e3 * med['particles']:.1f} ms, the grid filter's {1e3 * med['grid']:.1f} "
        f"ms; the window from chunk orthophotos would cost "
        f"{med['render_chunks'] / med['render']:.0f} x its render"
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    torch.set_num_threads(args.threads)
    b = make_bench(args)
    times: dict[str, list[float]] = {k: [] for k in PARTS}
    times["stage"] = []
    for k, p in enumerate(b.pts):
        for key, v in time_step(b, k, p).items():
            times[key].append(v)
    med = {k: float(np.median(v)) for k, v in times.items()}
    print_report(med, times)
    lattice = b.lattice
    write_json(
        args.out,
        {
            "steps": len(b.pts),
            "lattice": {"side": lattice.side, "step_m": lattice.step_m, "half_m": lattice.half_m},
            "network": args.network,
            "threads": args.threads,
            "median_s": med,
            "q90_s": {k: float(np.quantile(v, 0.9)) for k, v in times.items()},
        },
    )
    publish(med, times, b, args)
    return 0


def publish(med: dict[str, float], times: dict[str, list[float]], b: FineBench, args) -> None:
    """The ``fine`` section of docs/benchmarks.md."""
    rows = [[k, 1e3 * v, 1e3 * float(np.quantile(times[k], 0.9))] for k, v in med.items()]
    parts = sum(med[k] for k in ("render", "crops", "embed", "similarity"))
    rows.append(["render + crops + embed + similarity", 1e3 * parts, None])
    lat = b.lattice
    report.publish_tables(
        "fine",
        [
            report.table(
                ["part", "median (ms)", "90 % quantile (ms)"],
                rows,
                f"Per step on route {args.route} of Chicago world 0: a lattice of {lat.side} x "
                f"{lat.side} crops {lat.step_m:g} m apart, network `{args.network}`. `stage` "
                "is `FineStage.measure` as the filter calls it (goal: at most 300 ms); "
                "`render_chunks`: the window from chunk orthophotos instead:",
            )
        ],
        state="Cold for the world's chunk cache: every step renders a new window in a new "
        "place, as along a route.",
        repeats=f"Medians over {len(b.pts)} steps; {args.threads} torch threads.",
        quick=args.steps < 40,
        notes=[
            f"The window from chunk orthophotos costs "
            f"{med['render_chunks'] / med['render']:.0f} x the window renderer."
        ],
    )


if __name__ == "__main__":
    sys.exit(main())
