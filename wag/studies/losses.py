"""The loss ablation (notebook 01): every network scored on one shared set of test queries.

* :func:`loss_ablation` scores every network of the ablation on one shared set of test queries
  (:mod:`wag.nn.evaluate`) and keeps a few queries with their top-5 tiles for the pictures;
  :func:`network_paths` finds (or, in full mode, trains) the networks;
* :func:`example_pictures` renders the tiles of those examples;
* :func:`run` does both for the networks the figures show.

:mod:`wag.figures.retrieval` draws the table (``loss_table``) and the pictures
(``fig_examples``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wag.config import merge
from wag.nn.shipped import resolve_checkpoint_path

#: Networks of the loss ablation: shipped checkpoints and the extra losses of the network issue,
#: each fine-tuned from the baseline like the trinomial network (the trinomial preset's schedule).
NETWORKS = ("baseline", "trinomial", "triplet", "infonce")
#: Queries per kind (positive, semi-positive) for the retrieval table, by quick mode.
RETRIEVAL_QUERIES = {True: 200, False: 500}
#: Quick mode's retrieval tiles: the test region's north-west QUICK_TILES_SIDE^2 tiles (256 of
#: Chicago's 2,304), which leaves time for enough queries that the semi-positive R@1 counts more
#: than one or two hits.
QUICK_TILES_SIDE = 16


def retrieval_tiles(world: Any, quick: bool) -> np.ndarray:
    """``(N,)`` int64 flat indices of the tiles the loss ablation ranks: the test region's tiles,
    or in quick mode its north-west corner of :data:`QUICK_TILES_SIDE` tiles a side."""
    test = np.asarray(world.tile_indices_of_split("test"), dtype=np.int64)
    if not quick:
        return test
    i, j = np.divmod(test, world.grid.cols)
    return test[(i < i.min() + QUICK_TILES_SIDE) & (j < j.min() + QUICK_TILES_SIDE)]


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
    (the tiles ranked: :func:`retrieval_tiles`).

    ``networks`` (``{name: checkpoint}``) defaults to :func:`network_paths`. Returns
    ``{"results": {net: {kind: RetrievalResult}}, "examples": {net: dict}}``
    (:func:`top5_examples`); ``wag.figures.retrieval.loss_table`` makes the table.
    """
    from wag.nn.checkpoint import checkpoint_for
    from wag.nn.embed import embed_tiles
    from wag.nn.evaluate import query_statistics, results_by_kind, sample_queries
    from wag.world.world import world_for

    world = world_for("chicago", 0)
    tiles = retrieval_tiles(world, quick)
    results, examples, rendered = {}, {}, {}
    for net, ckpt in (networks or network_paths(runs_dir, quick, retrain, train)).items():
        model, _ = checkpoint_for(ckpt)
        hw = tuple(model.config.pano_hw)
        if hw not in rendered:  # one query set per panorama size (the same locations: same seed)
            rendered[hw] = sample_queries(
                world, "test", RETRIEVAL_QUERIES[quick], 0, hw, tiles, progress=not quick
            )
        queries = rendered[hw]
        e, _ = embed_tiles(
            world,
            model,
            size_px=model.config.aerial_px,
            cache_dir=False,
            progress=not quick,
            indices=tiles,
        )
        stats = query_statistics(
            world, model, queries, tiles, tile_embeddings=e, progress=not quick
        )
        results[net] = results_by_kind(stats, world.grid)
        examples[net] = top5_examples(world, model, queries, tiles, e, n_examples)
    return {"results": results, "examples": examples}


def top5_examples(
    world: Any, model: Any, queries: Any, tiles: np.ndarray, e: np.ndarray, n_examples: int
) -> dict[str, Any]:
    """The first ``n_examples / 2`` positive and semi-positive ``queries`` with the five tiles
    (of ``tiles``, embedded as ``e``) most similar to each: ``{"panos", "tiles" (Q, 5) flat
    indices, "own", "own_offset_frac", "is_true", "sims", "kinds"}``."""
    from wag.nn.embed import embed_panoramas

    pick = np.concatenate([np.flatnonzero(queries.kind == k)[: n_examples // 2] for k in (1, 2)])
    sim = embed_panoramas(model, queries.panos[pick]) @ e.T
    top = np.argsort(-sim, axis=1)[:, :5]
    return {
        "panos": queries.panos[pick],
        "tiles": tiles[top],
        "own": queries.tile[pick],
        "own_offset_frac": world.grid.offset_in_tile(queries.xy[pick])[0] / world.grid.tile_m,
        "is_true": tiles[top] == queries.tile[pick][:, None],
        "sims": np.take_along_axis(sim, top, axis=1),
        "kinds": ["positive" if k == 1 else "semi_positive" for k in queries.kind[pick]],
    }


def example_pictures(world: Any, example: dict[str, Any], size_px: int = 96) -> dict[str, Any]:
    """``example`` (:func:`top5_examples`) with its tiles rendered at ``size_px``:
    ``"tile_images"`` ``(Q, 5, size_px, size_px, 3)`` and ``"own_images"`` ``(Q, ...)`` uint8."""

    def render(t: int) -> np.ndarray:
        return world.render_tile(*world.grid.ij_of_index(int(t)), size_px=size_px)

    tiles = np.stack([[render(t) for t in row] for row in example["tiles"]])
    own = np.stack([render(t) for t in example["own"]])
    return {**example, "tile_images": tiles, "own_images": own}


#: :func:`run`'s settings: quick mode, the runs folder (networks trained here), whether full mode
#: may train the extra losses it lacks, whether to retrain the baseline and trinomial networks,
#: the networks (``None``: :func:`network_paths`), the examples per network, the networks whose
#: examples are rendered and the size of their tiles (px).
DEFAULT_CONF: dict[str, Any] = {
    "quick": False,
    "runs_dir": "runs",
    "train": True,
    "retrain": False,
    "networks": None,
    "n_examples": 4,
    "shown": ("baseline", "trinomial"),
    "picture_px": 96,
}


def run(conf: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The loss ablation (``conf`` merged over :data:`DEFAULT_CONF`): :func:`loss_ablation`'s
    ``{"results", "examples"}`` and ``"pictures"``: ``{network: example_pictures(...)}`` for the
    networks of ``conf["shown"]``."""
    from wag.world.world import world_for

    c = merge(DEFAULT_CONF, conf, where="wag.studies.losses.run")
    res = loss_ablation(
        c["quick"], Path(c["runs_dir"]), c["n_examples"], c["retrain"], c["networks"], c["train"]
    )
    world = world_for("chicago", 0)
    res["pictures"] = {
        net: example_pictures(world, res["examples"][net], c["picture_px"]) for net in c["shown"]
    }
    return res
