"""Particle filter over 2-D position (east/north metres) on a tile grid.

A step is: predict with odometry (:class:`MotionModel`), weight with a measurement model on the
step's similarity vector (:mod:`wag.filter.measurement`), estimate (weighted mean), resample
(:mod:`wag.filter.resampling`), every step (the paper) or when the effective sample size falls
under ``ess_threshold * N``. Weights are kept as normalised log-weights. The first measurement has
no odometry before it: step 0 weights and resamples the initial cloud.

:meth:`ParticleFilter.step` reads like the maths (as ``SMC.__next__`` in the ``particles``
library): ``_predict``, ``_weight``, ``_estimate``, then the callbacks, then ``_maybe_resample``.
Each step returns a :class:`StepRecord`. The callbacks (collectors: the metrics,
:class:`wag.filter.metrics.MetricsCollector`, attached by default; Rerun logging) follow
:class:`StepCallback`: ``start(meta)`` before the first step, ``step(record)`` in every step once
the particles are weighted (before resampling, as particles' collectors), ``close(error)`` at the
end, also when the run raises.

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
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import numpy as np

from wag.filter.cells import filter_bytes
from wag.filter.fine import FineMeasurement
from wag.filter.measurement import MeasurementModel, _as_similarity, _finite_max
from wag.filter.metrics import MetricsCollector
from wag.filter.motion import MotionModel
from wag.filter.record import StepCallback, StepRecord, summary_record
from wag.filter.resampling import Workspace, get_resampler
from wag.geo import TileGrid
from wag.memory import too_big

#: How the weight step evaluates the measurement model (see :class:`ParticleFilter`).
LIKELIHOOD_MODES = ("auto", "table", "particles")

SimilaritySource = np.ndarray | Callable[[int], np.ndarray] | Iterable[np.ndarray]

_F32_MAX = float(np.finfo(np.float32).max)  # particles are float32


def _finite_xy(xy: np.ndarray, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """``xy`` as a float64 array of ``shape``, finite in float32 (metres), else a named error."""
    try:
        a = np.asarray(xy, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers (east/north metres); got {xy!r}") from None
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (east/north metres); got {a.shape}")
    # NaN, +-inf and values float32 cannot hold all fail this one comparison
    if a.size and not float(np.abs(a).max()) < _F32_MAX:
        raise ValueError(
            f"{name} must be finite east/north metres; got {int(np.sum(~(np.abs(a) < _F32_MAX)))} "
            "NaN, infinite or out-of-range values"
        )
    return a


class ParticleFilter:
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
    ) -> None:
        if likelihood not in LIKELIHOOD_MODES:
            raise ValueError(f"likelihood must be one of {LIKELIHOOD_MODES}; got {likelihood!r}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(
                "ParticleFilter needs an explicit generator: pass rng=np.random.default_rng(seed)"
            )
        if not isinstance(grid, TileGrid):
            raise TypeError(f"grid must be a wag.geo.TileGrid; got {type(grid).__name__}")
        if not isinstance(measurement, MeasurementModel):
            raise TypeError(
                "measurement must be a MeasurementModel (GaussianModel or ExponentialModel); "
                f"got {type(measurement).__name__}"
            )
        if motion is not None and not isinstance(motion, MotionModel):
            raise TypeError(f"motion must be a MotionModel or None; got {type(motion).__name__}")
        if (
            isinstance(n_particles, bool)
            or not isinstance(n_particles, numbers.Integral)
            or n_particles < 1
        ):
            raise ValueError(f"n_particles must be a whole number >= 1; got {n_particles!r}")
        why = too_big(filter_bytes(n_particles))
        if why:
            raise ValueError(f"n_particles={n_particles}: {why}; use fewer particles")
        if ess_threshold is not None and not 0 < ess_threshold <= 1:
            raise ValueError(
                "ess_threshold must be None (resample every step) or a fraction in (0, 1]; "
                f"got {ess_threshold}"
            )
        self.grid = grid
        self.measurement = measurement
        self.motion = motion if motion is not None else MotionModel()
        self.n = int(n_particles)
        self.resampler_name = resampler
        self._resample = get_resampler(resampler)
        self.ess_threshold = ess_threshold
        self.rng = rng
        self.compute_metrics = compute_metrics
        self.callbacks = [MetricsCollector(grid.tile_m)] if compute_metrics else []
        self.callbacks += list(callbacks)
        self.copy_records = copy_records
        n = self.n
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
            likelihood = "particles" if per_value and grid.n_tiles > 2 * self.n else "table"
        self.likelihood = likelihood
        # the table: one value per tile, then -inf for the particles off the grid
        self._table = np.empty(grid.n_tiles + 1 if likelihood == "table" else 0, np.float64)
        self._off = np.empty(n, dtype=bool)
        self._vals = np.empty(n, dtype=np.float32)
        self._ll = np.empty(n, dtype=np.float64)
        self._w = np.empty(n, dtype=np.float64)
        self._w32 = np.empty(n, dtype=np.float32)
        self._c64 = np.empty(n, dtype=np.complex64)
        self._logw = np.full(n, -math.log(n), dtype=np.float64)
        self._parents = np.empty(n, dtype=np.int64)
        self._work = Workspace(n)
        self._uniform_logw = True  # log-weights are exactly uniform (after resampling or init)
        self._initialised = False
        self._started = False
        self._closed = False
        self.t = 0

    # -- initialisation -------------------------------------------------------------------
    def _reset(self) -> None:
        self._logw.fill(-math.log(self.n))
        self._uniform_logw = True
        self._initialised = True
        self.t = 0

    def init_gaussian(self, mean_xy: np.ndarray, sigma_m: float) -> None:
        """Particles ``~ N(mean_xy, sigma_m^2 I)``: ``mean_xy`` ``(2,)`` finite metres, ``sigma_m``
        finite metres ``>= 0`` per axis."""
        mean = _finite_xy(mean_xy, "mean_xy", (2,))
        if isinstance(sigma_m, bool) or not isinstance(sigma_m, numbers.Real):
            raise ValueError(f"sigma_m must be a number of metres >= 0; got {sigma_m!r}")
        if not (0 <= sigma_m < _F32_MAX):
            raise ValueError(f"sigma_m must be a finite number of metres >= 0; got {sigma_m!r}")
        self._p[:] = mean + float(sigma_m) * self.rng.standard_normal((self.n, 2))
        self._reset()

    def init_at(self, xy: np.ndarray) -> None:
        """Every particle exactly at ``xy`` ``(2,)`` metres (the paper's Singapore start)."""
        self._p[:] = _finite_xy(xy, "xy", (2,))
        self._reset()

    def init_uniform(self) -> None:
        """Particles uniform over the grid's extent."""
        x0, y0, x1, y1 = self.grid.bounds
        self._p[:] = self.rng.uniform((x0, y0), (x1, y1), size=(self.n, 2))
        self._reset()

    def init_particles(self, particles_xy: np.ndarray) -> None:
        """Start from given ``(N, 2)`` finite particles (east/north metres), uniform weights."""
        self._p[:] = _finite_xy(particles_xy, "particles_xy", (self.n, 2))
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

    def _start(self, meta: dict[str, Any] | None = None) -> None:
        if self._started:
            return
        self._started = True
        info = {
            "n_particles": self.n,
            "grid": self.grid.to_dict(),
            "measurement": repr(self.measurement),
            "motion": repr(self.motion),
            "resampler": self.resampler_name,
            "ess_threshold": self.ess_threshold,
        }
        info.update(meta or {})
        for cb in self.callbacks:
            cb.start(info)

    def start(self, meta: dict[str, Any] | None = None) -> None:
        """Call every callback's ``start`` once, with the filter's facts and ``meta`` (``run()``
        does it; a caller stepping by hand calls it first, else the first ``step()`` does it
        without ``meta``)."""
        self._start(meta)

    def close(self, error: BaseException | None = None) -> None:
        """Close every callback once (``run()`` does it; call it after manual ``step()`` calls)."""
        if self._closed or not self._started:
            return
        self._closed = True
        first: BaseException | None = None
        for cb in self.callbacks:
            try:
                cb.close(error)
            except Exception as exc:  # close every sink even if one fails
                first = first or exc
        if first is not None and error is None:
            raise first

    def __enter__(self) -> ParticleFilter:
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, tb: Any) -> None:
        self.close(exc)

    def step(
        self,
        odometry_xy: np.ndarray | None,
        similarity: np.ndarray,
        truth_xy: np.ndarray | None = None,
        extra: dict[str, Any] | None = None,
        fine: FineMeasurement | None = None,
    ) -> StepRecord:
        """One filter step: predict (skipped if ``odometry_xy`` is None), weight, estimate,
        resample.

        Args:
            odometry_xy: ``(2,)`` east/north displacement since the previous step, metres, or None.
            similarity: ``(n_tiles,)`` float32 cosine similarity of the query against every tile,
                or (with ``likelihood="particles"``) a lazy one that scores only the occupied
                tiles: :class:`wag.tiles.maxsearch.OccupiedSimilarity` (``at(idx)`` and ``s_max``,
                the map's maximum, exact or from :class:`wag.tiles.maxsearch.MaxIndex`); the record's
                ``similarity`` is then its ``full`` array if it has one, else ``None``.
            truth_xy: ``(2,)`` true position (metres) for the metrics, or None.
            extra: carried into ``record.extra``.
            fine: a second measurement at the particles' positions
                (:class:`wag.filter.fine.FineMeasurement`, the fine stage's crop lattice), its
                log-likelihood added to the coarse one; ``None``: the coarse measurement alone.

        Returns:
            The step's record, after every callback has seen it.
        """
        s = self._check_step(similarity)
        self._start()
        t0 = time.perf_counter()
        if odometry_xy is not None:
            self._predict(odometry_xy)
        t1 = time.perf_counter()
        degenerate = self._weight(s, fine)
        t2 = time.perf_counter()
        estimate_xy, ess = self._estimate()
        t3 = time.perf_counter()
        rec = StepRecord(
            step=self.t,
            particles_xy=self._p,
            log_weights=self._logw,
            estimate_xy=estimate_xy,
            ess=ess,
            similarity=getattr(s, "full", None) if _is_lazy(s) else s,
            truth_xy=None if truth_xy is None else np.asarray(truth_xy, np.float64).reshape(2),
            degenerate=degenerate,
            resampled=self._resample_due(ess),
            timing_s={"predict": t1 - t0, "weight": t2 - t1, "estimate": t3 - t2},
            extra=dict(extra or {}),
            weights=self._w,
        )
        self.t += 1
        for cb in self.callbacks:  # the collectors see the weighted cloud, as in particles' SMC
            cb.step(rec)
        t4 = time.perf_counter()
        if self.copy_records:
            self._keep(rec)
        t5 = time.perf_counter()
        self._maybe_resample(rec.resampled)
        t6 = time.perf_counter()
        rec.timing_s.update(copy=t5 - t4, resample=t6 - t5, filter=(t3 - t0) + (t6 - t5))
        return rec

    def _check_step(self, similarity: np.ndarray) -> np.ndarray:
        if not self._initialised:
            raise RuntimeError(
                "initialise the particles first: init_gaussian(), init_at() or init_uniform()"
            )
        if _is_lazy(similarity):
            if self.likelihood != "particles":
                raise ValueError(
                    "a similarity scored only at the particles' tiles (OccupiedSimilarity) needs "
                    f"likelihood='particles'; this filter has {self.likelihood!r}"
                )
            if similarity.n_tiles != self.grid.n_tiles:
                raise ValueError(
                    f"similarity is over {similarity.n_tiles} tiles; the grid has "
                    f"{self.grid.n_tiles}"
                )
            return similarity
        s = np.asarray(similarity)
        if s.shape != (self.grid.n_tiles,):
            raise ValueError(
                f"similarity must have shape ({self.grid.n_tiles},) (one value per tile); "
                f"got {s.shape}"
            )
        return s

    def _predict(self, odometry_xy: np.ndarray) -> None:
        """Move the particles in place by the ``(2,)`` odometry plus noise (the motion model)."""
        self.motion.predict(self._p, odometry_xy, self.rng, self._noise, self._noise_work)

    def _weight(self, s: np.ndarray, fine: FineMeasurement | None = None) -> bool:
        """Multiply the weights by the likelihood of ``s`` (and of the fine measurement) and
        normalise (``_w`` linear, ``_logw`` log). Returns ``True`` (degenerate) when every weight
        is zero or not finite: the weights are then made uniform."""
        if self.likelihood == "table":
            table = self._table
            self.measurement.tile_log_likelihood(s, out=table[:-1])
            table[-1] = -np.inf
            ll = np.take(table, self.tile_index(), out=self._ll)
        else:  # only the particles' tiles; index -1 (off the grid) reads a value, then -inf
            idx = self.tile_index()
            if _is_lazy(s):  # scored here, only where the particles are
                vals, s_max = s.at(idx), s.s_max
            else:
                s = _as_similarity(s)
                out = self._vals if s.dtype == np.float32 else None
                vals, s_max = np.take(s, idx, out=out), _finite_max(s)
            ll = self.measurement.values_log_likelihood(vals, s_max, out=self._ll)
            np.logical_not(self._inside, out=self._off)
            np.copyto(ll, -np.inf, where=self._off)
        if fine is not None:
            ll += fine.log_likelihood_xy(self._p)
        if not self._uniform_logw:
            ll += self._logw
        m = float(ll.max())
        if not math.isfinite(m):
            self._set_uniform()
            return True
        w = self._w
        np.subtract(ll, m, out=w)
        np.exp(w, out=w)  # a NaN (none unless the model produced one) makes the total NaN
        total = float(w.sum())
        if not (math.isfinite(total) and total > 0):
            self._set_uniform()
            return True
        w *= 1.0 / total
        np.subtract(ll, m + math.log(total), out=self._logw)
        return False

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

    def _keep(self, rec: StepRecord) -> None:
        """Give ``rec`` its own copies of the particles and log-weights (resampling is about to
        overwrite the log-weights) and drop its view of the linear weights."""
        rec.particles_xy, rec.log_weights, rec.weights = self._p.copy(), self._logw.copy(), None

    def _resample_due(self, ess: float) -> bool:
        """Every step (``ess_threshold`` None, the paper), or when ``ess < ess_threshold * N``."""
        return self.ess_threshold is None or ess < self.ess_threshold * self.n

    def _maybe_resample(self, due: bool) -> None:
        """Resample the particles if ``due`` (weights then uniform), else carry the weights."""
        if not due:
            self._uniform_logw = False
            return
        parents = self._resample(self._w, self.rng, out=self._parents, work=self._work)
        np.take(self._p, parents, axis=0, out=self._q)
        self._p, self._q = self._q, self._p
        self._logw.fill(-math.log(self.n))
        self._uniform_logw = True

    # -- a whole run ----------------------------------------------------------------------
    def iterate(
        self,
        odometry: np.ndarray,
        similarities: SimilaritySource,
        truth: np.ndarray | None = None,
        extras: Sequence[dict[str, Any]] | None = None,
        meta: dict[str, Any] | None = None,
    ) -> Iterator[StepRecord]:
        """Step lazily through a run, yielding each full record (the filter as an iterator).

        Arguments as :meth:`run`. The callbacks' ``close`` is called when the iteration ends, when
        it raises (with the exception) or when the consumer stops early (with ``None``). Records
        follow ``copy_records``.
        """
        odo = np.asarray(odometry, dtype=np.float64)
        if odo.ndim != 2 or odo.shape[1] != 2:
            raise ValueError(f"odometry must have shape (T - 1, 2); got {odo.shape}")
        n_steps = odo.shape[0] + 1
        if truth is not None:
            truth = np.asarray(truth, dtype=np.float64)
            if truth.shape != (n_steps, 2):
                raise ValueError(
                    f"truth must have shape ({n_steps}, 2) = (len(odometry) + 1, 2); "
                    f"got {truth.shape}"
                )
        if extras is not None and len(extras) != n_steps:
            raise ValueError(f"extras must hold one dict per step ({n_steps}); got {len(extras)}")
        if isinstance(similarities, np.ndarray):
            if similarities.shape != (n_steps, self.grid.n_tiles):
                raise ValueError(
                    f"similarities must have shape ({n_steps}, {self.grid.n_tiles}); "
                    f"got {similarities.shape}"
                )
            sims: Iterator[np.ndarray] = iter(similarities)
        elif callable(similarities):
            sims = (similarities(t) for t in range(n_steps))
        else:
            sims = iter(similarities)
        if not self._initialised:
            raise RuntimeError(
                "initialise the particles first: init_gaussian(), init_at() or init_uniform()"
            )
        return self._iterate(odo, sims, truth, extras, {"n_steps": n_steps, **(meta or {})})

    def _iterate(
        self,
        odo: np.ndarray,
        sims: Iterator[np.ndarray],
        truth: np.ndarray | None,
        extras: Sequence[dict[str, Any]] | None,
        meta: dict[str, Any],
    ) -> Iterator[StepRecord]:
        error: BaseException | None = None
        try:
            self._start(meta)
            for t in range(meta["n_steps"]):
                try:
                    s = next(sims)
                except StopIteration:
                    raise ValueError(
                        f"similarities ran out after {t} of {meta['n_steps']} steps"
                    ) from None
                yield self.step(
                    None if t == 0 else odo[t - 1],
                    s,
                    None if truth is None else truth[t],
                    extras[t] if extras is not None else None,
                )
        except GeneratorExit:
            raise  # the consumer stopped early: close normally
        except BaseException as exc:
            error = exc
            raise
        finally:
            self.close(error)

    def run(
        self,
        odometry: np.ndarray,
        similarities: SimilaritySource,
        truth: np.ndarray | None = None,
        keep: str = "summary",
        extras: Sequence[dict[str, Any]] | None = None,
        meta: dict[str, Any] | None = None,
    ) -> list[StepRecord]:
        """Run ``T`` steps from the current particles (initialise first).

        Args:
            odometry: ``(T - 1, 2)`` displacements between consecutive measurements, metres.
            similarities: ``(T, n_tiles)`` array, a callable ``t -> (n_tiles,)`` or an iterator of
                ``(n_tiles,)`` vectors (computed lazily, e.g. one query embedding per step).
            truth: ``(T, 2)`` true positions or None.
            keep: ``"summary"`` stores records without particles, log-weights and similarity
                (estimate, ESS, metrics, timing only; 150 steps of 100k particles stored fully
                would be 240 MB); ``"full"`` stores everything. Callbacks always see full records.
            extras: per-step dicts for ``record.extra`` (e.g. the panorama for Rerun).
            meta: extra entries for the callbacks' ``start(meta)``.

        Returns:
            One record per step.
        """
        if keep not in ("summary", "full"):
            raise ValueError(f"keep must be 'summary' or 'full'; got {keep!r}")
        copy_before = self.copy_records
        self.copy_records = copy_before or keep == "full"
        try:
            it = self.iterate(odometry, similarities, truth, extras, meta)
            return [summary_record(r) if keep == "summary" else r for r in it]
        finally:
            self.copy_records = copy_before


def _is_lazy(similarity: Any) -> bool:
    """Whether ``similarity`` is scored on demand (:class:`wag.tiles.maxsearch.OccupiedSimilarity`)."""
    return hasattr(similarity, "at") and hasattr(similarity, "s_max")
