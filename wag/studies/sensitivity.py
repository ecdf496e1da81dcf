"""Sensitivity of the closed loop to the measurement model's one parameter: shape or tuning?

Issue 18, section 4. Two sweeps on one route over unseen world seeds and filter seeds:

* ``sigma``: the Gaussian model's sigma (Eq. 4) with the ``wag`` system (trinomial network);
* ``beta``: the exponential model's beta (Eq. 3) with the ``baseline`` system (binomial network).

They answer whether an overconfident sigma breaks WAG on an unseen city, and whether the
exponential model fails at every beta or only at the fitted one.

:func:`sweep` (and :func:`sweeps`, several kinds at once) is orchestration over
:func:`wag.experiments.runner.run_many`: each value's runs live under their own folder
``runs_dir/sensitivity/<kind>-<value>/`` (:func:`value_dir`), without Rerun recordings, and
finished runs are reused. The inputs of one (world, network) are prepared once (tile database and
route queries from the caches of :mod:`wag.tiles.cache`) and shared by every value: only
the measurement model changes between values, so a sweep re-embeds nothing.
:func:`sensitivity_table` is the pure aggregation of the rows; :func:`sensitivity_results`
(and :func:`run`) the sweep of Fig. sensitivity, which :mod:`wag.figures.sensitivity` draws.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wag.config import merge
from wag.errors import UserError
from wag.experiments.loop import RunInputs
from wag.experiments.runner import Fingerprint, Prepare, run_many
from wag.system.presets import SENSITIVITY_GRIDS, make_config

#: The swept values of each kind (defined with the presets, so ``--help`` needs no torch).
GRIDS = SENSITIVITY_GRIDS
#: The system each kind runs with, and the measurement setting it sweeps.
SYSTEM_OF = {"sigma": "wag", "beta": "baseline"}
KINDS = tuple(SYSTEM_OF)
#: Settings a sweep sets itself (per value and per world); overrides may not set them.
SWEPT_SETTINGS = ("system.measurement", "world.seed")
#: Columns of :func:`sweep`'s rows.
ROW_COLUMNS = (
    "kind",
    "value",
    "world_seed",
    "seed",
    "converged",
    "convergence_step",
    "average_error_m",
    "final_error_m",
)


def value_name(value: float) -> str:
    """How a value names its folder: ``0.05``, ``0.5``, ``50`` (6 significant digits)."""
    return f"{float(value):.6g}"


def value_dir(runs_dir: str | Path, kind: str, value: float) -> Path:
    """``runs_dir/sensitivity/<kind>-<value>``: the runs folder of one swept value."""
    return Path(runs_dir) / "sensitivity" / f"{kind}-{value_name(value)}"


def check_values(kind: str, values: Iterable[Any]) -> list[float]:
    """The values of a sweep as floats, in order; :class:`wag.errors.UserError` (a
    ``ValueError`` naming the bad value) for an unknown kind, an empty list, a value that is not
    a finite number > 0, or two values that would share a folder."""
    if kind not in SYSTEM_OF:
        raise UserError(f"unknown sweep {kind!r}; choose one of {list(KINDS)}")
    out: list[float] = []
    for v in values:
        try:
            x = float(v)
        except (TypeError, ValueError):
            x = float("nan")
        if not (math.isfinite(x) and x > 0):
            raise UserError(f"{kind} value {v!r}: must be a finite number > 0, e.g. 0.1")
        if value_name(x) in {value_name(y) for y in out}:
            raise UserError(f"{kind} value {v!r} is given twice (to 6 significant digits)")
        out.append(x)
    if not out:
        raise UserError(f"no {kind} values: give at least one, e.g. {GRIDS[kind][:3]}")
    return out


def _set(tree: Mapping[str, Any] | None, path: str, value: Any) -> dict[str, Any]:
    """A copy of the nested dict ``tree`` with the dotted ``path`` set to ``value``."""
    out = dict(tree or {})
    head, _, rest = path.partition(".")
    if not rest:
        out[head] = value
    else:
        below = out.get(head)
        out[head] = _set(below if isinstance(below, Mapping) else None, rest, value)
    return out


def _overrides(overrides: Mapping[str, Any] | None, kind: str, value: float, world: int) -> dict:
    """``overrides`` with ``system.measurement.<kind> = value`` and ``world.seed = world``."""
    return _set(_set(overrides, f"system.measurement.{kind}", float(value)), "world.seed", world)


def check_overrides(overrides: Mapping[str, Any] | None) -> None:
    """:class:`wag.errors.UserError` when ``overrides`` set what the sweep sets per value and
    world (:data:`SWEPT_SETTINGS`)."""
    for path in SWEPT_SETTINGS:
        node: Any = overrides or {}
        for part in path.split("."):
            node = node.get(part) if isinstance(node, Mapping) else None
        if node is not None:
            raise UserError(
                f"{path} is set by the sweep, per value and world: drop it from the overrides "
                f"(--set) and give the values and world seeds instead"
            )


def sweep_config(
    experiment: str,
    kind: str,
    value: float,
    world_seed: int,
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The configuration of one value in one world: :data:`SYSTEM_OF` ``[kind]`` on
    ``experiment`` with ``system.measurement.<kind> = value`` and ``world.seed = world_seed``."""
    return make_config(
        experiment, SYSTEM_OF[kind], _overrides(overrides, kind, value, int(world_seed))
    )


