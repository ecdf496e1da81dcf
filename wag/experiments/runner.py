"""The experiment stage (hloc style): ``run_experiment(conf, seed, runs_dir) -> Path``.

It writes under ``runs_dir/<experiment>/`` one set of files per run:

* ``<system>-seed<k>.parquet``: the per-step table (:data:`wag.experiments.loop.STEP_COLUMNS`);
* ``<system>-seed<k>.json``: the summary (metrics, config, config hash, versions, checkpoint
  sha256, fitted measurement parameters, timings, output paths and their sizes in bytes);
* ``<system>-seed<k>.rrd``: the Rerun recording (unless ``rerun=False``);
* ``<system>-seed<k>-clouds.npz``: a uniform subsample (:data:`CLOUD_SAMPLE` particles) of the
  weighted cloud at the first and the last step: ``first_xy``, ``first_log_weights``,
  ``last_xy``, ``last_log_weights`` (float32 metres, float64 log-weights of the full cloud).

The files are consistent as a set. While a run goes, its recording is written (streamed) under
:func:`partial_path` (``<system>-seed<k>.partial.rrd``): an interrupted or failed run leaves it
there, a valid recording of the steps done, and leaves any earlier complete set untouched. Only
a finished run moves its recording, table and clouds into place, the summary last; the summary
records the size and the sha256 of each file, so a set with a file missing, replaced or changed
in place is not a finished run.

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

import contextlib
import functools
import json
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from wag.config import ConfigError
from wag.experiments.loop import CloudKeeper, RunInputs, track_route
from wag.experiments.runlock import check_run_folder, run_lock, sweep_temporaries
from wag.filter.record import StepCallback
from wag.filter.steps import run_metrics
from wag.io import DiskFullError, atomic_path, partial_path, sha256_file, write_json
from wag.system.presets import make_config
from wag.system.seeding import config_hash, filter_rng, offset_start, rng_for, scenario_rng
from wag.version import versions

#: Particles kept from the first and last clouds of each run.
CLOUD_SAMPLE = 20_000
#: The files of a run besides its summary, in the order they are moved into place.
DATA_FILES = ("table", "clouds", "rrd")

Prepare = Callable[[dict[str, Any]], RunInputs]
Odometry = Callable[[np.ndarray, float, np.random.Generator], np.ndarray]
Fingerprint = Callable[[dict[str, Any]], dict[str, Any]]
#: ``(plan, runs_dir, *, overwrite, progress, log, odometry) -> [RunOutcome]`` (:func:`run_many`)
Executor = Callable[..., Sequence["RunOutcome"]]


def run_paths(
    runs_dir: str | Path, experiment: str, system: str, seed: int, world_seed: int = 0
) -> dict[str, Path]:
    """The four output paths of one run: ``{"table", "summary", "rrd", "clouds"}``, named
    ``<system>-seed<k>`` in the default world (seed 0) and ``<system>-w<N>-seed<k>`` in world
    seed ``N`` (another unseen city of the same preset)."""
    world = f"-w{int(world_seed)}" if int(world_seed) else ""
    stem = Path(runs_dir) / experiment / f"{system}{world}-seed{int(seed)}"
    return {
        "table": stem.with_suffix(".parquet"),
        "summary": stem.with_suffix(".json"),
        "rrd": stem.with_suffix(".rrd"),
        "clouds": stem.parent / f"{stem.name}-clouds.npz",
    }


def _paths_of(conf: dict[str, Any], runs_dir: str | Path, seed: int) -> dict[str, Path]:
    world_seed = (
        int(conf["world"]["seed"])
        if not str(conf["world"]["preset"]).startswith(("real:", "vigor:"))
        else 0
    )
    return run_paths(runs_dir, conf["experiment"], conf["system"]["name"], seed, world_seed)


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`run_many` did for one run: its summary's path, whether it ran (``False``: an
    up-to-date run was reused) and the seconds it took."""

    experiment: str
    system: str
    seed: int
    summary: Path
    ran: bool
    seconds: float


def _read_summary(path: Path) -> dict[str, Any] | None:
    try:
        s = json.loads(path.read_text())
    except (OSError, ValueError):  # missing, unreadable or not JSON
        return None
    return s if isinstance(s, dict) else None


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return -1


def _sha256(path: Path) -> str | None:
    try:
        return sha256_file(path)
    except OSError:
        return None


