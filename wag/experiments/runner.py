"""The experiment stage (hloc style): ``run_experiment(conf, seed, runs_dir) -> Path``.

It writes under ``runs_dir/<experiment>/`` one set of files per run, a per-step table, a
summary, the first and last particle clouds and a Rerun recording, consistent as a set
(:mod:`wag.experiments.runfiles`: their names, the done check and the commit that moves a
finished set into place, the summary last).

A run whose summary has the same config hash, and whose files are all there with the sizes and
sha256 the summary records, is skipped, so reruns and a second ``wag demo`` are fast. The hash
covers the whole configuration, the checkpoint's sha256 and the world's version.

One process writes a run at a time (:mod:`wag.experiments.runlock`): a run holds
``<system>-seed<k>.lock`` from the moment it decides whether it is done until its summary is in
place, and a second writer of the same run stops at once with a message naming the other
process. Holding the lock, a run first removes the temporary files a killed writer of the same
run left. A disk that fills up while a run writes is one line (:class:`wag.io.DiskFullError`),
the earlier set intact and no partial file left.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from wag.config import ConfigError
from wag.experiments.loop import CloudKeeper, RunInputs, track_route
from wag.experiments.plan import (
    Fingerprint,
    Plan,
    Prepare,
    make_plan,
    prewarmed_inputs,
    sweep_configs,
)
from wag.experiments.runfiles import (  # noqa: F401 - the run's files, re-exported
    DATA_FILES,
    RunOutcome,
    commit_run,
    discard_partials,
    is_done,
    paths_of,
    read_summary,
    run_paths,
)
from wag.experiments.runlock import check_run_folder, run_lock, sweep_temporaries
from wag.filter.record import StepCallback
from wag.filter.steps import kidnap_metrics, run_metrics
from wag.io import partial_path
from wag.system.seeding import config_hash, filter_rng, offset_start, rng_for, scenario_rng
from wag.version import versions

#: Particles kept from the first and last clouds of each run.
CLOUD_SAMPLE = 20_000

Odometry = Callable[[np.ndarray, float, np.random.Generator], np.ndarray]
#: ``(plan, runs_dir, *, overwrite, progress, log, odometry) -> [RunOutcome]`` (:func:`run_many`)
Executor = Callable[..., Sequence["RunOutcome"]]


def initial_distribution(conf: dict[str, Any], start_xy: np.ndarray, seed: int) -> dict[str, Any]:
    """The filter's initial distribution for this seed (the paper's Chicago Gaussian centred
    ``offset_m`` from the true start in a seeded direction, exactly the true start, or uniform
    over the whole grid)."""
    init = conf["init"]
    if init["kind"] == "uniform":
        return {"kind": "uniform"}
    if init["kind"] == "exact":
        return {"kind": "exact", "xy": np.asarray(start_xy, dtype=np.float64)}
    mean = offset_start(
        start_xy, float(init["offset_m"]), scenario_rng(conf["experiment"], seed, "init")
    )
    return {"kind": "gaussian", "mean_xy": mean, "sigma_m": float(init["sigma_m"])}


def initial_heading(
    conf: dict[str, Any], start_heading_deg: float | None, seed: int
) -> dict[str, Any] | None:
    """A pose filter's initial heading (``system.heading``): ``{"kind": "uniform"}`` over 360
    degrees, or ``{"kind": "compass", "mean_deg": reading, "sigma_deg": s}`` around a compass
    reading drawn (seeded per experiment and seed) from ``N(true heading, s^2)``; ``None`` for a
    planar filter."""
    if conf["system"].get("filter") != "pose":
        return None
    prior = conf["system"]["heading"]
    if prior["prior"] == "uniform":
        return {"kind": "uniform"}
    if start_heading_deg is None:
        raise ValueError("a compass prior needs the true start heading (a camera experiment)")
    sigma = float(prior["sigma_deg"])
    rng = scenario_rng(conf["experiment"], seed, "compass")
    reading = float(np.mod(start_heading_deg + sigma * rng.standard_normal(), 360.0))
    return {"kind": "compass", "mean_deg": reading, "sigma_deg": sigma}


def run_odometry(
    conf: dict[str, Any], inputs: RunInputs, odometry: Odometry, rng: np.random.Generator
) -> np.ndarray:
    """The run's noisy odometry: ``(T - 1, 2)`` map-frame displacements from ``odometry`` for a
    planar filter, or ``(T - 1, 3)`` body-frame rows (forward, left, yaw change) of the camera
    (:func:`wag.world.routes.body_odometry`, yaw noise ``camera.yaw_noise_deg``) for a pose
    filter."""
    truth = np.asarray(inputs.truth_xy, dtype=np.float64)
    if inputs.reported_xy is not None:  # a kidnapping: the odometry is not told of the jump
        truth = np.asarray(inputs.reported_xy, dtype=np.float64)
    noise = float(conf["odometry_noise_frac"])
    if conf["system"].get("filter") != "pose":
        return np.asarray(odometry(truth, noise, rng))
    from wag.world.routes import body_odometry

    yaw = float(conf["camera"]["yaw_noise_deg"])
    return body_odometry(truth, inputs.truth_heading_deg, noise, yaw, rng)


def _threshold_m(conf: dict[str, Any], tile_m: float) -> float:
    """The convergence threshold: ``converged_m``, or the tile size when it is ``None``."""
    value = conf["converged_m"]
    try:
        t = float(tile_m if value is None else value)
    except (TypeError, ValueError):
        t = float("nan")
    if not t > 0 or not np.isfinite(t):
        raise ConfigError(
            f"converged_m={value!r}: give a positive number of metres, or null for the tile size"
        )
    return t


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
    callbacks: Sequence[StepCallback] = (),
) -> Path:
    """Run one seed of one (experiment, system) configuration; return the summary JSON's path.

    Args:
        conf: from :func:`wag.system.presets.make_config`.
        seed: the seed number (odometry noise, initial offset direction, filter draws).
        runs_dir: root of the outputs.
        overwrite: redo the run even if an up-to-date summary exists (the old files stay until
            the new set is complete).
        rerun: also write the Rerun recording.
        progress: tqdm bar over steps.
        prepare: ``conf -> RunInputs`` (default :func:`wag.experiments.inputs.prepare_inputs`,
            the synthetic world and the shipped checkpoints); called only if the run is not done.
        odometry: ``(route_xy (T, 2), noise_frac, rng) -> (T - 1, 2)`` noisy odometry (default
            :func:`wag.world.odometry`).
        fingerprint: what besides ``conf`` identifies the inputs (default
            :func:`wag.system.build.fingerprint`: checkpoint sha256, world version).
        callbacks: more step callbacks, after the run's own (cloud keeper, Rerun logger).
    """
    return run_one(
        conf,
        seed,
        runs_dir,
        overwrite=overwrite,
        rerun=rerun,
        progress=progress,
        prepare=prepare,
        odometry=odometry,
        fingerprint=fingerprint,
        callbacks=callbacks,
    ).summary


def run_one(
    conf: dict[str, Any],
    seed: int,
    runs_dir: str | Path,
    *,
    overwrite: bool,
    rerun: bool,
    progress: bool,
    prepare: Prepare | None,
    odometry: Odometry | None,
    fingerprint: dict[str, Any] | None,
    callbacks: Sequence[StepCallback] = (),
) -> RunOutcome:
    """:func:`run_experiment`, also saying whether it ran (its :class:`RunOutcome`): what
    :func:`run_many` and a sweep's tasks (:mod:`wag.distributed.sweep`) call."""
    t_start = time.perf_counter()
    if fingerprint is None:
        from wag.system.build import fingerprint as _fp

        fingerprint = _fp(conf)
    if prepare is None:
        from wag.experiments.inputs import prepare_inputs as prepare
    if odometry is None:
        from wag.world import odometry
    paths = paths_of(conf, runs_dir, seed)
    check_run_folder(paths["summary"].parent, runs_dir)
    with run_lock(paths["summary"]):  # one writer per run, from the reuse decision to the commit
        sweep_temporaries([*paths.values(), *(partial_path(paths[k]) for k in DATA_FILES)])
        key = config_hash(conf, **fingerprint)
        if not overwrite and is_done(conf, seed, runs_dir, key, rerun):
            discard_partials(paths, keep_rrd=False)  # left by an interrupted --overwrite
            return _outcome(conf, seed, paths, False, t_start)
        _run_locked(
            conf, seed, paths, key, fingerprint, rerun, progress, prepare, odometry, callbacks
        )
        return _outcome(conf, seed, paths, True, t_start)


