"""The experiment stage (hloc style): ``run_experiment(conf, seed, runs_dir) -> Path``.

It writes, atomically (:mod:`wag.io`), under ``runs_dir/<experiment>/``:

* ``<system>-seed<k>.parquet``: the per-step table (:data:`wag.experiments.loop.STEP_COLUMNS`);
* ``<system>-seed<k>.json``: the summary (metrics, config, config hash, versions, checkpoint
  sha256, fitted measurement parameters, timings, output paths);
* ``<system>-seed<k>.rrd``: the Rerun recording (unless ``rerun=False``);
* ``<system>-seed<k>-clouds.npz``: a uniform subsample (:data:`CLOUD_SAMPLE` particles) of the
  weighted cloud at the first and the last step: ``first_xy``, ``first_log_weights``,
  ``last_xy``, ``last_log_weights`` (float32 metres, float64 log-weights of the full cloud).

A run whose summary exists with the same config hash (and whose table, and recording when asked
for, exist) is skipped, so reruns and a second ``wag demo`` are fast. The hash covers the whole
configuration, the checkpoint's sha256 and the world's version.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from wag import __version__
from wag.experiments.loop import CloudKeeper, RunInputs, localize
from wag.experiments.presets import make_config
from wag.experiments.seeding import config_hash, filter_rng, offset_start, rng_for, scenario_rng
from wag.experiments.table import run_metrics
from wag.io import atomic_path, write_json

#: Particles kept from the first and last clouds of each run.
CLOUD_SAMPLE = 20_000

Prepare = Callable[[dict[str, Any]], RunInputs]
Odometry = Callable[[np.ndarray, float, np.random.Generator], np.ndarray]


def run_paths(runs_dir: str | Path, experiment: str, system: str, seed: int) -> dict[str, Path]:
    """The three output paths of one run: ``{"table", "summary", "rrd"}``."""
    stem = Path(runs_dir) / experiment / f"{system}-seed{int(seed)}"
    return {
        "table": stem.with_suffix(".parquet"),
        "summary": stem.with_suffix(".json"),
        "rrd": stem.with_suffix(".rrd"),
        "clouds": stem.parent / f"{stem.name}-clouds.npz",
    }


def _read_summary(path: Path) -> dict[str, Any] | None:
    import json

    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def is_done(conf: dict[str, Any], seed: int, runs_dir: str | Path, key: str, rerun: bool) -> bool:
    """Whether the run's outputs exist and its summary carries ``key`` (the config hash)."""
    paths = run_paths(runs_dir, conf["experiment"], conf["system"]["name"], seed)
    s = _read_summary(paths["summary"])
    return (
        s is not None
        and s.get("config_hash") == key
        and paths["table"].exists()
        and paths["clouds"].exists()
        and (not rerun or paths["rrd"].exists())
    )


def initial_distribution(conf: dict[str, Any], start_xy: np.ndarray, seed: int) -> dict[str, Any]:
    """The filter's initial distribution for this seed (the paper's Chicago Gaussian centred
    ``offset_m`` from the true start in a seeded direction, or exactly the true start)."""
    init = conf["init"]
    if init["kind"] == "exact":
        return {"kind": "exact", "xy": np.asarray(start_xy, dtype=np.float64)}
    mean = offset_start(
        start_xy, float(init["offset_m"]), scenario_rng(conf["experiment"], seed, "init")
    )
    return {"kind": "gaussian", "mean_xy": mean, "sigma_m": float(init["sigma_m"])}


