"""The paper's experiments and systems as presets, and the paper's reported numbers.

Everything here is a plain nested dict resolved with :func:`wag.config.resolve` (strict: an
unknown key raises). The settings come from the paper's Section "Experimental Setup":

* Chicago: 256 x 256 tiles of about 60 m, 100,000 particles, the filter initialised with a
  Gaussian of standard deviation 2.97 km centred 1.3 km from the true start, 2 % odometry noise.
* Singapore: 16 x 16 tiles of about 90 m, initialised exactly at the true start, 5 % noise.
* WAG: the network trained with the trinomial loss (Eq. 1-2) and the Gaussian measurement model
  on ``max(s) - s_k`` with sigma = 0.1 (Eq. 4). Baseline: the binomial network and the
  exponential model ``beta exp(-beta d)`` on the embedding distance (Eq. 3). The paper's ablation
  ("Trinomial loss ablation", Fig. vig_conv): the binomial network with the Gaussian model.

The paper never states beta; we fit it by maximum likelihood on validation pairs of the synthetic
world (``"beta": "fit"``) and record the value in each run's summary.

``wag-grid`` and ``baseline-grid`` are WAG and the baseline with the exact grid filter
(:mod:`wag.filter.grid`, ``system.filter: grid``, cells ``filter.cell_m``) in place of the
particle filter; ``init.kind: uniform`` starts either filter from the whole map.

``wag-fine`` (and ``wag-fine-grid``) is WAG plus the coarse-to-fine stage (:mod:`wag.filter.fine`,
the paper's future work): its ``system.fine`` settings are
:data:`wag.system.schema.FINE_DEFAULTS`; ``rewag-fine`` is ``rewag`` plus the same stage with the
pose network's crops at its heading bins. Only the systems that have a fine stage carry the
``fine`` key, so the other systems' configurations, and their runs' hashes, are those of before.

What a configuration may hold is declared in :mod:`wag.system.schema` (:func:`validate`);
:func:`reference` lists every setting with its default and what it may be.
"""

from __future__ import annotations

import copy
from typing import Any

from wag.config import ConfigError, merge, resolve
from wag.system.schema import (  # noqa: F401 - the allowed kinds and groups, re-exported
    CAMERA_DEFAULTS,
    DATABASE_KEYS,
    FILTER_KINDS,
    FINE_DEFAULTS,
    GROUND_VIEWS,
    HEADING_DEFAULTS,
    HEADING_PRIORS,
    INIT_KINDS,
    KIDNAP_DEFAULTS,
    MAX_SEARCH_DEFAULTS,
    MEASUREMENT_KINDS,
    OPTIONAL_SYSTEM_KEYS,
    RECOVERY_DEFAULTS,
    SCHEMA,
    STORAGE_DTYPES,
    check_nprobe,
    validate,
)

#: Where the numbers below come from.
PAPER_CITATION = (
    "Downes, Kim, Steiner, How: City-wide Street-to-Satellite Image Geolocalization of a Mobile "
    "Ground Agent (WAG)"
)

#: Settings every experiment starts from (the Chicago settings of the paper).
DEFAULTS: dict[str, Any] = {
    "world": {"preset": "chicago", "seed": 0},
    "route": "C-1",
    "max_steps": None,  # keep only the first N measurements of the route (tests, quick looks)
    "n_particles": 100_000,
    # Initial distribution: "gaussian" (sigma_m, centred offset_m from the true start in a seeded
    # random direction), "exact" (every particle at the true start) or "uniform" (over the whole
    # grid: global localisation).
    "init": {"kind": "gaussian", "sigma_m": 2970.0, "offset_m": 1300.0},
    "odometry_noise_frac": 0.02,  # odometry = truth + noise proportional to the step length
    # The paper resamples every step (ess_threshold None); a fraction resamples when ESS < it * N.
    # cell_m: the grid filter's cell side in metres (null: a quarter tile, 15 m in Chicago).
    "filter": {"resampler": "systematic", "ess_threshold": None, "cell_m": None},
    "embedding": {
        # tile and panorama image sizes are the network's input sizes (ModelConfig.aerial_px,
        # pano_hw); panorama_capture: the ground capture of the route views (None = the world's
        # evaluation capture)
        "panorama_capture": None,
        "storage_dtype": "float32",  # tile database storage: float32 | bfloat16 | int8
    },
    "converged_m": None,  # convergence threshold on the RMS particle distance; None = tile size
    "system": {
        "checkpoint": "trinomial",
        "measurement": {"kind": "gaussian", "sigma": 0.1, "beta": None},
        # which filter runs: "particle" (the paper's) or "grid" (the exact histogram filter,
        # wag.filter.grid)
        "filter": "particle",
    },
}

