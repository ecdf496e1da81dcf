"""The per-step record the particle filter hands to its callbacks (metrics, Rerun, tables).

Callbacks follow the :class:`StepCallback` protocol: ``start(meta)`` once before the first step,
``step(record)`` in every step once the particles are weighted and the estimate made, before the
resampling (the record's arrays are then views of the filter's buffers: copy what you keep, never
write into them), ``close(error)`` once at the end (``error`` is the exception that stopped the
run, or ``None``), so a sink can finalise its output even when a run fails. Callbacks run in
order: the metrics collector first, so that later ones find ``record.metrics`` filled.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass
class StepRecord:
    """What one filter step produced.

    Attributes:
        step: 0-based step index (one measurement per step).
        particles_xy: ``(N, 2)`` float32 east/north metres, the weighted particle set of this step
            (after predict and weight, before resampling).
        log_weights: ``(N,)`` float64 normalised log-weights (``logsumexp == 0``), same order.
        estimate_xy: ``(2,)`` float64 weighted mean of the particles.
        ess: effective sample size ``1 / sum(w^2)``.
        similarity: ``(n_tiles,)`` float32 cosine similarity of the step's query against every
            tile (flat tile order of the grid), or ``None``.
        truth_xy: ``(2,)`` float64 true position if known, else ``None``.
        degenerate: ``True`` when every weight was zero or not finite and the step kept the
            predicted particles with uniform weights.
        resampled: whether the step resampled after weighting.
        timing_s: seconds spent per phase: ``predict``, ``weight``, ``estimate``, ``metrics``
            (the metrics collector), ``copy``, ``resample`` and ``filter`` (predict + weight +
            estimate + resample); the last three are added after the callbacks have run.
        extra: anything a caller wants to carry along (e.g. the query panorama).
        metrics: per-step metrics, filled by the step callback
            :class:`wag.filter.metrics.MetricsCollector` (attached by default):
            ``spread_m`` always, ``error_m``, ``rms_to_truth_m``, ``mass_within_m`` when the
            truth is known, plus ``max_similarity``.
        weights: ``(N,)`` float64 normalised linear weights, the very numbers the estimate and
            the resampling use (``exp(log_weights)`` up to rounding): a view of the filter's
            buffer (valid until the next step), ``None`` in the records that ``step()`` returns
            when the filter copies its records.
        headings_deg: ``(N,)`` float32 heading of each particle (a pose filter's,
            :mod:`wag.filter.pose`: degrees clockwise from north, in ``[0, 360)``), same order as
            ``particles_xy``; ``None`` for a filter over position alone.
        estimate_heading_deg: the weighted circular mean heading, degrees in ``[0, 360)``
            (``None`` without headings).
        heading_spread_deg: the circular spread ``sqrt(-2 ln R)`` of the headings about it,
            degrees (``R`` the length of the weighted mean unit vector); ``None`` without headings.
        truth_heading_deg: the true heading, degrees, if known (else ``None``).
        lost: the lost score of :mod:`wag.filter.recovery` in ``[0, 1]`` (``None`` for a
            filter without divergence detection).
        injected: particles the step's sensor resetting put in after the resampling
            (:mod:`wag.filter.recovery`; 0 without it).

    ``ParticleFilter.run(keep="summary")`` stores records whose ``particles_xy`` is ``(0, 2)`` and
    ``log_weights`` ``(0,)`` (empty arrays) and whose ``similarity`` and ``weights`` are
    ``None``; callbacks always see full records.
    """

    step: int
    particles_xy: np.ndarray
    log_weights: np.ndarray
    estimate_xy: np.ndarray
    ess: float
    similarity: np.ndarray | None = None
    truth_xy: np.ndarray | None = None
    degenerate: bool = False
    resampled: bool = True
    timing_s: dict[str, float] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, float] = field(default_factory=dict)
    weights: np.ndarray | None = None
    headings_deg: np.ndarray | None = None
    estimate_heading_deg: float | None = None
    heading_spread_deg: float | None = None
    truth_heading_deg: float | None = None
    lost: float | None = None
    injected: int = 0


_EMPTY_XY = np.empty((0, 2), dtype=np.float32)
_EMPTY_W = np.empty(0, dtype=np.float64)


def summary_record(rec: StepRecord) -> StepRecord:
    """``rec`` without its arrays (particles, log-weights, weights, headings, similarity,
    extras): the estimate (heading included), ESS, metrics and timings, what a run keeps of each
    step (``keep="summary"``)."""
    return StepRecord(
        step=rec.step,
        particles_xy=_EMPTY_XY,
        log_weights=_EMPTY_W,
        estimate_xy=rec.estimate_xy,
        ess=rec.ess,
        truth_xy=rec.truth_xy,
        degenerate=rec.degenerate,
        resampled=rec.resampled,
        timing_s=rec.timing_s,
        metrics=rec.metrics,
        estimate_heading_deg=rec.estimate_heading_deg,
        heading_spread_deg=rec.heading_spread_deg,
        truth_heading_deg=rec.truth_heading_deg,
        lost=rec.lost,
        injected=rec.injected,
    )


class RecordLog:
    """The summaries of a long run's step records (:func:`summary_record`) in preallocated
    arrays, so that a drive of hours keeps a flat memory: about 30 numbers a step, where a kept
    record costs about 2 kB of Python objects (a 10,000-step drive: 19 MB). Iterating gives
    summary records again, one at a time and built on the fly, so whatever reads a list of
    records (:func:`wag.filter.metrics.table`, :func:`wag.filter.steps.step_table`) reads this.

    Args:
        n: the most steps the run can take (the drive's length).
    """

    _SCALARS = (
        "ess",
        "lost",
        "estimate_heading_deg",
        "heading_spread_deg",
        "truth_heading_deg",
    )

    def __init__(self, n: int) -> None:
        self.n, self._k = int(n), 0
        self._step = np.zeros(self.n, dtype=np.int64)
        self._xy = np.zeros((self.n, 2), dtype=np.float64)
        self._truth = np.full((self.n, 3), np.nan)  # x, y (and a pose filter's heading)
        self._truth_len = np.zeros(self.n, dtype=np.int8)  # 0: no truth
        self._flags = np.zeros((self.n, 2), dtype=bool)  # degenerate, resampled
        self._injected = np.zeros(self.n, dtype=np.int64)
        self._f = {name: np.full(self.n, np.nan) for name in self._SCALARS}
        self._none = {name: np.ones(self.n, dtype=bool) for name in self._SCALARS}
        self._metrics: dict[str, np.ndarray] = {}  # NaN where a step lacks the metric
        self._timing: dict[str, np.ndarray] = {}

    def __len__(self) -> int:
        return self._k

    def append(self, rec: StepRecord) -> None:
        """Keep the summary of one step's record."""
        k = self._k
        if k >= self.n:
            raise IndexError(f"RecordLog holds {self.n} steps; this is step {k + 1}")
        self._step[k] = rec.step
        self._xy[k] = np.asarray(rec.estimate_xy, dtype=np.float64).reshape(2)
        if rec.truth_xy is not None:
            truth = np.asarray(rec.truth_xy, dtype=np.float64).reshape(-1)
            self._truth[k, : len(truth)] = truth
            self._truth_len[k] = len(truth)
        self._flags[k] = (rec.degenerate, rec.resampled)
        self._injected[k] = rec.injected
        for name in self._SCALARS:
            v = getattr(rec, name)
            self._none[name][k] = v is None
            if v is not None:
                self._f[name][k] = float(v)
        for store, values in ((self._metrics, rec.metrics), (self._timing, rec.timing_s)):
            for key, v in values.items():
                if key not in store:
                    store[key] = np.full(self.n, np.nan)
                store[key][k] = float(v)
        self._k += 1

    def __getitem__(self, k: int) -> StepRecord:
        if not -self._k <= k < self._k:
            raise IndexError(f"step {k} of {self._k}")
        k %= self._k

        def scalar(name: str) -> float | None:
            return None if self._none[name][k] else float(self._f[name][k])

        def present(store: dict[str, np.ndarray]) -> dict[str, float]:
            return {key: float(v[k]) for key, v in store.items() if not np.isnan(v[k])}

        degenerate, resampled = (bool(v) for v in self._flags[k])
        m = int(self._truth_len[k])
        return StepRecord(
            step=int(self._step[k]),
            particles_xy=_EMPTY_XY,
            log_weights=_EMPTY_W,
            estimate_xy=self._xy[k].copy(),
            ess=float(self._f["ess"][k]),
            truth_xy=self._truth[k, :m].copy() if m else None,
            degenerate=degenerate,
            resampled=resampled,
            timing_s=present(self._timing),
            metrics=present(self._metrics),
            estimate_heading_deg=scalar("estimate_heading_deg"),
            heading_spread_deg=scalar("heading_spread_deg"),
            truth_heading_deg=scalar("truth_heading_deg"),
            lost=scalar("lost"),
            injected=int(self._injected[k]),
        )

    def __iter__(self) -> Any:
        return (self[k] for k in range(self._k))


class StepCallback(Protocol):
    def start(self, meta: dict[str, Any]) -> None: ...

    def step(self, record: StepRecord) -> None: ...

    def close(self, error: BaseException | None) -> None: ...
