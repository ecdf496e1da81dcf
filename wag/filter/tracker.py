"""The one localisation step, shared by the experiments (:func:`wag.experiments.loop.localize`)
and the online API (:class:`wag.localizer.Localizer`): the similarity of a query embedding
against the tile database, then the filter's step (no file I/O, no printing).

Per step ``t``: ``s_t = E_tiles q_t`` (one GEMV over the whole database, timed), then
``filter.step(odometry, s_t, truth, extra)``: predict with the odometry since ``t - 1`` (none at
``t = 0``), weight with the measurement model, estimate, the step callbacks (metrics, Rerun),
resample. With a known truth the step also records how informative the measurement was: the
similarity of the tile the agent stands in and its 0-based rank in the whole database
(:func:`wag.retrieval.ranks_of_true`, the retrieval metrics' rule).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wag.filter.base import BayesFilter
from wag.filter.fine import FineGate, FineMeasurement, fine_measurement
from wag.filter.grid import GridFilter
from wag.filter.measurement import MeasurementModel
from wag.filter.motion import MotionModel
from wag.filter.particle_filter import ParticleFilter
from wag.filter.pose_motion import map_displacement
from wag.filter.record import StepCallback, StepRecord
from wag.filter.recovery import Recovery
from wag.geo import TileGrid
from wag.retrieval import ranks_of_true


def _tempered(filt: BayesFilter, conf: dict[str, Any]) -> BayesFilter:
    """``filt`` with the system's ``temper_m`` (:attr:`wag.filter.base.BayesFilter.temper_m`)."""
    temper = conf["system"].get("temper_m")
    filt.temper_m = None if temper is None else float(temper)
    return filt


def make_filter(
    grid: TileGrid,
    measurement: MeasurementModel,
    conf: dict[str, Any],
    rng: np.random.Generator,
    callbacks: Sequence[StepCallback] = (),
    n_bins: int | None = None,
) -> BayesFilter:
    """The filter ``conf["system"]["filter"]`` names (``"particle"``, ``"grid"`` or ``"pose"``),
    uninitialised, on ``grid`` with ``measurement`` and the configuration's motion model
    (``conf``: a resolved run configuration, :func:`wag.system.presets.make_config`); a pose
    filter over ``n_bins`` heading bins (those of its tile database), with the camera's yaw
    noise."""
    return _tempered(_build_filter(grid, measurement, conf, rng, callbacks, n_bins), conf)


def _build_filter(
    grid: TileGrid,
    measurement: MeasurementModel,
    conf: dict[str, Any],
    rng: np.random.Generator,
    callbacks: Sequence[StepCallback],
    n_bins: int | None,
) -> BayesFilter:
    if conf["system"].get("filter") == "pose":
        if n_bins is None:
            raise ValueError("a pose filter needs n_bins, the heading bins of its tile database")
        from wag.filter.pose import PoseMotionModel, PoseParticleFilter

        return PoseParticleFilter(
            grid,
            measurement,
            PoseMotionModel(
                noise_frac=float(conf["odometry_noise_frac"]),
                yaw_noise_deg=float(conf["camera"]["yaw_noise_deg"]),
            ),
            n_particles=int(conf["n_particles"]),
            n_bins=int(n_bins),
            heading_interp=conf["system"].get("heading_interp", "nearest"),
            resampler=conf["filter"]["resampler"],
            ess_threshold=conf["filter"]["ess_threshold"],
            rng=rng,
            callbacks=list(callbacks),
            copy_records=True,
            recovery=Recovery.from_config(conf["system"].get("recovery")),
        )
    motion = MotionModel(noise_frac=float(conf["odometry_noise_frac"]))
    if conf["system"].get("filter", "particle") == "grid":
        # views, no copies: nothing overwrites them before the next step (no resampling)
        return GridFilter(
            grid,
            measurement,
            motion,
            cell_m=conf["filter"].get("cell_m"),
            callbacks=list(callbacks),
            copy_records=False,
            floor=float(conf["system"].get("floor") or 0.0),
        )
    return ParticleFilter(
        grid,
        measurement=measurement,
        motion=motion,
        n_particles=int(conf["n_particles"]),
        resampler=conf["filter"]["resampler"],
        ess_threshold=conf["filter"]["ess_threshold"],
        rng=rng,
        callbacks=list(callbacks),
        # copies (about 0.2 ms a step): the record then keeps the weighted cloud of its step,
        # which resampling would otherwise overwrite (the Localizer's estimates read it)
        copy_records=True,
        # an approximate max(s) scores only the particles' tiles (wag.tiles.maxsearch)
        likelihood="particles" if conf["system"].get("max_search") else "auto",
        recovery=Recovery.from_config(conf["system"].get("recovery")),
    )