def _outcome(
    conf: dict[str, Any], seed: int, paths: dict[str, Path], ran: bool, t_start: float
) -> RunOutcome:
    """The run's :class:`RunOutcome`, its seconds counted from ``t_start``."""
    names = conf["experiment"], conf["system"]["name"]
    return RunOutcome(*names, int(seed), paths["summary"], ran, time.perf_counter() - t_start)


def _run_locked(
    conf: dict[str, Any],
    seed: int,
    paths: dict[str, Path],
    key: str,
    fingerprint: dict[str, Any],
    rerun: bool,
    progress: bool,
    prepare: Prepare,
    odometry: Odometry,
    callbacks: Sequence[StepCallback],
) -> None:
    """The run, under its lock: prepare the inputs, draw the odometry and the prior, track the
    route, and commit the new set of files (the summary last)."""
    experiment, system = conf["experiment"], conf["system"]["name"]
    t0 = time.perf_counter()
    inputs = prepare(conf).truncated(conf["max_steps"])
    t_prepare = time.perf_counter() - t0
    # one tile of the world, also for a denser database whose cells are smaller
    world_tile = inputs.provenance.get("tile_embeddings", {}).get("world_tile_m")
    threshold = _threshold_m(conf, float(world_tile or inputs.grid.tile_m))
    truth = np.asarray(inputs.truth_xy, dtype=np.float64)
    odo = run_odometry(conf, inputs, odometry, scenario_rng(experiment, seed, "odometry"))
    init = initial_distribution(conf, truth[0], seed)
    heading = inputs.truth_heading_deg
    init_heading = initial_heading(conf, None if heading is None else float(heading[0]), seed)
    if init_heading is not None:
        init = {**init, "heading": init_heading}
    keeper = CloudKeeper(
        (0, len(truth) - 1), CLOUD_SAMPLE, rng_for("clouds", experiment, system, int(seed))
    )
    sinks = _sinks(keeper, paths, rerun, callbacks)
    t1 = time.perf_counter()
    rng = filter_rng(experiment, system, seed)
    steps = track_route(
        inputs, odo, init, conf, rng, sinks, _meta(conf, seed, inputs), progress, panoramas=rerun
    )
    t_loop = time.perf_counter() - t1
    summary = {
        "experiment": experiment,
        "system": system,
        "seed": int(seed),
        "config": conf,
        "config_hash": key,
        "fingerprint": fingerprint,
        "metrics": {
            **run_metrics(steps, threshold),
            **(
                kidnap_metrics(steps, conf["kidnap"]["step"], threshold) if "kidnap" in conf else {}
            ),
        },
        "init": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in init.items()},
        "route": {
            "n_points": len(truth),
            "length_m": float(np.sum(np.hypot(*np.diff(truth, axis=0).T))),
        },
        "provenance": inputs.provenance,
        "timings_s": _timings(t_prepare, t_loop, steps),
        "versions": versions(),
        "outputs": {k: str(p) for k, p in paths.items() if k != "rrd" or rerun},
    }
    commit_run(paths, steps, _clouds(keeper, len(truth) - 1), summary, rerun)


