"""Particle filter over pose (east/north position and heading), for a camera of limited field of
view whose heading is unknown (ReWAG: Downes et al., "Wide-Area Geolocalization with a Limited
Field of View Camera in Challenging Urban Environments", arXiv 2308.07432).

Conventions (shared by the whole project):

* heading ``theta``: **degrees clockwise from north** (0 north, 90 east), the panorama's azimuth;
  a particle's forward unit vector (east, north) is ``(sin theta, cos theta)`` and its left one
  ``(-cos theta, sin theta)``. Particles keep their headings as ``(N,)`` float32 degrees in
  ``[0, 360)``.
* heading bins: ``K`` bins, bin ``k`` centred at ``360 k / K``;
  ``bin(theta) = floor(theta K / 360 + 1/2) mod K`` (the nearest centre). The heading helpers
  (wrapping, differences, priors, the circular mean) are :mod:`wag.filter.heading`'s.
* the pose-aware similarity of one ground image: ``(n_tiles, K)`` float, C order, so that the
  flat index of (tile, bin) is ``tile * K + k``: the tile database of ``n_tiles * K`` rows.
* odometry: one ``(3,)`` row per step, ``(forward_m, left_m, dyaw_deg)``: the displacement in
  the body frame of the previous pose and the change of heading.

A step (the shared step of :class:`wag.filter.base.BayesFilter`):

1. predict (:class:`~wag.filter.pose_motion.PoseMotionModel`): translate with each particle's
   own heading, then turn;
2. weight: the paper's Gaussian (WAG Eq. 4) on ``z = max(s) - s[tile(x, y), bin(theta)]``, the
   max over **all** tiles and bins, with the measurement models of
   :mod:`wag.filter.measurement` on the flat ``(n_tiles * K,)`` vector (``heading_interp=
   "linear"`` interpolates ``s`` between the two nearest bins first); off the map: zero; times
   the coarse-to-fine stage's likelihood when a step has one (``fine=``, a
   :class:`wag.filter.fine.PoseFineMeasurement`: the same Gaussian over a lattice of crops at
   ``K`` bins, the particle's nearest crop and bin);
3. estimate: the weighted mean position, the weighted circular mean heading and its circular
   spread ``sqrt(-2 ln R)``;
4. resample (every step, the paper) with the 2-D filter's schemes.
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from wag.filter.base import BayesFilter, is_lazy
from wag.filter.fine import FineMeasurement
from wag.filter.heading import (
    circular_stats,
    compass_heading_deg,
    heading_difference_deg,
    uniform_heading_deg,
    wrap_deg,
)
from wag.filter.measurement import MeasurementModel, as_similarity, finite_max
from wag.filter.metrics import MetricsCollector
from wag.filter.particle_filter import LIKELIHOOD_MODES, ParticleFilter
from wag.filter.pose_motion import PoseMotionModel, PoseWorkspace, check_odometry  # noqa: F401
from wag.filter.record import StepCallback, StepRecord
from wag.filter.recovery import Recovery, draw_in_tiles
from wag.geo import TileGrid

_DEG = np.float32(math.pi / 180.0)
#: ``heading_interp`` values: the nearest bin, or ``s`` interpolated between the two nearest.
HEADING_INTERP = ("nearest", "linear")


# -- the pieces both pose filters share --------------------------------------------------------
class PoseMetricsCollector(MetricsCollector):
    """The metrics callback of a pose filter: the 2-D metrics (error, spread, RMS, mass within
    one tile) and ``heading_spread_deg``, plus ``heading_error_deg`` (``|wrap(estimate -
    truth)|``, degrees) when the record has the true heading."""

    def step(self, record: StepRecord) -> None:
        t0 = time.perf_counter()
        super().step(record)
        if record.heading_spread_deg is not None:
            record.metrics["heading_spread_deg"] = float(record.heading_spread_deg)
        if record.truth_heading_deg is not None and record.estimate_heading_deg is not None:
            err = heading_difference_deg(record.estimate_heading_deg, record.truth_heading_deg)
            record.metrics["heading_error_deg"] = abs(float(err))
        record.timing_s["metrics"] = time.perf_counter() - t0


def truth_heading(truth: np.ndarray | None) -> float | None:
    """The true heading of a ``(3,)`` truth row in ``[0, 360)`` degrees; ``None`` without a truth
    or where its heading is NaN (a position known without its heading)."""
    if truth is None or not math.isfinite(float(truth[2])):
        return None
    return float(truth[2]) % 360.0


def check_pose_models(motion: Any, heading_interp: str) -> None:
    """A pose filter's motion model (a :class:`PoseMotionModel` or ``None``, the default) and
    ``heading_interp`` (one of :data:`HEADING_INTERP`), or a clear error."""
    if motion is not None and not isinstance(motion, PoseMotionModel):
        raise TypeError(f"motion must be a PoseMotionModel or None; got {type(motion).__name__}")
    if heading_interp not in HEADING_INTERP:
        raise ValueError(f"heading_interp must be one of {HEADING_INTERP}; got {heading_interp!r}")


def check_n_bins(n_bins: Any) -> int:
    """The number of heading bins ``K`` as an int >= 1."""
    if isinstance(n_bins, bool) or not isinstance(n_bins, numbers.Integral) or n_bins < 1:
        raise ValueError(f"n_bins must be a whole number of heading bins >= 1; got {n_bins!r}")
    return int(n_bins)


class PoseSteps:
    """What a filter over pose adds to :class:`~wag.filter.base.BayesFilter`: ``(3,)`` odometry
    and truth rows, a ``(n_tiles, K)`` similarity, the pose metrics collector."""

    odometry_dim = 3
    truth_dim = 3
    n_bins: int
    grid: TileGrid
    callbacks: list[StepCallback]
    _initialised: bool

    def _use_pose_metrics(self) -> None:
        """Swap the 2-D metrics collector (first when ``compute_metrics``) for the pose one."""
        if self.callbacks and type(self.callbacks[0]) is MetricsCollector:
            self.callbacks[0] = PoseMetricsCollector(self.grid.tile_m)

    @property
    def similarity_shape(self) -> tuple[int, int]:
        """``(n_tiles, K)``: one similarity per tile and heading bin."""
        return (self.grid.n_tiles, self.n_bins)

    def _check_step(self, similarity: np.ndarray) -> np.ndarray:
        """The step's ``(n_tiles, K)`` similarity, checked."""
        if not self._initialised:
            raise RuntimeError(
                "initialise the particles first: init_gaussian(), init_at(), init_uniform() or "
                "init_particles()"
            )
        if is_lazy(similarity):
            raise ValueError(
                "a pose filter needs the whole (n_tiles, K) similarity; a lazy one "
                "(OccupiedSimilarity) is not supported"
            )
        s = np.asarray(similarity)
        if s.shape != self.similarity_shape:
            raise ValueError(
                f"similarity must have shape (n_tiles, K) = {self.similarity_shape} (one value "
                f"per tile and heading bin, flat index tile * K + k); got {s.shape}"
            )
        return s

    def step(
        self,
        odometry: np.ndarray | None,
        similarity: np.ndarray,
        truth: np.ndarray | None = None,
        extra: dict[str, Any] | None = None,
        fine: FineMeasurement | None = None,
        motion_sigma_m: float | None = None,
    ) -> StepRecord:
        """One step (:meth:`wag.filter.base.BayesFilter.step`): ``odometry`` a ``(3,)`` row
        ``(forward_m, left_m, dyaw_deg)`` or None (step 0), ``similarity`` ``(n_tiles, K)``,
        ``truth`` ``(3,)`` ``(x_m, y_m, heading_deg)`` or None; ``motion_sigma_m`` this step's
        translation noise (the yaw noise stays the motion model's)."""
        return BayesFilter.step(  # type: ignore
            self, odometry, similarity, truth, extra, fine, motion_sigma_m
        )


