"""The measurement models a system names, and their fits (Eq. 3-4).

WAG's Gaussian model on ``max(s) - s_k`` uses the configured sigma; the baseline's exponential
model ``beta exp(-beta d)`` has its beta fitted by maximum likelihood (``1 / mean(d)``) on
validation pairs of the network's validation worlds, never an experiment world. The fits of the
shipped checkpoints ship in ``wag/system/measurement_fits.json`` (keyed by the checkpoint's
sha256, written by ``wag fit-measurement --ship``); another checkpoint is fitted on first use and
cached (checked, :func:`wag.io.read_checked`). A pose-aware network (:mod:`wag.nn.pose`) is
fitted on its own measurement: views of its camera at uniform headings against every (tile,
heading bin) cell (:func:`pose_validation_pairs`). :func:`make_fine` builds the coarse-to-fine stage
with its sigma fitted the same way (:func:`fine_fit`, :mod:`wag.system.fine`).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wag.io import (
    read_checked,
    write_json,
    write_json_checked,
)
from wag.nn.checkpoint import checkpoint_for, checkpoint_sha256
from wag.tiles.cache import cache_root, world_key
from wag.world.world import world_for

if TYPE_CHECKING:  # for annotations only: this module needs no world code to import
    pass


#: Validation pairs per kind (positive, semi-positive) for the measurement-model fit.
FIT_PAIRS_PER_KIND = 300


#: World whose validation split the measurement models are fitted on.
FIT_WORLD = "chicago"


#: Fits of the shipped checkpoints: ``{checkpoint sha256: fit}``.
SHIPPED_FITS = Path(__file__).with_name("measurement_fits.json")


def shipped_fits() -> dict[str, dict[str, Any]]:
    """``{checkpoint sha256: fit}`` from :data:`SHIPPED_FITS` (empty if absent)."""
    return json.loads(SHIPPED_FITS.read_text()) if SHIPPED_FITS.exists() else {}


def fit_worlds(checkpoint: str) -> list[tuple[str, int]]:
    """``[(preset, seed), ...]``: the worlds a network's measurement models are fitted on, its
    validation worlds (never an experiment world: DESIGN.md, "Worlds for training and worlds for
    experiments"). A checkpoint that records none falls back to :data:`FIT_WORLD` seed 0."""
    from wag.nn.checkpoint import checkpoint_worlds

    _, meta = checkpoint_for(checkpoint)
    worlds = [(str(w["preset"]), int(w["seed"])) for w in checkpoint_worlds(meta)["val"]]
    return worlds or [(FIT_WORLD, 0)]


def network_camera(model: Any, meta: dict[str, Any]) -> str | None:
    """The camera a pose-aware network (:class:`wag.nn.pose.PoseNet`) sees with, its checkpoint's
    ``meta["camera"]`` (e.g. ``"fov90"``); ``None`` for a panorama network."""
    from wag.nn.pose import PoseNet

    if not isinstance(model, PoseNet):
        return None
    camera = meta.get("camera")
    if not camera:
        raise ValueError(
            "a pose network's checkpoint must record meta['camera'] (e.g. 'fov90'); "
            "retrain it with `wag train pose --camera NAME`"
        )
    return str(camera)


def fit_camera(name: str, **kw: Any) -> Any:
    """The fixed :class:`wag.world.camera.Camera` a pose network's fits render with: ``name``
    (:meth:`~wag.world.camera.Camera.from_name`, ``kw`` its size), a range such as ``fov60-100``
    (a network trained on fields of view drawn per sample) at its middle, ``Camera.fov_deg``."""
    from wag.world.camera import Camera

    cam = Camera.from_name(name, **kw)
    return replace(cam, fov_range=None) if cam.fov_range is not None else cam


def validation_pairs(
    model: Any,
    worlds: list[tuple[str, int]],
    n_per_kind: int,
    progress: bool = True,
    queries: dict | None = None,
    camera: str | None = None,
) -> dict[str, np.ndarray]:
    """Pair statistics (:func:`wag.nn.evaluate.query_statistics`) of ``n_per_kind`` positive and
    semi-positive queries shared evenly between ``worlds``, each world's queries in its ``val``
    split against that split's tiles; the arrays of all worlds concatenated, plus ``world`` (the
    index of each query's world). ``queries`` caches rendered queries across networks. A pose
    network (:class:`wag.nn.pose.PoseNet`) is measured with ``camera``
    (:func:`pose_validation_pairs`)."""
    from wag.nn.evaluate import query_statistics, sample_queries
    from wag.nn.pose import PoseNet

    if isinstance(model, PoseNet):
        return pose_validation_pairs(model, worlds, n_per_kind, camera, progress, queries)
    hw = tuple(int(v) for v in model.config.pano_hw)
    parts = []
    shares = [
        n_per_kind // len(worlds) + (i < n_per_kind % len(worlds)) for i in range(len(worlds))
    ]
    for w, ((preset, seed), n) in enumerate(zip(worlds, shares, strict=True)):
        if n == 0:
            continue
        world = world_for(preset, seed)
        db = np.asarray(world.tile_indices_of_split("val"), dtype=np.int64)
        key = (preset, seed, n, hw)
        q = (queries or {}).get(key)
        if q is None:
            q = sample_queries(world, "val", n, 0, hw, db, progress=progress)
            if queries is not None:
                queries[key] = q
        st = query_statistics(world, model, q, db, progress=progress, cache_dir=False)
        parts.append(
            {
                "xy": q.xy,
                "kind": q.kind,
                "sim_true": st.sim_true,
                "sim_max": st.sim_max,
                "z": st.z,
                "dist_true": st.dist_true,
                "rank": st.rank,
                "world": np.full(len(q.xy), w),
            }
        )
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def world_shares(n: int, n_worlds: int) -> list[int]:
    """``n`` queries shared evenly between ``n_worlds`` worlds, the first ones one more."""
    return [n // n_worlds + (i < n % n_worlds) for i in range(n_worlds)]


def pose_validation_pairs(
    model: Any,
    worlds: list[tuple[str, int]],
    n_per_kind: int,
    camera: str | None,
    progress: bool = True,
    queries: dict | None = None,
) -> dict[str, np.ndarray]:
    """:func:`validation_pairs` of a pose-aware network (ReWAG, arXiv 2308.07432): each query is
    seen by ``camera`` (:meth:`wag.world.camera.Camera.from_name`; a range such as ``fov60-100``
    at its middle, ``Camera.fov_deg``) at a heading ``U[0, 360)``
    (:func:`wag.nn.evaluate_pose.sample_pose_queries`, seed 0) and compared with every tile of
    its world's ``val`` split at all ``K`` heading bins
    (:func:`wag.nn.evaluate_pose.pose_query_statistics`). Its measurement is the pose-aware one:
    ``z = max over all (tile, bin) - s[true tile, true bin]`` and ``dist_true`` the Euclidean
    embedding distance of the true cell (:func:`wag.filter.measurement.euclidean_from_cosine`);
    ``rank`` is the true cell's rank among the ``n_tiles K`` cells. Also ``heading_deg`` (the
    true heading), ``true_bin``, ``rank_tile`` and ``heading_err_deg`` (of the best cell)."""
    from wag.filter.measurement import euclidean_from_cosine
    from wag.nn.evaluate_pose import embed_tiles_pose, pose_query_statistics, sample_pose_queries

    if not camera:
        raise ValueError("camera: a pose network needs the camera it sees with, e.g. 'fov90'")
    cam = fit_camera(camera)
    parts = []
    for w, ((preset, seed), n) in enumerate(
        zip(worlds, world_shares(n_per_kind, len(worlds)), strict=True)
    ):
        if n == 0:
            continue
        world = world_for(preset, seed)
        db = np.asarray(world.tile_indices_of_split("val"), dtype=np.int64)
        key = (preset, seed, n, "pose", cam.name)
        q = (queries or {}).get(key)
        if q is None:
            q = sample_pose_queries(world, "val", n, 0, cam, db, progress=progress)
            if queries is not None:
                queries[key] = q
        emb = embed_tiles_pose(world, model, db, progress=progress)
        st = pose_query_statistics(model, q, db, emb)
        parts.append(
            {
                "xy": q.xy,
                "kind": q.kind,
                "heading_deg": q.heading_deg,
                "true_bin": st["true_bin"],
                "sim_true": st["sim_true"],
                "sim_max": st["sim_max"],
                "z": st["z"],
                "dist_true": euclidean_from_cosine(st["sim_true"]),
                "rank": st["rank_pose"],
                "rank_tile": st["rank_tile"],
                "heading_err_deg": st["heading_err_deg"],
                "world": np.full(len(q.xy), w),
            }
        )
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def measurement_fit(
    checkpoint: str, progress: bool = True, use_shipped: bool = True, compute: bool = True
) -> dict[str, Any] | None:
    """Maximum-likelihood fits on validation pairs of the network's validation worlds
    (:func:`fit_worlds`), cached per network:
    ``{"beta": 1/mean(d), "sigma": sqrt(mean(z^2)), "n_pairs", "mean_d", "worlds", "source", ...}``
    (``source``: shipped, cache or computed). ``compute=False`` returns ``None`` instead of
    fitting. A pose-aware network's fit (:func:`pose_validation_pairs`) is of its own
    measurement, over (tile, heading) cells, with its checkpoint's camera, recorded as
    ``camera``."""
    from wag.filter.measurement import fit_exponential_beta, fit_gaussian_sigma

    sha = checkpoint_sha256(checkpoint)
    worlds = fit_worlds(checkpoint)
    keys = [world_key(world_for(p, k)) for p, k in worlds]
    wkey = keys[0] if len(keys) == 1 else hashlib.sha256("|".join(keys).encode()).hexdigest()[:16]
    shipped = shipped_fits().get(sha) if use_shipped else None
    if (
        shipped is not None
        and shipped.get("world_key") == wkey
        and shipped.get("n_pairs") == 2 * FIT_PAIRS_PER_KIND
    ):
        return {**shipped, "source": "shipped"}
    path = cache_root() / "measurement" / f"{sha[:16]}-{wkey}-n{FIT_PAIRS_PER_KIND}.json"
    cached = read_checked(path, json.loads, "measurement fit cache")
    if isinstance(cached, dict):
        return {**cached, "source": "cache"}
    if not compute:
        return None
    model, meta = checkpoint_for(checkpoint)
    camera = network_camera(model, meta)
    t0 = time.perf_counter()
    stats = validation_pairs(model, worlds, FIT_PAIRS_PER_KIND, progress, camera=camera)
    d, z = np.asarray(stats["dist_true"]), np.asarray(stats["z"])
    fit = {
        "checkpoint": checkpoint,
        "checkpoint_sha256": sha,
        "world": worlds[0][0],
        "worlds": [list(w) for w in worlds],
        "world_key": wkey,
        "split": "val",
        "database": "split",
        "n_pairs": int(len(d)),
        "beta": fit_exponential_beta(d),
        "mean_d": float(d.mean()),
        "sigma": fit_gaussian_sigma(z),
        "mean_z": float(z.mean()),
        "seconds": time.perf_counter() - t0,
    }
    if camera is not None:  # a pose network: z and d of its (tile, heading) cells
        fit["camera"] = camera
    write_json_checked(path, fit)
    return {**fit, "source": "computed"}


def ship_fit(checkpoint: str, progress: bool = True) -> dict[str, Any]:
    """Fit (or read the cached fit of) ``checkpoint`` and record it in :data:`SHIPPED_FITS`, in
    place of an earlier fit recorded under the same checkpoint name (a retrained network)."""
    fit = {
        k: v
        for k, v in measurement_fit(checkpoint, progress, use_shipped=False).items()
        if k != "source"
    }
    # a retrained network (same name, new weights) replaces its predecessor's fit
    fits = {
        k: v
        for k, v in shipped_fits().items()
        if v.get("checkpoint") != fit.get("checkpoint") or k == fit["checkpoint_sha256"]
    }
    fits[fit["checkpoint_sha256"]] = fit
    write_json(SHIPPED_FITS, fits)
    return fit


def make_measurement(system: dict[str, Any], progress: bool = True) -> tuple[Any, dict[str, Any]]:
    """The system's measurement model and what to record about it (value used, fitted values)."""
    from wag.filter.measurement import ExponentialModel, GaussianModel, NoMeasurement

    meas = system["measurement"]
    if meas["kind"] == "none":  # dead reckoning alone (system odometry)
        return NoMeasurement(), {"kind": "none"}
    if meas["kind"] == "gaussian":  # the paper's sigma (the fitted one reported when known),
        # or the network's own fit (``"fit"``: a pose network, whose z is not the paper's)
        wants_fit = meas["sigma"] == "fit"
        fit = measurement_fit(system["checkpoint"], progress, compute=wants_fit)
        sigma = float(fit["sigma"]) if wants_fit else float(meas["sigma"])
        return GaussianModel(sigma=sigma), {"kind": "gaussian", "sigma": sigma, "fit": fit}
    fit = measurement_fit(system["checkpoint"], progress) if meas["beta"] == "fit" else None
    beta = float(fit["beta"]) if fit is not None else float(meas["beta"])
    return ExponentialModel(beta=beta), {"kind": "exponential", "beta": beta, "fit": fit}


def fine_fit_queries(
    world: Any, model: Any, camera: str | None, n_per_kind: int, progress: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(xy (Q, 2), images, heading_deg (Q,) or None)``: the validation street queries a fine
    sigma is fitted on (``n_per_kind`` positive and semi-positive, seed 0), panoramas of the
    network's size, or for a pose network (``camera``: its checkpoint's) views of that camera at
    the network's ground size and uniform headings
    (:func:`wag.nn.evaluate_pose.sample_pose_queries`)."""
    if camera is None:
        from wag.nn.evaluate import sample_queries

        hw = tuple(int(v) for v in model.config.pano_hw)
        q = sample_queries(world, "val", n_per_kind, 0, hw, progress=progress)
        return q.xy, q.panos, None
    from wag.nn.evaluate_pose import sample_pose_queries

    cam = fit_camera(camera, size=tuple(int(v) for v in model.config.ground_hw))
    pq = sample_pose_queries(world, "val", n_per_kind, 0, cam, progress=progress)
    return pq.xy, pq.images, pq.heading_deg


def fine_fit(
    checkpoint: str, half_m: float, step_m: float, progress: bool = True, compute: bool = True
) -> dict[str, Any] | None:
    """The fine sigma of ``checkpoint`` with this lattice, fitted on its validation worlds
    (:func:`wag.experiments.inputs.fit_worlds`), cached: ``{"sigma", "n", "median_best_m",
    "worlds", "source", ...}``; ``compute=False`` returns ``None`` instead of fitting. A pose
    network is fitted with its checkpoint's camera (:func:`network_camera`, recorded as
    ``camera``) on its own measurement, ``z`` at the true position and heading
    (:class:`wag.filter.fine.PoseFineMeasurement`), and the fit adds the median heading error of
    the best cell (``median_best_heading_err_deg``)."""
    from wag.filter.measurement import fit_gaussian_sigma
    from wag.system.fine import FIT_OFFSET_M, FIT_QUERIES_PER_KIND, fit_z

    sha = checkpoint_sha256(checkpoint)
    worlds = fit_worlds(checkpoint)
    keys = "|".join(world_key(world_for(p, k)) for p, k in worlds)
    wkey = hashlib.sha256(keys.encode()).hexdigest()[:16]
    name = f"{sha[:16]}-{wkey}-h{half_m:g}-s{step_m:g}-n{FIT_QUERIES_PER_KIND}.json"
    path = cache_root() / "fine" / name
    cached = read_checked(path, json.loads, "fine fit cache")
    if isinstance(cached, dict):
        return {**cached, "source": "cache"}
    if not compute:
        return None
    model, meta = checkpoint_for(checkpoint)
    camera = network_camera(model, meta)
    t0 = time.perf_counter()
    parts = []
    share = [FIT_QUERIES_PER_KIND // len(worlds)] * len(worlds)
    share[0] += FIT_QUERIES_PER_KIND - sum(share)
    for w, ((preset, seed), n) in enumerate(zip(worlds, share, strict=True)):
        world = world_for(preset, seed)
        xy, images, heading = fine_fit_queries(world, model, camera, n, progress)
        rng = np.random.default_rng([w, 7])
        parts.append(fit_z(world, model, xy, images, half_m, step_m, rng, heading_deg=heading))
    z, b = (np.concatenate([p[k] for p in parts]) for k in ("z", "best_m"))
    fit = {
        "checkpoint": checkpoint,
        "checkpoint_sha256": sha,
        "worlds": [list(w) for w in worlds],
        "world_key": wkey,
        "split": "val",
        "half_m": float(half_m),
        "step_m": float(step_m),
        "offset_m": FIT_OFFSET_M,
        "n": int(len(z)),
        "sigma": fit_gaussian_sigma(z),
        "mean_z": float(z.mean()),
        "median_best_m": float(np.median(b)),
        "best_within_15m": float(np.mean(b <= 15.0 + 1e-9)),
        "seconds": time.perf_counter() - t0,
    }
    if camera is not None:  # a pose network: z of its (crop, heading bin) cells
        err = np.concatenate([p["best_heading_err_deg"] for p in parts])
        fit.update(camera=camera, median_best_heading_err_deg=float(np.median(err)))
    write_json_checked(path, fit)
    return {**fit, "source": "computed"}


def check_fine_network(conf: dict[str, Any], model: Any) -> None:
    """The fine network ``model`` (``conf["system"]["fine"]["checkpoint"]``) must suit the
    filter, else a ``ConfigError`` naming the setting: a pose filter's fine stage needs a
    pose-aware network (its crops at ``K`` heading bins, its ground branch the camera's; a
    panorama network would be fed the camera's image as if it were a north-aligned panorama, the
    ``fov-agnostic`` mistake, or a panorama the agent does not have), and a pose network's crops
    need the particles' headings, which a planar filter has not."""
    from wag.config import bad_setting
    from wag.nn.pose import PoseNet

    name = conf["system"]["fine"]["checkpoint"]
    pose_filter = conf["system"].get("filter") == "pose"
    if pose_filter and not isinstance(model, PoseNet):
        raise bad_setting(
            "system.fine.checkpoint",
            name,
            "is a panorama network, but a pose filter's agent sees only its camera's image: "
            "name a pose-aware network for its fine stage (the role 'rewag', e.g. rewag-fov90, "
            "as rewag-fine does)",
        )
    if isinstance(model, PoseNet) and not pose_filter:
        raise bad_setting(
            "system.fine.checkpoint",
            name,
            f"is a pose-aware network, whose crops need the particles' headings, but "
            f"system.filter is {conf['system'].get('filter', 'particle')!r}: use a pose filter "
            "(system rewag-fine) or a panorama network (e.g. triplet)",
        )


def make_fine(
    conf: dict[str, Any], world: Any, queries: Any, progress: bool = True
) -> tuple[Any, np.ndarray, dict[str, Any]] | None:
    """``(FineStage, fine query embeddings (n, D), what the summary records)`` for a run whose
    ``conf["system"]["fine"]`` is set; ``None`` otherwise. ``queries(model)`` gives the route's
    query embeddings (``.embeddings`` ``(n, D)``) by the fine network: the run's own ground
    images, the panorama or a pose filter's camera views
    (:func:`wag.experiments.inputs.prepare_inputs`); the network must suit the filter
    (:func:`check_fine_network`)."""
    from wag.filter.fine import FineGate
    from wag.filter.tracker import FineStage
    from wag.system.fine import CropLattice

    fine = conf["system"].get("fine")
    if not fine:
        return None
    model, _ = checkpoint_for(fine["checkpoint"])
    check_fine_network(conf, model)
    lattice = CropLattice(world, model, float(fine["half_m"]), float(fine["step_m"]))
    fit = None
    if fine["sigma"] == "fit":
        fit = fine_fit(fine["checkpoint"], float(fine["half_m"]), float(fine["step_m"]), progress)
        sigma = float(fit["sigma"])
    else:
        sigma = float(fine["sigma"])
    q = queries(model)
    gate = FineGate(float(fine["threshold"]), float(world.grid.tile_m))
    info = {
        "checkpoint": fine["checkpoint"],
        "checkpoint_sha256": checkpoint_sha256(fine["checkpoint"]),
        "half_m": lattice.half_m,
        "step_m": lattice.step_m,
        "side": lattice.side,
        "threshold": gate.threshold,
        "sigma": sigma,
        "fit": fit,
    }
    if lattice.n_bins is not None:
        info["heading_bins"] = int(lattice.n_bins)
    return FineStage(lattice, gate, sigma), q.embeddings, info
