"""Checksummed samples of the worlds (the ``digest`` items of the data manifest's lock,
``wag/data/manifest.lock.yaml``).

Each function renders a fixed sample of the world at seed 0: a few grid tiles at 64 px and
panoramas from two ground captures, and returns the generator version followed by the raw
pixels. The capture settings are pinned here (:data:`PINNED`), so tuning the default
``difficulty`` or capture knobs in :mod:`wag.world.config` leaves the digests unchanged; only
the generator itself moves them. ``wag data verify world-chicago world-singapore
world-manhattan ...`` recomputes them, so an accidental change of the generator (or of a
library it leans on) is caught. Bump
:data:`wag.world.config.GENERATOR_VERSION` and re-record the digests with
``wag data lock world-<preset>`` when a change is meant.
"""

from __future__ import annotations

import numpy as np

from wag.world import load_world
from wag.world.config import GENERATOR_VERSION

#: fixed sample per preset: tiles (row, col) and panorama points (x, y, ground capture)
SAMPLES = {
    "chicago": {
        "tiles": [(136, 72), (137, 73), (143, 79), (200, 170), (201, 171), (207, 175)],
        "panoramas": [
            (4300.0, 7200.0, 0),
            (4350.0, 7100.0, 1),
            (10100.0, 3400.0, 0),
            (10150.0, 3300.0, 1),
        ],
    },
    "singapore": {
        "tiles": [(2, 2), (5, 6), (12, 12)],
        "panoramas": [(340.0, 1100.0, 0), (1100.0, 330.0, 1)],
    },
    # the training styles (128 x 128 grids)
    "manhattan": {
        "tiles": [(20, 20), (64, 64), (100, 40)],
        "panoramas": [(750.0, 5360.0, 0), (5250.0, 40.0, 1)],
    },
    "seattle": {
        "tiles": [(20, 20), (64, 64), (100, 40)],
        "panoramas": [(790.0, 5350.0, 0), (5260.0, 60.0, 1)],
    },
    "sanfrancisco": {
        "tiles": [(20, 20), (64, 64), (100, 40)],
        "panoramas": [(800.0, 5360.0, 0), (5280.0, 40.0, 1)],
    },
}


#: capture settings of the digests (the v1.0 defaults), independent of later tuning
PINNED = {
    "difficulty": 1.0,
    "capture": {
        "n_ground": 4,
        "sun_az_deg": 150.0,
        "sun_el_deg": 50.0,
        "sun_az_amp_deg": 70.0,
        "sun_el_amp_deg": 15.0,
        "gain_amp": 0.10,
        "exposure_amp": 0.18,
        "gamma_amp": 0.15,
        "haze_amp": 0.10,
        "noise_std": 5.0,
        "season_amp": 0.6,
        "car_density": 0.25,
        "transient_density": 0.25,
        "change_frac": 0.06,
    },
}


def sample_arrays(preset: str) -> list[np.ndarray]:
    """The rendered sample of ``preset`` (tiles first, then panoramas)."""
    world = load_world(preset, seed=0, overrides=PINNED)
    s = SAMPLES[preset]
    out = [world.render_tile(i, j, 64) for i, j in s["tiles"]]
    out += [world.render_panorama((x, y), (64, 256), cap) for x, y, cap in s["panoramas"]]
    return out


def sample_bytes(preset: str) -> bytes:
    return GENERATOR_VERSION.encode() + b"".join(a.tobytes() for a in sample_arrays(preset))


def chicago_sample() -> bytes:
    """Digest item ``wag.world.digest:chicago_sample``."""
    return sample_bytes("chicago")


def singapore_sample() -> bytes:
    """Digest item ``wag.world.digest:singapore_sample``."""
    return sample_bytes("singapore")


def manhattan_sample() -> bytes:
    """Digest item ``wag.world.digest:manhattan_sample``."""
    return sample_bytes("manhattan")


def seattle_sample() -> bytes:
    """Digest item ``wag.world.digest:seattle_sample``."""
    return sample_bytes("seattle")


def sanfrancisco_sample() -> bytes:
    """Digest item ``wag.world.digest:sanfrancisco_sample``."""
    return sample_bytes("sanfrancisco")