def swept_model(conf: dict[str, Any]) -> Any:
    """The measurement model of a swept configuration, from its numeric sigma or beta."""
    from wag.filter.measurement import ExponentialModel, GaussianModel

    meas = conf["system"]["measurement"]
    if meas["kind"] == "gaussian":
        return GaussianModel(sigma=float(meas["sigma"]))
    return ExponentialModel(beta=float(meas["beta"]))


def shared_inputs(prepare: Prepare) -> Prepare:
    """``prepare`` called once per configuration apart from its measurement model (one world,
    route and network), the model then set from the configuration (:func:`swept_model`)."""

    kept: dict[str, RunInputs] = {}  # the last two (the two networks of one world)

    def shared(conf: dict[str, Any]) -> RunInputs:
        system = {k: v for k, v in conf["system"].items() if k != "measurement"}
        key = json.dumps({**conf, "system": system}, sort_keys=True, default=str)
        if key not in kept:
            kept[key] = prepare(conf)
            for old in list(kept)[:-2]:
                del kept[old]
        inputs = kept[key]
        meas = {**conf["system"]["measurement"], "swept": True}
        provenance = {**inputs.provenance, "measurement": meas}
        return dataclasses.replace(inputs, measurement=swept_model(conf), provenance=provenance)

    return shared


def _world_of(conf: dict[str, Any]) -> tuple[str, int]:
    return str(conf["world"]["preset"]), int(conf["world"]["seed"])


def prewarmed_inputs(confs: Sequence[dict[str, Any]], progress: bool = True) -> Prepare:
    """:func:`wag.experiments.inputs.prepare_inputs`, after the first call in a world has built
    that world's tile databases for every network of ``confs`` at once
    (:func:`wag.experiments.inputs.prewarm`: each tile rendered once, not once per network)."""
    from wag.experiments.inputs import prepare_inputs, prewarm

    warm: set[tuple[str, int]] = set()

    def prepare(conf: dict[str, Any]) -> RunInputs:
        world = _world_of(conf)
        if world not in warm:
            prewarm([c for c in confs if _world_of(c) == world], progress)
            warm.add(world)
        return prepare_inputs(conf, progress=progress)

    return prepare