# -- the particle filter ----------------------------------------------------------------------
class PoseParticleFilter(PoseSteps, ParticleFilter):
    """Particle filter over ``(x, y, theta)`` on ``grid`` (see the module doc).

    Args:
        grid: the tile grid (flat tile order ``i * cols + j``).
        measurement: a measurement model on the flat similarity (``GaussianModel``: Eq. 4).
        motion: a :class:`PoseMotionModel` (default: 2 % translation noise, 1 degree of yaw).
        n_particles: ``N``.
        n_bins: ``K`` heading bins of the similarity (bin ``k`` centred at ``360 k / K``).
        heading_interp: ``"nearest"`` (the particle's bin) or ``"linear"`` (``s`` interpolated
            between the two nearest bin centres, then ``z``).
        resampler, ess_threshold, rng, callbacks, compute_metrics, copy_records: as
            :class:`~wag.filter.particle_filter.ParticleFilter`.
        likelihood: ``"table"`` (the model over all ``n_tiles * K`` cells, gathered per
            particle), ``"particles"`` (only the ``N`` particles' cells; the same numbers) or
            ``"auto"`` (particles when there are more than ``2 N`` cells). ``"linear"``
            evaluates per particle whatever this says.

    Particles: ``particles_xy`` ``(N, 2)`` float32 east/north metres and ``headings_deg``
    ``(N,)`` float32 degrees in ``[0, 360)``. The records carry both.
    """

    def __init__(
        self,
        grid: TileGrid,
        measurement: MeasurementModel,
        motion: PoseMotionModel | None = None,
        n_particles: int = 100_000,
        n_bins: int = 16,
        heading_interp: str = "nearest",
        resampler: str = "systematic",
        ess_threshold: float | None = None,
        rng: np.random.Generator | None = None,
        callbacks: Sequence[StepCallback] = (),
        compute_metrics: bool = True,
        copy_records: bool = True,
        likelihood: str = "auto",
        recovery: Recovery | None = None,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(
                "PoseParticleFilter needs an explicit generator: "
                "pass rng=np.random.default_rng(seed)"
            )
        check_pose_models(motion, heading_interp)
        if likelihood not in LIKELIHOOD_MODES:
            raise ValueError(f"likelihood must be one of {LIKELIHOOD_MODES}; got {likelihood!r}")
        self.n_bins = check_n_bins(n_bins)
        self.heading_interp = heading_interp
        self._likelihood_asked = likelihood
        super().__init__(
            grid, measurement, None, n_particles, resampler, ess_threshold, rng, callbacks,
            compute_metrics, copy_records, likelihood, recovery,
        )  # fmt: skip
        self.motion = motion if motion is not None else PoseMotionModel()  # type: ignore
        self._use_pose_metrics()

    def _allocate(self, n: int) -> None:
        """The 2-D filter's buffers, then the headings' and the ``n_tiles * K`` table."""
        cells = self.grid.n_tiles * self.n_bins
        asked = self._likelihood_asked
        if self.heading_interp == "linear" or (asked == "auto" and cells > 2 * n):
            self.likelihood = "particles"
        elif asked == "auto":
            self.likelihood = "table"
        super()._allocate(n)
        self._table = np.empty(cells if self.likelihood == "table" else 0, np.float64)
        self._h = np.zeros(n, np.float32)
        self._h2 = np.empty(n, np.float32)
        self._u, self._frac = np.empty(n, np.float32), np.empty(n, np.float32)
        self._bin, self._cell = np.empty(n, np.int64), np.empty(n, np.int64)
        self._cell1, self._vals1 = np.empty(n, np.int64), np.empty(n, np.float32)
        self._pose_work = PoseWorkspace(n)

    # -- initialisation: the 2-D filter's positions, then the headings ---------------------
    def _init_headings(self, heading_deg: float | None, heading_sigma_deg: float) -> None:
        """Headings uniform over 360 degrees (``heading_deg`` None) or from the compass prior
        ``N(heading_deg, heading_sigma_deg^2)``."""
        if heading_deg is None:
            self._h[:] = uniform_heading_deg(self.n, self.rng)
        else:
            self._h[:] = compass_heading_deg(self.n, heading_deg, heading_sigma_deg, self.rng)

    def init_gaussian(
        self,
        mean_xy: np.ndarray,
        sigma_m: float,
        heading_deg: float | None = None,
        heading_sigma_deg: float = 0.0,
    ) -> None:
        """Positions ``~ N(mean_xy, sigma_m^2 I)``; headings uniform (``heading_deg`` None, the
        unknown heading) or ``~ N(heading_deg, heading_sigma_deg^2)`` (a compass)."""
        super().init_gaussian(mean_xy, sigma_m)
        self._init_headings(heading_deg, heading_sigma_deg)

    def init_at(
        self, xy: np.ndarray, heading_deg: float | None = None, heading_sigma_deg: float = 0.0
    ) -> None:
        """Every particle at ``xy``; headings as :meth:`init_gaussian`."""
        super().init_at(xy)
        self._init_headings(heading_deg, heading_sigma_deg)

    def init_uniform(
        self, heading_deg: float | None = None, heading_sigma_deg: float = 0.0
    ) -> None:
        """Positions uniform over the grid; headings as :meth:`init_gaussian`."""
        super().init_uniform()
        self._init_headings(heading_deg, heading_sigma_deg)

    def init_particles(self, particles_xy: np.ndarray, headings_deg: np.ndarray) -> None:
        """Start from given ``(N, 2)`` positions and ``(N,)`` headings (degrees, wrapped into
        ``[0, 360)``), uniform weights."""
        h = np.asarray(headings_deg, dtype=np.float64)
        if h.shape != (self.n,) or not np.all(np.isfinite(h)):
            raise ValueError(f"headings_deg must be ({self.n},) finite degrees; got {h.shape}")
        super().init_particles(particles_xy)
        self._h[:] = wrap_deg(h.astype(np.float32))

    @property
    def headings_deg(self) -> np.ndarray:
        """Current ``(N,)`` float32 headings, degrees in ``[0, 360)`` (a view: copy to keep)."""
        return self._h

    # -- one step -------------------------------------------------------------------------
    def _start_info(self) -> dict[str, Any]:
        info = super()._start_info()
        info.update(n_bins=self.n_bins, heading_interp=self.heading_interp, pose=True)
        return info

    def _predict(self, odometry: np.ndarray) -> float:
        """Move and turn the particles by the ``(3,)`` odometry row (:class:`PoseMotionModel`);
        returns 0 (a particle off the map stays, weighing nothing)."""
        self.motion.predict(self._p, self._h, odometry, self.rng, self._pose_work)  # type: ignore
        return 0.0

    def cell_index(self) -> np.ndarray:
        """``(N,) int64`` flat (tile, bin) index ``tile * K + bin(theta)`` of each particle
        (meaningless off the map, where :meth:`tile_index` is -1). Returns an internal buffer."""
        idx, k = self.tile_index(), self.n_bins
        u = np.multiply(self._h, np.float32(k / 360.0), out=self._u)
        u += np.float32(0.5)
        np.floor(u, out=u)
        np.subtract(u, np.float32(k), out=u, where=u >= k)  # theta near 360: bin 0
        np.copyto(self._bin, u, casting="unsafe")
        cell = np.multiply(idx, k, out=self._cell)
        cell += self._bin
        return cell

    def _log_likelihood(self, s: np.ndarray) -> np.ndarray:
        """``(N,)`` log-likelihood of the ``(n_tiles, K)`` similarity at each particle."""
        flat = as_similarity(s.reshape(-1))
        out32 = self._vals if flat.dtype == np.float32 else None
        if self.heading_interp == "linear":
            vals = self._interpolated(flat, out32)
            ll = self.measurement.values_log_likelihood(vals, finite_max(flat), out=self._ll)
        elif self.likelihood == "table":
            self.measurement.tile_log_likelihood(flat, out=self._table)
            ll = np.take(self._table, self.cell_index(), out=self._ll)
        else:
            vals = np.take(flat, self.cell_index(), out=out32)
            ll = self.measurement.values_log_likelihood(vals, finite_max(flat), out=self._ll)
        np.logical_not(self._inside, out=self._off)  # set by tile_index
        np.copyto(ll, -np.inf, where=self._off)
        return ll

    def _fine_log_likelihood(self, fine: FineMeasurement) -> np.ndarray:
        """``(N,)`` fine log-likelihood at the particles' positions and headings
        (:meth:`wag.filter.fine.PoseFineMeasurement.log_likelihood_pose`: the nearest crop at the
        heading's bin)."""
        return fine.log_likelihood_pose(self._p, self._h)

    def _interpolated(self, flat: np.ndarray, out32: np.ndarray | None) -> np.ndarray:
        """``s`` at each particle's heading, linear between the two nearest bin centres."""
        idx, k = self.tile_index(), self.n_bins
        u = np.multiply(self._h, np.float32(k / 360.0), out=self._u)  # [0, K)
        np.minimum(u, np.float32(k) * np.float32(1 - 2e-7), out=u)
        k0 = np.floor(u, out=self._frac)
        np.copyto(self._bin, k0, casting="unsafe")
        np.subtract(u, k0, out=self._frac)  # the weight of the next bin
        c0 = np.multiply(idx, k, out=self._cell)
        c0 += self._bin
        c1 = np.add(c0, 1, out=self._cell1)
        c1 -= k * (self._bin == k - 1)  # bin K - 1 wraps to bin 0
        v0 = np.take(flat, c0, out=out32)
        v1 = np.take(flat, c1, out=self._vals1 if out32 is not None else None)
        v1 -= v0
        v1 *= self._frac
        v0 += v1
        return v0

    def _estimate(self) -> tuple[np.ndarray, float, float, float]:
        """The 2-D estimate (weighted mean, ESS), then the weighted circular mean heading and
        its spread (float32 products, pairwise sums, as the position's)."""
        mean_xy, ess = super()._estimate()  # leaves the float32 weights in _w32
        w = self._pose_work
        np.multiply(self._h, _DEG, out=w.rad)
        c = np.cos(w.rad, out=w.cos)
        s = np.sin(w.rad, out=w.sin)
        c *= self._w32
        s *= self._w32
        total = float(self._w32.sum())
        mean, spread, _ = circular_stats(float(c.sum()) / total, float(s.sum()) / total)
        return mean_xy, ess, mean, spread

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
        """The 2-D record plus the headings, the heading estimate and the true heading."""
        mean_xy, ess, heading, spread = estimate
        truth = None if truth_xy is None else truth_xy[:2]
        rec = super()._record(s, (mean_xy, ess), degenerate, lost, truth, extra, timing_s)
        rec.headings_deg = self._h
        rec.estimate_heading_deg, rec.heading_spread_deg = heading, spread
        rec.truth_heading_deg = truth_heading(truth_xy)
        return rec

    def _keep(self, rec: StepRecord) -> None:
        super()._keep(rec)
        rec.headings_deg = self._h.copy()

    def _place(self, slots: np.ndarray, cells: np.ndarray, p: np.ndarray) -> None:
        """Sensor resetting over (tile, heading bin) cells ``tile * K + k``: a point uniform in
        the tile, a heading uniform in bin ``k`` (``360 k / K`` plus or minus half a bin)."""
        k = self.n_bins
        xy, pick = draw_in_tiles(self.grid, cells // k, p, len(slots), self.rng)
        half = 180.0 / k
        h = (cells[pick] % k) * (360.0 / k) + self.rng.uniform(-half, half, size=len(slots))
        self._p[slots] = xy
        self._h[slots] = wrap_deg(h.astype(np.float32))

    def _resample(self, rec: StepRecord) -> None:
        """The 2-D resampling, the headings following their particles."""
        super()._resample(rec)
        if rec.resampled:
            np.take(self._h, self._parents, out=self._h2)
            self._h, self._h2 = self._h2, self._h
