"""Rerun sink: one ``.rrd`` recording per filter run, a default blueprint, replay and snapshots.

This is the only module of the package that imports ``rerun`` (rerun-sdk 0.41).

A recording has application id :data:`APPLICATION_ID`, recording id
``<experiment>-<system>-seed<k>`` (see :func:`recording_id`) and one timeline, ``step``; the
automatic ``log_time`` / ``log_tick`` timelines and the wall-clock recording properties are
switched off, so the recorded data depends on the run only. Entities:

* static: ``world/map`` (aerial overview, JPEG, at most :data:`MAP_MAX_PX` a side),
  ``world/grid`` (tile boundaries), ``config`` (the run's configuration, markdown),
  ``status`` (written at close: steps completed, and the error that stopped the run if any);
* per step: ``world/particles`` (a subsample, :data:`DEFAULT_SUBSAMPLE` by default, coloured by
  weight), ``world/truth``, ``world/estimate``, ``world/true_path``, ``world/estimate_path``,
  ``world/similarity`` (heat map over the tile grid), ``ground/panorama`` (the step's query
  image) and the scalars ``metrics/<name>`` for each name in :data:`METRICS`.

View frame. Rerun's 2D views have ``y`` pointing down, so everything under ``world/`` is logged
in *map metres*: ``u = x - x_min`` (east) and ``v = y_max - y`` (south), where
``(x_min, y_min, x_max, y_max)`` are the grid bounds. One view unit is one metre and north is up.
The map image is scaled by its metres per pixel and the similarity heat map (the per-tile vector
reshaped to ``(rows, cols)``, row 0 north) by the tile size, so both sit exactly on the grid.

The file is written to a temporary file in the destination folder and renamed over the
destination when the logger closes, also when the run failed (the completed steps are in it),
so a good file is never replaced by a half-written one.
"""

from __future__ import annotations

import json
import os
import queue
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from wag.filter import metrics as fm
from wag.filter.record import StepRecord
from wag.geo import TileGrid
from wag.io import atomic_path

#: Application id of every recording the project writes.
APPLICATION_ID = "wag"
#: Particles logged per step unless ``full_cloud`` is set.
DEFAULT_SUBSAMPLE = 10_000
#: Longest side of the logged map image, pixels.
MAP_MAX_PX = 4096
#: Scalar series logged under ``metrics/``.
METRICS = ("error_m", "rms_to_truth_m", "spread_m", "ess", "max_similarity")
#: Entities logged at every step (``ground/panorama`` and ``world/similarity`` only when the
#: record carries a panorama / a similarity vector, the truth entities only when truth is known).
STEP_ENTITIES = ("world/particles", "world/truth", "world/estimate", "world/true_path", "world/estimate_path",
                 "world/similarity", "ground/panorama", *(f"metrics/{m}" for m in METRICS))
#: Entities logged once, as static data.
STATIC_ENTITIES = ("world/map", "world/grid", "config", "status")

#: A particle's colour level spans this many nats of log-weight below the step's best particle.
WEIGHT_SPAN_NATS = float(np.log(1e4))


def rrd_path(runs_dir: str | Path, experiment: str, system: str, seed: int) -> Path:
    """``runs_dir/<experiment>/<system>-seed<seed>.rrd``."""
    return Path(runs_dir) / experiment / f"{system}-seed{int(seed)}.rrd"


def recording_id(experiment: str, system: str, seed: int) -> str:
    """The recording id of a run, ``<experiment>-<system>-seed<seed>`` (so reruns replace it)."""
    return f"{experiment}-{system}-seed{int(seed)}"


def _ramp(stops: list[tuple[int, int, int]], n: int = 256) -> np.ndarray:
    """``(n, 3)`` uint8 colours interpolated linearly through ``stops``."""
    t = np.linspace(0.0, 1.0, len(stops))
    s = np.linspace(0.0, 1.0, n)
    arr = np.asarray(stops, dtype=np.float64)
    return np.stack([np.interp(s, t, arr[:, c]) for c in range(3)], axis=1).round().astype(np.uint8)


