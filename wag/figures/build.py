"""Gather the data from the project's own runs and write every figure and table (the I/O edge).

One builder per notebook, each ``builder(out_dir, quick, runs_dir) -> list[Path]``, registered
in :data:`GROUPS` in notebook order; :func:`build` runs the chosen ones. Figures are PNG named
``fig_<paper label>.png``; tables are Markdown (``table_<name>.md``) with a CSV next to them.
Full mode reuses the runs already under ``runs_dir`` (the experiment stage skips finished runs)
and makes the missing ones; quick mode makes tiny runs (for tests and smoke checks).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wag.figures import compute as fc
from wag.figures import networks as fn
from wag.figures.style import save_png
from wag.io import write_text

#: ``builder(out_dir, quick, runs_dir, train) -> written paths``; ``train``: whether full mode may
#: train the networks it lacks (the loss ablation's extra losses).
Builder = Callable[[Path, bool, Path, bool], list[Path]]


def _save(fig, out_dir: Path, name: str) -> Path:
    import matplotlib.pyplot as plt

    path = save_png(fig, Path(out_dir) / f"{name}.png")
    plt.close(fig)
    return path


def markdown_table(frame: pd.DataFrame, floatfmt: str = ".4g") -> str:
    """A GitHub Markdown table of ``frame`` (no index); floats formatted with ``floatfmt``."""

    def cell(v) -> str:
        if isinstance(v, float | np.floating):
            return "" if np.isnan(v) else format(float(v), floatfmt)
        return str(v).replace("|", "\\|")

    cols = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(" --- " for _ in cols) + "|"]
    lines += [
        "| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)
    ]
    return "\n".join(lines) + "\n"


def write_table(
    frame: pd.DataFrame, out_dir: Path, name: str, note: str = "", floatfmt: str = ".4g"
) -> list[Path]:
    """Write ``table_<name>.md`` (a Markdown table, then ``note``) and ``table_<name>.csv``."""
    md = Path(out_dir) / f"table_{name}.md"
    csv = md.with_suffix(".csv")
    write_text(md, markdown_table(frame, floatfmt) + ("\n" + note.strip() + "\n" if note else ""))
    write_text(csv, frame.to_csv(index=False))
    return [md, csv]


# ---------------------------------------------------------------------------------------------
# Compute and storage (notebook 05)
# ---------------------------------------------------------------------------------------------

#: Areas of the x axis (km^2).
AREAS_KM2 = np.geomspace(0.1, 1000.0, 200)


def area_marks() -> dict[str, float]:
    """The two test grids, drawn as vertical lines: ``{label: km^2}``."""
    from wag.geo import CHICAGO, SINGAPORE

    return {
        f"Singapore grid ({SINGAPORE.grid.area_km2:.1f} km$^2$)": SINGAPORE.grid.area_km2,
        f"Chicago grid ({CHICAGO.grid.area_km2:.0f} km$^2$)": CHICAGO.grid.area_km2,
    }


def measured_similarity_times(
    quick: bool, dims: tuple[int, ...] = (128, fc.PAPER_EMBED_DIM), seed: int = 0
) -> dict[int, float]:
    """Seconds per similarity on this machine with the filter's
    :class:`wag.tiles.similarity.TileEmbeddings` (float32), per embedding size: ``{dim: s}``.

    The database holds ``2^16 / (dim / 128)`` tiles (32 MB; a quarter of that in quick mode) so it
    fits in memory at any ``dim``. Timed single-threaded as CPU time of the calling thread
    (``time.thread_time``), median of repeats: wall time on a shared machine mostly measures the
    other jobs.
    """
    import time

    import torch

    from wag.tiles.similarity import TileEmbeddings

    rng = np.random.default_rng(seed)
    out = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for dim in dims:
            n = max(1024, (65536 * 128) // dim // (4 if quick else 1))
            out[dim] = fc.measure_seconds_per_similarity(
                lambda e: TileEmbeddings(e).similarity,
                n,
                dim,
                rng,
                repeats=5 if quick else 21,
                clock=time.thread_time,
            )
    finally:
        torch.set_num_threads(threads)
    return out


def similarity_time_sources(quick: bool) -> dict[str, float]:
    """``{source: seconds per similarity}``: the paper's, then this machine's per embedding size."""
    sources = {"paper": fc.PAPER_SECONDS_PER_SIMILARITY}
    sources.update(
        {f"this machine (1 thread), D={d}": s for d, s in measured_similarity_times(quick).items()}
    )
    return sources


def build_compute(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Figs. storage and computation, and the cost table at the two test areas and the paper's."""
    sources = similarity_time_sources(quick)
    marks = area_marks()
    paths = [
        _save(fc.fig_storage(AREAS_KM2, marks=marks), out_dir, "fig_storage"),
        _save(fc.fig_computation(AREAS_KM2, sources, marks=marks), out_dir, "fig_computation"),
    ]
    paths += write_table(
        cost_frame(sources),
        out_dir,
        "compute",
        note=(
            "Paper (Section 'Computation and Storage'): 1.28 s per step for WAG and about 3.8 min "
            "for CVM-Net on the Chicago area (256 x 256 tiles of 66 m, 285 km^2); storage assumes "
            f"{fc.PAPER_EMBED_DIM} float32 values per image."
        ),
    )
    from wag.figures.scale import fig_scale
    from wag.studies.scale import scale_frame

    rows, note = scale_rows(quick, runs_dir)
    paths.append(_save(fig_scale(rows), out_dir, "fig_scale"))
    paths += write_table(scale_frame(rows), out_dir, "scale", note=note, floatfmt=".4g")
    from wag.tiles.maxsearch import has_faiss

    if has_faiss():  # the approximate max(s) on real embeddings (the scale extra)
        ivf, note = ivf_result(quick, runs_dir, progress=False)
        paths += write_table(ivf, out_dir, "ivf", note=note, floatfmt=".3g")
    from wag.figures.frontier import fig_frontier, frontier_table

    front, note = frontier_result(quick, runs_dir)
    paths.append(_save(fig_frontier(front), out_dir, "fig_frontier"))
    paths += write_table(frontier_table(front), out_dir, "frontier", note=note, floatfmt=".3g")
    return paths