@dataclass
class StepOutcome:
    """What one :meth:`Tracker.step` produced.

    Attributes:
        record: the filter's record (after every callback has seen it).
        similarity: ``(n_tiles,)`` float32 similarity of the query against every tile (valid
            until the next step for the float32 database: do not write into it).
        similarity_s: seconds of the similarity.
        step_s: seconds of the whole filter step, callbacks included.
        true_similarity: the similarity of the true tile (NaN without truth or off the grid).
        true_rank: its 0-based rank among all tiles (-1 without truth or off the grid).
        fine_on: the fine stage measured this step (:class:`FineStage`).
        fine_s: seconds of the fine stage (crops rendered and embedded, similarities); 0 when
            off.
        gate_mass: the mass the gate read (the previous step's cloud within one tile of its
            estimate; NaN without a fine stage or at the first step).
        max_gap: ``max(s)`` minus the maximum the filter used (0 when exact; with a
            :class:`wag.tiles.maxsearch.MaxIndex`, how far the approximate maximum fell short).
    """

    record: StepRecord
    similarity: np.ndarray
    similarity_s: float
    step_s: float
    true_similarity: float = float("nan")
    true_rank: int = -1
    fine_on: bool = False
    fine_s: float = 0.0
    gate_mass: float = float("nan")
    max_gap: float = 0.0

    @property
    def callbacks_s(self) -> float:
        """Seconds spent in the callbacks and the record copies (the step minus the filter)."""
        return max(0.0, self.step_s - float(self.record.timing_s.get("filter", 0.0)))


class FineStage:
    """The coarse-to-fine stage (:mod:`wag.filter.fine`): a gate, a crop source and a sigma.

    Args:
        crops: ``centre_xy (2,) -> (origin_xy (2,), step_m, embeddings (rows, cols, D))``: the
            aerial crops of a square lattice around ``centre_xy`` (node ``(0, 0)`` at
            ``origin_xy``, the north-west), embedded with the fine network's aerial branch
            (:class:`wag.system.fine.CropLattice`).
        gate: when the stage is on (:class:`wag.filter.fine.FineGate`).
        sigma: the fine Gaussian's sigma.
    """

    def __init__(self, crops: Any, gate: FineGate, sigma: float) -> None:
        self.crops, self.gate, self.sigma = crops, gate, float(sigma)

    def measure(self, query: np.ndarray, centre_xy: np.ndarray) -> FineMeasurement:
        """The fine measurement of the fine network's ``(D,)`` query embedding on the lattice
        around ``centre_xy``: a :class:`~wag.filter.fine.FineMeasurement`, or a
        :class:`~wag.filter.fine.PoseFineMeasurement` when the crops come at ``K`` heading bins
        (embeddings ``(rows, cols, K, D)``, a pose network's)."""
        origin, step_m, emb = self.crops(np.asarray(centre_xy, dtype=np.float64))
        sims = np.asarray(emb, dtype=np.float32) @ np.asarray(query, dtype=np.float32)
        return fine_measurement(origin, float(step_m), sims, self.sigma)


