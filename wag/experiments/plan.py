"""What :func:`wag.experiments.runner.run_many` runs: the plan of a sweep (each configuration,
what besides it identifies its inputs, and its seeds, each with whether it writes a recording),
and the default inputs prepared for it (each world's tile database built once for every
network, :func:`wag.experiments.inputs.prewarm`). An executor
(:class:`wag.distributed.sweep.RaySweep`) receives the plan as it is.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

from wag.experiments.loop import RunInputs
from wag.experiments.runfiles import is_done
from wag.system.presets import make_config
from wag.system.seeding import config_hash

Prepare = Callable[[dict[str, Any]], RunInputs]
Fingerprint = Callable[[dict[str, Any]], dict[str, Any]]
#: One entry a configuration: ``(conf, fingerprint, [(seed, with_rrd), ...])``.
Plan = list[tuple[dict[str, Any], dict[str, Any], list[tuple[int, bool]]]]


def sweep_configs(
    experiments: list[str],
    systems: list[str],
    overrides: dict[str, Any] | Sequence[dict[str, Any]] | None,
    check_seen: bool,
    allow_train_world: bool,
    log: Callable[[str], None] | None,
) -> list[dict[str, Any]]:
    """Every (experiment, system) for each of ``overrides``, in that order. With
    ``check_seen`` (the default inputs), a network in a world it was trained or validated on is
    refused, or with ``allow_train_world`` logged (:func:`wag.nn.unseen.check_unseen`)."""
    each = [overrides] if overrides is None or isinstance(overrides, dict) else list(overrides)
    confs = [make_config(e, s, o) for o in each for e in experiments for s in systems]
    if check_seen:  # the world's tiles and the shipped or named checkpoints
        from wag.nn.unseen import check_unseen

        for msg in check_unseen(confs, allow_train_world):
            if log is not None:
                log(f"seen city (--allow-train-world): {msg}")
    return confs


def make_plan(
    confs: list[dict[str, Any]],
    seeds: Iterable[int] | Callable[[dict[str, Any]], Iterable[int]],
    rerun: bool | Literal["first"],
    fingerprint: Fingerprint | None,
) -> Plan:
    """The :data:`Plan` of ``confs``: each one's fingerprint (default
    :func:`wag.system.build.fingerprint`) and seeds (``seeds``, or ``seeds(conf)``), each seed
    with a recording when ``rerun`` is ``True``, or ``"first"`` and it is the first."""
    if fingerprint is None:
        from wag.system.build import fingerprint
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
    return plan


def prewarmed_inputs(
    plan: Plan, runs_dir: str | Path, overwrite: bool, progress: bool, executor: Any
) -> Prepare:
    """The default ``prepare`` (:func:`wag.experiments.inputs.prepare_inputs`), once the tile
    databases of the runs not done are built, each world's tiles rendered once for every
    network (on the cluster with the ``tile_runner`` of ``executor``, a
    :class:`wag.distributed.sweep.RaySweep`)."""
    from wag.experiments.inputs import prepare_inputs, prewarm

    todo = [
        c
        for c, fp, runs in plan
        if overwrite or not all(is_done(c, k, runs_dir, config_hash(c, **fp), r) for k, r in runs)
    ]
    if todo:
        prewarm(todo, progress, getattr(executor, "tile_runner", None))
    return functools.partial(prepare_inputs, progress=progress)
