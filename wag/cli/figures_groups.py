"""The figure groups of ``wag figures``: each runs its studies, then draws and writes the results.

One builder per notebook, each ``builder(out_dir, quick, runs_dir, train) -> list[Path]``,
registered in :data:`GROUPS` in notebook order; :func:`build` runs the chosen ones. A builder
takes its results from the studies (:mod:`wag.studies`, each module's ``run(conf)``), and the
figures and tables from :mod:`wag.figures`. Figures are PNG named ``fig_<paper label>.png``;
tables are Markdown (``table_<name>.md``) with a CSV next to them. Full mode reuses the runs
already under ``runs_dir`` (the experiment stage skips finished runs) and makes the missing
ones; quick mode makes tiny runs (for tests and smoke checks). :func:`publish_reference` copies
the reference set to ``docs/``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from wag.figures.style import save_png
from wag.figures.tables import write_table
from wag.io import write_text

#: ``builder(out_dir, quick, runs_dir, train) -> written paths``; ``train``: whether full mode may
#: train the networks it lacks (the loss ablation's extra losses).
Builder = Callable[[Path, bool, Path, bool], list[Path]]


def _save(fig, out_dir: Path, name: str) -> Path:
    import matplotlib.pyplot as plt

    path = save_png(fig, Path(out_dir) / f"{name}.png")
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------
# Compute and storage (notebook 05)
# ---------------------------------------------------------------------------------------------


def build_compute(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Figs. storage and computation, and the cost table at the two test areas and the paper's;
    Fig. scale and its table; the approximate maximum's table (with FAISS); Fig. frontier and its
    table."""
    from wag.figures import compute as fc
    from wag.studies import compute

    sources = compute.run({"quick": quick})
    marks = fc.area_marks()
    paths = [
        _save(fc.fig_storage(fc.AREAS_KM2, marks=marks), out_dir, "fig_storage"),
        _save(fc.fig_computation(fc.AREAS_KM2, sources, marks=marks), out_dir, "fig_computation"),
    ]
    paths += write_table(
        fc.cost_frame(sources),
        out_dir,
        "compute",
        note=(
            "Paper (Section 'Computation and Storage'): 1.28 s per step for WAG and about 3.8 min "
            "for CVM-Net on the Chicago area (256 x 256 tiles of 66 m, 285 km^2); storage assumes "
            f"{fc.PAPER_EMBED_DIM} float32 values per image."
        ),
    )
    return paths + _build_scale(out_dir, quick, runs_dir)


def _build_scale(out_dir: Path, quick: bool, runs_dir: Path) -> list[Path]:
    """Fig. scale and Table scale, Table ivf (with FAISS: the scale extra), Fig. frontier and
    Table frontier."""
    from wag.figures.frontier import fig_frontier, frontier_table
    from wag.figures.scale import fig_scale
    from wag.studies import frontier, ivf, scale
    from wag.tiles.maxsearch import has_faiss

    conf = {"quick": quick, "runs_dir": runs_dir}
    res = scale.run(conf)
    paths = [_save(fig_scale(res.data), out_dir, "fig_scale")]
    paths += write_table(scale.scale_frame(res.data), out_dir, "scale", note=res.note)
    if has_faiss():  # the approximate max(s) on real embeddings (the scale extra)
        res = ivf.run({**conf, "progress": False})
        paths += write_table(res.data, out_dir, "ivf", note=res.note, floatfmt=".3g")
    res = frontier.run(conf)
    paths.append(_save(fig_frontier(res.data), out_dir, "fig_frontier"))
    paths += write_table(
        frontier_table(res.data), out_dir, "frontier", note=res.note, floatfmt=".3g"
    )
    return paths


# ---------------------------------------------------------------------------------------------
# Loss ablation (notebook 01) and measurement model (notebook 02)
# ---------------------------------------------------------------------------------------------


