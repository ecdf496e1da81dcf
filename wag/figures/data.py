"""What the run figures need, read from (or made by) the experiment stage: the I/O edge of the
figures.

* :func:`ensure_runs` makes sure the runs exist (:func:`wag.experiments.runner.run_many`
  reuses finished ones) and returns their summaries; :func:`step_curves` stacks a per-step column
  over seeds.
* :func:`clouds` reads a run's first and last particle clouds (kept by the experiment stage).
* :func:`synthetic_prepare` is quick mode's stand-in for the network: random unit tile
  embeddings and queries near the true tile's embedding, on the real grid and route, so the
  tests exercise the whole filter and experiment stage in seconds.
* :func:`cached_map` reads a world's overview map from the experiments' map cache.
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
#: Embedding size, query noise and correlation length (tiles) of the synthetic similarity.
SYNTH_DIM, SYNTH_NOISE, SYNTH_CELL_TILES = 32, 0.1, 8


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


def ensure_runs(
    experiments: Iterable[str],
    systems: Iterable[str],
    runs_dir: str | Path,
    quick: bool,
    seeds: Iterable[int] | None = None,
    prepare: Callable | None = None,
    progress: bool = True,
    worlds: Iterable[int] = (0,),
) -> pd.DataFrame:
    """Make the missing runs (:func:`wag.experiments.runner.run_many`, which reuses finished
    ones) and return one summary row per run (``wag.experiments.table.load_summaries``).

    Full mode keeps only runs whose configuration is the preset's own (no overrides) and uses
    every seed found under ``runs_dir``; where there is none it runs :data:`FULL_SEEDS`. Runs
    made without a Rerun recording are kept, except that the first seed of each configuration
    gets one (the notebooks show it). Quick mode runs seed 0 with :data:`QUICK_OVERRIDES` and
    the synthetic similarity (unless ``prepare``).

    ``worlds``: the world seeds to run in (full mode; quick mode runs world 0 only); only the
    first world's first seed of each configuration gets a Rerun recording.
    """
    from wag.experiments.runner import run_many
    from wag.experiments.table import load_summaries
    from wag.system.presets import make_config

    experiments, systems = list(experiments), list(systems)
    overrides = QUICK_OVERRIDES if quick else None
    if quick and prepare is None:
        prepare = synthetic_prepare
    # the synthetic inputs' own fingerprint, else the stage's: checkpoint sha256, world version
    fingerprint = synthetic_fingerprint if quick and prepare is synthetic_prepare else None
    found = load_summaries(runs_dir, experiments)
    worlds = [0] if quick else [int(w) for w in worlds]
    outcomes = []
    for k, world in enumerate(worlds):
        over = overrides if world == 0 else {**(overrides or {}), "world": {"seed": world}}
        want: dict[tuple[str, str], list[int]] = {}
        for experiment in experiments:
            for system in systems:
                rows = matching_runs(found, make_config(experiment, system, over))
                want[(experiment, system)] = (
                    list(seeds)
                    if seeds is not None
                    else ([0] if quick else sorted(rows["seed"]) or list(FULL_SEEDS))
                )
        outcomes += run_many(
            experiments,
            systems,
            lambda c, want=want: want[(c["experiment"], c["system"]["name"])],
            runs_dir,
            over,
            # a Rerun recording for the first seed of the first world (the notebooks' viewer)
            rerun="first" if k == 0 else False,
            progress=progress,
            log=None,
            prepare=prepare,
            fingerprint=fingerprint,
        )
    found = load_summaries(runs_dir, experiments)
    made = {str(o.summary) for o in outcomes}
    return found[found["path"].isin(made)].reset_index(drop=True)


def synthetic_fingerprint(conf: dict[str, Any]) -> dict[str, Any]:
    """What identifies :func:`synthetic_prepare`'s inputs: its settings and the world's version."""
    from wag.world.world import world_for

    world = world_for(conf["world"]["preset"], conf["world"]["seed"])
    return {
        "synthetic": [SYNTH_DIM, SYNTH_NOISE, SYNTH_CELL_TILES],
        "world_version": str(world.version),
    }


def step_table(summary_path: str | Path) -> pd.DataFrame:
    """The per-step table of a run, from its summary's path
    (:func:`wag.experiments.table.run_steps`)."""
    from wag.experiments.table import run_steps

    return run_steps(summary_path)


def step_curves(summaries: pd.DataFrame, experiment: str, column: str) -> dict[str, np.ndarray]:
    """``{system: (S, T) column per step}`` over the runs (worlds and seeds) of ``experiment``
    (cut to the shortest run)."""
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


def synthetic_prepare(conf: dict[str, Any]) -> Any:
    """Quick-mode inputs: the real grid and route, a synthetic tile database and queries.

    Tile embeddings are a smooth random field over the grid (bilinear upsampling of a coarse
    seeded field, one coarse cell per :data:`SYNTH_CELL_TILES` tiles, plus a little per-tile
    noise), normalised, so similarity falls off with distance as between real neighbouring
    tiles; the query of step ``t`` is the embedding of the tile the truth stands in plus Gaussian
    noise (:data:`SYNTH_NOISE` per axis), renormalised. The exponential model's beta is fitted on
    the resulting true-tile distances.
    """
    from scipy.ndimage import zoom

    from wag.experiments.loop import RunInputs
    from wag.filter.measurement import (
        ExponentialModel,
        GaussianModel,
        euclidean_from_cosine,
        fit_exponential_beta,
    )
    from wag.system.seeding import rng_for
    from wag.tiles.similarity import TileEmbeddings
    from wag.world.world import world_for

    world = world_for(conf["world"]["preset"], conf["world"]["seed"])
    grid = world.grid
    truth = np.asarray(world.route(conf["route"]).xy, dtype=np.float64)
    rng = rng_for("synthetic-similarity", conf["world"]["preset"], conf["route"])
    coarse = rng.standard_normal(
        (-(-grid.rows // SYNTH_CELL_TILES) + 1, -(-grid.cols // SYNTH_CELL_TILES) + 1, SYNTH_DIM)
    )
    field = zoom(
        coarse, (grid.rows / (coarse.shape[0] - 1), grid.cols / (coarse.shape[1] - 1), 1), order=1
    )
    e = (
        field[: grid.rows, : grid.cols].reshape(grid.n_tiles, SYNTH_DIM)
        + rng.normal(0.0, 0.3, (grid.n_tiles, SYNTH_DIM))
    ).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    own = grid.index_of_xy(truth)
    q = e[own] + rng.normal(0.0, SYNTH_NOISE, (len(truth), SYNTH_DIM)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    meas = conf["system"]["measurement"]
    if meas["kind"] == "none":  # dead reckoning (system odometry)
        from wag.filter.measurement import NoMeasurement

        model = NoMeasurement()
    elif meas["kind"] == "gaussian":
        model = GaussianModel(sigma=float(meas["sigma"]))
    else:
        model = ExponentialModel(
            beta=fit_exponential_beta(euclidean_from_cosine(np.sum(q * e[own], axis=1)))
        )
    return RunInputs(
        grid=grid,
        truth_xy=truth,
        tiles=TileEmbeddings(e),
        queries=q.astype(np.float32),
        measurement=model,
        provenance={
            "synthetic_similarity": {
                "dim": SYNTH_DIM,
                "noise": SYNTH_NOISE,
                "cell_tiles": SYNTH_CELL_TILES,
            }
        },
    )


def cached_map(preset: str, size_px: int, quick: bool, seed: int = 0) -> np.ndarray | None:
    """The overview map of a world from the experiments' map cache
    (:func:`wag.experiments.inputs.map_image`, rendered once and kept as a PNG).

    Rendering the Chicago map means rendering every tile (minutes); in quick mode an uncached
    Chicago map is skipped (``None``: the figures draw on a blank background).
    """
    from wag.tiles.cache import map_image
    from wag.world.world import world_for

    world = world_for(preset, seed)
    return map_image(world, int(size_px), render=not (quick and world.grid.n_tiles > 4096))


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
    if quick:
        inputs = synthetic_prepare(confs["particles"])
    else:
        from wag.experiments.inputs import prepare_inputs

        inputs = prepare_inputs(confs["particles"], progress=False)
    inputs = inputs.truncated(confs["particles"]["max_steps"])
    truth = inputs.truth_xy
    noise = confs["particles"]["odometry_noise_frac"]
    odo = odometry(truth, noise, scenario_rng(experiment, seed, "odometry"))
    shown = tuple(int(t) for t in np.linspace(0, len(truth) - 1, n_shown).round())
    steps, clouds = {}, {}
    for name, conf in confs.items():
        keeper = CloudKeeper(shown, 20_000, np.random.default_rng(seed))
        init = initial_distribution(conf, truth[0], seed)
        rng = filter_rng(experiment, systems[name], seed)
        steps[name] = track_route(inputs, odo, init, conf, rng, [keeper])
        clouds[name] = keeper.clouds
    return {
        "steps": steps,
        "clouds": clouds,
        "shown": shown,
        "truth_xy": truth,
        "odometry_xy": odo,
        "bounds": inputs.grid.bounds,
        "inputs": inputs,
        "confs": confs,
        "seed": seed,
        "experiment": experiment,
    }


def filter_comparison_table(result: dict[str, Any]) -> pd.DataFrame:
    """Both filters' error, RMS distance to the truth, spread and mass within one tile at the
    shown steps, side by side."""
    cols = ["error_m", "rms_to_truth_m", "spread_m", "mass_within_m"]
    shown = list(result["shown"])
    return pd.concat(
        {k: result["steps"][k].loc[shown, cols] for k in ("particles", "grid")}, axis=1
    )
