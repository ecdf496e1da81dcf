"""Accuracy against storage (notebook 05, Fig. frontier; issue 16, part 3): the runs of every
database of :data:`FRONTIER_SYSTEMS`, one point per database.

The paper's storage argument (Fig. storage: about 175 times fewer images than sampling every
5 m) trades accuracy for storage: one embedding per 60 m tile keeps the estimate inside its tile.
This study measures that trade on the Chicago paths and asks whether the coarse-to-fine stage
escapes it: per database, its runs' median final error and median error after convergence, the
number of stored embeddings (and their bytes), the similarity time per step.

* :func:`frontier_rows` reads the points from the runs under a runs folder (full mode);
* :func:`window_study` runs the frontier in miniature on a window of world 0 (quick mode);
* :func:`frontier_result` and :func:`run`: one or the other, with a note.

:mod:`wag.figures.frontier` draws the figure and makes the table.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wag.config import merge
from wag.studies import Noted

#: The frontier's systems, in plotting order, with their labels.
FRONTIER_SYSTEMS: dict[str, str] = {
    "wag": "60 m tiles (paper)",
    "wag-tiles30": "30 m tiles",
    "wag-overlap30": "60 m every 30 m",
    "wag-overlap15": "60 m every 15 m",
    "triplet-overlap30": "60 m every 30 m, triplet",
    "triplet-overlap15": "60 m every 15 m, triplet",
    "wag-fine": "60 m tiles + fine stage",
}
#: World seeds and filter seeds of Fig. frontier's full mode (the dense databases take minutes
#: to build per world: 1M crops for the 15 m one).
FRONTIER_WORLDS = (0, 1, 2)
FRONTIER_SEEDS = (0, 1, 2)


def frontier_rows(
    runs_dir: str | Path,
    experiments: Iterable[str] = ("chicago-c1", "chicago-c2", "chicago-c3"),
    worlds: Iterable[int] | None = None,
) -> pd.DataFrame:
    """One row per (experiment, system) of :data:`FRONTIER_SYSTEMS` found under ``runs_dir``:
    the runs, how many converged, the median final error, the median of each run's median
    error after convergence, the stored embeddings and bytes, and the median similarity and
    fine-stage seconds per step. ``worlds``: only the runs in these world seeds (default all)."""
    from wag.experiments.table import load_summaries, run_steps

    df = load_summaries(runs_dir, list(experiments))
    df = df[df["system"].isin(list(FRONTIER_SYSTEMS))]
    if worlds is not None:
        df = df[df["world_seed"].isin([int(w) for w in worlds])]
    rows = []
    for (exp, system), g in df.groupby(["experiment", "system"], sort=False):
        sizes = [
            json.loads(Path(p).read_text())["provenance"]["tile_embeddings"] for p in g["path"]
        ]
        rows.append(
            frontier_row(
                exp,
                system,
                [run_steps(p) for p in g["path"]],
                list(g["threshold_m"]),
                max(int(te["n_tiles"]) for te in sizes),
                max(int(te.get("bytes") or te["n_tiles"] * te["dim"] * 4) for te in sizes),
            )
        )
    return _ordered(pd.DataFrame(rows))


def frontier_row(
    experiment: str,
    system: str,
    tables: Sequence[pd.DataFrame],
    thresholds: Sequence[float],
    n_embeddings: int,
    nbytes: int,
) -> dict[str, Any]:
    """One point of the frontier from its runs' per-step tables and convergence thresholds
    (:func:`wag.experiments.table.run_precision` per run, then medians over the runs)."""
    from wag.experiments.table import run_precision

    runs = [run_precision(t, thr) for t, thr in zip(tables, thresholds, strict=True)]
    posts = np.array(
        [
            np.nan if r["post_convergence_error_m"] is None else r["post_convergence_error_m"]
            for r in runs
        ]
    )
    return {
        "experiment": experiment,
        "system": system,
        "database": FRONTIER_SYSTEMS.get(system, system),
        "n_runs": len(runs),
        "n_converged": int(np.isfinite(posts).sum()),
        "n_embeddings": int(n_embeddings),
        "bytes": int(nbytes),
        "final_error_m": float(np.median([r["final_error_m"] for r in runs])),
        "post_convergence_error_m": float(np.nanmedian(posts))
        if np.isfinite(posts).any()
        else np.nan,
        "similarity_ms": 1e3 * float(np.median([r["t_similarity_s"] for r in runs])),
        "fine_ms": 1e3 * float(np.median([np.nan_to_num(r["t_fine_s"]) for r in runs])),
    }


def _ordered(out: pd.DataFrame) -> pd.DataFrame:
    if out.empty:
        return out
    order = {s: i for i, s in enumerate(FRONTIER_SYSTEMS)}
    out["_o"] = out["system"].map(order)
    return out.sort_values(["experiment", "_o"]).drop(columns="_o").reset_index(drop=True)


class _Window:
    """A world seen through a window of its tile grid (quick mode's study): the world's
    rendering, a smaller ``grid`` on the same tile boundaries."""

    def __init__(self, world: Any, grid: Any) -> None:
        self._world, self.grid = world, grid

    def __getattr__(self, name: str) -> Any:
        return getattr(self._world, name)


def _window_around(world: Any, xy: np.ndarray, margin: int = 3) -> _Window:
    """``world`` through the window of its tile grid ``margin`` tiles around the points ``xy``."""
    from wag.geo import TileGrid

    g = world.grid
    ij, _ = g.ij_of_xy(xy)
    (r0, c0), (r1, c1) = ij.min(0) - margin, ij.max(0) + margin + 1
    x_min, _, _, y_max = g.bounds
    sub = TileGrid((x_min + c0 * g.tile_m, y_max - r1 * g.tile_m), g.tile_m, r1 - r0, c1 - c0)
    return _Window(world, sub)


def _window_fine_stage(world: Any, fine_net: Any, fine_sigma: float | None) -> Any:
    """The fine stage of :data:`wag.system.presets.FINE_DEFAULTS` on ``world``: its fitted sigma
    when cached, else ``fine_sigma`` (default 0.04)."""
    from wag.filter.fine import FineGate
    from wag.filter.tracker import FineStage
    from wag.system.fine import CropLattice
    from wag.system.fits import fine_fit
    from wag.system.presets import FINE_DEFAULTS

    fit = fine_fit(
        FINE_DEFAULTS["checkpoint"], FINE_DEFAULTS["half_m"], FINE_DEFAULTS["step_m"], compute=False
    )
    sigma = float(fit["sigma"]) if fit else float(fine_sigma or 0.04)
    lattice = CropLattice(world, fine_net, FINE_DEFAULTS["half_m"], FINE_DEFAULTS["step_m"])
    return FineStage(lattice, FineGate(FINE_DEFAULTS["threshold"], world.grid.tile_m), sigma)


def _window_tables(
    window: _Window,
    coarse: Any,
    system: str,
    route: dict[str, Any],
    n_particles: int,
    seeds: Sequence[int],
) -> tuple[list[pd.DataFrame], int, int]:
    """The per-step tables of ``system``'s database built on ``window``, one per filter seed,
    and the database's embeddings and bytes. ``route``: ``{"xy", "q", "qf", "stage"}`` (the
    points, their coarse and fine queries, the fine stage)."""
    from wag.experiments.loop import RunInputs, track_route
    from wag.filter.measurement import GaussianModel
    from wag.system.presets import SYSTEMS, make_config
    from wag.tiles.dense import dense_embeddings
    from wag.tiles.similarity import TileEmbeddings
    from wag.world import odometry

    tile_m = window.grid.tile_m
    xy = route["xy"]
    db = SYSTEMS[system].get("database", {"stride_m": tile_m, "footprint_m": tile_m})
    grid, e = dense_embeddings(window, coarse, db["stride_m"], db["footprint_m"], progress=False)
    tiles = TileEmbeddings(e)
    fine = route["stage"] if "fine" in SYSTEMS[system] else None
    conf = make_config("chicago-c1", "wag", {"n_particles": int(n_particles)})
    tables = []
    for seed in seeds:
        inputs = RunInputs(
            grid, xy, tiles, route["q"], GaussianModel(0.1), fine=fine, fine_queries=route["qf"]
        )
        odo = odometry(xy, 0.02, np.random.default_rng([int(seed), 1]))
        tables.append(
            track_route(
                inputs, odo, {"kind": "exact", "xy": xy[0]}, conf, np.random.default_rng(seed)
            )
        )
    return tables, len(e), tiles.nbytes


def window_study(
    n_points: int = 8,
    seeds: Sequence[int] = (0, 1),
    n_particles: int = 2_000,
    route: str = "C-1",
    fine_sigma: float | None = None,
) -> pd.DataFrame:
    """The frontier in miniature, with the shipped networks and nothing cached (quick mode, in
    seconds): the first ``n_points`` of ``route`` in world 0 (unseen by the networks), a window
    of its tile grid three tiles around them, every database of :data:`FRONTIER_SYSTEMS` built
    on the window, ``n_particles`` started at the truth, the filter seeds ``seeds``. The fine
    sigma is the fitted one when cached, else ``fine_sigma`` (default 0.04)."""
    from wag.nn.checkpoint import checkpoint_for
    from wag.nn.embed import embed_panoramas
    from wag.system.presets import FINE_DEFAULTS
    from wag.world.world import world_for

    world = world_for("chicago", 0)
    xy = np.asarray(world.route(route).xy, dtype=np.float64)[:n_points]
    window = _window_around(world, xy)
    coarse, _ = checkpoint_for("trinomial")
    fine_net, _ = checkpoint_for(FINE_DEFAULTS["checkpoint"])
    panos = np.stack([world.render_panorama(p, size=tuple(coarse.config.pano_hw)) for p in xy])
    q, qf = embed_panoramas(coarse, panos), embed_panoramas(fine_net, panos)
    stage = _window_fine_stage(world, fine_net, fine_sigma)
    points = {"xy": xy, "q": q, "qf": qf, "stage": stage}
    exp, tile_m = f"{route} window", world.grid.tile_m
    rows = []
    for system in FRONTIER_SYSTEMS:
        tables, n, nbytes = _window_tables(window, coarse, system, points, n_particles, seeds)
        rows.append(frontier_row(exp, system, tables, [tile_m] * len(tables), n, nbytes))
    return _ordered(pd.DataFrame(rows))


def frontier_result(quick: bool, runs_dir: Path, progress: bool = True) -> tuple[Any, str]:
    """Fig. frontier's rows (:func:`frontier_rows`) and a note saying where they come from.
    Quick mode: :func:`window_study` (a window of world 0, seconds). Full mode: the runs of every
    frontier system on C-1..C-3 in :data:`FRONTIER_WORLDS`, made where missing
    (:data:`FRONTIER_SEEDS`)."""
    from wag.studies.runs import CHICAGO_EXPERIMENTS, ensure_runs

    if quick:
        return window_study(), (
            "Quick mode: the first 8 points of C-1 on a window of world 0 (a few hundred tiles), "
            "2,000 particles from the truth, 2 seeds; full mode runs the three paths."
        )
    ensure_runs(
        CHICAGO_EXPERIMENTS,
        list(FRONTIER_SYSTEMS),
        runs_dir,
        False,
        seeds=FRONTIER_SEEDS,
        progress=progress,
        worlds=FRONTIER_WORLDS,
    )
    rows = frontier_rows(runs_dir, CHICAGO_EXPERIMENTS, worlds=FRONTIER_WORLDS)
    worlds = ", ".join(map(str, FRONTIER_WORLDS))
    return rows, (
        f"Full mode: C-1..C-3 in unseen world(s) {worlds}, filter seeds "
        f"{', '.join(map(str, FRONTIER_SEEDS))}, 100,000 particles from the paper's prior; "
        "medians over runs; similarity and fine-stage times are medians per step on 2 cores."
    )


#: :func:`run`'s settings: quick mode, the runs folder, progress bars.
DEFAULT_CONF: dict[str, Any] = {"quick": False, "runs_dir": "runs", "progress": True}


def run(conf: Mapping[str, Any] | None = None) -> Noted:
    """:func:`frontier_result` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.frontier.run")
    return Noted(*frontier_result(c["quick"], Path(c["runs_dir"]), c["progress"]))
