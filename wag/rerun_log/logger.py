"""The step callback that writes one ``.rrd`` per run (see :mod:`wag.rerun_log`)."""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from wag.filter.record import StepRecord
from wag.geo import TileGrid
from wag.io import atomic_path
from wag.rerun_log.layout import (
    APPLICATION_ID,
    DEFAULT_SUBSAMPLE,
    HEAT_COLORS,
    MAP_MAX_PX,
    PARTICLE_COLORS,
    POSTERIOR_COLORS,
    POSTERIOR_MAX_PX,
    RECOVERY_STYLE,
    SERIES_STYLE,
    default_blueprint,
    fine_levels,
    heat_levels,
    jpeg_bytes,
    jsonable,
    log10_scalars,
    map_jpeg,
    posterior_block,
    posterior_image,
    posterior_levels,
    recording_id,
    rrd_path,
    step_scalars,
    weight_levels,
)
from wag.rerun_log.pose import (
    HEADING_ARROWS,
    POSE_ENTITIES,
    arrow_subset,
    camera_fov_deg,
    log_pose_static,
    pose_columns,
    pose_items,
)

#: Seconds ``close`` waits for a live viewer to take the last data before giving up on it.
LIVE_FLUSH_S = 10.0


class RerunLogger:
    """A :class:`wag.filter.record.StepCallback` writing one ``.rrd`` per run.

    The filter's thread only copies what a step logs (a few hundred kB); a worker thread turns
    it into Rerun columns (map metres, colour levels, heat map, JPEG) and sends them every
    ``flush_every`` steps, in order, so logging overlaps the filter. The map image is rendered and
    encoded on the worker too. ``close`` waits for the worker and finalises the file.

    When the coarse-to-fine stage measured a step (``record.extra["fine"]``, a
    :class:`wag.filter.fine.FineMeasurement`), ``world/fine`` shows its crop lattice as a small
    heat map on the map: one square per crop, a lattice step wide, coloured from the lattice's
    least to its most similar crop (a pose lattice's crop by its best heading bin); the steps
    without it log no squares.

    A grid filter's run (``meta["filter"] == "grid"``, records carrying
    ``extra["posterior"]``) logs ``world/posterior`` instead of the particles: the posterior as
    an image over the map (blocks of cells summed to at most
    :data:`~wag.rerun_log.layout.POSTERIOR_MAX_PX` pixels a side), coloured by log mass as the
    particles are by log-weight.

    A pose filter's run (records carrying ``headings_deg``, :mod:`wag.filter.pose`) adds the
    entities of :mod:`wag.rerun_log.pose`: the particles' headings as short arrows (on a uniform
    subsample of the logged particles), the estimate's and the true heading, the camera's field
    of view on the map (the run's camera from ``meta["config"]["camera"]``) and the heading
    error and spread; its similarity, ``(n_tiles, K)``, is shown per tile at its best heading
    bin. With a pinhole camera the layout puts the camera's image beside the map.

    Args:
        path: destination ``.rrd`` (folders are created).
        subsample: particles logged per step (systematic: every ``N // subsample``-th particle
            from a random offset drawn each step); ignored with ``full_cloud``.
        full_cloud: log every particle.
        map_quality, panorama_quality: JPEG qualities (1-95); ``panorama_quality`` is used for
            both the network's input (``record.extra["panorama"]``) and the larger view for
            people (``record.extra["panorama_view"]``).
        flush_every: steps buffered before they are sent to the file (the rest is sent at close).
        background: use the worker thread (``False``: do everything in the caller's thread).
        posterior_max_px: longest side of a grid filter's posterior image, pixels.
        live_url: also stream the recording, as it is written, to the Rerun viewer (or proxy)
            at this gRPC URL (``rerun+http://HOST:PORT/proxy``), with the same entities and
            blueprint; the file is written all the same.
        heading_arrows: a pose run's particle heading arrows per step (at most; a uniform
            subsample of the logged particles).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        subsample: int = DEFAULT_SUBSAMPLE,
        full_cloud: bool = False,
        map_quality: int = 85,
        panorama_quality: int = 85,
        flush_every: int = 16,
        background: bool = True,
        posterior_max_px: int = POSTERIOR_MAX_PX,
        live_url: str | None = None,
        heading_arrows: int = HEADING_ARROWS,
    ) -> None:
        if subsample < 1:
            raise ValueError(f"subsample must be >= 1 particle; got {subsample}")
        if heading_arrows < 1:
            raise ValueError(f"heading_arrows must be >= 1 arrow; got {heading_arrows}")
        self.heading_arrows = int(heading_arrows)
        self._fov_deg: float | None = None  # a pinhole camera's field of view, degrees
        self._pose_seen = self._lost_seen = False
        self.path = Path(path)
        self.subsample = int(subsample)
        self.full_cloud = bool(full_cloud)
        self.map_quality = int(map_quality)
        self.panorama_quality = int(panorama_quality)
        self.flush_every = max(1, int(flush_every))
        self.background = bool(background)
        self.posterior_max_px = int(posterior_max_px)
        self.live_url = live_url
        self.live_error: str | None = None  # why the live viewer did not get everything
        self._rec: rr.RecordingStream | None = None
        self._atomic: Any = None
        self._grid: TileGrid | None = None
        self._cells: tuple[int, int] | None = None  # a grid filter's (rows, cols) of cells
        self._block = 1  # cells per side of a posterior pixel
        self._n_pending = 0  # steps turned into columns, not yet sent
        self._rng = np.random.default_rng(0)
        self._true_uv: list[np.ndarray] = []
        self._est_uv: list[np.ndarray] = []
        self._pending: dict[str, tuple[list[int], list[Any]]] = {}
        self._queue: queue.Queue | None = None
        self._worker: threading.Thread | None = None
        self._worker_error: BaseException | None = None
        self.steps_logged = 0  # steps handed to the logger
        self.steps_written = 0  # steps turned into columns (sent at the latest by close)

    @classmethod
    def for_run(
        cls, runs_dir: str | Path, experiment: str, system: str, seed: int, **kwargs: Any
    ) -> RerunLogger:
        """The logger of one run, writing :func:`rrd_path`
        ``(runs_dir, experiment, system, seed)``."""
        return cls(rrd_path(runs_dir, experiment, system, seed), **kwargs)

    def _uv(self, xy: np.ndarray) -> np.ndarray:
        """``(..., 2)`` east/north metres -> ``(..., 2)`` float32 map metres (see module doc)."""
        x_min, _, _, y_max = self._grid.bounds
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([xy[..., 0] - x_min, y_max - xy[..., 1]], axis=-1).astype(np.float32)

    # -- StepCallback -------------------------------------------------------------------------
    def start(self, meta: dict[str, Any]) -> None:
        """Open the recording and log the static entities.

        ``meta`` keys: ``experiment``, ``system``, ``seed``, ``grid`` (:class:`TileGrid` or its
        dict), ``config`` (nested dict), optional ``map_image`` (``(H, W, 3)`` uint8 north-up
        image of the grid extent, or a callable returning it).
        """
        missing = [k for k in ("experiment", "system", "seed", "grid") if k not in meta]
        if missing:
            raise KeyError(f"RerunLogger.start: meta lacks {missing}; the filter must pass them")
        if self._rec is not None:
            raise RuntimeError(
                f"RerunLogger.start called twice; close() the run writing {self.path} first"
            )
        grid = meta["grid"]
        self._grid = grid if isinstance(grid, TileGrid) else TileGrid.from_dict(grid)
        cells = meta.get("cells") if meta.get("filter") == "grid" else None
        self._cells = None if cells is None else (int(cells["rows"]), int(cells["cols"]))
        self._block = (
            1 if self._cells is None else posterior_block(self._cells, self.posterior_max_px)
        )
        self._n_pending = 0
        self._true_uv, self._est_uv, self._pending = [], [], {}
        self._fine_seen = self._pose_seen = self._lost_seen = False
        self._fov_deg = camera_fov_deg(meta)
        self._worker_error, self.steps_logged, self.steps_written = None, 0, 0
        seed = int(meta["seed"])
        self._rng = np.random.default_rng([seed, 0x52524421])  # subsample offsets, per run
        rid = recording_id(str(meta["experiment"]), str(meta["system"]), seed)
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=rid, send_properties=False)
        if not rec.is_enabled():
            raise RuntimeError(
                "rerun logging is disabled by the RERUN environment variable; "
                "unset RERUN or run with --no-rerun"
            )
        rec.set_log_time_enabled(False)
        rec.set_log_tick_enabled(False)
        self._atomic = atomic_path(self.path)
        tmp = self._atomic.__enter__()
        self._rec = rec
        blueprint = default_blueprint(
            self._grid, camera=self._fov_deg is not None or bool(meta.get("pose"))
        )
        if self.live_url is None:
            rec.save(tmp, default_blueprint=blueprint)
        else:  # the file and a viewer receive the same stream
            sinks = (rr.FileSink(tmp), rr.GrpcSink(self.live_url))
            rec.set_sinks(*sinks, default_blueprint=blueprint)
        rec.send_recording_name(f"{meta['experiment']} / {meta['system']} / seed {seed}")
        self._log_static(meta)
        if self.background:
            self._queue = queue.Queue(maxsize=2 * self.flush_every)
            self._worker = threading.Thread(target=self._work, name=f"rerun-log {rid}", daemon=True)
            self._worker.start()
        self._submit(self._log_map, meta.get("map_image"))

    def _log_static(self, meta: dict[str, Any]) -> None:
        """What does not change over the run: the tile grid, the styles of the entities the steps
        fill (particles or posterior, markers and paths, heat maps, images, series) and the
        configuration as a Markdown document."""
        rec, grid = self._rec, self._grid
        xs = np.arange(grid.cols + 1) * grid.tile_m
        ys = np.arange(grid.rows + 1) * grid.tile_m
        lines = [[[x, 0.0], [x, grid.height_m]] for x in xs] + [
            [[0.0, y], [grid.width_m, y]] for y in ys
        ]
        ui = rr.components.Radius.ui_points
        rec.log(
            "world/grid",
            rr.LineStrips2D(lines, colors=[(255, 255, 255, 40)], radii=ui(0.5), draw_order=-5.0),
            static=True,
        )
        # styles are static; the steps send only what changes (positions, ids, pixels), which
        # keeps both the per-step cost and the file small
        if self._cells is not None:
            self._log_posterior_static()
        else:
            rec.log(
                "world/particles",
                rr.AnnotationContext([(i, "", tuple(c)) for i, c in enumerate(PARTICLE_COLORS)]),
                static=True,
            )
            rec.log(
                "world/particles",
                rr.Points2D.from_fields(radii=ui(1.5), draw_order=10.0),
                static=True,
            )
        self._log_markers_static()
        self._log_images_static()
        for name, (label, color) in SERIES_STYLE.items():
            rec.log(f"metrics/{name}", rr.SeriesLines(names=label, colors=[color]), static=True)
        config = json.dumps(meta.get("config", {}), indent=2, sort_keys=True, default=jsonable)
        text = (
            f"# {meta['experiment']} / {meta['system']} / seed {int(meta['seed'])}\n\n"
            f"grid: {grid.rows} x {grid.cols} tiles of {grid.tile_m:g} m, "
            f"origin {grid.origin_xy}\n\n"
            f"```json\n{config}\n```\n"
        )
        rec.log("config", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)

    def _log_markers_static(self) -> None:
        """Styles of the estimate and truth markers and of their paths."""
        ui = rr.components.Radius.ui_points
        for name, color, order in (
            ("estimate", (255, 60, 60), 30.0),
            ("truth", (40, 230, 90), 31.0),
        ):
            self._rec.log(
                f"world/{name}",
                rr.Points2D.from_fields(
                    colors=[color], radii=ui(6.0), labels=[name], draw_order=order
                ),
                static=True,
            )
            self._rec.log(
                f"world/{'true' if name == 'truth' else name}_path",
                rr.LineStrips2D.from_fields(colors=[color], radii=ui(1.5), draw_order=order - 10.0),
                static=True,
            )

    def _log_images_static(self) -> None:
        """Colours, placement and formats of the heat maps (``world/similarity``,
        ``world/fine``) and the media type of the panoramas."""
        rec, grid = self._rec, self._grid
        for entity in ("world/similarity", "world/fine"):
            rec.log(
                entity,
                rr.AnnotationContext([(i, "", tuple(c)) for i, c in enumerate(HEAT_COLORS)]),
                static=True,
            )
        rec.log("world/fine", rr.Boxes2D.from_fields(draw_order=20.0), static=True)
        rec.log(
            "world/similarity", rr.Transform3D(scale=[grid.tile_m, grid.tile_m, 1.0]), static=True
        )
        fmt = rr.encodings.ImageFormat(width=grid.cols, height=grid.rows, channel_datatype="U8")
        rec.log(
            "world/similarity",
            rr.SegmentationImage.from_fields(format=fmt, opacity=0.8, draw_order=-10.0),
            static=True,
        )
        for entity in ("ground/panorama", "ground/panorama_view"):
            rec.log(entity, rr.EncodedImage.from_fields(media_type="image/jpeg"), static=True)

    def _log_posterior_static(self) -> None:
        """Colours, placement (one pixel = ``block`` cells) and format of ``world/posterior``."""
        rec, grid, (rows, cols) = self._rec, self._grid, self._cells
        px_m = grid.height_m / rows * self._block
        h, w = -(-rows // self._block), -(-cols // self._block)
        rec.log(
            "world/posterior",
            rr.AnnotationContext([(i, "", tuple(c)) for i, c in enumerate(POSTERIOR_COLORS)]),
            static=True,
        )
        rec.log("world/posterior", rr.Transform3D(scale=[px_m, px_m, 1.0]), static=True)
        fmt = rr.encodings.ImageFormat(width=w, height=h, channel_datatype="U8")
        rec.log(
            "world/posterior",
            rr.SegmentationImage.from_fields(format=fmt, opacity=1.0, draw_order=5.0),
            static=True,
        )

    def _log_map(self, image: np.ndarray | Callable[[], np.ndarray] | None) -> None:
        image = image() if callable(image) else image
        if image is None:
            return
        grid = self._grid
        data, (w_px, h_px) = map_jpeg(image, self.map_quality, MAP_MAX_PX)
        self._rec.log(
            "world/map",
            rr.Transform3D(scale=[grid.width_m / w_px, grid.height_m / h_px, 1.0]),
            static=True,
        )
        self._rec.log(
            "world/map",
            rr.EncodedImage(contents=data, media_type="image/jpeg", draw_order=-20.0),
            static=True,
        )

    def step(self, record: StepRecord) -> None:
        """Record one filter step at ``step = record.step`` (copies what it logs: the record may
        be a view of the filter's buffers)."""
        if self._rec is None:
            raise RuntimeError("RerunLogger.step called before start(meta)")
        if self._worker_error is not None:
            raise RuntimeError(
                f"the Rerun logging thread failed: {self._worker_error!r}"
            ) from self._worker_error
        cloud, sub = self._cloud(record)
        sim = None if record.similarity is None else np.asarray(record.similarity)
        if sim is not None and sim.ndim == 2:  # a pose filter's (n_tiles, K): the best bin
            sim = np.fmax.reduce(sim, axis=1)
        pano, view = record.extra.get("panorama"), record.extra.get("panorama_view")
        fine = record.extra.get("fine")
        if fine is not None:  # (centres, similarities, step): small, copied
            fine = (fine.centres_xy(), np.array(fine.node_similarities()), float(fine.step_m))
        self._submit(
            self._record,
            int(record.step),
            cloud,
            np.array(record.estimate_xy, dtype=np.float64),
            None if record.truth_xy is None else np.array(record.truth_xy, dtype=np.float64),
            None if sim is None else np.array(sim, dtype=np.float32),
            None if pano is None else np.array(pano),
            None if view is None else np.array(view),
            step_scalars(record),
            fine,
            self._pose(record, sub),
        )
        self.steps_logged += 1

    def _cloud(self, record: StepRecord) -> tuple[tuple[Any, ...], slice | None]:
        """What a step logs of its particles: ``("posterior", image)`` for a grid filter, else
        ``("particles", xy, log_weights)`` (copies) of the subsample; and the subsample's slice
        of the particles (``None`` for the posterior)."""
        posterior = record.extra.get("posterior") if self._cells is not None else None
        if posterior is not None:
            return ("posterior", posterior_image(posterior, self._block)), None
        n = len(record.particles_xy)
        if self.full_cloud or n <= self.subsample:
            sub = slice(None)
        else:  # systematic subsample: every (n // m)-th particle from a random offset
            stride = n // self.subsample
            off = int(self._rng.integers(n - stride * (self.subsample - 1)))
            sub = slice(off, off + stride * self.subsample, stride)
        xy, lw = record.particles_xy[sub], record.log_weights[sub]
        return ("particles", np.array(xy, dtype=np.float32), np.array(lw, dtype=np.float64)), sub

    def _pose(self, record: StepRecord, sub: slice | None) -> tuple[Any, ...] | None:
        """A pose record's headings (copied): the arrows' ``(indices into the subsample,
        headings)``, the estimate's heading and the true heading (or ``None``); ``None`` for a
        record without headings."""
        if record.headings_deg is None or record.estimate_heading_deg is None or sub is None:
            return None
        headings = record.headings_deg[sub]
        idx = arrow_subset(len(headings), self.heading_arrows)
        truth = record.truth_heading_deg
        return (
            idx,
            np.array(headings[idx], dtype=np.float32),
            float(record.estimate_heading_deg),
            None if truth is None or not np.isfinite(truth) else float(truth),
        )

    def _record(
        self,
        k: int,
        cloud: tuple[Any, ...],
        est: np.ndarray,
        truth: np.ndarray | None,
        sim: np.ndarray | None,
        pano: np.ndarray | None,
        view: np.ndarray | None,
        scalars: dict[str, float],
        fine: tuple[np.ndarray, np.ndarray, float] | None = None,
        pose: tuple[Any, ...] | None = None,
    ) -> None:
        # everything is computed before anything is kept, so a step is recorded whole or not at all
        if cloud[0] == "posterior":
            items: list[tuple[str, Any]] = [
                ("world/posterior", posterior_levels(cloud[1]).tobytes())
            ]
        else:
            items = [("world/particles", (self._uv(cloud[1]), weight_levels(cloud[2])))]
        est_uv, truth_uv = self._uv(est), None if truth is None else self._uv(truth)
        if sim is not None:
            items.append(("world/similarity", heat_levels(sim, self._grid).tobytes()))
        if fine is not None or self._fine_seen:  # no squares at the steps without the stage
            self._fine_seen = True
            if fine is None:
                items.append(
                    ("world/fine", (np.zeros((0, 2), np.float32), np.zeros(0, np.uint8), 0.0))
                )
            else:
                items.append(("world/fine", (self._uv(fine[0]), fine_levels(fine[1]), fine[2])))
        if pose is not None:
            items += self._pose_items(cloud, est_uv, truth_uv, pose)
        for entity, image in (("ground/panorama", pano), ("ground/panorama_view", view)):
            if image is not None:
                items.append((entity, jpeg_bytes(image, self.panorama_quality)[0]))
        if "lost" in scalars and not self._lost_seen:  # a filter with recovery: its series' style
            for name, (label, color) in RECOVERY_STYLE.items():
                self._rec.log(
                    f"metrics/{name}", rr.SeriesLines(names=label, colors=[color]), static=True
                )
            self._lost_seen = True
        scalars = scalars | log10_scalars(scalars)
        items += [(f"metrics/{name}", value) for name, value in scalars.items()]
        self._est_uv.append(est_uv)
        items += [("world/estimate", est_uv), ("world/estimate_path", len(self._est_uv))]
        if truth_uv is not None:
            self._true_uv.append(truth_uv)
            items += [("world/truth", truth_uv), ("world/true_path", len(self._true_uv))]
        for entity, item in items:
            self._add(entity, k, item)
        self.steps_written += 1
        self._n_pending += 1
        if self._n_pending >= self.flush_every:
            self._flush()

    def _pose_items(
        self,
        cloud: tuple[Any, ...],
        est_uv: np.ndarray,
        truth_uv: np.ndarray | None,
        pose: tuple[Any, ...],
    ) -> list[tuple[str, Any]]:
        """The pose entities of one step (:func:`wag.rerun_log.pose.pose_items`); their styles
        are logged at the first such step."""
        if not self._pose_seen:
            log_pose_static(self._rec, frustum=self._fov_deg is not None)
            self._pose_seen = True
        idx, headings, est_heading, true_heading = pose
        arrows = (self._uv(cloud[1][idx]), headings, weight_levels(cloud[2])[idx])
        truth = None if truth_uv is None or true_heading is None else (truth_uv, true_heading)
        return pose_items(self._grid.tile_m, self._fov_deg, arrows, (est_uv, est_heading), truth)

    def _add(self, entity: str, step: int, item: Any) -> None:
        steps, items = self._pending.setdefault(entity, ([], []))
        steps.append(step)
        items.append(item)

    def _flush(self) -> None:
        """Send the pending steps, one ``send_columns`` per entity."""
        rec, pending = self._rec, self._pending
        self._pending, self._n_pending = {}, 0
        for entity, (steps, items) in pending.items():
            if entity == "world/particles":
                cols = rr.Points2D.columns(
                    positions=np.concatenate([uv for uv, _ in items]),
                    class_ids=np.concatenate([c for _, c in items]),
                )
                cols = cols.partition([len(uv) for uv, _ in items])
            elif entity == "world/fine":
                cols = rr.Boxes2D.columns(
                    centers=np.concatenate([uv for uv, _, _ in items]),
                    half_sizes=np.concatenate(
                        [np.full((len(uv), 2), h / 2, np.float32) for uv, _, h in items]
                    ),
                    class_ids=np.concatenate([c for _, c, _ in items]),
                )
                cols = cols.partition([len(uv) for uv, _, _ in items])
            elif entity in POSE_ENTITIES:
                cols = pose_columns(entity, items)
            elif entity in ("world/estimate", "world/truth"):
                cols = rr.Points2D.columns(positions=np.stack(items))
            elif entity.endswith("_path"):
                path = self._est_uv if entity == "world/estimate_path" else self._true_uv
                cols = rr.LineStrips2D.columns(strips=[np.stack(path[:m]) for m in items])
            elif entity in ("world/similarity", "world/posterior"):
                cols = rr.SegmentationImage.columns(buffer=items)
            elif entity.startswith("ground/"):
                cols = rr.EncodedImage.columns(blob=items)
            else:
                cols = rr.Scalars.columns(scalars=np.asarray(items, dtype=np.float64))
            rec.send_columns(entity, indexes=[rr.TimeColumn("step", sequence=steps)], columns=cols)

    # -- the worker thread --------------------------------------------------------------------
    def _submit(self, fn: Callable[..., None], *args: Any) -> None:
        if self._queue is None:
            fn(*args)
            return
        while self._worker.is_alive():  # a bounded queue: back-pressure if the worker lags
            try:
                self._queue.put((fn, args), timeout=1.0)
                return
            except queue.Full:
                continue
        # the worker ends only on close() or on an error, which it records before it ends; the
        # same words as step()'s check, which a failure can reach either way round
        how = "stopped" if self._worker_error is None else "failed"
        raise RuntimeError(
            f"the Rerun logging thread {how}: {self._worker_error!r}"
        ) from self._worker_error

    def _work(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            try:
                job[0](*job[1])
            except BaseException as exc:  # kept for the filter's thread, which raises it
                self._worker_error = exc
                return

    def _stop_worker(self) -> None:
        if self._worker is None:
            return
        if self._worker.is_alive():
            self._queue.put(None)
            self._worker.join()
        self._worker = self._queue = None

    def close(self, error: BaseException | None) -> None:
        """Wait for the worker, finalise the file and move it into place, also after a failed run
        (the steps logged so far are kept, and ``status`` says what stopped the run). Idempotent.
        Raises the worker's error, if it had one, once the file is in place."""
        if self._rec is None:
            return
        rec, atomic = self._rec, self._atomic
        try:
            self._stop_worker()
            self._flush()
            stop = error or self._worker_error
            status = f"completed {self.steps_written} steps"
            if stop is not None:
                status = (
                    f"stopped after {self.steps_written} steps by {type(stop).__name__}: {stop}"
                )
            rec.log("status", rr.TextDocument(status), static=True)
            try:  # a viewer that went away must not hold the file: bounded wait when live
                rec.flush(timeout_sec=LIVE_FLUSH_S if self.live_url else 1e38)
            except RuntimeError as exc:
                if self.live_url is None:
                    raise
                self.live_error = str(exc)  # the file sink is finalised by disconnect
            rec.disconnect()
        except BaseException as exc:
            self._rec = self._atomic = None
            atomic.__exit__(type(exc), exc, exc.__traceback__)
            raise
        self._rec = self._atomic = None
        atomic.__exit__(None, None, None)
        if self._worker_error is not None and error is None:
            raise RuntimeError(
                f"the Rerun logging thread failed: {self._worker_error!r}"
            ) from self._worker_error

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: Any
    ) -> None:
        self.close(exc)
