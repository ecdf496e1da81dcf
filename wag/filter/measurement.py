"""Measurement models of the particle filter (paper, Section "Particle Filter Measurement Model").

Each particle takes the value of the tile it stands in; a particle off the map has zero
likelihood. A model therefore computes one log-likelihood per TILE (``n_tiles`` values, the
cheap part) and gathers it per particle; :meth:`MeasurementModel.log_likelihood` does both.

* :class:`GaussianModel` (WAG, Eq. 4): ``P(z | x) = N(z; 0, sigma)`` with
  ``z_k = max_j s_j - s_k`` over the whole database, ``s`` the cosine similarity; sigma = 0.1.
* :class:`ExponentialModel` (baseline, Eq. 3): ``P(z | x) = beta exp(-beta d_k)`` with ``d_k``
  the Euclidean distance between the L2-normalised ground and tile embeddings. For unit vectors
  ``|a - b|^2 = 2 - 2 a.b``, so ``d = sqrt(max(0, 2 - 2 s))`` is computed from the same cosine
  similarity vector (the ``max`` guards against rounding just above 1).

Similarities must be finite: a NaN or an infinity is refused with a ``ValueError`` (by
:func:`gaussian_z`, :func:`pair_z_values` and both models), rather than spoiling the whole
Gaussian table (``max`` is NaN) or one tile of the exponential one.

Fitting from validation data is pure functions: :func:`fit_gaussian_sigma` (zero-mean
maximum likelihood: ``sqrt(mean(z^2))``), :func:`fit_exponential_beta` (``1 / mean(d)``), and
:func:`goodness_of_fit` (log-likelihood per sample and Kolmogorov-Smirnov statistic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import erf

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def as_similarity(similarities: np.ndarray) -> np.ndarray:
    """``similarities`` as an array, checked to be a non-empty ``(n_tiles,)`` float vector."""
    s = np.asarray(similarities)
    if s.ndim != 1 or s.size == 0:
        raise ValueError(f"similarities must be a non-empty (n_tiles,) vector; got shape {s.shape}")
    if not np.issubdtype(s.dtype, np.floating):
        raise ValueError(
            f"similarities must be floating point cosine similarities; got dtype {s.dtype}"
        )
    return s


def finite_max(s: np.ndarray, name: str = "similarities") -> float:
    """``max(s)`` of a float array, refusing NaN and infinities.

    The filter calls this every step on ``n_tiles`` values, so it costs two vectorised
    reductions (NaN and +-inf propagate into the min or the max), not an ``isfinite`` pass
    and its temporary array.
    """
    hi = float(s.max())
    if not (math.isfinite(hi) and math.isfinite(float(s.min()))):
        bad = ~np.isfinite(s)
        first = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), s.shape))
        where = first[0] if len(first) == 1 else first
        raise ValueError(
            f"{name} hold {int(bad.sum())} NaN or infinite values (first at index {where}); "
            "recompute them from finite embeddings"
        )
    return hi


def gaussian_z(similarities: np.ndarray) -> np.ndarray:
    """WAG measurement ``z_k = max_j s_j - s_k`` for every tile:
    ``(n_tiles,)`` finite -> ``(n_tiles,) float64``."""
    s = as_similarity(similarities)
    return finite_max(s) - s.astype(np.float64)


def euclidean_from_cosine(similarities: np.ndarray) -> np.ndarray:
    """Euclidean distance between unit vectors from their cosine similarity:
    ``d = sqrt(max(0, 2 - 2 s))``, float64, same shape."""
    s = np.asarray(similarities, dtype=np.float64)
    return np.sqrt(np.maximum(0.0, 2.0 - 2.0 * s))


def pair_z_values(similarity_matrix: np.ndarray, pair_index: np.ndarray) -> np.ndarray:
    """Validation ``z`` of query ``q``'s matching tile: ``max_j S[q, j] - S[q, pair_index[q]]``.

    Args:
        similarity_matrix: ``(Q, n_db)`` cosine similarities of ``Q`` queries against the database.
        pair_index: ``(Q,) int`` column of each query's positive or semi-positive tile.

    Returns:
        ``(Q,) float64`` values ``>= 0``, the sample :func:`fit_gaussian_sigma` fits.
    """
    s = np.asarray(similarity_matrix, dtype=np.float64)
    k = np.asarray(pair_index)
    if s.ndim != 2 or k.shape != (s.shape[0],):
        raise ValueError(
            f"similarity_matrix must be (Q, n_db) and pair_index (Q,); got {s.shape} and {k.shape}"
        )
    if k.size and not np.issubdtype(k.dtype, np.integer):
        raise ValueError(f"pair_index must hold integer column indices; got dtype {k.dtype}")
    k = k.astype(np.int64, copy=False)
    if k.size and (k.min() < 0 or k.max() >= s.shape[1]):
        raise ValueError(
            f"pair_index must index the {s.shape[1]} columns of similarity_matrix, in "
            f"[0, {s.shape[1]}) (no negative indices); got values in [{k.min()}, {k.max()}]"
        )
    if s.size:
        finite_max(s, "similarity_matrix values")
    return s.max(axis=1) - s[np.arange(s.shape[0]), k]


# ---------------------------------------------------------------------------------------------
# Fitting and goodness of fit (pure functions the notebooks call)
# ---------------------------------------------------------------------------------------------


def _sample(values: np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError(
            f"{name} must be a non-empty sample of finite values >= 0; got {v.size} values"
        )
    return v


def fit_gaussian_sigma(z: np.ndarray) -> float:
    """Maximum-likelihood sigma of a zero-mean Gaussian (equivalently a half-normal on ``z >= 0``):
    ``sqrt(mean(z^2))``."""
    v = _sample(z, "z")
    sigma = math.sqrt(float(np.mean(v * v)))
    if sigma == 0:
        raise ValueError(
            "every z is 0: sigma cannot be fitted; use pairs that are not all the best match"
        )
    return sigma


def fit_exponential_beta(d: np.ndarray) -> float:
    """Maximum-likelihood rate of an exponential distribution: ``1 / mean(d)``."""
    v = _sample(d, "d")
    m = float(np.mean(v))
    if m == 0:
        raise ValueError("every distance d is 0: beta cannot be fitted")
    return 1.0 / m


@dataclass(frozen=True)
class FitReport:
    """Goodness of fit of a measurement model on a validation sample.

    Attributes:
        n: sample size.
        loglik_per_sample: mean log density of the sample under the model's distribution on
            ``[0, inf)`` (half-normal for the Gaussian model, exponential for the baseline).
        ks_statistic: Kolmogorov-Smirnov statistic ``sup |F_empirical - F_model|``.
    """

    n: int
    loglik_per_sample: float
    ks_statistic: float


def ks_statistic(values: np.ndarray, cdf_sorted: np.ndarray) -> float:
    """KS statistic of a sample against model CDF values ``cdf_sorted`` at the sorted sample."""
    n = len(cdf_sorted)
    i = np.arange(1, n + 1, dtype=np.float64)
    return float(max(np.max(i / n - cdf_sorted), np.max(cdf_sorted - (i - 1) / n)))


def goodness_of_fit(model: GaussianModel | ExponentialModel, values: np.ndarray) -> FitReport:
    """Log-likelihood per sample and KS statistic of ``values`` (``z`` for :class:`GaussianModel`,
    ``d`` for :class:`ExponentialModel`) under the model's distribution on ``[0, inf)``."""
    v = np.sort(_sample(values, "values"))
    if isinstance(model, GaussianModel):
        s = model.sigma
        logpdf = math.log(2.0) - _LOG_SQRT_2PI - math.log(s) - 0.5 * (v / s) ** 2
        cdf = erf(v / (s * math.sqrt(2.0)))
    elif isinstance(model, ExponentialModel):
        b = model.beta
        logpdf = math.log(b) - b * v
        cdf = -np.expm1(-b * v)
    else:
        raise TypeError(
            f"goodness_of_fit needs a GaussianModel or ExponentialModel; got {type(model).__name__}"
        )
    return FitReport(
        n=int(v.size), loglik_per_sample=float(np.mean(logpdf)), ks_statistic=ks_statistic(v, cdf)
    )


