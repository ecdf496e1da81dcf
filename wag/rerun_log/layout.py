"""What a recording holds and how it looks: entity names, colour ramps, per-step levels, the
default blueprint (see :mod:`wag.rerun_log` for the layout and the view frame)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import rerun.blueprint as rrb

from wag.filter import metrics as fm
from wag.filter.heading import heading_difference_deg
from wag.filter.record import StepRecord
from wag.geo import TileGrid

#: Application id of every recording the project writes.
APPLICATION_ID = "wag"
#: Particles logged per step unless ``full_cloud`` is set.
DEFAULT_SUBSAMPLE = 10_000
#: Longest side of the logged map image, pixels.
MAP_MAX_PX = 4096
#: Scalar series logged under ``metrics/``.
METRICS = ("error_m", "rms_to_truth_m", "spread_m", "ess", "max_similarity")
#: Scalar series a pose filter's run adds (:mod:`wag.rerun_log.pose`), degrees: the estimate's
#: heading error ``|wrap(estimate - truth)|`` (with a true heading) and the particles' circular
#: spread ``sqrt(-2 ln R)``.
POSE_METRICS = ("heading_error_deg", "heading_spread_deg")
#: Distances also logged as ``metrics/log10/<name>`` = log10(metres): Rerun 0.41's plots have no
#: logarithmic axis (``ScalarAxis`` holds only a range and a zoom lock), and on a linear axis
#: everything after convergence (tens of metres, after kilometres) is a flat line at zero.
LOG_METRICS = ("error_m", "rms_to_truth_m", "spread_m")
#: Distances below this are logged as it in the log10 series (log10 of 0 is -inf; a metre is
#: far below a 60 m tile, and the linear series keep the exact values), metres.
LOG_FLOOR_M = 1.0
#: Longest side of the logged grid-filter posterior image, pixels (cells are summed in blocks).
POSTERIOR_MAX_PX = 512
#: Entities logged at every step (``ground/panorama`` (the network's input),
#: ``ground/panorama_view`` (a larger render of the same view, for people) and
#: ``world/similarity`` only when the record carries them, the truth entities and the log10
#: series of the truth metrics only when truth is known; a grid filter's run logs
#: ``world/posterior`` instead of ``world/particles``).
STEP_ENTITIES = (
    "world/particles",
    "world/posterior",
    "world/truth",
    "world/estimate",
    "world/true_path",
    "world/estimate_path",
    "world/similarity",
    "ground/panorama",
    "ground/panorama_view",
    *(f"metrics/{m}" for m in METRICS),
    *(f"metrics/log10/{m}" for m in LOG_METRICS),
)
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
PARTICLE_COLORS = _ramp(
    [(13, 8, 135), (126, 3, 168), (204, 71, 120), (248, 149, 64), (240, 249, 33)]
)
#: Similarity, RGBA: transparent at level 0 (the step's mean and below), then violet -> red ->
#: pale yellow (inferno-like) growing opaque towards the step's maximum, so the map shows through.
HEAT_COLORS = np.concatenate(
    [
        _ramp([(87, 16, 110), (87, 16, 110), (188, 55, 84), (249, 142, 9), (252, 255, 164)]),
        np.round(np.linspace(0.0, 230.0, 256)).astype(np.uint8)[:, None],
    ],
    axis=1,
)


#: Grid posterior, RGBA: the particles' ramp, transparent at level 0 (mass
#: :data:`WEIGHT_SPAN_NATS` or more below the step's best cell), growing opaque towards the best.
POSTERIOR_COLORS = np.concatenate(
    [PARTICLE_COLORS, np.round(np.linspace(0.0, 220.0, 256)).astype(np.uint8)[:, None]], axis=1
)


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
    below the step's mean, rising linearly to 255 at its maximum (NaN -> 0; all zeros when the
    maximum is the mean)."""
    s = np.asarray(similarity, dtype=np.float32)
    if s.shape != (grid.n_tiles,):
        raise ValueError(
            f"StepRecord.similarity must have shape ({grid.n_tiles},) for the "
            f"{grid.rows} x {grid.cols} grid; got {s.shape}"
        )
    finite = np.isfinite(s)
    s = s if finite.all() else np.where(finite, s, -np.inf)
    lo, hi = float(np.mean(s[finite], dtype=np.float64)) if finite.any() else 0.0, float(s.max())
    if not hi > lo:
        return np.zeros((grid.rows, grid.cols), dtype=np.uint8)
    return (
        np.round(np.clip((s - lo) * (255.0 / (hi - lo)), 0.0, 255.0))
        .astype(np.uint8)
        .reshape(grid.rows, grid.cols)
    )


