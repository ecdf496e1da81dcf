"""The online localiser: :class:`Localizer`, one :meth:`~Localizer.step` per panorama.

A step takes one panorama and the odometry since the previous step (metres east and north in
the tile database's frame), makes the panorama the network's input (:mod:`wag.localizer.
panorama`: checked, rolled north-up by ``heading_deg``, resized), embeds it with the ground
branch, and runs the shared step (:class:`wag.filter.tracker.Tracker`: the similarity against
every tile, then the filter), the very step of the experiments. It returns an
:class:`~wag.localizer.estimate.Estimate`. The first step's odometry is ignored: there is no
step before it (the experiments' step 0 has none either).

Settings come from an experiment preset (:func:`wag.system.presets.make_config`, default
``chicago-c1``: the paper's Chicago filter, 100,000 particles, 2 % odometry noise) and the
system (``wag``, ``baseline``, ``no-trinomial``, ``wag-grid``, ``baseline-grid``: network,
measurement model and filter), with overrides (``{"n_particles": 20000}``). The filter's draws
come from ``filter_rng(run_name, system, seed)``, the experiments' stream, so a localiser named
after an experiment reproduces its run.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from wag.errors import UserError, is_integer, is_number
from wag.filter.record import StepCallback
from wag.filter.tracker import Tracker, init_filter, make_filter
from wag.localizer import camera as cam
from wag.localizer.drive import MAX_STEP_M, long_step
from wag.localizer.estimate import CONVERGED_MASS, Estimate, make_estimate
from wag.localizer.panorama import prepare_panorama
from wag.localizer.prior import Prior
from wag.nn.checkpoint import checkpoint_for
from wag.nn.embed import aerial_width, embed_panoramas
from wag.system.fits import make_measurement
from wag.system.presets import EXPERIMENTS, make_config
from wag.system.seeding import filter_rng
from wag.tiles.build import world_database
from wag.tiles.cache import map_image, tile_embeddings
from wag.tiles.database import TileDatabase, TileDatabaseError, load_tile_database
from wag.tiles.similarity import TileEmbeddings
from wag.world.camera import stretch_to
from wag.world.world import world_for


class Localizer:
    """Street-to-satellite localisation of a moving agent, one panorama at a time.

    Args:
        database: the tile database (:func:`wag.tiles.database.load_tile_database`).
        model: the Siamese network that made it (its ground branch embeds the panoramas), or
            ``None`` to step with ready embeddings only (``step(embedding=...)``).
        conf: a resolved run configuration (:func:`wag.system.presets.make_config`).
        measurement: the measurement model (:func:`wag.system.fits.make_measurement`).
        rng: the filter's generator.
        prior: what is known of the start (default: :meth:`Prior.uniform`, the whole map).
        callbacks: step callbacks (:class:`wag.filter.record.StepCallback`, e.g.
            :class:`wag.rerun_log.RerunLogger`), after the metrics collector.
        meta: what the callbacks' ``start`` receives (with the filter's own facts).
        converged_mass: the :attr:`Estimate.converged` threshold.
        max_step_m: the longest odometry step :meth:`step` accepts, metres (default
            :data:`wag.localizer.drive.MAX_STEP_M`, 1 km): a longer one is a unit mistake.
        camera: the agent's camera (:class:`wag.world.camera.Camera` or a name): ``None`` or
            ``"pano"``, the 360-degree panorama; a pinhole camera (``"fov90"``, at the pose
            network's input size) with a pose network's database and a pose system (module
            doc, :mod:`wag.localizer.camera`), or with a panorama network under
            ``fov-agnostic``.
    """

    def __init__(
        self,
        database: TileDatabase,
        model: Any,
        conf: dict[str, Any],
        measurement: Any,
        rng: np.random.Generator,
        prior: Prior | None = None,
        callbacks: Sequence[StepCallback] = (),
        meta: dict[str, Any] | None = None,
        converged_mass: float = CONVERGED_MASS,
        max_step_m: float = MAX_STEP_M,
        camera: Any = None,
    ) -> None:
        self.camera = cam.sized_camera(cam.as_camera(camera), model)
        #: K heading bins of a pose network's database, or None (one row per tile)
        self.n_bins = cam.pose_bins(database.meta.get("model_config"))
        rows = database.embeddings
        cam.check_camera(self.camera, self.n_bins, model, conf, int(rows.shape[1]))
        if self.n_bins is None and model is not None:
            _check_pano_hw(model, database)
        self.database, self.model, self.conf = database, model, conf
        self.grid, self.frame = database.grid, database.frame
        self.prior = prior if prior is not None else Prior.uniform()
        self.prior.check_on(self.grid, self.frame)  # before any particle is drawn
        if self.prior.heading_deg is not None and self.n_bins is None:
            raise UserError(
                f"prior {self.prior.spec()}: a compass heading is for a camera localiser (a pose "
                "network); a panorama localiser's panoramas carry their heading: drop +compass"
            )
        heading_conf = conf["system"].get("heading") or {}
        if heading_conf.get("prior") == "compass" and self.prior.heading_deg is None:
            raise UserError(
                f"system {conf['system'].get('name')!r} starts from a compass reading: give "
                f"the prior one (Prior.with_compass(DEG, {heading_conf.get('sigma_deg')}), or "
                f"--prior {self.prior.spec()}+compass:DEG,{heading_conf.get('sigma_deg')}), or "
                "use system rewag (heading unknown)"
            )
        if not (is_number(max_step_m) and max_step_m > 0):
            raise UserError(f"max_step_m={max_step_m!r}: must be a positive number of metres")
        self.max_step_m = float(max_step_m)
        if self.n_bins is not None:  # (n_tiles, K * D) -> rows tile * K + k
            rows = rows.reshape(rows.shape[0] * self.n_bins, -1)
        self.tiles = TileEmbeddings(rows, dtype=conf["embedding"]["storage_dtype"])
        self.filter = make_filter(self.grid, measurement, conf, rng, callbacks, self.n_bins)
        init_filter(self.filter, self.prior.init(self.frame))
        self.tracker = Tracker(self.filter, self.tiles)
        shown = {} if self.camera is None else {"camera": self.camera}
        self.meta = {"grid": self.grid, "tile_m": self.grid.tile_m, **shown, **(meta or {})}
        self.converged_mass = float(converged_mass)
        self.t = 0
        self._closed = False

    @classmethod
    def from_files(
        cls,
        tiles: str | Path,
        checkpoint: str | Path,
        system: str | None = None,
        prior: Prior | None = None,
        seed: int = 0,
        callbacks: Sequence[StepCallback] = (),
        *,
        preset: str | None = None,
        overrides: dict[str, Any] | None = None,
        run_name: str | None = None,
        meta: dict[str, Any] | None = None,
        progress: bool = False,
        converged_mass: float = CONVERGED_MASS,
        threads: int | None = None,
        max_step_m: float = MAX_STEP_M,
        camera: Any = None,
    ) -> Localizer:
        """A localiser from a database file (``wag embed WORLD CKPT --out tiles.npz``) and the
        checkpoint that made it (a shipped name or a path); a database made by another
        checkpoint is refused with :class:`~wag.tiles.database.TileDatabaseError`.

        ``preset``/``system``/``overrides`` give the settings (module doc); ``seed`` and
        ``run_name`` (default ``preset``) the filter's generator, ``filter_rng(run_name,
        system, seed)``; ``meta`` goes to the callbacks' ``start`` (a Rerun logger wants
        ``experiment``, ``system``, ``seed``: filled in here). ``threads`` sets torch's
        (process-wide) thread count: a step's tensors are small, and on a busy 2-core machine
        one thread embeds a panorama in 3 ms where two take 140 ms, spinning against each other
        (``benchmarks/bench_localize.py``).

        ``camera`` (class doc): default the checkpoint's, the panorama for a panorama network
        and the camera a pose network was trained for (``fov90`` for ``rewag-fov90``). The
        defaults then follow the camera: ``system`` ``wag`` (panorama) or ``rewag`` (a pose
        network), ``preset`` ``chicago-c1`` or ``chicago-c1-<camera>``
        (:func:`wag.localizer.camera.camera_preset`)."""
        if threads is not None:
            _set_threads(threads)
        db = load_tile_database(tiles)
        model, ck_meta = checkpoint_for(str(checkpoint))
        _check_made_by(db, tiles, checkpoint, ck_meta["sha256"])
        camera, system, preset, conf = _settings(
            checkpoint, model, ck_meta, camera, system, preset, overrides
        )
        parts = (db, model, conf, prior, callbacks, converged_mass, max_step_m)
        return cls._assemble(*parts, run_name or preset, system, seed, meta, progress, camera)

    @classmethod
    def from_checkpoint(
        cls,
        checkpoint: str | Path = "trinomial",
        world: Any = None,
        system: str | None = None,
        prior: Prior | None = None,
        seed: int = 0,
        callbacks: Sequence[StepCallback] = (),
        *,
        embeddings: np.ndarray | None = None,
        network: bool = True,
        preset: str | None = None,
        overrides: dict[str, Any] | None = None,
        run_name: str | None = None,
        meta: dict[str, Any] | None = None,
        progress: bool = False,
        converged_mass: float = CONVERGED_MASS,
        threads: int | None = None,
        max_step_m: float = MAX_STEP_M,
        camera: Any = None,
    ) -> Localizer:
        """A localiser on a world's tiles, embedded by ``checkpoint`` (a shipped name or a
        path) in memory: no tile database file to make first.

        ``world``: a :class:`wag.world.WorldLike` (``wag.world.load_world("chicago", seed=3)``),
        a spec for :func:`wag.world.world_for` (``"singapore"``, ``"real:NAME"``,
        ``"vigor:ROOT"``), or ``None``: the preset's world (``chicago`` seed 0 for
        ``chicago-c1``). Its tiles are embedded through the experiments' tile cache
        (:func:`wag.tiles.tile_embeddings`), the numbers ``wag embed --out`` writes, so this
        localiser and :meth:`from_files` on that file give the same estimates. ``embeddings``:
        ready ``(n_tiles, D)`` float32 tile embeddings of ``world`` instead (a run's); with
        ``network=False`` the network is not attached (step with ``embedding=`` only), so
        embeddings of any dimension do, a synthetic study's included. The other arguments are
        :meth:`from_files`'s (``camera`` and the defaults it sets included); a pose network's
        ``embeddings`` are ``(n_tiles, K * D)``, the tile caches' rows. The map that a Rerun
        logger shows is the world's (:func:`wag.tiles.map_image`), made only if one asks for
        it."""
        if threads is not None:
            _set_threads(threads)
        model, ck_meta = checkpoint_for(str(checkpoint))
        camera, system, preset, conf = _settings(
            checkpoint, model, ck_meta, camera, system, preset, overrides
        )
        if world is None:  # the preset's world, as its runs load it
            world = world_for(conf["world"]["preset"], int(conf["world"]["seed"]))
        elif isinstance(world, str):
            world = world_for(world)
        db = _world_database(world, str(checkpoint), model, embeddings, network, progress)
        shown = {"map_image": lambda: map_image(world), **(meta or {})}
        parts = (db, model if network else None, conf, prior, callbacks, converged_mass, max_step_m)
        return cls._assemble(*parts, run_name or preset, system, seed, shown, progress, camera)

    @classmethod
    def _assemble(
        cls,
        db: TileDatabase,
        model: Any,
        conf: dict[str, Any],
        prior: Prior | None,
        callbacks: Sequence[StepCallback],
        converged_mass: float,
        max_step_m: float,
        name: str,
        system: str,
        seed: int,
        meta: dict[str, Any] | None,
        progress: bool,
        camera: Any = None,
    ) -> Localizer:
        """The localiser of a database and a network with the settings ``conf``: the system's
        measurement model, the filter's generator ``filter_rng(name, system, seed)`` and the
        callbacks' facts (:func:`_facts`, then ``meta`` over them), seeing through
        ``camera``."""
        measurement, meas_info = make_measurement(conf["system"], progress)
        facts = _facts(db, name, system, seed, conf, meas_info)
        rng = filter_rng(name, system, int(seed))
        return cls(
            db,
            model,
            conf,
            measurement,
            rng,
            prior,
            callbacks,
            {**facts, **(meta or {})},
            converged_mass,
            max_step_m,
            camera,
        )

    # -- the parts of a step ------------------------------------------------------------------
    @property
    def pano_hw(self) -> tuple[int, int]:
        """``(H, W)`` of the network's panorama input (a camera localiser's: :attr:`input_hw`)."""
        return self.input_hw if self.n_bins is not None else self.database.pano_hw

    @property
    def input_hw(self) -> tuple[int, int]:
        """``(H, W)`` of the images the network takes: the panorama input, or the pose
        network's pinhole image (the camera's size)."""
        if self.n_bins is not None:
            return tuple(int(v) for v in self.camera.size)  # type: ignore[union-attr, return-value]
        return self.database.pano_hw

    @property
    def pose(self) -> bool:
        """Whether this localiser also estimates its heading (a pose network's database)."""
        return self.n_bins is not None

    def prepare(self, panorama: Any, heading_deg: float | None = None) -> np.ndarray:
        """The network's ``(H, W, 3)`` uint8 input: from any ``(h, w, 3)`` uint8 RGB panorama
        whose column 0 faces ``heading_deg`` (``None``: north), north-aligned and resized; a
        camera localiser's pinhole image checked (its size must be the camera's; no
        ``heading_deg``: the heading is what it estimates); under ``fov-agnostic`` the pinhole
        image stretched to the panorama input (:mod:`wag.localizer.camera`)."""
        if self.camera is None:
            return prepare_panorama(panorama, self.pano_hw, heading_deg)
        if heading_deg is not None:
            raise ValueError(
                f"heading_deg={heading_deg!r} is the azimuth of a panorama's column 0; a camera "
                "localiser estimates its heading (give a compass reading as the prior's "
                "heading: Prior.with_compass)"
            )
        image = cam.check_view(panorama, self.camera)
        return image if self.pose else stretch_to(image, self.database.pano_hw)

    def embed(self, panoramas: np.ndarray) -> np.ndarray:
        """``(B, H, W, 3)`` prepared images -> ``(B, D)`` float32 unit embeddings (the ground
        branch)."""
        if self.model is None:
            raise RuntimeError("this Localizer has no network: step with embedding=... instead")
        return embed_panoramas(self.model, panoramas)

    # -- a step -------------------------------------------------------------------------------
    def step(
        self,
        panorama: Any = None,
        odometry_xy: Any = None,
        heading_deg: float | None = None,
        *,
        odometry: Any = None,
        embedding: np.ndarray | None = None,
        truth_xy: Any = None,
        truth_heading_deg: float | None = None,
        extra: dict[str, Any] | None = None,
        odometry_sigma_m: float | None = None,
    ) -> Estimate:
        """One step (module doc).

        Args:
            panorama: ``(h, w, 3)`` uint8 RGB equirectangular panorama, any size; a camera
                localiser's ``(H, W, 3)`` pinhole image, the camera's size.
            odometry_xy: ``(2,)`` displacement east/north since the previous step, metres
                (ignored at the first step; ``None`` means no motion); a camera localiser's
                ``(3,)`` body-frame odometry (as ``odometry``).
            heading_deg: azimuth (degrees clockwise from north) that column 0 of ``panorama``
                faces; ``None``: the panorama is north-aligned (a camera localiser takes none).
            odometry: the same as ``odometry_xy`` (give one of them), the name for a camera
                localiser's ``(forward_m, left_m, dyaw_deg)``: the move since the previous
                image in the camera's frame there, metres, and the heading change, degrees
                clockwise.
            embedding: a ready ``(D,)`` float32 unit query embedding instead of ``panorama``.
            truth_xy: ``(2,)`` true position in metres, for the metrics (or ``None``).
            truth_heading_deg: a camera localiser's true heading, degrees, for the metrics.
            extra: carried into the record's ``extra`` (the prepared panorama is added as
                ``"panorama"``, which the Rerun logger shows).
            odometry_sigma_m: this step's per-axis position noise of the odometry, metres (a
                recording's own covariance, or one widened over a gap), in place of the
                configured ``odometry_noise_frac * |odometry|``; ``None``: the configured one.
        """
        if self._closed:
            raise RuntimeError("this Localizer is closed; make a new one")
        if (panorama is None) == (embedding is None):
            raise ValueError("give exactly one of panorama= and embedding=")
        if odometry is not None and odometry_xy is not None:
            raise ValueError("give one of odometry_xy= and odometry= (the same argument)")
        extra = dict(extra or {})
        q, timing_s = self._query(panorama, heading_deg, embedding, extra)
        odo = self._odometry(odometry if odometry is not None else odometry_xy)
        truth = None if truth_xy is None else np.asarray(truth_xy, dtype=np.float64).reshape(2)
        th = None if truth_heading_deg is None or not self.pose else float(truth_heading_deg)
        if self.t == 0:
            self.tracker.start(self.meta)
        sigma = None
        if odometry_sigma_m is not None and odo is not None:
            sigma = float(odometry_sigma_m)
            if not (sigma >= 0 and np.isfinite(sigma)):
                raise ValueError(
                    f"odometry_sigma_m={odometry_sigma_m!r}: give a finite number of metres "
                    ">= 0, or None for the configured odometry noise"
                )
        out = self.tracker.step(q, odo, truth, extra, None, th, sigma)
        self.t += 1
        return self._estimate(out, timing_s)

    def _query(
        self,
        panorama: Any,
        heading_deg: float | None,
        embedding: np.ndarray | None,
        extra: dict[str, Any],
    ) -> tuple[np.ndarray, dict[str, float]]:
        """The step's ``(D,)`` query (the panorama prepared and embedded, the prepared image put
        in ``extra``; or the given embedding) and the seconds of ``prepare`` and ``embed``."""
        t0 = time.perf_counter()
        if panorama is not None:
            image = self.prepare(panorama, heading_deg)
            t1 = time.perf_counter()
            q = self.embed(image[None])[0]
            extra.setdefault("panorama", image)
        else:
            t1 = t0
            q = np.asarray(embedding, dtype=np.float32)
        t2 = time.perf_counter()
        return q, {"prepare": t1 - t0, "embed": t2 - t1}

    def _odometry(self, odometry_xy: Any) -> np.ndarray | None:
        """The step's ``(2,)`` float64 odometry (a camera localiser's ``(3,)``,
        :func:`wag.localizer.camera.body_step`), checked (finite, at most :attr:`max_step_m`);
        ``None`` at the first step or without one."""
        if self.t == 0 or odometry_xy is None:
            return None
        if self.pose:
            return cam.body_step(odometry_xy, self.max_step_m)
        odo = np.asarray(odometry_xy, dtype=np.float64).reshape(-1)
        if odo.shape != (2,) or not np.all(np.isfinite(odo)):
            raise ValueError(
                f"odometry_xy must be two finite numbers (east, north metres); got {odometry_xy!r}"
            )
        if long_step(odo, self.max_step_m) is not None:
            raise ValueError(
                f"odometry_xy={odometry_xy!r}: a step of {np.hypot(*odo):.3g} m, more than "
                f"max_step_m={self.max_step_m:g}; give metres since the previous step, or "
                "raise max_step_m"
            )
        return odo

    def _estimate(self, out: Any, timing_s: dict[str, float]) -> Estimate:
        """The :class:`Estimate` of the tracker's step ``out``, with every stage's seconds
        (``timing_s`` has the query's)."""
        t3 = time.perf_counter()
        t_now = self.filter.t  # a grid filter's record is a view of its buffers until then
        valid = None if self.filter.copy_records else (lambda: self.filter.t == t_now)
        est = make_estimate(out.record, self.grid.tile_m, self.frame, self.converged_mass, valid)
        est.timing_s = {
            **timing_s,
            "similarity": out.similarity_s,
            "filter": float(out.record.timing_s.get("filter", np.nan)),
            "callbacks": out.callbacks_s,
            "estimate": time.perf_counter() - t3,
        }
        est.true_similarity, est.true_rank = out.true_similarity, out.true_rank
        return est

    def close(self, error: BaseException | None = None) -> None:
        """Close the callbacks (a Rerun logger finalises its file). Idempotent."""
        if not self._closed:
            self._closed = True
            self.tracker.close(error)

    def __enter__(self) -> Localizer:
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, tb: Any) -> None:
        self.close(exc)


