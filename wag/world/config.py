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


#: the training styles' shared layout: a 128 x 128 grid, a 48 x 48 test region (the size of
#: Chicago's, so retrieval tables compare), a 32 x 32 validation region, and one route
_STYLE_SPLITS = {"test": [72, 8, 120, 56], "val": [8, 72, 40, 104], "guard_tiles": 4}


def _style_routes(name: str) -> dict:
    return {
        "spacing_m": 250.0,
        "noise_frac": 0.02,
        "presets": {name: {"length_m": 15000.0, "steps": 60}},
    }


#: VIGOR's other three cities as procedural styles (issue 13), for training only: every
#: network learns on several styles and is judged on unseen worlds and on Singapore, which no
#: training set holds. Each has its own street grid, district mix and materials:
#:
#: * ``manhattan``: long narrow blocks (250 x 80 m) between wide avenues, towers wall to wall
#:   in the core, brick walk-ups around it, a Central Park of 750 m x 3.2 km, a waterfront;
#: * ``seattle``: curving irregular streets, a small core, detached shingled houses in wooded
#:   yards, forested greenbelts, a lake shore; the most vegetated style;
#: * ``sanfrancisco``: a straight grid of 160 x 75 m blocks of contiguous pastel row houses,
#:   a downtown with one diagonal, a long Golden Gate Park, hardly a street tree.
#:
#: Hills are not modelled: the renderer's ground is flat in every style.
STYLE_PRESETS: dict[str, dict] = {
    "manhattan": {
        "grid": "manhattan",
        "plan": {
            "style": "manhattan",
            "street_u_m": 250.0,
            "street_v_m": 80.0,
            "arterial_every_u": 1,
            "arterial_every_v": 10,
            "local_road_m": 10.0,
            "local_row_m": 18.0,
            "arterial_road_m": 18.0,
            "arterial_row_m": 30.0,
            "warp_m": 0.0,
            "lake": True,
            "river": False,
            "diagonals": 1,
            "rail_lines": 0,
            "core_xy_frac": [0.45, 0.3],
            "core_radius_m": 2600.0,
            "park_frac": 0.04,
            "industrial_frac": 0.05,
            "tree_density": 0.5,
        },
        "splits": _STYLE_SPLITS,
        "routes": _style_routes("manhattan"),
    },
    "seattle": {
        "grid": "seattle",
        "plan": {
            "style": "seattle",
            "street_u_m": 110.0,
            "street_v_m": 80.0,
            "arterial_every_u": 6,
            "arterial_every_v": 8,
            "local_road_m": 8.0,
            "local_row_m": 18.0,
            "arterial_road_m": 16.0,
            "arterial_row_m": 26.0,
            "warp_m": 40.0,
            "warp_wavelength_m": 800.0,
            "lake": True,
            "river": False,
            "diagonals": 0,
            "rail_lines": 1,
            "core_xy_frac": [0.3, 0.55],
            "core_radius_m": 900.0,
            "park_frac": 0.22,
            "industrial_frac": 0.06,
            "tree_density": 2.8,
        },
        "splits": _STYLE_SPLITS,
        "routes": _style_routes("seattle"),
    },
    "sanfrancisco": {
        "grid": "sanfrancisco",
        "plan": {
            "style": "sanfrancisco",
            "street_u_m": 160.0,
            "street_v_m": 75.0,
            "arterial_every_u": 5,
            "arterial_every_v": 8,
            "local_road_m": 11.0,
            "local_row_m": 19.0,
            "arterial_road_m": 18.0,
            "arterial_row_m": 28.0,
            "warp_m": 0.0,
            "lake": False,
            "river": False,
            "diagonals": 1,
            "rail_lines": 0,
            "core_xy_frac": [0.82, 0.75],
            "core_radius_m": 1100.0,
            "park_frac": 0.05,
            "industrial_frac": 0.06,
            "tree_density": 0.4,
        },
        "splits": _STYLE_SPLITS,
        "routes": _style_routes("sanfrancisco"),
    },
}
PRESETS.update(STYLE_PRESETS)
#: the training styles, in VIGOR's order (New York, Seattle, San Francisco, Chicago)
TRAINING_STYLES = ("manhattan", "seattle", "sanfrancisco", "chicago")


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
