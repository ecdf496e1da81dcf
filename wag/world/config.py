"""Configuration of the synthetic world: defaults, the two city presets and the capture knobs.

Everything a user (or the Siamese-network calibration) may tune lives here, in one place:

* ``difficulty`` (top level): one number that scales every difference between captures
  (aerial vs. ground and ground vs. ground). ``0`` gives identical captures; the preset default
  is chosen so that matching is learnable but far from trivial.
* ``capture``: the individual knobs (amplitudes at ``difficulty = 1``). Each is multiplied by
  ``difficulty`` when a capture is drawn (see :mod:`wag.world.capture`).

Override anything through :func:`wag.world.load_world`'s ``overrides`` (strict: unknown keys
raise :class:`wag.config.ConfigError`), e.g. ``{"capture": {"noise_std": 4.0}}``.
"""

from __future__ import annotations

import copy

from wag.config import resolve

#: Bump whenever a change alters rendered pixels; recorded in ``World.version`` and the manifest.
GENERATOR_VERSION = "wag-world-1.1"

DEFAULTS: dict = {
    "grid": "chicago",
    #: Scales every capture difference (0 = identical captures). THE knob to calibrate.
    "difficulty": 1.0,
    "plan": {
        "style": "chicago",
        "street_u_m": 100.0,  # spacing of N-S streets (before warping), metres
        "street_v_m": 200.0,  # spacing of E-W streets
        "arterial_every_u": 8,  # every k-th N-S street is an arterial (800 m)
        "arterial_every_v": 4,
        "local_road_m": 11.0,  # carriageway width
        "local_row_m": 20.0,  # right of way: carriageway + sidewalks
        "arterial_road_m": 20.0,
        "arterial_row_m": 32.0,
        "warp_m": 0.0,  # amplitude of the smooth street warp (curving streets)
        "warp_wavelength_m": 1200.0,
        "district_m": 800.0,  # side of a district cell (between arterials)
        "lake": True,
        "river": True,
        "diagonals": 3,
        "rail_lines": 2,
        "core_xy_frac": [0.78, 0.62],  # downtown centre as a fraction of the grid extent
        "core_radius_m": 1700.0,
        "park_frac": 0.07,
        "industrial_frac": 0.16,
        "tree_density": 1.0,
    },
    "render": {
        "base_px_per_tile": 64,  # base raster resolution: tile_m / 64 metres per pixel
        "chunk_tiles": 16,  # a chunk is chunk_tiles x chunk_tiles grid tiles
        "margin_m": 96.0,  # raster margin around a chunk (shadows, crops across edges)
        "cache_chunks": 40,  # LRU size for chunk layers
        "cache_orthos": 24,  # LRU size for chunk orthophotos (per capture)
        "camera_height_m": 2.5,
        "pano_elevation_deg": 45.0,  # rows span +E (top) to -E (bottom), horizon in the middle
        "pano_range_m": 400.0,
        "pano_samples": 112,
        "floor_m": 3.5,
        "windows": True,  # window patterns on facades (False: plain facades, for tests)
    },
    "capture": {
        # seed of the capture draws; None = the world seed (set it to swap conditions)
        "seed": None,
        "n_ground": 4,  # number of distinct ground captures (panorama sets)
        "sun_az_deg": 150.0,  # base sun azimuth (clockwise from north) and elevation
        "sun_el_deg": 50.0,
        "sun_az_amp_deg": 70.0,  # +- range at difficulty 1
        "sun_el_amp_deg": 15.0,
        "gain_amp": 0.10,  # per-channel colour balance +-
        "exposure_amp": 0.18,  # overall brightness factor +-
        "gamma_amp": 0.15,
        "haze_amp": 0.10,
        "noise_std": 5.0,  # sensor noise, uint8 units
        "season_amp": 0.6,  # vegetation: 0 summer green .. 1 autumn/dry
        "car_density": 0.25,  # parked cars present in every capture
        "transient_density": 0.25,  # extra cars that come and go between captures
        "change_frac": 0.06,  # buildings that differ between two captures
    },
    "splits": {
        # tile boxes (row0, col0, row1, col1), half-open, in grid tile indices
        "test": [160, 40, 208, 88],
        "val": [40, 40, 72, 72],
        "guard_tiles": 4,
    },
    "routes": {
        "spacing_m": 250.0,
        "noise_frac": 0.02,
        "presets": {
            "C-1": {"length_m": 37500.0, "steps": 150},
            "C-2": {"length_m": 36000.0, "steps": 104},
            "C-3": {"length_m": 41000.0, "steps": 143},
        },
    },
}

PRESETS: dict[str, dict] = {
    "chicago": {},
    "singapore": {
        "grid": "singapore",
        "plan": {
            "style": "singapore",
            "street_u_m": 170.0,
            "street_v_m": 140.0,
            "arterial_every_u": 3,
            "arterial_every_v": 3,
            "local_road_m": 9.0,
            "local_row_m": 18.0,
            "arterial_road_m": 16.0,
            "arterial_row_m": 28.0,
            "warp_m": 55.0,
            "warp_wavelength_m": 900.0,
            "district_m": 510.0,
            "lake": False,
            "river": False,
            "diagonals": 0,
            "rail_lines": 0,
            "core_xy_frac": [0.6, 0.45],
            "core_radius_m": 350.0,
            "park_frac": 0.18,
            "industrial_frac": 0.0,
            "tree_density": 2.2,
        },
        "render": {"chunk_tiles": 8, "pano_range_m": 300.0},
        "splits": {"test": [0, 10, 6, 16], "val": [10, 0, 14, 4], "guard_tiles": 1},
        "routes": {
            "spacing_m": 50.0,
            "noise_frac": 0.05,
            "presets": {"singapore": {"length_m": 5000.0, "steps": 100}},
        },
    },
}


def world_config(
    preset: str, difficulty: float | None = None, overrides: dict | None = None
) -> dict:
    """Resolved configuration of a world preset (defaults, preset, overrides, then difficulty).

    ``difficulty=None`` keeps the preset's (or the overrides') value. Unknown keys raise
    :class:`wag.config.ConfigError` naming the valid ones.
    """
    presets = {k: v for k, v in PRESETS.items()}
    if preset == "singapore":  # route presets are replaced, not merged
        presets = {**presets, "singapore": {**PRESETS["singapore"]}}
    conf = resolve(_route_free(DEFAULTS, preset), presets, preset, overrides, kind="world preset")
    if difficulty is not None:
        if not (0.0 <= float(difficulty) <= 10.0):
            raise ValueError(
                f"difficulty must be in [0, 10]; got {difficulty!r} (0 = identical captures)"
            )
        conf["difficulty"] = float(difficulty)
    return conf


def _route_free(defaults: dict, preset: str) -> dict:
    """Defaults with the route presets of the preset's own city (a preset replaces them)."""
    d = copy.deepcopy(defaults)
    if preset in PRESETS and "routes" in PRESETS[preset] and "presets" in PRESETS[preset]["routes"]:
        d["routes"]["presets"] = {
            k: dict(v) for k, v in PRESETS[preset]["routes"]["presets"].items()
        }
    return d
