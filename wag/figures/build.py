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

import numpy as np
import pandas as pd

from wag.figures import compute as fc
from wag.figures.style import save_png
from wag.io import write_text

Builder = Callable[[Path, bool, Path], list[Path]]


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
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def write_table(frame: pd.DataFrame, out_dir: Path, name: str, note: str = "") -> list[Path]:
    """Write ``table_<name>.md`` (a Markdown table, then ``note``) and ``table_<name>.csv``."""
    md = Path(out_dir) / f"table_{name}.md"
    csv = md.with_suffix(".csv")
    write_text(md, markdown_table(frame) + ("\n" + note.strip() + "\n" if note else ""))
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

    return {f"Singapore grid ({SINGAPORE.grid.area_km2:.1f} km$^2$)": SINGAPORE.grid.area_km2,
            f"Chicago grid ({CHICAGO.grid.area_km2:.0f} km$^2$)": CHICAGO.grid.area_km2}


def measured_similarity_times(quick: bool, dims: tuple[int, ...] = (128, fc.PAPER_EMBED_DIM),
                              seed: int = 0) -> dict[int, float]:
    """Seconds per similarity on this machine with the filter's :class:`wag.similarity.TileEmbeddings`
    (float32), per embedding size: ``{dim: s}``.

    The database holds ``2^16 / (dim / 128)`` tiles (32 MB; a quarter of that in quick mode) so it
    fits in memory at any ``dim``. Timed single-threaded as CPU time of the calling thread
    (``time.thread_time``), median of repeats: wall time on a shared machine mostly measures the
    other jobs.
    """
    import time

    import torch

    from wag.similarity import TileEmbeddings

    rng = np.random.default_rng(seed)
    out = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for dim in dims:
            n = max(1024, (65536 * 128) // dim // (4 if quick else 1))
            out[dim] = fc.measure_seconds_per_similarity(lambda e: TileEmbeddings(e).similarity, n, dim, rng,
                                                         repeats=5 if quick else 21, clock=time.thread_time)
    finally:
        torch.set_num_threads(threads)
    return out


def similarity_time_sources(quick: bool) -> dict[str, float]:
    """``{source: seconds per similarity}``: the paper's, then this machine's per embedding size."""
    sources = {"paper": fc.PAPER_SECONDS_PER_SIMILARITY}
    sources.update({f"this machine (1 thread), D={d}": s for d, s in measured_similarity_times(quick).items()})
    return sources


def build_compute(out_dir: Path, quick: bool, runs_dir: Path) -> list[Path]:
    """Figs. storage and computation, and the cost table at the two test areas and the paper's."""
    sources = similarity_time_sources(quick)
    marks = area_marks()
    paths = [_save(fc.fig_storage(AREAS_KM2, marks=marks), out_dir, "fig_storage"),
             _save(fc.fig_computation(AREAS_KM2, sources, marks=marks), out_dir, "fig_computation")]
    paths += write_table(cost_frame(sources), out_dir, "compute",
                         note=("Paper (Section 'Computation and Storage'): 1.28 s per step for WAG and about 3.8 min "
                               "for CVM-Net on the Chicago area (256 x 256 tiles of 66 m, 285 km^2); storage assumes "
                               f"{fc.PAPER_EMBED_DIM} float32 values per image."))
    return paths


def cost_frame(sources: dict[str, float]) -> pd.DataFrame:
    """The cost table (:func:`wag.figures.compute.cost_table`) at the test areas, as a DataFrame."""
    from wag.geo import CHICAGO, SINGAPORE

    areas = np.array([SINGAPORE.grid.area_km2, CHICAGO.grid.area_km2, fc.PAPER_CHICAGO_AREA_KM2])
    frame = pd.DataFrame(fc.cost_table(areas, {k: v for k, v in sources.items()}))
    frame.insert(0, "area", frame["area_km2"].map({areas[0]: "Singapore grid", areas[1]: "Chicago grid",
                                                   areas[2]: "paper's Chicago"}))
    rename = {f"step_s_{k}": f"s/step ({k})" for k in sources}
    return frame.rename(columns=rename | {"area_km2": "km^2", "storage_gb": "storage (GB)"})


# ---------------------------------------------------------------------------------------------
# Loss ablation (notebook 01) and measurement model (notebook 02)
# ---------------------------------------------------------------------------------------------

#: Networks of the loss ablation: shipped checkpoints and the extra losses of the network issue,
#: each fine-tuned from the baseline like the trinomial network (15 epochs, trinomial schedule).
NETWORKS = ("baseline", "trinomial", "triplet", "infonce")
NETWORK_LABELS = {"baseline": "binomial (baseline, = VIGOR's loss)", "trinomial": "trinomial (WAG)",
                  "triplet": "soft-margin triplet (VIGOR)", "infonce": "InfoNCE"}
#: Queries per kind (positive, semi-positive) for the retrieval table and the measurement fits.
RETRIEVAL_QUERIES = {True: 40, False: 500}
MEASUREMENT_PAIRS = {True: 60, False: 300}


def trained_checkpoint(name: str, runs_dir: Path, train: bool, init: str | None = None) -> Path | None:
    """A network trained by this project's training stage under ``runs_dir/train/<name>/``.

    ``name`` is ``baseline`` or ``trinomial`` (their presets) or an extra loss (``triplet``,
    ``infonce``: the trinomial preset's schedule, fine-tuned from the baseline, with that loss).
    ``init`` overrides the checkpoint a fine-tuning starts from. Trained when ``train`` and not
    there yet (the stage resumes an interrupted run); otherwise ``None`` if absent.
    """
    from wag.nn.train import train as train_stage
    from wag.nn.train import train_config

    out = Path(runs_dir) / "train" / name
    final = out / "final.pt"
    if final.exists() or not train:
        return final if final.exists() else None
    if name in ("baseline", "trinomial"):
        preset, overrides = name, {}
    else:
        preset, overrides = "trinomial", {"loss": {"name": name}}
    if init is not None and name != "baseline":
        overrides["init"] = init
    conf = train_config(preset, overrides)
    return Path(train_stage(conf, out, preset=preset if not overrides.get("loss") else f"{preset}-schedule-{name}"))


def network_paths(runs_dir: Path, quick: bool, retrain: bool = False) -> dict[str, str]:
    """``{network: checkpoint name or path}`` of the loss ablation.

    Baseline and trinomial are the shipped checkpoints, or retrained here when ``retrain``; the
    extra losses are trained in full mode (quick mode uses them only if already trained).
    """
    nets: dict[str, str] = {"baseline": "baseline", "trinomial": "trinomial"}
    if retrain:
        base = str(trained_checkpoint("baseline", runs_dir, train=True))
        nets = {"baseline": base, "trinomial": str(trained_checkpoint("trinomial", runs_dir, train=True, init=base))}
    for loss in NETWORKS[2:]:
        path = trained_checkpoint(loss, runs_dir, train=not quick, init=nets["baseline"] if retrain else None)
        if path is not None:
            nets[loss] = str(path)
    return nets


def loss_ablation(quick: bool, runs_dir: Path, n_examples: int = 4, retrain: bool = False,
                  networks: dict[str, str] | None = None) -> dict:
    """Retrieval results of every network on one shared set of test queries, and top-5 examples.

    ``networks`` (``{name: checkpoint}``) defaults to :func:`network_paths`. Returns
    ``{"results": {net: {kind: RetrievalResult}}, "frame": DataFrame, "examples": {net: dict}}``.
    """
    from wag.experiments.inputs import checkpoint_for, world_for
    from wag.figures.retrieval import retrieval_frame
    from wag.nn.embed import embed_panoramas, embed_tiles
    from wag.nn.evaluate import query_statistics, results_by_kind, sample_queries

    world = world_for("chicago", 0)
    db = np.asarray(world.tile_indices_of_split("test"), dtype=np.int64)
    results, examples, queries = {}, {}, None
    for net, ckpt in (networks or network_paths(runs_dir, quick, retrain)).items():
        model, _ = checkpoint_for(ckpt)
        if queries is None:  # one query set for every network (same panorama size by construction)
            queries = sample_queries(world, "test", RETRIEVAL_QUERIES[quick], 0, model.config.pano_hw, db,
                                     progress=not quick)
        e, _ = embed_tiles(world, model, size_px=model.config.aerial_px, cache_dir=False, progress=not quick,
                           indices=db)
        stats = query_statistics(world, model, queries, db, tile_embeddings=e, progress=not quick)
        results[net] = results_by_kind(stats, world.grid)
        pick = np.concatenate([np.flatnonzero(queries.kind == k)[: n_examples // 2] for k in (1, 2)])
        sim = embed_panoramas(model, queries.panos[pick]) @ e.T
        top = np.argsort(-sim, axis=1)[:, :5]
        examples[net] = {"panos": queries.panos[pick], "tiles": db[top], "own": queries.tile[pick],
                         "is_true": db[top] == queries.tile[pick][:, None],
                         "sims": np.take_along_axis(sim, top, axis=1),
                         "kinds": ["positive" if k == 1 else "semi_positive" for k in queries.kind[pick]]}
    return {"results": results, "examples": examples,
            "frame": retrieval_frame(results, "baseline", NETWORK_LABELS)}


def fig_examples(world, example: dict, title: str, size_px: int = 96):
    """Fig. of a few queries with their top-5 tiles (tiles rendered at ``size_px``)."""
    from wag.figures.retrieval import fig_retrieval_examples

    def render(t: int) -> np.ndarray:
        return world.render_tile(*world.grid.ij_of_index(int(t)), size_px=size_px)

    tiles = np.stack([[render(t) for t in row] for row in example["tiles"]])
    own = np.stack([render(t) for t in example["own"]])
    return fig_retrieval_examples(example["panos"], tiles, example["is_true"], example["sims"], example["kinds"],
                                  title, own_tiles=own)


def build_loss(out_dir: Path, quick: bool, runs_dir: Path) -> list[Path]:
    """Table retrieval (loss ablation) and the top-5 pictures of the baseline and trinomial networks."""
    from wag.experiments.inputs import world_for

    res = loss_ablation(quick, runs_dir)
    paths = write_table(res["frame"], out_dir, "retrieval",
                        note="Recall in percent on test queries of the synthetic Chicago (database: the test region's "
                             "tiles). Paper: VIGOR's network (binomial loss, no trinomial training) reaches 41.1 % "
                             "recall@1 on positive and 3.7 % on semi-positive queries.")
    world = world_for("chicago", 0)
    for net in ("baseline", "trinomial"):
        paths.append(_save(fig_examples(world, res["examples"][net],
                                        f"Top-5 tiles, {NETWORK_LABELS[net]} network (own tile framed in green)"),
                           out_dir, f"fig_retrieval_{net}"))
    return paths


def measurement_pairs(quick: bool, checkpoints: dict[str, str] | None = None) -> dict[str, dict]:
    """Validation pair statistics (:func:`wag.nn.evaluate.pair_similarities`) per network
    (``{"baseline": checkpoint, "trinomial": checkpoint}``, the shipped ones by default), on the
    world and split the experiments fit their measurement models on."""
    from wag.experiments.inputs import FIT_WORLD, checkpoint_for, world_for
    from wag.nn.evaluate import pair_similarities

    world = world_for(FIT_WORLD, 0)
    checkpoints = checkpoints or {"baseline": "baseline", "trinomial": "trinomial"}
    return {net: pair_similarities(world, checkpoint_for(ckpt)[0], "val", MEASUREMENT_PAIRS[quick], seed=0,
                                   progress=not quick) for net, ckpt in checkpoints.items()}


def measurement_figures(pairs: dict[str, dict]) -> dict:
    """Figs. base_meas_model (baseline network's ``d``), our_meas_model (trinomial network's ``z``)
    and the goodness of fit of both, with the fitted parameters."""
    from wag.figures import measurement as fm
    from wag.filter.measurement import fit_exponential_beta, fit_gaussian_sigma

    b, t = pairs["baseline"], pairs["trinomial"]
    beta, sigma = fit_exponential_beta(b["dist_true"]), fit_gaussian_sigma(t["z"])
    return {"fig_base_meas_model": fm.fig_base_meas_model(b["dist_true"][b["kind"] == 1], b["dist_true"][b["kind"] == 2],
                                                          beta),
            "fig_our_meas_model": fm.fig_our_meas_model(t["z"][t["kind"] == 1], t["z"][t["kind"] == 2], sigma),
            "fig_meas_goodness_of_fit": fm.fig_meas_goodness_of_fit(b["dist_true"], t["z"], beta, sigma)}


def measurement_fit_frame(pairs: dict[str, dict]) -> pd.DataFrame:
    """Both models fitted on both networks' validation pairs: parameter, KS statistic, log-likelihood."""
    from wag.filter.measurement import ExponentialModel, GaussianModel, goodness_of_fit

    rows = []
    for net, p in pairs.items():
        for model in (ExponentialModel.fit(p["dist_true"]), GaussianModel.fit(p["z"])):
            values = p["dist_true"] if isinstance(model, ExponentialModel) else p["z"]
            rep = goodness_of_fit(model, values)
            rows.append({"network": NETWORK_LABELS.get(net, net),
                         "model": "exponential on d (Eq. 3)" if isinstance(model, ExponentialModel)
                         else "Gaussian on z (Eq. 4)",
                         "parameter": (f"beta = {model.beta:.3f}" if isinstance(model, ExponentialModel)
                                       else f"sigma = {model.sigma:.4f} (paper 0.1)"),
                         "pairs": rep.n, "KS statistic": rep.ks_statistic, "log-likelihood per pair": rep.loglik_per_sample})
    return pd.DataFrame(rows)


def build_measurement(out_dir: Path, quick: bool, runs_dir: Path) -> list[Path]:
    """Figs. base_meas_model, our_meas_model, the goodness-of-fit figure and the fit table."""
    pairs = measurement_pairs(quick)
    paths = [_save(fig, out_dir, name) for name, fig in measurement_figures(pairs).items()]
    paths += write_table(measurement_fit_frame(pairs), out_dir, "measurement_fit",
                         note="Validation pairs (positive + semi-positive) of the synthetic Chicago's validation region; "
                              "maximum-likelihood fits (wag.filter.measurement). KS: Kolmogorov-Smirnov statistic "
                              "(lower is better); log-likelihoods compare models of the same variable only.")
    return paths


# ---------------------------------------------------------------------------------------------
# Chicago (notebook 03) and Singapore (notebook 04)
# ---------------------------------------------------------------------------------------------

#: Size of the overview maps (px, longest side).
MAP_PX = 2048


def chicago_figures(summaries: pd.DataFrame, runs_dir: Path, quick: bool, seed: int | None = None) -> dict:
    """Every Chicago figure from the runs in ``summaries``: ``{name: Figure}``.

    Figs. path, bam and exp_pf show one seed (``seed``, default the lowest); the per-step curves
    show the median and range over all seeds of C-1.
    """
    from wag.experiments.inputs import world_for
    from wag.experiments.presets import PAPER_CHICAGO
    from wag.figures import data as fd
    from wag.figures import runs as fr

    world = world_for("chicago", 0)
    bounds = world.grid.bounds
    c1 = summaries[summaries["experiment"] == "chicago-c1"]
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
        "fig_path": fr.fig_path(image, bounds, wag["truth_xy"], wag["estimate_xy"],
                                title=f"Paper Fig. path: true path and WAG's estimate (Chicago C-1, seed {seed})"),
        "fig_bam": fr.fig_bam(image, bounds, wag["initial_xy"], wag["initial_mean_xy"], wag["truth_xy"][0],
                              wag["final_xy"], wag["final_estimate_xy"], wag["truth_xy"][-1], zoom_image=zoom,
                              zoom_bounds=(zx - half, zy - half, zx + half, zy + half), zoom_half_m=half),
        "fig_err_conv": fr.fig_err_conv(pick(err, ("wag", "baseline")),
                                        {s: paper[s]["average_error_m"] for s in ("wag", "baseline")}),
        "fig_mse_conv": fr.fig_mse_conv(pick(rms, ("wag", "baseline")), world.grid.tile_m,
                                        {s: paper[s]["convergence_step"] for s in ("wag", "baseline")}),
        "fig_exp_pf": fr.fig_exp_pf(image, bounds, {"baseline": base["final_xy"], "wag": wag["final_xy"]},
                                    wag["truth_xy"][-1], {"baseline": base["final_estimate_xy"],
                                                          "wag": wag["final_estimate_xy"]},
                                    threshold_m=world.grid.tile_m),
        "fig_vig_conv": fr.fig_vig_conv(pick(err, ("wag", "no-trinomial")),
                                        {s: paper[s]["average_error_m"] for s in ("wag", "no-trinomial")}),
    }


def build_chicago(out_dir: Path, quick: bool, runs_dir: Path) -> list[Path]:
    """Figs. path, bam, err_conv, mse_conv, exp_pf, vig_conv and Table summary_results."""
    from wag.experiments.table import aggregate
    from wag.figures import data as fd
    from wag.figures.tables import summary_results_frame

    summaries = fd.ensure_runs(fd.CHICAGO_EXPERIMENTS, fd.SYSTEMS, runs_dir, quick)
    paths = [_save(fig, out_dir, name) for name, fig in chicago_figures(summaries, runs_dir, quick).items()]
    mode = "quick mode: synthetic similarity, few particles and steps, 1 seed" if quick else "full runs"
    paths += write_table(summary_results_frame(aggregate(summaries)), out_dir, "summary_results",
                         note=f"Ours ({mode}): median [min-max] over seeds; paper: Table summary_results. "
                              "Convergence: first step from which the RMS particle distance to the truth stays "
                              "below one tile (60 m); '-' = did not converge.")
    return paths


def singapore_figures(summaries: pd.DataFrame, runs_dir: Path, quick: bool, seed: int | None = None) -> dict:
    """Fig. sing_path for one seed of the WAG run: ``{name: Figure}``."""
    from wag.experiments.inputs import world_for
    from wag.figures import data as fd
    from wag.figures import runs as fr

    world = world_for("singapore", 0)
    rows = summaries[(summaries["experiment"] == "singapore") & (summaries["system"] == "wag")]
    seed = int(rows["seed"].min()) if seed is None else int(seed)
    wag = fd.clouds(runs_dir, "singapore", "wag", seed)
    image = fd.cached_map("singapore", 1024, quick)
    fig = fr.fig_sing_path(image, world.grid.bounds, wag["truth_xy"], wag["estimate_xy"])
    return {"fig_sing_path": fig}


def build_singapore(out_dir: Path, quick: bool, runs_dir: Path) -> list[Path]:
    """Fig. sing_path and Table sing_acc."""
    from wag.experiments.table import aggregate
    from wag.figures import data as fd
    from wag.figures.tables import sing_acc_frame

    summaries = fd.ensure_runs(["singapore"], ["wag", "baseline"], runs_dir, quick)
    paths = [_save(fig, out_dir, name) for name, fig in singapore_figures(summaries, runs_dir, quick).items()]
    paths += write_table(sing_acc_frame(aggregate(summaries)), out_dir, "sing_acc",
                         note="Ours: median [min-max] over seeds; paper: Table sing_acc (CVM-Net's number is Hu et "
                              "al.'s, quoted by the paper; the filter starts at the true location).")
    return paths


#: Builders in notebook order.
GROUPS: dict[str, Builder] = {
    "loss": build_loss,
    "measurement": build_measurement,
    "chicago": build_chicago,
    "singapore": build_singapore,
    "compute": build_compute,
}


def build(out_dir: str | Path, groups: list[str] | None = None, quick: bool = False,
          runs_dir: str | Path = "runs") -> list[Path]:
    """Run the builders of ``groups`` (default: all, in notebook order); return the written paths."""
    out_dir, runs_dir = Path(out_dir), Path(runs_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    chosen = list(GROUPS) if groups is None else groups
    unknown = [g for g in chosen if g not in GROUPS]
    if unknown:
        raise ValueError(f"unknown figure group(s) {unknown}; valid groups: {list(GROUPS)}")
    paths: list[Path] = []
    for g in chosen:
        paths += GROUPS[g](out_dir, quick, runs_dir)
    return paths
