"""The files of one run and what says it is done: their paths (:func:`run_paths`), the check
that a finished set is there (:func:`is_done`), the outcome of a run (:class:`RunOutcome`) and
the commit that moves a new set into place (:func:`commit_run`).

A run writes under ``runs_dir/<experiment>/`` (:mod:`wag.experiments.runner` makes them):

* ``<system>-seed<k>.parquet``: the per-step table (:data:`wag.filter.steps.STEP_COLUMNS`);
* ``<system>-seed<k>.json``: the summary (metrics, config, config hash, versions, checkpoint
  sha256, fitted measurement parameters, timings, output paths and their sizes in bytes);
* ``<system>-seed<k>.rrd``: the Rerun recording (unless ``rerun=False``);
* ``<system>-seed<k>-clouds.npz``: a uniform subsample
  (:data:`wag.experiments.runner.CLOUD_SAMPLE` particles) of the weighted cloud at the first
  and the last step: ``first_xy``, ``first_log_weights``, ``last_xy``, ``last_log_weights``
  (float32 metres, float64 log-weights of the full cloud).

The files are consistent as a set. While a run goes, its recording is written (streamed) under
:func:`wag.io.partial_path` (``<system>-seed<k>.partial.rrd``): an interrupted or failed run
leaves it there, a valid recording of the steps done, and leaves any earlier complete set
untouched. Only a finished run moves its recording, table and clouds into place, the summary
last; the summary records the size and the sha256 of each file, so a set with a file missing,
replaced or changed in place is not a finished run.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wag.io import DiskFullError, atomic_path, partial_path, sha256_file, write_json

#: The files of a run besides its summary, in the order they are moved into place.
DATA_FILES = ("table", "clouds", "rrd")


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


def paths_of(conf: dict[str, Any], runs_dir: str | Path, seed: int) -> dict[str, Path]:
    """:func:`run_paths` of the run of ``conf`` (from :func:`wag.system.presets.make_config`)
    and ``seed``; a real world's runs carry no world seed in their names."""
    world_seed = (
        int(conf["world"]["seed"])
        if not str(conf["world"]["preset"]).startswith(("real:", "vigor:"))
        else 0
    )
    return run_paths(runs_dir, conf["experiment"], conf["system"]["name"], seed, world_seed)


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`wag.experiments.runner.run_many` did for one run: its summary's path,
    whether it ran (``False``: an up-to-date run was reused) and the seconds it took."""

    experiment: str
    system: str
    seed: int
    summary: Path
    ran: bool
    seconds: float


def read_summary(path: Path) -> dict[str, Any] | None:
    """The run summary at ``path``, or ``None`` when it is missing, unreadable or not a JSON
    object."""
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
    paths = paths_of(conf, runs_dir, seed)
    s = read_summary(paths["summary"])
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


def commit_run(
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
        discard_partials(paths, keep_rrd=not isinstance(exc, DiskFullError))
        raise
    if not rerun:  # a recording left by an earlier configuration no longer matches this run
        paths["rrd"].unlink(missing_ok=True)
        partial_path(paths["rrd"]).unlink(missing_ok=True)
    write_json(paths["summary"], summary)


def discard_partials(paths: dict[str, Path], keep_rrd: bool) -> None:
    """Remove the staged table and clouds (and the partial recording unless ``keep_rrd``)."""
    for k in DATA_FILES:
        if k != "rrd" or not keep_rrd:
            with contextlib.suppress(OSError):
                partial_path(paths[k]).unlink(missing_ok=True)