def sweeps(
    grids: Mapping[str, Sequence[float]],
    world_seeds: Iterable[int],
    seeds: Iterable[int],
    runs_dir: str | Path,
    experiment: str = "chicago-c1",
    prepare: Prepare | None = None,
    fingerprint: Fingerprint | None = None,
    overrides: Mapping[str, Any] | None = None,
    progress: bool = True,
    allow_train_world: bool = False,
) -> pd.DataFrame:
    """Every ``(kind, value)`` of ``grids`` (e.g. :data:`GRIDS`) in every world seed, for every
    filter seed: one row per run (:data:`ROW_COLUMNS`), sorted by kind (in ``grids`` order),
    value, world seed and seed. See :func:`sweep`."""
    grids = {k: check_values(k, v) for k, v in grids.items()}
    check_overrides(overrides)
    worlds, seeds = [int(w) for w in world_seeds], [int(k) for k in seeds]
    if not worlds or not seeds or min(worlds + seeds) < 0:
        raise UserError(f"world seeds {worlds} and seeds {seeds}: give at least one each, >= 0")
    confs = {
        (k, v, w): sweep_config(experiment, k, v, w, overrides)
        for w in worlds
        for k, values in grids.items()
        for v in values
    }
    if prepare is None:  # the shipped networks on the world's cached tiles and route queries
        prepare = _checked_prepare(list(confs.values()), allow_train_world, progress)
    shared = shared_inputs(prepare)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(confs) * len(seeds), desc=f"sensitivity ({experiment})", unit="run")
    rows = []
    for (kind, value, world), conf in confs.items():  # world-major: its inputs prepared once
        outcomes = run_many(
            [experiment],
            [conf["system"]["name"]],
            seeds,
            value_dir(runs_dir, kind, value),
            _overrides(overrides, kind, value, world),
            rerun=False,
            progress=False,
            log=None,
            prepare=shared,
            fingerprint=fingerprint,
        )
        for o in outcomes:
            rows.append(_run_row(kind, value, world, o))
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"{kind}={value_name(value)} world {world}")
    if bar is not None:
        bar.close()
    return _sorted_rows(rows, list(grids))


def _checked_prepare(
    confs: list[dict[str, Any]], allow_train_world: bool, progress: bool
) -> Prepare:
    """The default inputs of a sweep (:func:`prewarmed_inputs`), after every world is checked
    against the networks' training worlds (:func:`wag.nn.unseen.check_unseen`) before any work;
    the seen-city runs let through (``allow_train_world``) are said."""
    from wag.nn.unseen import check_unseen

    for msg in check_unseen(confs, allow_train_world):
        if progress:
            print(f"seen city (--allow-train-world): {msg}")
    return prewarmed_inputs(confs, progress)


def _run_row(kind: str, value: float, world: int, outcome: Any) -> dict[str, Any]:
    """One row of :data:`ROW_COLUMNS` from a finished run's summary."""
    m = json.loads(outcome.summary.read_text())["metrics"]
    step = m["convergence_step"]
    return {
        "kind": kind,
        "value": value,
        "world_seed": world,
        "seed": outcome.seed,
        "converged": bool(m["converged"]),
        "convergence_step": float("nan") if step is None else float(step),
        "average_error_m": float(m["average_error_m"]),
        "final_error_m": float(m["final_error_m"]),
    }


def _sorted_rows(rows: list[dict[str, Any]], kinds: list[str]) -> pd.DataFrame:
    """``rows`` as a frame sorted by kind (in ``kinds`` order), value, world seed and seed."""
    order = {k: i for i, k in enumerate(kinds)}
    frame = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    frame["_k"] = frame["kind"].map(order)
    frame = frame.sort_values(["_k", "value", "world_seed", "seed"], kind="stable")
    return frame.drop(columns="_k").reset_index(drop=True)


def sweep(
    kind: str,
    values: Sequence[float],
    world_seeds: Iterable[int],
    seeds: Iterable[int],
    runs_dir: str | Path,
    experiment: str = "chicago-c1",
    prepare: Prepare | None = None,
    fingerprint: Fingerprint | None = None,
    overrides: Mapping[str, Any] | None = None,
    progress: bool = True,
    allow_train_world: bool = False,
) -> pd.DataFrame:
    """Run ``kind`` (``"sigma"`` or ``"beta"``) at each of ``values`` in each world seed, for
    each filter seed: one row per run with ``kind, value, world_seed, seed, converged,
    convergence_step`` (NaN when it never converged), ``average_error_m, final_error_m``.

    Args:
        values: the swept sigma (Eq. 4) or beta (Eq. 3), each > 0.
        world_seeds: unseen worlds of ``experiment``'s city (``world.seed``).
        seeds: filter seeds (odometry noise, initial offset, filter draws).
        runs_dir: root; each value's runs go under :func:`value_dir`.
        prepare: ``conf -> RunInputs`` (default :func:`wag.experiments.inputs.prepare_inputs`
            on the shipped networks, after the protocol check and each world's tiles are built);
            called once per (world, network) whatever the number of values.
        fingerprint: as in :func:`wag.experiments.runner.run_many`.
        overrides: more settings (nested dict), e.g. fewer particles; not the swept ones.
        allow_train_world: run a network in a world it learnt (a seen-city reference).
    """
    return sweeps(
        {kind: values},
        world_seeds,
        seeds,
        runs_dir,
        experiment,
        prepare,
        fingerprint,
        overrides,
        progress,
        allow_train_world,
    )