#: Particles: low weight dark blue-violet -> high weight bright yellow (plasma-like).
PARTICLE_COLORS = _ramp([(13, 8, 135), (126, 3, 168), (204, 71, 120), (248, 149, 64), (240, 249, 33)])
#: Similarity, RGBA: transparent at level 0 (the step's median and below), then violet -> red ->
#: pale yellow (inferno-like) growing opaque towards the step's maximum, so the map shows through.
HEAT_COLORS = np.concatenate([
    _ramp([(87, 16, 110), (87, 16, 110), (188, 55, 84), (249, 142, 9), (252, 255, 164)]),
    np.round(np.linspace(0.0, 230.0, 256)).astype(np.uint8)[:, None]], axis=1)


def weight_levels(log_weights: np.ndarray) -> np.ndarray:
    """``(N,)`` uint8 colour level of each particle: 255 for the heaviest, 0 for particles
    :data:`WEIGHT_SPAN_NATS` or more below it (linear in log-weight in between)."""
    lw = np.asarray(log_weights, dtype=np.float64)
    finite = np.isfinite(lw)
    if not finite.any():
        return np.zeros(lw.shape, dtype=np.uint8)
    rel = np.where(finite, lw - lw[finite].max(), -np.inf)
    return np.round(255.0 * np.clip(1.0 + rel / WEIGHT_SPAN_NATS, 0.0, 1.0)).astype(np.uint8)


def heat_levels(similarity: np.ndarray, grid: TileGrid) -> np.ndarray:
    """``(rows, cols)`` uint8 north-up heat map of one step's ``(n_tiles,)`` similarity: 0 at or
    below the step's median, rising linearly to 255 at its maximum (NaN -> 0; all zeros when the
    maximum is the median)."""
    s = np.asarray(similarity, dtype=np.float32)
    if s.shape != (grid.n_tiles,):
        raise ValueError(f"StepRecord.similarity must have shape ({grid.n_tiles},) for the "
                         f"{grid.rows} x {grid.cols} grid; got {s.shape}")
    finite = np.isfinite(s)
    s = s if finite.all() else np.where(finite, s, -np.inf)
    lo, hi = float(np.median(s[finite])) if finite.any() else 0.0, float(s.max())
    if not hi > lo:
        return np.zeros((grid.rows, grid.cols), dtype=np.uint8)
    return np.round(np.clip((s - lo) * (255.0 / (hi - lo)), 0.0, 255.0)).astype(np.uint8).reshape(grid.rows, grid.cols)


def step_scalars(record: StepRecord) -> dict[str, float]:
    """The ``metrics/*`` scalars of one step (keys from :data:`METRICS`, distances in metres).

    Taken from ``record.metrics`` (the filter fills it), completed with :mod:`wag.filter.metrics`
    for records that lack them. Truth metrics are left out without a truth, ``max_similarity``
    without a similarity.
    """
    out = {k: float(v) for k, v in record.metrics.items() if k in METRICS}
    out["ess"] = float(record.ess)
    if "spread_m" not in out:
        out["spread_m"] = fm.spread_m(record.particles_xy, record.log_weights, record.estimate_xy)
    if record.truth_xy is not None:
        if "error_m" not in out:
            out["error_m"] = fm.error_m(record.estimate_xy, record.truth_xy)
        if "rms_to_truth_m" not in out:
            out["rms_to_truth_m"] = fm.rms_to_truth_m(record.particles_xy, record.log_weights, record.truth_xy)
    if record.similarity is not None and "max_similarity" not in out:
        out["max_similarity"] = float(np.nanmax(record.similarity))
    return out


def _jpeg(image: np.ndarray, quality: int, max_px: int | None = None) -> tuple[bytes, tuple[int, int]]:
    """JPEG bytes of an ``(H, W, 3)`` uint8 image, shrunk to at most ``max_px`` a side; returns
    ``(bytes, (width_px, height_px))`` of the encoded image."""
    import io

    from PIL import Image

    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 image; got shape {arr.shape} dtype {arr.dtype}")
    img = Image.fromarray(arr)
    if max_px is not None and max(img.size) > max_px:
        f = max_px / max(img.size)
        img = img.resize((max(1, round(img.width * f)), max(1, round(img.height * f))), Image.Resampling.BOX)
    buf = io.BytesIO()
    img.save(buf, format="JPEG", quality=quality)
    return buf.getvalue(), img.size