def _sinks(
    keeper: CloudKeeper, paths: dict[str, Path], rerun: bool, callbacks: Sequence[StepCallback]
) -> list:
    """The run's step callbacks: the cloud keeper, the Rerun logger (with ``rerun``), then
    ``callbacks``."""
    sinks: list = [keeper]
    if rerun:
        from wag.rerun_log import RerunLogger

        # streamed under the partial name: an interrupted run leaves a valid recording there
        sinks.append(RerunLogger(partial_path(paths["rrd"])))
    return sinks + list(callbacks)


def _meta(conf: dict[str, Any], seed: int, inputs: RunInputs) -> dict[str, Any]:
    """What the callbacks' ``start`` receives."""
    return {
        "experiment": conf["experiment"],
        "system": conf["system"]["name"],
        "seed": int(seed),
        "config": conf,
        "grid": inputs.grid,
        "map_image": inputs.map_image,
        "tile_m": inputs.grid.tile_m,
    }


def _timings(t_prepare: float, t_loop: float, steps: Any) -> dict[str, float]:
    """The summary's ``timings_s``: preparation and loop, and the per-step medians and totals."""
    return {
        "prepare": t_prepare,
        "loop": t_loop,
        "similarity_per_step_median": float(np.median(steps["t_similarity_s"])),
        "filter_per_step_median": float(np.median(steps["t_filter_s"])),
        "similarity_total": float(steps["t_similarity_s"].sum()),
        "filter_total": float(steps["t_filter_s"].sum()),
    }


def _clouds(keeper: CloudKeeper, last_step: int) -> dict[str, np.ndarray]:
    """The clouds file's arrays: the first and the last step's subsampled clouds."""
    first, last = keeper.clouds[0], keeper.clouds[last_step]
    return {
        "first_xy": first["xy"],
        "first_log_weights": first["log_weights"],
        "last_xy": last["xy"],
        "last_log_weights": last["log_weights"],
    }