def _check_pano_hw(model: Any, database: TileDatabase) -> None:
    """A :class:`TileDatabaseError` unless the panorama network takes the database's panoramas
    (a pose network's is refused with :func:`wag.localizer.camera.check_camera`'s words)."""
    hw = getattr(model.config, "pano_hw", None)
    if hw is None:
        raise UserError(
            "the network is a pose network (pinhole images, K headings per tile), but the tile "
            "database has one embedding per tile: use the database that network made"
        )
    if tuple(hw) != database.pano_hw:
        raise TileDatabaseError(
            f"the tile database was made for panoramas of {database.pano_hw}, the network "
            f"takes {tuple(hw)}: use the checkpoint that made it"
        )


def _settings(
    checkpoint: str | Path,
    model: Any,
    ck_meta: dict[str, Any],
    camera: Any,
    system: str | None,
    preset: str | None,
    overrides: dict[str, Any] | None,
) -> tuple[Any, str, str, dict[str, Any]]:
    """``(camera, system, preset, conf)`` of a localiser from a checkpoint: the camera (given,
    else the checkpoint's: :func:`wag.localizer.camera.checkpoint_camera`) at the network's
    input size, the system and preset it implies when not given (:meth:`Localizer.from_files`),
    and the resolved configuration with the checkpoint and the camera in it."""
    given = cam.as_camera(camera) if camera is not None else None
    camera = given if camera is not None else cam.checkpoint_camera(ck_meta, model)
    camera = cam.sized_camera(camera, model)
    pose = getattr(model.config, "headings", None) is not None
    system = system or ("rewag" if pose else "wag")
    preset = preset or cam.camera_preset(camera, EXPERIMENTS)
    over = dict(overrides or {})
    over["system"] = {**(over.get("system") or {}), "checkpoint": str(checkpoint)}
    if camera is not None and "camera" in EXPERIMENTS.get(preset, {}):  # a camera experiment
        over = cam.camera_overrides(camera, over)
    return camera, system, preset, make_config(preset, system, over)