class Tracker:
    """A filter fed by a tile database, one query embedding per step (see the module doc).

    The tracker uses the filter only through :class:`wag.filter.base.BayesFilter`: its ``grid``,
    ``start``, ``step`` and ``close``.

    Args:
        filt: an initialised filter (:class:`ParticleFilter` or :class:`GridFilter`).
        tiles: a :class:`wag.tiles.similarity.TileEmbeddings` over the filter's grid (anything with
            ``similarity(q: (D,)) -> (n_tiles,) float32``).
        fine: the coarse-to-fine stage, or ``None`` (the coarse measurement alone). When set, a
            step given a ``fine_query`` and odometry measures on the crop lattice centred on the
            previous estimate moved by the odometry, if the gate is on: the previous step's
            weighted cloud holds ``gate.threshold`` of its mass within ``gate.radius_m`` of its
            estimate (no truth used).
        max_index: ``max(s)`` from this index instead of the full pass
            (:class:`wag.tiles.maxsearch.MaxIndex`, over ``tiles``); the particle filter then scores
            only its particles' tiles (:class:`wag.tiles.maxsearch.OccupiedSimilarity`). The full
            similarity is still computed for the metrics (``true_rank``, ``max_gap``).
    """

    def __init__(
        self, filt: BayesFilter, tiles: Any, fine: FineStage | None = None, max_index: Any = None
    ) -> None:
        self.filter = filt
        self.tiles = tiles
        self.grid = filt.grid
        self.fine = fine
        self.max_index = max_index
        # the previous step's (estimate, gate mass, estimated heading or None)
        self._prev: tuple[np.ndarray, float, float | None] | None = None

    def start(self, meta: dict[str, Any] | None = None) -> None:
        """The callbacks' ``start(meta)`` (once; the first step does it without ``meta``)."""
        self.filter.start(meta)

    def close(self, error: BaseException | None = None) -> None:
        """The callbacks' ``close(error)`` (once)."""
        self.filter.close(error)

    def step(
        self,
        query: np.ndarray,
        odometry_xy: np.ndarray | None,
        truth_xy: np.ndarray | None = None,
        extra: dict[str, Any] | None = None,
        fine_query: np.ndarray | None = None,
        truth_heading_deg: float | None = None,
        motion_sigma_m: float | None = None,
    ) -> StepOutcome:
        """One step.

        Args:
            query: ``(D,)`` float32 L2-normalised query (panorama) embedding.
            odometry_xy: ``(2,)`` east/north displacement since the previous step, metres, or
                ``None`` (no motion: the first step).
            truth_xy: ``(2,)`` true position in metres, or ``None``.
            extra: carried into ``record.extra`` (e.g. the panorama, for the Rerun logger).
            fine_query: the same image embedded by the fine stage's network (``(D,)``), for
                the fine measurement; ignored without a fine stage. The measurement goes to
                ``record.extra["fine"]`` (a :class:`~wag.filter.fine.FineMeasurement`; a pose
                filter's a :class:`~wag.filter.fine.PoseFineMeasurement`).
            truth_heading_deg: the true heading (degrees) of a pose filter's step, whose
                database rows are (tile, heading bin) cells, ``tile * K + k``.
            motion_sigma_m: this step's per-axis position noise, metres, instead of the motion
                model's (:meth:`wag.filter.base.BayesFilter.step`).
        """
        t0 = time.perf_counter()
        s = self.tiles.similarity(query)
        t1 = time.perf_counter()
        if getattr(self.filter, "n_bins", None) is not None:  # a pose filter: (n_tiles, K)
            truth = _pose_truth(truth_xy, truth_heading_deg)
            return self._pose_step(
                s, t1 - t0, odometry_xy, truth, extra, fine_query, motion_sigma_m
            )
        true_sim, true_rank = float("nan"), -1
        if truth_xy is not None:
            k = int(self.grid.index_of_xy(np.asarray(truth_xy, dtype=np.float64)[None])[0])
            if k >= 0:
                true_sim = float(s[k])
                true_rank = int(ranks_of_true(s[None, :], np.array([k]))[0])
        fine, fine_s, mass = self._fine_step(fine_query, odometry_xy)
        if fine is not None:
            extra = {**(extra or {}), "fine": fine}
        measured, gap = s, 0.0
        if self.max_index is not None:
            from wag.tiles.maxsearch import OccupiedSimilarity

            s_max, tile = self.max_index.max(query)
            measured = OccupiedSimilarity(self.tiles, query, s_max, full=s)
            best = int(np.argmax(s))  # the index found it, or fell short (not a rounding)
            gap = 0.0 if tile == best else max(0.0, float(s[best]) - s_max)
        t2 = time.perf_counter()
        rec = self.filter.step(
            odometry_xy, measured, truth_xy, extra, fine=fine, motion_sigma_m=motion_sigma_m
        )
        t3 = time.perf_counter()
        self._remember(rec)
        return StepOutcome(
            rec, s, t1 - t0, t3 - t2, true_sim, true_rank, fine is not None, fine_s, mass, gap
        )

    def _fine_step(
        self, fine_query: np.ndarray | None, odometry: np.ndarray | None
    ) -> tuple[FineMeasurement | None, float, float]:
        """``(the step's fine measurement or None, its seconds, the gate's mass)``: measured on
        the lattice centred on the previous estimate moved by the odometry (a pose filter's
        body-frame row turned by the previous estimated heading) when the gate is on."""
        if self.fine is None or self._prev is None:
            return None, 0.0, float("nan")
        est, mass, heading = self._prev
        if fine_query is None or odometry is None or not self.fine.gate.is_on(mass):
            return None, 0.0, mass
        tf = time.perf_counter()
        odo = np.asarray(odometry, dtype=np.float64).reshape(-1)
        moved = odo if heading is None else map_displacement(odo, heading)
        fine = self.fine.measure(fine_query, est + moved.reshape(2))
        return fine, time.perf_counter() - tf, mass

    def _remember(self, rec: StepRecord) -> None:
        """What the next step's gate reads of this step's weighted cloud (with a fine stage)."""
        if self.fine is None:
            return
        w = rec.weights if rec.weights is not None else np.exp(rec.log_weights)
        est = np.asarray(rec.estimate_xy, dtype=np.float64)
        heading = getattr(rec, "estimate_heading_deg", None)
        mass = self.fine.gate.mass(rec.particles_xy, w, est)
        self._prev = (est, mass, None if heading is None else float(heading))

    def _pose_step(
        self,
        s: np.ndarray,
        similarity_s: float,
        odometry: np.ndarray | None,
        truth: np.ndarray | None,
        extra: dict[str, Any] | None,
        fine_query: np.ndarray | None = None,
        motion_sigma_m: float | None = None,
    ) -> StepOutcome:
        """The pose filter's step on the ``(n_tiles * K,)`` similarity ``s`` and the ``(3,)``
        truth (or None), with the fine stage's pose measurement when the gate is on (no
        approximate maximum)."""
        fine, fine_s, mass = self._fine_step(fine_query, odometry)
        if fine is not None:
            extra = {**(extra or {}), "fine": fine}
        t2 = time.perf_counter()
        rec = self.filter.step(
            odometry, s.reshape(self.grid.n_tiles, -1), truth, extra, fine, motion_sigma_m
        )
        step_s = time.perf_counter() - t2
        self._remember(rec)
        true_sim, true_rank = self._true_cell(s, truth)
        return StepOutcome(
            rec, s, similarity_s, step_s, true_sim, true_rank, fine is not None, fine_s, mass
        )

    def _true_cell(self, s: np.ndarray, truth: np.ndarray | None) -> tuple[float, int]:
        """The similarity of the true (tile, heading bin) and its rank among all cells."""
        if truth is None or not np.isfinite(truth[2]):
            return float("nan"), -1
        tile = int(self.grid.index_of_xy(truth[None, :2])[0])
        if tile < 0:
            return float("nan"), -1
        bins = int(self.filter.n_bins)
        k = tile * bins + int(np.floor(truth[2] * bins / 360.0 + 0.5)) % bins
        return float(s[k]), int(ranks_of_true(s[None, :], np.array([k]))[0])


