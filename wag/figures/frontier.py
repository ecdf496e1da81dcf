"""Fig. frontier: accuracy against storage (notebook 05; issue 16, part 3).

The paper's storage argument (Fig. storage: about 175 times fewer images than sampling every
5 m) trades accuracy for storage: one embedding per 60 m tile keeps the estimate inside its tile.
This figure measures that trade on the Chicago paths and asks whether the coarse-to-fine stage
escapes it. One point per database, its runs' median final error and median error after
convergence against the number of stored embeddings (and their bytes), the similarity time per
step on the second axis:

* ``wag``: the paper's non-overlapping 60 m tiles (65,536 embeddings);
* ``wag-overlap30``, ``wag-overlap15``: overlapping 60 m crops every 30 m and 15 m (4 and 16
  times the embeddings), the VIGOR-style density the paper argues against;
* ``wag-tiles30``: a finer non-overlapping grid of 30 m tiles (4 times);
* ``triplet-overlap30``, ``triplet-overlap15``: the overlapping databases embedded by the
  triplet network, whose similarity peaks at the agent (the strongest dense competitors);
* ``wag-fine``: the 60 m tiles plus the fine stage (:mod:`wag.filter.fine`), which stores
  nothing more but embeds 169 crops of the imagery around the estimate at each step.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

from wag.figures.style import new_grid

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
_MARKERS = {
    "triplet-overlap30": "<",
    "triplet-overlap15": ">",
    "wag": "o",
    "wag-tiles30": "s",
    "wag-overlap30": "^",
    "wag-overlap15": "v",
    "wag-fine": "*",
}
_COLOURS = {
    "triplet-overlap30": "tab:purple",
    "triplet-overlap15": "tab:pink",
    "wag": "tab:blue",
    "wag-tiles30": "tab:brown",
    "wag-overlap30": "tab:orange",
    "wag-overlap15": "tab:red",
    "wag-fine": "tab:green",
}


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
    from wag.experiments.loop import RunInputs, track_route
    from wag.filter.fine import FineGate
    from wag.filter.measurement import GaussianModel
    from wag.filter.tracker import FineStage
    from wag.geo import TileGrid
    from wag.nn.checkpoint import checkpoint_for
    from wag.nn.embed import embed_panoramas
    from wag.system.fine import CropLattice
    from wag.system.fits import fine_fit
    from wag.system.presets import FINE_DEFAULTS, SYSTEMS, make_config
    from wag.tiles.dense import dense_embeddings
    from wag.tiles.similarity import TileEmbeddings
    from wag.world import odometry
    from wag.world.world import world_for

    world = world_for("chicago", 0)
    xy = np.asarray(world.route(route).xy, dtype=np.float64)[:n_points]
    g = world.grid
    ij, _ = g.ij_of_xy(xy)
    (r0, c0), (r1, c1) = ij.min(0) - 3, ij.max(0) + 4
    x_min, _, _, y_max = g.bounds
    sub = TileGrid((x_min + c0 * g.tile_m, y_max - r1 * g.tile_m), g.tile_m, r1 - r0, c1 - c0)
    window = _Window(world, sub)
    coarse, _ = checkpoint_for("trinomial")
    fine_net, _ = checkpoint_for(FINE_DEFAULTS["checkpoint"])
    panos = np.stack([world.render_panorama(p, size=tuple(coarse.config.pano_hw)) for p in xy])
    q, qf = embed_panoramas(coarse, panos), embed_panoramas(fine_net, panos)
    fit = fine_fit(
        FINE_DEFAULTS["checkpoint"], FINE_DEFAULTS["half_m"], FINE_DEFAULTS["step_m"], compute=False
    )
    sigma = float(fit["sigma"]) if fit else float(fine_sigma or 0.04)
    lattice = CropLattice(world, fine_net, FINE_DEFAULTS["half_m"], FINE_DEFAULTS["step_m"])
    stage = FineStage(lattice, FineGate(FINE_DEFAULTS["threshold"], g.tile_m), sigma)
    exp = f"{route} window"
    rows = []
    for system in FRONTIER_SYSTEMS:
        db = SYSTEMS[system].get("database", {"stride_m": g.tile_m, "footprint_m": g.tile_m})
        grid, e = dense_embeddings(window, coarse, db["stride_m"], db["footprint_m"], progress=False)
        tiles = TileEmbeddings(e)
        fine = stage if "fine" in SYSTEMS[system] else None
        conf = make_config("chicago-c1", "wag", {"n_particles": int(n_particles)})
        tables = []
        for seed in seeds:
            inputs = RunInputs(grid, xy, tiles, q, GaussianModel(0.1), fine=fine, fine_queries=qf)
            odo = odometry(xy, 0.02, np.random.default_rng([int(seed), 1]))
            tables.append(
                track_route(
                    inputs, odo, {"kind": "exact", "xy": xy[0]}, conf, np.random.default_rng(seed)
                )
            )
        rows.append(
            frontier_row(exp, system, tables, [g.tile_m] * len(tables), len(e), tiles.nbytes)
        )
    return _ordered(pd.DataFrame(rows))


#: Horizontal nudges (factors on the log axis) that keep databases of one size apart.
_NUDGE = {
    "wag": 0.93,
    "wag-fine": 1.07,
    "wag-tiles30": 0.86,
    "wag-overlap30": 0.95,
    "triplet-overlap30": 1.08,
    "wag-overlap15": 0.95,
    "triplet-overlap15": 1.08,
}


def fig_frontier(rows: pd.DataFrame, title: str | None = None) -> Figure:
    """Top row, one panel per path: the median final error (filled) and the median error after
    convergence (open) of each database against its stored embeddings (log axes; a run that
    never localises puts its database's final error in kilometres; the labels under the axis
    give the megabytes). Bottom row: the similarity time per step of each database (filled),
    and for the fine stage also its own time (open star), medians over the runs' steps."""
    if rows is None or len(rows) == 0:
        raise ValueError("fig_frontier needs frontier_rows; got none (run the systems first)")
    experiments = list(dict.fromkeys(rows["experiment"]))
    fig, axes = new_grid(2, len(experiments), (4.4 * len(experiments), 7.2))
    axes = np.asarray(axes).reshape(2, len(experiments))
    handles = {}
    for k, exp in enumerate(experiments):
        ax, tx = axes[0, k], axes[1, k]
        g = rows[rows["experiment"] == exp]
        for _, r in g.iterrows():
            sysname = r["system"]
            m, c = _MARKERS.get(sysname, "o"), _COLOURS.get(sysname, "black")
            size = 13 if m == "*" else 8
            x = float(r["n_embeddings"]) * _NUDGE.get(sysname, 1.0)
            (h,) = ax.plot(x, r["final_error_m"], m, color=c, ms=size, label=r["database"])
            handles.setdefault(r["database"], h)
            ax.plot(x, r["post_convergence_error_m"], m, mfc="none", color=c, ms=size)
            tx.plot(x, r["similarity_ms"], m, color=c, ms=size)
            if r["fine_ms"] > 0:
                tx.plot(x, r["similarity_ms"] + r["fine_ms"], m, mfc="none", color=c, ms=size)
        sizes = sorted({int(n) for n in g["n_embeddings"]})
        mb = {int(n): float(b) / 1e6 for n, b in zip(g["n_embeddings"], g["bytes"], strict=True)}
        for a in (ax, tx):
            a.set_xscale("log")
            a.set_yscale("log")
            a.set_xticks(sizes, [f"{n:,}\n{mb[n]:.0f} MB" for n in sizes])
            a.xaxis.set_minor_locator(NullLocator())
            a.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            a.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            a.yaxis.set_minor_locator(NullLocator())
            a.set_xlim(sizes[0] / 1.6, sizes[-1] * 1.6)
        ax.set_title(exp, fontsize=10)
        tx.set_xlabel("stored embeddings (float32, D = 128)")
        if k == 0:
            ax.set_ylabel("error (m): final (filled),\nafter convergence (open)")
            tx.set_ylabel("ms per step: similarity (filled),\n+ fine stage (open star)")
    fig.legend(
        list(handles.values()),
        list(handles),
        loc="outside lower center",
        ncol=min(4, len(handles)),
        fontsize=8,
        frameon=False,
    )
    fig.suptitle(title or "Accuracy against storage on the Chicago paths (medians over runs)")
    return fig


