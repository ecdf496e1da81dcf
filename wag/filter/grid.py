"""Exact histogram (grid) Bayes filter over 2-D position: the reference for the particle filter.

The posterior lives on a lattice of ``rows x cols`` cells of side ``cell_m`` covering the tile
grid exactly (``cells_per_tile`` cells per tile side; default a quarter tile: 15 m, 1024 x 1024
cells for Chicago's 60 m tiles, 22.5 m for Singapore's 90 m). A cell is a weighted point: cell
``(r, c)`` (row from the north) stands at ``x = x_min + (c + 1/2) h + dx``,
``y = y_max - (r + 1/2) h + dy``, where ``(dx, dy)`` is one sub-cell offset shared by the whole
lattice (``dx in [-h/2, h/2)``, ``dy in (-h/2, h/2]``, so a cell never leaves its tile).

One step (the shared step of :class:`~wag.filter.base.BayesFilter`, as
:class:`~wag.filter.particle_filter.ParticleFilter`, minus the resampling):

* **predict** with odometry ``u``: the offset takes ``u``; whole cells of it shift the array
  (no interpolation, so no drift bias and no added variance), the rest stays in the offset.
  Then the array is convolved with the motion noise of :class:`~wag.filter.motion.MotionModel`,
  ``N(0, s^2)`` on each axis independently, ``s = noise_frac |u| + min_noise_m``, as the
  *discrete Gaussian* ``T(n; t) = exp(-t) I_n(t)``, ``t = (s / h)^2`` (Lindeberg's kernel,
  the lattice analogue of the Gaussian): mean 0 and variance exactly ``s^2`` per axis for any
  ``s`` (also under one cell), and steps compose exactly, ``T(t1) * T(t2) = T(t1 + t2)``, as
  Gaussians do. The kernel is cut where its two tails hold under
  :data:`~wag.filter.lattice.KERNEL_TAIL` (1e-8), their mass and variance put back on the
  kept taps, so mean and variance stay exact. Mass pushed off the map is lost
  (off-map likelihood is zero, as in the particle filter): ``record.metrics["mass_lost"]``
  says how much.
* **update** with the measurement model's per-tile log-likelihood
  (:meth:`~wag.filter.measurement.MeasurementModel.tile_log_likelihood`, the very object the
  particle filter uses), spread to the tile's ``cells_per_tile^2`` cells; normalise. A cell
  stands for the square of side ``h`` about its point: with a non-zero offset the squares of one
  row and one column of cells per tile straddle the tile's edge, and those cells take the
  overlap-weighted mean of the tiles' likelihoods, so the tile edges stay in place (sampling the
  likelihood at the points instead would move every edge by the offset, up to half a cell).
* **estimate**: the posterior mean, the MAP cell and ``1 / sum(p^2)`` (the ESS column: the
  effective number of cells). The step's :class:`~wag.filter.record.StepRecord` presents the
  cells as particles (``particles_xy`` the cell points, ``weights`` the posterior), so the
  :class:`~wag.filter.metrics.MetricsCollector`, the tables and the sinks work unchanged;
  ``record.extra["posterior"]`` is the ``(rows, cols)`` north-up posterior image.

State: float64 probabilities, normalised every step, the likelihood taken relative to its
maximum. float64 keeps cells down to 1e-308 of the mass (708 nats below the mode, three and a
half of the most contrary Gaussian-model measurements at sigma 0.1); float32 would keep 87 nats,
less than one such measurement, and a region it zeroes never returns. A log-domain state would
need an exp and a log of every cell per step for no gain at that range. When the likelihood puts
all the mass more than 575 nats below its maximum, the update is redone relative to the best
tile that holds mass instead, so nothing underflows.

Convolution: ``conv="direct"`` runs the row pass as a banded sparse product and the column pass
with :func:`scipy.ndimage.correlate1d`: exact to rounding, and the fastest for the kernels of
odometry noise (a few cells); ``"fft"`` (zero-padded real FFT) wins only for very wide kernels,
and rounds cells below about 1e-16 of the largest to noise (clipped at 0); ``"auto"`` uses
direct up to :data:`~wag.filter.lattice.DIRECT_MAX_TAPS` taps.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from wag.filter.base import BayesFilter, check_models, finite_xy
from wag.filter.cells import cells_per_tile
from wag.filter.fine import FineMeasurement
from wag.filter.lattice import (
    DIRECT_MAX_TAPS,
    convolve_direct,
    convolve_fft,
    discrete_gaussian,
    discrete_gaussian_at,
    place,
)
from wag.filter.measurement import MeasurementModel
from wag.filter.motion import MotionModel
from wag.filter.record import StepCallback, StepRecord
from wag.geo import TileGrid

#: Below this total the cheap update (likelihood relative to its maximum) is redone in logs.
_TINY = 1e-250


class GridFilter(BayesFilter):
    """Exact grid Bayes filter over east/north position on ``grid`` (see the module doc).

    Args:
        grid: the tile grid the similarity vectors refer to (flat tile order ``i * cols + j``).
        measurement: a measurement model (the same object a particle filter would use).
        motion: the motion model (default 2 % odometry noise).
        cell_m: cell side in metres; it must divide the tile size (``None``: a quarter tile).
        conv: ``"auto"``, ``"direct"`` or ``"fft"`` (see the module doc).
        callbacks: step callbacks (:class:`~wag.filter.record.StepCallback`).
        compute_metrics: put a :class:`~wag.filter.metrics.MetricsCollector` first among them.
        copy_records: the records ``step()`` returns own copies of their arrays (``False``:
            views of the filter's buffers, valid until the next step).
        floor: the mixing floor ``eps`` in ``[0, 1)``: after each prediction the posterior
            becomes ``(1 - eps) p + eps * sum(p) / n_cells``, a uniform share that no
            measurement can drive to zero, so a belief on the wrong place (a kidnapped robot)
            can move to where the measurements point (the grid filter's counterpart of
            :mod:`wag.filter.recovery`). 0 (default): the exact filter.

    The filter draws nothing at random: a run is a deterministic function of its inputs.
    """

    #: the posterior is normalised in the update: nothing to resample
    resamples = False

    def __init__(
        self,
        grid: TileGrid,
        measurement: MeasurementModel,
        motion: MotionModel | None = None,
        cell_m: float | None = None,
        conv: str = "auto",
        callbacks: Sequence[StepCallback] = (),
        compute_metrics: bool = True,
        copy_records: bool = True,
        floor: float = 0.0,
    ) -> None:
        check_models(grid, measurement, motion)
        if not (0 <= floor < 1):
            raise ValueError(f"floor must be a number in [0, 1); got {floor!r}")
        self.floor = float(floor)
        if conv not in ("auto", "direct", "fft"):
            raise ValueError(f"conv must be 'auto', 'direct' or 'fft'; got {conv!r}")
        k = cells_per_tile(grid.tile_m, cell_m)
        super().__init__(grid, measurement, motion, callbacks, compute_metrics, copy_records)
        self.k = k
        self.cell_m = grid.tile_m / self.k
        self.rows, self.cols = grid.rows * self.k, grid.cols * self.k
        self.n = self.rows * self.cols
        self.conv = conv
        self.likelihood = "table"  # the per-tile log-likelihood, spread to the cells
        self._p = np.zeros((self.rows, self.cols))  # the posterior, north-up
        self._q = np.zeros((self.rows, self.cols))  # work buffer (swapped with _p)
        self._logw = np.empty(self.n)
        self._ll = np.empty(grid.n_tiles)
        self._f = np.empty(grid.n_tiles)  # the likelihood relative to its maximum
        self._fcols = np.empty((grid.rows, self.cols))  # per tile row and cell column
        self._frow = np.empty((grid.rows, self.cols))
        self._fmix, self._nb = np.empty((grid.rows, grid.cols)), np.empty((grid.rows, grid.cols))
        self.offset_xy = np.zeros(2)  # the lattice's sub-cell offset (dx, dy), metres
        x_min, _, _, y_max = grid.bounds
        self._x = x_min + (np.arange(self.cols) + 0.5) * self.cell_m  # (cols,) without offset
        self._y = y_max - (np.arange(self.rows) + 0.5) * self.cell_m  # (rows,)
        base = np.empty((self.rows, self.cols, 2), dtype=np.float32)
        base[..., 0], base[..., 1] = self._x[None, :], self._y[:, None]
        self._base = base.reshape(self.n, 2)
        self._xy = self._base.copy()
        self._work: tuple[np.ndarray, np.ndarray] | None = None

    # -- initialisation -------------------------------------------------------------------
    def _lattice_at(self, xy: np.ndarray) -> tuple[int, int]:
        """Align the lattice on the point ``xy`` (2,): return the ``(row, col)`` of the cell
        holding it (off the array if ``xy`` is off the map) and set the offset so that the point
        is exactly that cell's."""
        x_min, _, _, y_max = self.grid.bounds
        h = self.cell_m
        c0 = math.floor((xy[0] - x_min) / h)
        r0 = math.ceil((y_max - xy[1]) / h) - 1
        self._set_offset(xy[0] - (x_min + (c0 + 0.5) * h), xy[1] - (y_max - (r0 + 0.5) * h))
        return r0, c0

    def _set_offset(self, dx: float, dy: float) -> None:
        self.offset_xy[:] = (dx, dy)
        np.add(
            self._base.view(np.complex64)[:, 0],
            np.complex64(complex(dx, dy)),
            out=self._xy.view(np.complex64)[:, 0],
        )

    def _reset(self) -> None:
        self._initialised, self.t = True, 0

    def init_gaussian(self, mean_xy: np.ndarray, sigma_m: float) -> None:
        """Prior ``N(mean_xy, sigma_m^2 I)`` as the discrete Gaussian on the lattice aligned on
        ``mean_xy`` (exact mean and variance per axis), cut to the map and normalised there (as
        the particle filter's off-map particles weigh nothing)."""
        mean = finite_xy(mean_xy, "mean_xy", (2,))
        if isinstance(sigma_m, bool) or not isinstance(sigma_m, numbers.Real):
            raise ValueError(f"sigma_m must be a number of metres >= 0; got {sigma_m!r}")
        if not (0 <= sigma_m < math.inf):
            raise ValueError(f"sigma_m must be a finite number of metres >= 0; got {sigma_m!r}")
        r0, c0 = self._lattice_at(mean)
        t = (float(sigma_m) / self.cell_m) ** 2
        py = discrete_gaussian_at(np.arange(self.rows) - r0, t)
        px = discrete_gaussian_at(np.arange(self.cols) - c0, t)
        total = float(py.sum()) * float(px.sum())
        if not total > 0:
            raise ValueError(
                f"the initial Gaussian (mean {mean.tolist()} m, sigma {sigma_m} m) puts no mass "
                f"on the map {self.grid.bounds}; centre it on the map or widen it"
            )
        np.multiply(py[:, None], px[None, :], out=self._p)
        self._p *= 1.0 / float(self._p.sum())
        self._reset()

    def init_at(self, xy: np.ndarray) -> None:
        """All the mass on the point ``xy`` (2,) metres (the paper's Singapore start); the
        lattice is aligned on it, so the start is exact."""
        a = finite_xy(xy, "xy", (2,))
        if not self.grid.contains(a[None])[0]:
            raise ValueError(f"xy {a.tolist()} is off the map {self.grid.bounds}")
        self.init_gaussian(a, 0.0)

    def init_uniform(self) -> None:
        """Uniform over the whole grid (global localisation)."""
        self._set_offset(0.0, 0.0)
        self._p.fill(1.0 / self.n)
        self._reset()

    @property
    def posterior(self) -> np.ndarray:
        """``(rows, cols)`` float64 posterior, north-up (a view: copy to keep)."""
        return self._p

    @property
    def cells_xy(self) -> np.ndarray:
        """``(rows * cols, 2)`` float32 east/north metres of the cell points (a view)."""
        return self._xy

    # -- one step -------------------------------------------------------------------------
    def _start_info(self) -> dict[str, Any]:
        return {
            "filter": "grid",
            "cells": {"rows": self.rows, "cols": self.cols, "cell_m": self.cell_m},
            "grid": self.grid.to_dict(),
            "measurement": repr(self.measurement),
            "motion": repr(self.motion),
            "conv": self.conv,
        }

    def _predict(self, odometry_xy: np.ndarray) -> float:
        """Shift by the ``(2,)`` odometry and convolve with the motion noise; returns the mass
        that left the map."""
        u = np.asarray(odometry_xy, dtype=np.float64).reshape(-1)
        if u.shape != (2,) or not np.all(np.isfinite(u)):
            raise ValueError(
                "odometry_xy must be a finite (2,) east/north displacement in metres; "
                f"got {odometry_xy!r}"
            )
        h = self.cell_m
        zx, zy = (self.offset_xy[0] + u[0]) / h, (self.offset_xy[1] + u[1]) / h
        nx, ny = math.floor(zx + 0.5), math.ceil(zy - 0.5)  # whole cells east, north
        self._set_offset((zx - nx) * h, (zy - ny) * h)
        down, right = -ny, nx
        kernel = discrete_gaussian((self.motion.sigma_m(u) / h) ** 2)
        if len(kernel) == 1:
            place(self._p, self._q, down, right)
        elif self.conv == "direct" or (self.conv == "auto" and len(kernel) <= DIRECT_MAX_TAPS):
            shape = (self.rows, self.cols + len(kernel) - 1)
            if self._work is None or self._work[0].shape != shape:  # kept while the width holds
                self._work = (np.empty(shape), np.empty(shape))
            convolve_direct(self._p, kernel, down, right, out=self._q, work=self._work)
        else:
            convolve_fft(self._p, kernel, down, right, out=self._q)
        self._p, self._q = self._q, self._p
        total = float(self._p.sum())
        if self.floor > 0:  # the mixing floor (class doc)
            self._p *= 1.0 - self.floor
            self._p += self.floor * total / self.n
        return max(0.0, 1.0 - total)

    def _weight(self, s: np.ndarray, fine: FineMeasurement | None) -> bool:
        """The update: the coarse measurement, then (unless degenerate) the fine one
        (:meth:`update_fine`, evaluated at the cells within the crop lattice)."""
        degenerate = self._update(s)
        if fine is not None and not degenerate:
            degenerate = self.update_fine(fine)
        return degenerate

    def _update(self, s: np.ndarray) -> bool:
        """Multiply by the likelihood and normalise. Returns ``True`` (degenerate) when the
        product has no mass (no likelihood anywhere the posterior is, or a NaN): the predicted
        posterior is kept (uniform if the map lost it all)."""
        ll = self.measurement.tile_log_likelihood(s, out=self._ll)
        m = float(ll.max())
        pred, post = self._p, self._q
        if math.isfinite(m):
            f = np.subtract(ll, m, out=self._f)
            total = self._multiply(np.exp(f, out=f), pred, post)
            if not total > _TINY and math.isfinite(total):  # the mass sits far down: rescale
                k, gr, gc = self.k, self.grid.rows, self.grid.cols
                mass = pred.reshape(gr, k, gc, k).sum(axis=(1, 3)).reshape(-1)
                with np.errstate(divide="ignore"):
                    top = float(np.max(ll + np.log(mass)))
                if math.isfinite(top):
                    f = np.minimum(ll - top, 700.0, out=self._f)
                    total = self._multiply(np.exp(f, out=f), pred, post)
            if total > 0 and math.isfinite(total):
                post *= 1.0 / total
                self._p, self._q = post, pred
                return False
        total = float(pred.sum())
        if total > 0:
            pred *= 1.0 / total
        else:
            pred.fill(1.0 / self.n)
        return True

    def update_fine(self, fine: FineMeasurement) -> bool:
        """Multiply by the fine likelihood (:mod:`wag.filter.fine`) and normalise. Off the crop
        lattice it is one constant, so only the block of cells whose points lie within the
        lattice's bounds is touched (the factor there taken relative to that constant).
        ``True`` (degenerate) if the product has no mass; the posterior is then unchanged."""
        x0, y0, x1, y1 = fine.bounds
        dx, dy = self.offset_xy
        h = self.cell_m
        c_lo = max(0, math.ceil((x0 - dx - self._x[0]) / h))
        c_hi = min(self.cols, math.floor((x1 - dx - self._x[0]) / h) + 1)
        r_lo = max(0, math.ceil((self._y[0] + dy - y1) / h))
        r_hi = min(self.rows, math.floor((self._y[0] + dy - y0) / h) + 1)
        if c_lo >= c_hi or r_lo >= r_hi:
            return False  # no cell on the lattice: the factor is the same everywhere
        cells = self._xy.reshape(self.rows, self.cols, 2)[r_lo:r_hi, c_lo:c_hi].reshape(-1, 2)
        ll = fine.log_likelihood_xy(cells) - fine.outside
        block = self._p[r_lo:r_hi, c_lo:c_hi]
        before = block.copy()
        block *= np.exp(np.minimum(ll, 700.0)).reshape(block.shape)
        total = float(self._p.sum())
        if not (total > 0 and math.isfinite(total)):
            block[:] = before
            return True
        self._p *= 1.0 / total
        return False

    def _multiply(self, factor: np.ndarray, p: np.ndarray, out: np.ndarray) -> float:
        """``out = p`` times the per-tile ``factor`` ``(n_tiles,)`` (linear likelihood) spread to
        the cells; returns ``out.sum()``.

        A cell stands for the square of side ``h`` centred on its point. With the lattice offset
        the squares of the cells along one side of each tile straddle the tile edge by
        ``|offset| / h`` of their width: those cells take the overlap-weighted mean of the two
        tiles' factors (of four at the corners; zero off the map). So the tile edges stay where
        they are, instead of moving with the offset (an error of up to half a cell)."""
        k, gr, gc = self.k, self.grid.rows, self.grid.cols
        f = factor.reshape(gr, gc)
        dx, dy = self.offset_xy / self.cell_m
        # per tile row, one factor per cell column: the columns whose squares straddle a tile
        # edge (the last of each tile if dx > 0, the first if dx < 0) mix in the neighbour tile
        # (preallocated buffers: fresh ones cost page faults every step)
        fcols, frow, fmix, nb = self._fcols, self._frow, self._fmix, self._nb
        fcols.reshape(gr, gc, k)[:] = f[:, :, None]
        if dx != 0:
            ex, jx = (1, k - 1) if dx > 0 else (-1, 0)
            np.subtract(place(f, nb, 0, -ex), f, out=fmix)  # f + |dx| (neighbour - f)
            fmix *= abs(dx)
            fmix += f
            fcols[:, jx::k] = fmix
        p3, o3 = p.reshape(gr, k, self.cols), out.reshape(gr, k, self.cols)
        np.multiply(p3, fcols[:, None, :], out=o3)
        if dy != 0:  # the straddling cell row: the first of each tile (north) if dy > 0
            ey, iy = (-1, 0) if dy > 0 else (1, k - 1)
            np.subtract(place(fcols, frow, -ey, 0), fcols, out=frow)
            frow *= abs(dy)
            frow += fcols
            np.multiply(p3[:, iy, :], frow, out=o3[:, iy, :])
        return float(out.sum())

    def _estimate(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Posterior mean ``(2,)``, MAP cell point ``(2,)`` (float64 metres) and
        ``1 / sum(p^2)``."""
        p = self._p
        dx, dy = self.offset_xy
        # einsum, not BLAS: a threaded ddot spins against the other threads of the process
        px, py = p.sum(axis=0), p.sum(axis=1)
        mean = np.array([np.einsum("i,i->", px, self._x), np.einsum("i,i->", py, self._y)])
        mean += (dx, dy)
        r, c = divmod(int(np.argmax(p)), self.cols)
        map_xy = np.array([self._x[c] + dx, self._y[r] + dy])
        flat = p.reshape(-1)
        return mean, map_xy, 1.0 / float(np.einsum("i,i->", flat, flat))

    def _record(
        self,
        s: np.ndarray,
        estimate: tuple[np.ndarray, np.ndarray, float],
        degenerate: bool,
        lost: float,
        truth_xy: np.ndarray | None,
        extra: dict[str, Any] | None,
        timing_s: dict[str, float],
    ) -> StepRecord:
        """The cells as particles (views of the buffers; ``resampled`` is always ``False``),
        the posterior image and the MAP cell in ``extra``, the mass lost in ``metrics``."""
        estimate_xy, map_xy, ess = estimate
        rec = GridRecord(
            step=self.t,
            particles_xy=self._xy,
            log_weights=None,
            estimate_xy=estimate_xy,
            ess=ess,
            similarity=s,
            truth_xy=truth_xy,
            degenerate=degenerate,
            resampled=False,
            timing_s=timing_s,
            extra={**(extra or {}), "posterior": self._p, "map_xy": map_xy},
            metrics={"mass_lost": lost},
            weights=self._p.reshape(-1),
        )
        rec.log_buffer = self._logw
        return rec

    def _keep(self, rec: StepRecord) -> None:
        """Give ``rec`` its own copies of the cell points, log-weights and posterior, and drop
        its view of the weights."""
        rec.particles_xy, rec.log_weights = self._xy.copy(), rec.log_weights.copy()
        rec.extra["posterior"], rec.weights = self._p.copy(), None

    def _resample(self, rec: StepRecord) -> None:
        """Nothing: the grid filter keeps every cell (normalised in the update)."""


class GridRecord(StepRecord):
    """The grid filter's :class:`~wag.filter.record.StepRecord`: ``log_weights`` is
    ``log(weights)`` (``-inf`` for an empty cell), computed when first read, into ``log_buffer``
    when set (a million logs cost 1.3 ms a step, and the metrics use the linear weights)."""

    _log: np.ndarray | None = None
    log_buffer: np.ndarray | None = None

    @property  # type: ignore[override]
    def log_weights(self) -> np.ndarray:
        if self._log is None:
            with np.errstate(divide="ignore"):
                self._log = np.log(self.weights, out=self.log_buffer)
        return self._log

    @log_weights.setter
    def log_weights(self, value: np.ndarray | None) -> None:
        self._log = value