def fine_levels(similarities: np.ndarray) -> np.ndarray:
    """``(K,)`` uint8 heat level of each crop of a fine lattice (:mod:`wag.filter.fine`): 0 at
    the lattice's least similar crop, 255 at its most similar (all 0 when they are equal)."""
    s = np.asarray(similarities, dtype=np.float64).ravel()
    lo, hi = float(s.min()), float(s.max())
    if not hi > lo:
        return np.zeros(s.shape, dtype=np.uint8)
    return np.round((s - lo) * (255.0 / (hi - lo))).astype(np.uint8)


def posterior_block(shape: tuple[int, int], max_px: int = POSTERIOR_MAX_PX) -> int:
    """Cells per side of one pixel of the logged posterior image: the smallest whole number that
    brings the longer side of a ``(rows, cols)`` posterior to at most ``max_px``."""
    return max(1, -(-max(shape) // int(max_px)))


def posterior_image(posterior: np.ndarray, block: int) -> np.ndarray:
    """``(ceil(rows / block), ceil(cols / block))`` float64: the posterior mass of each
    ``block x block`` group of cells (the last groups hold what is left), north-up."""
    p = np.asarray(posterior, dtype=np.float64)
    if block == 1:
        return p.copy()
    # strided slices added up (a reshape-and-sum reduces over a short inner axis: 4 x slower)
    cols = p[:, 0::block].copy()
    for k in range(1, block):
        part = p[:, k::block]
        cols[:, : part.shape[1]] += part
    out = cols[0::block].copy()
    for k in range(1, block):
        part = cols[k::block]
        out[: part.shape[0]] += part
    return out


def posterior_levels(image: np.ndarray) -> np.ndarray:
    """uint8 colour level of each pixel of a posterior image, as :func:`weight_levels` (255 for
    the heaviest, 0 for :data:`WEIGHT_SPAN_NATS` or more below it, and for no mass)."""
    with np.errstate(divide="ignore"):
        return weight_levels(np.log(np.asarray(image, dtype=np.float64)))


def step_scalars(record: StepRecord) -> dict[str, float]:
    """The ``metrics/*`` scalars of one step (keys from :data:`METRICS`, distances in metres).

    Taken from ``record.metrics`` (the filter fills it), completed with :mod:`wag.filter.metrics`
    for records that lack them. Truth metrics are left out without a truth, ``max_similarity``
    without a similarity. A pose filter's record (with ``headings_deg``) adds the
    :data:`POSE_METRICS` (degrees): ``heading_spread_deg`` always, ``heading_error_deg`` with a
    true heading. A filter with recovery (:mod:`wag.filter.recovery`) adds ``lost`` (the lost
    score) and ``injected`` (particles put in by sensor resetting).
    """
    out = {k: float(v) for k, v in record.metrics.items() if k in METRICS + POSE_METRICS}
    out["ess"] = float(record.ess)
    if record.lost is not None:
        out["lost"], out["injected"] = float(record.lost), float(record.injected)
    out |= _heading_scalars(record, out)
    if "spread_m" not in out:
        out["spread_m"] = fm.spread_m(record.particles_xy, record.log_weights, record.estimate_xy)
    if record.truth_xy is not None:
        if "error_m" not in out:
            out["error_m"] = fm.error_m(record.estimate_xy, record.truth_xy)
        if "rms_to_truth_m" not in out:
            out["rms_to_truth_m"] = fm.rms_to_truth_m(
                record.particles_xy, record.log_weights, record.truth_xy
            )
    if record.similarity is not None and "max_similarity" not in out:
        out["max_similarity"] = float(np.nanmax(record.similarity))
    return out


def _heading_scalars(record: StepRecord, have: dict[str, float]) -> dict[str, float]:
    """The :data:`POSE_METRICS` of a pose record missing from ``have`` (none for a planar one)."""
    if record.headings_deg is None or record.estimate_heading_deg is None:
        return {}
    out = {}
    if "heading_spread_deg" not in have and record.heading_spread_deg is not None:
        out["heading_spread_deg"] = float(record.heading_spread_deg)
    if "heading_error_deg" not in have and record.truth_heading_deg is not None:
        err = heading_difference_deg(record.estimate_heading_deg, record.truth_heading_deg)
        out["heading_error_deg"] = abs(float(err))
    return out


def log10_scalars(scalars: dict[str, float]) -> dict[str, float]:
    """``{"log10/<name>": log10(max(metres, LOG_FLOOR_M))}`` for the :data:`LOG_METRICS` in
    ``scalars`` (the output of :func:`step_scalars`)."""
    return {
        f"log10/{k}": float(np.log10(max(scalars[k], LOG_FLOOR_M)))
        for k in LOG_METRICS
        if k in scalars
    }


def jpeg_bytes(
    image: np.ndarray, quality: int, max_px: int | None = None
) -> tuple[bytes, tuple[int, int]]:
    """JPEG bytes of an ``(H, W, 3)`` uint8 image, shrunk (box filter) to at most ``max_px`` a
    side; returns ``(bytes, (width_px, height_px))`` of the encoded image."""
    from PIL import Image

    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise ValueError(
            f"expected an (H, W, 3) uint8 image; got shape {arr.shape} dtype {arr.dtype}"
        )
    img = Image.fromarray(arr)
    if max_px is not None and max(img.size) > max_px:
        f = max_px / max(img.size)
        size = (max(1, round(img.width * f)), max(1, round(img.height * f)))
        if int(1 / f) >= 2:  # integer box reduction first: much faster than a big resize
            img = img.reduce(int(1 / f))
        if img.size != size:
            img = img.resize(size, Image.Resampling.BOX)
    buf = io.BytesIO()
    img.save(buf, format="JPEG", quality=quality)
    return buf.getvalue(), img.size


_MAP_CACHE: dict[tuple[str, tuple[int, ...], int, int], tuple[bytes, tuple[int, int]]] = {}


def clear_map_cache() -> None:
    """Forget the encoded maps, as in a fresh process (benchmarks measure the first encoding)."""
    _MAP_CACHE.clear()


def map_jpeg(image: np.ndarray, quality: int, max_px: int) -> tuple[bytes, tuple[int, int]]:
    """:func:`jpeg_bytes` of the map, cached in the process by content (SHA-1), so the runs of
    one experiment (every system and seed over the same world) encode it once."""
    import hashlib

    arr = np.ascontiguousarray(image)
    key = (hashlib.sha1(arr.data).hexdigest(), arr.shape, int(quality), int(max_px))
    if key not in _MAP_CACHE:
        if len(_MAP_CACHE) >= 4:
            _MAP_CACHE.pop(next(iter(_MAP_CACHE)))
        _MAP_CACHE[key] = jpeg_bytes(arr, quality, max_px)
    return _MAP_CACHE[key]


def default_blueprint(grid: TileGrid | None = None, *, camera: bool = False) -> rrb.Blueprint:
    """The layout shipped in every file: the map (particles, paths, heat map) on the left; on the
    right the step's panorama as people see it (the network's small input, the configuration and
    the status in other tabs), the distances in log10 of metres (linear in a tab), the ESS and
    the maximum similarity; ``step`` time.

    ``camera``: a run with a pinhole camera (:mod:`wag.rerun_log.pose`): the top right shows the
    camera's perspective image (``ground/panorama``, the network's input) beside the map, next to
    the larger 360-degree render (``ground/panorama_view``; the configuration and the status in
    its tabs), and a plot of the heading error and spread (degrees) comes under the distances."""
    bounds, overrides = None, {}
    if grid is not None:
        bounds = rrb.VisualBounds2D(x_range=[0.0, grid.width_m], y_range=[0.0, grid.height_m])
        if (
            max(grid.rows, grid.cols) > 64
        ):  # 256 x 256 lines hide the map: off by default, a click away
            overrides["world/grid"] = rrb.EntityBehavior(visible=False)
    texts = (
        rrb.TextDocumentView(name="config", origin="config"),
        rrb.TextDocumentView(name="status", origin="status"),
    )
    view = rrb.Spatial2DView(name="panorama", origin="ground", contents=["ground/panorama_view"])
    small = rrb.Spatial2DView(
        name="camera" if camera else "network input", origin="ground", contents=["ground/panorama"]
    )
    top = rrb.Horizontal(small, rrb.Tabs(view, *texts)) if camera else rrb.Tabs(view, small, *texts)
    plots = _metric_views(camera)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(
                name="map", origin="world", visual_bounds=bounds, overrides=overrides
            ),
            rrb.Vertical(top, *plots, row_shares=[2, 2, 1, 1, 1][: 1 + len(plots)]),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="step", state="collapsed"),
    )