def run_experiment(
    conf: dict[str, Any],
    seed: int,
    runs_dir: str | Path = "runs",
    *,
    overwrite: bool = False,
    rerun: bool = True,
    progress: bool = True,
    prepare: Prepare | None = None,
    odometry: Odometry | None = None,
    fingerprint: dict[str, Any] | None = None,
) -> Path:
    """Run one seed of one (experiment, system) configuration; return the summary JSON's path.

    Args:
        conf: from :func:`wag.experiments.presets.make_config`.
        seed: the seed number (odometry noise, initial offset direction, filter draws).
        runs_dir: root of the outputs.
        overwrite: redo the run even if an up-to-date summary exists.
        rerun: also write the Rerun recording.
        progress: tqdm bar over steps.
        prepare: ``conf -> RunInputs`` (default :func:`wag.experiments.inputs.prepare_inputs`,
            the synthetic world and the shipped checkpoints); called only if the run is not done.
        odometry: ``(route_xy (T, 2), noise_frac, rng) -> (T - 1, 2)`` noisy odometry (default
            :func:`wag.world.odometry`).
        fingerprint: what besides ``conf`` identifies the inputs (default
            :func:`wag.experiments.inputs.fingerprint`: checkpoint sha256, world version).
    """
    if fingerprint is None:
        from wag.experiments.inputs import fingerprint as _fp

        fingerprint = _fp(conf)
    if prepare is None:
        from wag.experiments.inputs import prepare_inputs as prepare
    if odometry is None:
        from wag.world import odometry
    experiment, system = conf["experiment"], conf["system"]["name"]
    paths = run_paths(runs_dir, experiment, system, seed)
    key = config_hash(conf, **fingerprint)
    if not overwrite and is_done(conf, seed, runs_dir, key, rerun):
        return paths["summary"]

    t0 = time.perf_counter()
    inputs = prepare(conf).truncated(conf["max_steps"])
    t_prepare = time.perf_counter() - t0
    truth = np.asarray(inputs.truth_xy, dtype=np.float64)
    odo = np.asarray(
        odometry(
            truth, float(conf["odometry_noise_frac"]), scenario_rng(experiment, seed, "odometry")
        )
    )
    init = initial_distribution(conf, truth[0], seed)
    keeper = CloudKeeper(
        (0, len(truth) - 1), CLOUD_SAMPLE, rng_for("clouds", experiment, system, int(seed))
    )
    callbacks: list = [keeper]
    if rerun:
        from wag.rerun_log import RerunLogger

        callbacks.append(RerunLogger(paths["rrd"]))
    meta = {
        "experiment": experiment,
        "system": system,
        "seed": int(seed),
        "config": conf,
        "grid": inputs.grid,
        "map_image": inputs.map_image,
        "tile_m": inputs.grid.tile_m,
    }
    t1 = time.perf_counter()
    steps = localize(
        inputs,
        odo,
        init,
        conf,
        filter_rng(experiment, system, seed),
        callbacks,
        meta,
        progress,
        panoramas=rerun,
    )
    t_loop = time.perf_counter() - t1

    threshold = float(conf["converged_m"] or inputs.grid.tile_m)
    summary = {
        "experiment": experiment,
        "system": system,
        "seed": int(seed),
        "config": conf,
        "config_hash": key,
        "fingerprint": fingerprint,
        "metrics": run_metrics(steps, threshold),
        "init": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in init.items()},
        "route": {
            "n_points": len(truth),
            "length_m": float(np.sum(np.hypot(*np.diff(truth, axis=0).T))),
        },
        "provenance": inputs.provenance,
        "timings_s": {
            "prepare": t_prepare,
            "loop": t_loop,
            "similarity_per_step_median": float(np.median(steps["t_similarity_s"])),
            "filter_per_step_median": float(np.median(steps["t_filter_s"])),
            "similarity_total": float(steps["t_similarity_s"].sum()),
            "filter_total": float(steps["t_filter_s"].sum()),
        },
        "versions": versions(),
        "outputs": {k: str(p) for k, p in paths.items() if k != "rrd" or rerun},
    }
    with atomic_path(paths["table"]) as tmp:
        steps.to_parquet(tmp, index=False)
    first, last = keeper.clouds[0], keeper.clouds[len(truth) - 1]
    with atomic_path(paths["clouds"], suffix=".npz") as tmp:
        np.savez_compressed(
            tmp,
            first_xy=first["xy"],
            first_log_weights=first["log_weights"],
            last_xy=last["xy"],
            last_log_weights=last["log_weights"],
        )
    write_json(paths["summary"], summary)
    if not rerun:  # a recording left by an earlier configuration no longer matches this run
        paths["rrd"].unlink(missing_ok=True)
    return paths["summary"]


def versions() -> dict[str, str]:
    """Versions of the package, Python and the numerical libraries."""
    import pandas
    import torch

    return {
        "wag": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pandas": pandas.__version__,
        "torch": torch.__version__,
    }


def run_many(
    experiments: Iterable[str],
    systems: Iterable[str],
    seeds: Iterable[int],
    runs_dir: str | Path = "runs",
    overrides: dict[str, Any] | None = None,
    *,
    overwrite: bool = False,
    rerun: bool = True,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> list[Path]:
    """Every (experiment, system, seed); the inputs of one (experiment, system) are prepared once
    and reused across its seeds. Returns the summary paths."""
    from wag.experiments.inputs import fingerprint, prepare_inputs, prewarm

    seeds = list(seeds)
    out: list[Path] = []
    confs = {(e, s): make_config(e, s, overrides) for e in experiments for s in systems}
    todo = [
        c
        for c in confs.values()
        if overwrite
        or not all(is_done(c, k, runs_dir, config_hash(c, **fingerprint(c)), rerun) for k in seeds)
    ]
    if todo:
        prewarm(todo, progress)  # each world's tiles rendered once for every network
    for experiment in experiments:
        for system in systems:
            conf = confs[(experiment, system)]
            cached: list[RunInputs] = []

            def prepare(c: dict[str, Any], cached: list[RunInputs] = cached) -> RunInputs:
                if not cached:
                    cached.append(prepare_inputs(c))
                return cached[0]

            fp = fingerprint(conf)
            for seed in seeds:
                t0 = time.perf_counter()
                path = run_experiment(
                    conf,
                    seed,
                    runs_dir,
                    overwrite=overwrite,
                    rerun=rerun,
                    progress=progress,
                    prepare=prepare,
                    fingerprint=fp,
                )
                s = _read_summary(path) or {}
                m = s.get("metrics", {})
                took = time.perf_counter() - t0
                log(
                    f"{experiment} {system} seed {seed}: average error {m.get('average_error_m', float('nan')):.1f} m, "
                    f"final {m.get('final_error_m', float('nan')):.1f} m, convergence step "
                    f"{m.get('convergence_step')}  ({took:.1f} s)  -> {path}"
                )
                out.append(path)
    return out
