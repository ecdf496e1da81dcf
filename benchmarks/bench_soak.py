"""Hours of driving through ``wag localize``: a 10,000-step synthetic drive (about three hours at
one image a second), run as fast as it goes and then for 20 minutes with ``--realtime``, with the
latency percentiles over time, the resident memory and the lost and recovered episodes
(issue 29, section 3 "Hours of driving").

Usage::

    .venv/bin/python benchmarks/bench_soak.py            # the full soak (see docs/benchmarks.md)
    .venv/bin/python benchmarks/bench_soak.py --quick    # 300 steps in Singapore, ~30 s
    .venv/bin/python benchmarks/bench_soak.py --realtime-min 0   # the fast run only
    .venv/bin/python benchmarks/bench_soak.py --publish-only     # soak.json into the docs again

The drive: :func:`wag.world.routes.drive` on a generated world (Chicago; ``--quick``: Singapore)
from a seeded start, a position every ``--spacing-m`` metres (10 m: one image a second at
``--speed`` 10 m/s, so 10,000 images are 2.8 hours), the experiment's odometry noise drawn from
a seeded generator (:func:`wag.world.routes.odometry`) and its initial distribution, written
once as a folder drive (:func:`wag.localizer.drive.write_drive`: PNG panoramas, ``drive.csv``,
``drive.json``) under ``--cache`` (default ``runs/bench/soak/cache``; not in git). The panoramas
are rendered through the route cache of the data root (:func:`wag.tiles.cache.route_panoramas`,
chunks of 25: an interrupted export resumes there), the folder is written beside its place and
renamed into it, so a folder that is there is whole and is reused. The tile database is what a
user of ``wag localize`` makes: ``wag embed WORLD trinomial --out TILES.npz`` (the shipped
network), cached there too.

The runs: ``python -m wag localize DRIVE --tiles TILES --no-rerun --batch 1 --system
wag-recover`` in a child process (``--batch 1``: each image embedded at its step, as a robot
does, so a step's latency is its own; ``wag-recover``: ``wag`` with the lost score and its
recovery, :mod:`wag.filter.recovery`, without which there are no episodes to count), once as
fast as it goes and once with ``--realtime SPEED`` on the drive truncated (``--steps``) to
``--realtime-min`` minutes of driving. While each runs, a thread samples the
child's resident set size (psutil) every ``--sample-s`` seconds, beside the step the child's
progress bar last showed.

The report (``soak.json`` and ``soak.md`` under ``--out``, default ``runs/bench/soak``, written
atomically; and the ``soak`` section of docs/benchmarks.md), per run, from the run's per-step
table (:mod:`wag.localizer.run`):

* the latency of a step: the sum of its stage columns :data:`STAGE_COLUMNS` (``t_metrics_s`` is
  inside ``t_callbacks_s``, so not added again), p50, p99 and max over the whole run and in
  windows of ``--window`` steps (1,000; ``--quick``: 100) so that drift shows;
* the resident memory after the first :data:`RSS_START_STEP` steps, at the end of the loop
  (the last sample before the progress bar reached the last step) and the max over the whole
  process, with the least-squares slope in MB per 1,000 steps over the samples between;
* lost episodes (:func:`lost_episodes`: the ``lost`` score above :data:`LOST_SCORE` for at
  least :data:`LOST_MIN_STEPS` consecutive steps) and how many were recovered (an error below
  :data:`RECOVERED_M` after the episode, before the next), or "n/a" where the table has no
  ``lost`` column;
* the frames dropped by ``--realtime`` (the summary's ``frames_dropped``, where it has one).

State: warm. The drive and the tile database are built (or found) before anything is timed;
each ``wag localize`` process starts cold (loads the network and the database: in its wall time,
not in any step's latency).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import report

#: The full soak's drive: images (about three hours at one a second).
FULL_STEPS = 10_000
#: ``--quick``'s drive.
QUICK_STEPS = 300
#: Metres between images; at :data:`SPEED_M_S`, one image a second.
SPACING_M = 10.0
SPEED_M_S = 10.0
#: Minutes of the ``--realtime`` run (full mode).
REALTIME_MIN = 20.0
#: Steps a latency window holds (full, quick).
WINDOW, QUICK_WINDOW = 1000, 100
#: The memory at the start is the first sample after this many steps.
RSS_START_STEP = 100
#: A lost episode: the ``lost`` score above this for at least LOST_MIN_STEPS steps in a row.
LOST_SCORE, LOST_MIN_STEPS = 0.5, 3
#: Recovered: an error below this (metres) after the episode.
RECOVERED_M = 60.0
#: The stage columns of the per-step table whose sum is a step's latency (those present).
STAGE_COLUMNS = (
    "t_decode_s",
    "t_prepare_s",
    "t_embed_s",
    "t_similarity_s",
    "t_fine_s",
    "t_filter_s",
    "t_callbacks_s",
)
#: The experiment (settings, odometry noise, initial distribution) of each world's drive.
EXPERIMENT = {"chicago": "chicago-c1", "singapore": "singapore"}
#: The system run by default (the lost score and its recovery), where the presets have it.
RECOVERING = "wag-recover"
#: Particles in ``--quick`` (the preset's 100,000 otherwise).
QUICK_PARTICLES = 20_000
#: ``wag localize``'s progress bar: ``localize NAME:  45%|####5     | 4500/10000 [...``.
_PROGRESS = re.compile(r"localize [^\r\n]*?(\d+)/(\d+) \[")


# ---------------------------------------------------------------------------------------------
# The drive and the tile database (built once, cached)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DriveSpec:
    """What names a soak drive: the world, the route's seed, its images and their spacing."""

    world: str
    world_seed: int
    seed: int
    n_images: int
    spacing_m: float
    size: tuple[int, int]

    @property
    def name(self) -> str:
        return (
            f"soak-{self.world}-w{self.world_seed}-s{self.seed}-n{self.n_images}-"
            f"{self.spacing_m:g}m-{self.size[0]}x{self.size[1]}"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "world": self.world,
            "world_seed": self.world_seed,
            "seed": self.seed,
            "n_images": self.n_images,
            "spacing_m": self.spacing_m,
            "size": list(self.size),
        }


