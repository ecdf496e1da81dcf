"""The experiment runs the run figures show: made where missing, then read back.

* :func:`ensure_runs` makes sure the runs exist (:func:`wag.experiments.runner.run_many`
  reuses finished ones) and returns their summaries; :func:`step_curves` stacks a per-step column
  over seeds.
* :func:`clouds` reads a run's first and last particle clouds (kept by the experiment stage).
* :func:`cached_map` reads a world's overview map from the experiments' map cache.

Quick mode's runs use the synthetic similarity of :mod:`wag.studies.synthetic`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

#: Experiments and systems of the Chicago notebook.
CHICAGO_EXPERIMENTS = ("chicago-c1", "chicago-c2", "chicago-c3")
#: The paper's systems, and dead reckoning alone (the floor every table carries).
SYSTEMS = ("wag", "baseline", "no-trinomial", "odometry")
#: Seeds run in full mode when ``runs_dir`` holds none for a configuration.
FULL_SEEDS = (0, 1, 2)
#: World seeds of the Chicago figures' full mode: the unseen-worlds protocol's five worlds (the
#: networks trained on seeds 1000 and above); the maps and clouds show world 0, the default.
FULL_WORLDS = (0, 1, 2, 3, 4)
#: Overrides of quick mode: a tiny filter over the first steps of each route.
QUICK_OVERRIDES: dict[str, Any] = {"n_particles": 2000, "max_steps": 20}


def _canon(conf: dict) -> str:
    return json.dumps(conf, sort_keys=True, default=str)


def matching_runs(summaries: pd.DataFrame, conf: dict) -> pd.DataFrame:
    """The rows of ``summaries`` (``load_summaries``) whose run used exactly the configuration
    ``conf``."""
    rows = summaries[
        (summaries["experiment"] == conf["experiment"])
        & (summaries["system"] == conf["system"]["name"])
    ]
    same = [_canon(json.loads(Path(p).read_text())["config"]) == _canon(conf) for p in rows["path"]]
    return rows.loc[np.asarray(same, dtype=bool)]


def _world_overrides(overrides: dict[str, Any] | None, world: int) -> dict[str, Any] | None:
    """``overrides`` in world seed ``world`` (world 0, the default, adds nothing)."""
    return overrides if world == 0 else {**(overrides or {}), "world": {"seed": world}}


def _wanted_seeds(
    found: pd.DataFrame,
    experiments: list[str],
    systems: list[str],
    overrides: dict[str, Any] | None,
    seeds: Iterable[int] | None,
    quick: bool,
) -> dict[tuple[str, str], list[int]]:
    """``{(experiment, system): seeds to run}``: ``seeds`` when given, quick mode's seed 0, else
    the seeds of the runs in ``found`` made with exactly that configuration (or
    :data:`FULL_SEEDS` when there is none)."""
    from wag.system.presets import make_config

    want: dict[tuple[str, str], list[int]] = {}
    for experiment in experiments:
        for system in systems:
            rows = matching_runs(found, make_config(experiment, system, overrides))
            want[(experiment, system)] = (
                list(seeds)
                if seeds is not None
                else ([0] if quick else sorted(rows["seed"]) or list(FULL_SEEDS))
            )
    return want


def ensure_runs(
    experiments: Iterable[str],
    systems: Iterable[str],
    runs_dir: str | Path,
    quick: bool,
    seeds: Iterable[int] | None = None,
    prepare: Callable | None = None,
    progress: bool = True,
    worlds: Iterable[int] = (0,),
    rerun: bool = True,
    quick_overrides: dict[str, Any] | None = None,
) -> pd.DataFrame:
    """Make the missing runs (:func:`wag.experiments.runner.run_many`, which reuses finished
    ones) and return one summary row per run (``wag.experiments.table.load_summaries``).

    Full mode keeps only runs whose configuration is the preset's own (no overrides) and uses
    every seed found under ``runs_dir``; where there is none it runs :data:`FULL_SEEDS`. Runs
    made without a Rerun recording are kept, except that the first seed of each configuration
    gets one (the notebooks show it). Quick mode runs seed 0 with :data:`QUICK_OVERRIDES` and
    the synthetic similarity (:func:`wag.studies.synthetic.synthetic_prepare`, unless
    ``prepare``).

    ``worlds``: the world seeds to run in (full mode; quick mode runs world 0 only); only the
    first world's first seed of each configuration gets a Rerun recording (none when ``rerun``
    is false). ``quick_overrides``: quick mode's settings in place of :data:`QUICK_OVERRIDES`
    (a study whose event comes later than its twentieth step).
    """
    from wag.experiments.runner import run_many
    from wag.experiments.table import load_summaries
    from wag.studies.synthetic import synthetic_fingerprint, synthetic_prepare

    experiments, systems = list(experiments), list(systems)
    overrides = (quick_overrides or QUICK_OVERRIDES) if quick else None
    if quick and prepare is None:
        prepare = synthetic_prepare
    # the synthetic inputs' own fingerprint, else the stage's: checkpoint sha256, world version
    fingerprint = synthetic_fingerprint if quick and prepare is synthetic_prepare else None
    found = load_summaries(runs_dir, experiments)
    outcomes = []
    for k, world in enumerate([0] if quick else [int(w) for w in worlds]):
        over = _world_overrides(overrides, world)
        want = _wanted_seeds(found, experiments, systems, over, seeds, quick)
        outcomes += run_many(
            experiments,
            systems,
            lambda c, want=want: want[(c["experiment"], c["system"]["name"])],
            runs_dir,
            over,
            # a Rerun recording for the first seed of the first world (the notebooks' viewer)
            rerun="first" if k == 0 and rerun else False,
            progress=progress,
            log=None,
            prepare=prepare,
            fingerprint=fingerprint,
        )
    found = load_summaries(runs_dir, experiments)
    made = {str(o.summary) for o in outcomes}
    return found[found["path"].isin(made)].reset_index(drop=True)


def study_runs(
    c: dict[str, Any],
    experiments: Iterable[str],
    systems: Iterable[str],
    rerun: bool = False,
    quick_overrides: dict[str, Any] | None = None,
) -> pd.DataFrame:
    """:func:`ensure_runs` with a study's settings ``c`` (``quick``, ``runs_dir``, ``seeds``,
    ``worlds``, ``progress``: the ``DEFAULT_CONF`` of :mod:`wag.studies.fov`,
    :mod:`~wag.studies.global_localisation`, :mod:`~wag.studies.kidnap`); full mode runs ``c``'s
    seeds in ``c``'s worlds, quick mode seed 0 of world 0."""
    quick = bool(c["quick"])
    return ensure_runs(
        experiments,
        systems,
        Path(c["runs_dir"]),
        quick,
        seeds=None if quick else c["seeds"],
        progress=c["progress"],
        worlds=c["worlds"],
        rerun=rerun,
        quick_overrides=quick_overrides,
    )