#: The paper's four experiments.
EXPERIMENTS: dict[str, dict[str, Any]] = {
    "chicago-c1": {"route": "C-1"},
    "chicago-c2": {"route": "C-2"},
    "chicago-c3": {"route": "C-3"},
    "singapore": {
        "world": {"preset": "singapore"},
        "route": "singapore",
        "init": {"kind": "exact"},
        "odometry_noise_frac": 0.05,
        # the grid filter's cells: a quarter tile (22.5 m) is coarser than this posterior (10 to
        # 30 m wide): its mean strays 26 m (median) from the exact one; 3 m cells stay within
        # 0.2 m (benchmarks/bench_grid.py --network), 480 x 480 cells, 2 s a run
        "filter": {"cell_m": 3.0},
    },
    # global localisation (beyond the paper): the same paths from no initial guess at all, a
    # uniform prior over the whole 236 km^2 grid, for either filter
    **{f"chicago-c{k}-global": {"route": f"C-{k}", "init": {"kind": "uniform"}} for k in (1, 2, 3)},
    # a limited field of view and an unknown heading (issue 28, ReWAG): the same paths and prior,
    # seen by a forward-facing pinhole camera of 90 or 72 degrees. The pose-aware database has 16
    # rows a tile (1,048,576 for Chicago, 512 MB as float32): int8 storage (128 MB) keeps a step
    # within the issue's 50 ms
    **{
        f"chicago-c{k}-fov{fov}": {
            "route": f"C-{k}",
            "camera": {"name": f"fov{fov}"},
            "embedding": {"storage_dtype": "int8"},
        }
        for k in (1, 2, 3)
        for fov in (90, 72)
    },
    # a kidnapping: at step 60 the true position jumps 2 to 5 km (a street drive from there on)
    # and the odometry reports an ordinary step (wag.world.kidnap)
    **{
        f"chicago-c{k}-kidnap": {"route": f"C-{k}", "kidnap": dict(KIDNAP_DEFAULTS)}
        for k in (1, 2, 3)
    },
}

#: Which network plays each role in an experiment (issue 13). A system names a role,
#: ``trinomial`` (WAG's network), ``baseline`` (the binomial one), the pose network ``rewag``
#: (``rewag-fine``'s fine stage too) or, for the fine stage (``system.fine.checkpoint``),
#: ``triplet``; Chicago keeps the networks trained on Chicago's worlds, and Singapore, a city of
#: another style, uses the networks trained on the four VIGOR-like styles (``wag train --styles
#: manhattan,seattle,sanfrancisco,chicago``), none of them Singapore, its fine stage included
#: (``multi-triplet``, issue 25). ``--set system.checkpoint=...`` and ``--set
#: system.fine.checkpoint=...`` still pick any network.
EXPERIMENT_NETWORKS: dict[str, dict[str, str]] = {
    "singapore": {
        "trinomial": "multi-trinomial",
        "baseline": "multi-baseline",
        "triplet": "multi-triplet",
    },
    # the limited-field-of-view experiments: the pose-aware network trained on the four styles'
    # worlds >= 1000 at 90 degrees (``wag train pose --camera fov90 --styles ...``), also for the
    # 72-degree camera it never saw; the panorama systems (``wag``, ``fov-agnostic``) keep
    # Chicago's trinomial network (trained on Chicago's worlds >= 1000)
    # ``rewag-cross`` (ReWAG's unseen-city test): the pose network trained on a field of view
    # drawn from 60-100 degrees on manhattan, seattle and sanfrancisco only, never chicago
    **{
        f"chicago-c{k}-fov{fov}": {"rewag": "rewag-fov90", "rewag-cross": "rewag-fov60-100-cross"}
        for k in (1, 2, 3)
        for fov in (90, 72)
    },
}

