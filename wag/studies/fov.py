"""A limited field of view and an unknown heading (issue 28; ReWAG, Downes et al. 2023).

The experiments ``chicago-c{1,2,3}-fov90`` and ``-fov72`` drive the Chicago paths with a
forward-facing pinhole camera from the paper's 2.97 km prior and an unknown heading.
:func:`run` makes the missing runs of the camera systems (:data:`FOV_SYSTEMS`: the pose-aware
``rewag`` from a uniform heading and from a noisy compass, the naive ``fov-agnostic``, the
360-degree ``wag`` as the upper bound and dead reckoning as the floor) on the unseen worlds, and
returns their summaries with the note of the table; :func:`wag.figures.tables.fov_frame` draws
Table fov from them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from wag.config import merge
from wag.studies import Noted
from wag.studies.global_localisation import _span
from wag.studies.runs import FULL_WORLDS, study_runs

#: The camera experiments (the experiment group ``fov`` of ``wag run``).
FOV_EXPERIMENTS = tuple(f"chicago-c{k}-fov{f}" for f in (90, 72) for k in (1, 2, 3))
#: The systems compared, in the table's order.
FOV_SYSTEMS = ("rewag", "rewag-compass", "fov-agnostic", "wag", "odometry")
#: Systems run on some of the camera paths only (full mode, with the default systems): the
#: coarse-to-fine stage on the 90-degree paths (the pose network as its own fine network), and
#: the cross-style network (three styles, a randomised field of view) on the 72-degree ones.
FOV_PATH_SYSTEMS: dict[str, tuple[str, ...]] = {
    "rewag-fine": FOV_EXPERIMENTS[:3],
    "rewag-linear": FOV_EXPERIMENTS[:3],
    "rewag-cross": FOV_EXPERIMENTS[3:],
}
#: Filter seeds of full mode (in each of :data:`wag.studies.runs.FULL_WORLDS`).
FOV_SEEDS = (0, 1, 2)
#: Quick mode's path: C-1 with the 90-degree camera.
QUICK_EXPERIMENTS = ("chicago-c1-fov90",)

#: :func:`run`'s settings: quick mode (:data:`QUICK_EXPERIMENTS`, seed 0 of world 0, few
#: particles and steps, the synthetic similarity), the runs folder, the experiments (``None``:
#: every camera experiment, quick mode's one), systems, filter seeds and world seeds (full
#: mode), and progress bars.
DEFAULT_CONF: dict[str, Any] = {
    "quick": False,
    "runs_dir": "runs",
    "experiments": None,
    "systems": FOV_SYSTEMS,
    "seeds": FOV_SEEDS,
    "worlds": FULL_WORLDS,
    "progress": True,
}


def run(conf: Mapping[str, Any] | None = None) -> Noted:
    """The camera runs (``conf`` merged over :data:`DEFAULT_CONF`), made where missing
    (:func:`wag.studies.runs.study_runs`, no Rerun recordings but the first): one summary row
    per run (``data``) and the note of the table (which runs it covers)."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.fov.run")
    quick = bool(c["quick"])
    experiments = c["experiments"] or (QUICK_EXPERIMENTS if quick else FOV_EXPERIMENTS)
    summaries = study_runs(c, experiments, c["systems"], rerun=not quick)
    if not quick and tuple(c["systems"]) == FOV_SYSTEMS:
        extra = [
            study_runs(c, [e for e in experiments if e in paths], [system])
            for system, paths in FOV_PATH_SYSTEMS.items()
            if any(e in paths for e in experiments)
        ]
        summaries = pd.concat([summaries, *extra], ignore_index=True)
    if quick:
        mode = (
            "quick mode: synthetic similarity, few particles and steps, C-1 only, world 0, seed 0"
        )
    else:
        mode = f"unseen world seeds {_span(c['worlds'])} x filter seeds {_span(c['seeds'])}"
    return Noted(summaries, mode)


#: The diagnosis's world (full mode; the database of one world is embedded once).
DIAGNOSE_WORLDS = (0,)


