"""Exact histogram (grid) Bayes filter over pose ``(x, y, theta)``: the oracle of the pose
particle filter (:class:`wag.filter.pose.PoseParticleFilter`) at small sizes, as
:class:`wag.filter.grid.GridFilter` is the 2-D filter's.

The posterior lives on ``n_theta x rows x cols`` points: the 2-D grid's cell centres (``cell_m``
squares, ``cells_per_tile`` per tile side, each inside one tile) times ``n_theta`` headings
``theta_j = -180 / K + (j + 1/2) 360 / n_theta`` (degrees clockwise from north, wrapped into
``[0, 360)``), so that each heading cell, the interval of width ``360 / n_theta`` about its
point, lies inside one heading bin (``n_theta`` must be a multiple of ``K``): bin edges are cell
edges, as tile edges are. The conventions (headings, bins, odometry, similarity) are
:mod:`wag.filter.pose`'s.

One step (the shared step of :class:`~wag.filter.base.BayesFilter`, minus the resampling):

* **predict** with the odometry row ``(f, l, dyaw)``: every heading slice ``j`` is translated by
  ``R(theta_j) (f, l)`` and blurred by the translation noise ``N(0, s^2 I)``, then the whole
  array is shifted by ``dyaw`` along ``theta`` and blurred by the yaw noise, a wrapped Gaussian.
  Both are done exactly in Fourier space, as products with the shift's phase and the Gaussian's
  characteristic function ``exp(-2 pi^2 sigma^2 k^2)`` (the shift theorem: no interpolation, no
  variance added): ``theta`` is periodic by nature; ``x, y`` are zero-padded by the largest move
  plus eight noise sigmas, and what ends off the map is lost (``record.metrics["mass_lost"]``), as
  the particle filter's particles off the map weigh nothing. Exact for a band-limited density;
  accurate where each noise spans at least about two cells (``s >= 2 cell_m``, ``yaw_noise_deg
  >= 2 * 360 / n_theta``): the Gaussian then damps the Gibbs ringing of the tile and bin edges
  below 1e-8 (values under 0 are clipped). Translating each slice by its own centre's heading
  moves the mass of a heading cell by its centre's vector: an error of at most ``|d| pi /
  n_theta`` metres, zero on average over the cell.
* **update** with the measurement model on the similarity at each (tile, heading) point: the
  nearest bin's (``heading_interp="nearest"``), or the two nearest bins' interpolated
  (``"linear"``, at the heading cell's centre), times the posterior, normalised.
* **estimate**: the posterior mean position, the circular mean of the heading marginal and its
  spread ``sqrt(-2 ln R)``, and ``1 / sum(p^2)``. The record presents the position marginal as
  weighted points (``particles_xy`` the cell centres, ``weights`` the marginal), so the metrics
  collector's position metrics are the exact ones; ``record.extra`` carries ``"posterior"``
  ``(n_theta, rows, cols)``, ``"heading_marginal"`` ``(n_theta,)`` and ``"cell_headings_deg"``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.fft as sfft

from wag.filter.base import BayesFilter, check_models, finite_xy
from wag.filter.cells import cells_per_tile
from wag.filter.fine import FineMeasurement
from wag.filter.grid import GridRecord
from wag.filter.heading import circular_stats, heading_bin
from wag.filter.measurement import MeasurementModel, as_similarity, finite_max
from wag.filter.pose import (
    PoseSteps,
    check_n_bins,
    check_pose_models,
    truth_heading,
)
from wag.filter.pose_motion import PoseMotionModel, check_odometry
from wag.filter.record import StepCallback, StepRecord
from wag.geo import TileGrid

#: Below this total the cheap update (likelihood relative to its maximum) is redone in logs.
_TINY = 1e-250


def shift_blur(freq: np.ndarray, shift: np.ndarray, sigma: float) -> np.ndarray:
    """Fourier multipliers of a shift by ``shift`` samples (one per row, ``(S,)``) and a Gaussian
    blur of ``sigma`` samples: ``(S, F)`` complex128 ``exp(-2 pi i f a - 2 pi^2 sigma^2 f^2)`` at
    the frequencies ``freq`` ``(F,)`` (cycles per sample). At the Nyquist frequency ``|f| = 1/2``
    the factor is taken real (its own conjugate), so that a real array stays real."""
    f = np.asarray(freq, np.float64)[None, :]
    a = np.asarray(shift, np.float64).reshape(-1, 1)
    m = np.exp(-2.0 * math.pi * 1j * f * a - 2.0 * (math.pi * sigma * f) ** 2)
    nyq = np.abs(np.abs(f[0]) - 0.5) < 1e-12
    m[:, nyq] = m[:, nyq].real
    return m


class PoseGridFilter(PoseSteps, BayesFilter):
    """Exact grid Bayes filter over ``(x, y, theta)`` on ``grid`` (see the module doc).

    Args:
        grid: the tile grid of the similarity (flat tile order ``i * cols + j``).
        measurement: the measurement model (the one the particle filter uses).
        motion: a :class:`~wag.filter.pose_motion.PoseMotionModel` (default 2 %, 1 degree).
        n_bins: ``K`` heading bins of the similarity.
        n_theta: heading cells, a multiple of ``K`` (``None``: ``8 K``).
        cell_m: position cell side, dividing the tile (``None``: a quarter tile).
        heading_interp: ``"nearest"`` or ``"linear"``, as the particle filter's.
        callbacks, compute_metrics, copy_records: as :class:`~wag.filter.grid.GridFilter`.

    Memory: ``16 n_theta rows cols`` bytes for the state plus the padded spectrum of a predict;
    an oracle for small maps (e.g. 8 x 8 tiles, ``n_theta`` a few hundred). Draws nothing at
    random.
    """

    resamples = False

    def __init__(
        self,
        grid: TileGrid,
        measurement: MeasurementModel,
        motion: PoseMotionModel | None = None,
        n_bins: int = 16,
        n_theta: int | None = None,
        cell_m: float | None = None,
        heading_interp: str = "nearest",
        callbacks: Sequence[StepCallback] = (),
        compute_metrics: bool = True,
        copy_records: bool = True,
    ) -> None:
        check_models(grid, measurement, None)
        check_pose_models(motion, heading_interp)
        k_bins = check_n_bins(n_bins)
        n_theta = 8 * k_bins if n_theta is None else n_theta
        if (
            isinstance(n_theta, bool)
            or not isinstance(n_theta, numbers.Integral)
            or (n_theta < 1 or n_theta % k_bins)
        ):
            raise ValueError(
                f"n_theta must be a whole multiple of the K = {k_bins} heading bins (so that "
                f"bin edges are cell edges), e.g. {8 * k_bins}; got {n_theta!r}"
            )
        k = cells_per_tile(grid.tile_m, cell_m)
        super().__init__(grid, measurement, None, callbacks, compute_metrics, copy_records)
        self.motion = motion if motion is not None else PoseMotionModel()  # type: ignore
        self._use_pose_metrics()
        self.n_bins, self.n_theta, self.heading_interp = k_bins, int(n_theta), heading_interp
        self.k, self.cell_m = k, grid.tile_m / k
        self.rows, self.cols = grid.rows * k, grid.cols * k
        self.n = self.n_theta * self.rows * self.cols
        self.likelihood = "table"
        self._setup_lattice()

    def _setup_lattice(self) -> None:
        """The heading and position points, the state and the xy points the records show."""
        d = 360.0 / self.n_theta
        self.d_theta = d
        self.theta_deg = (-180.0 / self.n_bins + (np.arange(self.n_theta) + 0.5) * d) % 360.0
        x_min, _, _, y_max = self.grid.bounds
        self._x = x_min + (np.arange(self.cols) + 0.5) * self.cell_m
        self._y = y_max - (np.arange(self.rows) + 0.5) * self.cell_m
        xy = np.empty((self.rows, self.cols, 2), np.float32)
        xy[..., 0], xy[..., 1] = self._x[None, :], self._y[:, None]
        self._xy = xy.reshape(-1, 2)
        self._p = np.zeros((self.n_theta, self.rows, self.cols))
        self._logw = np.empty(self.rows * self.cols)

    # -- initialisation -------------------------------------------------------------------
    def _heading_prior(self, heading_deg: float | None, sigma_deg: float) -> np.ndarray:
        """``(n_theta,)`` prior over the heading cells: uniform, or the wrapped normal
        ``N(heading_deg, sigma_deg^2)`` at the cell centres (``sigma_deg = 0``: its cell)."""
        if heading_deg is None:
            return np.full(self.n_theta, 1.0 / self.n_theta)
        for v, name in ((heading_deg, "heading_deg"), (sigma_deg, "heading_sigma_deg")):
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number of degrees; got {v!r}")
        if sigma_deg < 0:
            raise ValueError(f"heading_sigma_deg must be >= 0 degrees; got {sigma_deg!r}")
        diff = (self.theta_deg - float(heading_deg) + 180.0) % 360.0 - 180.0
        if sigma_deg == 0:
            q = np.zeros(self.n_theta)
            q[int(np.argmin(np.abs(diff)))] = 1.0
            return q
        wraps = np.arange(-4, 5)[:, None] * 360.0
        q = np.exp(-0.5 * ((diff[None, :] + wraps) / sigma_deg) ** 2).sum(axis=0)
        return q / q.sum()

    def init_gaussian(
        self,
        mean_xy: np.ndarray,
        sigma_m: float,
        heading_deg: float | None = None,
        heading_sigma_deg: float = 0.0,
    ) -> None:
        """Prior ``N(mean_xy, sigma_m^2 I)`` sampled at the cell centres (``sigma_m`` 0: the
        cell holding ``mean_xy``), cut to the map; headings as
        :meth:`PoseParticleFilter.init_gaussian` (uniform, or a compass' wrapped normal)."""
        m = finite_xy(mean_xy, "mean_xy", (2,))
        if (
            isinstance(sigma_m, bool)
            or not isinstance(sigma_m, numbers.Real)
            or not (0 <= sigma_m < math.inf)
        ):
            raise ValueError(f"sigma_m must be a finite number of metres >= 0; got {sigma_m!r}")
        if sigma_m == 0:  # the one cell holding mean_xy (none off the map)
            on = bool(self.grid.contains(m[None])[0])
            px = (np.arange(self.cols) == np.argmin(np.abs(self._x - m[0]))) * float(on)
            py = (np.arange(self.rows) == np.argmin(np.abs(self._y - m[1]))) * float(on)
        else:
            px = np.exp(-0.5 * ((self._x - m[0]) / sigma_m) ** 2)
            py = np.exp(-0.5 * ((self._y - m[1]) / sigma_m) ** 2)
        xy = py[:, None] * px[None, :]
        if not xy.sum() > 0:
            raise ValueError(
                f"the initial Gaussian (mean {m.tolist()} m, sigma {sigma_m} m) puts no mass "
                f"on the map {self.grid.bounds}; centre it on the map or widen it"
            )
        q = self._heading_prior(heading_deg, heading_sigma_deg)
        np.multiply(q[:, None, None], (xy / xy.sum())[None], out=self._p)
        self._initialised, self.t = True, 0

    def init_at(
        self, xy: np.ndarray, heading_deg: float | None = None, heading_sigma_deg: float = 0.0
    ) -> None:
        """All the position mass in the cell holding ``xy`` (to half a cell)."""
        a = finite_xy(xy, "xy", (2,))
        if not self.grid.contains(a[None])[0]:
            raise ValueError(f"xy {a.tolist()} is off the map {self.grid.bounds}")
        self.init_gaussian(a, 0.0, heading_deg, heading_sigma_deg)

    def init_uniform(
        self, heading_deg: float | None = None, heading_sigma_deg: float = 0.0
    ) -> None:
        """Uniform over the map; headings as :meth:`init_gaussian`."""
        q = self._heading_prior(heading_deg, heading_sigma_deg)
        self._p[:] = q[:, None, None] / (self.rows * self.cols)
        self._initialised, self.t = True, 0

    @property
    def posterior(self) -> np.ndarray:
        """``(n_theta, rows, cols)`` float64 posterior (rows from the north; a view)."""
        return self._p

    # -- one step -------------------------------------------------------------------------
    def _start_info(self) -> dict[str, Any]:
        return {
            "filter": "pose-grid",
            "cells": {"n_theta": self.n_theta, "rows": self.rows, "cols": self.cols},
            "grid": self.grid.to_dict(),
            "measurement": repr(self.measurement),
            "motion": repr(self.motion),
            "n_bins": self.n_bins,
            "heading_interp": self.heading_interp,
            "pose": True,
        }

    def _predict(self, odometry: np.ndarray) -> float:
        """Translate each heading slice, blur, turn (see the module doc); the mass lost."""
        f, left, dyaw = check_odometry(odometry)
        h, motion = self.cell_m, self.motion
        s = motion.sigma_m((f, left)) / h  # cells
        th = np.deg2rad(self.theta_deg)
        vx = (f * np.sin(th) - left * np.cos(th)) / h  # east, cells
        vy = (f * np.cos(th) + left * np.sin(th)) / h  # north, cells
        pad = int(math.ceil(math.hypot(f, left) / h + 8.0 * s)) + 2
        shape = tuple(sfft.next_fast_len(n + 2 * pad, real=True) for n in (self.rows, self.cols))
        big = np.zeros((self.n_theta, *shape))
        big[:, pad : pad + self.rows, pad : pad + self.cols] = self._p
        spec = sfft.rfft2(big, axes=(1, 2))
        spec *= shift_blur(sfft.fftfreq(shape[0]), -vy, s)[:, :, None]  # rows run south
        spec *= shift_blur(sfft.rfftfreq(shape[1]), vx, s)[:, None, :]
        yaw = motion.yaw_noise_deg / self.d_theta  # cells
        if dyaw != 0 or yaw > 0:
            turn = shift_blur(sfft.fftfreq(self.n_theta), np.array([dyaw / self.d_theta]), yaw)
            spec = sfft.fft(spec, axis=0)
            spec *= turn[0][:, None, None]
            spec = sfft.ifft(spec, axis=0)
        out = sfft.irfft2(spec, s=shape, axes=(1, 2))
        np.maximum(out[:, pad : pad + self.rows, pad : pad + self.cols], 0.0, out=self._p)
        return max(0.0, 1.0 - float(self._p.sum()))

    def _log_likelihood(self, s: np.ndarray) -> np.ndarray:
        """``(n_theta, tile rows, tile cols)`` log-likelihood at each heading and tile."""
        flat = as_similarity(s.reshape(-1))
        k_bins = self.n_bins
        u = self.theta_deg * (k_bins / 360.0)
        if self.heading_interp == "nearest":
            table = self.measurement.tile_log_likelihood(flat).reshape(-1, k_bins)
            ll = table[:, heading_bin(self.theta_deg, k_bins)]
        else:
            k0 = np.floor(u).astype(np.int64) % k_bins
            frac = u - np.floor(u)
            s2 = flat.reshape(-1, k_bins).astype(np.float64)
            vals = s2[:, k0] * (1.0 - frac) + s2[:, (k0 + 1) % k_bins] * frac
            ll = self.measurement.values_log_likelihood(vals, finite_max(flat))
        return ll.T.reshape(self.n_theta, self.grid.rows, self.grid.cols)

    def _weight(self, s: np.ndarray, fine: FineMeasurement | None) -> bool:
        """Multiply by the likelihood and normalise; ``True`` (degenerate, the prediction kept,
        normalised) when the product has no mass."""
        if fine is not None:
            raise ValueError("the pose grid filter has no fine stage: pass fine=None")
        ll = self._log_likelihood(s)
        k, n_t, gr, gc = self.k, self.n_theta, self.grid.rows, self.grid.cols
        p5 = self._p.reshape(n_t, gr, k, gc, k)
        m = float(ll.max())
        if math.isfinite(m):
            post = p5 * np.exp(ll - m)[:, :, None, :, None]
            total = float(post.sum())
            if not total > _TINY and math.isfinite(total):  # the mass sits far down: in logs
                with np.errstate(divide="ignore"):
                    top = float(np.max(ll + np.log(p5.sum(axis=(2, 4)))))
                if math.isfinite(top):
                    post = p5 * np.exp(np.minimum(ll - top, 700.0))[:, :, None, :, None]
                    total = float(post.sum())
            if total > 0 and math.isfinite(total):
                self._p[:] = post.reshape(self._p.shape) / total
                return False
        total = float(self._p.sum())
        if total > 0:
            self._p *= 1.0 / total
        else:
            self._p.fill(1.0 / self.n)
        return True

    def _estimate(self) -> tuple[np.ndarray, float, float, float, np.ndarray, np.ndarray]:
        """Posterior mean ``(2,)``, ``1 / sum(p^2)``, circular mean heading and spread
        (degrees), the position marginal ``(rows, cols)`` and the heading marginal."""
        p = self._p
        pxy, pth = p.sum(axis=0), p.sum(axis=(1, 2))
        mean = np.array([pxy.sum(axis=0) @ self._x, pxy.sum(axis=1) @ self._y])
        th = np.deg2rad(self.theta_deg)
        heading, spread, _ = circular_stats(float(pth @ np.cos(th)), float(pth @ np.sin(th)))
        flat = p.reshape(-1)
        return mean, 1.0 / float(flat @ flat), heading, spread, pxy, pth

    def _record(
        self,
        s: np.ndarray,
        estimate: tuple,
        degenerate: bool,
        lost: float,
        truth_xy: np.ndarray | None,
        extra: dict[str, Any] | None,
        timing_s: dict[str, float],
    ) -> StepRecord:
        """The position marginal as weighted points, the heading estimate, the posterior."""
        mean, ess, heading, spread, pxy, pth = estimate
        rec = GridRecord(
            step=self.t,
            particles_xy=self._xy,
            log_weights=None,
            estimate_xy=mean,
            ess=ess,
            similarity=s,
            truth_xy=None if truth_xy is None else truth_xy[:2],
            degenerate=degenerate,
            resampled=False,
            timing_s=timing_s,
            extra={
                **(extra or {}),
                "posterior": self._p,
                "heading_marginal": pth,
                "cell_headings_deg": self.theta_deg,
            },
            metrics={"mass_lost": lost},
            weights=pxy.reshape(-1),
            estimate_heading_deg=heading,
            heading_spread_deg=spread,
            truth_heading_deg=truth_heading(truth_xy),
        )
        rec.log_buffer = self._logw
        return rec

    def _keep(self, rec: StepRecord) -> None:
        """Give ``rec`` its own copies of the points, the marginal and the posterior."""
        rec.particles_xy, rec.log_weights = self._xy.copy(), rec.log_weights.copy()
        rec.extra["posterior"], rec.weights = self._p.copy(), None

    def _resample(self, rec: StepRecord) -> None:
        """Nothing: the grid keeps every cell."""