def _metric_views(camera: bool) -> list[Any]:
    """The plots of the right column: distances (log10, linear in a tab), the heading error and
    spread (``camera``), the ESS and the maximum similarity."""
    distances = rrb.Tabs(
        rrb.TimeSeriesView(
            name=LOG_VIEW_NAME,
            origin="metrics",
            contents=[f"metrics/log10/{m}" for m in LOG_METRICS],
        ),
        rrb.TimeSeriesView(
            name="distances (m)",
            origin="metrics",
            contents=[f"metrics/{m}" for m in LOG_METRICS],
        ),
    )
    heading = rrb.TimeSeriesView(
        name="heading error and spread (deg)",
        origin="metrics",
        contents=[f"metrics/{m}" for m in POSE_METRICS],
    )
    return [
        distances,
        *([heading] if camera else []),
        rrb.Tabs(  # the lost score of a filter with recovery (wag.filter.recovery) beside it
            rrb.TimeSeriesView(
                name="effective sample size", origin="metrics", contents=["metrics/ess"]
            ),
            rrb.TimeSeriesView(
                name="lost score", origin="metrics", contents=["metrics/lost", "metrics/injected"]
            ),
        ),
        rrb.TimeSeriesView(
            name="max similarity", origin="metrics", contents=["metrics/max_similarity"]
        ),
    ]