def default_blueprint(grid: TileGrid | None = None) -> rrb.Blueprint:
    """The layout shipped in every file: the map (particles, paths, heat map) on the left; the
    panorama (with the configuration in a tab) and the metric plots on the right; ``step`` time."""
    bounds, overrides = None, {}
    if grid is not None:
        bounds = rrb.VisualBounds2D(x_range=[0.0, grid.width_m], y_range=[0.0, grid.height_m])
        if max(grid.rows, grid.cols) > 64:  # 256 x 256 lines hide the map: off by default, a click away
            overrides["world/grid"] = rrb.EntityBehavior(visible=False)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="map", origin="world", visual_bounds=bounds, overrides=overrides),
            rrb.Vertical(
                rrb.Tabs(rrb.Spatial2DView(name="panorama", origin="ground"),
                         rrb.TextDocumentView(name="config", origin="config"),
                         rrb.TextDocumentView(name="status", origin="status")),
                rrb.TimeSeriesView(name="distances (m)", origin="metrics",
                                   contents=["metrics/error_m", "metrics/rms_to_truth_m", "metrics/spread_m"]),
                rrb.TimeSeriesView(name="effective sample size", origin="metrics", contents=["metrics/ess"]),
                rrb.TimeSeriesView(name="max similarity", origin="metrics", contents=["metrics/max_similarity"]),
                row_shares=[2, 2, 1, 1],
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="step", state="collapsed"),
    )


_SERIES_STYLE = {  # name, colour
    "error_m": ("error to truth (m)", (230, 60, 60)),
    "rms_to_truth_m": ("RMS particle distance to truth (m)", (60, 130, 230)),
    "spread_m": ("particle spread (m)", (120, 200, 90)),
    "ess": ("effective sample size", (230, 180, 40)),
    "max_similarity": ("max similarity", (190, 100, 220)),
}