#: World seeds and filter seeds of Fig. frontier's full mode (the dense databases take minutes
#: to build per world: 1M crops for the 15 m one).
FRONTIER_WORLDS = (0, 1, 2)
FRONTIER_SEEDS = (0, 1, 2)


def frontier_result(quick: bool, runs_dir: Path, progress: bool = True) -> tuple[Any, str]:
    """Fig. frontier's rows (:func:`wag.figures.frontier.frontier_rows`) and a note saying where
    they come from. Quick mode: :func:`wag.figures.frontier.window_study` (a window of world 0,
    seconds). Full mode: the runs of every frontier system on C-1..C-3 in
    :data:`FRONTIER_WORLDS`, made where missing (:data:`FRONTIER_SEEDS`)."""
    from wag.figures import data as fd
    from wag.figures.frontier import FRONTIER_SYSTEMS, frontier_rows, window_study

    if quick:
        return window_study(), (
            "Quick mode: the first 8 points of C-1 on a window of world 0 (a few hundred tiles), "
            "2,000 particles from the truth, 2 seeds; full mode runs the three paths."
        )
    fd.ensure_runs(
        fd.CHICAGO_EXPERIMENTS,
        list(FRONTIER_SYSTEMS),
        runs_dir,
        False,
        seeds=FRONTIER_SEEDS,
        progress=progress,
        worlds=FRONTIER_WORLDS,
    )
    rows = frontier_rows(runs_dir, fd.CHICAGO_EXPERIMENTS, worlds=FRONTIER_WORLDS)
    worlds = ", ".join(map(str, FRONTIER_WORLDS))
    return rows, (
        f"Full mode: C-1..C-3 in unseen world(s) {worlds}, filter seeds "
        f"{', '.join(map(str, FRONTIER_SEEDS))}, 100,000 particles from the paper's prior; "
        "medians over runs; similarity and fine-stage times are medians per step on 2 cores."
    )


#: The worlds and seeds of the approximate-maximum study's full mode (notebook 05).
IVF_WORLDS, IVF_SEEDS = (0, 1, 2, 3, 4), (0, 1, 2)


