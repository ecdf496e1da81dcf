"""Lost and found: detecting that a filter has lost its agent, and sensor resetting.

A filter that has converged on the wrong place, or whose robot was lifted and carried off (a
kidnapping), keeps weighting particles that the measurements no longer support. WAG's particle
filter (the paper, Sec. III) has no way back: its particles only move by odometry. This module
gives it one, in the two parts of augmented Monte Carlo localisation (Thrun, Burgard, Fox,
*Probabilistic Robotics*, Table 8.3) with Lenser and Veloso's sensor resetting (ICRA 2000) as
the source of the new particles:

**Detect.** Each step's measurement likelihood under the current belief,

    w_avg,t = sum_i w_(t-1),i p(z_t | x_i)        (the weights before the measurement)

is the evidence the belief gives the measurement. ``p(z | x)`` is the measurement model without
its normalising constant: for the paper's Gaussian (Eq. 4) ``exp(-z^2 / 2 sigma^2)`` of
``z = max(s) - s_k``, 1 at the best tile, so ``w_avg`` lies in ``[0, 1]`` whatever the map's
size. Two exponential averages follow it, a short one and a long one,

    w_fast <- w_fast + a_fast (w_avg - w_fast),      w_slow <- w_slow + a_slow (w_avg - w_slow),

and the **lost score** is ``1 - w_fast / w_slow`` clipped to ``[0, 1]``: 0 while the recent
measurements fit the belief as well as they have lately, near 1 when they stopped fitting. A
single poor panorama moves ``w_fast`` by ``a_fast`` of the drop only; a kidnapping drops
``w_avg`` by one or two orders of magnitude at every step after it. Both averages start at the
first step's ``w_avg``. While the filter converges, ``w_avg`` rises, ``w_fast`` leads
``w_slow`` and the score stays 0: an ordinary run is not touched. The effective sample size
after the weighting (``ess / N``, the record's ``ess``) is tracked beside it: its collapse is
the other sign of a belief that the measurement contradicts (:attr:`LostDetector.ess_frac`).

**Recover.** When the score exceeds ``threshold``, a share ``max_fraction * (lost - threshold)
/ (1 - threshold)`` of the particles is replaced, after the resampling, by particles drawn from
the measurement itself: a tile among the ``top_tiles`` of this step's similarity, with
probability proportional to its likelihood ``p(z | tile)``, then a position uniform in it (a
pose filter's: a (tile, heading bin) cell, a heading uniform in the bin). The injected particles
carry the resampled cloud's uniform weight, so the step's estimate (taken before the injection)
is unchanged and the next measurement weighs them against the rest. Thrun's rule injects
``max(0, 1 - w_fast / w_slow)``; the threshold keeps the noise of single poor measurements out.

Everything here is O(tiles) once a step (the top tiles: ``np.argpartition``) plus O(injected
particles) on the steps that inject: nothing on the steps that do not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: the defaults of :class:`Recovery` (the experiments' ``system.recovery`` group)
RECOVERY_DEFAULTS: dict[str, Any] = {
    "alpha_fast": 0.5,
    "alpha_slow": 0.05,
    "threshold": 0.6,
    "max_fraction": 0.3,
    "top_tiles": 256,
}


@dataclass(frozen=True)
class Recovery:
    """The settings of divergence detection and sensor resetting (module doc).

    Args:
        alpha_fast: the short-term average's rate ``a_fast`` (``0 < a_slow < a_fast <= 1``).
        alpha_slow: the long-term average's rate ``a_slow``.
        threshold: the lost score above which particles are injected, in ``[0, 1)``.
        max_fraction: the share of the particles injected at a lost score of 1, in ``[0, 1]``;
            0 detects and reports without injecting.
        top_tiles: how many of the step's best tiles (or a pose filter's (tile, bin) cells) the
            injected particles are drawn from.
    """

    alpha_fast: float = RECOVERY_DEFAULTS["alpha_fast"]
    alpha_slow: float = RECOVERY_DEFAULTS["alpha_slow"]
    threshold: float = RECOVERY_DEFAULTS["threshold"]
    max_fraction: float = RECOVERY_DEFAULTS["max_fraction"]
    top_tiles: int = RECOVERY_DEFAULTS["top_tiles"]

    def __post_init__(self) -> None:
        if not (0 < self.alpha_slow < self.alpha_fast <= 1):
            raise ValueError(
                "Recovery needs 0 < alpha_slow < alpha_fast <= 1; got alpha_slow="
                f"{self.alpha_slow!r}, alpha_fast={self.alpha_fast!r}"
            )
        if not (0 <= self.threshold < 1):
            raise ValueError(f"Recovery.threshold must be in [0, 1); got {self.threshold!r}")
        if not (0 <= self.max_fraction <= 1):
            raise ValueError(f"Recovery.max_fraction must be in [0, 1]; got {self.max_fraction!r}")
        if isinstance(self.top_tiles, bool) or int(self.top_tiles) != self.top_tiles:
            raise ValueError(f"Recovery.top_tiles must be a whole number; got {self.top_tiles!r}")
        if self.top_tiles < 1:
            raise ValueError(f"Recovery.top_tiles must be at least 1; got {self.top_tiles!r}")

    @classmethod
    def from_config(cls, conf: dict[str, Any] | None) -> Recovery | None:
        """The settings of a ``system.recovery`` group (``None`` or ``False``: no recovery)."""
        if not conf:
            return None
        return cls(**{**RECOVERY_DEFAULTS, **dict(conf)})

    def fraction(self, lost: float) -> float:
        """The share of the particles to inject at lost score ``lost`` (module doc)."""
        if not lost > self.threshold:
            return 0.0
        return self.max_fraction * min(1.0, (lost - self.threshold) / (1.0 - self.threshold))


class LostDetector:
    """The two averages of the evidence ``w_avg`` and the lost score (module doc).

    :meth:`update` takes ``log w_avg`` (``-inf`` when no particle supports the measurement at
    all: every particle off the map) and returns the lost score.
    """

    def __init__(self, recovery: Recovery) -> None:
        self.recovery = recovery
        self.w_fast = math.nan
        self.w_slow = math.nan
        self.lost = 0.0
        self.ess_frac = math.nan

    def reset(self) -> None:
        """Forget the averages (a new initialisation)."""
        self.w_fast = self.w_slow = math.nan
        self.lost = 0.0
        self.ess_frac = math.nan

    def update(self, log_w_avg: float) -> float:
        """Fold one step's evidence into the averages; return the lost score."""
        w = math.exp(log_w_avg) if log_w_avg > -math.inf else 0.0
        if not math.isfinite(w):
            w = 0.0
        r = self.recovery
        if math.isnan(self.w_slow):
            self.w_fast = self.w_slow = w
        else:
            self.w_fast += r.alpha_fast * (w - self.w_fast)
            self.w_slow += r.alpha_slow * (w - self.w_slow)
        if self.w_slow > 0:
            self.lost = min(1.0, max(0.0, 1.0 - self.w_fast / self.w_slow))
        else:  # no evidence ever: nothing to compare with
            self.lost = 0.0
        return self.lost


def top_cells(log_lik: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` best cells of a flat ``(n,)`` per-cell log-likelihood and the probability of
    each, proportional to its likelihood: ``(index (k,) int64, p (k,) float64)``."""
    ll = np.asarray(log_lik, dtype=np.float64).reshape(-1)
    k = min(int(k), ll.size)
    idx = np.argpartition(ll, ll.size - k)[ll.size - k :] if k < ll.size else np.arange(ll.size)
    sub = ll[idx]
    m = float(sub.max())
    if not math.isfinite(m):
        return idx.astype(np.int64), np.full(idx.size, 1.0 / idx.size)
    p = np.exp(sub - m)
    return idx.astype(np.int64), p / p.sum()


def draw_in_tiles(
    grid: Any, tiles: np.ndarray, p: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` positions ``(n, 2)`` float64: a tile of ``tiles`` drawn with probabilities ``p``,
    then a point uniform in it; also the drawn entries of ``tiles``' positions ``(n,)``."""
    pick = rng.choice(len(tiles), size=n, p=p)
    centre = grid.center_xy_of_index(np.asarray(tiles)[pick])
    half = 0.5 * float(grid.tile_m)
    return centre + rng.uniform(-half, half, size=(n, 2)), pick