def is_done(conf: dict[str, Any], seed: int, runs_dir: str | Path, key: str, rerun: bool) -> bool:
    """Whether the run's files form a finished set: the summary carries ``key`` (the config
    hash), and the table, the clouds and (when ``rerun``) the recording are there with the sizes
    and the sha256 it records. A recorded file not needed now (the recording, without ``rerun``)
    may be absent, but not replaced. A summary without sizes or sha256 (written before they were
    recorded) is not done."""
    paths = _paths_of(conf, runs_dir, seed)
    s = _read_summary(paths["summary"])
    if s is None or s.get("config_hash") != key:
        return False
    sizes, shas = s.get("output_bytes"), s.get("output_sha256")
    need = {"table", "clouds"} | ({"rrd"} if rerun else set())
    if not isinstance(sizes, dict) or not isinstance(shas, dict) or not need <= set(sizes):
        return False
    for k in DATA_FILES:
        if k not in sizes:
            continue
        if k not in need and not paths[k].exists():
            continue  # a recording not needed now may be gone
        if _size(paths[k]) != sizes[k] or _sha256(paths[k]) != shas.get(k):
            return False  # sizes first: a file replaced by one of another size is not hashed
    return True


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
            :func:`wag.experiments.inputs.fingerprint`: checkpoint sha256, world version).
        callbacks: more step callbacks, after the run's own (cloud keeper, Rerun logger).
    """
    return _run(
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


def _run(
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
    """:func:`run_experiment`, also saying whether it ran."""
    t_start = time.perf_counter()
    if fingerprint is None:
        from wag.system.build import fingerprint as _fp

        fingerprint = _fp(conf)
    if prepare is None:
        from wag.experiments.inputs import prepare_inputs as prepare
    if odometry is None:
        from wag.world import odometry
    paths = _paths_of(conf, runs_dir, seed)
    check_run_folder(paths["summary"].parent, runs_dir)
    with run_lock(paths["summary"]):  # one writer per run, from the reuse decision to the commit
        sweep_temporaries([*paths.values(), *(partial_path(paths[k]) for k in DATA_FILES)])
        return _run_locked(
            conf,
            seed,
            runs_dir,
            paths,
            t_start,
            overwrite=overwrite,
            rerun=rerun,
            prepare=prepare,
            odometry=odometry,
            fingerprint=fingerprint,
            progress=progress,
            callbacks=callbacks,
        )


def _run_locked(
    conf: dict[str, Any],
    seed: int,
    runs_dir: str | Path,
    paths: dict[str, Path],
    t_start: float,
    *,
    overwrite: bool,
    rerun: bool,
    progress: bool,
    prepare: Prepare,
    odometry: Odometry,
    fingerprint: dict[str, Any],
    callbacks: Sequence[StepCallback],
) -> RunOutcome:
    """:func:`_run` under the run's lock."""
    experiment, system = conf["experiment"], conf["system"]["name"]
    key = config_hash(conf, **fingerprint)
    if not overwrite and is_done(conf, seed, runs_dir, key, rerun):
        _discard_partials(paths, keep_rrd=False)  # left by an interrupted --overwrite
        return RunOutcome(
            experiment, system, int(seed), paths["summary"], False, time.perf_counter() - t_start
        )

    t0 = time.perf_counter()
    inputs = prepare(conf).truncated(conf["max_steps"])
    t_prepare = time.perf_counter() - t0
    # one tile of the world, also for a denser database whose cells are smaller
    world_tile = inputs.provenance.get("tile_embeddings", {}).get("world_tile_m")
    threshold = _threshold_m(conf, float(world_tile or inputs.grid.tile_m))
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
    sinks: list = [keeper]
    if rerun:
        from wag.rerun_log import RerunLogger

        # streamed under the partial name: an interrupted run leaves a valid recording there
        sinks.append(RerunLogger(partial_path(paths["rrd"])))
    sinks += list(callbacks)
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
    steps = track_route(
        inputs,
        odo,
        init,
        conf,
        filter_rng(experiment, system, seed),
        sinks,
        meta,
        progress,
        panoramas=rerun,
    )
    t_loop = time.perf_counter() - t1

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
    first, last = keeper.clouds[0], keeper.clouds[len(truth) - 1]
    clouds = {
        "first_xy": first["xy"],
        "first_log_weights": first["log_weights"],
        "last_xy": last["xy"],
        "last_log_weights": last["log_weights"],
    }
    _commit(paths, steps, clouds, summary, rerun)
    return RunOutcome(
        experiment, system, int(seed), paths["summary"], True, time.perf_counter() - t_start
    )


