"""What a run configuration may hold: the declared rules of
:func:`wag.system.presets.make_config`'s result (:data:`SCHEMA`, on :class:`wag.config.Schema`),
the allowed kinds, and the groups only some systems carry (``system.fine``, ``system.database``,
``system.max_search``) with their defaults.

:func:`validate` checks a configuration before any work starts: the first broken rule raises
:class:`wag.config.ConfigError` ``key=value: what it must be``. The rules that depend on other
settings or on the synthetic world (a route of the world, cells that divide its tile, ``nprobe``
at most ``nlist``) are small named functions registered in the schema (``check``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from wag.config import (
    Schema,
    bad_setting,
    check,
    choice,
    integer,
    is_integer,
    number,
    rule,
)
from wag.filter.cells import RESAMPLER_NAMES, cells_per_tile, filter_bytes
from wag.filter.recovery import RECOVERY_DEFAULTS as _RECOVERY_DEFAULTS
from wag.geo import grid_preset
from wag.memory import too_big
from wag.nn.shipped import SHIPPED, resolve_checkpoint_path
from wag.world.config import PRESETS as WORLD_PRESETS
from wag.world.config import world_config

STORAGE_DTYPES = ("float32", "bfloat16", "int8")
MEASUREMENT_KINDS = ("gaussian", "exponential", "none")
INIT_KINDS = ("gaussian", "exact", "uniform")
FILTER_KINDS = ("particle", "grid", "pose")
#: How a pose filter (``system.filter: pose``) starts its heading (``system.heading.prior``):
#: uniform over 360 degrees (unknown), or from a noisy compass (ReWAG's known-heading variant).
HEADING_PRIORS = ("uniform", "compass")
#: What a planar system sees in a limited-field-of-view experiment (``system.ground_view``):
#: the camera's image (``fov-agnostic``: what a user gets by swapping the camera naively) or, by
#: default, the 360-degree panorama at the same poses (``wag``: the upper bound).
GROUND_VIEWS = ("camera", "pano")
#: The camera of a limited-field-of-view experiment (the ``camera`` group: only those
#: experiments carry it, so the others' configurations and hashes stay): its name
#: (:meth:`wag.world.camera.Camera.from_name`: ``fov90``, ``fov72``...), the mounting yaw
#: relative to the direction of travel, and the odometry's yaw noise per step (the translation's
#: is ``odometry_noise_frac``).
CAMERA_DEFAULTS: dict[str, Any] = {"name": "fov90", "mount_yaw_deg": 0.0, "yaw_noise_deg": 1.0}

#: The coarse-to-fine stage's settings (``system.fine`` of ``wag-fine``; :mod:`wag.filter.fine`).
#: ``checkpoint``: the network that embeds the crops and the query: the triplet network, whose
#: similarity peaks most sharply at the agent on validation world 1900 (``wag offsets``: the best
#: crop within 10 m for 80 % of the queries, the trinomial network's 31 %: its loss makes it flat
#: within a tile). ``half_m``/``step_m``: the crop lattice, +-90 m (1.5 tiles) in 15 m steps
#: (13 x 13 crops, 16 pixels apart). ``threshold``: the stage is on when the previous cloud holds
#: this much of its mass within one tile of its estimate. ``sigma``: ``"fit"`` (on the network's
#: validation worlds, :func:`wag.system.fits.fine_fit`) or a number. A pose filter's fine network
#: is a pose-aware one (``rewag-fine``: the role ``rewag``), a planar filter's a panorama one
#: (:func:`wag.system.fits.check_fine_network`, checked when a run loads its networks).
FINE_DEFAULTS: dict[str, Any] = {
    "checkpoint": "triplet",
    "half_m": 90.0,
    "step_m": 15.0,
    "threshold": 0.5,
    "sigma": "fit",
}
#: The settings of a denser tile database (``system.database``; :mod:`wag.tiles.dense`): the
#: crops' stride and footprint, metres; no defaults (each system names both).
DATABASE_KEYS = ("stride_m", "footprint_m")
#: ``system.max_search`` (``wag-ivf``; :class:`wag.tiles.maxsearch.MaxIndex`): ``nlist``
#: clusters (``null``: its default), ``nprobe`` scored per step.
MAX_SEARCH_DEFAULTS: dict[str, Any] = {"kind": "ivf", "nlist": None, "nprobe": 4}
#: The system keys only some systems carry (so the others' configurations and hashes stay).
OPTIONAL_SYSTEM_KEYS = (
    "fine",
    "database",
    "max_search",
    "heading",
    "ground_view",
    "recovery",
    "floor",
    "temper_m",
    "heading_interp",
)
#: ``system.heading_interp`` (a pose filter): a particle's similarity at its tile's nearest
#: heading bin, or interpolated linearly between the two nearest (:mod:`wag.filter.pose`).
HEADING_INTERPS = ("nearest", "linear")
#: ``system.recovery`` (``wag-recover``): divergence detection and sensor resetting
#: (:class:`wag.filter.recovery.Recovery`; its defaults).
RECOVERY_DEFAULTS: dict[str, Any] = dict(_RECOVERY_DEFAULTS)
#: ``kidnap`` (the ``chicago-c*-kidnap`` experiments): at ``step`` the true position jumps
#: ``min_m`` to ``max_m`` metres (a street drive from there on) without the filter being told:
#: the odometry reports an ordinary step (:mod:`wag.world.kidnap`).
KIDNAP_DEFAULTS: dict[str, Any] = {"step": 60, "min_m": 2000.0, "max_m": 5000.0}
#: The compass of ``rewag-compass``: the initial heading is drawn around a reading of this
#: standard deviation (degrees).
HEADING_DEFAULTS: dict[str, Any] = {"prior": "uniform", "sigma_deg": None}


# The cross-field rules: (value, conf, world) -> what the value must be, or None
# (wag.config.Problem); world() is the synthetic world's configuration, None for a real world.


def _synthetic(preset: Any) -> bool:
    return not str(preset).startswith(("real:", "vigor:"))


def _shipped_or_file(ckpt: Any) -> bool:
    return isinstance(ckpt, str) and resolve_checkpoint_path(ckpt).is_file()


def _checkpoint_want() -> str:
    return f"must be a shipped checkpoint {list(SHIPPED)} or the path of an existing .pt file"


def _tile_m(world: Callable) -> float:
    return grid_preset(world()["grid"]).grid.tile_m


def _route_of_world(route: str, conf: dict, world: Callable) -> str | None:
    if world() is None or route in world()["routes"]["presets"]:
        return None
    return f"world {conf['world']['preset']} has the routes {sorted(world()['routes']['presets'])}"


def _particles_fit(n: int, conf: dict, world: Callable) -> str | None:
    why = too_big(filter_bytes(n))
    if why and conf["system"].get("filter", "particle") == "particle":
        return f"{why}; use fewer particles"
    return None


def _particle_or_pose(v: Any, conf: dict, world: Callable) -> str | None:
    if conf["system"].get("filter", "particle") in ("particle", "pose"):
        return None
    return f"system.filter is {conf['system'].get('filter')!r}; the grid filter has system.floor"


def _pose_filter(v: Any, conf: dict, world: Callable) -> str | None:
    if conf["system"].get("filter") == "pose":
        return None
    return f"system.filter is {conf['system'].get('filter')!r}; only the pose filter has headings"


def _grid_filter(v: Any, conf: dict, world: Callable) -> str | None:
    if conf["system"].get("filter") == "grid":
        return None
    return f"system.filter is {conf['system'].get('filter', 'particle')!r}, not 'grid'"


def _kidnap_range(v: Any, conf: dict, world: Callable) -> str | None:
    lo = conf["kidnap"].get("min_m")
    if isinstance(lo, int | float) and isinstance(v, int | float) and v < lo:
        return f"is below kidnap.min_m {lo}"
    return None


def _cell_divides_tile(cell: Any, conf: dict, world: Callable) -> str | None:
    if cell is None or world() is None:
        return None
    try:
        cells_per_tile(_tile_m(world), cell)
    except ValueError:
        return f"must divide the {_tile_m(world):g} m tile, e.g. {_tile_m(world) / 4:g}"
    return None


def _capture_of_world(cap: Any, conf: dict, world: Callable) -> str | None:
    n_ground = world()["capture"]["n_ground"] if world() is not None else None
    if cap is None or (is_integer(cap) and cap >= 0 and (n_ground is None or cap < n_ground)):
        return None
    upto = f" below {n_ground}" if n_ground is not None else ""
    return f"must be null or an integer >= 0{upto}"


def _half_covers_step(half_m: float, conf: dict, world: Callable) -> str | None:
    step_m = conf["system"]["fine"]["step_m"]
    return None if half_m >= step_m else f"must be at least step_m ({step_m})"


def _synthetic_world(db: Any, conf: dict, world: Callable) -> str | None:
    return "needs a synthetic world (a preset)" if world() is None else None


def _divides_tile(side_m: float, conf: dict, world: Callable) -> str | None:
    tile_m = _tile_m(world)
    k = tile_m / side_m
    return None if k >= 1 and abs(k - round(k)) < 1e-9 else f"must divide the {tile_m:g} m tile"


def _particle_filter(ms: Any, conf: dict, world: Callable) -> str | None:
    if conf["system"]["filter"] == "particle":
        return None
    return "needs the particle filter (system.filter=particle)"


def _nprobe_within_nlist(nprobe: int, conf: dict, world: Callable) -> None:
    if world() is not None:
        check_nprobe(conf["system"]["max_search"], grid_preset(world()["grid"]).grid.n_tiles)


def check_nprobe(ms: dict[str, Any], n_tiles: int) -> int:
    """The cluster count of ``system.max_search`` on a map of ``n_tiles`` (its ``nlist``, or
    :func:`wag.tiles.maxsearch.default_nlist`), or a ``ConfigError`` when ``nprobe``
    exceeds it."""
    from wag.tiles.maxsearch import default_nlist  # only for the systems with an index (torch)

    nlist = int(ms["nlist"] or default_nlist(n_tiles))
    if ms["nprobe"] > nlist:
        raise bad_setting(
            "system.max_search.nprobe",
            ms["nprobe"],
            f"must be at most nlist ({nlist} clusters for this map's {n_tiles:,} tiles)",
        )
    return nlist


def _camera_name(name: Any) -> bool:
    """A camera :meth:`wag.world.camera.Camera.from_name` reads (a fixed field of view)."""
    from wag.world.camera import Camera

    try:
        cam = Camera.from_name(str(name))
    except ValueError:
        return False
    return isinstance(name, str) and getattr(cam, "fov_range", None) is None


def _pose_needs_camera(kind: Any, conf: dict, world: Callable) -> str | None:
    if kind == "pose" and "camera" not in conf:
        return "a pose filter needs a camera experiment (e.g. chicago-c1-fov90)"
    return None


_M = "must be a positive number of metres"
_GAUSSIAN = ("init.kind", "gaussian")
_FINE, _MAX = sorted(FINE_DEFAULTS), sorted(MAX_SEARCH_DEFAULTS)
_NET = "a shipped checkpoint or the path of a .pt file"

#: The rules of a run configuration (:func:`validate`), in the order they are checked.
SCHEMA = Schema(
    (
        rule(
            "world.preset",
            lambda v: not _synthetic(v) or v in WORLD_PRESETS,
            lambda: f"choose one of {sorted(WORLD_PRESETS)}, real:AREA or vigor:ROOT[:CITY]",
            lambda: f"one of {sorted(WORLD_PRESETS)}, real:AREA or vigor:ROOT[:CITY]",
        ),
        integer("world.seed", 0, help="another unseen city of the same preset"),
        rule("route", lambda v: isinstance(v, str), "must be a route name, e.g. C-1"),
        check("route", _route_of_world, "a route of the world"),
        integer("max_steps", 2, null=True, help="only the first N measurements of the route"),
        integer("n_particles", 1, want="must be a positive integer, e.g. 100000"),
        check("n_particles", _particles_fit, "fits in memory (with the particle filter)"),
        choice("init.kind", list(INIT_KINDS), help="the filter's initial distribution"),
        number("init.sigma_m", "> 0", want=_M, when=_GAUSSIAN),
        number("init.offset_m", ">= 0", want="must be a number of metres >= 0", when=_GAUSSIAN),
        number("odometry_noise_frac", "[0, 1)", want="must be a number in [0, 1), e.g. 0.02"),
        choice("filter.resampler", list(RESAMPLER_NAMES)),
        number(
            "filter.ess_threshold",
            "(0, 1]",
            null=True,
            want="must be null (resample every step) or a number in (0, 1]",
        ),
        number(
            "filter.cell_m",
            "> 0",
            null=True,
            want="must be null (a quarter tile) or a positive number of metres",
            help="the grid filter's cell side",
        ),
        check("filter.cell_m", _cell_divides_tile, "divides the world's tile"),
        choice("embedding.storage_dtype", STORAGE_DTYPES, help="the tile database's storage"),
        check("embedding.panorama_capture", _capture_of_world, "null or a ground capture"),
        number(
            "converged_m",
            "> 0",
            null=True,
            want="must be null (the tile size) or a positive number",
            help="the convergence threshold on the RMS particle distance",
        ),
        choice("system.filter", list(FILTER_KINDS)),
        check("system.filter", _pose_needs_camera, "pose only with a camera experiment"),
        rule("system.checkpoint", _shipped_or_file, _checkpoint_want, _NET, help="the network"),
        rule("system.fine", lambda v: isinstance(v, dict), f"must be a group of settings {_FINE}"),
        rule("system.fine", lambda v: set(v) == set(_FINE), f"needs exactly the settings {_FINE}"),
        rule("system.fine.checkpoint", _shipped_or_file, _checkpoint_want, _NET),
        number("system.fine.half_m", "> 0", want=_M, help="half the crop lattice's width"),
        number("system.fine.step_m", "> 0", want=_M, help="the crop lattice's step"),
        check("system.fine.half_m", _half_covers_step, "at least step_m"),
        number("system.fine.threshold", "(0, 1]", want="must be a fraction in (0, 1], e.g. 0.5"),
        number(
            "system.fine.sigma",
            "> 0",
            words=("fit",),
            want="must be 'fit' or a positive number, e.g. 0.05",
        ),
        rule(
            "system.database",
            lambda v: isinstance(v, dict) and sorted(v) == sorted(DATABASE_KEYS),
            f"needs exactly the settings {list(DATABASE_KEYS)}",
            f"a group of exactly the settings {list(DATABASE_KEYS)}",
        ),
        number("system.database.stride_m", "> 0", want=_M),
        number("system.database.footprint_m", "> 0", want=_M),
        check("system.database", _synthetic_world, "in a synthetic world"),
        check("system.database.stride_m", _divides_tile, "divides the world's tile"),
        check("system.database.footprint_m", _divides_tile, "divides the world's tile"),
        rule(
            "system.max_search",
            lambda v: isinstance(v, dict) and sorted(v) == _MAX,
            f"needs exactly the settings {_MAX}",
            f"a group of exactly the settings {_MAX}",
        ),
        rule("system.max_search.kind", lambda v: v == "ivf", "must be 'ivf'"),
        check("system.max_search", _particle_filter, "with the particle filter"),
        rule(
            "system.max_search.nlist",
            lambda v: v is None or (isinstance(v, int) and v >= 1),
            "must be null (the default) or an integer >= 1",
            help="clusters of the index (null: its default)",
        ),
        rule(
            "system.max_search.nprobe",
            lambda v: isinstance(v, int) and v >= 1,
            "must be an integer >= 1",
            help="clusters scored per step",
        ),
        check("system.max_search.nprobe", _nprobe_within_nlist, "at most nlist"),
        rule(
            "camera",
            lambda v: isinstance(v, dict) and sorted(v) == sorted(CAMERA_DEFAULTS),
            f"needs exactly the settings {sorted(CAMERA_DEFAULTS)}",
            f"a group of exactly the settings {sorted(CAMERA_DEFAULTS)}",
        ),
        rule(
            "camera.name",
            _camera_name,
            "must be a camera name: pano, fovNN (a pinhole of NN degrees, 1 < NN < 180)",
            help="the agent's camera",
        ),
        number("camera.mount_yaw_deg", "[-180, 180]", want="must be degrees in [-180, 180]"),
        number("camera.yaw_noise_deg", ">= 0", want="must be degrees >= 0, e.g. 1.0"),
        rule(
            "system.heading",
            lambda v: isinstance(v, dict) and sorted(v) == sorted(HEADING_DEFAULTS),
            f"needs exactly the settings {sorted(HEADING_DEFAULTS)}",
            f"a group of exactly the settings {sorted(HEADING_DEFAULTS)}",
        ),
        choice("system.heading.prior", HEADING_PRIORS, help="the pose filter's initial heading"),
        number(
            "system.heading.sigma_deg",
            "> 0",
            want="must be the compass's standard deviation in degrees, e.g. 10",
            when=("system.heading.prior", "compass"),
        ),
        choice("system.ground_view", GROUND_VIEWS, help="what a planar system sees"),
        rule(
            "system.recovery",
            lambda v: isinstance(v, dict) and sorted(v) == sorted(RECOVERY_DEFAULTS),
            f"needs exactly the settings {sorted(RECOVERY_DEFAULTS)}",
            f"a group of exactly the settings {sorted(RECOVERY_DEFAULTS)}",
        ),
        check("system.recovery", _particle_or_pose, "with a particle or pose filter"),
        number(
            "system.recovery.hazard",
            "(0, 1)",
            want="must be a probability in (0, 1), e.g. 0.01",
            help="the prior chance per step that the agent was carried off",
        ),
        number("system.recovery.threshold", "[0, 1)", want="must be a lost score in [0, 1)"),
        number("system.recovery.max_fraction", "[0, 1]", want="must be a fraction in [0, 1]"),
        rule(
            "system.recovery.top_tiles",
            lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1,
            "must be an integer >= 1",
            help="the best tiles sensor resetting draws from",
        ),
        number("system.floor", "[0, 1)", want="must be a fraction in [0, 1), e.g. 1e-4"),
        number(
            "system.temper_m",
            "> 0",
            null=True,
            want="must be null or a positive number of metres, e.g. 60 (one tile)",
            help="motion over which two measurements count as independent views",
        ),
        check("system.floor", _grid_filter, "with the grid filter"),
        choice(
            "system.heading_interp",
            list(HEADING_INTERPS),
            help="a pose filter's similarity between heading bins",
        ),
        check("system.heading_interp", _pose_filter, "with the pose filter"),
        rule(
            "kidnap",
            lambda v: isinstance(v, dict) and sorted(v) == sorted(KIDNAP_DEFAULTS),
            f"needs exactly the settings {sorted(KIDNAP_DEFAULTS)}",
            f"a group of exactly the settings {sorted(KIDNAP_DEFAULTS)}",
        ),
        rule(
            "kidnap.step",
            lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1,
            "must be a step >= 1",
            help="the step at which the true position jumps",
        ),
        number("kidnap.min_m", "> 0", want=_M, help="the shortest jump"),
        number("kidnap.max_m", "> 0", want=_M, help="the longest jump"),
        check("kidnap.max_m", _kidnap_range, "at least min_m"),
        choice("system.measurement.kind", MEASUREMENT_KINDS),
        number(
            "system.measurement.sigma",
            "> 0",
            words=("fit",),
            want="must be a positive number for the Gaussian model, e.g. 0.1, or 'fit'",
            when=("system.measurement.kind", "gaussian"),
        ),
        number(
            "system.measurement.beta",
            "> 0",
            words=("fit",),
            want="must be 'fit' or a positive number for the exponential model",
            when=("system.measurement.kind", "exponential"),
        ),
    ),
    optional=("camera", "kidnap", *(f"system.{k}" for k in OPTIONAL_SYSTEM_KEYS)),
)


def validate(conf: dict[str, Any]) -> None:
    """Check every setting of a resolved configuration before any work starts (:data:`SCHEMA`).

    Raises :class:`ConfigError` naming the setting, its bad value and what it must be: the
    choices, the type or the range; a checkpoint must be shipped or an existing file, and the
    route one of the world's.
    """
    preset = conf["world"]["preset"]
    SCHEMA.validate(conf, lambda: world_config(preset) if _synthetic(preset) else None)