def ivf_result(quick: bool, runs_dir: Path, progress: bool = True) -> tuple[Any, str]:
    """The approximate ``max(s)`` against the exact one on the same seeds
    (:func:`wag.figures.scale.ivf_table`) and a note. Quick mode: synthetic Singapore with the
    shipped networks (256 tiles, a 16-cluster index), 3 seeds of 2,000 particles; full mode: C-1
    in :data:`IVF_WORLDS` x :data:`IVF_SEEDS`, made where missing."""
    from wag.experiments.runner import run_many
    from wag.figures.scale import IVF_SYSTEMS, ivf_table

    if quick:  # Singapore: 256 tiles, a 16-cluster index
        experiment, runs, seeds = "singapore", Path(runs_dir) / "ivf", [0, 1, 2]
        overrides: Any = {"n_particles": 2000}
        note = (
            "Quick mode: synthetic Singapore (256 tiles), 2,000 particles, 3 seeds; full mode runs "
            "C-1 in five unseen worlds."
        )
    else:
        experiment, runs, seeds = "chicago-c1", Path(runs_dir), list(IVF_SEEDS)
        overrides = [{"world": {"seed": w}} for w in IVF_WORLDS]
        note = (
            f"Full mode: C-1 in unseen worlds {', '.join(map(str, IVF_WORLDS))}, filter seeds "
            f"{', '.join(map(str, IVF_SEEDS))}, 100,000 particles from the paper's prior."
        )
    run_many(
        [experiment],
        list(IVF_SYSTEMS),
        seeds,
        runs,
        overrides,
        rerun=False,
        progress=progress,
        log=None,
    )
    return ivf_table(runs, experiment), note


#: The quick mode's maps (tiles per side): seconds, for tests and smoke checks.
QUICK_SCALE_SIDES = (64, 128, 256)


def scale_rows(quick: bool, runs_dir: Path) -> tuple[list[dict], str]:
    """Fig. scale's measurements and a note saying where they come from: quick mode measures
    three small maps; full mode reads ``RUNS/benchmarks/scale.json`` (``bench_scale.py``: 65k to
    16.8M tiles, minutes and 15 GB), else measures the two maps that fit any laptop."""
    import json

    from wag.studies.scale import measure_scale

    path = Path(runs_dir) / "benchmarks" / "scale.json"
    if quick:
        rows = measure_scale(QUICK_SCALE_SIDES, n_particles=2_000, steps=3, repeats=3)
        return rows, "Quick mode: small maps and 2,000 particles."
    if path.is_file():
        return json.loads(path.read_text())["rows"], (
            f"From {path} (benchmarks/bench_scale.py): random unit embeddings (D = 128), 60 m "
            "tiles, 100,000 particles; medians on 2 cores."
        )
    rows = measure_scale((256, 1024))
    return rows, (
        "Measured here on 65,536 and 1,048,576 tiles; run benchmarks/bench_scale.py for the "
        "16.8M-tile map (15 GB of memory)."
    )


def cost_frame(sources: dict[str, float]) -> pd.DataFrame:
    """The cost table (:func:`wag.figures.compute.cost_table`) at the test areas, as a DataFrame."""
    from wag.geo import CHICAGO, SINGAPORE

    areas = np.array([SINGAPORE.grid.area_km2, CHICAGO.grid.area_km2, fc.PAPER_CHICAGO_AREA_KM2])
    frame = pd.DataFrame(fc.cost_table(areas, {k: v for k, v in sources.items()}))
    frame.insert(
        0,
        "area",
        frame["area_km2"].map(
            {areas[0]: "Singapore grid", areas[1]: "Chicago grid", areas[2]: "paper's Chicago"}
        ),
    )
    rename = {f"step_s_{k}": f"s/step ({k})" for k in sources}
    return frame.rename(columns=rename | {"area_km2": "km^2", "storage_gb": "storage (GB)"})


# ---------------------------------------------------------------------------------------------
# Loss ablation (notebook 01) and measurement model (notebook 02): data in wag.figures.networks
# ---------------------------------------------------------------------------------------------