def _commit(
    paths: dict[str, Path], steps: Any, clouds: dict[str, np.ndarray], summary: dict, rerun: bool
) -> None:
    """Stage the table and the clouds under their partial names beside the finished recording,
    then move the set into place, the summary last. The old summary goes first, so a set caught
    half moved has no summary and is redone. The summary records each file's size and sha256.
    A full disk drops the partial recording too (it may be cut short) and reads as one line."""
    staged = {k: partial_path(paths[k]) for k in DATA_FILES if k != "rrd" or rerun}
    try:
        with atomic_path(staged["table"]) as tmp:
            steps.to_parquet(tmp, index=False)
        with atomic_path(staged["clouds"], suffix=".npz") as tmp:
            np.savez_compressed(tmp, **clouds)
        summary["output_bytes"] = {k: p.stat().st_size for k, p in staged.items()}
        summary["output_sha256"] = {k: sha256_file(p) for k, p in staged.items()}
        paths["summary"].unlink(missing_ok=True)
        for k in DATA_FILES:
            if k in staged:
                os.replace(staged[k], paths[k])
    except BaseException as exc:
        _discard_partials(paths, keep_rrd=not isinstance(exc, DiskFullError))
        raise
    if not rerun:  # a recording left by an earlier configuration no longer matches this run
        paths["rrd"].unlink(missing_ok=True)
        partial_path(paths["rrd"]).unlink(missing_ok=True)
    write_json(paths["summary"], summary)


def _discard_partials(paths: dict[str, Path], keep_rrd: bool) -> None:
    """Remove the staged table and clouds (and the partial recording unless ``keep_rrd``)."""
    for k in DATA_FILES:
        if k != "rrd" or not keep_rrd:
            with contextlib.suppress(OSError):
                partial_path(paths[k]).unlink(missing_ok=True)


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
            :func:`wag.experiments.inputs.fingerprint`).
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
    experiments, systems = list(experiments), list(systems)
    if fingerprint is None:
        from wag.system.build import fingerprint
    each = [overrides] if overrides is None or isinstance(overrides, dict) else list(overrides)
    confs = [make_config(e, s, o) for o in each for e in experiments for s in systems]
    if prepare is None:  # the world's tiles and the shipped or named checkpoints
        from wag.nn.unseen import check_unseen

        for msg in check_unseen(confs, allow_train_world):
            if log is not None:
                log(f"seen city (--allow-train-world): {msg}")
    plan = []
    for c in confs:
        ks = [int(k) for k in (seeds(c) if callable(seeds) else seeds)]
        plan.append(
            (
                c,
                fingerprint(c),
                [(k, rerun is True or (rerun == "first" and not i)) for i, k in enumerate(ks)],
            )
        )
    if executor is not None and prepare is not None:
        raise ValueError("run_many(executor=...) prepares the inputs itself: drop prepare")
    for e in experiments:  # before minutes of tile rendering, not after
        check_run_folder(Path(runs_dir) / e, runs_dir)
    if prepare is None:
        from wag.experiments.inputs import prepare_inputs, prewarm

        todo = [
            c
            for c, fp, runs in plan
            if overwrite
            or not all(is_done(c, k, runs_dir, config_hash(c, **fp), r) for k, r in runs)
        ]
        if todo:  # each world's tiles rendered once for every network (on Ray with RaySweep)
            prewarm(todo, progress, getattr(executor, "tile_runner", None))
        prepare = functools.partial(prepare_inputs, progress=progress)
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
            o = _run(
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
                m = (_read_summary(o.summary) or {}).get("metrics", {})
                took = f"{o.seconds:.1f} s" if o.ran else "reused"
                log(
                    f"{o.experiment} {o.system} seed {seed}: average error "
                    f"{m.get('average_error_m', float('nan')):.1f} m, final "
                    f"{m.get('final_error_m', float('nan')):.1f} m, convergence step "
                    f"{m.get('convergence_step')}  ({took})  -> {o.summary}"
                )
            out.append(o)
    return out
