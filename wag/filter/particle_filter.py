"""Particle filter over 2-D position (east/north metres) on a tile grid.

A step is: predict with odometry (:class:`MotionModel`), weight with a measurement model on the
step's similarity vector (:mod:`wag.filter.measurement`), estimate (weighted mean), resample
(:mod:`wag.filter.resampling`), every step (the paper) or when the effective sample size falls
under ``ess_threshold * N``. Weights are kept as normalised log-weights. The first measurement has
no odometry before it: step 0 weights and resamples the initial cloud.

:meth:`ParticleFilter.step` (the shared step of :class:`wag.filter.base.BayesFilter`) reads like
the maths (as ``SMC.__next__`` in the ``particles`` library): ``_predict``, ``_weight``,
``_estimate``, then the callbacks, then ``_resample``. Each step returns a :class:`StepRecord`.
The callbacks (collectors: the metrics, :class:`wag.filter.metrics.MetricsCollector`, attached
by default; Rerun logging) follow :class:`StepCallback`: ``start(meta)`` before the first step,
``step(record)`` in every step once the particles are weighted (before resampling, as particles'
collectors), ``close(error)`` at the end, also when the run raises.

If every weight is zero or not finite (every particle off the map, or a NaN log-likelihood from a
custom model), the step keeps the predicted particles with uniform weights, sets
``record.degenerate`` and the run goes on. The built-in measurement models refuse a NaN or
infinite similarity with a ``ValueError`` instead (a broken embedding, not a filter state).

Performance (100,000 particles): all per-step buffers are preallocated, particles are float32,
odometry noise is float32 Box-Muller, the measurement model evaluates each tile once and the
particles gather it, systematic resampling is an O(N) merge (no binary search).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from wag.filter.base import (  # noqa: F401  (SimilaritySource: re-exported)
    F32_MAX,
    BayesFilter,
    SimilaritySource,
    check_models,
    finite_xy,
    is_lazy,
)
from wag.filter.cells import filter_bytes
from wag.filter.fine import FineMeasurement
from wag.filter.measurement import MeasurementModel, as_similarity, finite_max
from wag.filter.motion import MotionModel
from wag.filter.record import StepCallback, StepRecord
from wag.filter.recovery import (
    LostDetector,
    Recovery,
    draw_in_tiles,
    log_mean_exp,
    top_cells,
)
from wag.filter.resampling import Workspace, get_resampler
from wag.geo import TileGrid
from wag.memory import too_big

#: How the weight step evaluates the measurement model (see :class:`ParticleFilter`).
LIKELIHOOD_MODES = ("auto", "table", "particles")


class ParticleFilter(BayesFilter):
    """Particle filter over east/north position on ``grid``.

    Args:
        grid: the tile grid the similarity vectors refer to (flat tile order ``i * cols + j``).
        measurement: a measurement model (``GaussianModel`` or ``ExponentialModel``).
        motion: the motion model (default 2 % odometry noise).
        n_particles: number of particles ``N``.
        resampler: name of a scheme in :data:`wag.filter.RESAMPLERS`.
        ess_threshold: ``None`` resamples every step (the paper); a fraction in ``(0, 1]``
            resamples only when ``ESS < ess_threshold * N``.
        rng: the explicit seeded generator, ``np.random.default_rng(seed)``; every draw uses it.
        callbacks: step callbacks (see :class:`StepCallback`).
        compute_metrics: put a :class:`~wag.filter.metrics.MetricsCollector` first among the
            callbacks: it fills ``record.metrics`` (spread, and error / RMS / mass within one
            tile of the truth when the truth is given); about 0.5 ms per step at ``N = 100,000``.
        copy_records: the records that ``step()`` returns own copies of the particles and
            log-weights (safe). With ``False`` they are views of the filter's buffers, valid only
            until the next ``step()`` (the log-weights only until the resampling). Callbacks
            always see views, valid while they run: they must copy what they keep, and never
            write into them.
        likelihood: how the weight step evaluates the measurement model. ``"table"``: over
            every tile, then gathered per particle; ``"particles"``: only at the particles'
            tiles (one pass over ``s`` for its maximum, then ``N`` values: what a metro- or
            country-sized map needs, where the table would cost more than the particles);
            ``"auto"`` (default): ``"particles"`` when the grid has more than twice as many
            tiles as particles. Both give the same weights, bit for bit.
        recovery: divergence detection and sensor resetting (:class:`wag.filter.recovery.
            Recovery`): each record then carries the lost score, and a lost filter draws some
            particles from the measurement after resampling. ``None`` (the paper): neither.
    """

    def __init__(
        self,
        grid: TileGrid,
        measurement: MeasurementModel,
        motion: MotionModel | None = None,
        n_particles: int = 100_000,
        resampler: str = "systematic",
        ess_threshold: float | None = None,
        rng: np.random.Generator | None = None,
        callbacks: Sequence[StepCallback] = (),
        compute_metrics: bool = True,
        copy_records: bool = True,
        likelihood: str = "auto",
        recovery: Recovery | None = None,
    ) -> None:
        if likelihood not in LIKELIHOOD_MODES:
            raise ValueError(f"likelihood must be one of {LIKELIHOOD_MODES}; got {likelihood!r}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(
                "ParticleFilter needs an explicit generator: pass rng=np.random.default_rng(seed)"
            )
        check_models(grid, measurement, motion, " (GaussianModel or ExponentialModel)")
        n = _check_n_particles(n_particles)
        _check_ess_threshold(ess_threshold)
        super().__init__(grid, measurement, motion, callbacks, compute_metrics, copy_records)
        self.n = n
        self.resampler_name = resampler
        self._resample_parents = get_resampler(resampler)
        self.ess_threshold = ess_threshold
        self.rng = rng
        self.likelihood = _likelihood_mode(likelihood, measurement, grid.n_tiles, n)
        self._allocate(n)
        self._uniform_logw = True  # log-weights are exactly uniform (after resampling or init)
        self.recovery = recovery
        self.detector = None if recovery is None else LostDetector(recovery)
        self._n_inject = 0  # the particles this step's _recover puts in

    def _allocate(self, n: int) -> None:
        """The per-step buffers of ``n`` particles (and the table of ``likelihood="table"``)."""
        # particle buffers: resampling gathers from _p into _q, then they swap
        self._p = np.empty((n, 2), dtype=np.float32)
        self._q = np.empty((n, 2), dtype=np.float32)
        self._noise = np.empty((n, 2), dtype=np.float32)
        self._noise_work = np.empty((n, 2), dtype=np.float32)
        self._uv = np.empty((n, 2), dtype=np.float32)
        self._ok2 = np.empty((n, 2), dtype=bool)
        self._lt2 = np.empty((n, 2), dtype=bool)
        self._inside = np.empty(n, dtype=bool)
        self._idx = np.empty(n, dtype=np.int64)
        # the table: one value per tile, then -inf for the particles off the grid
        tiles = self.grid.n_tiles + 1 if self.likelihood == "table" else 0
        self._table = np.empty(tiles, np.float64)
        self._off = np.empty(n, dtype=bool)
        self._vals = np.empty(n, dtype=np.float32)
        self._ll = np.empty(n, dtype=np.float64)
        self._w = np.empty(n, dtype=np.float64)
        self._w32 = np.empty(n, dtype=np.float32)
        self._c64 = np.empty(n, dtype=np.complex64)
        self._logw = np.full(n, -math.log(n), dtype=np.float64)
        self._parents = np.empty(n, dtype=np.int64)
        self._work = Workspace(n)

    @property
    def table_nbytes(self) -> int:
        """Bytes of the per-tile likelihood table (``likelihood="table"``; 0 without one)."""
        return self._table.nbytes

    # -- initialisation -------------------------------------------------------------------
    def _reset(self) -> None:
        self._logw.fill(-math.log(self.n))
        self._uniform_logw = True
        if self.detector is not None:
            self.detector.reset()
        self._initialised = True
        self.t = 0

    def init_gaussian(self, mean_xy: np.ndarray, sigma_m: float) -> None:
        """Particles ``~ N(mean_xy, sigma_m^2 I)``: ``mean_xy`` ``(2,)`` finite metres, ``sigma_m``
        finite metres ``>= 0`` per axis."""
        mean = finite_xy(mean_xy, "mean_xy", (2,))
        if isinstance(sigma_m, bool) or not isinstance(sigma_m, numbers.Real):
            raise ValueError(f"sigma_m must be a number of metres >= 0; got {sigma_m!r}")
        if not (0 <= sigma_m < F32_MAX):
            raise ValueError(f"sigma_m must be a finite number of metres >= 0; got {sigma_m!r}")
        self._p[:] = mean + float(sigma_m) * self.rng.standard_normal((self.n, 2))
        self._reset()

    def init_at(self, xy: np.ndarray) -> None:
        """Every particle exactly at ``xy`` ``(2,)`` metres (the paper's Singapore start)."""
        self._p[:] = finite_xy(xy, "xy", (2,))
        self._reset()

    def init_uniform(self) -> None:
        """Particles uniform over the grid's extent."""
        x0, y0, x1, y1 = self.grid.bounds
        self._p[:] = self.rng.uniform((x0, y0), (x1, y1), size=(self.n, 2))
        self._reset()

    def init_particles(self, particles_xy: np.ndarray) -> None:
        """Start from given ``(N, 2)`` finite particles (east/north metres), uniform weights."""
        self._p[:] = finite_xy(particles_xy, "particles_xy", (self.n, 2))
        self._reset()

    @property
    def particles_xy(self) -> np.ndarray:
        """Current ``(N, 2) float32`` particles (a view: copy to keep)."""
        return self._p

    @property
    def log_weights(self) -> np.ndarray:
        """Current ``(N,) float64`` normalised log-weights (a view: copy to keep)."""
        return self._logw

    # -- one step -------------------------------------------------------------------------
    def tile_index(self, particles_xy: np.ndarray | None = None) -> np.ndarray:
        """``(N,) int64`` flat tile index of each particle, ``-1`` off the grid (float32 arithmetic,
        same half-open cells as :meth:`TileGrid.index_of_xy`). Returns an internal buffer.

        The ``(N, 2)`` float32 particles are handled as ``(N,)`` complex64 ``x + i y`` so that every
        pass is contiguous: ``conj(z - (x_min + i y_max)) / W`` is ``u + i v`` with
        ``u = (x - x_min) / W`` and ``v = (y_max - y) / W``; after ``floor``, the real part of
        ``(u + i v)(1 - i cols)`` is the flat index ``v cols + u`` (exact: integers below 2^24).
        """
        p = (
            self._p
            if particles_xy is None
            else np.ascontiguousarray(particles_xy, dtype=np.float32)
        )
        if p.shape != (self.n, 2):
            raise ValueError(f"particles_xy must have shape ({self.n}, 2); got {p.shape}")
        g = self.grid
        x_min, _, _, y_max = g.bounds
        b, bc = self._uv, self._uv.view(np.complex64)[:, 0]
        ok2, lt2, inside, idx = self._ok2, self._lt2, self._inside, self._idx
        np.subtract(p.view(np.complex64)[:, 0], np.complex64(complex(x_min, y_max)), out=bc)
        np.conjugate(bc, out=bc)
        np.divide(
            b, np.float32(g.tile_m), out=b
        )  # a division keeps exact edges exact (k W / W = k)
        np.floor(b, out=b)
        np.greater_equal(b, 0, out=ok2)
        np.less(b[:, 0], g.cols, out=lt2[:, 0])
        np.less(b[:, 1], g.rows, out=lt2[:, 1])
        np.logical_and(ok2, lt2, out=ok2)
        np.equal(ok2.view(np.uint16)[:, 0], 0x0101, out=inside)  # both axes in range
        np.multiply(bc, np.complex64(complex(1.0, -g.cols)), out=bc)
        np.copyto(idx, b[:, 0], casting="unsafe")
        # off the grid -> -1 without boolean indexing: (idx + 1) * inside - 1
        idx += 1
        np.multiply(idx, inside, out=idx)
        idx -= 1
        return idx

    def _start_info(self) -> dict[str, Any]:
        return {
            "n_particles": self.n,
            "grid": self.grid.to_dict(),
            "measurement": repr(self.measurement),
            "motion": repr(self.motion),
            "resampler": self.resampler_name,
            "ess_threshold": self.ess_threshold,
        }

    def _predict(self, odometry_xy: np.ndarray) -> float:
        """Move the particles in place by the ``(2,)`` odometry plus noise (the motion model);
        returns 0: no mass leaves (a particle off the map stays, weighing nothing)."""
        self.motion.predict(self._p, odometry_xy, self.rng, self._noise, self._noise_work)
        return 0.0

    def _weight(self, s: np.ndarray, fine: FineMeasurement | None = None) -> bool:
        """Multiply the weights by the likelihood of ``s`` (:meth:`_log_likelihood`, and of the
        fine measurement) and normalise (``_w`` linear, ``_logw`` log). Returns ``True``
        (degenerate) when every weight is zero or not finite: the weights are then made
        uniform."""
        ll = self._log_likelihood(s)
        if fine is not None:
            ll += self._fine_log_likelihood(fine)
        if not self._uniform_logw:
            ll += self._logw
        uniform = -math.log(self.n) if self._uniform_logw else 0.0
        log_w_avg = self._normalise(ll)  # log sum_i w_i p(z | x_i), the prior's weights w_i
        self._n_inject = 0
        if self.detector is not None:  # -inf: no particle supports the measurement at all
            self._detect(s, log_w_avg + uniform)
        return log_w_avg == -math.inf

    def _fine_log_likelihood(self, fine: FineMeasurement) -> np.ndarray:
        """``(N,)`` fine log-likelihood at the particles (:mod:`wag.filter.fine`)."""
        return fine.log_likelihood_xy(self._p)

    def _normalise(self, ll: np.ndarray) -> float:
        """Normalise the unnormalised log-weights ``ll`` into ``_w`` (linear) and ``_logw``;
        return the log of their sum (``-inf`` when every weight is zero or not finite: the
        weights are then made uniform, a degenerate step)."""
        m = float(ll.max())
        if not math.isfinite(m):
            self._set_uniform()
            return -math.inf
        w = self._w
        np.subtract(ll, m, out=w)
        np.exp(w, out=w)  # a NaN (none unless the model produced one) makes the total NaN
        total = float(w.sum())
        if not (math.isfinite(total) and total > 0):
            self._set_uniform()
            return -math.inf
        w *= 1.0 / total
        np.subtract(ll, m + math.log(total), out=self._logw)
        return m + math.log(total)

    def _detect(self, s: Any, log_w_avg: float) -> None:
        """The lost score of this step's evidence (:mod:`wag.filter.recovery`: the belief's
        ``log_w_avg`` against the whole map's), and how many particles to inject."""
        assert self.detector is not None and self.recovery is not None
        log_w_uni = self._uniform_evidence(s)
        if math.isnan(log_w_uni):  # no full similarity (an approximate max search): no score
            self._n_inject = 0
            return
        lost = self.detector.update(log_w_avg, log_w_uni)
        self._n_inject = int(round(self.recovery.fraction(lost) * self.n))

    def _uniform_evidence(self, s: Any) -> float:
        """``log w_uni``: the log mean likelihood of the step's similarity over every tile (a
        pose filter's: every (tile, bin) cell), from the table when the step made one; NaN for
        a lazy similarity without its full array."""
        if is_lazy(s):
            s = getattr(s, "full", None)
            if s is None:
                return math.nan
        n = int(np.size(s))
        if self.likelihood == "table" and self._table.size >= n:
            return log_mean_exp(self._table[:n])
        return log_mean_exp(self.measurement.tile_log_likelihood(np.asarray(s).reshape(-1)))

    def _log_likelihood(self, s: Any) -> np.ndarray:
        """``(N,)`` log-likelihood of the step's similarity at each particle (``-inf`` off the
        grid), in the buffer ``_ll``: a subclass over other states (the pose filter) replaces
        this, and keeps the normalisation of :meth:`_weight`."""
        if self.likelihood == "table":
            table = self._table
            self.measurement.tile_log_likelihood(s, out=table[:-1])
            table[-1] = -np.inf
            ll = np.take(table, self.tile_index(), out=self._ll)
        else:  # only the particles' tiles; index -1 (off the grid) reads a value, then -inf
            idx = self.tile_index()
            if is_lazy(s):  # scored here, only where the particles are
                vals, s_max = s.at(idx), s.s_max
            else:
                s = as_similarity(s)
                out = self._vals if s.dtype == np.float32 else None
                vals, s_max = np.take(s, idx, out=out), finite_max(s)
            ll = self.measurement.values_log_likelihood(vals, s_max, out=self._ll)
            np.logical_not(self._inside, out=self._off)
            np.copyto(ll, -np.inf, where=self._off)
        return ll

    def _set_uniform(self) -> None:
        """Uniform weights, linear and log (the fallback when every weight is zero)."""
        self._w.fill(1.0 / self.n)
        self._logw.fill(-math.log(self.n))

    def _estimate(self) -> tuple[np.ndarray, float]:
        """``(2,)`` float64 weighted mean of the particles and the ESS ``1 / sum(w^2)``."""
        # no BLAS here: a threaded ddot/sgemv spins against the other threads of the process
        # nor strided mixed-dtype loops: (N, 2) float32 viewed as (N,) complex64 times float32
        # weights, pairwise-summed (relative error ~ 6e-8 log2 N: about 1 mm at 1 km)
        w = self._w
        np.copyto(self._w32, w, casting="same_kind")
        z = np.multiply(self._p.view(np.complex64)[:, 0], self._w32, out=self._c64)
        zs = complex(z.sum())
        buf = self._work.f64b
        np.multiply(w, w, out=buf)
        return np.array([zs.real, zs.imag], dtype=np.float64), 1.0 / float(buf.sum())

    def _record(
        self,
        s: Any,
        estimate: tuple[np.ndarray, float],
        degenerate: bool,
        lost: float,
        truth_xy: np.ndarray | None,
        extra: dict[str, Any] | None,
        timing_s: dict[str, float],
    ) -> StepRecord:
        """The weighted cloud (views of the buffers), the estimate and whether to resample."""
        estimate_xy, ess = estimate
        return StepRecord(
            step=self.t,
            particles_xy=self._p,
            log_weights=self._logw,
            estimate_xy=estimate_xy,
            ess=ess,
            similarity=getattr(s, "full", None) if is_lazy(s) else s,
            truth_xy=truth_xy,
            degenerate=degenerate,
            # an injection follows a resampling (the injected particles take its uniform weight)
            resampled=self._resample_due(ess) or self._n_inject > 0,
            timing_s=timing_s,
            extra=dict(extra or {}),
            weights=self._w,
            lost=None if self.detector is None else self.detector.lost,
            injected=self._n_inject,
        )

    def _keep(self, rec: StepRecord) -> None:
        """Give ``rec`` its own copies of the particles and log-weights (resampling is about to
        overwrite the log-weights) and drop its view of the linear weights."""
        rec.particles_xy, rec.log_weights, rec.weights = self._p.copy(), self._logw.copy(), None

    def _resample_due(self, ess: float) -> bool:
        """Every step (``ess_threshold`` None, the paper), or when ``ess < ess_threshold * N``."""
        return self.ess_threshold is None or ess < self.ess_threshold * self.n

    def _resample(self, rec: StepRecord) -> None:
        """Resample the particles if ``rec.resampled`` (weights then uniform), else carry the
        weights."""
        if not rec.resampled:
            self._uniform_logw = False
            return
        parents = self._resample_parents(self._w, self.rng, out=self._parents, work=self._work)
        np.take(self._p, parents, axis=0, out=self._q)
        self._p, self._q = self._q, self._p
        self._logw.fill(-math.log(self.n))
        self._uniform_logw = True

    def _recover(self, rec: StepRecord) -> None:
        """Sensor resetting (:mod:`wag.filter.recovery`): replace ``rec.injected`` particles,
        drawn without replacement, by draws from this step's measurement (its ``top_tiles``
        best cells, each with probability proportional to its likelihood, a point uniform in
        it). The weights are uniform here (the step resampled)."""
        k = rec.injected
        if k <= 0 or self.recovery is None:
            return
        s = rec.similarity
        if s is None:  # a lazy similarity without its full array: nothing to draw from
            rec.injected = 0
            return
        flat = np.asarray(s, dtype=np.float32).reshape(-1)
        ll = self.measurement.tile_log_likelihood(flat)
        cells, p = top_cells(ll, self.recovery.top_tiles)
        slots = self.rng.choice(self.n, size=k, replace=False)
        self._place(slots, cells, p)
        if self.detector is not None:
            self.detector.absorbed(k / self.n)

    def _place(self, slots: np.ndarray, cells: np.ndarray, p: np.ndarray) -> None:
        """Put particles ``slots`` at points drawn in tiles ``cells`` with probabilities ``p``
        (a pose filter also draws their headings in its cells' bins)."""
        xy, _ = draw_in_tiles(self.grid, cells, p, len(slots), self.rng)
        self._p[slots] = xy


def _check_n_particles(n_particles: Any) -> int:
    """``n_particles`` as an int: a whole number >= 1 whose buffers fit in memory."""
    if (
        isinstance(n_particles, bool)
        or not isinstance(n_particles, numbers.Integral)
        or n_particles < 1
    ):
        raise ValueError(f"n_particles must be a whole number >= 1; got {n_particles!r}")
    why = too_big(filter_bytes(n_particles))
    if why:
        raise ValueError(f"n_particles={n_particles}: {why}; use fewer particles")
    return int(n_particles)


def _check_ess_threshold(ess_threshold: float | None) -> None:
    """``None`` (resample every step) or a fraction in ``(0, 1]``."""
    if ess_threshold is not None and not 0 < ess_threshold <= 1:
        raise ValueError(
            "ess_threshold must be None (resample every step) or a fraction in (0, 1]; "
            f"got {ess_threshold}"
        )


def _likelihood_mode(
    likelihood: str, measurement: MeasurementModel, n_tiles: int, n_particles: int
) -> str:
    """``"table"`` or ``"particles"``, the weight step's mode (``"auto"`` chosen by size)."""
    # a model that defines only tile_log_likelihood (no values_log_likelihood) needs the table
    per_value = (
        type(measurement).values_log_likelihood is not MeasurementModel.values_log_likelihood
    )
    if likelihood == "particles" and not per_value:
        raise ValueError(
            f"likelihood='particles' needs a measurement model with values_log_likelihood; "
            f"{type(measurement).__name__} has only tile_log_likelihood: use 'table'"
        )
    if likelihood == "auto":
        likelihood = "particles" if per_value and n_tiles > 2 * n_particles else "table"
    return likelihood