def build_loss(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Table retrieval (loss ablation) and the top-5 pictures of the baseline and trinomial
    networks."""
    from wag.figures.retrieval import fig_examples, loss_table
    from wag.figures.style import NETWORK_LABELS
    from wag.studies import losses

    res = losses.run({"quick": quick, "runs_dir": runs_dir, "train": train})
    paths = write_table(
        loss_table(res["results"]),
        out_dir,
        "retrieval",
        note="Recall in percent on test queries of the default synthetic Chicago (seed 0), a "
        "world the networks never saw (they trained on worlds 1000-1031); database: the test "
        "region's tiles (quick mode: a corner of it). Paper: VIGOR's network (binomial loss, "
        "no trinomial training) reaches 41.1 % recall@1 on positive and 3.7 % on "
        "semi-positive queries.",
        floatfmt=".1f",
    )
    for net, pictures in res["pictures"].items():
        title = f"Top-5 tiles, {NETWORK_LABELS[net]} network (own tile framed in green)"
        paths.append(_save(fig_examples(pictures, title), out_dir, f"fig_retrieval_{net}"))
    return paths


def build_measurement(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Figs. base_meas_model, our_meas_model, the goodness-of-fit figure and the fit table; Fig.
    sensitivity and its table (the sigma and beta sweeps over unseen worlds); Fig. offsets and its
    table."""
    from wag.figures.measurement import measurement_figures, measurement_fit_frame
    from wag.studies import measurement

    pairs = measurement.run({"quick": quick})
    paths = [_save(fig, out_dir, name) for name, fig in measurement_figures(pairs).items()]
    paths += write_table(
        measurement_fit_frame(pairs),
        out_dir,
        "measurement_fit",
        note="Validation pairs (positive + semi-positive) of the networks' validation worlds "
        "(Chicago seeds 1900-1901, never an experiment world); "
        "maximum-likelihood fits (wag.filter.measurement). KS: Kolmogorov-Smirnov statistic "
        "(lower is better); log-likelihoods compare models of the same variable only.",
        floatfmt=".3f",
    )
    paths += build_sensitivity(out_dir, quick, runs_dir)
    paths += build_offsets(out_dir, quick)
    return paths


def build_sensitivity(out_dir: Path, quick: bool, runs_dir: Path) -> list[Path]:
    """Fig. sensitivity and its table: the sigma and beta sweeps
    (:func:`wag.studies.sensitivity.sensitivity_results`)."""
    from wag.figures.sensitivity import fig_sensitivity
    from wag.studies import sensitivity

    sens = sensitivity.run({"quick": quick, "runs_dir": runs_dir, "progress": not quick})
    title = "Sensitivity (quick mode: synthetic similarity, 1 world)" if quick else None
    paths = [_save(fig_sensitivity(sens["table"], title=title), out_dir, "fig_sensitivity")]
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
    return paths


def build_offsets(out_dir: Path, quick: bool) -> list[Path]:
    """Fig. offsets and its table (``wag offsets``): how sharply each network's similarity peaks
    at the agent (:func:`wag.studies.offsets.offsets_result`)."""
    from wag.figures.offsets import fig_offsets, offsets_table
    from wag.studies.offsets import offsets_result

    res = offsets_result(quick)
    paths = [_save(fig_offsets(res), out_dir, "fig_offsets")]
    paths += write_table(
        offsets_table(res),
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


def build_chicago(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Figs. path, bam, err_conv, mse_conv, exp_pf, vig_conv, err_paths and pf_grid; Tables
    pf_grid and summary_results."""
    from wag.experiments.table import aggregate
    from wag.figures.cities import chicago_figures
    from wag.figures.filters import fig_pf_grid, pf_grid_table
    from wag.figures.tables import summary_results_frame
    from wag.studies import chicago
    from wag.studies.runs import FULL_WORLDS

    res = chicago.run({"quick": quick, "runs_dir": runs_dir})
    paths = [_save(fig, out_dir, name) for name, fig in chicago_figures(res.views).items()]
    paths.append(_save(fig_pf_grid(res.comparison), out_dir, "fig_pf_grid"))
    paths += write_table(
        pf_grid_table(res.comparison),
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
        summary_results_frame(aggregate(res.summaries)),
        out_dir,
        "summary_results",
        note=f"Ours ({mode}): median [min-max] over "
        + ("seeds" if quick else f"runs in the unseen world seeds {list(FULL_WORLDS)} x seeds")
        + "; the networks were trained on worlds 1000-1031 only; paper: Table summary_results. "
        "Convergence: first step from which the RMS particle distance to the truth stays "
        "below one tile (60 m); '-' = did not converge.",
    )
    return paths


def build_singapore(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Fig. sing_path and Table sing_acc."""
    from wag.experiments.table import aggregate
    from wag.figures.cities import singapore_figures
    from wag.figures.tables import sing_acc_frame
    from wag.studies import singapore

    res = singapore.run({"quick": quick, "runs_dir": runs_dir})
    paths = [_save(fig, out_dir, name) for name, fig in singapore_figures(res.views).items()]
    paths += write_table(
        sing_acc_frame(aggregate(res.summaries)),
        out_dir,
        "sing_acc",
        note="Ours: median [min-max] over seeds; paper: Table sing_acc (CVM-Net's number is Hu et "
        "al.'s, quoted by the paper; the filter starts at the true location).",
    )
    return paths


def build_global(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Table global: the Chicago paths from no initial guess (a uniform prior over the map), WAG
    and the baseline with the particle filter and the exact grid filter."""
    from wag.experiments.table import aggregate
    from wag.figures.tables import global_frame
    from wag.studies import global_localisation
    from wag.studies.runs import QUICK_OVERRIDES
    from wag.system.presets import DEFAULTS

    res = global_localisation.run({"quick": quick, "runs_dir": runs_dir, "progress": not quick})
    particles = (QUICK_OVERRIDES if quick else DEFAULTS)["n_particles"]
    return write_table(
        global_frame(aggregate(res.data)),
        out_dir,
        "global",
        note=f"Global localisation ({res.note}): the Chicago paths from a uniform prior over the "
        f"whole map, no initial guess; {particles:,} particles or the grid filter's 15 m cells. "
        "Cells: median [min-max] over the runs; converged: runs whose RMS particle distance to "
        "the truth stays within one tile (60 m) from some step on, the convergence step the "
        "first such step; '-' = half the runs or more did not converge. The paper has no global "
        "runs (it starts from a prior).",
    )


def build_fov(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Table fov: the Chicago paths seen by a forward-facing pinhole camera with an unknown
    heading (issue 28): the pose-aware network and filter against the naive camera swap, the
    360-degree panorama and dead reckoning."""
    from wag.experiments.table import aggregate
    from wag.figures.tables import fov_frame
    from wag.studies import fov
    from wag.studies.runs import QUICK_OVERRIDES
    from wag.system.presets import DEFAULTS

    res = fov.run({"quick": quick, "runs_dir": runs_dir, "progress": not quick})
    particles = (QUICK_OVERRIDES if quick else DEFAULTS)["n_particles"]
    paths = [] if quick else _fov_diagnosis(out_dir)  # the real network and database only
    table = fov_frame(aggregate(res.data), res.data)
    return paths + write_table(table, out_dir, "fov", note=fov_note(res.note, particles))


def fov_note(mode: str, particles: int) -> str:
    """Table fov's note: which runs it holds (``mode``) and how to read it."""
    return (
        f"A limited field of view ({mode}): the Chicago paths seen by a forward-facing pinhole "
        f"camera of 90 or 72 degrees, from the paper's 2.97 km prior, {particles:,} particles "
        "over (x, y, heading) for the pose-aware systems (16 heading bins), the planar filter "
        "for the others. Errors: median [min-max] over the runs; converged: runs whose RMS "
        "particle distance to the truth stays within one tile (60 m) from some step on; '-' = "
        "half the runs or more did not converge. The heading errors are medians over the runs "
        "(once converged: over the converged runs' steps from their convergence step on)."
    )


#: Table fov_diagnosis's note (after the runs it covers).
FOV_DIAGNOSIS_NOTE = (
    "Ranks: among every (tile, heading bin) cell of the world's database, 0 the best; the true "
    "cell is the grid tile the agent stands in, at its heading's bin; the oracle tile is an "
    "aerial image centred on the agent (what training's positives look like), at the same bin, "
    "scored against the same database. Among tiles: each tile scored by its best bin, against "
    "the 360-degree wag network's rank of the same tile from the panorama at the same pose "
    "(65,536 tiles). Bins: the true tile's most similar bin against the true heading's."
)


def _fov_diagnosis(out_dir: Path) -> list[Path]:
    """Table fov_diagnosis (:func:`wag.studies.fov.diagnose`): why the pose-aware system
    converges or not, measured on the 90-degree paths."""
    from wag.figures.tables import fov_diagnosis_frame
    from wag.studies import fov

    res = fov.diagnose()
    note = f"The pose-aware network on the 90-degree paths ({res.note}). {FOV_DIAGNOSIS_NOTE}"
    return write_table(fov_diagnosis_frame(res.data), out_dir, "fov_diagnosis", note=note)


def build_kidnap(out_dir: Path, quick: bool, runs_dir: Path, train: bool = True) -> list[Path]:
    """Fig. kidnap and Tables kidnap and kidnap_cost: a kidnapped agent (the truth jumps 2 to 5
    km at step 60, the odometry not told), WAG with and without recovery and the grid filter
    with a mixing floor; and what recovery changes on the ordinary paths."""
    from wag.figures.runs import fig_kidnap
    from wag.figures.tables import kidnap_cost_frame, kidnap_frame
    from wag.studies import kidnap
    from wag.studies.runs import step_curves
    from wag.system.presets import KIDNAP_DEFAULTS

    res = kidnap.run({"quick": quick, "runs_dir": runs_dir, "progress": not quick})
    cost = kidnap.ordinary({"quick": quick, "runs_dir": runs_dir, "progress": not quick})
    step = (kidnap.QUICK_KIDNAP["kidnap"] if quick else KIDNAP_DEFAULTS)["step"]
    experiments = list(dict.fromkeys(res.data["experiment"]))
    errors = {e: step_curves(res.data, e, "error_m") for e in experiments}
    paths = [_save(fig_kidnap(errors, step), out_dir, "fig_kidnap")]
    target = kidnap.RECOVERY_TARGET_STEPS
    paths += write_table(
        kidnap_frame(res.data, target),
        out_dir,
        "kidnap",
        note=f"A kidnapping ({res.note}): the Chicago paths from the paper's 2.97 km prior; at "
        f"step {step} the true position jumps 2 to 5 km to another street and the odometry "
        "reports an ordinary step. Back: the error stays within one tile (60 m) for 3 steps "
        "in a row; recovery steps count from the jump, over the runs that came back; errors "
        "and injected particles: medians over the runs.",
    )
    paths += write_table(
        kidnap_cost_frame(cost.data),
        out_dir,
        "kidnap_cost",
        note=f"What recovery costs when nothing happens ({cost.note}): the ordinary Chicago "
        "paths, WAG without and with divergence detection and sensor resetting, the same "
        "worlds and filter seeds; medians over the runs (the convergence step's over the "
        "converged runs, '-' when half or more never converge).",
    )
    return paths


#: Builders in notebook order (then the studies beyond the paper).
GROUPS: dict[str, Builder] = {
    "loss": build_loss,
    "measurement": build_measurement,
    "chicago": build_chicago,
    "singapore": build_singapore,
    "compute": build_compute,
    "global": build_global,
    "fov": build_fov,
    "kidnap": build_kidnap,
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
    "fig_kidnap",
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
    "global",
    "kidnap",
    "kidnap_cost",
    "fov",
    "fov_diagnosis",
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
