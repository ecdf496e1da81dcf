"""The per-step table of a tracking run (:data:`STEP_COLUMNS`) and the paper's metrics on it
(average and final error, convergence step: :func:`run_metrics`), the same for a route of an
experiment (:mod:`wag.experiments.loop`) and a recorded drive (:mod:`wag.localizer.run`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from wag.filter import metrics

#: Columns of the per-step table, in order (times in seconds, distances in metres, east/north
#: metres for x/y; ``odometry_*`` is the noisy displacement that led to the step, NaN at step 0;
#: ``true_similarity`` / ``true_rank`` are the similarity of the tile the agent stands in and its
#: 0-based rank in the whole database (:func:`wag.retrieval.ranks_of_true`, the retrieval
#: metrics' rule): how informative the step's measurement was).
STEP_COLUMNS = (
    "step",
    "truth_x",
    "truth_y",
    "estimate_x",
    "estimate_y",
    "error_m",
    "rms_to_truth_m",
    "spread_m",
    "mass_within_m",
    "ess",
    "max_similarity",
    "true_similarity",
    "true_rank",
    "degenerate",
    "resampled",
    "odometry_x",
    "odometry_y",
    "t_similarity_s",
    "t_filter_s",
    "t_metrics_s",
    "fine_on",
    "gate_mass",
    "t_fine_s",
    "max_gap",
)


#: The columns a filter with recovery adds after :data:`STEP_COLUMNS` (:mod:`wag.filter.
#: recovery`): the lost score and the particles injected after the step.
RECOVERY_COLUMNS = ("lost", "injected")

#: The columns that need the truth (NaN in a run without it, e.g. a recorded drive).
TRUTH_COLUMNS = (
    "truth_x",
    "truth_y",
    "error_m",
    "rms_to_truth_m",
    "mass_within_m",
    "true_similarity",
)


def step_table(
    records: Sequence[Any],
    odometry_xy: np.ndarray,
    similarity_s: Sequence[float],
    true_similarity: Sequence[float] | None = None,
    true_rank: Sequence[int] | None = None,
    fine: Sequence[tuple[bool, float, float]] | None = None,
    max_gap: Sequence[float] | None = None,
) -> pd.DataFrame:
    """The per-step table (:data:`STEP_COLUMNS`) of a run's step records, the ``(T - 1, 2)``
    displacements that led to steps 1 to ``T - 1`` and each step's similarity seconds; the true
    tile's similarity and rank when known (:data:`TRUTH_COLUMNS` are NaN without the truth);
    ``(fine_on, gate_mass, t_fine_s)`` per step for a run with a fine stage (else off, NaN, 0);
    ``max_gap`` per step for a run with an approximate ``max(s)`` (else 0)."""
    n = len(records)
    frame = pd.DataFrame(metrics.table(records))
    odo = np.asarray(odometry_xy, dtype=np.float64).reshape(-1, 2)
    odo_cols = np.vstack([np.full((1, 2), np.nan), odo])  # the odometry that led to step t
    frame["odometry_x"], frame["odometry_y"] = odo_cols[:, 0], odo_cols[:, 1]
    frame["true_similarity"] = (
        np.full(n, np.nan) if true_similarity is None else np.asarray(true_similarity, float)
    )
    frame["true_rank"] = np.asarray(
        np.full(n, -1) if true_rank is None else true_rank, dtype=np.int64
    )
    frame["t_similarity_s"] = np.asarray(similarity_s, dtype=np.float64)
    frame["t_filter_s"] = [r.timing_s.get("filter", np.nan) for r in records]
    frame["t_metrics_s"] = [r.timing_s.get("metrics", np.nan) for r in records]
    f = list(fine) if fine is not None else [(False, np.nan, 0.0)] * n
    frame["fine_on"] = np.array([bool(v[0]) for v in f], dtype=bool)
    frame["gate_mass"] = np.array([v[1] for v in f], dtype=np.float64)
    frame["t_fine_s"] = np.array([v[2] for v in f], dtype=np.float64)
    frame["max_gap"] = np.zeros(n) if max_gap is None else np.asarray(max_gap, dtype=np.float64)
    for c in TRUTH_COLUMNS:  # what the filter cannot compute without the truth
        if c not in frame:
            frame[c] = np.nan
    missing = [c for c in STEP_COLUMNS if c not in frame]
    if missing:
        raise RuntimeError(
            f"the filter's per-step table lacks columns {missing}; it has {list(frame.columns)}"
        )
    out = frame[list(STEP_COLUMNS)]
    if any(getattr(r, "lost", None) is not None for r in records):  # a filter with recovery
        out = out.assign(
            lost=[np.nan if r.lost is None else float(r.lost) for r in records],
            injected=np.array([int(r.injected) for r in records], dtype=np.int64),
        )
    return out


def run_metrics(steps: pd.DataFrame, threshold_m: float) -> dict[str, Any]:
    """The paper's metrics of one run from its per-step table: the mean and the last ``error_m``,
    and the convergence step (:func:`wag.filter.metrics.convergence_step`: the first 0-based step
    from which the RMS particle distance to the truth stays within ``threshold_m``, i.e. the number
    of odometry updates before it; ``None`` if it never settles)."""
    from wag.filter.metrics import convergence_step

    err = steps["error_m"].to_numpy(dtype=np.float64)
    conv = convergence_step(steps["rms_to_truth_m"].to_numpy(), threshold_m)
    return {
        "average_error_m": float(err.mean()),
        "final_error_m": float(err[-1]),
        "convergence_step": conv,
        "converged": conv is not None,
        "convergence_threshold_m": float(threshold_m),
        "final_rms_to_truth_m": float(steps["rms_to_truth_m"].iloc[-1]),
        "n_steps": len(steps),
        "degenerate_steps": int(steps["degenerate"].sum()),
        # how informative the measurements were along the route (diagnostics, not the paper's)
        "route_top1": float(np.mean(steps["true_rank"].to_numpy() == 0))
        if "true_rank" in steps
        else None,
        "route_median_rank": float(np.median(steps["true_rank"])) if "true_rank" in steps else None,
        # accuracy once localised (the coarse-to-fine study, wag.filter.fine)
        **precision_metrics(steps, conv),
        **heading_metrics(steps, conv),
    }


#: how many consecutive steps within the threshold count as back (a kidnapped run's recovery)
RECOVERED_STEPS = 3


def kidnap_metrics(steps: pd.DataFrame, kidnap_step: int, threshold_m: float) -> dict[str, Any]:
    """A kidnapped run's recovery (:mod:`wag.world.kidnap`): ``recovery_steps``, the steps from
    the kidnapping (``kidnap_step``) to the first step from which the error stays within
    ``threshold_m`` for :data:`RECOVERED_STEPS` steps (or to the run's end), ``None`` if it never
    does; the error at the kidnapping and just before it; and, for a filter with recovery, the
    largest lost score after it and the particles injected."""
    err = steps["error_m"].to_numpy(dtype=np.float64)
    k = int(kidnap_step)
    within = err <= threshold_m
    back = None
    for t in range(k, len(err)):
        if within[t : t + RECOVERED_STEPS].all():
            back = t - k
            break
    out: dict[str, Any] = {
        "kidnap_step": k,
        "recovery_steps": back,
        "recovered": back is not None,
        "error_before_kidnap_m": float(err[k - 1]) if 0 < k <= len(err) else None,
        "error_at_kidnap_m": float(err[k]) if k < len(err) else None,
    }
    if "lost" in steps:
        lost = steps["lost"].to_numpy(dtype=np.float64)
        out["max_lost_after_kidnap"] = float(np.nanmax(lost[k:])) if k < len(lost) else None
        out["injected_total"] = int(steps["injected"].sum())
    return out


def heading_metrics(steps: pd.DataFrame, conv: int | None) -> dict[str, Any]:
    """A pose filter's heading metrics (none for a planar run): the last step's heading error
    and spread, and the median heading error from the convergence step on (``None`` if it never
    converged), in degrees."""
    if "heading_error_deg" not in steps:
        return {}
    err = steps["heading_error_deg"].to_numpy(dtype=np.float64)
    return {
        "final_heading_error_deg": float(err[-1]),
        "final_heading_spread_deg": float(steps["heading_spread_deg"].iloc[-1]),
        "post_convergence_heading_error_deg": None
        if conv is None
        else float(np.median(err[conv:])),
    }


def precision_metrics(steps: pd.DataFrame, conv: int | None) -> dict[str, Any]:
    """How precise a localised run is, from its per-step table and convergence step:

    * ``post_convergence_error_m``: the median ``error_m`` over the steps from the convergence
      step on (``None`` if it never converged);
    * ``odometry_step_error_m``: the median error of one step's odometry against the true
      displacement, the noise one prediction adds (the floor a filter that re-localised
      perfectly at every step would still pay between two measurements);
    * ``fine_steps``: the steps the coarse-to-fine stage measured (0 without it).
    """
    err = steps["error_m"].to_numpy(dtype=np.float64)
    odo = steps[["odometry_x", "odometry_y"]].to_numpy(dtype=np.float64)[1:]
    true = np.diff(steps[["truth_x", "truth_y"]].to_numpy(dtype=np.float64), axis=0)
    noise = np.hypot(*(odo - true).T) if len(odo) else np.array([np.nan])
    return {
        "post_convergence_error_m": None if conv is None else float(np.median(err[conv:])),
        "odometry_step_error_m": float(np.nanmedian(noise)) if np.isfinite(noise).any() else None,
        "fine_steps": int(steps["fine_on"].sum()) if "fine_on" in steps else 0,
    }