def diagnose(conf: Mapping[str, Any] | None = None) -> Noted:
    """Why ``rewag`` converges or not (the issue's "find out why"): per camera path and world,
    over the route's steps, the rank among all ``n_tiles * K`` cells of the true cell (the
    grid tile the agent stands in, at its heading's bin) and of the same query against the aerial
    image centred on the agent (the tile oracle: what training's positives look like), the share
    of steps with each in the top 1 %, and the heading-bin confusion (the true tile's best bin is
    the true bin; within one bin). Full mode only (the real network and database); ``conf``:
    ``{"experiments": ..., "worlds": ..., "progress": ...}``."""
    c = merge(
        {"experiments": FOV_EXPERIMENTS[:3], "worlds": DIAGNOSE_WORLDS, "progress": False},
        conf,
        where="wag.studies.fov.diagnose",
    )
    rows = [
        _diagnose_route(experiment, int(w), bool(c["progress"]))
        for experiment in c["experiments"]
        for w in c["worlds"]
    ]
    return Noted(rows, f"unseen world seeds {_span(c['worlds'])}, every step of each route")


def _diagnose_route(experiment: str, world_seed: int, progress: bool) -> dict[str, Any]:
    """One row of :func:`diagnose`: the ranks of the true cell and of the oracle tile, and the
    true tile's rank among tiles for the pose network (each tile by its best bin) and for the
    360-degree ``wag`` network on the panoramas at the same poses."""
    import numpy as np

    from wag.experiments.inputs import prepare_inputs
    from wag.nn.checkpoint import checkpoint_for
    from wag.nn.embed import embed_aerial_images
    from wag.system.presets import make_config
    from wag.world.world import world_for

    conf = make_config(experiment, "rewag", {"world": {"seed": world_seed}})
    inp = prepare_inputs(conf, progress=progress)
    pano = prepare_inputs(make_config(experiment, "wag", {"world": {"seed": world_seed}}), False)
    k = inp.tiles.n_tiles // inp.grid.n_tiles
    tile = inp.grid.index_of_xy(inp.truth_xy)
    tbin = np.floor(inp.truth_heading_deg * k / 360.0 + 0.5).astype(np.int64) % k
    world = world_for(conf["world"]["preset"], world_seed)
    model = checkpoint_for(conf["system"]["checkpoint"])[0]
    px = int(model.config.aerial_px)
    centred = np.stack([world.render_aerial(xy, inp.grid.tile_m, px) for xy in inp.truth_xy])
    oracle = embed_aerial_images(model, centred).reshape(len(centred), k, -1)
    ranks: dict[str, list[int]] = {"grid": [], "oracle": [], "tile": [], "pano": []}
    offset = []
    for t in np.flatnonzero(tile >= 0):
        q = np.ascontiguousarray(inp.queries[t], dtype=np.float32)
        s = np.asarray(inp.tiles.similarity(q), dtype=np.float64)
        ranks["grid"].append(int(np.sum(s > s[tile[t] * k + tbin[t]])))
        ranks["oracle"].append(int(np.sum(s > float(oracle[t, tbin[t]] @ q))))
        best = s.reshape(-1, k).max(axis=1)
        ranks["tile"].append(int(np.sum(best > best[tile[t]])))
        p = np.asarray(pano.tiles.similarity(np.ascontiguousarray(pano.queries[t], np.float32)))
        ranks["pano"].append(int(np.sum(p > p[tile[t]])))
        own = int(np.argmax(s[tile[t] * k : (tile[t] + 1) * k]))
        offset.append((own - int(tbin[t]) + k // 2) % k - k // 2)
    g, o, tl, pn = (np.array(ranks[key]) for key in ("grid", "oracle", "tile", "pano"))
    off, n, n_tiles = np.array(offset), len(s), inp.grid.n_tiles
    return {
        "path": experiment,
        "world": world_seed,
        "steps": len(g),
        "cells": n,
        "true cell's median rank": float(np.median(g)),
        "oracle tile's median rank": float(np.median(o)),
        "true cell in the top 1 %": float(np.mean(g < n / 100)),
        "oracle tile in the top 1 %": float(np.mean(o < n / 100)),
        "true tile's median rank (its best bin)": float(np.median(tl)),
        "360-degree wag: true tile's median rank": float(np.median(pn)),
        "true tile in the top 1 % of tiles": float(np.mean(tl < n_tiles / 100)),
        "360-degree wag: in the top 1 %": float(np.mean(pn < n_tiles / 100)),
        "true tile's best bin is the true bin": float(np.mean(off == 0)),
        "within one bin": float(np.mean(np.abs(off) <= 1)),
    }
