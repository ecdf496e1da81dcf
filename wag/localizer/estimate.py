"""What one :meth:`wag.localizer.Localizer.step` returns: :class:`Estimate`.

The estimate is the filter's: the weighted mean of the particles (or of the grid filter's
cells), with their weighted covariance and the mass within a radius. The convergence flag needs
no truth: ``converged`` is ``mass_within(tile_m) >= converged_mass`` (default
:data:`CONVERGED_MASS`), i.e. at least 90 % of the probability lies within one tile side of the
estimate. It is the truth-free reading of the experiments' criterion (the particles' RMS distance
to the truth within one tile): a cloud spread over several look-alike places, or still over the
whole city, is not converged; one that has settled on a single place is, even when a few percent
of it linger elsewhere. Converged means concentrated, not right: a cloud that settled on a
look-alike place is converged too (only the truth, or a later disagreement, can tell).

A camera localiser (a pose filter over position and heading, ReWAG) also reports the heading:
the weighted circular mean of the particles' headings (degrees clockwise from north, in ``[0,
360)``) and its circular spread ``sqrt(-2 ln R)`` in degrees (``R`` the length of the weighted
mean unit vector: 0 for one heading, large for a heading spread over the circle;
:func:`wag.filter.heading.circular_mean_deg`). ``converged`` stays the position's criterion.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wag.filter.metrics import mass_within
from wag.filter.record import StepRecord
from wag.geo import LocalFrame

#: Mass within one tile of the estimate above which :attr:`Estimate.converged` is set.
CONVERGED_MASS = 0.9


@dataclass
class Estimate:
    """The localiser's answer after one step.

    Attributes:
        step: 0-based step index.
        xy: ``(2,)`` float64 east/north metres in the tile database's frame.
        latlon: ``(2,)`` float64 degrees (``None`` when the database has no lat/lon frame).
        cov: ``(2, 2)`` float64 weighted covariance of the particles about ``xy``, m^2.
        spread_m: ``sqrt(trace(cov))``, the particles' RMS distance to ``xy``, metres.
        ess: effective sample size of the weights (number of particles or cells).
        converged: ``mass_within(tile_m) >= converged_mass`` (module doc).
        degenerate: every weight was zero and the filter kept the predicted cloud.
        record: the filter's step record (metrics, timings; its arrays may be views). With
            :meth:`mass_within` it holds the step's cloud (1.6 MB at 100,000 particles): keep
            the numbers you need rather than every estimate of a long drive.
        true_similarity, true_rank: with a known truth, the similarity of the true tile and
            its 0-based rank among all tiles (NaN and -1 without truth).
        timing_s: seconds per stage of this step: ``prepare`` (roll and resize), ``embed``
            (ground branch), ``similarity``, ``filter`` (predict, weight, estimate, resample),
            ``callbacks`` (metrics, logging, record copies), ``estimate`` (this object).
        heading_deg: a camera localiser's circular-mean heading of the camera, degrees
            clockwise from north in ``[0, 360)`` (``None`` for a panorama localiser).
        heading_spread_deg: its circular spread, degrees (module doc; ``None`` likewise).
        lost: the filter's lost score in ``[0, 1]`` (:mod:`wag.filter.recovery`: 0 while the
            measurements fit the belief, near 1 when they stopped fitting); ``None`` for a
            system without divergence detection.
        injected: particles the step's sensor resetting put in after it (0 without).
    """

    step: int
    xy: np.ndarray
    latlon: np.ndarray | None
    cov: np.ndarray
    spread_m: float
    ess: float
    converged: bool
    degenerate: bool
    record: StepRecord
    timing_s: dict[str, float] = field(default_factory=dict)
    true_similarity: float = float("nan")
    true_rank: int = -1
    heading_deg: float | None = None
    heading_spread_deg: float | None = None
    lost: float | None = None
    injected: int = 0
    _cloud: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    _valid: Callable[[], bool] | None = field(default=None, repr=False)

    def mass_within(self, radius_m: float, xy: Any = None) -> float:
        """Probability mass within ``radius_m`` metres (inclusive) of ``xy`` ``(2,)`` metres
        (default: the estimate itself)."""
        if self._cloud is None or (self._valid is not None and not self._valid()):
            raise RuntimeError(
                f"the cloud of step {self.step} is gone (a grid filter's cells change at the "
                "next step); call mass_within before the next step"
            )
        r = float(radius_m)
        if not r >= 0:
            raise ValueError(f"radius_m must be a number of metres >= 0; got {radius_m!r}")
        c = self.xy if xy is None else np.asarray(xy, dtype=np.float64).reshape(2)
        p, w = self._cloud
        return mass_within(p, w, c, r)


def make_estimate(
    record: StepRecord,
    tile_m: float,
    frame: LocalFrame | None,
    converged_mass: float = CONVERGED_MASS,
    valid: Callable[[], bool] | None = None,
) -> Estimate:
    """The :class:`Estimate` of a filter step's record (its particles and weights must still be
    the step's weighted cloud: a particle filter's copied record, or a grid filter's views
    before its next step, ``valid`` saying whether they still are)."""
    p = record.particles_xy
    w = record.weights
    if w is None:  # a copied record keeps the log-weights only
        w = np.exp(np.asarray(record.log_weights, dtype=np.float64))
        w /= w.sum()
    xy = np.asarray(record.estimate_xy, dtype=np.float64).reshape(2)
    dx = np.subtract(p[:, 0], xy[0], dtype=np.float64)
    dy = np.subtract(p[:, 1], xy[1], dtype=np.float64)
    # sums, not BLAS dots: a threaded ddot spins against torch's threads
    wx, dxx, dyy = w * dx, dx * dx, dy * dy
    cxx, cxy, cyy = float((w * dxx).sum()), float((wx * dy).sum()), float((w * dyy).sum())
    cov = np.array([[cxx, cxy], [cxy, cyy]], dtype=np.float64)
    np.add(dxx, dyy, out=dxx)  # squared distances to the estimate
    r2 = float(tile_m) ** 2
    m = float(np.multiply(w, dxx <= r2).sum())
    latlon = None if frame is None else np.asarray(frame.latlon_of_xy(xy[None])[0], np.float64)
    return Estimate(
        step=int(record.step),
        xy=xy,
        latlon=latlon,
        cov=cov,
        spread_m=float(np.sqrt(max(0.0, cov[0, 0] + cov[1, 1]))),
        ess=float(record.ess),
        converged=bool(m >= converged_mass),
        degenerate=bool(record.degenerate),
        record=record,
        heading_deg=_float_or_none(record.estimate_heading_deg),
        heading_spread_deg=_float_or_none(record.heading_spread_deg),
        lost=_float_or_none(record.lost),
        injected=int(record.injected),
        _cloud=(p, w),
        _valid=valid,
    )


def _float_or_none(v: Any) -> float | None:
    return None if v is None else float(v)
