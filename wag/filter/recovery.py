"""Lost and found: detecting that a filter has lost its agent, and sensor resetting.

A filter that has converged on the wrong place, or whose robot was lifted and carried off (a
kidnapping), keeps weighting particles that the measurements no longer support. WAG's particle
filter (the paper, Sec. III) has no way back: its particles only move by odometry. This module
gives it one, in the two parts of augmented Monte Carlo localisation (Thrun, Burgard, Fox,
*Probabilistic Robotics*, Table 8.3) with Lenser and Veloso's sensor resetting (ICRA 2000) as
the source of the new particles:

**Detect.** The belief and a second hypothesis compete for each measurement: that the agent is
not where the belief says but anywhere on the map (a uniform prior over the tiles). Their
evidence for the step's measurement ``z_t`` is

    w_avg,t = sum_i w_(t-1),i p(z_t | x_i)      (the belief: its weights before the measurement)
    w_uni,t = (1 / n) sum_k p(z_t | tile k)     (anywhere: every tile alike)

with ``p(z | x)`` the measurement model (for the paper's Gaussian, Eq. 4, on
``z = max(s) - s_k``). The **lost score** is the posterior probability of the second hypothesis,
the two-component mixture's Bayes update with a per-step hazard ``h`` (the prior chance that
the agent was carried off since the last step):

    prior_t = lost_(t-1) (1 - h) + (1 - lost_(t-1)) h
    lost_t = prior_t w_uni,t / (prior_t w_uni,t + (1 - prior_t) w_avg,t)

(a two-state chain that switches either way with probability ``h``, so the belief always keeps
a prior share of at least ``h``: a filter sure it is lost can still be shown found).

It is the share of the posterior that a mixing floor of ``h`` (the grid filter's
:class:`~wag.filter.grid.GridFilter` ``floor``) would put on the uniform part. While the belief
explains the measurements better than the map at large (``w_avg > w_uni``: the log Bayes factor
``log(w_avg / w_uni)`` of an ordinary Chicago run is about +3 a step, rarely below -2), the
score stays near ``h``; after a kidnapping the belief explains them no better than a random
place, or far worse (-2 to -48 at the jump in our runs), and the score goes to 1 within one or
two steps. This is the same evidence that augmented MCL (Thrun, Burgard, Fox, *Probabilistic
Robotics*, Table 8.3) follows with two exponential averages of ``w_avg``; dividing by
``w_uni`` takes out how informative the step's image is, which the averages cannot tell from
a kidnapping on a stretch of poor images (they raised false alarms on a third of our ordinary
runs). The effective sample size after the weighting (the record's ``ess``) is tracked beside
it; a belief the measurement contradicts collapses it, but so does any sharp measurement.

**Recover.** When the score exceeds ``threshold``, a share ``min(lost, max_fraction)`` of the
particles is replaced, after the resampling, by particles drawn from the measurement itself: a
tile among the ``top_tiles`` of this step's similarity, with probability proportional to its
likelihood ``p(z | tile)`` (the uniform hypothesis's posterior, truncated to its best tiles),
then a position uniform in it (a pose filter's: a (tile, heading bin) cell, a heading uniform
in the bin). The injected particles carry the resampled cloud's uniform weight, so the step's
estimate (taken before the injection) is unchanged and the next measurement weighs them against
the rest. The score then keeps only the part the injected share did not cover, ``(lost - f) /
(1 - f)`` for a share ``f``: a filter sure it is lost (a score near 1, at most half the cloud
injected a step) goes on injecting at each step until its belief explains the measurements
again, the old cloud halving each time.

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
    "hazard": 0.01,
    "threshold": 0.5,
    "max_fraction": 0.5,
    "top_tiles": 256,
}


@dataclass(frozen=True)
class Recovery:
    """The settings of divergence detection and sensor resetting (module doc).

    Args:
        hazard: the prior probability per step that the agent was carried off, ``h`` in
            ``(0, 1)``.
        threshold: the lost score above which particles are injected, in ``[0, 1)``.
        max_fraction: the largest share of the particles injected in one step, in ``[0, 1]``;
            0 detects and reports without injecting.
        top_tiles: how many of the step's best tiles (or a pose filter's (tile, bin) cells) the
            injected particles are drawn from.
    """

    hazard: float = RECOVERY_DEFAULTS["hazard"]
    threshold: float = RECOVERY_DEFAULTS["threshold"]
    max_fraction: float = RECOVERY_DEFAULTS["max_fraction"]
    top_tiles: int = RECOVERY_DEFAULTS["top_tiles"]

    def __post_init__(self) -> None:
        if not (0 < self.hazard < 1):
            raise ValueError(f"Recovery.hazard must be in (0, 1); got {self.hazard!r}")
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
        return min(float(lost), self.max_fraction)


class LostDetector:
    """The lost score's recursion (module doc): :meth:`update` takes the step's ``log w_avg``
    and ``log w_uni`` (``-inf`` for no support at all) and returns the score; :meth:`absorbed`
    says a share of the particles took the uniform hypothesis in (an injection)."""

    def __init__(self, recovery: Recovery) -> None:
        self.recovery = recovery
        self.lost = 0.0
        self.log_bayes_factor = math.nan  # log(w_avg / w_uni) of the last step

    def reset(self) -> None:
        """Forget the score (a new initialisation)."""
        self.lost = 0.0
        self.log_bayes_factor = math.nan

    def update(self, log_w_avg: float, log_w_uni: float) -> float:
        """Fold one step's evidence into the score; return it."""
        h = self.recovery.hazard
        prior = self.lost * (1.0 - h) + (1.0 - self.lost) * h  # in [h, 1 - h]
        if log_w_uni == -math.inf and log_w_avg == -math.inf:
            self.log_bayes_factor = math.nan  # nothing supports anything: keep the prior
            self.lost = prior
            return self.lost
        self.log_bayes_factor = log_w_avg - log_w_uni
        a = math.log(prior) + log_w_uni
        b = math.log1p(-prior) + log_w_avg if prior < 1.0 else -math.inf
        top = max(a, b)
        if top == -math.inf:  # the belief has no weight and the map no evidence
            self.lost = prior
            return self.lost
        self.lost = math.exp(a - top) / (math.exp(a - top) + math.exp(b - top))
        return self.lost

    def absorbed(self, fraction: float) -> None:
        """A share ``fraction`` of the particles now holds the relocated hypothesis (they were
        injected): the part of the score they do not cover, ``(lost - fraction) / (1 -
        fraction)``, carries on (the mixture's uniform weight not yet in the cloud)."""
        f = float(fraction)
        self.lost = 0.0 if f >= 1.0 else max(0.0, self.lost - f) / (1.0 - f)


def log_mean_exp(ll: np.ndarray) -> float:
    """``log(mean(exp(ll)))`` of a flat array of log-likelihoods, without overflow (``-inf``
    when every entry is)."""
    m = float(np.max(ll))
    if not math.isfinite(m):
        return -math.inf
    return m + math.log(float(np.exp(ll - m).mean()))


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