# ---------------------------------------------------------------------------------------------
# Models
# ---------------------------------------------------------------------------------------------


class MeasurementModel:
    """Base class: per-tile log-likelihood, gathered per particle (``-inf`` off the map)."""

    name = "base"

    def tile_log_likelihood(
        self, similarities: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        """``(n_tiles,)`` finite cosine similarities -> ``(n_tiles,) float64`` log-likelihood per
        tile (written into ``out`` when given). The built-in models raise ``ValueError`` on a NaN
        or infinite similarity."""
        s = as_similarity(similarities)
        return self.values_log_likelihood(s, finite_max(s), out)

    def values_log_likelihood(
        self, values: np.ndarray, s_max: float, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Log-likelihood of some tiles' similarities ``values`` (any shape, finite) when the
        best similarity over the whole map is ``s_max``: the same numbers, bit for bit, as
        :meth:`tile_log_likelihood` gives those tiles. With far more tiles than particles the
        filter evaluates only the particles' tiles (``max(s)`` still takes one pass)."""
        raise NotImplementedError

    def tempered(self, power: float) -> MeasurementModel:
        """The model whose log-likelihood is ``power`` times this one's, up to a constant
        (``0 < power <= 1``: a measurement worth a share of an independent one; the constant
        cancels in the normalised weights). The base class has no parameter to scale."""
        raise NotImplementedError(f"{type(self).__name__} cannot be tempered")

    def log_likelihood(self, similarities: np.ndarray, tile_index: np.ndarray) -> np.ndarray:
        """Log-likelihood of each particle.

        Args:
            similarities: ``(n_tiles,)`` float cosine similarity of the query against each tile.
            tile_index: ``(N,) int64`` flat tile index of each particle, ``-1`` off the map.

        Returns:
            ``(N,) float64``; ``-inf`` for particles off the map.
        """
        s = as_similarity(similarities)
        idx = np.asarray(tile_index)
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(
                f"tile_index must be a (N,) integer array; got {idx.dtype} {idx.shape}"
            )
        if idx.size and (idx.max() >= s.size or idx.min() < -1):
            raise ValueError(
                f"tile_index must lie in [-1, {s.size}); got [{idx.min()}, {idx.max()}]"
            )
        table = np.empty(s.size + 1, dtype=np.float64)
        self.tile_log_likelihood(s, out=table[:-1])
        table[-1] = -np.inf  # index -1 (off the map) reads this slot
        return np.take(table, idx)


@dataclass(frozen=True)
class GaussianModel(MeasurementModel):
    """WAG's Gaussian model (Eq. 4): ``log N(z_k; 0, sigma)``, ``z_k = max_j s_j - s_k``.

    Args:
        sigma: standard deviation of ``z`` (cosine-similarity units); the paper sets 0.1.
    """

    sigma: float = 0.1
    name = "gaussian"

    def __post_init__(self) -> None:
        if not (self.sigma > 0 and math.isfinite(self.sigma)):
            raise ValueError(f"GaussianModel.sigma must be a finite number > 0; got {self.sigma}")

    def tempered(self, power: float) -> GaussianModel:
        """``power * (-z^2 / 2 sigma^2)`` is the Gaussian of ``sigma / sqrt(power)``."""
        return GaussianModel(sigma=self.sigma / math.sqrt(float(power)))

    @classmethod
    def fit(cls, z: np.ndarray) -> GaussianModel:
        """Fit sigma to validation ``z`` of positive and semi-positive pairs (see
        :func:`pair_z_values`)."""
        return cls(sigma=fit_gaussian_sigma(z))

    def values_log_likelihood(
        self, values: np.ndarray, s_max: float, out: np.ndarray | None = None
    ) -> np.ndarray:
        if out is None:
            out = np.empty(values.shape, dtype=np.float64)
        np.subtract(s_max, values, out=out, dtype=np.float64)  # z = max(s) - s_k (Eq. 4)
        np.multiply(out, 1.0 / self.sigma, out=out)
        np.square(out, out=out)
        np.multiply(out, -0.5, out=out)
        out -= _LOG_SQRT_2PI + math.log(self.sigma)
        return out


@dataclass(frozen=True)
class ExponentialModel(MeasurementModel):
    """Baseline exponential model (Eq. 3): ``log(beta) - beta d_k``,
    ``d_k = sqrt(max(0, 2 - 2 s_k))`` the Euclidean distance between unit embeddings.

    Args:
        beta: rate, 1/(embedding distance). The paper gives no value: fit it with
            :meth:`ExponentialModel.fit` on validation distances or set it.
    """

    beta: float
    name = "exponential"

    def __post_init__(self) -> None:
        if not (self.beta > 0 and math.isfinite(self.beta)):
            raise ValueError(f"ExponentialModel.beta must be a finite number > 0; got {self.beta}")

    def tempered(self, power: float) -> ExponentialModel:
        """``power * (-beta d)`` is the exponential model of ``power * beta`` (the log-beta
        constants differ, which the normalisation takes out)."""
        return ExponentialModel(beta=self.beta * float(power))

    @classmethod
    def fit(cls, d: np.ndarray) -> ExponentialModel:
        """Fit beta to validation distances ``d`` of positive and semi-positive pairs
        (``euclidean_from_cosine`` of their cosine similarities)."""
        return cls(beta=fit_exponential_beta(d))

    def values_log_likelihood(
        self, values: np.ndarray, s_max: float, out: np.ndarray | None = None
    ) -> np.ndarray:
        if out is None:
            out = np.empty(values.shape, dtype=np.float64)
        np.multiply(values, -2.0, out=out, dtype=np.float64)  # d_k^2 = 2 - 2 s_k (Eq. 3)
        out += 2.0
        np.maximum(out, 0.0, out=out)
        np.sqrt(out, out=out)
        np.multiply(out, -self.beta, out=out)
        out += math.log(self.beta)
        return out


@dataclass(frozen=True)
class NoMeasurement(MeasurementModel):
    """No measurement: every tile is equally likely, so the filter is dead reckoning alone (the
    prior moved by the odometry and its noise). The floor a measurement model has to beat
    (system ``odometry``). The similarities are still checked, as the other models check them,
    but never weigh."""

    name = "none"

    def tempered(self, power: float) -> NoMeasurement:
        """Nothing to temper."""
        return self

    def values_log_likelihood(
        self, values: np.ndarray, s_max: float, out: np.ndarray | None = None
    ) -> np.ndarray:
        if out is None:
            out = np.empty(np.shape(values), dtype=np.float64)
        out.fill(0.0)
        return out


MEASUREMENT_MODELS: dict[str, type[MeasurementModel]] = {
    "gaussian": GaussianModel,
    "exponential": ExponentialModel,
    "none": NoMeasurement,
}
