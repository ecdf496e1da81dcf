"""The online localiser: what a robot calls once per panorama (:class:`Localizer`), its prior
(:class:`Prior`) and estimate (:class:`Estimate`), the tile database file that ``wag embed
--out`` writes (:mod:`wag.tiles.database`), recorded drives (:mod:`wag.localizer.drive`), ROS 2
bags read as drives (:func:`read_bag`, :mod:`wag.localizer.bag`) and written from them
(:func:`drive_to_bag`), and their runs (``wag localize``, :mod:`wag.localizer.run`; the
estimates' MCAP, :mod:`wag.localizer.bag_out`).

>>> loc = Localizer.from_files(tiles="tiles.npz", checkpoint="trinomial",
...                            prior=Prior.gaussian((5000.0, 7000.0), 500.0))  # doctest: +SKIP
>>> est = loc.step(panorama=image, odometry_xy=(12.0, -3.5))  # doctest: +SKIP
>>> est.xy, est.latlon, est.mass_within(60.0), est.converged  # doctest: +SKIP

The step itself (:class:`wag.filter.tracker.Tracker`) is the experiments' step too.
"""

from typing import TYPE_CHECKING

from wag._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: PEP 562)
_EXPORTS = {
    "TileDatabase": "wag.tiles.database",
    "load_tile_database": "wag.tiles.database",
    "save_tile_database": "wag.tiles.database",
    "Drive": "wag.localizer.drive",
    "read_drive": "wag.localizer.drive",
    "Estimate": "wag.localizer.estimate",
    "Localizer": "wag.localizer.localizer",
    "Prior": "wag.localizer.prior",
    "BagRecording": "wag.localizer.bag",
    "load_bag": "wag.localizer.bag",
    "read_bag": "wag.localizer.bag",
    "list_topics": "wag.localizer.bag",
    "drive_to_bag": "wag.localizer.bag_export",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # what static tools see
    from wag.localizer.bag import BagRecording, list_topics, load_bag, read_bag
    from wag.localizer.bag_export import drive_to_bag
    from wag.localizer.drive import Drive, read_drive
    from wag.localizer.estimate import Estimate
    from wag.localizer.localizer import Localizer
    from wag.localizer.prior import Prior
    from wag.tiles.database import TileDatabase, load_tile_database, save_tile_database
