"""wag: Wide-Area Geolocalization of a ground agent against a coarse grid of satellite tiles.

Reproduces Downes et al., "City-wide Street-to-Satellite Image Geolocalization of a Mobile
Ground Agent": a Siamese network trained with the trinomial loss matches street panoramas to
satellite tiles, and a particle filter with a Gaussian measurement model fuses the matches with
odometry over time.
"""

from wag._lazy import lazy_exports
from wag.version import __version__ as __version__

#: The online localiser at the top: ``wag.Localizer``, ``wag.Prior`` (imported on first use)
_EXPORTS = {
    "Estimate": "wag.localizer.estimate",
    "Localizer": "wag.localizer.localizer",
    "Prior": "wag.localizer.prior",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
