"""Data of the loss-ablation and measurement-model notebooks (01, 02): networks, queries, pairs.

* :func:`loss_ablation` scores every network of the ablation on one shared set of test queries
  (:mod:`wag.nn.evaluate`) and keeps a few queries with their top-5 tiles for the pictures;
  :func:`network_paths` finds (or, in full mode, trains) the networks.
* :func:`measurement_pairs` gathers validation pair statistics per network;
  :func:`measurement_figures` and :func:`measurement_fit_frame` turn them into the paper's
  Figs. base_meas_model / our_meas_model, a goodness-of-fit figure and a fit table.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from wag.nn.shipped import resolve_checkpoint_path

#: Networks of the loss ablation: shipped checkpoints and the extra losses of the network issue,
#: each fine-tuned from the baseline like the trinomial network (the trinomial preset's schedule).
NETWORKS = ("baseline", "trinomial", "triplet", "infonce")
NETWORK_LABELS = {
    "baseline": "binomial (baseline, = VIGOR's loss)",
    "trinomial": "trinomial (WAG)",
    "triplet": "soft-margin triplet (VIGOR)",
    "infonce": "InfoNCE",
}
#: Queries per kind (positive, semi-positive) for the retrieval table and the measurement fits.
RETRIEVAL_QUERIES = {True: 200, False: 500}
MEASUREMENT_PAIRS = {True: 60, False: 300}
#: Quick mode's retrieval database: the test region's north-west QUICK_DATABASE_SIDE^2 tiles
#: (256 of Chicago's 2,304), which leaves time for enough queries that the semi-positive R@1
#: counts more than one or two hits.
QUICK_DATABASE_SIDE = 16


def retrieval_database(world, quick: bool) -> np.ndarray:
    """``(N,)`` int64 flat indices of the loss ablation's tile database: the test region's tiles,
    or in quick mode its north-west corner of :data:`QUICK_DATABASE_SIDE` tiles a side."""
    test = np.asarray(world.tile_indices_of_split("test"), dtype=np.int64)
    if not quick:
        return test
    i, j = np.divmod(test, world.grid.cols)
    return test[(i < i.min() + QUICK_DATABASE_SIDE) & (j < j.min() + QUICK_DATABASE_SIDE)]


def trained_checkpoint(
    name: str, runs_dir: Path, train: bool, init: str | None = None
) -> Path | None:
    """A network trained by this project's training stage under ``runs_dir/train/ablation-<name>/``.

    ``name`` is ``baseline`` or ``trinomial`` (their presets) or an extra loss (``triplet``,
    ``infonce``: the trinomial preset's schedule, fine-tuned from the baseline, with that loss).
    ``init`` overrides the checkpoint a fine-tuning starts from. Trained when ``train`` and not
    there yet (the stage resumes an interrupted run); otherwise ``None`` if absent.
    """
    from wag.nn.train import train as train_stage
    from wag.nn.train import train_config

    out = Path(runs_dir) / "train" / f"ablation-{name}"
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
    return Path(
        train_stage(
            conf, out, preset=preset if not overrides.get("loss") else f"{preset}-schedule-{name}"
        )
    )


def network_paths(
    runs_dir: Path, quick: bool, retrain: bool = False, train: bool = True
) -> dict[str, str]:
    """``{network: checkpoint name or path}`` of the loss ablation.

    Every network is the shipped checkpoint (``make checkpoints`` trains all four), or retrained
    here when ``retrain``; an extra loss missing from the checkout is trained in full mode unless
    ``train`` is false (quick mode uses it only if already trained).
    """
    nets: dict[str, str] = {"baseline": "baseline", "trinomial": "trinomial"}
    # the extra losses ship too (make checkpoints); a checkout without them trains them here
    nets.update({n: n for n in NETWORKS[2:] if resolve_checkpoint_path(n).is_file()})
    if retrain:
        base = str(trained_checkpoint("baseline", runs_dir, train=True))
        nets = {
            "baseline": base,
            "trinomial": str(trained_checkpoint("trinomial", runs_dir, train=True, init=base)),
        }
    for loss in NETWORKS[2:]:
        if loss in nets and not retrain:
            continue
        path = trained_checkpoint(
            loss, runs_dir, train=train and not quick, init=nets["baseline"] if retrain else None
        )
        if path is not None:
            nets[loss] = str(path)
    return nets


def loss_ablation(
    quick: bool,
    runs_dir: Path,
    n_examples: int = 4,
    retrain: bool = False,
    networks: dict[str, str] | None = None,
    train: bool = True,
) -> dict:
    """Retrieval results of every network on one shared set of test queries, and top-5 examples
    (database: :func:`retrieval_database`).

    ``networks`` (``{name: checkpoint}``) defaults to :func:`network_paths`. Returns
    ``{"results": {net: {kind: RetrievalResult}}, "frame": DataFrame, "examples": {net: dict}}``.
    """
    from wag.figures.retrieval import retrieval_frame
    from wag.nn.checkpoint import checkpoint_for
    from wag.nn.embed import embed_panoramas, embed_tiles
    from wag.nn.evaluate import query_statistics, results_by_kind, sample_queries
    from wag.world.world import world_for

    world = world_for("chicago", 0)
    db = retrieval_database(world, quick)
    results, examples, rendered = {}, {}, {}
    for net, ckpt in (networks or network_paths(runs_dir, quick, retrain, train)).items():
        model, _ = checkpoint_for(ckpt)
        hw = tuple(model.config.pano_hw)
        if hw not in rendered:  # one query set per panorama size (the same locations: same seed)
            rendered[hw] = sample_queries(
                world, "test", RETRIEVAL_QUERIES[quick], 0, hw, db, progress=not quick
            )
        queries = rendered[hw]
        e, _ = embed_tiles(
            world,
            model,
            size_px=model.config.aerial_px,
            cache_dir=False,
            progress=not quick,
            indices=db,
        )
        stats = query_statistics(world, model, queries, db, tile_embeddings=e, progress=not quick)
        results[net] = results_by_kind(stats, world.grid)
        pick = np.concatenate(
            [np.flatnonzero(queries.kind == k)[: n_examples // 2] for k in (1, 2)]
        )
        sim = embed_panoramas(model, queries.panos[pick]) @ e.T
        top = np.argsort(-sim, axis=1)[:, :5]
        examples[net] = {
            "panos": queries.panos[pick],
            "tiles": db[top],
            "own": queries.tile[pick],
            "own_offset_frac": world.grid.offset_in_tile(queries.xy[pick])[0] / world.grid.tile_m,
            "is_true": db[top] == queries.tile[pick][:, None],
            "sims": np.take_along_axis(sim, top, axis=1),
            "kinds": ["positive" if k == 1 else "semi_positive" for k in queries.kind[pick]],
        }
    return {
        "results": results,
        "examples": examples,
        "frame": retrieval_frame(results, "baseline", NETWORK_LABELS),
    }


def fig_examples(world, example: dict, title: str, size_px: int = 96):
    """Fig. of a few queries with their top-5 tiles (tiles rendered at ``size_px``)."""
    from wag.figures.retrieval import fig_retrieval_examples

    def render(t: int) -> np.ndarray:
        return world.render_tile(*world.grid.ij_of_index(int(t)), size_px=size_px)

    tiles = np.stack([[render(t) for t in row] for row in example["tiles"]])
    own = np.stack([render(t) for t in example["own"]])
    return fig_retrieval_examples(
        example["panos"],
        tiles,
        example["is_true"],
        example["sims"],
        example["kinds"],
        title,
        own_tiles=own,
        own_offset_frac=example["own_offset_frac"],
    )


def measurement_pairs(quick: bool, checkpoints: dict[str, str] | None = None) -> dict[str, dict]:
    """Validation pair statistics per network
    (``{"baseline": checkpoint, "trinomial": checkpoint}``, the shipped ones by default), on the
    validation worlds the experiments fit their models on
    (:func:`wag.experiments.inputs.fit_worlds` of each network; never an experiment world).

    The same as :func:`wag.experiments.inputs.validation_pairs` for each network (same queries
    for the same worlds, so the same fits as the experiments' ``measurement_fit``), with the query
    panoramas rendered once for all networks. Values: ``{"xy", "kind", "sim_true", "sim_max",
    "z", "dist_true", "rank", "world"}`` arrays.
    """
    from wag.nn.checkpoint import checkpoint_for
    from wag.system.fits import fit_worlds, validation_pairs

    checkpoints = checkpoints or {"baseline": "baseline", "trinomial": "trinomial"}
    out: dict[str, dict] = {}
    rendered: dict = {}
    for net, ckpt in checkpoints.items():
        model = checkpoint_for(ckpt)[0]
        out[net] = validation_pairs(
            model, fit_worlds(ckpt), MEASUREMENT_PAIRS[quick], not quick, queries=rendered
        )
    return out


def measurement_figures(pairs: dict[str, dict]) -> dict:
    """Figs. base_meas_model (baseline network's ``d``), our_meas_model (trinomial network's ``z``)
    and the goodness of fit of both, with the fitted parameters."""
    from wag.figures import measurement as fm
    from wag.filter.measurement import fit_exponential_beta, fit_gaussian_sigma

    b, t = pairs["baseline"], pairs["trinomial"]
    beta, sigma = fit_exponential_beta(b["dist_true"]), fit_gaussian_sigma(t["z"])
    return {
        "fig_base_meas_model": fm.fig_base_meas_model(
            b["dist_true"][b["kind"] == 1], b["dist_true"][b["kind"] == 2], beta
        ),
        "fig_our_meas_model": fm.fig_our_meas_model(
            t["z"][t["kind"] == 1], t["z"][t["kind"] == 2], sigma
        ),
        "fig_meas_goodness_of_fit": fm.fig_meas_goodness_of_fit(
            b["dist_true"], t["z"], beta, sigma
        ),
    }


def measurement_fit_frame(pairs: dict[str, dict]) -> pd.DataFrame:
    """Both models fitted on both networks' validation pairs: parameter, KS statistic,
    log-likelihood."""
    from wag.filter.measurement import ExponentialModel, GaussianModel, goodness_of_fit

    rows = []
    for net, p in pairs.items():
        for model in (ExponentialModel.fit(p["dist_true"]), GaussianModel.fit(p["z"])):
            values = p["dist_true"] if isinstance(model, ExponentialModel) else p["z"]
            rep = goodness_of_fit(model, values)
            rows.append(
                {
                    "network": NETWORK_LABELS.get(net, net),
                    "model": "exponential on d (Eq. 3)"
                    if isinstance(model, ExponentialModel)
                    else "Gaussian on z (Eq. 4)",
                    "parameter": (
                        f"beta = {model.beta:.3f}"
                        if isinstance(model, ExponentialModel)
                        else f"sigma = {model.sigma:.4f} (paper 0.1)"
                    ),
                    "pairs": rep.n,
                    "KS statistic": rep.ks_statistic,
                    "log-likelihood per pair": rep.loglik_per_sample,
                }
            )
    return pd.DataFrame(rows)