def frontier_table(rows: pd.DataFrame) -> pd.DataFrame:
    """The rows as the README and the notebook show them."""
    cols = {
        "experiment": "path",
        "database": "database",
        "n_runs": "runs",
        "n_converged": "converged",
        "n_embeddings": "embeddings",
        "bytes": "bytes",
        "final_error_m": "final (m)",
        "post_convergence_error_m": "after convergence (m)",
        "similarity_ms": "similarity (ms)",
        "fine_ms": "fine stage (ms)",
    }
    t = rows[list(cols)].rename(columns=cols).copy()
    t["MB"] = (t.pop("bytes") / 1e6).round(1)
    return t


def frontier_claim(rows: pd.DataFrame) -> dict[str, Any]:
    """The claim to test, per path: does coarse-to-fine reach the densest database's accuracy
    (median error after convergence) at the coarse database's storage? Returns
    ``{path: {"fine_m", "densest_m", "densest", "coarse_m", "storage_ratio"}}``."""
    out: dict[str, Any] = {}
    for exp, g in rows.groupby("experiment", sort=False):
        by = g.set_index("system")
        if "wag-fine" not in by.index:
            continue
        dense = by.drop(index=[s for s in ("wag", "wag-fine") if s in by.index])
        if dense.empty:
            continue
        densest = dense["n_embeddings"].idxmax()
        out[exp] = {
            "fine_m": float(by.loc["wag-fine", "post_convergence_error_m"]),
            "densest_m": float(by.loc[densest, "post_convergence_error_m"]),
            "densest": str(densest),
            "coarse_m": float(by.loc["wag", "post_convergence_error_m"])
            if "wag" in by.index
            else np.nan,
            "storage_ratio": float(by.loc[densest, "bytes"] / by.loc["wag-fine", "bytes"]),
        }
    return out
