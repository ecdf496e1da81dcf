"""The one filter interface: :class:`BayesFilter`, the base of the particle and the grid filter.

A filter holds a weighted set of points over east/north metres on a tile grid (particles,
:class:`~wag.filter.particle_filter.ParticleFilter`; or the cells of a lattice,
:class:`~wag.filter.grid.GridFilter`). Its :meth:`BayesFilter.step` has the shape of
``SMC.__next__`` in the ``particles`` library, one phase per hook that each filter defines:

1. ``_predict(odometry)``: move the points with the motion model (skipped at the first step);
2. ``_weight(s, fine)``: the measurement's likelihood times the weights, normalised;
3. ``_estimate()``: the weighted mean and the effective sample size;
4. ``_record(...)``: the step's :class:`~wag.filter.record.StepRecord`, which every callback sees
   (the weighted cloud, before any resampling), then ``_keep(rec)`` when the filter copies its
   records;
5. ``_resample(rec)``: resample the particles (the grid filter is normalised at step 2 and
   resamples nothing: ``resamples`` is ``False``).

The rest is shared code here: the checks of a step's similarity (:meth:`BayesFilter._check_step`),
the callbacks' ``start`` and ``close``, and the driver loop (:meth:`BayesFilter.iterate`,
:meth:`BayesFilter.run`). The Tracker (:class:`wag.filter.tracker.Tracker`), the experiments'
loop and the Localizer use a filter only through this interface: ``grid``, ``t`` (steps taken),
``copy_records``, ``init_gaussian`` / ``init_at`` / ``init_uniform``, ``start``, ``step``,
``close`` (and ``run`` / ``iterate`` over a whole route).
"""

from __future__ import annotations

import abc
import contextlib
import dataclasses
import math
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, ClassVar

import numpy as np

from wag.filter.fine import FineMeasurement
from wag.filter.measurement import MeasurementModel, NoMeasurement
from wag.filter.metrics import MetricsCollector
from wag.filter.motion import MotionModel
from wag.filter.record import StepCallback, StepRecord, summary_record
from wag.geo import TileGrid

SimilaritySource = np.ndarray | Callable[[int], np.ndarray] | Iterable[np.ndarray]

#: The largest float32: particles are float32, so positions must be finite in float32.
F32_MAX = float(np.finfo(np.float32).max)


