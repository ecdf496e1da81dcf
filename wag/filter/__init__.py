"""Particle filter over 2-D position: motion model, measurement models, resampling, metrics;
and the exact grid (histogram) filter with the same models and step records.

>>> pf = ParticleFilter(grid, GaussianModel(sigma=0.1), MotionModel(noise_frac=0.02),
...                     n_particles=100_000, rng=np.random.default_rng(0))  # doctest: +SKIP
>>> pf.init_gaussian(mean_xy, 2970.0); records = pf.run(odometry, similarities, truth)  # doctest: +SKIP
>>> gf = GridFilter(grid, GaussianModel(sigma=0.1), MotionModel(noise_frac=0.02))  # doctest: +SKIP
>>> gf.init_gaussian(mean_xy, 2970.0)  # doctest: +SKIP
>>> records = gf.run(odometry, similarities, truth)  # doctest: +SKIP
"""

from wag.filter.grid import GridFilter, discrete_gaussian
from wag.filter.measurement import (
    MEASUREMENT_MODELS,
    ExponentialModel,
    FitReport,
    GaussianModel,
    MeasurementModel,
    euclidean_from_cosine,
    fit_exponential_beta,
    fit_gaussian_sigma,
    gaussian_z,
    goodness_of_fit,
    pair_z_values,
)
from wag.filter.motion import MotionModel
from wag.filter.particle_filter import ParticleFilter
from wag.filter.record import StepCallback, StepRecord
from wag.filter.resampling import RESAMPLERS, get_resampler, resample

__all__ = [
    "MEASUREMENT_MODELS",
    "RESAMPLERS",
    "ExponentialModel",
    "FitReport",
    "GaussianModel",
    "GridFilter",
    "MeasurementModel",
    "MotionModel",
    "ParticleFilter",
    "StepCallback",
    "StepRecord",
    "discrete_gaussian",
    "euclidean_from_cosine",
    "fit_exponential_beta",
    "fit_gaussian_sigma",
    "gaussian_z",
    "get_resampler",
    "goodness_of_fit",
    "pair_z_values",
    "resample",
]