#: Columns of :func:`sensitivity_table`.
TABLE_COLUMNS = (
    "kind",
    "value",
    "runs",
    "worlds",
    "converged",
    "convergence_rate",
    "convergence_step_median",
    "average_error_m_median",
    "final_error_m_median",
    "fitted",
)


def sensitivity_table(
    rows: pd.DataFrame, fitted: Mapping[str, float | None] | None = None
) -> pd.DataFrame:
    """Per ``(kind, value)`` of :func:`sweep`'s rows, pooled over world and filter seeds:
    ``runs``, ``worlds`` (distinct world seeds), ``converged`` (count), ``convergence_rate``
    (converged / runs, 0..1), ``convergence_step_median`` (median over the runs that converged
    only, NaN when none did: the rate says how many; unlike :func:`wag.experiments.table.aggregate`,
    whose inf-median would repeat the rate), the medians of ``average_error_m`` and
    ``final_error_m`` (metres, over every run), and ``fitted``: the kind's fitted value for
    reference (``fitted[kind]``, e.g. from :func:`fitted_values`; NaN when unknown).
    Sorted by kind (first appearance) and value."""
    fitted = fitted or {}
    out = []
    for (kind, value), g in rows.groupby(["kind", "value"], sort=False):
        conv = g["converged"].astype(bool).to_numpy()
        steps = g["convergence_step"].to_numpy(dtype=np.float64)[conv]
        fit = fitted.get(str(kind))
        out.append(
            {
                "kind": kind,
                "value": float(value),
                "runs": len(g),
                "worlds": int(g["world_seed"].nunique()),
                "converged": int(conv.sum()),
                "convergence_rate": float(conv.mean()),
                "convergence_step_median": float(np.median(steps)) if steps.size else math.nan,
                "average_error_m_median": float(np.median(g["average_error_m"])),
                "final_error_m_median": float(np.median(g["final_error_m"])),
                "fitted": math.nan if fit is None else float(fit),
            }
        )
    table = pd.DataFrame(out, columns=list(TABLE_COLUMNS))
    order = {k: i for i, k in enumerate(dict.fromkeys(rows["kind"]))}
    table["_k"] = table["kind"].map(order)
    table = table.sort_values(["_k", "value"], kind="stable").drop(columns="_k")
    return table.reset_index(drop=True)


def fitted_values(
    experiment: str = "chicago-c1", overrides: Mapping[str, Any] | None = None
) -> dict[str, float | None]:
    """``{"sigma": fitted sigma of the wag system's network, "beta": fitted beta of the
    baseline's}`` from :func:`wag.system.fits.measurement_fit` (shipped or cached fits on
    the networks' validation worlds; never computed here), ``None`` where no fit is known."""
    from wag.system.fits import measurement_fit

    out: dict[str, float | None] = {}
    for kind, system in SYSTEM_OF.items():
        conf = make_config(experiment, system, overrides)
        fit = measurement_fit(conf["system"]["checkpoint"], progress=False, compute=False)
        out[kind] = None if fit is None else float(fit[kind])
    return out


