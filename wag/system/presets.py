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
the paper's future work): its ``system.fine`` settings are :data:`FINE_DEFAULTS`. Only the systems
that have a fine stage carry the ``fine`` key, so the other systems' configurations, and their
runs' hashes, are those of before.
"""

from __future__ import annotations

import copy
from typing import Any

from wag.config import ConfigError, merge, resolve
from wag.errors import bad_setting, is_integer, is_number
from wag.filter.cells import RESAMPLER_NAMES, cells_per_tile, filter_bytes
from wag.geo import grid_preset
from wag.memory import too_big
from wag.nn.shipped import SHIPPED, resolve_checkpoint_path
from wag.world.config import PRESETS as WORLD_PRESETS
from wag.world.config import world_config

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
}

#: Which network plays each role in an experiment (issue 13). A system names a role,
#: ``trinomial`` (WAG's network), ``baseline`` (the binomial one) or, for the fine stage
#: (``system.fine.checkpoint``), ``triplet``; Chicago keeps the networks trained on Chicago's
#: worlds, and Singapore, a city of another style, uses the networks trained on the four
#: VIGOR-like styles (``wag train --styles manhattan,seattle,sanfrancisco,chicago``), none of them
#: Singapore, its fine stage included (``multi-triplet``, issue 25). ``--set
#: system.checkpoint=...`` and ``--set system.fine.checkpoint=...`` still pick any network.
EXPERIMENT_NETWORKS: dict[str, dict[str, str]] = {
    "singapore": {
        "trinomial": "multi-trinomial",
        "baseline": "multi-baseline",
        "triplet": "multi-triplet",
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
#: The coarse-to-fine stage's settings (``system.fine`` of ``wag-fine``; :mod:`wag.filter.fine`).
#: ``checkpoint``: the network that embeds the crops and the query: the triplet network, whose
#: similarity peaks most sharply at the agent on validation world 1900 (``wag offsets``: the best
#: crop within 10 m for 80 % of the queries, the trinomial network's 31 %: its loss makes it flat
#: within a tile). ``half_m``/``step_m``: the crop lattice, +-90 m (1.5 tiles) in 15 m steps
#: (13 x 13 crops, 16 pixels apart). ``threshold``: the stage is on when the previous cloud holds
#: this much of its mass within one tile of its estimate. ``sigma``: ``"fit"`` (on the network's
#: validation worlds, :func:`wag.experiments.inputs.fine_fit`) or a number.
FINE_DEFAULTS: dict[str, Any] = {
    "checkpoint": "triplet",
    "half_m": 90.0,
    "step_m": 15.0,
    "threshold": 0.5,
    "sigma": "fit",
}
SYSTEMS["wag-fine"] = {**SYSTEMS["wag"], "fine": dict(FINE_DEFAULTS)}
SYSTEMS["wag-fine-grid"] = {**SYSTEMS["wag-grid"], "fine": dict(FINE_DEFAULTS)}
#: Denser databases than one image per tile (:mod:`wag.tiles.dense`; ``system.database``):
#: overlapping 60 m crops every 30 m and every 15 m (VIGOR's dense sampling), and a finer
#: non-overlapping grid of 30 m tiles. The other side of the accuracy-storage trade
#: (``fig_frontier``).
DATABASE_KEYS = ("stride_m", "footprint_m")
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
MAX_SEARCH_DEFAULTS: dict[str, Any] = {"kind": "ivf", "nlist": None, "nprobe": 4}
SYSTEMS["wag-ivf"] = {**SYSTEMS["wag"], "max_search": dict(MAX_SEARCH_DEFAULTS)}
#: The system keys only some systems carry (so the others' configurations and hashes stay).
OPTIONAL_SYSTEM_KEYS = ("fine", "database", "max_search")

#: The sensitivity study's values (wag.studies.sensitivity): the Gaussian model's sigma
#: (Eq. 4, the paper's 0.1 among them) and the exponential model's beta (Eq. 3).
SENSITIVITY_GRIDS: dict[str, tuple[float, ...]] = {
    "sigma": (0.02, 0.03, 0.05, 0.07, 0.1, 0.15, 0.2, 0.3, 0.5),
    "beta": (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0),
}

STORAGE_DTYPES = ("float32", "bfloat16", "int8")
MEASUREMENT_KINDS = ("gaussian", "exponential", "none")
INIT_KINDS = ("gaussian", "exact", "uniform")
FILTER_KINDS = ("particle", "grid")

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
    conf = resolve(DEFAULTS, EXPERIMENTS, experiment, None, kind="experiment")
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


def validate(conf: dict[str, Any]) -> None:
    """Check every setting of a resolved configuration before any work starts.

    Raises :class:`ConfigError` naming the setting, its bad value and what it must be: the
    choices, the type or the range; a checkpoint must be shipped or an existing file, and the
    route one of the world's.
    """
    world = conf["world"]
    preset = world["preset"]
    synthetic = not str(preset).startswith(("real:", "vigor:"))
    if synthetic and preset not in WORLD_PRESETS:
        raise bad_setting(
            "world.preset",
            preset,
            f"choose one of {sorted(WORLD_PRESETS)}, real:AREA or vigor:ROOT[:CITY]",
        )
    if not (is_integer(world["seed"]) and world["seed"] >= 0):
        raise bad_setting("world.seed", world["seed"], "must be an integer >= 0")
    world_conf = world_config(preset) if synthetic else None
    if not isinstance(conf["route"], str):
        raise bad_setting("route", conf["route"], "must be a route name, e.g. C-1")
    if world_conf is not None and conf["route"] not in world_conf["routes"]["presets"]:
        routes = sorted(world_conf["routes"]["presets"])
        raise bad_setting("route", conf["route"], f"world {preset} has the routes {routes}")
    if conf["max_steps"] is not None and not (
        is_integer(conf["max_steps"]) and conf["max_steps"] >= 2
    ):
        raise bad_setting("max_steps", conf["max_steps"], "must be null or an integer >= 2")
    if not (is_integer(conf["n_particles"]) and conf["n_particles"] > 0):
        raise bad_setting(
            "n_particles", conf["n_particles"], "must be a positive integer, e.g. 100000"
        )
    why = too_big(filter_bytes(conf["n_particles"]))
    if why and conf["system"].get("filter", "particle") == "particle":
        raise bad_setting("n_particles", conf["n_particles"], f"{why}; use fewer particles")
    init = conf["init"]
    if init["kind"] not in INIT_KINDS:
        raise bad_setting("init.kind", init["kind"], f"choose one of {list(INIT_KINDS)}")
    if init["kind"] == "gaussian":
        if not (is_number(init["sigma_m"]) and init["sigma_m"] > 0):
            raise bad_setting(
                "init.sigma_m", init["sigma_m"], "must be a positive number of metres"
            )
        if not (is_number(init["offset_m"]) and init["offset_m"] >= 0):
            raise bad_setting("init.offset_m", init["offset_m"], "must be a number of metres >= 0")
    noise = conf["odometry_noise_frac"]
    if not (is_number(noise) and 0 <= noise < 1):
        raise bad_setting("odometry_noise_frac", noise, "must be a number in [0, 1), e.g. 0.02")
    filt = conf["filter"]
    if filt["resampler"] not in RESAMPLER_NAMES:
        raise bad_setting(
            "filter.resampler", filt["resampler"], f"choose one of {list(RESAMPLER_NAMES)}"
        )
    ess = filt["ess_threshold"]
    if ess is not None and not (is_number(ess) and 0 < ess <= 1):
        raise bad_setting(
            "filter.ess_threshold", ess, "must be null (resample every step) or a number in (0, 1]"
        )
    cell = filt["cell_m"]
    if cell is not None and not (is_number(cell) and cell > 0):
        raise bad_setting(
            "filter.cell_m", cell, "must be null (a quarter tile) or a positive number of metres"
        )
    if cell is not None and world_conf is not None:
        tile_m = grid_preset(world_conf["grid"]).grid.tile_m
        try:
            cells_per_tile(tile_m, cell)
        except ValueError:
            raise bad_setting(
                "filter.cell_m", cell, f"must divide the {tile_m:g} m tile, e.g. {tile_m / 4:g}"
            ) from None
    emb = conf["embedding"]
    if emb["storage_dtype"] not in STORAGE_DTYPES:
        raise bad_setting(
            "embedding.storage_dtype", emb["storage_dtype"], f"choose one of {STORAGE_DTYPES}"
        )
    cap = emb["panorama_capture"]
    n_ground = world_conf["capture"]["n_ground"] if world_conf is not None else None
    if cap is not None and not (
        is_integer(cap) and cap >= 0 and (n_ground is None or cap < n_ground)
    ):
        upto = f" below {n_ground}" if n_ground is not None else ""
        raise bad_setting(
            "embedding.panorama_capture", cap, f"must be null or an integer >= 0{upto}"
        )
    if conf["converged_m"] is not None and not (
        is_number(conf["converged_m"]) and conf["converged_m"] > 0
    ):
        raise bad_setting(
            "converged_m", conf["converged_m"], "must be null (the tile size) or a positive number"
        )
    system = conf["system"]
    _check_checkpoint("system.checkpoint", system["checkpoint"])
    if system["filter"] not in FILTER_KINDS:
        raise bad_setting("system.filter", system["filter"], f"choose one of {list(FILTER_KINDS)}")
    if "fine" in system:
        _validate_fine(system["fine"])
    if "database" in system:
        _validate_database(system["database"], world_conf)
    if "max_search" in system:
        _validate_max_search(system["max_search"], system["filter"], world_conf)
    meas = system["measurement"]
    if meas["kind"] not in MEASUREMENT_KINDS:
        raise bad_setting(
            "system.measurement.kind", meas["kind"], f"choose one of {MEASUREMENT_KINDS}"
        )
    if meas["kind"] == "gaussian" and not (is_number(meas["sigma"]) and meas["sigma"] > 0):
        raise bad_setting(
            "system.measurement.sigma",
            meas["sigma"],
            "must be a positive number for the Gaussian model, e.g. 0.1",
        )
    if meas["kind"] == "exponential" and not (
        meas["beta"] == "fit" or (is_number(meas["beta"]) and meas["beta"] > 0)
    ):
        raise bad_setting(
            "system.measurement.beta",
            meas["beta"],
            "must be 'fit' or a positive number for the exponential model",
        )


def _check_checkpoint(setting: str, ckpt: Any) -> None:
    """A checkpoint setting names a shipped network or an existing ``.pt`` file."""
    if not isinstance(ckpt, str) or not resolve_checkpoint_path(ckpt).is_file():
        raise bad_setting(
            setting,
            ckpt,
            f"must be a shipped checkpoint {list(SHIPPED)} or the path of an existing .pt file",
        )


def _validate_fine(fine: Any) -> None:
    """Check ``system.fine`` (:data:`FINE_DEFAULTS`)."""
    if not isinstance(fine, dict):
        raise bad_setting(
            "system.fine", fine, f"must be a group of settings {sorted(FINE_DEFAULTS)}"
        )
    unknown, missing = (
        sorted(set(fine) - set(FINE_DEFAULTS)),
        sorted(set(FINE_DEFAULTS) - set(fine)),
    )
    if unknown or missing:
        raise bad_setting(
            "system.fine", dict(fine), f"needs exactly the settings {sorted(FINE_DEFAULTS)}"
        )
    _check_checkpoint("system.fine.checkpoint", fine["checkpoint"])
    for key in ("half_m", "step_m"):
        if not (is_number(fine[key]) and fine[key] > 0):
            raise bad_setting(
                f"system.fine.{key}", fine[key], "must be a positive number of metres"
            )
    if not fine["half_m"] >= fine["step_m"]:
        raise bad_setting(
            "system.fine.half_m", fine["half_m"], f"must be at least step_m ({fine['step_m']})"
        )
    if not (is_number(fine["threshold"]) and 0 < fine["threshold"] <= 1):
        raise bad_setting(
            "system.fine.threshold", fine["threshold"], "must be a fraction in (0, 1], e.g. 0.5"
        )
    if not (fine["sigma"] == "fit" or (is_number(fine["sigma"]) and fine["sigma"] > 0)):
        raise bad_setting(
            "system.fine.sigma", fine["sigma"], "must be 'fit' or a positive number, e.g. 0.05"
        )


def _validate_max_search(ms: Any, filter_kind: str, world_conf: dict[str, Any] | None) -> None:
    """Check ``system.max_search`` (:data:`MAX_SEARCH_DEFAULTS`); with a synthetic world, also
    ``nprobe`` against the cluster count its map gets (:func:`check_nprobe`)."""
    if not isinstance(ms, dict) or sorted(ms) != sorted(MAX_SEARCH_DEFAULTS):
        raise bad_setting(
            "system.max_search", ms, f"needs exactly the settings {sorted(MAX_SEARCH_DEFAULTS)}"
        )
    if ms["kind"] != "ivf":
        raise bad_setting("system.max_search.kind", ms["kind"], "must be 'ivf'")
    if filter_kind != "particle":
        raise bad_setting(
            "system.max_search", ms, "needs the particle filter (system.filter=particle)"
        )
    if ms["nlist"] is not None and not (isinstance(ms["nlist"], int) and ms["nlist"] >= 1):
        raise bad_setting(
            "system.max_search.nlist", ms["nlist"], "must be null (the default) or an integer >= 1"
        )
    if not (isinstance(ms["nprobe"], int) and ms["nprobe"] >= 1):
        raise bad_setting("system.max_search.nprobe", ms["nprobe"], "must be an integer >= 1")
    if world_conf is not None:
        check_nprobe(ms, grid_preset(world_conf["grid"]).grid.n_tiles)


def check_nprobe(ms: dict[str, Any], n_tiles: int) -> int:
    """The cluster count of ``system.max_search`` on a map of ``n_tiles`` (its ``nlist``, or
    :func:`wag.tiles.maxsearch.default_nlist`), or a :class:`ConfigError` when ``nprobe`` exceeds it."""
    from wag.tiles.maxsearch import default_nlist  # only for the systems with an index (torch)

    nlist = int(ms["nlist"] or default_nlist(n_tiles))
    if ms["nprobe"] > nlist:
        raise bad_setting(
            "system.max_search.nprobe",
            ms["nprobe"],
            f"must be at most nlist ({nlist} clusters for this map's {n_tiles:,} tiles)",
        )
    return nlist


def _validate_database(db: Any, world_conf: dict[str, Any] | None) -> None:
    """Check ``system.database`` (:mod:`wag.tiles.dense`)."""
    if not isinstance(db, dict) or sorted(db) != sorted(DATABASE_KEYS):
        raise bad_setting(
            "system.database", db, f"needs exactly the settings {list(DATABASE_KEYS)}"
        )
    for key in DATABASE_KEYS:
        if not (is_number(db[key]) and db[key] > 0):
            raise bad_setting(
                f"system.database.{key}", db[key], "must be a positive number of metres"
            )
    if world_conf is None:
        raise bad_setting("system.database", db, "needs a synthetic world (a preset)")
    tile_m = grid_preset(world_conf["grid"]).grid.tile_m
    for key in DATABASE_KEYS:
        k = tile_m / db[key]
        if not (k >= 1 and abs(k - round(k)) < 1e-9):
            raise bad_setting(
                f"system.database.{key}", db[key], f"must divide the {tile_m:g} m tile"
            )