def _pose_truth(truth_xy: np.ndarray | None, heading_deg: float | None) -> np.ndarray | None:
    """A pose step's ``(3,)`` truth ``(x_m, y_m, heading_deg)`` (NaN heading when unknown), or
    ``None`` without a position."""
    if truth_xy is None:
        return None
    heading = np.nan if heading_deg is None else float(heading_deg)
    return np.r_[np.asarray(truth_xy, dtype=np.float64).reshape(2), heading]


def init_filter(filt: BayesFilter, init: dict[str, Any]) -> None:
    """Initialise ``filt`` from ``init``: ``{"kind": "gaussian", "mean_xy": (2,), "sigma_m": s}``
    (metres), ``{"kind": "exact", "xy": (2,)}`` or ``{"kind": "uniform"}`` (the whole grid)."""
    if getattr(filt, "n_bins", None) is not None:
        _init_pose(filt, init)
        return
    kind = init["kind"]
    if kind == "gaussian":
        filt.init_gaussian(np.asarray(init["mean_xy"], dtype=np.float64), float(init["sigma_m"]))
    elif kind == "uniform":
        filt.init_uniform()
    elif kind == "exact":
        filt.init_at(np.asarray(init["xy"], dtype=np.float64))
    else:
        raise ValueError(f"init kind must be 'gaussian', 'exact' or 'uniform'; got {kind!r}")


def _init_pose(filt: Any, init: dict[str, Any]) -> None:
    """A pose filter's :func:`init_filter`: the positions as for the planar filter, the headings
    from ``init["heading"]``: ``{"kind": "uniform"}`` (the default: unknown) or ``{"kind":
    "compass", "mean_deg": reading, "sigma_deg": s}``."""
    heading = init.get("heading") or {"kind": "uniform"}
    if heading["kind"] == "uniform":
        hk: dict[str, Any] = {}
    elif heading["kind"] == "compass":
        hk = {"heading_deg": float(heading["mean_deg"]), "heading_sigma_deg": heading["sigma_deg"]}
    else:
        raise ValueError(f"init heading kind must be 'uniform' or 'compass'; got {heading!r}")
    kind = init["kind"]
    if kind == "gaussian":
        filt.init_gaussian(
            np.asarray(init["mean_xy"], dtype=np.float64), float(init["sigma_m"]), **hk
        )
    elif kind == "uniform":
        filt.init_uniform(**hk)
    elif kind == "exact":
        filt.init_at(np.asarray(init["xy"], dtype=np.float64), **hk)
    else:
        raise ValueError(f"init kind must be 'gaussian', 'exact' or 'uniform'; got {kind!r}")