#: The systems compared: checkpoint and measurement model (the ``system`` key of a config).
SYSTEMS: dict[str, dict[str, Any]] = {
    "wag": {
        "checkpoint": "trinomial",
        "measurement": {"kind": "gaussian", "sigma": 0.1, "beta": None},
    },
    "baseline": {
        "checkpoint": "baseline",
        "measurement": {"kind": "exponential", "sigma": None, "beta": "fit"},
    },
    "no-trinomial": {
        "checkpoint": "baseline",
        "measurement": {"kind": "gaussian", "sigma": 0.1, "beta": None},
    },
    # the same systems with the exact grid filter instead of the particle filter
    "wag-grid": {
        "checkpoint": "trinomial",
        "measurement": {"kind": "gaussian", "sigma": 0.1, "beta": None},
        "filter": "grid",
    },
    "baseline-grid": {
        "checkpoint": "baseline",
        "measurement": {"kind": "exponential", "sigma": None, "beta": "fit"},
        "filter": "grid",
    },
}

#: Dead reckoning alone: the particle filter with no measurement (every tile equally likely), so
#: the prior moves with the odometry and its noise. The floor every system has to beat. The
#: network still runs, for the per-step similarity metrics (``true_rank``), never for weights.
SYSTEMS["odometry"] = {
    **SYSTEMS["wag"],
    "measurement": {"kind": "none", "sigma": None, "beta": None},
}
#: WAG with the coarse-to-fine stage (``system.fine``, :data:`wag.system.schema.FINE_DEFAULTS`).
SYSTEMS["wag-fine"] = {**SYSTEMS["wag"], "fine": dict(FINE_DEFAULTS)}
SYSTEMS["wag-fine-grid"] = {**SYSTEMS["wag-grid"], "fine": dict(FINE_DEFAULTS)}
#: Denser databases than one image per tile (:mod:`wag.tiles.dense`; ``system.database``):
#: overlapping 60 m crops every 30 m and every 15 m (VIGOR's dense sampling), and a finer
#: non-overlapping grid of 30 m tiles. The other side of the accuracy-storage trade
#: (``fig_frontier``).
SYSTEMS["wag-overlap30"] = {**SYSTEMS["wag"], "database": {"stride_m": 30.0, "footprint_m": 60.0}}
SYSTEMS["wag-overlap15"] = {**SYSTEMS["wag"], "database": {"stride_m": 15.0, "footprint_m": 60.0}}
SYSTEMS["wag-tiles30"] = {**SYSTEMS["wag"], "database": {"stride_m": 30.0, "footprint_m": 30.0}}
# the same dense databases embedded by the triplet network, whose similarity peaks at the agent
# (``wag offsets``): with a crop every 15 or 30 m every query is nearly centred in one, the regime
# such networks are trained for (VIGOR's), so these are the strongest dense competitors
for _stride in (30, 15):
    SYSTEMS[f"triplet-overlap{_stride}"] = {
        **SYSTEMS[f"wag-overlap{_stride}"],
        "checkpoint": "triplet",
    }
#: ``max(s)`` from an inverted-file index instead of the full pass (``system.max_search`` of
#: ``wag-ivf``; :class:`wag.tiles.maxsearch.MaxIndex`): ``nlist`` clusters (``null``: its default),
#: ``nprobe`` scored per step. What a country-sized map needs (README, "From a city to a
#: country"); needs FAISS (the ``scale`` extra).
SYSTEMS["wag-ivf"] = {**SYSTEMS["wag"], "max_search": dict(MAX_SEARCH_DEFAULTS)}