def format_sensitivity(table: pd.DataFrame) -> str:
    """A plain-text view of :func:`sensitivity_table` with the reading of each column."""
    lines = [
        f"{'model':<6} {'value':>7} {'runs':>5} {'worlds':>6} {'conv.':>7} {'rate':>5} "
        f"{'conv. step':>10} {'avg err (m)':>12} {'final err (m)':>13}",
    ]
    lines.append("-" * len(lines[0]))
    for r in table.itertuples(index=False):
        fit = r.fitted
        near = (
            "  <- fitted"
            if math.isfinite(fit) and np.isclose(r.value, _nearest(table, r.kind, fit))
            else ""
        )
        step = "-" if math.isnan(r.convergence_step_median) else f"{r.convergence_step_median:.0f}"
        lines.append(
            f"{r.kind:<6} {value_name(r.value):>7} {r.runs:>5} {r.worlds:>6} "
            f"{r.converged:>3}/{r.runs:<3} {100 * r.convergence_rate:>4.0f}% {step:>10} "
            f"{r.average_error_m_median:>12.1f} {r.final_error_m_median:>13.1f}{near}"
        )
    fits = {k: g["fitted"].iloc[0] for k, g in table.groupby("kind", sort=False) if len(g)}
    known = [f"{k} = {v:.4g}" for k, v in fits.items() if math.isfinite(v)]
    lines += [
        "",
        "sigma: Gaussian model (Eq. 4) with the wag system; beta: exponential model (Eq. 3) with "
        "the baseline.",
        "rate: runs that converged (RMS particle distance within one tile from some step on); "
        "conv. step: median",
        "over the converged runs only ('-': none); errors: medians over all runs (worlds x "
        "seeds). Paper: sigma = 0.1.",
        "fitted on the networks' validation worlds: "
        + (", ".join(known) if known else "none known (`wag fit-measurement`)"),
    ]
    return "\n".join(lines) + "\n"


def _nearest(table: pd.DataFrame, kind: str, target: float) -> float:
    """The swept value of ``kind`` nearest ``target`` on a log scale."""
    v = table.loc[table["kind"] == kind, "value"].to_numpy(dtype=np.float64)
    return float(v[np.argmin(np.abs(np.log(v) - math.log(target)))])


#: The sensitivity sweep of Fig. sensitivity (issue 18): full mode's unseen worlds and filter
#: seeds, and quick mode's tiny synthetic grids (1 world, 1 seed,
#: :data:`wag.studies.runs.QUICK_OVERRIDES`).
SENSITIVITY_WORLDS, SENSITIVITY_SEEDS = (0, 1, 2, 3, 4), (0, 1, 2)
QUICK_SENSITIVITY = {"sigma": (0.03, 0.1, 0.3), "beta": (1.0, 5.0, 20.0)}


def sensitivity_results(quick: bool, runs_dir: str | Path, progress: bool = False) -> dict:
    """The sensitivity sweep on Chicago C-1 (:func:`sweeps`; finished runs under
    ``runs_dir/sensitivity/`` are reused): ``{"rows", "table", "fitted"}``.

    Full mode: :data:`GRIDS` over world seeds 0-4 and filter seeds 0-2 on the shipped networks,
    with their fitted values. Quick mode: :data:`QUICK_SENSITIVITY`, world 0, seed 0, the
    synthetic similarity (:mod:`wag.studies.synthetic`; its numbers mean nothing), no fitted
    values."""
    if quick:
        from wag.studies.runs import QUICK_OVERRIDES
        from wag.studies.synthetic import synthetic_fingerprint, synthetic_prepare

        rows = sweeps(
            QUICK_SENSITIVITY,
            [0],
            [0],
            runs_dir,
            prepare=synthetic_prepare,
            fingerprint=synthetic_fingerprint,
            overrides=QUICK_OVERRIDES,
            progress=progress,
        )
        fitted = None
    else:
        rows = sweeps(GRIDS, SENSITIVITY_WORLDS, SENSITIVITY_SEEDS, runs_dir, progress=progress)
        fitted = fitted_values()
    return {"rows": rows, "table": sensitivity_table(rows, fitted), "fitted": fitted}


#: :func:`run`'s settings: quick mode, the runs folder, progress bars.
DEFAULT_CONF: dict[str, Any] = {"quick": False, "runs_dir": "runs", "progress": False}


def run(conf: Mapping[str, Any] | None = None) -> dict:
    """:func:`sensitivity_results` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.sensitivity.run")
    return sensitivity_results(c["quick"], c["runs_dir"], c["progress"])