def soak_route(spec: DriveSpec) -> tuple[Any, Any]:
    """``(world, route)``: :func:`wag.world.routes.drive` of ``max(spec.n_images,``
    :data:`FULL_STEPS` ``)`` positions every ``spec.spacing_m`` metres, from a start drawn in the
    middle 60 % of the world (as the route presets are) by a generator seeded from the spec. A
    shorter drive is the first ``n_images`` of the full one: the panoramas it renders are the
    full drive's first (the route cache's chunks are shared)."""
    from wag.system.seeding import rng_for
    from wag.world.routes import drive
    from wag.world.world import world_for

    world = world_for(spec.world, spec.world_seed)
    rng = rng_for("soak-route", spec.world, spec.world_seed, spec.seed)
    x0, y0, x1, y1 = world.grid.bounds
    start = (x0 + rng.uniform(0.2, 0.8) * (x1 - x0), y0 + rng.uniform(0.2, 0.8) * (y1 - y0))
    n = max(spec.n_images, FULL_STEPS)
    name = f"soak-{spec.world}-w{spec.world_seed}-s{spec.seed}-n{n}-{spec.spacing_m:g}m"
    return world, drive(world, start, (n - 1) * spec.spacing_m, spec.spacing_m, rng, name)


def ensure_drive(spec: DriveSpec, cache: Path, progress: bool = True) -> tuple[Path, bool]:
    """The soak drive's folder under ``cache`` and whether it was built now (module doc): reused
    when its ``drive.json`` names this spec, else rendered and written."""
    from wag.errors import UserError

    folder = cache / spec.name
    meta_path = folder / "drive.json"
    if (folder / "drive.csv").exists() and meta_path.exists():
        if json.loads(meta_path.read_text()).get("soak") == spec.to_dict():
            return folder, False
        raise UserError(f"{folder} holds another drive; delete it and rerun")
    from wag.experiments.runner import initial_distribution
    from wag.localizer.drive import write_drive
    from wag.system.presets import make_config
    from wag.system.seeding import rng_for
    from wag.tiles.cache import route_panoramas
    from wag.world.routes import odometry

    experiment = EXPERIMENT[spec.world]
    conf = make_config(experiment, "wag", {"world": {"seed": spec.world_seed}})
    t0 = time.perf_counter()
    world, route = soak_route(spec)
    capture = conf["embedding"]["panorama_capture"]
    panos = route_panoramas(world, route, spec.size, capture, spec.n_images, progress)
    truth = np.asarray(route.xy, dtype=np.float64)[: spec.n_images]
    noise = float(conf["odometry_noise_frac"])
    rng = rng_for("soak-odometry", spec.world, spec.world_seed, spec.seed)
    odo = odometry(truth, noise, rng)
    init = initial_distribution(conf, truth[0], spec.seed)
    meta = {
        "experiment": experiment,
        "seed": spec.seed,
        "world": {"preset": spec.world, "seed": spec.world_seed, "version": str(world.version)},
        "route": route.name,
        "n_steps": spec.n_images,
        "pano_hw": list(spec.size),
        "odometry_noise_frac": noise,
        "prior": {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in init.items()},
        "frame": {"lat0_deg": world.frame.lat0_deg, "lon0_deg": world.frame.lon0_deg},
        "soak": spec.to_dict(),
    }
    partial = folder.with_name(folder.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)  # an interrupted write: the panoramas are cached
    images: Any = panos
    if progress:
        from tqdm.auto import tqdm

        images = tqdm(panos, desc=f"write drive {spec.name}", unit="png")
    latlon = world.frame.latlon_of_xy(truth)
    write_drive(partial, images, odo, latlon, truth, None, meta)
    os.replace(partial, folder)
    print(f"built the drive {folder} in {time.perf_counter() - t0:.0f} s")
    return folder, True


