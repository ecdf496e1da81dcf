"""wag: Wide-Area Geolocalization of a ground agent against a coarse grid of satellite tiles.

Reproduces Downes et al., "City-wide Street-to-Satellite Image Geolocalization of a Mobile
Ground Agent": a Siamese network trained with the trinomial loss matches street panoramas to
satellite tiles, and a particle filter with a Gaussian measurement model fuses the matches with
odometry over time.
"""

__version__ = "0.1.0"
