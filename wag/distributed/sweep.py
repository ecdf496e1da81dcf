"""Experiment sweeps on Ray: ``wag run ... --ray`` (:class:`RaySweep`, the executor that
:func:`wag.experiments.runner.run_many` hands its plan to).

Each (experiment, system, seed) run that is not done is one Ray task. The task calls the local
runner's function for one run (:mod:`wag.experiments.runner`), so it writes the files a local
run writes: the same tables, clouds and metrics, bit for bit (only the timings differ). Each
distinct set of tile embeddings (:func:`wag.system.build.embeddings_for`) is read once on the
driver and put in Ray's object store; the tasks of a node map that one shared, read-only copy.
A worker process keeps its prepared inputs for the next seed of the same configuration. Paths
(the data root, ``--runs-dir``, relative checkpoint paths) are the driver's, resolved in its
working directory, so they must be on storage every node mounts at the same path
(:func:`wag.distributed.cluster.check_shared`).
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wag.distributed.cluster import CONNECT_TIMEOUT_S, check_shared, connect
from wag.errors import UserError
from wag.experiments.inputs import prepare_inputs
from wag.experiments.runner import RunOutcome, is_done, paths_of, read_summary, run_one
from wag.system.build import embeddings_for
from wag.system.seeding import config_hash


@dataclass(frozen=True)
class RaySweep:
    """Run a sweep's plan on Ray: ``run_many(..., executor=RaySweep(address))``.

    Args:
        address: the cluster (``host:6379`` from ``ray start --head``, or ``auto``); ``None``:
            ``$RAY_ADDRESS``, else a new local instance.
        num_cpus: CPUs of a new local instance (default all).
        timeout_s: seconds the cluster at ``address`` has to answer.
    """

    address: str | None = None
    num_cpus: int | None = None
    timeout_s: float = CONNECT_TIMEOUT_S
    #: one entry per task run by the last calls: the run, its node id and host, its process
    tasks: list = field(default_factory=list, compare=False, repr=False)

    @property
    def tile_runner(self) -> Any:
        """What builds the sweep's missing tile embeddings on the cluster first
        (:func:`wag.distributed.tiles.tile_runners`; ``run_many`` passes it to ``prewarm``)."""
        from wag.distributed.tiles import tile_runners

        return tile_runners(self.address, self.num_cpus, timeout_s=self.timeout_s)

    def __call__(self, plan, runs_dir, *, overwrite, progress, log, odometry=None):
        return sweep(
            plan,
            runs_dir,
            overwrite=overwrite,
            progress=progress,
            log=log,
            address=self.address,
            num_cpus=self.num_cpus,
            timeout_s=self.timeout_s,
            odometry=odometry,
            report=self.tasks,
        )


#: A worker process's prepared inputs by config hash (its next seeds of a configuration reuse
#: them, as a local sweep does); a few at most.
_PREPARED: dict[str, Any] = {}
_PREPARED_MAX = 2


def _sweep_task(
    conf: dict,
    seed: int,
    fingerprint: dict,
    rerun: bool,
    overwrite: bool,
    where: dict,
    database: Any,
    odometry: Callable | None = None,
) -> dict:
    """One run on a worker: the shared paths checked, the inputs prepared once per process and
    configuration (with the tile embeddings from the object store), then the local runner."""
    os.chdir(check_shared(where["cwd"], "the working directory"))  # relative paths as there
    if where["data_root"] is None:
        os.environ.pop("WAG_DATA", None)
    else:
        os.environ["WAG_DATA"] = where["data_root"]
    from wag.data.manifest import data_root

    check_shared(data_root(), "the data root", write=True)
    check_shared(where["runs_dir"], "--runs-dir", write=True)
    key = config_hash(conf, **fingerprint)

    def prepare(c: dict) -> Any:
        if key not in _PREPARED:
            while len(_PREPARED) >= _PREPARED_MAX:
                _PREPARED.pop(next(iter(_PREPARED)))
            _PREPARED[key] = prepare_inputs(c, progress=False, database=database)
        return _PREPARED[key]

    t0 = time.perf_counter()
    o = run_one(
        conf,
        seed,
        where["runs_dir"],
        overwrite=overwrite,
        rerun=rerun,
        progress=False,
        prepare=prepare,
        odometry=odometry,
        fingerprint=fingerprint,
    )
    import ray

    return {
        "outcome": o,
        "node": socket.gethostname(),
        "node_id": ray.get_runtime_context().get_node_id(),
        "pid": os.getpid(),
        "seconds": time.perf_counter() - t0,
    }


def sweep(
    plan: Sequence[tuple[dict, dict, Sequence[tuple[int, bool]]]],
    runs_dir: str | Path,
    *,
    overwrite: bool,
    progress: bool,
    log: Callable[[str], None] | None,
    address: str | None = None,
    num_cpus: int | None = None,
    timeout_s: float = CONNECT_TIMEOUT_S,
    odometry: Callable | None = None,
    database: Callable[[dict], Any] | None = None,
    report: list | None = None,
) -> list[Any]:
    """Run ``plan`` (``[(conf, fingerprint, [(seed, with_rrd), ...]), ...]``, as
    :func:`wag.experiments.runner.run_many` makes it) as one Ray task per run that is not done.

    Each distinct set of tile embeddings (``database(conf)``:
    :func:`wag.system.build.embeddings_for`) is read once here and put in the object store; the
    tasks receive it by reference.
    Returns one :class:`wag.experiments.runner.RunOutcome` per run, in plan order; ``report``
    gets ``{"experiment", "system", "seed", "node", "node_id", "pid", "seconds"}`` per task.
    """
    database = database or (lambda c: embeddings_for(c, progress))
    # as the driver has them (relative paths resolve in its working directory on every node),
    # so a run's files hold the same paths as a local run's
    where = {"data_root": os.environ.get("WAG_DATA"), "runs_dir": str(runs_dir), "cwd": os.getcwd()}
    outcomes, todo = _done_and_todo(plan, runs_dir, overwrite)
    if todo:
        Path(runs_dir).mkdir(parents=True, exist_ok=True)
        ray = connect(address, num_cpus, timeout_s)
        pending = _submit(ray, todo, overwrite, where, database, odometry)
        _collect(ray, pending, outcomes, progress, log, report)
    return [outcomes[i, j] for i, (_, _, runs) in enumerate(plan) for j in range(len(runs))]


def _done_and_todo(
    plan: Sequence[tuple[dict, dict, Sequence[tuple[int, bool]]]],
    runs_dir: str | Path,
    overwrite: bool,
) -> tuple[dict[tuple[int, int], RunOutcome], list[tuple]]:
    """The plan's runs already done (``{(i, j): outcome}``, unless ``overwrite``) and the rest,
    ``[(i, j, conf, fingerprint, seed, with_rrd), ...]`` in plan order."""
    outcomes: dict[tuple[int, int], RunOutcome] = {}
    todo = []
    for i, (conf, fp, runs) in enumerate(plan):
        key = config_hash(conf, **fp)
        for j, (seed, with_rrd) in enumerate(runs):
            if not overwrite and is_done(conf, seed, runs_dir, key, with_rrd):
                p = paths_of(conf, runs_dir, seed)["summary"]
                outcomes[i, j] = RunOutcome(
                    conf["experiment"], conf["system"]["name"], int(seed), p, False, 0.0
                )
            else:
                todo.append((i, j, conf, fp, seed, with_rrd))
    return outcomes, todo


def _submit(
    ray: Any,
    todo: list[tuple],
    overwrite: bool,
    where: dict,
    database: Callable[[dict], Any],
    odometry: Callable | None,
) -> dict[Any, tuple[int, int]]:
    """One Ray task per run of ``todo``, ``{task ref: (i, j)}``; each distinct set of tile
    embeddings put in the object store once, before the first task that needs it. The tasks
    are spread over the nodes (Ray's ``SPREAD``): left to the default, a busy head node can take
    every run of a short sweep while another node idles."""
    task = ray.remote(num_cpus=1, max_retries=0, scheduling_strategy="SPREAD")(_sweep_task)
    refs: dict[str, Any] = {}
    pending = {}
    for i, j, conf, fp, seed, with_rrd in todo:
        dkey = _database_key(conf)
        if dkey not in refs:  # read once, shared by every task of every node
            refs[dkey] = ray.put(database(conf))
        ref = task.remote(conf, seed, fp, with_rrd, overwrite, where, refs[dkey], odometry)
        pending[ref] = (i, j)
    return pending


def _collect(
    ray: Any,
    pending: dict[Any, tuple[int, int]],
    outcomes: dict[tuple[int, int], RunOutcome],
    progress: bool,
    log: Callable[[str], None] | None,
    report: list | None,
) -> None:
    """Each task's outcome into ``outcomes`` as it finishes (its summary checked to be on this
    machine too), with a bar, a log line and a ``report`` entry; after an error the tasks still
    pending are cancelled."""
    bar = _bar(len(pending), progress)
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            i, j = pending.pop(ready[0])
            res = _result(ray, ready[0])
            o = res["outcome"]
            if read_summary(o.summary) is None:
                raise UserError(
                    f"run {o.experiment} {o.system} seed {o.seed} finished on node "
                    f"{res['node']}, but its summary {o.summary} is not on this machine: "
                    "--runs-dir must be on storage every node mounts at the same path"
                )
            outcomes[i, j] = o
            if report is not None:
                report.append(
                    {"experiment": o.experiment, "system": o.system, "seed": o.seed}
                    | {k: res[k] for k in ("node", "node_id", "pid", "seconds")}
                )
            bar.update(1)
            if log is not None:
                log(_line(o, res["node"]))
    finally:
        bar.close()
        for ref in pending:  # after an error: stop the rest, and collect them quietly
            ray.cancel(ref)
        for ref in pending:
            with contextlib.suppress(Exception):
                ray.get(ref)


def _result(ray: Any, ref: Any) -> dict:
    """A finished task's result; a :class:`UserError` it raised stays one (one line)."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = exc.cause if isinstance(exc.cause, Exception) else exc
        if isinstance(cause, UserError):
            raise UserError(str(cause)) from None
        raise


def _database_key(conf: dict) -> str:
    """What identifies a run's tile embeddings: the world, the network and the settings of
    denser ones (``system.database``)."""
    import json

    s = conf["system"]
    return json.dumps(
        [conf["world"], s["checkpoint"], s.get("database")], sort_keys=True, default=str
    )


def _bar(total: int, progress: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="runs on Ray", unit="run", disable=not progress)


def _line(o: Any, node: str) -> str:
    m = (read_summary(o.summary) or {}).get("metrics", {})
    return (
        f"{o.experiment} {o.system} seed {o.seed}: average error "
        f"{m.get('average_error_m', float('nan')):.1f} m, final "
        f"{m.get('final_error_m', float('nan')):.1f} m, convergence step "
        f"{m.get('convergence_step')}  ({o.seconds:.1f} s on {node})  -> {o.summary}"
    )