def step_table(summary_path: str | Path) -> pd.DataFrame:
    """The per-step table of a run, from its summary's path
    (:func:`wag.experiments.table.run_steps`)."""
    from wag.experiments.table import run_steps

    return run_steps(summary_path)


def step_curves(summaries: pd.DataFrame, experiment: str, column: str) -> dict[str, np.ndarray]:
    """``{system: (S, T) column per step}`` over the runs (worlds and seeds) of ``experiment``
    (cut to the shortest run), the systems in :data:`SYSTEMS` order, then the others."""
    out = {}
    rows = summaries[summaries["experiment"] == experiment]
    order_by = ["world_seed", "seed"] if "world_seed" in rows else ["seed"]
    for system, g in rows.groupby("system", sort=False):
        curves = [
            step_table(p)[column].to_numpy(dtype=np.float64)
            for p in g.sort_values(order_by)["path"]
        ]
        n = min(len(c) for c in curves)
        out[str(system)] = np.stack([c[:n] for c in curves])
    order = {s: k for k, s in enumerate(SYSTEMS)}
    return dict(sorted(out.items(), key=lambda kv: order.get(kv[0], 99)))


def clouds(
    runs_dir: str | Path, experiment: str, system: str, seed: int, max_points: int = 20_000
) -> dict[str, Any]:
    """A run's particle clouds and marks, from :func:`wag.experiments.results.load_run`.

    Returns ``{"initial_xy" (n, 2) (the first cloud's positions: a draw of the prior),
    "initial_mean_xy" (2,), "final_xy" (m, 2) (a weighted draw of at most ``max_points`` of the
    last cloud, so it shows the posterior), "final_estimate_xy" (2,), "truth_xy" (T, 2),
    "estimate_xy" (T, 2), "rrd" (path or None), "n_particles"}``.
    """
    from wag.experiments.results import load_run

    run = load_run(runs_dir, experiment, system, seed)
    c, steps = run.clouds, run.steps
    logw = np.asarray(c["last_log_weights"], dtype=np.float64)
    w = np.exp(logw - logw.max())
    idx = np.random.default_rng(int(seed)).choice(
        len(w), size=min(max_points, len(w)), p=w / w.sum()
    )
    init = run.summary.get("init", {})
    truth = steps[["truth_x", "truth_y"]].to_numpy()
    mean = np.asarray(init.get("mean_xy", init.get("xy", truth[0])), dtype=np.float64)
    est = steps[["estimate_x", "estimate_y"]].to_numpy()
    return {
        "initial_xy": np.asarray(c["first_xy"]),
        "initial_mean_xy": mean,
        "final_xy": np.asarray(c["last_xy"])[idx],
        "final_estimate_xy": est[-1],
        "truth_xy": truth,
        "estimate_xy": est,
        "rrd": run.rrd,
        "n_particles": int(run.summary["config"]["n_particles"]),
    }


def cached_map(preset: str, size_px: int, quick: bool, seed: int = 0) -> np.ndarray | None:
    """The overview map of a world from the experiments' map cache
    (:func:`wag.tiles.cache.map_image`, rendered once and kept as a PNG).

    Rendering the Chicago map means rendering every tile (minutes); in quick mode an uncached
    Chicago map is skipped (``None``: the figures draw on a blank background).
    """
    from wag.tiles.cache import map_image
    from wag.world.world import world_for

    world = world_for(preset, seed)
    return map_image(world, int(size_px), render=not (quick and world.grid.n_tiles > 4096))
