"""A recorded drive through a :class:`~wag.localizer.Localizer` (``wag localize``): the per-step
table, the summary and the Rerun recording, as ``wag run`` writes them.

Outputs under ``out_dir`` (:func:`drive_paths`): ``<system>-seed<k>.parquet`` (the experiments'
per-step table, :data:`wag.filter.steps.STEP_COLUMNS`, then the seconds of the drive's own
stages: ``t_decode_s``, ``t_prepare_s``, ``t_embed_s``, ``t_callbacks_s``, then ``frame``, the
drive's row each step took, and ``dropped``, the frames a real-time run dropped before it),
``.json`` (the summary), ``.rrd`` and ``.mcap`` (the estimates as ROS 2 messages at the images'
stamps, for Foxglove and ``ros2 bag play``: :mod:`wag.localizer.bag_out`). The recording is
streamed to ``<system>-seed<k>.partial.rrd`` and the MCAP to the rosbag2 folder
``<system>-seed<k>.partial/`` while the drive plays (a stopped drive leaves a valid recording and
bag of its steps there) and moved into place, with the table, at the end; the summary is written
last.

Odometry noise: a step gets the drive's own noise (:attr:`Drive.odometry_sigma_m`, a bag's
covariance; or the configured noise widened over a gap, :attr:`Drive.odometry_sigma_scale`)
through :meth:`Localizer.step(odometry_sigma_m=...) <wag.localizer.Localizer.step>`, else the
configured ``noise_frac * |odometry|``.

Real time (``realtime_m_s`` or ``realtime_stamps``; ``wag localize --realtime``): the images
*arrive* in wall time, at their stamps after the first (a bag's), or at their odometry distance
divided by the speed (``realtime_m_s``). Before each step the runner takes the newest image that
has arrived and drops the older ones it has not stepped (they are never read); when none has
arrived, it sleeps until the next does. So a localiser slower than its images steps every
``k``-th one and never holds more than the one frame it steps, however long the drive. The
odometry of the dropped frames goes into the next step's motion (east/north moves summed,
body-frame moves composed in SE(2), their noise added in quadrature: :meth:`Drive.select`). Each
image is then embedded at its step (``batch`` 1). The table's ``dropped`` column counts the frames
dropped before each step, the summary's ``frames_dropped`` all of them.

A camera drive (format 2, :mod:`wag.localizer.drive`: pinhole images, body-frame odometry
``forward_m,left_m,dyaw_deg``) goes through a camera localiser (a pose network, the filter over
position and heading): each step gets its row's body-frame odometry and true heading, and the
table gains :data:`HEADING_COLUMNS` (the experiments' names, :data:`wag.experiments.loop.
HEADING_COLUMNS`: the true and estimated heading, the error and the spread, the yaw odometry);
its ``odometry_x/y`` are the body-frame moves turned into the map's frame by the true heading
where the drive has it, else by the previous step's estimated heading. The summary's metrics
gain ``final_heading_deg`` and ``final_heading_spread_deg`` (and, with the truth, the heading
errors of :func:`wag.filter.steps.heading_metrics`).

Embedding: the panoramas are embedded ``batch`` at a time (default
:data:`wag.tiles.cache.CHUNK`, the experiments' chunks: a drive exported from a route then
gives ``wag run``'s numbers bit for bit), or one by one at their step with ``batch=1``, through
:meth:`Localizer.step(panorama=...) <wag.localizer.Localizer.step>` as a robot would (the
embeddings then differ from batched ones by float rounding, about 1e-7).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from wag.errors import UserError
from wag.filter.record import RecordLog
from wag.filter.steps import run_metrics, step_table
from wag.io import atomic_path, partial_path, write_json
from wag.localizer.bag_out import EstimateBag
from wag.localizer.drive import Drive
from wag.localizer.localizer import Localizer
from wag.localizer.panorama import image_name, read_image, resize_panorama
from wag.tiles.cache import CHUNK
from wag.version import versions

#: Widest ``ground/panorama_view`` logged (the drive's own image, for people), pixels.
VIEW_MAX_W = 512
#: The drive's own stages, in the table after :data:`wag.filter.steps.STEP_COLUMNS`.
STAGE_COLUMNS = ("t_decode_s", "t_prepare_s", "t_embed_s", "t_callbacks_s")
#: A camera drive's heading columns (degrees), after :data:`STAGE_COLUMNS`.
HEADING_COLUMNS = (
    "truth_heading_deg",
    "estimate_heading_deg",
    "heading_error_deg",
    "heading_spread_deg",
    "odometry_yaw_deg",
)


def drive_paths(out_dir: str | Path, system: str, seed: int) -> dict[str, Path]:
    """``{"table", "summary", "rrd", "mcap"}`` of a drive's run under ``out_dir`` (a run
    writes those its ``paths`` name: drop ``"mcap"`` for no MCAP)."""
    stem = Path(out_dir) / f"{system}-seed{int(seed)}"
    return {
        "table": stem.with_suffix(".parquet"),
        "summary": stem.with_suffix(".json"),
        "rrd": stem.with_suffix(".rrd"),
        "mcap": stem.with_suffix(".mcap"),
    }


def view_image(image: np.ndarray) -> np.ndarray:
    """The drive's image for the ``ground/panorama_view`` entity, at most :data:`VIEW_MAX_W`
    wide."""
    h, w = image.shape[:2]
    if w <= VIEW_MAX_W:
        return image
    return resize_panorama(image, (max(2, round(h * VIEW_MAX_W / w)), VIEW_MAX_W))


def run_drive(
    drive: Drive,
    loc: Localizer,
    paths: dict[str, Path],
    *,
    batch: int = CHUNK,
    realtime_m_s: float | None = None,
    progress: bool = True,
    views: bool = True,
    extra_summary: dict[str, Any] | None = None,
    sleep: Callable[[float], None] | None = None,
    realtime_stamps: bool = False,
    clock: Callable[[], float] | None = None,
) -> dict[str, Any]:
    """Step ``loc`` through ``drive``; write the table and the summary to ``paths`` (and move a
    recording streamed to ``partial_path(paths["rrd"])`` and, when ``paths`` has ``"mcap"``, the
    estimates' MCAP into place); return the summary.

    Args:
        batch: panoramas embedded at once (module doc); 1 steps with the panorama itself.
        realtime_m_s: play in real time (module doc), the images arriving at their odometry
            distance over this speed (metres per second); ``None``: as fast as it can.
        views: log each drive image (at most :data:`VIEW_MAX_W` wide) as ``panorama_view``.
        extra_summary: more entries for the summary (the command line, the prior).
        sleep: the real-time waits (default :func:`time.sleep`; tests replace it).
        realtime_stamps: play in real time, the images arriving at their stamps (a bag's).
        clock: the real-time clock, seconds (default :func:`time.perf_counter`; tests replace
            it with a fake one that ``sleep`` advances).
    """
    sleep = time.sleep if sleep is None else sleep
    clock = time.perf_counter if clock is None else clock
    if batch < 1:
        raise UserError(f"--batch {batch}: must be at least 1")
    check_drive_fits(drive, loc.pose)
    arrive = arrival_times(drive, realtime_m_s, realtime_stamps)
    n = len(drive)
    truth = drive.truth(loc.frame)
    net_h, net_w = loc.input_hw  # a JPEG is decoded no larger than the network and view need
    decode_hw = (net_h, max(net_w, VIEW_MAX_W)) if views else (net_h, net_w)
    configured = _configured_sigma(loc)
    stamps_ns = step_stamps_ns(drive)
    log, bar = _StepLog(n), _drive_bar(drive, n) if progress else None
    out_bag = (
        None if "mcap" not in paths else EstimateBag(paths["mcap"], loc.frame, loc.grid.tile_m)
    )
    t_start, error = time.perf_counter(), None
    ctx = _Steps(loc, drive, truth, views, log, bar, out_bag, stamps_ns, configured)
    try:
        if arrive is None:  # the steps, ``batch`` images embedded at once
            for start in range(0, n, batch):
                ts = range(start, min(n, start + batch))
                images, prepared = _read_images(drive, loc, ts, decode_hw, batch > 1, log.stages)
                queries = _embed(loc, prepared, ts, log.stages) if batch > 1 else None
                for k, t in enumerate(ts):
                    query = None if queries is None else queries[k]
                    ctx.step(t, images[k], prepared[k], query, 0)
        else:  # real time: the newest image that has arrived, one at a time
            for t, dropped in arrivals(arrive, clock, sleep):
                k = len(log.frames)
                images, _ = _read_images(drive, loc, [t], decode_hw, False, log.stages, [k])
                ctx.step(t, images[0], None, None, dropped)
    except BaseException as exc:
        error = exc
        raise
    finally:
        loc.close(error)
        if out_bag is not None:
            out_bag.close()  # a stopped drive leaves a valid bag of its steps
        if bar is not None:
            bar.close()
    t_loop = time.perf_counter() - t_start
    played = drive.select(log.frames, configured)
    steps = log.table(played, None if truth is None else truth[log.frames])
    summary = _summary(played, loc, steps, truth is not None, t_loop, paths, extra_summary)
    summary["frames_dropped"] = int(sum(log.dropped))
    if arrive is not None:
        how = "stamps" if realtime_stamps else f"{realtime_m_s:g} m/s"
        summary["realtime"] = {"arrivals": how, "frames": n, "steps": len(log.frames)}
    if out_bag is not None and not out_bag.has_fix:
        summary["mcap_note"] = "no /wag/fix: the tile database has no lat/lon frame"
    _commit(paths, steps, summary, out_bag)
    return summary


def arrival_times(
    drive: Drive, realtime_m_s: float | None, realtime_stamps: bool
) -> np.ndarray | None:
    """``(T,)`` seconds after the first image at which each image arrives in a real-time run
    (module doc), or ``None`` for a run as fast as it goes."""
    if realtime_stamps:
        if drive.stamps_s is None:
            raise UserError(
                f"drive {drive.folder} has no time stamps (a folder drive): give --realtime a "
                "speed in metres per second"
            )
        s = np.asarray(drive.stamps_s, dtype=np.float64)
        return s - s[0]
    if realtime_m_s is None:
        return None
    if not realtime_m_s > 0:
        raise UserError(f"--realtime {realtime_m_s}: give a speed > 0 in metres per second")
    return np.concatenate([[0.0], np.cumsum(drive.step_m)]) / float(realtime_m_s)


def arrivals(
    arrive: np.ndarray, clock: Callable[[], float], sleep: Callable[[float], None]
) -> Iterator[tuple[int, int]]:
    """The real-time schedule (module doc): ``(frame, frames dropped before it)`` for each step,
    the newest of the frames arrived by ``clock()`` (seconds since the first call) that comes
    after the last one stepped; with none, ``sleep`` until the next one arrives. It holds only
    the next frame's index: nothing queues."""
    t0 = clock()
    nxt, n = 0, len(arrive)
    while nxt < n:
        now = clock() - t0
        newest = int(np.searchsorted(arrive, now, side="right")) - 1
        if newest < nxt:
            sleep(float(arrive[nxt] - now))
            now = clock() - t0
            newest = max(nxt, int(np.searchsorted(arrive, now, side="right")) - 1)
        yield newest, newest - nxt
        nxt = newest + 1


def step_stamps_ns(drive: Drive) -> np.ndarray:
    """``(T,)`` int64 each image's stamp in nanoseconds: a bag's as recorded, else ``t``
    seconds (a folder drive: one image a second)."""
    if drive.stamps_ns is not None:
        return np.asarray(drive.stamps_ns, dtype=np.int64)
    return np.rint(drive.stamps_or_steps() * 1e9).astype(np.int64)


def _configured_sigma(loc: Localizer) -> Callable[[np.ndarray], float] | None:
    """The localiser's configured odometry noise of one move, metres (its motion model's
    ``sigma_m``), or ``None`` if it has none."""
    motion = getattr(getattr(loc, "filter", None), "motion", None)
    return getattr(motion, "sigma_m", None)


class _Steps:
    """One step of the drive, however it was chosen: the localiser stepped with frame ``t``,
    the odometry since the frame stepped before it (composed over dropped ones), the estimate
    logged, shown and written to the MCAP."""

    def __init__(
        self,
        loc: Localizer,
        drive: Drive,
        truth: np.ndarray | None,
        views: bool,
        log: _StepLog,
        bar: Any,
        out_bag: EstimateBag | None,
        stamps_ns: np.ndarray,
        configured: Callable[[np.ndarray], float] | None,
    ) -> None:
        self.loc, self.drive, self.truth, self.views, self.log = loc, drive, truth, views, log
        self.bar, self.out_bag, self.stamps_ns, self.configured = (
            bar,
            out_bag,
            stamps_ns,
            configured,
        )

    def motion(self, t: int) -> tuple[np.ndarray | None, float | None]:
        """The odometry into frame ``t`` from the last frame stepped, and its noise (``None``:
        the configured one)."""
        if not self.log.frames:
            return None, None
        prev = self.log.frames[-1]
        if prev == t - 1:
            return self.drive.moves[t - 1], self.drive.step_sigma(t - 1, self.configured)
        two = self.drive.select([prev, t], self.configured)
        sigma = None if two.odometry_sigma_m is None else float(two.odometry_sigma_m[0])
        return two.moves[0], (None if sigma is None or np.isnan(sigma) else sigma)

    def step(
        self,
        t: int,
        image: np.ndarray,
        prepared: np.ndarray | None,
        query: np.ndarray | None,
        dropped: int,
    ) -> None:
        k = len(self.log.frames)
        odo, sigma = self.motion(t)
        est = _step(
            self.loc, self.drive, t, k, image, prepared, query, odo, sigma, self.truth,
            self.views, self.log.stages,
        )  # fmt: skip
        if self.out_bag is not None:
            self.out_bag.write(est, int(self.stamps_ns[t]), dropped)
        self.log.add(est, t, dropped)
        if self.bar is not None:
            _show(self.bar, est, dropped)


class _StepLog:
    """What a drive's steps leave for its table: each step's record, similarity seconds, true
    tile's similarity and rank, and the seconds of the drive's own stages (:data:`STAGE_COLUMNS`,
    filled in by the stages)."""

    def __init__(self, n: int) -> None:
        self.records = RecordLog(n)  # flat memory over a drive of hours (its doc)
        self.sim_s: list[float] = []
        self.true_sim: list[Any] = []
        self.true_rank: list[Any] = []
        self.frames: list[int] = []
        self.dropped: list[int] = []
        self.stages = {c: np.zeros(n) for c in STAGE_COLUMNS}  # by step

    def add(self, est: Any, frame: int, dropped: int = 0) -> None:
        """Keep one step's :class:`~wag.localizer.estimate.Estimate`, of drive row ``frame``
        (``dropped`` frames left out before it)."""
        self.records.append(est.record)
        self.sim_s.append(est.timing_s["similarity"])
        self.true_sim.append(est.true_similarity)
        self.true_rank.append(est.true_rank)
        self.frames.append(int(frame))
        self.dropped.append(int(dropped))

    def table(self, drive: Drive, truth: np.ndarray | None) -> Any:
        """The per-step table (:func:`wag.filter.steps.step_table`) of ``drive``, the drive of
        the frames stepped, then the truth, the stages' columns, ``frame`` and ``dropped``, and
        a camera drive's :data:`HEADING_COLUMNS` (module doc)."""
        body = drive.odometry_body
        odo = drive.odometry_xy if body is None else map_frame(body, self._turns(drive))
        steps = step_table(self.records, odo, self.sim_s, self.true_sim, self.true_rank)
        if truth is not None:
            steps["truth_x"], steps["truth_y"] = truth[:, 0], truth[:, 1]
        n = len(self.records)
        for c in STAGE_COLUMNS:
            steps[c] = self.stages[c][:n]
        steps["frame"] = np.asarray(self.frames, dtype=np.int64)
        steps["dropped"] = np.asarray(self.dropped, dtype=np.int64)
        if body is not None:
            for c, values in heading_columns(self.records, body).items():
                steps[c] = values
        return steps

    def _turns(self, drive: Drive) -> np.ndarray:
        """``(T,)`` headings that turn a camera drive's body-frame odometry into the map's frame:
        the true ones, else the estimates (module doc)."""
        if drive.true_heading_deg is not None:
            return np.asarray(drive.true_heading_deg, dtype=np.float64)
        return np.array([_nan_if_none(r.estimate_heading_deg) for r in self.records])


def map_frame(body: np.ndarray, heading_deg: np.ndarray) -> np.ndarray:
    """``(T - 1, 2)`` east/north moves of ``(T - 1, 3)`` body-frame rows (forward, left, yaw
    change), each turned by the heading at its start (forward ``(sin, cos)``, left ``(-cos,
    sin)`` of the heading, degrees clockwise from north)."""
    odo = np.asarray(body, dtype=np.float64)
    th = np.radians(np.asarray(heading_deg, dtype=np.float64)[: len(odo)])
    fwd, left = odo[:, 0], odo[:, 1]
    return np.stack([fwd * np.sin(th) - left * np.cos(th), fwd * np.cos(th) + left * np.sin(th)], 1)


def heading_columns(records: list[Any], body: np.ndarray) -> dict[str, np.ndarray]:
    """:data:`HEADING_COLUMNS` of a camera drive's step records and its body-frame odometry
    (NaN where unknown: no truth, the first step's yaw)."""
    return {
        "truth_heading_deg": np.array([_nan_if_none(r.truth_heading_deg) for r in records]),
        "estimate_heading_deg": np.array([_nan_if_none(r.estimate_heading_deg) for r in records]),
        "heading_error_deg": np.array(
            [float(r.metrics.get("heading_error_deg", np.nan)) for r in records]
        ),
        "heading_spread_deg": np.array([_nan_if_none(r.heading_spread_deg) for r in records]),
        "odometry_yaw_deg": np.r_[np.nan, np.asarray(body, dtype=np.float64)[:, 2]],
    }


def _nan_if_none(v: Any) -> float:
    return float("nan") if v is None else float(v)


def check_drive_fits(drive: Drive, pose: bool) -> None:
    """A :class:`UserError` unless the drive's odometry is the localiser's kind: body-frame for
    a camera localiser (``pose``), east/north for a panorama one."""
    if pose and drive.odometry_body is None:
        raise UserError(
            f"drive {drive.folder} has east/north odometry (a panorama drive), but the "
            "localiser's network is a pose network (a camera's): localise a camera drive "
            "(`wag world export-drive ROUTE DIR --camera fov90`), or use a panorama network's "
            "tile database"
        )
    if not pose and drive.odometry_body is not None:
        raise UserError(
            f"drive {drive.folder} has body-frame odometry (forward_m,left_m,dyaw_deg: a "
            "camera drive), but the tile database is a panorama network's: use a pose "
            "network's tile database (e.g. `wag embed WORLD rewag-fov90 --out TILES.npz`)"
        )


def _drive_bar(drive: Drive, n: int) -> Any:
    """The drive's progress bar, one step a tick."""
    from tqdm.auto import tqdm

    return tqdm(total=n, desc=f"localize {drive.name}", unit="step")


def _show(bar: Any, est: Any, dropped: int = 0) -> None:
    """Tick ``bar`` for a step (and the frames dropped before it), with its error (when known),
    spread and convergence."""
    bar.update(1 + dropped)
    err = est.record.metrics.get("error_m")
    note = f"spread {est.spread_m:.0f} m" + (" converged" if est.converged else "")
    bar.set_postfix_str((f"error {err:.0f} m, " if err is not None else "") + note)


def _read_images(
    drive: Drive,
    loc: Localizer,
    ts: Any,
    decode_hw: tuple[int, int],
    prepare: bool,
    stages: dict[str, np.ndarray],
    slots: Any = None,
) -> tuple[list[np.ndarray], list[np.ndarray | None]]:
    """The drive's images of rows ``ts``, decoded no larger than ``decode_hw``, and with
    ``prepare`` the network's input of each (else ``None``s); a :class:`UserError` naming the
    image that cannot be one. Their seconds go to ``stages`` at the steps ``slots`` (default
    ``ts``)."""
    heading = drive.heading_deg
    images, prepared = [], []
    for t, k in zip(ts, ts if slots is None else slots, strict=True):
        t0 = time.perf_counter()
        images.append(read_image(drive.images[t], drive.where(t), decode_hw))
        t1 = time.perf_counter()
        h = None if heading is None else float(heading[t])
        try:
            prepared.append(loc.prepare(images[-1], h) if prepare else None)
        except ValueError as exc:
            raise UserError(f"{drive.where(t)}image {_short(drive, t)}: {exc}") from None
        stages["t_decode_s"][k] = t1 - t0
        stages["t_prepare_s"][k] = time.perf_counter() - t1
    return images, prepared


def _short(drive: Drive, t: int) -> str:
    """An image's name in an error: a file's name, a bag message's."""
    src = drive.images[t]
    return src.name if isinstance(src, Path) else image_name(src)


def _embed(
    loc: Localizer, prepared: list[Any], ts: range, stages: dict[str, np.ndarray]
) -> np.ndarray:
    """The embeddings of a batch's prepared images; the batch's seconds shared out among its
    steps in ``stages``."""
    t0 = time.perf_counter()
    queries = loc.embed(np.stack(prepared))
    stages["t_embed_s"][list(ts)] = (time.perf_counter() - t0) / len(ts)
    return queries


def _step(
    loc: Localizer,
    drive: Drive,
    t: int,
    k: int,
    image: np.ndarray,
    prepared: np.ndarray | None,
    query: np.ndarray | None,
    odo: np.ndarray | None,
    sigma: float | None,
    truth: np.ndarray | None,
    views: bool,
    stages: dict[str, np.ndarray],
) -> Any:
    """Step ``k`` of the run, frame ``t`` of the drive: ``loc`` stepped with the panorama itself
    (``query`` ``None``) or with its ready embedding ``query`` (``prepared`` shown as the
    panorama), the odometry ``odo`` since the frame stepped before and its noise ``sigma``
    (``None``: the configured); the step's own seconds go to ``stages``."""
    extra = {"panorama_view": view_image(image)} if views else {}
    true_xy = None if truth is None else truth[t]
    th = drive.true_heading_deg
    kw = {"truth_xy": true_xy, "extra": extra, "truth_heading_deg": None if th is None else th[t]}
    kw["odometry_sigma_m"] = sigma
    if query is None:
        h = None if drive.heading_deg is None else float(drive.heading_deg[t])
        try:
            est = loc.step(image, odometry=odo, heading_deg=h, **kw)
        except ValueError as exc:  # an image the localiser cannot take (its size)
            raise UserError(f"{drive.where(t)}image {_short(drive, t)}: {exc}") from None
        stages["t_prepare_s"][k] = est.timing_s["prepare"]
        stages["t_embed_s"][k] = est.timing_s["embed"]
    else:
        extra["panorama"] = prepared
        est = loc.step(embedding=query, odometry=odo, **kw)
    stages["t_callbacks_s"][k] = est.timing_s["callbacks"]
    return est


def _summary(
    drive: Drive,
    loc: Localizer,
    steps: Any,
    has_truth: bool,
    t_loop: float,
    paths: dict[str, Path],
    extra: dict[str, Any] | None,
) -> dict[str, Any]:
    last = steps.iloc[-1]
    metrics: dict[str, Any] = {
        "n_steps": len(steps),
        "final_estimate_xy": [float(last["estimate_x"]), float(last["estimate_y"])],
        "final_spread_m": float(last["spread_m"]),
    }
    if "estimate_heading_deg" in steps:
        metrics["final_heading_deg"] = float(last["estimate_heading_deg"])
        metrics["final_heading_spread_deg"] = float(last["heading_spread_deg"])
    if loc.frame is not None:
        xy = np.array([[last["estimate_x"], last["estimate_y"]]], dtype=np.float64)
        metrics["final_estimate_latlon"] = [float(v) for v in loc.frame.latlon_of_xy(xy)[0]]
    if has_truth:
        metrics.update(run_metrics(steps, loc.grid.tile_m))
    timing_cols = ["t_similarity_s", "t_filter_s", *STAGE_COLUMNS]
    return {
        "drive": str(drive.folder),
        "drive_meta": drive.meta,
        "experiment": loc.meta.get("experiment"),
        "system": loc.meta.get("system"),
        "seed": loc.meta.get("seed"),
        "config": loc.conf,
        "prior": loc.prior.spec(),
        **({} if loc.camera is None else {"camera": loc.camera.name}),
        "metrics": metrics,
        "tile_database": loc.meta.get("tile_database"),
        "measurement": loc.meta.get("measurement"),
        "timings_s": {
            "loop": t_loop,
            **{f"{c[2:-2]}_per_step_median": float(np.median(steps[c])) for c in timing_cols},
        },
        "versions": versions(),
        "outputs": {k: str(p) for k, p in paths.items()},
        **(extra or {}),
    }


def _commit(
    paths: dict[str, Path], steps: Any, summary: dict[str, Any], out_bag: EstimateBag | None = None
) -> None:
    """Table, then the recording and the MCAP moved into place (when ``paths`` names them), then
    the summary (the old one removed first, so a half-moved set has no summary)."""
    paths["summary"].unlink(missing_ok=True)
    with atomic_path(paths["table"]) as tmp:
        steps.to_parquet(tmp, index=False)
    if "rrd" in paths and partial_path(paths["rrd"]).exists():
        os.replace(partial_path(paths["rrd"]), paths["rrd"])
    if out_bag is not None:
        out_bag.commit()
    outputs = [k for k in ("table", "rrd", "mcap") if k in paths and paths[k].exists()]
    summary["output_bytes"] = {k: paths[k].stat().st_size for k in outputs}
    write_json(paths["summary"], summary)