def _set_threads(threads: Any) -> None:
    """torch's (process-wide) thread count, ``threads`` a whole number >= 1."""
    if not (is_integer(threads) and threads >= 1):
        raise UserError(f"threads={threads!r}: must be a whole number >= 1, or None")
    torch.set_num_threads(int(threads))


def _world_database(
    world: Any,
    checkpoint: str,
    model: Any,
    embeddings: np.ndarray | None,
    network: bool,
    progress: bool,
) -> TileDatabase:
    """The tile database of ``world`` in memory (:func:`wag.tiles.build.world_database`), the
    given ``embeddings`` checked first: one row per tile, and the network's width when it is
    attached (a pose network's ``K * D``: :func:`wag.nn.embed.aerial_width`)."""
    if embeddings is not None:
        e = np.asarray(embeddings)
        n, dim = world.grid.n_tiles, int(aerial_width(model))
        if e.ndim != 2 or e.shape[0] != n or (network and e.shape[1] != dim):
            raise UserError(
                f"embeddings of shape {e.shape}: the world has {n} tiles and the network "
                f"embeds to {dim} dimensions; give ({n}, {dim}) float32 tile embeddings made "
                "by this checkpoint, or network=False to step with ready embeddings only"
            )
    if getattr(model.config, "pano_hw", None) is None and embeddings is None:  # a pose network
        embeddings = tile_embeddings(world, {checkpoint: model}, model.config.aerial_px, progress)
        embeddings = embeddings[checkpoint]
    return world_database(world, checkpoint, model, embeddings, progress)


