"""Localization metrics of a particle filter run (paper, Section RESULTS).

* error: distance from the truth to the estimate (the weighted mean of the particles);
* RMS distance of the particles to the truth, ``sqrt(sum_k w_k |x_k - x_true|^2)``: the paper's
  convergence curve (Fig. mse_conv, "mean squared error of the particle locations");
* spread about the estimate, ``sqrt(sum_k w_k |x_k - x_hat|^2)`` (needs no truth);
* probability mass within a radius (one tile size) of the truth;
* convergence step: the first 0-based step ``t`` such that the RMS distance stays at or under the
  threshold (the tile size) at every step from ``t`` to the end; ``None`` if it never settles.
  Step 0 is the first measurement, so ``t`` is also the number of odometry updates before it.

All functions are pure and take normalised ``log_weights`` as in :class:`StepRecord`.
:class:`MetricsCollector` is the step callback that fills ``record.metrics`` during a run.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wag.filter.record import StepRecord


def _weights(log_weights: np.ndarray) -> np.ndarray:
    w = np.exp(np.asarray(log_weights, dtype=np.float64))
    s = w.sum()
    if not np.isfinite(s) or s <= 0:
        raise ValueError("log_weights must hold at least one finite value")
    return w / s


def _sq_dist(particles_xy: np.ndarray, point_xy: np.ndarray) -> np.ndarray:
    """``(N,)`` squared distances of ``(N, 2)`` particles to a ``(2,)`` point (float32 particles
    stay float32: a contiguous complex64 pass instead of strided column arithmetic)."""
    p = np.asarray(particles_xy)
    c = np.asarray(point_xy, dtype=np.float64).reshape(2)
    if p.dtype == np.float32 and p.flags.c_contiguous and p.ndim == 2 and p.shape[1] == 2:
        d = p.view(np.complex64)[:, 0] - np.complex64(complex(c[0], c[1]))
        f = d.view(np.float32)
        np.multiply(f, f, out=f)
        return f[0::2] + f[1::2]
    p = p.astype(np.float64)
    return (p[:, 0] - c[0]) ** 2 + (p[:, 1] - c[1]) ** 2


def _wsum(weights: np.ndarray, values: np.ndarray) -> float:
    """``sum(w * v)`` without BLAS (a threaded ``ddot`` spins against the similarity's threads)."""
    return float(np.multiply(weights, values, dtype=np.float64).sum())


def error_m(estimate_xy: np.ndarray, truth_xy: np.ndarray) -> np.ndarray | float:
    """Distance in metres from truth to estimate; ``(2,)`` -> float, ``(T, 2)`` -> ``(T,)``."""
    e = np.asarray(estimate_xy, dtype=np.float64)
    t = np.asarray(truth_xy, dtype=np.float64)
    d = np.hypot(e[..., 0] - t[..., 0], e[..., 1] - t[..., 1])
    return float(d) if d.ndim == 0 else d


def rms_to_truth_m(
    particles_xy: np.ndarray, log_weights: np.ndarray, truth_xy: np.ndarray
) -> float:
    """Weighted RMS distance of ``(N, 2)`` particles to the ``(2,)`` truth, metres."""
    return float(np.sqrt(_wsum(_weights(log_weights), _sq_dist(particles_xy, truth_xy))))


def spread_m(
    particles_xy: np.ndarray, log_weights: np.ndarray, estimate_xy: np.ndarray | None = None
) -> float:
    """Weighted RMS distance of the particles about the estimate (default: their weighted mean)."""
    w = _weights(log_weights)
    if estimate_xy is None:
        estimate_xy = w @ np.asarray(particles_xy, dtype=np.float64)
    return float(np.sqrt(_wsum(w, _sq_dist(particles_xy, estimate_xy))))


def mass_within_m(
    particles_xy: np.ndarray, log_weights: np.ndarray, truth_xy: np.ndarray, radius_m: float
) -> float:
    """Probability mass of the particles within ``radius_m`` metres (inclusive) of the truth."""
    return mass_within(particles_xy, _weights(log_weights), truth_xy, radius_m)


def mass_within(
    particles_xy: np.ndarray, weights: np.ndarray, point_xy: np.ndarray, radius_m: float
) -> float:
    """``sum(w_k)`` over the ``(N, 2)`` particles within ``radius_m`` metres (inclusive) of the
    ``(2,)`` point, from normalised linear ``weights`` (what :func:`step_metrics` and
    :meth:`wag.localizer.Estimate.mass_within` report)."""
    d2 = _sq_dist(particles_xy, point_xy)
    return _wsum(weights, d2 <= d2.dtype.type(float(radius_m) ** 2))


def convergence_step(rms_m: Sequence[float] | np.ndarray, threshold_m: float) -> int | None:
    """First 0-based step from which ``rms_m`` stays ``<= threshold_m`` to the end; ``None`` if the
    last value is above it (or the sequence is empty)."""
    r = np.asarray(rms_m, dtype=np.float64)
    if r.size == 0 or not r[-1] <= threshold_m:
        return None
    above = np.flatnonzero(~(r <= threshold_m))
    return 0 if above.size == 0 else int(above[-1]) + 1


def step_metrics(
    particles_xy: np.ndarray,
    weights: np.ndarray,
    estimate_xy: np.ndarray,
    truth_xy: np.ndarray | None,
    radius_m: float,
) -> dict[str, float]:
    """Metrics of one step from ``(N, 2)`` particles and their ``(N,)`` normalised linear
    ``weights`` (the filter's fast path): ``spread_m``, and with a ``(2,)`` truth ``error_m``,
    ``rms_to_truth_m`` and ``mass_within_m`` (within ``radius_m`` metres, inclusive)."""
    out = {"spread_m": float(np.sqrt(_wsum(weights, _sq_dist(particles_xy, estimate_xy))))}
    if truth_xy is not None:
        d2 = _sq_dist(particles_xy, truth_xy)
        out["error_m"] = error_m(estimate_xy, truth_xy)
        out["rms_to_truth_m"] = float(np.sqrt(_wsum(weights, d2)))
        out["mass_within_m"] = _wsum(weights, d2 <= d2.dtype.type(float(radius_m) ** 2))
    return out


class MetricsCollector:
    """Step callback that fills ``record.metrics`` with :func:`step_metrics` (radius
    ``radius_m``, the tile size) and ``max_similarity``, and ``record.timing_s["metrics"]``.

    It uses the record's linear ``weights`` (the filter's own), else ``exp(log_weights)``.
    ``ParticleFilter(compute_metrics=True)`` (the default) puts one first among its callbacks,
    so that the callbacks after it (Rerun logging) find the metrics in the record.
    """

    def __init__(self, radius_m: float) -> None:
        self.radius_m = float(radius_m)

    def start(self, meta: dict[str, Any]) -> None:
        pass

    def step(self, record: StepRecord) -> None:
        t0 = time.perf_counter()
        w = record.weights if record.weights is not None else _weights(record.log_weights)
        m = step_metrics(record.particles_xy, w, record.estimate_xy, record.truth_xy, self.radius_m)
        if record.similarity is not None:
            m["max_similarity"] = float(np.max(record.similarity))
        record.metrics.update(m)
        record.timing_s["metrics"] = time.perf_counter() - t0

    def close(self, error: BaseException | None) -> None:
        pass


def table(records: Sequence[StepRecord]) -> dict[str, np.ndarray]:
    """Per-step table (column name -> ``(T,)`` array) from records: step, ess, estimate x/y,
    degenerate, resampled and every metric in ``record.metrics`` (NaN where a step lacks it)."""
    keys: list[str] = []
    for r in records:
        keys += [k for k in r.metrics if k not in keys]
    cols: dict[str, np.ndarray] = {
        "step": np.array([r.step for r in records], dtype=np.int64),
        "ess": np.array([r.ess for r in records], dtype=np.float64),
        "estimate_x": np.array([r.estimate_xy[0] for r in records], dtype=np.float64),
        "estimate_y": np.array([r.estimate_xy[1] for r in records], dtype=np.float64),
        "degenerate": np.array([r.degenerate for r in records], dtype=bool),
        "resampled": np.array([r.resampled for r in records], dtype=bool),
    }
    for k in keys:
        cols[k] = np.array([r.metrics.get(k, np.nan) for r in records], dtype=np.float64)
    return cols


def summarize(
    records: Sequence[StepRecord] | Mapping[str, Any], tile_m: float | None = None
) -> dict[str, Any]:
    """Run summary from records or a per-step table (as :func:`table` makes, or a DataFrame).

    Returns a dict: ``n_steps``, ``avg_error_m`` and ``final_error_m`` (NaN without truth),
    ``final_rms_m``, ``convergence_step`` (``None`` if not converged or without ``tile_m``),
    ``final_spread_m``, ``min_ess``, ``n_degenerate``. ``tile_m`` is the convergence threshold
    (the paper: the tile size, 60 m in Chicago).
    """
    t = (
        table(records)
        if isinstance(records, Sequence)
        else {k: np.asarray(records[k]) for k in records.keys()}
    )
    n = len(t["step"])
    nan = float("nan")

    def col(name: str) -> np.ndarray:
        return np.asarray(t[name], dtype=np.float64) if name in t else np.full(n, np.nan)

    err, rms, spread = col("error_m"), col("rms_to_truth_m"), col("spread_m")
    return {
        "n_steps": n,
        "avg_error_m": float(np.mean(err)) if n else nan,
        "final_error_m": float(err[-1]) if n else nan,
        "final_rms_m": float(rms[-1]) if n else nan,
        "convergence_step": convergence_step(rms, tile_m) if tile_m is not None and n else None,
        "final_spread_m": float(spread[-1]) if n else nan,
        "min_ess": float(np.min(t["ess"])) if n and "ess" in t else nan,
        "n_degenerate": int(np.sum(t["degenerate"])) if "degenerate" in t else 0,
    }