def build_loss(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Table retrieval (loss ablation) and the top-5 pictures of the baseline and trinomial
    networks."""
    from wag.world.world import world_for

    res = fn.loss_ablation(quick, runs_dir, train=train)
    paths = write_table(
        res["frame"],
        out_dir,
        "retrieval",
        note="Recall in percent on test queries of the default synthetic Chicago (seed 0), a "
        "world the networks never saw (they trained on worlds 1000-1031); database: the test "
        "region's tiles (quick mode: a corner of it). Paper: VIGOR's network (binomial loss, "
        "no trinomial training) reaches 41.1 % recall@1 on positive and 3.7 % on "
        "semi-positive queries.",
        floatfmt=".1f",
    )
    world = world_for("chicago", 0)
    for net in ("baseline", "trinomial"):
        paths.append(
            _save(
                fn.fig_examples(
                    world,
                    res["examples"][net],
                    f"Top-5 tiles, {fn.NETWORK_LABELS[net]} network (own tile framed in green)",
                ),
                out_dir,
                f"fig_retrieval_{net}",
            )
        )
    return paths


#: The sensitivity sweep (issue 18): full mode's unseen worlds and filter seeds, and quick mode's
#: tiny synthetic grids (1 world, 1 seed, QUICK_OVERRIDES).
SENSITIVITY_WORLDS, SENSITIVITY_SEEDS = (0, 1, 2, 3, 4), (0, 1, 2)
QUICK_SENSITIVITY = {"sigma": (0.03, 0.1, 0.3), "beta": (1.0, 5.0, 20.0)}


def sensitivity_results(quick: bool, runs_dir: Path, progress: bool = False) -> dict:
    """The sensitivity sweep on Chicago C-1 (:func:`wag.studies.sensitivity.sweeps`; finished
    runs under ``runs_dir/sensitivity/`` are reused): ``{"rows", "table", "fitted"}``.

    Full mode: :data:`wag.studies.sensitivity.GRIDS` over world seeds 0-4 and filter seeds
    0-2 on the shipped networks, with their fitted values. Quick mode: :data:`QUICK_SENSITIVITY`,
    world 0, seed 0, the synthetic similarity (its numbers mean nothing), no fitted values."""
    from wag.figures import data as fd
    from wag.studies import sensitivity as sens

    if quick:
        rows = sens.sweeps(
            QUICK_SENSITIVITY,
            [0],
            [0],
            runs_dir,
            prepare=fd.synthetic_prepare,
            fingerprint=fd.synthetic_fingerprint,
            overrides=fd.QUICK_OVERRIDES,
            progress=progress,
        )
        fitted = None
    else:
        rows = sens.sweeps(
            sens.GRIDS, SENSITIVITY_WORLDS, SENSITIVITY_SEEDS, runs_dir, progress=progress
        )
        fitted = sens.fitted_values()
    return {"rows": rows, "table": sens.sensitivity_table(rows, fitted), "fitted": fitted}


def build_measurement(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Figs. base_meas_model, our_meas_model, the goodness-of-fit figure and the fit table; Fig.
    sensitivity and its table (the sigma and beta sweeps over unseen worlds)."""
    from wag.figures.sensitivity import fig_sensitivity

    pairs = fn.measurement_pairs(quick)
    paths = [_save(fig, out_dir, name) for name, fig in fn.measurement_figures(pairs).items()]
    paths += write_table(
        fn.measurement_fit_frame(pairs),
        out_dir,
        "measurement_fit",
        note="Validation pairs (positive + semi-positive) of the networks' validation worlds "
        "(Chicago seeds 1900-1901, never an experiment world); "
        "maximum-likelihood fits (wag.filter.measurement). KS: Kolmogorov-Smirnov statistic "
        "(lower is better); log-likelihoods compare models of the same variable only.",
        floatfmt=".3f",
    )
    sens = sensitivity_results(quick, runs_dir, progress=not quick)
    title = "Sensitivity (quick mode: synthetic similarity, 1 world)" if quick else None
    paths.append(_save(fig_sensitivity(sens["table"], title=title), out_dir, "fig_sensitivity"))
    mode = (
        "quick mode: synthetic similarity (no network), 2,000 particles, 20 steps, world 0, seed "
        "0; the numbers mean nothing"
        if quick
        else "unseen world seeds 0-4 x filter seeds 0-2 per value"
    )
    paths += write_table(
        sens["table"],
        out_dir,
        "sensitivity",
        note=f"Chicago C-1 ({mode}). sigma: the wag system (trinomial network, Gaussian model, "
        "Eq. 4); beta: the baseline (binomial network, exponential model, Eq. 3). "
        "convergence_rate: share of runs converged (RMS particle distance within one tile from "
        "some step on); convergence_step_median: over the converged runs only; errors: medians "
        "over all runs. fitted: the value fitted on the networks' validation worlds (blank: "
        "unknown). Paper: sigma = 0.1, beta not given.",
    )
    paths += build_offsets(out_dir, quick)
    return paths


def offsets_result(quick: bool) -> dict:
    """:func:`wag.studies.offsets.offset_profiles` as Fig. offsets shows it: the four shipped
    networks on their validation world 1900 (quick mode: two networks, a few queries and a small
    lattice in world 0)."""
    from wag.studies.offsets import offset_profiles

    if quick:
        return offset_profiles(
            ["baseline", "trinomial"], 0, n_queries=2, half_m=20.0, progress=False
        )
    return offset_profiles(["baseline", "trinomial", "triplet", "infonce"], 1900)


def build_offsets(out_dir: Path, quick: bool) -> list[Path]:
    """Fig. offsets and its table (``wag offsets``): how sharply each network's similarity peaks
    at the agent (:func:`offsets_result`)."""
    from wag.figures.offsets import fig_offsets

    res = offsets_result(quick)
    rows = [
        {
            "network": name,
            "queries": len(r["argmax_m"]),
            **{
                f"drop at {m:g} m": float(r["drop_median"][np.isclose(r["radius_m"], m)][0])
                for m in (10.0, 20.0, 30.0, 60.0)
                if np.isclose(r["radius_m"], m).any()
            },
            "sigma reached at (m)": r["sigma_radius_m"],
            "best crop: median distance (m)": r["argmax_median_m"],
            "best crop within 10 m": r["within_10m"],
            "best crop within 20 m": r["within_20m"],
        }
        for name, r in res["networks"].items()
    ]
    paths = [_save(fig_offsets(res), out_dir, "fig_offsets")]
    paths += write_table(
        pd.DataFrame(rows),
        out_dir,
        "offsets",
        note=f"World chicago seed {res['world_seed']} (the shipped networks' validation world), "
        "street queries of the test region, aerial crops of one tile footprint (60 m) centred "
        "on a 10 m lattice around each query. drop: median over queries of s(0) - s(offset); "
        "sigma reached: the nearest distance whose median drop is >= 0.1 (wag offsets).",
        floatfmt=".3g",
    )
    return paths


# ---------------------------------------------------------------------------------------------
# Chicago (notebook 03) and Singapore (notebook 04)
# ---------------------------------------------------------------------------------------------

#: Size of the overview maps (px, longest side).
MAP_PX = 2048


def chicago_figures(
    summaries: pd.DataFrame, runs_dir: Path, quick: bool, seed: int | None = None
) -> dict:
    """Every Chicago figure from the runs in ``summaries``: ``{name: Figure}``.

    Figs. path, bam and exp_pf show one seed (``seed``, default the lowest) of the default world
    (seed 0); the per-step curves show the median and range over all runs of C-1 (every world
    and seed in ``summaries``).
    """
    from wag.figures import data as fd
    from wag.figures import runs as fr
    from wag.system.presets import PAPER_CHICAGO
    from wag.world.world import world_for

    world = world_for("chicago", 0)
    bounds = world.grid.bounds
    c1 = summaries[summaries["experiment"] == "chicago-c1"]
    if "world_seed" in c1:
        c1 = c1[c1["world_seed"] == 0]
    seed = int(c1["seed"].min()) if seed is None else int(seed)
    image = fd.cached_map("chicago", MAP_PX, quick)
    wag = fd.clouds(runs_dir, "chicago-c1", "wag", seed)
    base = fd.clouds(runs_dir, "chicago-c1", "baseline", seed)
    half = 150.0
    zoom = world.render_aerial(wag["truth_xy"][-1], 2 * half, 320)
    zx, zy = wag["truth_xy"][-1]
    paper = PAPER_CHICAGO["chicago-c1"]
    err = fd.step_curves(summaries, "chicago-c1", "error_m")
    rms = fd.step_curves(summaries, "chicago-c1", "rms_to_truth_m")
    pick = lambda d, keys: {k: d[k] for k in keys if k in d}  # noqa: E731
    return {
        "fig_path": fr.fig_path(
            image,
            bounds,
            wag["truth_xy"],
            wag["estimate_xy"],
            title=f"Paper Fig. path: true path and WAG's estimate (Chicago C-1, seed {seed})",
        ),
        "fig_bam": fr.fig_bam(
            image,
            bounds,
            wag["initial_xy"],
            wag["initial_mean_xy"],
            wag["truth_xy"][0],
            wag["final_xy"],
            wag["final_estimate_xy"],
            wag["truth_xy"][-1],
            zoom_image=zoom,
            zoom_bounds=(zx - half, zy - half, zx + half, zy + half),
            zoom_half_m=half,
            n_particles=int(wag["n_particles"]),
        ),
        "fig_err_conv": fr.fig_err_conv(
            pick(err, ("wag", "baseline")),
            {s: paper[s]["average_error_m"] for s in ("wag", "baseline")},
        ),
        "fig_mse_conv": fr.fig_mse_conv(
            pick(rms, ("wag", "baseline")),
            world.grid.tile_m,
            {s: paper[s]["convergence_step"] for s in ("wag", "baseline")},
        ),
        "fig_exp_pf": fr.fig_exp_pf(
            image,
            bounds,
            {"baseline": base["final_xy"], "wag": wag["final_xy"]},
            wag["truth_xy"][-1],
            {"baseline": base["final_estimate_xy"], "wag": wag["final_estimate_xy"]},
            threshold_m=world.grid.tile_m,
            zoom_image=zoom,
            zoom_bounds=(zx - half, zy - half, zx + half, zy + half),
        ),
        "fig_vig_conv": fr.fig_vig_conv(
            pick(err, ("wag", "no-trinomial")),
            {s: paper[s]["average_error_m"] for s in ("wag", "no-trinomial")},
        ),
        "fig_err_paths": fr.fig_err_paths(
            {e: fd.step_curves(summaries, e, "error_m") for e in fd.CHICAGO_EXPERIMENTS},
            {
                e: {s: v.get("average_error_m") for s, v in PAPER_CHICAGO[e].items()}
                for e in fd.CHICAGO_EXPERIMENTS
            },
        ),
    }


def build_chicago(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Figs. path, bam, err_conv, mse_conv, exp_pf, vig_conv and Table summary_results."""
    from wag.experiments.table import aggregate
    from wag.figures import data as fd
    from wag.figures.tables import summary_results_frame

    summaries = fd.ensure_runs(
        fd.CHICAGO_EXPERIMENTS, fd.SYSTEMS, runs_dir, quick, worlds=fd.FULL_WORLDS
    )
    paths = [
        _save(fig, out_dir, name)
        for name, fig in chicago_figures(summaries, runs_dir, quick).items()
    ]
    from wag.figures.filters import fig_pf_grid

    comparison = fd.filter_comparison(quick)
    paths.append(_save(fig_pf_grid(comparison), out_dir, "fig_pf_grid"))
    table = fd.filter_comparison_table(comparison)
    label = {
        "error_m": "error (m)",
        "rms_to_truth_m": "RMS to truth (m)",
        "spread_m": "spread (m)",
        "mass_within_m": "mass within 60 m",
    }
    table.columns = [f"{f}: {label[c]}" for f, c in table.columns]
    paths += write_table(
        table.rename_axis("step").reset_index(),
        out_dir,
        "pf_grid",
        note="The particle filter (100,000 particles; quick mode 2,000) and the exact grid "
        "filter (15 m cells) on the same inputs: Chicago C-1, world 0 (unseen by the shipped "
        "networks), seed 0. Mass within 60 m: the weight within one tile of the truth.",
        floatfmt=".3g",
    )
    mode = (
        "quick mode: synthetic similarity, few particles and steps, 1 seed"
        if quick
        else "full runs"
    )
    paths += write_table(
        summary_results_frame(aggregate(summaries)),
        out_dir,
        "summary_results",
        note=f"Ours ({mode}): median [min-max] over "
        + ("seeds" if quick else f"runs in the unseen world seeds {list(fd.FULL_WORLDS)} x seeds")
        + "; the networks were trained on worlds 1000-1031 only; paper: Table summary_results. "
        "Convergence: first step from which the RMS particle distance to the truth stays "
        "below one tile (60 m); '-' = did not converge.",
    )
    return paths


def singapore_figures(
    summaries: pd.DataFrame, runs_dir: Path, quick: bool, seed: int | None = None
) -> dict:
    """Fig. sing_path for one seed of the WAG run: ``{name: Figure}``."""
    from wag.figures import data as fd
    from wag.figures import runs as fr
    from wag.world.world import world_for

    world = world_for("singapore", 0)
    rows = summaries[(summaries["experiment"] == "singapore") & (summaries["system"] == "wag")]
    seed = int(rows["seed"].min()) if seed is None else int(seed)
    wag = fd.clouds(runs_dir, "singapore", "wag", seed)
    image = fd.cached_map("singapore", 1024, quick)
    fig = fr.fig_sing_path(image, world.grid.bounds, wag["truth_xy"], wag["estimate_xy"])
    return {"fig_sing_path": fig}


def build_singapore(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Fig. sing_path and Table sing_acc."""
    from wag.experiments.table import aggregate
    from wag.figures import data as fd
    from wag.figures.tables import sing_acc_frame

    # the fine stage embeds crops with a real network: full mode only (quick mode's similarity
    # is synthetic)
    systems = ["wag", "baseline", "no-trinomial", "odometry"] + ([] if quick else ["wag-fine"])
    summaries = fd.ensure_runs(["singapore"], systems, runs_dir, quick)
    paths = [
        _save(fig, out_dir, name)
        for name, fig in singapore_figures(summaries, runs_dir, quick).items()
    ]
    paths += write_table(
        sing_acc_frame(aggregate(summaries)),
        out_dir,
        "sing_acc",
        note="Ours: median [min-max] over seeds; paper: Table sing_acc (CVM-Net's number is Hu et "
        "al.'s, quoted by the paper; the filter starts at the true location).",
    )
    return paths


#: Builders in notebook order.
GROUPS: dict[str, Builder] = {
    "loss": build_loss,
    "measurement": build_measurement,
    "chicago": build_chicago,
    "singapore": build_singapore,
    "compute": build_compute,
}


#: The reference set committed under ``docs/`` and shown in the README (figures, then tables).
REFERENCE_FIGURES = (
    "fig_retrieval_trinomial",
    "fig_base_meas_model",
    "fig_our_meas_model",
    "fig_meas_goodness_of_fit",
    "fig_sensitivity",
    "fig_path",
    "fig_bam",
    "fig_err_conv",
    "fig_mse_conv",
    "fig_exp_pf",
    "fig_vig_conv",
    "fig_err_paths",
    "fig_sing_path",
    "fig_pf_grid",
    "fig_storage",
    "fig_computation",
    "fig_scale",
    "fig_offsets",
    "fig_frontier",
)
REFERENCE_TABLES = (
    "retrieval",
    "measurement_fit",
    "sensitivity",
    "summary_results",
    "pf_grid",
    "sing_acc",
    "compute",
    "scale",
    "offsets",
    "frontier",
    "ivf",
)


def publish_reference(
    src_dir: str | Path, docs_dir: str | Path, colors: int = 256, max_px: int = 1600
) -> list[Path]:
    """Copy the reference figures (at most ``max_px`` wide, as 256-colour PNGs: a fraction of the
    size) and tables from ``src_dir`` (a ``wag figures`` output) to ``docs_dir``; missing ones are
    skipped."""
    from PIL import Image

    from wag.io import atomic_path

    src, dst = Path(src_dir), Path(docs_dir)
    out = []
    for name in REFERENCE_FIGURES:
        path = src / f"{name}.png"
        if not path.exists():
            continue
        image = Image.open(path).convert("RGB")
        if image.width > max_px:
            image = image.resize(
                (max_px, round(image.height * max_px / image.width)), Image.Resampling.LANCZOS
            )
        image = image.quantize(
            colors=colors, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
        )
        with atomic_path(dst / path.name) as tmp:
            image.save(tmp, format="PNG", optimize=True)
        out.append(dst / path.name)
    for name in REFERENCE_TABLES:
        path = src / f"table_{name}.md"
        if path.exists():
            out.append(write_text(dst / path.name, path.read_text()))
    return out


def build(
    out_dir: str | Path,
    groups: list[str] | None = None,
    quick: bool = False,
    runs_dir: str | Path = "runs",
    train: bool = True,
) -> list[Path]:
    """Run the builders of ``groups`` (default: all, in notebook order); return the written paths.

    ``train=False`` keeps full mode from training the networks it lacks (it uses those present).
    """
    out_dir, runs_dir = Path(out_dir), Path(runs_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    chosen = list(GROUPS) if groups is None else groups
    unknown = [g for g in chosen if g not in GROUPS]
    if unknown:
        raise ValueError(f"unknown figure group(s) {unknown}; valid groups: {list(GROUPS)}")
    paths: list[Path] = []
    for g in chosen:
        paths += GROUPS[g](out_dir, quick, runs_dir, train)
    return paths