def run_many(
    experiments: Iterable[str],
    systems: Iterable[str],
    seeds: Iterable[int] | Callable[[dict[str, Any]], Iterable[int]],
    runs_dir: str | Path = "runs",
    overrides: dict[str, Any] | Sequence[dict[str, Any]] | None = None,
    *,
    overwrite: bool = False,
    rerun: bool | Literal["first"] = True,
    progress: bool = True,
    log: Callable[[str], None] | None = print,
    prepare: Prepare | None = None,
    odometry: Odometry | None = None,
    fingerprint: Fingerprint | None = None,
    allow_train_world: bool = False,
    executor: Executor | None = None,
) -> list[RunOutcome]:
    """Every (experiment, system, seed); the inputs of one (experiment, system) are prepared once
    and reused across its seeds. Returns one :class:`RunOutcome` per run, in order (``ran`` is
    ``False`` for a finished run that was reused).

    Args:
        overrides: settings over the presets, or a list of them (each world of
            ``--world-seeds``): every (experiment, system) for each, in that order.
        seeds: the seed numbers, or ``conf -> seeds`` to choose them per configuration.
        rerun: write Rerun recordings for every run, none, or ``"first"``: the first seed of
            each configuration only.
        log: called with one line per run (``None``: silent).
        prepare: ``conf -> RunInputs`` (default :func:`wag.experiments.inputs.prepare_inputs`,
            after every world's tile database was built once for all the networks that need it).
        odometry: as in :func:`run_experiment`.
        fingerprint: ``conf -> what besides conf identifies the inputs`` (default
            :func:`wag.system.build.fingerprint`).
        allow_train_world: run a network in a world it was trained or validated on (a seen-city
            reference); by default such a run is refused (:mod:`wag.nn.unseen`).
        executor: runs the plan elsewhere instead of one by one here: ``executor(plan,
            runs_dir, overwrite=, progress=, log=, odometry=) -> outcomes``, the plan
            ``[(conf, fingerprint, [(seed, with_rrd), ...]), ...]``; e.g.
            :class:`wag.distributed.sweep.RaySweep`, one Ray task per run, the same files as a
            local run. Not with a custom ``prepare`` (the executor prepares the inputs).
    Other arguments as in :func:`run_experiment`.
    """
    if rerun not in (True, False, "first"):
        raise ValueError(f"rerun must be True, False or 'first'; got {rerun!r}")
    experiments = list(experiments)
    check_seen = prepare is None
    confs = sweep_configs(experiments, list(systems), overrides, check_seen, allow_train_world, log)
    plan = make_plan(confs, seeds, rerun, fingerprint)
    if executor is not None and prepare is not None:
        raise ValueError("run_many(executor=...) prepares the inputs itself: drop prepare")
    for e in experiments:  # before minutes of tile rendering, not after
        check_run_folder(Path(runs_dir) / e, runs_dir)
    if prepare is None:
        prepare = prewarmed_inputs(plan, runs_dir, overwrite, progress, executor)
    return _run_plan(plan, runs_dir, prepare, odometry, executor, overwrite, progress, log)


def _run_plan(
    plan: Plan,
    runs_dir: str | Path,
    prepare: Prepare,
    odometry: Odometry | None,
    executor: Executor | None,
    overwrite: bool,
    progress: bool,
    log: Callable[[str], None] | None,
) -> list[RunOutcome]:
    """Run the plan on ``executor``, or here one run after another, each configuration's
    inputs prepared for its first run and kept for the others; ``log`` one line a run."""
    if executor is not None:
        return list(
            executor(
                plan, runs_dir, overwrite=overwrite, progress=progress, log=log, odometry=odometry
            )
        )
    out: list[RunOutcome] = []
    for conf, fp, runs in plan:
        once = functools.cache(functools.partial(prepare, conf))  # prepared for the first run
        for seed, with_rrd in runs:
            o = run_one(
                conf,
                seed,
                runs_dir,
                overwrite=overwrite,
                rerun=with_rrd,
                progress=progress,
                prepare=lambda c, once=once: once(),
                odometry=odometry,
                fingerprint=fp,
            )
            if log is not None:
                log(_run_line(o, seed))
            out.append(o)
    return out


def _run_line(o: RunOutcome, seed: int) -> str:
    """The log line of one run: its metrics, its time (or ``reused``) and its summary's path."""
    m = (read_summary(o.summary) or {}).get("metrics", {})
    took = f"{o.seconds:.1f} s" if o.ran else "reused"
    return (
        f"{o.experiment} {o.system} seed {seed}: average error "
        f"{m.get('average_error_m', float('nan')):.1f} m, final "
        f"{m.get('final_error_m', float('nan')):.1f} m, convergence step "
        f"{m.get('convergence_step')}  ({took})  -> {o.summary}"
    )