class RerunLogger:
    """A :class:`wag.filter.record.StepCallback` writing one ``.rrd`` per run.

    The filter's thread only copies what a step logs (a few hundred kB); a worker thread turns
    it into Rerun columns (map metres, colour levels, heat map, JPEG) and sends them every
    ``flush_every`` steps, in order, so logging overlaps the filter. The map image is rendered and
    encoded on the worker too. ``close`` waits for the worker and finalises the file.

    Args:
        path: destination ``.rrd`` (folders are created).
        subsample: particles logged per step (systematic: every ``N // subsample``-th particle
            from a random offset drawn each step); ignored with ``full_cloud``.
        full_cloud: log every particle.
        map_quality, panorama_quality: JPEG qualities (1-95).
        flush_every: steps buffered before they are sent to the file (the rest is sent at close).
        background: use the worker thread (``False``: do everything in the caller's thread).
    """

    def __init__(self, path: str | Path, *, subsample: int = DEFAULT_SUBSAMPLE, full_cloud: bool = False,
                 map_quality: int = 85, panorama_quality: int = 85, flush_every: int = 16,
                 background: bool = True) -> None:
        if subsample < 1:
            raise ValueError(f"subsample must be >= 1 particle; got {subsample}")
        self.path = Path(path)
        self.subsample = int(subsample)
        self.full_cloud = bool(full_cloud)
        self.map_quality = int(map_quality)
        self.panorama_quality = int(panorama_quality)
        self.flush_every = max(1, int(flush_every))
        self.background = bool(background)
        self._rec: rr.RecordingStream | None = None
        self._atomic: Any = None
        self._grid: TileGrid | None = None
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
    def for_run(cls, runs_dir: str | Path, experiment: str, system: str, seed: int, **kwargs: Any) -> RerunLogger:
        """The logger of one run, writing :func:`rrd_path` ``(runs_dir, experiment, system, seed)``."""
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
        grid = meta["grid"]
        self._grid = grid if isinstance(grid, TileGrid) else TileGrid.from_dict(grid)
        seed = int(meta["seed"])
        self._rng = np.random.default_rng([seed, 0x52524421])  # subsample offsets, per run
        rid = recording_id(str(meta["experiment"]), str(meta["system"]), seed)
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=rid, send_properties=False)
        if not rec.is_enabled():
            raise RuntimeError("rerun logging is disabled by the RERUN environment variable; "
                               "unset RERUN or run with --no-rerun")
        rec.set_log_time_enabled(False)
        rec.set_log_tick_enabled(False)
        self._atomic = atomic_path(self.path)
        tmp = self._atomic.__enter__()
        self._rec = rec
        rec.save(tmp, default_blueprint=default_blueprint(self._grid))
        rec.send_recording_name(f"{meta['experiment']} / {meta['system']} / seed {seed}")
        self._log_static(meta)
        if self.background:
            self._queue = queue.Queue(maxsize=2 * self.flush_every)
            self._worker = threading.Thread(target=self._work, name=f"rerun-log {rid}", daemon=True)
            self._worker.start()
        self._submit(self._log_map, meta.get("map_image"))

    def _log_static(self, meta: dict[str, Any]) -> None:
        rec, grid = self._rec, self._grid
        xs = np.arange(grid.cols + 1) * grid.tile_m
        ys = np.arange(grid.rows + 1) * grid.tile_m
        lines = [[[x, 0.0], [x, grid.height_m]] for x in xs] + [[[0.0, y], [grid.width_m, y]] for y in ys]
        ui = rr.components.Radius.ui_points
        rec.log("world/grid", rr.LineStrips2D(lines, colors=[(255, 255, 255, 40)], radii=ui(0.5), draw_order=-5.0),
                static=True)
        # styles are static; the steps send only what changes (positions, ids, pixels), which
        # keeps both the per-step cost and the file small
        rec.log("world/particles", rr.AnnotationContext([(i, "", tuple(c)) for i, c in enumerate(PARTICLE_COLORS)]),
                static=True)
        rec.log("world/particles", rr.Points2D.from_fields(radii=ui(1.5), draw_order=10.0), static=True)
        for name, color, order in (("estimate", (255, 60, 60), 30.0), ("truth", (40, 230, 90), 31.0)):
            rec.log(f"world/{name}", rr.Points2D.from_fields(colors=[color], radii=ui(6.0), labels=[name],
                                                             draw_order=order), static=True)
            rec.log(f"world/{'true' if name == 'truth' else name}_path",
                    rr.LineStrips2D.from_fields(colors=[color], radii=ui(1.5), draw_order=order - 10.0), static=True)
        rec.log("world/similarity", rr.AnnotationContext([(i, "", tuple(c)) for i, c in enumerate(HEAT_COLORS)]),
                static=True)
        rec.log("world/similarity", rr.Transform3D(scale=[grid.tile_m, grid.tile_m, 1.0]), static=True)
        fmt = rr.encodings.ImageFormat(width=grid.cols, height=grid.rows, channel_datatype="U8")
        rec.log("world/similarity", rr.SegmentationImage.from_fields(format=fmt, opacity=0.8, draw_order=-10.0),
                static=True)
        rec.log("ground/panorama", rr.EncodedImage.from_fields(media_type="image/jpeg"), static=True)
        for name, (label, color) in _SERIES_STYLE.items():
            rec.log(f"metrics/{name}", rr.SeriesLines(names=label, colors=[color]), static=True)
        config = json.dumps(meta.get("config", {}), indent=2, sort_keys=True, default=_jsonable)
        text = (f"# {meta['experiment']} / {meta['system']} / seed {int(meta['seed'])}\n\n"
                f"grid: {grid.rows} x {grid.cols} tiles of {grid.tile_m:g} m, origin {grid.origin_xy}\n\n"
                f"```json\n{config}\n```\n")
        rec.log("config", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)

    def _log_map(self, image: np.ndarray | Callable[[], np.ndarray] | None) -> None:
        image = image() if callable(image) else image
        if image is None:
            return
        grid = self._grid
        data, (w_px, h_px) = _jpeg(image, self.map_quality, MAP_MAX_PX)
        self._rec.log("world/map", rr.Transform3D(scale=[grid.width_m / w_px, grid.height_m / h_px, 1.0]),
                      static=True)
        self._rec.log("world/map", rr.EncodedImage(contents=data, media_type="image/jpeg", draw_order=-20.0),
                      static=True)

    def step(self, record: StepRecord) -> None:
        """Record one filter step at ``step = record.step`` (copies what it logs: the record may
        be a view of the filter's buffers)."""
        if self._rec is None:
            raise RuntimeError("RerunLogger.step called before start(meta)")
        if self._worker_error is not None:
            raise RuntimeError(f"the Rerun logging thread failed: {self._worker_error!r}") from self._worker_error
        n = len(record.particles_xy)
        if self.full_cloud or n <= self.subsample:
            xy, lw = record.particles_xy, record.log_weights
        else:  # systematic subsample: every (n // m)-th particle from a random offset
            stride = n // self.subsample
            off = int(self._rng.integers(n - stride * (self.subsample - 1)))
            xy = record.particles_xy[off::stride][: self.subsample]
            lw = record.log_weights[off::stride][: self.subsample]
        pano = record.extra.get("panorama")
        self._submit(self._record, int(record.step), np.array(xy, dtype=np.float32), np.array(lw, dtype=np.float64),
                     np.array(record.estimate_xy, dtype=np.float64),
                     None if record.truth_xy is None else np.array(record.truth_xy, dtype=np.float64),
                     None if record.similarity is None else np.array(record.similarity, dtype=np.float32),
                     None if pano is None else np.array(pano), step_scalars(record))
        self.steps_logged += 1

    def _record(self, k: int, xy: np.ndarray, lw: np.ndarray, est: np.ndarray, truth: np.ndarray | None,
                sim: np.ndarray | None, pano: np.ndarray | None, scalars: dict[str, float]) -> None:
        # everything is computed before anything is kept, so a step is recorded whole or not at all
        items: list[tuple[str, Any]] = [("world/particles", (self._uv(xy), weight_levels(lw)))]
        est_uv, truth_uv = self._uv(est), None if truth is None else self._uv(truth)
        if sim is not None:
            items.append(("world/similarity", heat_levels(sim, self._grid).tobytes()))
        if pano is not None:
            items.append(("ground/panorama", _jpeg(pano, self.panorama_quality)[0]))
        items += [(f"metrics/{name}", value) for name, value in scalars.items()]
        self._est_uv.append(est_uv)
        items += [("world/estimate", est_uv), ("world/estimate_path", len(self._est_uv))]
        if truth_uv is not None:
            self._true_uv.append(truth_uv)
            items += [("world/truth", truth_uv), ("world/true_path", len(self._true_uv))]
        for entity, item in items:
            self._add(entity, k, item)
        self.steps_written += 1
        if len(self._pending["world/particles"][0]) >= self.flush_every:
            self._flush()

    def _add(self, entity: str, step: int, item: Any) -> None:
        steps, items = self._pending.setdefault(entity, ([], []))
        steps.append(step)
        items.append(item)

    def _flush(self) -> None:
        """Send the pending steps, one ``send_columns`` per entity."""
        rec, pending = self._rec, self._pending
        self._pending = {}
        for entity, (steps, items) in pending.items():
            if entity == "world/particles":
                cols = rr.Points2D.columns(positions=np.concatenate([uv for uv, _ in items]),
                                           class_ids=np.concatenate([c for _, c in items]))
                cols = cols.partition([len(uv) for uv, _ in items])
            elif entity in ("world/estimate", "world/truth"):
                cols = rr.Points2D.columns(positions=np.stack(items))
            elif entity.endswith("_path"):
                path = self._est_uv if entity == "world/estimate_path" else self._true_uv
                cols = rr.LineStrips2D.columns(strips=[np.stack(path[:m]) for m in items])
            elif entity == "world/similarity":
                cols = rr.SegmentationImage.columns(buffer=items)
            elif entity == "ground/panorama":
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
        raise RuntimeError(f"the Rerun logging thread stopped: {self._worker_error!r}") from self._worker_error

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
                status = f"stopped after {self.steps_written} steps by {type(stop).__name__}: {stop}"
            rec.log("status", rr.TextDocument(status), static=True)
            rec.flush()
            rec.disconnect()
        except BaseException as exc:
            self._rec = self._atomic = None
            atomic.__exit__(type(exc), exc, exc.__traceback__)
            raise
        self._rec = self._atomic = None
        atomic.__exit__(None, None, None)
        if self._worker_error is not None and error is None:
            raise RuntimeError(f"the Rerun logging thread failed: {self._worker_error!r}") from self._worker_error

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: Any) -> None:
        self.close(exc)


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def rerun_executable() -> Path:
    """The ``rerun`` viewer binary bundled in rerun-sdk."""
    import rerun_cli

    exe = Path(rerun_cli.__file__).parent / "rerun"
    if not exe.exists():
        raise FileNotFoundError(f"the rerun viewer binary is missing at {exe}; reinstall rerun-sdk==0.41.0")
    return exe


