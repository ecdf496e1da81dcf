"""Particle filter over 2-D position: motion model, measurement models, resampling, metrics;
and the exact grid (histogram) filter with the same models and step records; the same two over
pose (position and heading: :mod:`wag.filter.pose`, :mod:`wag.filter.pose_grid`). Both are a
:class:`BayesFilter` (:mod:`wag.filter.base`), the one interface the tracker, the experiments and
the localiser use.

>>> pf = ParticleFilter(grid, GaussianModel(sigma=0.1), MotionModel(noise_frac=0.02),
...                     n_particles=100_000, rng=np.random.default_rng(0))  # doctest: +SKIP
>>> pf.init_gaussian(mean_xy, 2970.0)  # doctest: +SKIP
>>> records = pf.run(odometry, similarities, truth)  # doctest: +SKIP
>>> gf = GridFilter(grid, GaussianModel(sigma=0.1), MotionModel(noise_frac=0.02))  # doctest: +SKIP
>>> gf.init_gaussian(mean_xy, 2970.0)  # doctest: +SKIP
>>> records = gf.run(odometry, similarities, truth)  # doctest: +SKIP
"""

from typing import TYPE_CHECKING

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "BayesFilter": "wag.filter.base",
    "FineGate": "wag.filter.fine",
    "FineMeasurement": "wag.filter.fine",
    "GridFilter": "wag.filter.grid",
    "discrete_gaussian": "wag.filter.grid",
    "MEASUREMENT_MODELS": "wag.filter.measurement",
    "ExponentialModel": "wag.filter.measurement",
    "FitReport": "wag.filter.measurement",
    "GaussianModel": "wag.filter.measurement",
    "MeasurementModel": "wag.filter.measurement",
    "NoMeasurement": "wag.filter.measurement",
    "euclidean_from_cosine": "wag.filter.measurement",
    "fit_exponential_beta": "wag.filter.measurement",
    "fit_gaussian_sigma": "wag.filter.measurement",
    "gaussian_z": "wag.filter.measurement",
    "goodness_of_fit": "wag.filter.measurement",
    "pair_z_values": "wag.filter.measurement",
    "MotionModel": "wag.filter.motion",
    "ParticleFilter": "wag.filter.particle_filter",
    "PoseMetricsCollector": "wag.filter.pose",
    "PoseMotionModel": "wag.filter.pose_motion",
    "PoseParticleFilter": "wag.filter.pose",
    "PoseGridFilter": "wag.filter.pose_grid",
    "circular_mean_deg": "wag.filter.heading",
    "compass_heading_deg": "wag.filter.heading",
    "heading_bin": "wag.filter.heading",
    "heading_difference_deg": "wag.filter.heading",
    "uniform_heading_deg": "wag.filter.heading",
    "wrap_deg": "wag.filter.heading",
    "StepCallback": "wag.filter.record",
    "StepRecord": "wag.filter.record",
    "RESAMPLERS": "wag.filter.resampling",
    "get_resampler": "wag.filter.resampling",
    "resample": "wag.filter.resampling",
    "FineStage": "wag.filter.tracker",
    "Tracker": "wag.filter.tracker",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.filter.base import BayesFilter
    from wag.filter.fine import FineGate, FineMeasurement
    from wag.filter.grid import GridFilter, discrete_gaussian
    from wag.filter.heading import (
        circular_mean_deg,
        compass_heading_deg,
        heading_bin,
        heading_difference_deg,
        uniform_heading_deg,
        wrap_deg,
    )
    from wag.filter.measurement import (
        MEASUREMENT_MODELS,
        ExponentialModel,
        FitReport,
        GaussianModel,
        MeasurementModel,
        NoMeasurement,
        euclidean_from_cosine,
        fit_exponential_beta,
        fit_gaussian_sigma,
        gaussian_z,
        goodness_of_fit,
        pair_z_values,
    )
    from wag.filter.motion import MotionModel
    from wag.filter.particle_filter import ParticleFilter
    from wag.filter.pose import PoseMetricsCollector, PoseParticleFilter
    from wag.filter.pose_grid import PoseGridFilter
    from wag.filter.pose_motion import PoseMotionModel
    from wag.filter.record import StepCallback, StepRecord
    from wag.filter.resampling import RESAMPLERS, get_resampler, resample
    from wag.filter.tracker import FineStage, Tracker