#: A limited field of view and an unknown heading (issue 28; ReWAG, Downes et al. 2023): the
#: pose-aware network (one aerial embedding per tile and heading bin, :mod:`wag.nn.pose`) and the
#: filter over (x, y, heading) (:mod:`wag.filter.pose`), from a uniform heading or a noisy
#: compass. ``fov-agnostic`` feeds the camera's image to the panorama network with one north-up
#: embedding per tile and the planar filter, as if the camera had not changed (its odometry in
#: the map's frame: it is given the heading the others must find). In a camera experiment the
#: other planar systems (``wag``, ``odometry``) see the 360-degree panorama at the same poses.
SYSTEMS["rewag"] = {
    "checkpoint": "rewag",
    # the paper's Gaussian (Eq. 4) with the pose network's own sigma, fitted on its validation
    # worlds (wag fit-measurement): its z over 16 bins a tile is wider than the paper's 0.1
    "measurement": {"kind": "gaussian", "sigma": "fit", "beta": None},
    "filter": "pose",
    "heading": dict(HEADING_DEFAULTS),
}
SYSTEMS["rewag-compass"] = {
    **SYSTEMS["rewag"],
    "heading": {"prior": "compass", "sigma_deg": 10.0},
}
SYSTEMS["fov-agnostic"] = {**SYSTEMS["wag"], "ground_view": "camera"}
#: ``rewag`` with each particle's similarity interpolated linearly between its tile's two
#: nearest heading bins (the issue's "interpolate between bins if that helps; measure it").
SYSTEMS["rewag-linear"] = {**SYSTEMS["rewag"], "heading_interp": "linear"}
#: ``rewag`` with the cross-style network (role ``rewag-cross``): trained on three styles with a
#: randomised field of view, run in Chicago with a 72-degree camera (ReWAG's Boston test).
SYSTEMS["rewag-cross"] = {**SYSTEMS["rewag"], "checkpoint": "rewag-cross"}
#: ``rewag`` with the coarse-to-fine stage (:mod:`wag.filter.fine`): the crop lattice embedded
#: by the pose network itself at its K heading bins (role ``rewag``: no pose network of another
#: loss is shipped, and the camera's queries are embedded once for both stages), the fine
#: measurement a particle's nearest crop at its heading's bin; sigma fitted for that network
#: with its camera on its validation worlds (:func:`wag.system.fits.fine_fit`).
SYSTEMS["rewag-fine"] = {**SYSTEMS["rewag"], "fine": {**FINE_DEFAULTS, "checkpoint": "rewag"}}

#: Lost and found (:mod:`wag.filter.recovery`): WAG with divergence detection (the posterior of
#: "anywhere on the map" against the belief) and sensor resetting from the step's top tiles, and
#: the grid filter with a mixing floor (a uniform share of ``floor`` after each prediction). A
#: floor of 1e-4 spread over the map moves the weighted mean by at most 1e-4 of the map's
#: half-width (under a metre in Chicago) and gives the true cell 1e-4 / n_cells of the mass to
#: grow from.
SYSTEMS["wag-recover"] = {
    **SYSTEMS["wag"],
    "recovery": dict(RECOVERY_DEFAULTS),
    # images a few metres apart (a robot's camera at 1 Hz) see the same tile: each step counts
    # for min(1, moved / 60 m) of an independent measurement (the paper's steps of 250-350 m
    # count in full, so its paths run as they did)
    "temper_m": 60.0,
}
SYSTEMS["wag-grid-floor"] = {**SYSTEMS["wag-grid"], "floor": 1e-4}

#: The sensitivity study's values (wag.studies.sensitivity): the Gaussian model's sigma
#: (Eq. 4, the paper's 0.1 among them) and the exponential model's beta (Eq. 3).
SENSITIVITY_GRIDS: dict[str, tuple[float, ...]] = {
    "sigma": (0.02, 0.03, 0.05, 0.07, 0.1, 0.15, 0.2, 0.3, 0.5),
    "beta": (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0),
}


# ---------------------------------------------------------------------------------------------
# The paper's numbers (Table summary_results, Table sing_acc, Section "Trinomial loss ablation",
# Section "Computation and Storage"). ``None`` = did not converge.
# ---------------------------------------------------------------------------------------------

PAPER_CHICAGO: dict[str, dict[str, dict[str, float | None]]] = {
    # experiment -> system -> metric (Table summary_results)
    "chicago-c1": {
        "baseline": {"average_error_m": 1529.0, "final_error_m": 1236.0, "convergence_step": None},
        "wag": {"average_error_m": 314.0, "final_error_m": 21.0, "convergence_step": 74.0},
        # Trinomial loss ablation (Fig. vig_conv): no final error reported.
        "no-trinomial": {"average_error_m": 776.0, "convergence_step": 146.0},
    },
    "chicago-c2": {
        "baseline": {"average_error_m": 1186.0, "final_error_m": 1175.0, "convergence_step": None},
        "wag": {"average_error_m": 948.0, "final_error_m": 11.0, "convergence_step": 98.0},
    },
    "chicago-c3": {
        "baseline": {"average_error_m": 2290.0, "final_error_m": 1880.0, "convergence_step": None},
        "wag": {"average_error_m": 2130.0, "final_error_m": 53.0, "convergence_step": 101.0},
    },
}

#: Table sing_acc: average error (m) on the Singapore path. CVM-Net is Hu et al.'s system, whose
#: figure the paper quotes; we have no CVM-Net, so our Singapore "baseline" row is the paper's
#: baseline system (binomial network + exponential model) and is shown next to CVM-Net's number.
PAPER_SINGAPORE: dict[str, dict[str, float]] = {
    "cvm-net": {"average_error_m": 16.39},
    "wag": {"average_error_m": 5.92},
}