def ensure_tiles(
    world: str, world_seed: int, checkpoint: str, cache: Path, quiet: bool = False
) -> tuple[Path, bool]:
    """The world's tile database of ``checkpoint`` under ``cache`` (``wag embed WORLD CKPT
    --seed K --out TILES.npz``, as a user makes it), and whether it was made now."""
    path = cache / f"tiles-{world}-w{world_seed}-{Path(checkpoint).stem}.npz"
    if path.exists():
        return path, False
    cmd = [sys.executable, "-m", "wag", "embed", world, checkpoint, "--seed", str(world_seed)]
    cmd += ["--out", str(path), *(["-q"] if quiet else [])]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL if quiet else None)
    return path, True


# ---------------------------------------------------------------------------------------------
# A run of `wag localize` with its memory sampled
# ---------------------------------------------------------------------------------------------


@dataclass
class Sampled:
    """What a watched ``wag localize`` process left: its exit code, wall and CPU seconds, the
    ``(seconds, step, rss bytes)`` samples (step -1 before the progress bar shows one) and the
    last step its bar showed."""

    rc: int
    wall_s: float
    cpu_s: float
    samples: list[tuple[float, int, int]] = field(default_factory=list)
    last_step: int = -1


def watch(cmd: list[str], log: Path, sample_s: float, echo: bool) -> Sampled:
    """Run ``cmd``, its output into ``log`` (and, with ``echo``, to this stderr), sampling its
    resident memory every ``sample_s`` seconds in a thread."""
    import psutil

    log.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    out = Sampled(rc=-1, wall_s=0.0, cpu_s=0.0)
    done = threading.Event()

    def sample() -> None:
        proc = psutil.Process(child.pid)
        while not done.is_set():
            try:
                rss = proc.memory_info().rss
            except psutil.Error:  # exited between the check and the read
                return
            if rss > 0:  # an exited child not yet reaped shows none
                out.samples.append((time.perf_counter() - t0, out.last_step, int(rss)))
            done.wait(sample_s)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    tail = ""
    try:
        with open(log, "wb") as f:
            assert child.stdout is not None
            while chunk := child.stdout.read1(65536):
                f.write(chunk)
                if echo:
                    sys.stderr.buffer.write(chunk)
                    sys.stderr.flush()
                tail = (tail + chunk.decode("utf-8", "replace"))[-4096:]
                steps = _PROGRESS.findall(tail)
                if steps:
                    out.last_step = int(steps[-1][0])
                    tail = tail[-200:]
        out.rc = child.wait()
    except BaseException:
        child.terminate()
        child.wait()
        raise
    finally:
        done.set()
        sampler.join()
    out.wall_s = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    out.cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return out


