"""Headings in degrees clockwise from north (0 north, 90 east, the panorama's azimuth), as the
pose filters (:mod:`wag.filter.pose`, :mod:`wag.filter.pose_grid`) keep them: wrapping into
``[0, 360)``, signed differences in ``(-180, 180]``, priors (uniform, a compass), the heading bin
of the pose-aware similarity and the circular mean with its spread.

The heading bins: ``K`` bins, bin ``k`` centred at ``360 k / K``;
``bin(theta) = floor(theta K / 360 + 1/2) mod K`` (:func:`heading_bin`, the nearest centre).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

_F360 = np.float32(360.0)


def wrap_deg(a: np.ndarray, work: np.ndarray | None = None) -> np.ndarray:
    """``a`` (float32 degrees, any real value) wrapped in place into ``[0, 360)``.

    ``a - 360 floor(a / 360)``, then values that float32 rounded up to exactly 360 (a tiny
    negative angle) set to 0. A few vectorised passes, several times faster than
    ``np.remainder``. ``work``: an optional float32 buffer of ``a``'s shape."""
    q = np.multiply(a, np.float32(1.0 / 360.0), out=work)
    np.floor(q, out=q)
    q *= _F360
    a -= q
    np.subtract(a, _F360, out=a, where=a >= _F360)
    np.add(a, _F360, out=a, where=a < 0)
    return a


def heading_difference_deg(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray | float:
    """``a - b`` wrapped into ``(-180, 180]`` degrees (float64)."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    d = 180.0 - np.mod(180.0 - d, 360.0)
    return float(d) if d.ndim == 0 else d


def uniform_heading_deg(n: int, rng: np.random.Generator) -> np.ndarray:
    """``(n,)`` float32 headings uniform over ``[0, 360)`` degrees (no prior on the heading)."""
    return wrap_deg((rng.random(n) * 360.0).astype(np.float32))


def compass_heading_deg(
    n: int, heading_deg: float, sigma_deg: float, rng: np.random.Generator
) -> np.ndarray:
    """``(n,)`` float32 headings from a compass prior ``N(heading_deg, sigma_deg^2)``, wrapped
    into ``[0, 360)`` degrees (``sigma_deg = 0``: all at ``heading_deg``)."""
    mu, s = finite_deg(heading_deg, "heading_deg"), finite_deg(sigma_deg, "heading_sigma_deg")
    if s < 0:
        raise ValueError(f"heading_sigma_deg must be >= 0 degrees; got {sigma_deg!r}")
    return wrap_deg((mu + s * rng.standard_normal(n)).astype(np.float32))


def circular_mean_deg(
    headings_deg: np.ndarray, weights: np.ndarray | None = None
) -> tuple[float, float, float]:
    """Weighted circular mean of headings in degrees: ``(mean in [0, 360), spread, R)``.

    ``R = |sum_k w_k exp(i theta_k)|`` (weights normalised to sum 1) is the mean resultant
    length; the circular spread is ``sqrt(-2 ln R)`` in degrees (the standard deviation of a
    wrapped normal of that ``R``); ``R = 0`` gives a spread of ``inf`` and a mean of 0."""
    th = np.deg2rad(np.asarray(headings_deg, np.float64))
    w = np.full(th.shape, 1.0 / th.size) if weights is None else np.asarray(weights, np.float64)
    c, s = float(np.sum(w * np.cos(th))), float(np.sum(w * np.sin(th)))
    return circular_stats(c / float(w.sum()), s / float(w.sum()))


def circular_stats(c: float, s: float) -> tuple[float, float, float]:
    """``(mean in [0, 360), spread, R)`` in degrees from the weighted means ``c`` of
    ``cos theta`` and ``s`` of ``sin theta``: ``R = hypot(c, s)`` (clipped to 1), the mean
    ``atan2(s, c)``, the spread ``sqrt(-2 ln R)`` (``inf`` and a mean of 0 when ``R`` is 0 to
    rounding, under 1e-12)."""
    r = min(1.0, math.hypot(c, s))
    r = 0.0 if r < 1e-12 else r  # cancelled to rounding: no direction
    mean = math.degrees(math.atan2(s, c)) % 360.0 if r > 0 else 0.0
    spread = math.degrees(math.sqrt(-2.0 * math.log(r))) if r > 0 else math.inf
    return (0.0 if mean >= 360.0 else mean), spread, r


def finite_deg(x: Any, name: str) -> float:
    """``x`` as a float, a finite number of degrees, else a ``ValueError`` naming ``name``."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or not math.isfinite(x):
        raise ValueError(f"{name} must be a finite number of degrees; got {x!r}")
    return float(x)


def heading_bin(heading_deg: np.ndarray | float, n_bins: int) -> np.ndarray:
    """``int64`` heading bin of ``heading_deg`` among ``n_bins``: the nearest centre
    ``360 k / K``, ``floor(theta K / 360 + 1/2) mod K`` (float64, the reference the filters'
    float32 kernels follow)."""
    u = np.asarray(heading_deg, np.float64) * (n_bins / 360.0)
    return np.floor(u + 0.5).astype(np.int64) % n_bins