def read_steps(path: str | Path) -> dict[str, list[int]]:
    """Steps present per entity in a recording (static entities map to ``[]``): ``{entity: steps}``."""
    steps: dict[str, set[int]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        ent = chunk.entity_path.lstrip("/")
        got = steps.setdefault(ent, set())
        if not chunk.is_static and "step" in chunk.timeline_names:
            got.update(int(t) for t in chunk.to_record_batch().column("step").to_pylist())
    return {k: sorted(v) for k, v in sorted(steps.items())}


def _check_rrd(path: str | Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}; runs write runs/<experiment>/<system>-seed<k>.rrd")
    return path


# ---------------------------------------------------------------------------------------------
# Replay, headless snapshots, notebooks
# ---------------------------------------------------------------------------------------------

#: Debian packages the headless viewer needs (Vulkan loader and Mesa's software rasteriser).
VULKAN_PACKAGES = ("mesa-vulkan-drivers", "libvulkan1")


class SnapshotUnavailable(RuntimeError):
    """Headless rendering cannot run here (no Vulkan driver); the message says what to install."""


def vulkan_problem() -> str | None:
    """``None`` when a Vulkan loader and at least one driver (ICD) are installed, else what is missing."""
    import ctypes.util
    import glob

    install = f"install them with: sudo apt-get install -y --no-install-recommends {' '.join(VULKAN_PACKAGES)}"
    if ctypes.util.find_library("vulkan") is None:
        return f"the Vulkan loader libvulkan.so.1 is missing (Debian package libvulkan1); {install}"
    icds = [p for d in ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")
            for p in glob.glob(f"{d}/*.json")]
    if not icds:
        return f"no Vulkan driver is installed (Debian package mesa-vulkan-drivers provides lavapipe); {install}"
    return None


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def snapshot(path: str | Path, out_png: str | Path, *, step: int | None = None, width: int = 1600,
             height: int = 900, timeout_s: float = 90.0) -> Path:
    """Render a recording with the viewer bundled in rerun-sdk, headless, to a PNG.

    Args:
        path: the ``.rrd``.
        out_png: the PNG to write (atomically).
        step: time cursor on the ``step`` timeline (default: the last step in the file).
        width, height: image size in pixels.
        timeout_s: give up (and stop the viewer) after this long.

    Raises:
        SnapshotUnavailable: no Vulkan driver (see :data:`VULKAN_PACKAGES`) or the viewer failed.
        ValueError: ``step`` is not in the file.
    """
    import subprocess
    import tempfile
    import time

    from rerun.experimental import ViewerClient

    path = _check_rrd(path).resolve()
    problem = vulkan_problem()
    if problem:
        raise SnapshotUnavailable(f"wag snapshot renders with Vulkan, but {problem}")
    steps = sorted({s for v in read_steps(path).values() for s in v})
    if not steps:
        raise ValueError(f"{path} holds no step; nothing to render")
    if step is None:
        step = steps[-1]
    if step not in steps:
        raise ValueError(f"step {step} is not in {path}; it holds steps {steps[0]}..{steps[-1]}")
    port = _free_port()
    with tempfile.TemporaryFile("w+") as log:
        proc = subprocess.Popen([str(rerun_executable()), "--headless", "--hide-welcome-screen", "--bind", "127.0.0.1",
                                 "--port", str(port), "--window-size", f"{width}x{height}", "--threads", "2", str(path)],
                                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                env={**os.environ, "RUST_LOG": "error"})  # no warning toasts on the picture
        try:
            png = _render(ViewerClient, proc, port, step, time.monotonic() + timeout_s)
        except Exception as exc:
            log.seek(0)
            tail = "\n".join(log.read().splitlines()[-15:])
            raise SnapshotUnavailable(f"the headless rerun viewer failed on {path}: {exc}\nviewer log:\n{tail}") from exc
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    import io

    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    if img.size != (width, height):  # HiDPI scale factors: bring it to the requested size
        img = img.resize((width, height), Image.Resampling.LANCZOS)
    with atomic_path(out_png, suffix=".png") as tmp:
        img.save(tmp, format="PNG")
    return Path(out_png)


def _render(client_cls: Any, proc: Any, port: int, step: int, deadline: float) -> bytes:
    """Connect to the headless viewer on ``port``, wait until the file is loaded, set the time
    cursor to ``step`` and return a PNG of the whole viewer."""
    import time

    url = f"rerun+http://127.0.0.1:{port}/proxy"
    client, last = None, None
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the viewer exited with code {proc.returncode}")
        try:
            client = client if client is not None else client_cls.connect(url)
            state = client.get_state()
            ready = [r for r in state.recordings if any(t.name == "step" for t in r.timelines)]
            if ready and not state.loading:
                client.set_time("step", sequence=int(step), play_state="paused", recording=ready[0].store_id)
                # chunks load on demand: wait until the picture stops changing
                previous = None
                while time.monotonic() < deadline:
                    time.sleep(0.4)
                    small = client.take_screenshot(max_size=480)
                    if small == previous:
                        return client.take_screenshot()
                    previous = small
                raise TimeoutError("the picture kept changing (the viewer was still loading)")
        except Exception as exc:  # not listening yet, or still loading
            last = exc
        time.sleep(0.25)
    raise TimeoutError(f"the viewer did not load the recording in time (last error: {last})")


def verify(path: str | Path) -> tuple[bool, str]:
    """Run ``rerun rrd verify`` on a file: ``(ok, the tool's output)``."""
    import subprocess

    res = subprocess.run([str(rerun_executable()), "rrd", "verify", str(_check_rrd(path))], capture_output=True,
                         text=True, stdin=subprocess.DEVNULL)
    return res.returncode == 0, (res.stdout + res.stderr).strip()


def replay(path: str | Path, *, web: bool = False) -> int:
    """Open the Rerun viewer on a recording (blocks until it is closed); ``web`` serves the
    bundled web viewer on http://localhost:9090 instead of opening a window. Returns its exit code."""
    import subprocess

    path = _check_rrd(path)
    if not web and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError(f"no display to open the viewer on (DISPLAY and WAYLAND_DISPLAY are unset); use "
                           f"`wag replay {path} --web` and open http://localhost:9090, or `wag snapshot {path}`")
    return subprocess.call([str(rerun_executable()), str(path), *(["--web-viewer"] if web else [])])


def show_notebook(path: str | Path, width: int = 1100, height: int = 700, *, display: bool = True) -> Any:
    """Show a recording inline in JupyterLab with rerun-notebook, fetching nothing from the web.

    The viewer's JavaScript and WebAssembly come from the installed rerun-notebook package,
    served by a local asset server in the kernel (``RERUN_NOTEBOOK_ASSET=serve-local``, for a
    browser on the kernel's machine); set ``RERUN_NOTEBOOK_ASSET=inline`` before the first call
    to embed them in the page instead (any browser; adds ~20 MB to the page and the notebook).
    With ``display=False`` the widget is returned undisplayed (show it as a cell's last expression).
    """
    path = _check_rrd(path)
    asset = os.environ.setdefault("RERUN_NOTEBOOK_ASSET", "serve-local")
    if asset not in ("serve-local", "inline"):
        raise RuntimeError(f"RERUN_NOTEBOOK_ASSET={asset!r} loads the viewer from the web; set it to 'serve-local' "
                           f"or 'inline' (before importing rerun_notebook) to work offline")
    import rerun_notebook

    if rerun_notebook.ASSET_IS_URL:
        raise RuntimeError("rerun_notebook was imported before show_notebook with a web asset URL; restart the "
                           "kernel and call wag.rerun_log.show_notebook first (it selects the local assets)")
    from rerun.notebook import Viewer

    reader = rr.chunk.RrdReader(path)
    recs = reader.recordings()
    if not recs:
        raise ValueError(f"{path} holds no recording")
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recs[0].recording_id, send_properties=False)
    rec.set_log_time_enabled(False)
    viewer = Viewer(width=width, height=height, recording=rec)
    rec.send_blueprint(default_blueprint())
    rec.send_chunks(reader.stream(store=recs[0]))
    rec.flush()
    if not display:
        return viewer
    viewer.display()
    return None