def _check_made_by(
    db: TileDatabase, tiles: str | Path, checkpoint: str | Path, sha256: str
) -> None:
    """A :class:`~wag.tiles.database.TileDatabaseError` unless the checkpoint of file sha256
    ``sha256`` embedded the tile database ``db`` (read from ``tiles``)."""
    if sha256 != db.checkpoint_sha256:
        made = db.meta["checkpoint"].get("name")
        raise TileDatabaseError(
            f"tile database {tiles} was embedded by checkpoint {made!r} (sha256 "
            f"{db.checkpoint_sha256[:16]}), not by {str(checkpoint)!r} (sha256 "
            f"{sha256[:16]}); pass the checkpoint that made it, or embed again "
            f"with `wag embed WORLD {checkpoint} --out {tiles}`"
        )


def _facts(
    db: TileDatabase,
    name: str,
    system: str,
    seed: int,
    conf: dict[str, Any],
    meas_info: dict[str, Any],
) -> dict[str, Any]:
    """What the callbacks' ``start`` receives of a localiser from files: the run's name, system
    and seed, its configuration, the map, the measurement model and the tile database."""
    return {
        "experiment": name,
        "system": system,
        "seed": int(seed),
        "config": conf,
        "map_image": lambda: db.map_image,
        "measurement": meas_info,
        "tile_database": {k: db.meta[k] for k in ("world", "checkpoint", "n_tiles", "dim")},
    }