# ---------------------------------------------------------------------------------------------
# The numbers
# ---------------------------------------------------------------------------------------------


def time_column(table: Any) -> str:
    """The column that places a step in the drive: ``frame`` (the drive's row it took, which
    differs from ``step`` once a real-time run drops frames) where the table has it, else
    ``step``."""
    return "frame" if "frame" in table else "step"


def step_latency_s(table: Any) -> np.ndarray:
    """``(T,)`` seconds of each step: the sum of the table's :data:`STAGE_COLUMNS`."""
    cols = [c for c in STAGE_COLUMNS if c in table]
    return np.nansum(np.stack([table[c].to_numpy(dtype=np.float64) for c in cols], 1), axis=1)


def percentiles_ms(seconds: np.ndarray) -> dict[str, float]:
    """p50, p99 and max of ``seconds``, in milliseconds (numpy's linear interpolation)."""
    ms = 1e3 * np.asarray(seconds, dtype=np.float64)
    p50, p99 = np.percentile(ms, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "max": float(ms.max())}


def windows(steps: np.ndarray, seconds: np.ndarray, size: int) -> list[dict[str, Any]]:
    """:func:`percentiles_ms` of the steps in each window ``[k size, (k + 1) size)`` of the
    drive's rows (``steps``: the table's :func:`time_column`), with the first and last row and
    the count of steps in it."""
    steps = np.asarray(steps)
    out = []
    for k in np.unique(steps // size):
        sel = steps // size == k
        row = {"first_step": int(steps[sel].min()), "last_step": int(steps[sel].max())}
        out.append({**row, "n": int(sel.sum()), **percentiles_ms(seconds[sel])})
    return out


def rss_summary(samples: list[tuple[float, int, int]], n_steps: int) -> dict[str, Any]:
    """The memory of a run's ``(seconds, step, rss bytes)`` samples, in MB (10^6 bytes): at the
    start (the first sample at step >= :data:`RSS_START_STEP`), at the end of the loop (the last
    sample before step ``n_steps``), the max of all, and the least-squares slope of RSS against
    the step between those two, in MB per 1,000 steps (``None`` where fewer than two steps)."""
    a = np.asarray(samples, dtype=np.float64).reshape(-1, 3)
    mb = a[:, 2] / 1e6
    loop = (a[:, 1] >= RSS_START_STEP) & (a[:, 1] < n_steps)
    out: dict[str, Any] = {
        "max_mb": float(mb.max()) if len(mb) else None,
        "start_mb": None,
        "start_step": None,
        "end_mb": None,
        "end_step": None,
        "slope_mb_per_1000_steps": None,
        "n_samples": int(len(a)),
        "n_loop_samples": int(loop.sum()),
    }
    if loop.any():
        first, last = np.flatnonzero(loop)[[0, -1]]
        out.update(start_mb=float(mb[first]), start_step=int(a[first, 1]))
        out.update(end_mb=float(mb[last]), end_step=int(a[last, 1]))
    if len(np.unique(a[loop, 1])) >= 2:
        out["slope_mb_per_1000_steps"] = 1e3 * float(np.polyfit(a[loop, 1], mb[loop], 1)[0])
    return out


def lost_episodes(
    lost: np.ndarray, error_m: np.ndarray | None
) -> list[tuple[int, int, int | None]]:
    """Each lost episode ``(first step, step after its last, step recovered or None)``: a run of
    at least :data:`LOST_MIN_STEPS` steps with ``lost > LOST_SCORE``; recovered at the first step
    from its end on, before the next episode, whose ``error_m`` is below :data:`RECOVERED_M`
    (``None`` also when there is no ``error_m``)."""
    over = np.asarray(lost, dtype=np.float64) > LOST_SCORE
    edges = np.diff(np.r_[0, over.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    keep = ends - starts >= LOST_MIN_STEPS
    starts, ends = starts[keep], ends[keep]
    out: list[tuple[int, int, int | None]] = []
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        found = None
        if error_m is not None:
            stop = starts[k + 1] if k + 1 < len(starts) else len(over)
            ok = np.flatnonzero(np.asarray(error_m[b:stop], dtype=np.float64) < RECOVERED_M)
            found = int(b + ok[0]) if len(ok) else None
        out.append((int(a), int(b), found))
    return out


def lost_summary(table: Any) -> dict[str, Any]:
    """The lost and recovered episodes of a run's table (``None`` counts: no ``lost`` column),
    and the particles injected by recovery (``injected``'s sum, where the table has it)."""
    if "lost" not in table:
        return {"column": False, "episodes": None, "recovered": None, "list": []}
    err = table["error_m"].to_numpy(dtype=np.float64) if "error_m" in table else None
    if err is not None and not np.isfinite(err).any():
        err = None
    eps = lost_episodes(table["lost"].to_numpy(dtype=np.float64), err)
    out: dict[str, Any] = {"column": True, "episodes": len(eps), "list": [list(e) for e in eps]}
    out["recovered"] = None if err is None else sum(e[2] is not None for e in eps)
    if "injected" in table:
        out["injected"] = int(np.nansum(table["injected"].to_numpy(dtype=np.float64)))
    return out


def analyse(table: Any, summary: dict[str, Any], watched: Sampled, window: int) -> dict[str, Any]:
    """A run's numbers (module doc) from its per-step table, its summary and its samples."""
    lat = step_latency_s(table)
    steps = table[time_column(table)].to_numpy()
    n = int(summary["metrics"]["n_steps"])
    loop_s = float(summary["timings_s"]["loop"])
    metrics = summary["metrics"]
    return {
        "n_steps": n,
        "loop_s": loop_s,
        "steps_per_s": n / loop_s if loop_s > 0 else None,
        "latency_ms": percentiles_ms(lat),
        "stage_ms": {c: percentiles_ms(table[c]) for c in STAGE_COLUMNS if c in table},
        "windows": windows(steps, lat, window),
        "rss": rss_summary(watched.samples, n),
        "rss_samples": [list(s) for s in watched.samples],
        "lost": lost_summary(table),
        "frames_dropped": summary.get("frames_dropped"),
        "errors": {
            k: metrics.get(k)
            for k in ("average_error_m", "final_error_m", "final_spread_m", "convergence_step")
        },
        "wall_s": watched.wall_s,
        "cpu_s": watched.cpu_s,
    }


# ---------------------------------------------------------------------------------------------
# The report
# ---------------------------------------------------------------------------------------------


def count(v: Any) -> Any:
    return "n/a" if v is None else v


def summary_table(runs: dict[str, dict[str, Any]]) -> report.Table:
    rows = []
    for name, r in runs.items():
        lat, rss, lost = r["latency_ms"], r["rss"], r["lost"]
        rows.append(
            [
                name,
                r["n_steps"],
                r["loop_s"],
                lat["p50"],
                lat["p99"],
                lat["max"],
                rss["start_mb"],
                rss["end_mb"],
                rss["max_mb"],
                None
                if rss["slope_mb_per_1000_steps"] is None
                else round(rss["slope_mb_per_1000_steps"], 2),
                count(lost["episodes"]),
                count(lost["recovered"]),
                count(r["frames_dropped"]),
            ]
        )
    heads = ["run", "steps", "loop (s)", "p50 (ms)", "p99 (ms)", "max (ms)"]
    heads += ["RSS start (MB)", "RSS end (MB)", "RSS max (MB)", "RSS slope (MB / 1,000 steps)"]
    heads += ["lost episodes", "recovered", "frames dropped"]
    return report.table(
        heads,
        rows,
        f"Per run: a step's latency (the sum of its stage columns), RSS of the `wag localize` "
        f"process (start: after {RSS_START_STEP} steps; end: the loop's last sample), lost "
        f"episodes (`lost` > {LOST_SCORE} for >= {LOST_MIN_STEPS} steps; recovered: an error "
        f"< {RECOVERED_M:g} m after it):",
    )


def window_table(runs: dict[str, dict[str, Any]], window: int) -> report.Table:
    rows = []
    for name, r in runs.items():
        for w in r["windows"]:
            rows.append(
                [name, f"{w['first_step']}-{w['last_step']}", w["n"], w["p50"], w["p99"], w["max"]]
            )
    return report.table(
        ["run", "frames", "steps", "p50 (ms)", "p99 (ms)", "max (ms)"],
        rows,
        f"A step's latency in windows of {window:,} frames of the drive (the steps taken in each: "
        "all of them as fast as it goes; drift shows down the column):",
    )


def markdown(rep: dict[str, Any]) -> str:
    """``soak.md``: the facts, then the two tables."""
    d = rep["drive"]
    lines = [
        f"# Soak: {d['n_images']:,} steps through `wag localize`" + " (quick)" * rep["quick"],
        "",
        f"Measured on {rep['date']} on {rep['machine']}.",
        "",
        rep["state"],
        "",
        summary_table(rep["runs"]).markdown(),
        "",
        window_table(rep["runs"], rep["window"]).markdown(),
        "",
        *(f"- {n}" for n in notes_of(rep)),
        "",
    ]
    return "\n".join(lines)


def notes_of(rep: dict[str, Any]) -> list[str]:
    """The section's notes: each run's command and errors, and for a part of the full soak its
    stepping rate carried over to :data:`FULL_STEPS` steps."""
    notes = []
    for name, r in rep["runs"].items():
        e = r["errors"]
        errs = ""
        if e.get("average_error_m") is not None and "final_spread_m" in e:
            conv = e["convergence_step"]
            errs = (
                f": average error {e['average_error_m']:.0f} m, final {e['final_error_m']:.0f} m "
                f"(spread {e['final_spread_m']:.0f} m), "
                + ("never converged" if conv is None else f"converged at step {conv}")
            )
        none = (
            ""
            if r["lost"]["column"]
            else " Its table has no `lost` column (a system without recovery): no episodes."
        )
        notes.append(f"{name}: `{r['command']}`{errs}.{none}")
    n, fast = rep["drive"]["n_images"], rep["runs"]["fast"]
    if not rep["quick"] and n < FULL_STEPS and fast.get("steps_per_s"):
        notes.append(
            f"At this rate ({fast['steps_per_s']:.0f} steps/s) the full soak's {FULL_STEPS:,} "
            f"steps take about {FULL_STEPS / fast['steps_per_s'] / 60:.1f} min of stepping, "
            f"then {REALTIME_MIN:g} minutes of `--realtime`: `.venv/bin/python "
            "benchmarks/bench_soak.py` (`make soak`)."
        )
    return notes


def title_of(rep: dict[str, Any]) -> str:
    """The section's title: a run other than the full soak or the quick one says what it was."""
    n, full = rep["drive"]["n_images"], "realtime" in rep["runs"]
    part = ""
    if not rep["quick"] and (n != FULL_STEPS or not full):
        part = f" ({n:,} steps" + (", no realtime run" if not full else "") + ")"
    return "Hours of driving: the soak" + part


def publish(rep: dict[str, Any]) -> None:
    """The ``soak`` section of docs/benchmarks.md (:mod:`report`), of the report ``rep`` (this
    run's, or one read back with ``--publish-only``: its own machine, date and command)."""
    section = report.Section(
        key="soak",
        command=rep["command"],
        tables=[summary_table(rep["runs"]), window_table(rep["runs"], rep["window"])],
        title=title_of(rep),
        state=rep["state"],
        repeats="One run each.",
        notes=notes_of(rep),
        quick=rep["quick"],
        machine=rep["machine"],
        date=rep["date"],
        other_cores=rep["other_jobs_cores"],
        seconds=rep["seconds"],
    )
    report.publish(section)


def state_line(rep: dict[str, Any]) -> str:
    d, t = rep["drive"], rep["tiles"]
    s = (d["n_images"] - 1) * d["spacing_m"] / d["speed_m_s"]
    driven = f"{s / 3600:.1f} h" if s >= 3600 else f"{s / 60:.1f} min"
    built = [x for x, now in (("the drive", d["built_now"]), ("the tiles", t["built_now"])) if now]
    when = f" ({' and '.join(built)} built by this run first, not timed)" if built else ""
    return (
        f"Warm: the drive ({d['n_images']:,} {d['size'][0]} x {d['size'][1]} PNG panoramas, "
        f"{d['world']} world seed {d['world_seed']}, a position every {d['spacing_m']:g} m: "
        f"{driven} at {d['speed_m_s']:g} m/s) and the tile database ({t['n_tiles']:,} tiles "
        f"of `{t['checkpoint']}`) were built before timing{when}; each `wag localize` starts "
        f"cold (network and database loading are in its wall time, in no step). Settings: "
        f"{rep['settings']}."
    )


# ---------------------------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_STEPS} steps in Singapore, {QUICK_PARTICLES:,} particles, no realtime run",
    )
    ap.add_argument("--steps", type=int, default=None, help="images in the drive")
    ap.add_argument("--world", default=None, choices=sorted(EXPERIMENT), help="the world")
    ap.add_argument("--world-seed", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="the route's and the odometry's seed")
    ap.add_argument("--spacing-m", type=float, default=SPACING_M, help="metres between images")
    ap.add_argument(
        "--speed", type=float, default=SPEED_M_S, help="--realtime speed, metres per second"
    )
    ap.add_argument(
        "--realtime-min",
        type=float,
        default=None,
        help=f"minutes of the --realtime run (default {REALTIME_MIN:g}; --quick: 0); 0: none",
    )
    ap.add_argument("--checkpoint", default="trinomial", help="the tile database's network")
    ap.add_argument(
        "--system",
        default=None,
        help=f"wag localize --system (default {RECOVERING} where the presets have it: the lost "
        "score and recovery; else wag localize's own)",
    )
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="K=V")
    ap.add_argument("--batch", type=int, default=1, help="wag localize --batch (default 1)")
    ap.add_argument("--rerun", action="store_true", help="also write the Rerun recordings")
    ap.add_argument("--window", type=int, default=None, help="steps a latency window holds")
    ap.add_argument("--sample-s", type=float, default=None, help="seconds between RSS samples")
    ap.add_argument("--cache", type=Path, default=Path("runs/bench/soak/cache"))
    ap.add_argument("--out", type=Path, default=None, help="default runs/bench/soak[/quick]")
    ap.add_argument("--no-publish", action="store_true", help="leave docs/benchmarks.md alone")
    ap.add_argument(
        "--publish-only",
        action="store_true",
        help="run nothing: publish the soak.json under --out into docs/benchmarks.md",
    )
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    return ap


def settings_of(args: argparse.Namespace) -> str:
    """The ``wag localize`` options the runs share, as written on its command line."""
    opts = [f"--batch {args.batch}", *([] if args.rerun else ["--no-rerun"])]
    opts += [] if args.system is None else [f"--system {args.system}"]
    return " ".join(opts + [f"--set {o}" for o in args.overrides])


def localize_command(drive: Path, tiles: Path, out: Path, args: argparse.Namespace) -> list[str]:
    cmd = [sys.executable, "-m", "wag", "localize", str(drive), "--tiles", str(tiles)]
    cmd += ["--out", str(out), "--batch", str(args.batch)]
    if not args.rerun:
        cmd.append("--no-rerun")
    if args.system is not None:
        cmd += ["--system", args.system]
    for o in args.overrides:
        cmd += ["--set", o]
    return cmd


def run_one(
    name: str, cmd: list[str], out: Path, args: argparse.Namespace, window: int, sample_s: float
) -> dict[str, Any]:
    """One ``wag localize`` run watched (:func:`watch`), its numbers (:func:`analyse`)."""
    import pandas as pd

    if not args.quiet:
        print(f"\n== {name}: {' '.join(cmd)}", flush=True)
    shutil.rmtree(out, ignore_errors=True)  # this run's own folder: no earlier run's files
    watched = watch(cmd, out / "localize.log", sample_s, echo=not args.quiet)
    if watched.rc != 0:
        raise SystemExit(f"{name}: wag localize exited {watched.rc}; see {out / 'localize.log'}")
    summary_path = next(out.glob("*-seed*.json"))
    summary = json.loads(summary_path.read_text())
    table = pd.read_parquet(summary["outputs"]["table"])
    res = analyse(table, summary, watched, window)
    res["command"] = " ".join(["python", *cmd[1:]])
    res["table"] = summary["outputs"]["table"]
    res["summary"] = str(summary_path)
    return res


def main(argv: list[str] | None = None) -> int:
    from wag.io import write_json, write_text
    from wag.nn.checkpoint import checkpoint_for
    from wag.system.presets import SYSTEMS
    from wag.tiles.database import load_tile_database

    args = build_parser().parse_args(argv)
    quick = args.quick
    if args.system is None and RECOVERING in SYSTEMS:
        args.system = RECOVERING
    if args.publish_only:
        path = (args.out or Path("runs/bench/soak") / ("quick" if quick else "")) / "soak.json"
        publish(json.loads(path.read_text()))
        return 0
    n = args.steps or (QUICK_STEPS if quick else FULL_STEPS)
    world = args.world or ("singapore" if quick else "chicago")
    minutes = (
        args.realtime_min if args.realtime_min is not None else (0.0 if quick else REALTIME_MIN)
    )
    window = args.window or (QUICK_WINDOW if quick else WINDOW)
    sample_s = args.sample_s or (0.25 if quick else 1.0)
    if quick and not any(o.startswith("n_particles=") for o in args.overrides):
        args.overrides.append(f"n_particles={QUICK_PARTICLES}")
    out = args.out or Path("runs/bench/soak") / ("quick" if quick else "")
    if n < 2 or args.spacing_m <= 0 or args.speed <= 0 or minutes < 0:
        raise SystemExit("need --steps >= 2, --spacing-m > 0, --speed > 0, --realtime-min >= 0")

    size = tuple(int(v) for v in checkpoint_for(args.checkpoint)[0].config.pano_hw)
    spec = DriveSpec(world, args.world_seed, args.seed, n, float(args.spacing_m), size)
    tiles, tiles_now = ensure_tiles(world, args.world_seed, args.checkpoint, args.cache, args.quiet)
    drive, drive_now = ensure_drive(spec, args.cache, progress=not args.quiet)
    db = load_tile_database(tiles)

    runs: dict[str, dict[str, Any]] = {}
    fast = out / "runs" / "fast"
    runs["fast"] = run_one(
        "fast", localize_command(drive, tiles, fast, args), fast, args, window, sample_s
    )
    if minutes > 0:
        k = min(n, int(minutes * 60 * args.speed / args.spacing_m) + 1)
        rt = out / "runs" / "realtime"
        cmd = localize_command(drive, tiles, rt, args)
        cmd += ["--realtime", f"{args.speed:g}", "--steps", str(k)]
        runs["realtime"] = run_one("realtime", cmd, rt, args, window, sample_s)
        runs["realtime"].update(minutes=minutes, speed_m_s=args.speed)

    rep: dict[str, Any] = {
        "benchmark": "soak",
        "quick": quick,
        "date": report.today(),
        "machine": report.machine(),
        "cpu": report.cpu_model(),
        "cores": os.cpu_count(),
        "window": window,
        "sample_s": sample_s,
        "drive": {
            **spec.to_dict(),
            "folder": str(drive),
            "speed_m_s": args.speed,
            "built_now": drive_now,
        },
        "tiles": {
            "path": str(tiles),
            "checkpoint": args.checkpoint,
            "n_tiles": int(db.grid.n_tiles),
            "built_now": tiles_now,
        },
        "settings": settings_of(args),
        "runs": runs,
    }
    rep["state"] = state_line(rep)
    rep["command"] = report.command_line([a for a in sys.argv if a != "--no-publish"])
    rep["other_jobs_cores"] = report.other_jobs_cores()
    rep["seconds"] = report.elapsed_s()
    write_json(out / "soak.json", rep)
    write_text(out / "soak.md", markdown(rep))
    if not args.quiet:
        print("\n" + markdown(rep))
    print(f"wrote {out / 'soak.json'} and {out / 'soak.md'}")
    if not args.no_publish:
        publish(rep)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