def finite_xy(xy: np.ndarray, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """``xy`` as a float64 array of ``shape``, finite in float32 (metres), else a named error."""
    try:
        a = np.asarray(xy, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers (east/north metres); got {xy!r}") from None
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (east/north metres); got {a.shape}")
    # NaN, +-inf and values float32 cannot hold all fail this one comparison
    if a.size and not float(np.abs(a).max()) < F32_MAX:
        raise ValueError(
            f"{name} must be finite east/north metres; got {int(np.sum(~(np.abs(a) < F32_MAX)))} "
            "NaN, infinite or out-of-range values"
        )
    return a


def is_lazy(similarity: Any) -> bool:
    """Whether ``similarity`` is scored on demand
    (:class:`wag.tiles.maxsearch.OccupiedSimilarity`)."""
    return hasattr(similarity, "at") and hasattr(similarity, "s_max")


def check_models(grid: Any, measurement: Any, motion: Any, kinds: str = "") -> None:
    """Refuse a ``grid`` that is not a :class:`~wag.geo.TileGrid`, a ``measurement`` that is not a
    :class:`~wag.filter.measurement.MeasurementModel` (``kinds``: the models named in the
    message) or a ``motion`` that is neither a :class:`~wag.filter.motion.MotionModel` nor
    ``None``, with a ``TypeError``."""
    if not isinstance(grid, TileGrid):
        raise TypeError(f"grid must be a wag.geo.TileGrid; got {type(grid).__name__}")
    if not isinstance(measurement, MeasurementModel):
        raise TypeError(
            f"measurement must be a MeasurementModel{kinds}; got {type(measurement).__name__}"
        )
    if motion is not None and not isinstance(motion, MotionModel):
        raise TypeError(f"motion must be a MotionModel or None; got {type(motion).__name__}")


class BayesFilter(abc.ABC):
    """A recursive Bayes filter over east/north position on ``grid`` (see the module doc).

    Attributes:
        grid: the tile grid the similarity vectors refer to (flat tile order ``i * cols + j``).
        measurement: the measurement model (:class:`~wag.filter.measurement.MeasurementModel`).
        motion: the motion model (:class:`~wag.filter.motion.MotionModel`).
        n: the number of weighted points (particles, or cells of the grid filter).
        callbacks: the step callbacks, the metrics collector first when ``compute_metrics``.
        compute_metrics: a :class:`~wag.filter.metrics.MetricsCollector` is among them.
        copy_records: the records ``step()`` returns own copies of their arrays (``False``:
            views of the filter's buffers, valid until the next step).
        likelihood: how the weight step evaluates the measurement model: ``"table"`` (over
            every tile) or ``"particles"`` (only at the points' tiles, which a lazy similarity,
            :class:`wag.tiles.maxsearch.OccupiedSimilarity`, needs).
        t: the number of steps taken since the initialisation.
    """

    #: Whether a step resamples (its record's ``timing_s`` then has ``copy`` and ``resample``,
    #: and ``filter`` counts the resampling).
    resamples: ClassVar[bool] = True
    #: Values per odometry row (east/north metres; a pose filter's body-frame rows have 3:
    #: forward, left, yaw change) and per truth row (a pose filter's: x, y, heading).
    odometry_dim: ClassVar[int] = 2
    truth_dim: ClassVar[int] = 2

    n: int
    likelihood: str

    def __init__(
        self,
        grid: TileGrid,
        measurement: MeasurementModel,
        motion: MotionModel | None,
        callbacks: Sequence[StepCallback],
        compute_metrics: bool,
        copy_records: bool,
    ) -> None:
        self.grid = grid
        self.measurement = measurement
        self.motion = motion if motion is not None else MotionModel()
        #: metres of motion over which two measurements become independent views: each step's
        #: log-likelihood is weighted by min(1, moved / temper_m) (images taken a few metres
        #: apart see the same tile: counted in full, they make the filter sure of the first
        #: place that matches); ``None`` (the paper): every measurement counts in full
        self.temper_m: float | None = None
        self.compute_metrics = compute_metrics
        self.callbacks: list[StepCallback] = (
            [MetricsCollector(grid.tile_m)] if compute_metrics else []
        )
        self.callbacks += list(callbacks)
        self.copy_records = copy_records
        self._initialised = False
        self._started = False
        self._closed = False
        self.t = 0

    # -- initialisation (each filter's own) -----------------------------------------------
    @abc.abstractmethod
    def init_gaussian(self, mean_xy: np.ndarray, sigma_m: float) -> None:
        """Prior ``N(mean_xy, sigma_m^2 I)`` (``(2,)`` metres, ``sigma_m`` metres per axis)."""

    @abc.abstractmethod
    def init_at(self, xy: np.ndarray) -> None:
        """Every bit of the mass exactly at ``xy`` ``(2,)`` metres."""

    @abc.abstractmethod
    def init_uniform(self) -> None:
        """Uniform over the grid's extent."""

    # -- the phases of a step (each filter's own) -----------------------------------------
    @abc.abstractmethod
    def _start_info(self) -> dict[str, Any]:
        """The filter's facts for the callbacks' ``start(meta)`` (``meta`` goes over them)."""

    @abc.abstractmethod
    def _predict(self, odometry_xy: np.ndarray) -> float:
        """Move by the ``(2,)`` odometry plus the motion noise; returns the mass that left the
        map (0 where points off the map are kept, weighing nothing)."""

    @abc.abstractmethod
    def _weight(self, s: Any, fine: FineMeasurement | None) -> bool:
        """Multiply the weights by the likelihood of ``s`` (and of ``fine``) and normalise;
        ``True`` (degenerate) when the product has no mass."""

    @abc.abstractmethod
    def _estimate(self) -> tuple:
        """The estimate of the weighted points (``_record`` reads it)."""

    @abc.abstractmethod
    def _record(
        self,
        s: Any,
        estimate: tuple,
        degenerate: bool,
        lost: float,
        truth_xy: np.ndarray | None,
        extra: dict[str, Any] | None,
        timing_s: dict[str, float],
    ) -> StepRecord:
        """The step's record: views of the weighted points, before any resampling."""

    @abc.abstractmethod
    def _keep(self, rec: StepRecord) -> None:
        """Give ``rec`` its own copies of the filter's buffers (``copy_records``)."""

    @abc.abstractmethod
    def _resample(self, rec: StepRecord) -> None:
        """Resample after the callbacks, when ``rec.resampled`` says it is due."""

    # -- one step (shared) ----------------------------------------------------------------
    def step(
        self,
        odometry_xy: np.ndarray | None,
        similarity: np.ndarray,
        truth_xy: np.ndarray | None = None,
        extra: dict[str, Any] | None = None,
        fine: FineMeasurement | None = None,
        motion_sigma_m: float | None = None,
    ) -> StepRecord:
        """One filter step: predict (skipped if ``odometry_xy`` is None), weight, estimate, the
        callbacks, resample (then a filter with recovery injects, :mod:`wag.filter.recovery`).

        Args:
            odometry_xy: ``(2,)`` east/north displacement since the previous step, metres, or None
                (a pose filter's: ``(3,)`` forward, left metres and yaw change, degrees).
            similarity: ``(n_tiles,)`` float32 cosine similarity of the query against every tile,
                or (with ``likelihood="particles"``) a lazy one that scores only the occupied
                tiles: :class:`wag.tiles.maxsearch.OccupiedSimilarity` (``at(idx)`` and
                ``s_max``, the map's maximum, exact or from :class:`wag.tiles.maxsearch.MaxIndex`);
                the record's ``similarity`` is then its ``full`` array if it has one, else
                ``None``.
            truth_xy: ``(2,)`` true position (metres) for the metrics, or None (a pose filter's:
                ``(3,)`` x, y metres and heading degrees).
            extra: carried into ``record.extra``.
            fine: a second measurement at the points' positions
                (:class:`wag.filter.fine.FineMeasurement`, the fine stage's crop lattice), its
                log-likelihood added to the coarse one; ``None``: the coarse measurement alone.
            motion_sigma_m: this step's per-axis position noise, metres, in place of the motion
                model's ``noise_frac * |odometry|`` (a recorded drive's own odometry covariance,
                or a gap in it: :mod:`wag.localizer.bag`); ``None``: the motion model's.

        Returns:
            The step's record, after every callback has seen it.
        """
        s = self._check_step(similarity)
        self._start()
        t0 = time.perf_counter()
        if odometry_xy is None:
            lost = 0.0
        else:
            with self._replaced("motion", self._step_motion(motion_sigma_m)):
                lost = self._predict(odometry_xy)
        t1 = time.perf_counter()
        with self._replaced("measurement", self._step_measurement(odometry_xy)):
            degenerate = self._weight(s, fine)
        t2 = time.perf_counter()
        estimate = self._estimate()
        t3 = time.perf_counter()
        truth = None if truth_xy is None else self._check_truth(truth_xy)
        timing = {"predict": t1 - t0, "weight": t2 - t1, "estimate": t3 - t2}
        rec = self._record(s, estimate, degenerate, lost, truth, extra, timing)
        self.t += 1
        for cb in self.callbacks:  # the collectors see the weighted cloud, as in particles' SMC
            cb.step(rec)
        t4 = time.perf_counter()
        if self.copy_records:
            self._keep(rec)
        t5 = time.perf_counter()
        self._resample(rec)
        self._recover(rec)
        t6 = time.perf_counter()
        if self.resamples:
            rec.timing_s.update(copy=t5 - t4, resample=t6 - t5, filter=(t3 - t0) + (t6 - t5))
        else:
            rec.timing_s.update(filter=t3 - t0)
        return rec

    @contextlib.contextmanager
    def _replaced(self, name: str, model: Any) -> Iterator[None]:
        """This step's model ``name`` (``"motion"`` or ``"measurement"``) replaced by ``model``
        (``None``: kept), put back after it."""
        if model is None:
            yield
            return
        kept = getattr(self, name)
        setattr(self, name, model)
        try:
            yield
        finally:
            setattr(self, name, kept)

    def _step_motion(self, sigma_m: float | None) -> MotionModel | None:
        """The motion model of a step given its per-axis position noise ``sigma_m`` (metres):
        ``noise_frac`` 0 and ``min_noise_m = sigma_m``; ``None`` (the model's own) without."""
        if sigma_m is None:
            return None
        s = float(sigma_m)
        if not (s >= 0 and math.isfinite(s)):
            raise ValueError(f"motion_sigma_m must be a finite number of metres >= 0; got {s!r}")
        return dataclasses.replace(self.motion, noise_frac=0.0, min_noise_m=s)

    def _step_measurement(self, odometry: np.ndarray | None) -> MeasurementModel | None:
        """The measurement model of a step worth a share ``min(1, moved / temper_m)`` of an
        independent one (``moved`` the odometry's length; a pose filter's forward and left
        metres): the model tempered to that power, no measurement at a standstill; ``None``
        (the model itself) without ``temper_m`` or odometry, or for a full step (the paper's
        filter, whose steps of 250 to 350 m are each a new view)."""
        if self.temper_m is None or odometry is None:
            return None
        u = np.asarray(odometry, dtype=np.float64).reshape(-1)
        power = min(1.0, math.hypot(float(u[0]), float(u[1])) / self.temper_m)
        if power >= 1.0:
            return None
        return self.measurement.tempered(power) if power > 0 else NoMeasurement()

    def _recover(self, rec: StepRecord) -> None:
        """After the resampling: put in the particles a lost filter draws from the measurement
        (:mod:`wag.filter.recovery`); nothing for a filter without recovery."""
        return None

    def _check_truth(self, truth: np.ndarray) -> np.ndarray:
        """A step's truth as ``(truth_dim,)`` float64, else a named error."""
        a = np.asarray(truth, np.float64)
        if a.size != self.truth_dim:
            raise ValueError(
                f"truth_xy must hold {self.truth_dim} values (east/north metres"
                f"{', heading degrees' if self.truth_dim == 3 else ''}); got shape {a.shape}"
            )
        return a.reshape(self.truth_dim)

    @property
    def similarity_shape(self) -> tuple[int, ...]:
        """The shape of one step's similarity: ``(n_tiles,)`` (a pose filter's:
        ``(n_tiles, K)``)."""
        return (self.grid.n_tiles,)

    def _check_step(self, similarity: np.ndarray) -> np.ndarray:
        """The step's similarity, checked against the grid (and the likelihood mode)."""
        if not self._initialised:
            raise RuntimeError(
                "initialise the particles first: init_gaussian(), init_at() or init_uniform()"
            )
        if is_lazy(similarity):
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

    # -- the callbacks (shared) -----------------------------------------------------------
    def _start(self, meta: dict[str, Any] | None = None) -> None:
        if self._started:
            return
        self._started = True
        info = self._start_info()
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

    def __enter__(self) -> BayesFilter:
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, tb: Any) -> None:
        self.close(exc)

    # -- a whole run (shared) -------------------------------------------------------------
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
        d = self.odometry_dim
        if odo.ndim != 2 or odo.shape[1] != d:
            raise ValueError(f"odometry must have shape (T - 1, {d}); got {odo.shape}")
        n_steps = odo.shape[0] + 1
        truth = self._check_run(n_steps, truth, extras, self.truth_dim)
        sims = self._similarity_stream(n_steps, similarities)
        if not self._initialised:
            raise RuntimeError(
                "initialise the particles first: init_gaussian(), init_at() or init_uniform()"
            )
        return self._iterate(odo, sims, truth, extras, {"n_steps": n_steps, **(meta or {})})

    @staticmethod
    def _check_run(
        n_steps: int,
        truth: np.ndarray | None,
        extras: Sequence[dict[str, Any]] | None,
        dim: int = 2,
    ) -> np.ndarray | None:
        """``truth`` as ``(n_steps, dim)`` float64 (or None), ``extras`` one dict per step."""
        if truth is not None:
            truth = np.asarray(truth, dtype=np.float64)
            if truth.shape != (n_steps, dim):
                raise ValueError(
                    f"truth must have shape ({n_steps}, {dim}) = (len(odometry) + 1, {dim}); "
                    f"got {truth.shape}"
                )
        if extras is not None and len(extras) != n_steps:
            raise ValueError(f"extras must hold one dict per step ({n_steps}); got {len(extras)}")
        return truth

    def _similarity_stream(
        self, n_steps: int, similarities: SimilaritySource
    ) -> Iterator[np.ndarray]:
        """One similarity per step from an array, a callable ``t -> s`` or an iterable."""
        if isinstance(similarities, np.ndarray):
            want = (n_steps, *self.similarity_shape)
            if similarities.shape != want:
                raise ValueError(f"similarities must have shape {want}; got {similarities.shape}")
            return iter(similarities)
        if callable(similarities):
            return (similarities(t) for t in range(n_steps))
        return iter(similarities)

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