SERIES_STYLE = {  # name, colour
    "error_m": ("error to truth (m)", (230, 60, 60)),
    "rms_to_truth_m": ("RMS particle distance to truth (m)", (60, 130, 230)),
    "spread_m": ("particle spread (m)", (120, 200, 90)),
    "ess": ("effective sample size", (230, 180, 40)),
    "max_similarity": ("max similarity", (190, 100, 220)),
}
#: A filter with recovery's series (:func:`step_scalars`).
RECOVERY_STYLE = {
    "lost": ("lost score (0 found, 1 lost)", (40, 160, 160)),
    "injected": ("particles injected", (160, 160, 40)),
}
SERIES_STYLE |= {
    f"log10/{k}": (f"log10 {SERIES_STYLE[k][0]}", SERIES_STYLE[k][1]) for k in LOG_METRICS
}
#: The pose runs' series (:data:`POSE_METRICS`), styled at their first step (a planar run's
#: recording holds none of them).
POSE_SERIES_STYLE = {
    "heading_error_deg": ("heading error (deg)", (230, 60, 60)),
    "heading_spread_deg": ("heading spread (deg)", (120, 200, 90)),
}
#: Title of the log10 distance plot: the axis reads in powers of ten of metres.
LOG_VIEW_NAME = "distances, log10 of metres (1 = 10 m, 2 = 100 m, 3 = 1 km)"


def jsonable(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
