"""One localization run: the particle filter (or the grid filter) over a route, fed by a tile
database and one query embedding per step (no file I/O; :mod:`wag.experiments.runner` does that).

Each step is the one the online localiser takes (:class:`wag.filter.tracker.Tracker`): the
similarity ``s_t = E_tiles q_t`` (one GEMV over the whole database), then the filter's step:
predict with the odometry from ``t-1`` to ``t`` (none at ``t = 0``), weight with the measurement
model, estimate (weighted mean), resample. The per-step table comes from the filter's own
per-step metrics (:func:`wag.filter.metrics.table`) plus the similarity timings
(:func:`wag.filter.steps.step_table`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from wag.filter.pose_motion import map_displacement
from wag.filter.record import StepCallback, summary_record
from wag.filter.steps import step_table
from wag.filter.tracker import StepOutcome, Tracker, init_filter, make_filter
from wag.geo import TileGrid


@dataclass
class RunInputs:
    """What a run consumes apart from its seed-dependent draws.

    Attributes:
        grid: the tile grid of the world.
        truth_xy: ``(T, 2)`` float64 true positions along the route, east/north metres.
        tiles: a :class:`wag.tiles.similarity.TileEmbeddings` over ``grid`` (flat tile order);
            anything with ``similarity(q: (D,)) -> (n_tiles,) float32``.
        queries: ``(T, D)`` float32 L2-normalised query (panorama) embeddings, one per step.
        measurement: the filter's measurement model (``GaussianModel`` or ``ExponentialModel``).
        provenance: facts recorded in the summary (world version, checkpoint sha256, fitted
            parameters, cache paths, preparation timings).
        panorama: optional ``step -> (H, W, 3) uint8`` query panorama (for the Rerun log).
        map_image: optional ``(H, W, 3) uint8`` north-up map of the grid extent, or a callable
            returning it (for the Rerun log).
        panorama_view: optional ``step -> (H, W, 3) uint8`` larger render of the query's view,
            for people (for the Rerun log).
        fine: the coarse-to-fine stage (:class:`wag.filter.tracker.FineStage`) or ``None``.
        fine_queries: ``(T, D)`` float32 query embeddings of the fine stage's network (with
            ``fine``).
        max_index: ``max(s)`` from this index (:class:`wag.tiles.maxsearch.MaxIndex` over
            ``tiles``) instead of the full pass, or ``None`` (exact).
        truth_heading_deg: ``(T,)`` true heading of the camera (degrees clockwise from north)
            in a camera experiment, else ``None``: the pose filter's truth, and the heading of
            its body-frame odometry.
        reported_xy: ``(T, 2)`` the positions the odometry integrates when they are not the
            truth (a kidnapped drive, :mod:`wag.world.kidnap`: the jump taken out), else
            ``None`` (the odometry follows ``truth_xy``).
    """

    grid: TileGrid
    truth_xy: np.ndarray
    tiles: Any
    queries: np.ndarray
    measurement: Any
    provenance: dict[str, Any] = field(default_factory=dict)
    panorama: Callable[[int], np.ndarray] | None = None
    map_image: Any = None
    panorama_view: Callable[[int], np.ndarray] | None = None
    fine: Any = None
    fine_queries: np.ndarray | None = None
    max_index: Any = None
    truth_heading_deg: np.ndarray | None = None
    reported_xy: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.truth_xy)
        if t.ndim != 2 or t.shape[1] != 2 or len(t) < 2:
            raise ValueError(f"truth_xy must be (T, 2) with T >= 2; got shape {t.shape}")
        if self.queries.ndim != 2 or len(self.queries) != len(t):
            raise ValueError(
                f"queries must be (T, D) with T = {len(t)} route points; "
                f"got shape {self.queries.shape}"
            )
        if self.fine is not None and (
            self.fine_queries is None or len(self.fine_queries) != len(t)
        ):
            raise ValueError(f"a fine stage needs fine_queries, one per route point ({len(t)})")

    def truncated(self, max_steps: int | None) -> RunInputs:
        """The first ``max_steps`` route points (all when ``None``)."""
        if max_steps is None or max_steps >= len(self.truth_xy):
            return self
        return RunInputs(
            self.grid,
            self.truth_xy[:max_steps],
            self.tiles,
            self.queries[:max_steps],
            self.measurement,
            self.provenance,
            self.panorama,
            self.map_image,
            self.panorama_view,
            self.fine,
            None if self.fine_queries is None else self.fine_queries[:max_steps],
            self.max_index,
            None if self.truth_heading_deg is None else self.truth_heading_deg[:max_steps],
            None if self.reported_xy is None else self.reported_xy[:max_steps],
        )


def track_route(
    inputs: RunInputs,
    odometry_xy: np.ndarray,
    init: dict[str, Any],
    conf: dict[str, Any],
    rng: np.random.Generator,
    callbacks: Sequence[StepCallback] = (),
    meta: dict[str, Any] | None = None,
    progress: bool = False,
    panoramas: bool = False,
) -> pd.DataFrame:
    """Run the filter over the route; return the per-step table
    (:data:`wag.filter.steps.STEP_COLUMNS`).

    Each step is :meth:`wag.filter.tracker.Tracker.step`, the step the online
    :class:`wag.localizer.Localizer` takes too.

    Args:
        inputs: grid, truth, tile database, query embeddings and measurement model.
        odometry_xy: ``(T - 1, 2)`` float64 noisy displacements between consecutive route points.
        init: ``{"kind": "gaussian", "mean_xy": (2,), "sigma_m": float}``,
            ``{"kind": "exact", "xy": (2,)}`` or ``{"kind": "uniform"}`` (the whole grid).
        conf: the run configuration (:func:`wag.system.presets.make_config`).
        rng: the filter's generator (the grid filter draws nothing).
        callbacks: step callbacks (e.g. the Rerun logger).
        meta: what the callbacks' ``start`` receives (merged over the filter's own facts).
        progress: show a tqdm bar over steps.
        panoramas: put each step's query image in ``record.extra["panorama"]`` (needs
            ``inputs.panorama``; for the Rerun logger), and its larger view in
            ``record.extra["panorama_view"]`` when ``inputs.panorama_view`` is set.
    """
    truth = np.asarray(inputs.truth_xy, dtype=np.float64)
    pose = conf["system"].get("filter") == "pose"
    odometry_xy = _checked_odometry(odometry_xy, len(truth), 3 if pose else 2)
    n_bins = inputs.tiles.n_tiles // inputs.grid.n_tiles if pose else None
    filt = make_filter(inputs.grid, inputs.measurement, conf, rng, callbacks, n_bins)
    init_filter(filt, init)
    tracker = Tracker(filt, inputs.tiles, inputs.fine, inputs.max_index)
    extras = None
    if panoramas and inputs.panorama is not None:
        extras = _LazyExtras(inputs.panorama, len(truth), inputs.panorama_view)
    bar = None
    if progress:
        name = f"{conf['experiment']} {conf['system']['name']}"
        bar = tqdm(total=len(truth), desc=name, unit="step", leave=False)
    outcomes = _track(tracker, inputs, odometry_xy, truth, extras, bar, meta)
    frame = step_table(
        [o.record for o in outcomes],
        odometry_xy if not pose else map_frame_odometry(odometry_xy, inputs.truth_heading_deg),
        [o.similarity_s for o in outcomes],
        [o.true_similarity for o in outcomes],
        [o.true_rank for o in outcomes],
        [(o.fine_on, o.gate_mass, o.fine_s) for o in outcomes],
        [o.max_gap for o in outcomes],
    )
    frame["truth_x"], frame["truth_y"] = truth[:, 0], truth[:, 1]
    if pose:
        frame = heading_columns(frame, [o.record for o in outcomes], odometry_xy)
    return frame


#: The per-step table's columns of a pose filter's run, after :data:`wag.filter.steps.STEP_COLUMNS`
#: (degrees; ``odometry_yaw_deg`` is the noisy yaw change that led to the step, NaN at step 0).
HEADING_COLUMNS = (
    "truth_heading_deg",
    "estimate_heading_deg",
    "heading_error_deg",
    "heading_spread_deg",
    "odometry_yaw_deg",
)


def heading_columns(frame: pd.DataFrame, records: Sequence[Any], odometry: np.ndarray) -> Any:
    """``frame`` with :data:`HEADING_COLUMNS` from a pose filter's records and its ``(T - 1,
    3)`` body-frame odometry."""
    nan = float("nan")

    def col(name: str) -> np.ndarray:
        return np.array([nan if getattr(r, name) is None else getattr(r, name) for r in records])

    frame = frame.copy()
    frame["truth_heading_deg"] = col("truth_heading_deg")
    frame["estimate_heading_deg"] = col("estimate_heading_deg")
    frame["heading_error_deg"] = [r.metrics.get("heading_error_deg", nan) for r in records]
    frame["heading_spread_deg"] = col("heading_spread_deg")
    frame["odometry_yaw_deg"] = np.r_[nan, np.asarray(odometry, dtype=np.float64)[:, 2]]
    return frame


def map_frame_odometry(odometry: np.ndarray, heading_deg: np.ndarray | None) -> np.ndarray:
    """``(T - 1, 2)`` east/north displacements of ``(T - 1, 3)`` body-frame odometry rows
    (forward, left, yaw change) turned by the true heading of each step's start: the per-step
    table's ``odometry_x/y``, comparable with a planar run's."""
    odo = np.asarray(odometry, dtype=np.float64)
    if heading_deg is None:
        raise ValueError("a pose run's table needs the true headings (RunInputs.truth_heading_deg)")
    return map_displacement(odo, np.asarray(heading_deg, dtype=np.float64)[: len(odo)])


def _checked_odometry(odometry_xy: np.ndarray, n_steps: int, dim: int = 2) -> np.ndarray:
    """``odometry_xy`` as float64, which must be ``(n_steps - 1, dim)`` (2: east/north; 3: a pose
    filter's forward, left and yaw change)."""
    odometry_xy = np.asarray(odometry_xy, dtype=np.float64)
    if odometry_xy.shape != (n_steps - 1, dim):
        raise ValueError(
            f"odometry_xy must be (T - 1, {dim}) = ({n_steps - 1}, {dim}); got {odometry_xy.shape}"
        )
    return odometry_xy


def _track(
    tracker: Tracker,
    inputs: RunInputs,
    odometry_xy: np.ndarray,
    truth: np.ndarray,
    extras: Sequence | None,
    bar: Any,
    meta: dict[str, Any] | None,
) -> list[StepOutcome]:
    """Every step of the route through ``tracker`` (each record reduced to its summary); the
    tracker's callbacks and the bar are closed whatever happens, the callbacks told the error."""
    fine_q = inputs.fine_queries if inputs.fine is not None else None
    heading = inputs.truth_heading_deg if getattr(tracker.filter, "n_bins", None) else None
    outcomes: list[StepOutcome] = []
    error: BaseException | None = None
    try:
        tracker.start({"n_steps": len(truth), **(meta or {})})
        for t in range(len(truth)):
            out = tracker.step(
                inputs.queries[t],
                None if t == 0 else odometry_xy[t - 1],
                truth[t],
                extras[t] if extras is not None else None,
                None if fine_q is None else fine_q[t],
                None if heading is None else float(heading[t]),
            )
            out.record = summary_record(out.record)
            outcomes.append(out)
            if bar is not None:
                bar.update(1)
    except BaseException as exc:
        error = exc
        raise
    finally:
        tracker.close(error)
        if bar is not None:
            bar.close()
    return outcomes


class CloudKeeper:
    """Step callback keeping a uniform subsample of the particle cloud (and its normalised
    log-weights) at chosen steps, e.g. the first and the last (the paper's Figs. initial_gauss
    and exp_pf). Its own generator: it never touches the filter's draws.

    After the run, ``clouds[t] = {"xy": (n, 2) float32, "log_weights": (n,) float64}``. For a
    grid filter's records (``"posterior"`` in ``record.extra``) the cloud is a weighted draw of
    ``n`` cell points (equal log-weights ``-log n``: a draw of the posterior, since a uniform
    subsample of a million cells would miss a concentrated one), and ``clouds[t]["posterior"]``
    keeps the ``(rows, cols)`` float32 posterior image.
    """

    def __init__(self, steps: Sequence[int], n: int, rng: np.random.Generator) -> None:
        self.steps = {int(t) for t in steps}
        self.n = int(n)
        self.rng = rng
        self.clouds: dict[int, dict[str, np.ndarray]] = {}

    def start(self, meta: dict[str, Any]) -> None:
        self.clouds = {}

    def step(self, record: Any) -> None:
        if record.step not in self.steps:
            return
        n = len(record.particles_xy)
        posterior = record.extra.get("posterior")
        if posterior is not None:
            w = np.asarray(posterior, dtype=np.float64).reshape(-1)
            idx = np.sort(self.rng.choice(n, self.n, p=w / w.sum()))
            self.clouds[int(record.step)] = {
                "xy": np.array(record.particles_xy[idx], dtype=np.float32),
                "log_weights": np.full(self.n, -np.log(self.n)),
                "posterior": np.array(posterior, dtype=np.float32),
            }
            return
        idx = np.sort(self.rng.choice(n, self.n, replace=False)) if n > self.n else np.arange(n)
        self.clouds[int(record.step)] = {
            "xy": np.array(record.particles_xy[idx], dtype=np.float32),
            "log_weights": np.array(record.log_weights[idx], dtype=np.float64),
        }

    def close(self, error: BaseException | None) -> None:
        pass


class _LazyExtras(Sequence):
    """``extras[t] -> {"panorama": panorama(t)}`` (and ``"panorama_view": view(t)``), rendered
    (or read) only when the filter asks."""

    def __init__(
        self,
        panorama: Callable[[int], np.ndarray],
        n: int,
        view: Callable[[int], np.ndarray] | None = None,
    ) -> None:
        self._panorama, self._n, self._view = panorama, n, view

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, t: int) -> dict[str, Any]:  # type: ignore[override]
        out = {"panorama": self._panorama(int(t))}
        if self._view is not None:
            out["panorama_view"] = self._view(int(t))
        return out