#: Section "Computation and Storage": time of one similarity and of one Chicago step.
PAPER_SIMILARITY_S_PER_TILE = 1.9552e-5
PAPER_SIMILARITY_S_PER_STEP_CHICAGO = 1.28


def paper_value(experiment: str, system: str, metric: str) -> float | None | str:
    """The paper's number for ``(experiment, system, metric)``; ``"-"`` when it did not converge,
    ``None`` when the paper reports nothing."""
    if experiment == "singapore":
        key = "cvm-net" if system == "baseline" else system
        return PAPER_SINGAPORE.get(key, {}).get(metric)
    # a global run is set beside the paper's run of the same path (which had a prior)
    row = PAPER_CHICAGO.get(experiment.removesuffix("-global"), {}).get(system)
    if row is None or metric not in row:
        return None
    value = row[metric]
    return "-" if value is None else value


def make_config(
    experiment: str, system: str, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The full configuration of one run: defaults, the experiment preset, the system preset,
    then ``overrides`` (nested dict, e.g. from :func:`wag.config.parse_overrides`).

    The result carries the names under ``"experiment"`` and ``"system"["name"]`` and is what the
    run's summary records and hashes.
    """
    if experiment not in EXPERIMENTS:
        valid = sorted(EXPERIMENTS)
        raise ConfigError(f"unknown experiment {experiment!r}; valid experiments: {valid}")
    preset = dict(EXPERIMENTS[experiment])
    camera = preset.pop("camera", None)  # only the camera experiments carry it (module doc)
    kidnap = preset.pop("kidnap", None)  # and only the kidnap experiments this one
    conf = resolve(DEFAULTS, {experiment: preset}, experiment, None, kind="experiment")
    if camera is not None:
        conf["camera"] = merge(dict(CAMERA_DEFAULTS), camera, where=f"experiment {experiment}")
    if kidnap is not None:
        conf["kidnap"] = merge(dict(KIDNAP_DEFAULTS), kidnap, where=f"experiment {experiment}")
    if system not in SYSTEMS:
        raise ConfigError(f"unknown system {system!r}; valid systems: {sorted(SYSTEMS)}")
    preset = dict(SYSTEMS[system])
    optional = {k: preset.pop(k) for k in OPTIONAL_SYSTEM_KEYS if k in preset}
    conf["system"] = merge(conf["system"], preset, where=f"system {system}")
    roles = EXPERIMENT_NETWORKS.get(experiment, {})
    conf["system"]["checkpoint"] = roles.get(
        conf["system"]["checkpoint"], conf["system"]["checkpoint"]
    )
    # only the systems that have them carry these keys (see the module doc)
    conf["system"].update(copy.deepcopy(optional))
    if "fine" in conf["system"]:
        fine = conf["system"]["fine"]
        fine["checkpoint"] = roles.get(fine["checkpoint"], fine["checkpoint"])
    conf = merge(conf, overrides, where="--set")
    conf = {"experiment": experiment, **conf}
    conf["system"] = {"name": system, **conf["system"]}
    validate(conf)
    return copy.deepcopy(conf)


def reference() -> list[tuple[str, Any, str, str]]:
    """The configuration reference: ``(dotted key, default, allowed, help)`` of every setting
    the rules check (:data:`wag.system.schema.SCHEMA`), in their order, with the defaults of
    :data:`DEFAULTS` and of the groups only some systems carry (:data:`FINE_DEFAULTS`,
    :data:`MAX_SEARCH_DEFAULTS`, :data:`HEADING_DEFAULTS`, :data:`RECOVERY_DEFAULTS`, the
    camera experiments' :data:`CAMERA_DEFAULTS` and the kidnap experiments'
    :data:`KIDNAP_DEFAULTS`; a denser database has none)."""
    defaults = copy.deepcopy(DEFAULTS)
    defaults["system"].update(
        fine=FINE_DEFAULTS, max_search=MAX_SEARCH_DEFAULTS, heading=HEADING_DEFAULTS
    )
    defaults["system"]["ground_view"] = "pano"
    defaults["system"].update(recovery=RECOVERY_DEFAULTS, floor=0.0)
    defaults["camera"] = CAMERA_DEFAULTS
    defaults["kidnap"] = KIDNAP_DEFAULTS
    return SCHEMA.reference(defaults)
