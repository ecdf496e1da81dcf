"""The fine measurement: beyond the 60 m tile (the paper's future work, "improving localization
accuracy beyond the scale of the satellite image tile size").

Once the posterior is concentrated, the coarse measurement (one similarity per tile, Eq. 4) can
only keep the estimate inside its tile. The fine stage compares the query with aerial crops of a
tile's footprint centred on a square lattice of offsets around the estimate (spacing ``h``, for
example 15 m over +-90 m: 13 x 13 crops), embedded with the same aerial branch, and weights the
particles with a second likelihood:

* ``S_rc``: the cosine similarity of the query to the crop centred at lattice node ``(r, c)``
  (row ``r`` from the north, column ``c`` from the west);
* ``S(x)``: the similarity at any point ``x`` inside the lattice, bilinear between the four
  surrounding nodes;
* ``z(x) = max_rc S_rc - S(x)`` and ``log p(x) = log N(z(x); 0, sigma_f)``: the Gaussian of
  Eq. 4 taken over the crops instead of over the tiles, its ``sigma_f`` fitted on validation
  crops the way Eq. 4's is (:func:`wag.filter.measurement.fit_gaussian_sigma` of ``z`` at the
  true position);
* outside the lattice the crops say nothing: a point there takes the likelihood a point drawn
  uniformly over the lattice would have on average, ``log(mean_rc N(z_rc; 0, sigma_f))``, so the
  fine term neither favours nor kills the particles it cannot see.

:class:`FineMeasurement` is one step's lattice and similarities; its
:meth:`~FineMeasurement.log_likelihood_xy` is the interface both filters use
(:meth:`wag.filter.particle_filter.ParticleFilter.step` and
:meth:`wag.filter.grid.GridFilter.step` take ``fine=``). :class:`FineGate` decides, with no truth,
when the stage is on: when the mass within one tile of the estimate reaches a threshold.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from wag.filter.metrics import mass_within

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclass(frozen=True)
class FineMeasurement:
    """One step's fine measurement: a square lattice of crop similarities.

    Args:
        origin_xy: ``(2,)`` east/north metres of node ``(0, 0)``, the north-west corner.
        step_m: lattice spacing ``h`` (metres; node ``(r, c)`` is at
            ``origin + (c h, -r h)``).
        similarities: ``(rows, cols)`` cosine similarity of the query to each node's crop
            (``rows, cols >= 2``), finite.
        sigma: the Gaussian's standard deviation on ``z`` (cosine-similarity units).
    """

    origin_xy: np.ndarray
    step_m: float
    similarities: np.ndarray
    sigma: float

    def __post_init__(self) -> None:
        s = np.asarray(self.similarities, dtype=np.float64)
        if s.ndim != 2 or min(s.shape) < 2:
            raise ValueError(
                f"similarities must be a (rows, cols) lattice with rows, cols >= 2; got {s.shape}"
            )
        if not np.all(np.isfinite(s)):
            raise ValueError("the crop similarities hold NaN or infinite values")
        if not (self.step_m > 0 and math.isfinite(self.step_m)):
            raise ValueError(f"step_m must be a finite number of metres > 0; got {self.step_m}")
        if not (self.sigma > 0 and math.isfinite(self.sigma)):
            raise ValueError(f"sigma must be a finite number > 0; got {self.sigma}")
        o = np.asarray(self.origin_xy, dtype=np.float64).reshape(-1)
        if o.shape != (2,) or not np.all(np.isfinite(o)):
            raise ValueError(f"origin_xy must be finite (2,) metres; got {self.origin_xy!r}")
        object.__setattr__(self, "similarities", s)
        object.__setattr__(self, "origin_xy", o)

    @property
    def shape(self) -> tuple[int, int]:
        return self.similarities.shape  # type: ignore[return-value]

    def centres_xy(self) -> np.ndarray:
        """``(rows * cols, 2)`` float64 node positions, row-major from the north-west."""
        rows, cols = self.shape
        r, c = np.divmod(np.arange(rows * cols), cols)
        return self.origin_xy + np.stack([c * self.step_m, -r * self.step_m], axis=1)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the lattice's nodes."""
        rows, cols = self.shape
        x0, y1 = self.origin_xy
        return (x0, y1 - (rows - 1) * self.step_m, x0 + (cols - 1) * self.step_m, y1)

    @functools.cached_property
    def s_max(self) -> float:
        """The largest crop similarity (``z``'s reference)."""
        return float(self.similarities.max())

    def node_log_likelihood(self) -> np.ndarray:
        """``(rows, cols)`` float64 log-likelihood at the nodes."""
        return self._log_n(self.s_max - self.similarities)

    @functools.cached_property
    def outside(self) -> float:
        """The value off the lattice: ``log`` of the nodes' mean likelihood (computed once)."""
        ll = self.node_log_likelihood().ravel()
        top = float(ll.max())
        return top + math.log(float(np.mean(np.exp(ll - top))))

    def _log_n(self, z: np.ndarray) -> np.ndarray:
        return -0.5 * np.square(z / self.sigma) - (_LOG_SQRT_2PI + math.log(self.sigma))

    def interpolate(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear similarity at ``(N, 2)`` points: ``(values (N,) float64, inside (N,) bool)``
        (``values`` is meaningless where ``inside`` is false)."""
        p = np.asarray(xy)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"xy must be (N, 2) east/north metres; got shape {p.shape}")
        rows, cols = self.shape
        h = self.step_m
        u = (p[:, 0].astype(np.float64) - self.origin_xy[0]) / h  # column coordinate
        v = (self.origin_xy[1] - p[:, 1].astype(np.float64)) / h  # row coordinate
        inside = (u >= 0) & (u <= cols - 1) & (v >= 0) & (v <= rows - 1)
        c0 = np.clip(np.floor(u), 0, cols - 2).astype(np.intp)
        r0 = np.clip(np.floor(v), 0, rows - 2).astype(np.intp)
        fu = np.clip(u - c0, 0.0, 1.0)
        fv = np.clip(v - r0, 0.0, 1.0)
        s = self.similarities
        top = s[r0, c0] + fu * (s[r0, c0 + 1] - s[r0, c0])
        bottom = s[r0 + 1, c0] + fu * (s[r0 + 1, c0 + 1] - s[r0 + 1, c0])
        return top + fv * (bottom - top), inside

    def log_likelihood_xy(self, xy: np.ndarray) -> np.ndarray:
        """``(N,) float64`` fine log-likelihood at the ``(N, 2)`` points (see the module doc): the
        interface both filters call, the particle filter at its particles and the grid filter at
        its cells."""
        values, inside = self.interpolate(xy)
        ll = self._log_n(self.s_max - values)
        ll[~inside] = self.outside
        return ll

    def best_xy(self) -> np.ndarray:
        """``(2,)`` position of the node with the largest similarity (the fine stage alone)."""
        k = int(np.argmax(self.similarities))
        return self.centres_xy()[k]


def fine_z(measurement: FineMeasurement, xy: np.ndarray) -> np.ndarray:
    """``z(x) = max S - S(x)`` at ``(N, 2)`` points inside the lattice (the sample a fine sigma
    is fitted on when ``xy`` are the true positions); ``ValueError`` for a point outside."""
    values, inside = measurement.interpolate(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    if not np.all(inside):
        raise ValueError(f"{int((~inside).sum())} points lie outside the crop lattice")
    return measurement.s_max - values


@dataclass(frozen=True)
class FineGate:
    """When the fine stage is on, decided without the truth.

    The stage is on at step ``t`` when the weighted cloud of step ``t - 1`` (before resampling)
    holds at least ``threshold`` of its mass within ``radius_m`` (one tile) of its own estimate.
    The lattice is then centred on that estimate moved by the odometry: where the agent should
    be now.
    """

    threshold: float
    radius_m: float

    def __post_init__(self) -> None:
        if not (0 < self.threshold <= 1):
            raise ValueError(f"threshold must be a fraction in (0, 1]; got {self.threshold}")
        if not self.radius_m > 0:
            raise ValueError(f"radius_m must be > 0 metres; got {self.radius_m}")

    def mass(self, particles_xy: np.ndarray, weights: np.ndarray, estimate_xy: np.ndarray) -> float:
        """The mass within ``radius_m`` of ``estimate_xy`` (linear normalised ``weights``)."""
        return mass_within(particles_xy, weights, estimate_xy, self.radius_m)

    def is_on(self, mass: float) -> bool:
        return bool(mass >= self.threshold)
