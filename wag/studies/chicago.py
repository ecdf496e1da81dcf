"""The runs behind the Chicago figures (notebook 03), and the particle filter beside the exact
grid filter on the same inputs.

* :func:`chicago_views` gathers what Figs. path, bam, err_conv, mse_conv, exp_pf, vig_conv and
  err_paths show from the runs: the overview map, a zoomed aerial view around the last true
  position, the clouds of one seed and the per-step curves (:class:`ChicagoViews`);
* :func:`filter_comparison` runs both filters on one set of inputs (Fig. pf_grid);
* :func:`run` does all of it, making the missing runs first (:func:`wag.studies.runs.ensure_runs`).

:mod:`wag.figures.cities` and :mod:`wag.figures.filters` draw the results.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wag.config import merge
from wag.studies.runs import (
    CHICAGO_EXPERIMENTS,
    FULL_WORLDS,
    QUICK_OVERRIDES,
    SYSTEMS,
    cached_map,
    clouds,
    ensure_runs,
    step_curves,
)

#: Size of the overview maps (px, longest side).
MAP_PX = 2048
#: Half the side of the zoomed aerial view around the last true position (m).
ZOOM_HALF_M = 150.0


@dataclass(frozen=True)
class ChicagoViews:
    """What the Chicago figures show of the runs: one seed of the default world (seed 0) on its
    map, and the per-step curves over every run."""

    #: the filter seed the maps show
    seed: int
    #: the overview map (north up; ``None`` in quick mode when not cached) and its bounds
    #: ``(x_min, y_min, x_max, y_max)``, east/north metres
    image: np.ndarray | None
    bounds: tuple[float, float, float, float]
    #: the tile side (m): the convergence threshold
    tile_m: float
    #: the aerial view around the last true position, and its bounds (metres)
    zoom_image: np.ndarray
    zoom_bounds: tuple[float, float, float, float]
    zoom_half_m: float
    #: ``{"wag": clouds, "baseline": clouds}`` of C-1 (:func:`wag.studies.runs.clouds`)
    clouds: dict[str, dict[str, Any]]
    #: ``{experiment: {system: (S, T) error per step}}`` of every Chicago path
    error_curves: dict[str, dict[str, np.ndarray]]
    #: ``{system: (S, T) RMS particle distance to the truth}`` of C-1
    rms_curves: dict[str, np.ndarray]


def chicago_views(
    summaries: pd.DataFrame, runs_dir: Path, quick: bool, seed: int | None = None
) -> ChicagoViews:
    """The views of the runs in ``summaries``: the maps show one seed (``seed``, default the
    lowest) of the default world (seed 0); the per-step curves hold every run of each path
    (every world and seed in ``summaries``)."""
    from wag.world.world import world_for

    world = world_for("chicago", 0)
    c1 = summaries[summaries["experiment"] == "chicago-c1"]
    if "world_seed" in c1:
        c1 = c1[c1["world_seed"] == 0]
    seed = int(c1["seed"].min()) if seed is None else int(seed)
    image = cached_map("chicago", MAP_PX, quick)
    shown = {s: clouds(runs_dir, "chicago-c1", s, seed) for s in ("wag", "baseline")}
    half = ZOOM_HALF_M
    zx, zy = shown["wag"]["truth_xy"][-1]
    return ChicagoViews(
        seed=seed,
        image=image,
        bounds=world.grid.bounds,
        tile_m=world.grid.tile_m,
        zoom_image=world.render_aerial(shown["wag"]["truth_xy"][-1], 2 * half, 320),
        zoom_bounds=(zx - half, zy - half, zx + half, zy + half),
        zoom_half_m=half,
        clouds=shown,
        error_curves={e: step_curves(summaries, e, "error_m") for e in CHICAGO_EXPERIMENTS},
        rms_curves=step_curves(summaries, "chicago-c1", "rms_to_truth_m"),
    )


def filter_comparison(
    quick: bool, seed: int = 0, experiment: str = "chicago-c1", n_shown: int = 3
) -> dict[str, Any]:
    """The particle filter and the exact grid filter on the same inputs: the same network and
    measurement model (quick mode: the synthetic similarity), the same noisy odometry and prior.

    Returns ``{"steps": {"particles": frame, "grid": frame}`` (the per-step tables), ``"clouds"``
    (each filter's clouds at the shown steps, :class:`wag.experiments.loop.CloudKeeper`; a grid
    cloud carries its ``"posterior"`` image), ``"shown"`` (``n_shown`` steps: first, middle,
    last), ``"truth_xy"`` ``(T, 2)``, ``"odometry_xy"`` ``(T - 1, 2)``, ``"bounds"`` (the
    grid's, metres), and the ``"inputs"``, ``"confs"``, ``"seed"`` and ``"experiment"``}``.
    """
    from wag.experiments.loop import CloudKeeper, track_route
    from wag.experiments.runner import initial_distribution
    from wag.system.presets import make_config
    from wag.system.seeding import filter_rng, scenario_rng
    from wag.world import odometry

    systems = {"particles": "wag", "grid": "wag-grid"}
    confs = {
        k: make_config(experiment, s, QUICK_OVERRIDES if quick else None)
        for k, s in systems.items()
    }
    inputs = _comparison_inputs(confs["particles"], quick)
    truth = inputs.truth_xy
    noise = confs["particles"]["odometry_noise_frac"]
    odo = odometry(truth, noise, scenario_rng(experiment, seed, "odometry"))
    shown = tuple(int(t) for t in np.linspace(0, len(truth) - 1, n_shown).round())
    steps, kept = {}, {}
    for name, conf in confs.items():
        keeper = CloudKeeper(shown, 20_000, np.random.default_rng(seed))
        init = initial_distribution(conf, truth[0], seed)
        rng = filter_rng(experiment, systems[name], seed)
        steps[name] = track_route(inputs, odo, init, conf, rng, [keeper])
        kept[name] = keeper.clouds
    return {
        "steps": steps,
        "clouds": kept,
        "shown": shown,
        "truth_xy": truth,
        "odometry_xy": odo,
        "bounds": inputs.grid.bounds,
        "inputs": inputs,
        "confs": confs,
        "seed": seed,
        "experiment": experiment,
    }


def _comparison_inputs(conf: dict[str, Any], quick: bool) -> Any:
    """The inputs both filters share, cut to the configuration's steps: the synthetic similarity
    in quick mode, else the experiment stage's (:func:`wag.experiments.inputs.prepare_inputs`)."""
    if quick:
        from wag.studies.synthetic import synthetic_prepare

        inputs = synthetic_prepare(conf)
    else:
        from wag.experiments.inputs import prepare_inputs

        inputs = prepare_inputs(conf, progress=False)
    return inputs.truncated(conf["max_steps"])


@dataclass(frozen=True)
class ChicagoResults:
    """:func:`run`'s results: the runs' summaries, their views and the filter comparison."""

    #: one row per run (:func:`wag.studies.runs.ensure_runs`)
    summaries: pd.DataFrame
    views: ChicagoViews
    #: :func:`filter_comparison`, or ``None`` when not asked for
    comparison: dict[str, Any] | None


#: :func:`run`'s settings: quick mode, the runs folder, the filter seeds (``None``: those found,
#: else :data:`wag.studies.runs.FULL_SEEDS`), the world seeds (full mode), progress bars, the
#: seed the maps show (``None``: the lowest), and whether to compare the two filters.
DEFAULT_CONF: dict[str, Any] = {
    "quick": False,
    "runs_dir": "runs",
    "seeds": None,
    "worlds": FULL_WORLDS,
    "progress": True,
    "seed": None,
    "comparison": True,
}


def run(conf: Mapping[str, Any] | None = None) -> ChicagoResults:
    """The Chicago study (``conf`` merged over :data:`DEFAULT_CONF`): the runs of every path and
    system of :data:`wag.studies.runs.SYSTEMS` (made where missing), their views and the
    comparison of the two filters."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.chicago.run")
    runs_dir = Path(c["runs_dir"])
    summaries = ensure_runs(
        CHICAGO_EXPERIMENTS,
        SYSTEMS,
        runs_dir,
        c["quick"],
        seeds=c["seeds"],
        progress=c["progress"],
        worlds=c["worlds"],
    )
    views = chicago_views(summaries, runs_dir, c["quick"], c["seed"])
    comparison = filter_comparison(c["quick"]) if c["comparison"] else None
    return ChicagoResults(summaries, views, comparison)
