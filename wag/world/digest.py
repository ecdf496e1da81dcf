"""Checksummed samples of the two worlds (``data_manifest.yaml`` ``digest`` items).

Each function renders a fixed sample of the world at seed 0 and its default difficulty: a few
grid tiles at 64 px and panoramas from two ground captures, and returns the generator version
followed by the raw pixels. ``wag data verify world-chicago world-singapore`` recomputes them,
so an accidental change of the generator (or of a library it leans on) is caught. Bump
:data:`wag.world.config.GENERATOR_VERSION` and refresh the manifest when a change is meant.
"""

from __future__ import annotations

import numpy as np

#: fixed sample per preset: tiles (row, col) and panorama points (x, y, ground capture)
SAMPLES = {
    "chicago": {
        "tiles": [(136, 72), (137, 73), (143, 79), (200, 170), (201, 171), (207, 175)],
        "panoramas": [(4300.0, 7200.0, 0), (4350.0, 7100.0, 1), (10100.0, 3400.0, 0), (10150.0, 3300.0, 1)],
    },
    "singapore": {
        "tiles": [(2, 2), (5, 6), (12, 12)],
        "panoramas": [(340.0, 1100.0, 0), (1100.0, 330.0, 1)],
    },
}


def sample_arrays(preset: str) -> list[np.ndarray]:
    """The rendered sample of ``preset`` (tiles first, then panoramas)."""
    from wag.world import load_world

    world = load_world(preset, seed=0)
    s = SAMPLES[preset]
    out = [world.render_tile(i, j, 64) for i, j in s["tiles"]]
    out += [world.render_panorama((x, y), (64, 256), cap) for x, y, cap in s["panoramas"]]
    return out


def sample_bytes(preset: str) -> bytes:
    from wag.world.config import GENERATOR_VERSION

    return GENERATOR_VERSION.encode() + b"".join(a.tobytes() for a in sample_arrays(preset))


def chicago_sample() -> bytes:
    """Digest item ``wag.world.digest:chicago_sample``."""
    return sample_bytes("chicago")


def singapore_sample() -> bytes:
    """Digest item ``wag.world.digest:singapore_sample``."""
    return sample_bytes("singapore")
