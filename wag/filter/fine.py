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

With a limited field of view and an unknown heading (ReWAG, arXiv 2308.07432; the pose filter,
:mod:`wag.filter.pose`) each crop is embedded at the ``K`` heading bins of the pose-aware network
(:meth:`wag.nn.pose.PoseNet.embed_aerial_headings`) and :class:`PoseFineMeasurement` holds
``S_rck``; a particle at ``(x, theta)`` takes the crop NEAREST to ``x`` (each node owns the
``h x h`` square around it, so the lattice reaches half a step beyond its edge nodes) and the bin
of ``theta``: ``z(x, theta) = max_rck S_rck - S_{r(x) c(x) bin(theta)}``, the pose filter's
coarse Eq. 4 (``max`` over every cell) taken over the crops; outside, the cells' mean likelihood
as above. Nearest, not bilinear: the coarse pose measurement takes the particle's tile and bin
as they are, and a bilinear blend of four crops' bins would smear the heading the bins resolve.

:class:`FineMeasurement` is one step's lattice and similarities; its
:meth:`~FineMeasurement.log_likelihood_xy` is the interface both planar filters use
(:meth:`wag.filter.particle_filter.ParticleFilter.step` and
:meth:`wag.filter.grid.GridFilter.step` take ``fine=``) and
:meth:`~FineMeasurement.log_likelihood_pose` the pose filter's (a planar measurement ignores the
heading; a pose measurement has no ``log_likelihood_xy``: it needs the headings).
:func:`fine_measurement` builds the one its similarities' shape asks for. :class:`FineGate`
decides, with no truth, when the stage is on: when the mass within one tile of the estimate
reaches a threshold.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from wag.filter.heading import heading_bin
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

    #: the similarities' dimensions: (rows, cols); a pose measurement's (rows, cols, K)
    _ndim = 2

    def __post_init__(self) -> None:
        s = np.asarray(self.similarities, dtype=np.float64)
        if s.ndim != self._ndim or min(s.shape[:2]) < 2 or 0 in s.shape:
            want = "(rows, cols)" if self._ndim == 2 else "(rows, cols, K heading bins)"
            raise ValueError(
                f"similarities must be a {want} lattice with rows, cols >= 2; got {s.shape}"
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
        """``(rows, cols)`` of the lattice's nodes."""
        return self.similarities.shape[:2]  # type: ignore[return-value]

    def node_similarities(self) -> np.ndarray:
        """``(rows, cols)`` similarity of each node (what the Rerun lattice shows)."""
        return self.similarities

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
        """``(rows, cols)`` float64 log-likelihood at the nodes (a pose measurement's
        ``(rows, cols, K)``: at its cells)."""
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

    def log_likelihood_pose(self, xy: np.ndarray, heading_deg: np.ndarray) -> np.ndarray:
        """``(N,) float64`` at ``(N, 2)`` points with ``(N,)`` headings: the pose filter's call;
        a planar lattice ignores the heading (:meth:`log_likelihood_xy`)."""
        return self.log_likelihood_xy(xy)

    def values(
        self, xy: np.ndarray, heading_deg: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``S`` at the points (:meth:`interpolate`; the heading unused), with ``inside``."""
        return self.interpolate(xy)

    def best_xy(self) -> np.ndarray:
        """``(2,)`` position of the node with the largest similarity (the fine stage alone)."""
        k = int(np.argmax(self.node_similarities()))
        return self.centres_xy()[k]


@dataclass(frozen=True)
class PoseFineMeasurement(FineMeasurement):
    """One step's fine measurement over pose: the crop lattice at ``K`` heading bins (see the
    module doc).

    Args:
        origin_xy, step_m, sigma: as :class:`FineMeasurement`.
        similarities: ``(rows, cols, K)`` cosine similarity of the query to node ``(r, c)``'s
            crop seen at heading bin ``k`` (centred at ``360 k / K`` degrees, the bins of
            :mod:`wag.filter.pose`), finite.
    """

    _ndim = 3

    @property
    def n_bins(self) -> int:
        """``K``, the heading bins of each crop."""
        return int(self.similarities.shape[2])

    def node_similarities(self) -> np.ndarray:
        """``(rows, cols)``: each node's best bin."""
        return self.similarities.max(axis=2)

    def nearest(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(row (N,), col (N,), inside (N,) bool)`` of the node nearest each of the ``(N, 2)``
        points (clipped onto the lattice where ``inside`` is false)."""
        p = np.asarray(xy)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"xy must be (N, 2) east/north metres; got shape {p.shape}")
        rows, cols = self.shape
        u = (p[:, 0].astype(np.float64) - self.origin_xy[0]) / self.step_m
        v = (self.origin_xy[1] - p[:, 1].astype(np.float64)) / self.step_m
        c, r = np.floor(u + 0.5), np.floor(v + 0.5)
        inside = (c >= 0) & (c <= cols - 1) & (r >= 0) & (r <= rows - 1)
        r = np.clip(r, 0, rows - 1).astype(np.intp)
        return r, np.clip(c, 0, cols - 1).astype(np.intp), inside

    def values(
        self, xy: np.ndarray, heading_deg: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``S`` of the nearest crop at the heading's bin (``(N,)`` degrees clockwise from
        north), with ``inside``."""
        if heading_deg is None:
            raise ValueError("a pose fine measurement needs the points' headings (heading_deg)")
        r, c, inside = self.nearest(xy)
        h = np.asarray(heading_deg, dtype=np.float64).reshape(-1)
        if h.shape != (len(r),):
            raise ValueError(f"heading_deg must be ({len(r)},) degrees; got {h.shape}")
        return self.similarities[r, c, heading_bin(h, self.n_bins)], inside

    def log_likelihood_xy(self, xy: np.ndarray) -> np.ndarray:
        raise TypeError(
            "a pose fine measurement (crops at K heading bins) needs the particles' headings: "
            "a pose filter calls log_likelihood_pose(xy, heading_deg); a planar filter needs a "
            "planar FineMeasurement (a panorama network's crops)"
        )

    def log_likelihood_pose(self, xy: np.ndarray, heading_deg: np.ndarray) -> np.ndarray:
        """``(N,) float64`` fine log-likelihood at ``(N, 2)`` points with ``(N,)`` headings
        (degrees): the nearest crop at the heading's bin (the module doc)."""
        values, inside = self.values(xy, heading_deg)
        ll = self._log_n(self.s_max - values)
        ll[~inside] = self.outside
        return ll

    def best_heading_deg(self) -> float:
        """The centre of the best cell's heading bin, degrees."""
        k = int(np.unravel_index(np.argmax(self.similarities), self.similarities.shape)[2])
        return 360.0 * k / self.n_bins


def fine_measurement(
    origin_xy: np.ndarray, step_m: float, similarities: np.ndarray, sigma: float
) -> FineMeasurement:
    """The measurement ``similarities`` asks for: ``(rows, cols)`` a :class:`FineMeasurement`,
    ``(rows, cols, K)`` a :class:`PoseFineMeasurement`."""
    cls = PoseFineMeasurement if np.ndim(similarities) == 3 else FineMeasurement
    return cls(origin_xy, step_m, similarities, sigma)


def fine_z(
    measurement: FineMeasurement, xy: np.ndarray, heading_deg: np.ndarray | None = None
) -> np.ndarray:
    """``z(x) = max S - S(x)`` at ``(N, 2)`` points inside the lattice (the sample a fine sigma
    is fitted on when ``xy`` are the true positions; a pose measurement's ``z(x, theta)`` at the
    ``(N,)`` true headings); ``ValueError`` for a point outside."""
    values, inside = measurement.values(
        np.asarray(xy, dtype=np.float64).reshape(-1, 2), heading_deg
    )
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
