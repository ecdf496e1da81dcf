"""Particle filter over 2-D position: motion model, measurement models, resampling, metrics."""
