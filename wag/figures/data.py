"""What the run figures need, read from (or made by) the experiment stage: the I/O edge of the figures.

* :func:`ensure_runs` makes sure the runs exist (:func:`wag.experiments.runner.run_experiment`
  skips finished ones) and returns their summaries; :func:`step_curves` stacks a per-step column
  over seeds.
* :func:`clouds` reads a run's first and last particle clouds (kept by the experiment stage).
* :func:`synthetic_prepare` is quick mode's stand-in for the network: random unit tile
  embeddings and queries near the true tile's embedding, on the real grid and route, so the
  tests exercise the whole filter and experiment stage in seconds.
* :func:`cached_map` renders a world's overview map once and keeps it as a PNG.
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
SYSTEMS = ("wag", "baseline", "no-trinomial")
#: Seeds run in full mode when ``runs_dir`` holds none for a configuration.
FULL_SEEDS = (0, 1, 2)
#: Overrides of quick mode: a tiny filter over the first steps of each route.
QUICK_OVERRIDES: dict[str, Any] = {"n_particles": 2000, "max_steps": 20}
#: Embedding size, query noise and correlation length (tiles) of the synthetic similarity.
SYNTH_DIM, SYNTH_NOISE, SYNTH_CELL_TILES = 32, 0.1, 8


def _canon(conf: dict) -> str:
    return json.dumps(conf, sort_keys=True, default=str)


def matching_runs(summaries: pd.DataFrame, conf: dict) -> pd.DataFrame:
    """The rows of ``summaries`` (``load_summaries``) whose run used exactly the configuration ``conf``."""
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
) -> pd.DataFrame:
    """Make the missing runs and return one summary row per run (``wag.experiments.table.load_summaries``).

    Full mode keeps only runs whose configuration is the preset's own (no overrides) and uses
    every seed found under ``runs_dir``; where there is none it runs :data:`FULL_SEEDS`. Runs
    made without a Rerun recording are kept, except that the lowest seed of each configuration
    gets one (the notebooks show it). Quick mode
    runs seed 0 with :data:`QUICK_OVERRIDES` and the synthetic similarity (unless ``prepare``).
    """
    from wag.experiments.presets import make_config
    from wag.experiments.runner import run_experiment
    from wag.experiments.table import load_summaries

    experiments, systems = list(experiments), list(systems)
    overrides = QUICK_OVERRIDES if quick else None
    if quick and prepare is None:
        prepare = synthetic_prepare
    found = load_summaries(runs_dir, experiments)
    keep = []
    for experiment in experiments:
        for system in systems:
            conf = make_config(experiment, system, overrides)
            rows = matching_runs(found, conf)
            want = (
                list(seeds)
                if seeds is not None
                else ([0] if quick else sorted(rows["seed"]) or list(FULL_SEEDS))
            )
            cached: list = []

            def prep(
                c: dict, cached: list = cached
            ) -> Any:  # inputs prepared once per configuration
                if not cached:
                    if prepare is None:
                        from wag.experiments.inputs import prepare_inputs

                        cached.append(prepare_inputs(c, progress=progress))
                    else:
                        cached.append(prepare(c))
                return cached[0]

            fp = None  # the experiment stage's own: checkpoint sha256 and world version
            if quick and prepare is synthetic_prepare:
                from wag.experiments.inputs import world_for

                fp = {
                    "synthetic": [SYNTH_DIM, SYNTH_NOISE, SYNTH_CELL_TILES],
                    "world_version": str(
                        world_for(conf["world"]["preset"], conf["world"]["seed"]).version
                    ),
                }
            for k, seed in enumerate(
                want
            ):  # a Rerun recording for the first seed (the notebooks' viewer)
                run_experiment(
                    conf,
                    seed,
                    runs_dir,
                    prepare=prep,
                    fingerprint=fp,
                    progress=progress,
                    rerun=k == 0,
                )
            keep.append((experiment, system, set(want)))
    found = load_summaries(runs_dir, experiments)
    mask = np.zeros(len(found), bool)
    for experiment, system, want in keep:
        mask |= (
            (found["experiment"] == experiment)
            & (found["system"] == system)
            & found["seed"].isin(want)
        ).to_numpy()
    return found[mask].reset_index(drop=True)


def step_table(summary_path: str | Path) -> pd.DataFrame:
    """The per-step table of a run, from its summary's path."""
    return pd.read_parquet(Path(summary_path).with_suffix(".parquet"))


def step_curves(summaries: pd.DataFrame, experiment: str, column: str) -> dict[str, np.ndarray]:
    """``{system: (S, T) column per step}`` over the seeds of ``experiment`` (cut to the shortest run)."""
    out = {}
    rows = summaries[summaries["experiment"] == experiment]
    for system, g in rows.groupby("system", sort=False):
        curves = [
            step_table(p)[column].to_numpy(dtype=np.float64) for p in g.sort_values("seed")["path"]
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

    from wag.experiments.inputs import world_for
    from wag.experiments.loop import RunInputs
    from wag.experiments.seeding import rng_for
    from wag.filter.measurement import (
        ExponentialModel,
        GaussianModel,
        euclidean_from_cosine,
        fit_exponential_beta,
    )
    from wag.similarity import TileEmbeddings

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
    if meas["kind"] == "gaussian":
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
    """The overview map of a world, rendered once and cached under ``<data root>/cache/figures/``.

    Rendering the Chicago map means rendering every tile (minutes); in quick mode an uncached
    Chicago map is skipped (``None``: the figures draw on a blank background).
    """
    from PIL import Image

    from wag.data.manifest import data_root
    from wag.experiments.inputs import world_for

    world = world_for(preset, seed)
    path = (
        data_root()
        / "cache"
        / "figures"
        / f"map-{preset}-{seed}-{world.version}-{int(size_px)}.png"
    )
    if path.exists():
        return np.asarray(Image.open(path).convert("RGB"))
    if quick and world.grid.n_tiles > 4096:
        return None
    from wag.io import atomic_path

    image = world.render_map(int(size_px))
    with atomic_path(path) as tmp:
        Image.fromarray(image).save(tmp, format="PNG")
    return image
