"""VIGOR's two protocols on the synthetic city styles (``wag eval-styles``).

VIGOR (Zhu et al., CVPR 2021) trains on New York, Seattle, San Francisco and Chicago and tests
*same-area* (all four cities, disjoint regions) and *cross-area* (train on two cities, test on
the other two). Here the cities are the procedural styles of :mod:`wag.world.config`
(``manhattan``, ``seattle``, ``sanfrancisco``, ``chicago``), and Singapore, which no network is
trained on, is the transfer test of the paper's Table sing_acc.

:func:`style_retrieval` evaluates networks on each world's test region of the unseen world seed 0
(training uses seeds 1000 and up, so every region is unseen; a style a network trained on is a
*same-area* cell, the others *cross-area*). Each cell holds the recall figures of
:func:`wag.nn.evaluate.evaluate_retrieval` for positive and semi-positive queries and the mean
similarities of :func:`wag.nn.evaluate.miss_breakdown` (what the embedding separates in that
style). :func:`style_table_md` writes the table of ``docs/vigor_protocols.md``.

The database is the test region's tiles (48 x 48 = 2,304 in every training style), except in
Singapore, whose test region holds only 36 tiles: there it is the whole 16 x 16 grid, the map the
Singapore experiment localises in (chance: median rank 127.5, counting from 0).

**Pose-aware networks** (:class:`wag.nn.pose.PoseNet`, ReWAG, arXiv 2308.07432) take the same
protocols with a limited field of view and an unknown heading (:func:`pose_style_retrieval`):
each world's test queries (the same locations) are pinhole views at a heading ``U[0, 360)``
(:func:`wag.nn.evaluate_pose.sample_pose_queries`, by the checkpoint's own camera or another
fixed one, ``fov72`` say), ranked against every database tile at its ``K`` heading bins
(:func:`wag.nn.evaluate_pose.evaluate_pose_retrieval`). A cell then holds
:func:`wag.nn.pose_data.summarize_pose`'s figures (R@1 over (tile, heading), R@1 / R@5 over
tiles, the median heading error of the best match, the share whose own tile's best bin is the
true bin) and the median ranks of the true tile and of the true (tile, bin);
:func:`pose_table_md` writes their table.

:func:`run` is the study's entry (by default the networks of ``make table-styles``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wag.config import merge
from wag.errors import UserError
from wag.world.config import TRAINING_STYLES

#: The worlds of the protocol table: the four training styles, then the transfer test.
PROTOCOL_WORLDS = (*TRAINING_STYLES, "singapore")
#: Which database each world's queries are ranked in (see the module doc).
DATABASE = {"singapore": "city"}


def train_styles(meta: dict[str, Any]) -> list[str]:
    """The world presets a checkpoint was trained on (its init's included), in order."""
    from wag.nn.checkpoint import checkpoint_worlds

    out: list[str] = []
    for w in checkpoint_worlds(meta)["train"]:
        p = w.get("preset")
        if p and p not in out:
            out.append(str(p))
    return out


def style_retrieval(
    checkpoints: list[str],
    worlds: tuple[str, ...] | list[str] = PROTOCOL_WORLDS,
    n_queries: int = 500,
    query_seed: int = 0,
    world_seed: int = 0,
    progress: bool = True,
    labels: list[str] | None = None,
    camera: str | None = None,
) -> dict[str, Any]:
    """Retrieval of every checkpoint on every world's test region (see the module doc).

    Returns ``{"networks": {label: {"checkpoint", "train_styles"}}, "worlds": {world:
    {"database", "n_database", "cells": {label: {"protocol": "same-area" | "cross-area",
    "positive": {...}, "semi_positive": {...}}}}}}``; each kind's dict is
    :class:`wag.retrieval.RetrievalResult`'s fields plus ``sim_true``, ``sim_max`` and
    ``far_miss_share``. Pose-aware checkpoints: :func:`pose_style_retrieval` (``camera`` is for
    them only; a :class:`wag.errors.UserError` otherwise, or for pose and panorama networks
    mixed).
    """
    from wag.nn.checkpoint import load_checkpoint
    from wag.nn.evaluate import evaluate_networks, miss_breakdown
    from wag.world import load_world

    labels = labels or [Path(str(c)).stem for c in checkpoints]
    models = {lab: load_checkpoint(c) for lab, c in zip(labels, checkpoints, strict=True)}
    pose = [is_pose(meta) for _, meta in models.values()]
    if any(pose) and not all(pose):
        raise UserError(
            f"{', '.join(lab for lab, p in zip(labels, pose, strict=True) if p)}: pose-aware, "
            "the others panorama networks; evaluate them in separate calls"
        )
    out = _header(models, checkpoints, n_queries, query_seed, world_seed)
    if all(pose):
        return pose_style_retrieval(models, out, worlds, camera, progress)
    if camera is not None:
        raise UserError(
            f"--camera {camera}: a camera is for pose-aware checkpoints (wag train --camera); "
            f"{', '.join(labels)}: panorama networks, evaluated on north-aligned panoramas; "
            "drop --camera"
        )
    for name in worlds:
        world = load_world(name, seed=world_seed)
        database = DATABASE.get(name, "split")
        evaluated = evaluate_networks(
            world,
            {lab: models[lab][0] for lab in labels},
            "test",
            n_queries,
            query_seed,
            database,
            progress=progress,
        )
        cells = {}
        for lab, (res, stats) in evaluated.items():
            extra = miss_breakdown(stats, world.grid)
            seen = name in out["networks"][lab]["train_styles"]
            cells[lab] = {
                "protocol": "same-area" if seen else "cross-area",
                **{k: {**r.to_dict(), **extra.get(k, {})} for k, r in res.items()},
            }
        n_db = next(iter(evaluated.values()))[0]["positive"].n_database
        out["worlds"][name] = {"database": database, "n_database": n_db, "cells": cells}
    return out


def is_pose(meta: dict[str, Any]) -> bool:
    """Whether a checkpoint's ``meta`` (:func:`wag.nn.checkpoint.load_checkpoint`) is a pose
    network's."""
    from wag.nn.pose import is_pose_config

    return is_pose_config(meta.get("model_config"))


def _header(
    models: dict[str, tuple[Any, dict]],
    checkpoints: list[str],
    n_queries: int,
    query_seed: int,
    world_seed: int,
) -> dict[str, Any]:
    """A :func:`style_retrieval` result without its worlds' cells yet."""
    return {
        "networks": {
            lab: {"checkpoint": str(c), "train_styles": train_styles(models[lab][1])}
            for lab, c in zip(models, checkpoints, strict=True)
        },
        "worlds": {},
        "n_queries": int(n_queries),
        "query_seed": int(query_seed),
        "world_seed": int(world_seed),
    }


def pose_camera(metas: dict[str, dict[str, Any]], camera: str | None) -> str:
    """The fixed pinhole camera name the pose networks ``metas`` (label -> meta) are tested
    with: ``camera`` when given, else the one camera they were trained for. A one-line
    :class:`wag.errors.UserError` names a camera a pose network cannot take (the panorama, a
    range, an unknown name) or networks trained for different cameras."""
    from wag.world.camera import Camera

    if camera is None:
        own = {str(m.get("camera")) for m in metas.values()}
        if len(own) != 1:
            raise UserError(
                f"the pose networks were trained for different cameras {sorted(own)}: name the "
                "queries' camera with --camera, e.g. --camera fov90"
            )
        camera = own.pop()
        where = f"{', '.join(metas)} trained for {camera}"
    else:
        where = f"--camera {camera}"
    try:
        cam = Camera.from_name(camera)
    except ValueError:
        raise UserError(
            f"{where}: not a camera name; a pose-aware network takes a fixed pinhole camera "
            "fovNN, e.g. --camera fov90 or fov72"
        ) from None
    if cam.kind != "pinhole":
        raise UserError(
            f"{where}: a pose-aware network takes a limited-FOV pinhole camera, not the "
            "panorama; name one, e.g. --camera fov90 or fov72"
        )
    if cam.fov_range is not None:
        raise UserError(
            f"{where}, a range of fields of view: the queries need one; name it, e.g. "
            f"--camera fov{cam.fov_deg:g}"
        )
    return cam.name


def pose_style_retrieval(
    models: dict[str, tuple[Any, dict]],
    out: dict[str, Any],
    worlds: tuple[str, ...] | list[str],
    camera: str | None,
    progress: bool,
) -> dict[str, Any]:
    """:func:`style_retrieval` of pose networks (label -> ``(PoseNet, meta)``), into ``out``
    (its :func:`_header`): adds ``camera`` and each network's ``headings`` ``K``; each world's
    queries are rendered once per image size and shared by the networks, each cell's kinds
    (``positive``, ``semi_positive``, ``all``) hold :func:`wag.nn.pose_data.summarize_pose`'s
    figures plus ``median_rank_tile`` and ``median_rank_pose`` (0 = first)."""
    from wag.nn.evaluate_pose import evaluate_pose_retrieval, sample_pose_queries
    from wag.world import load_world
    from wag.world.camera import Camera

    name = pose_camera({lab: meta for lab, (_, meta) in models.items()}, camera)
    out["camera"] = name
    for lab, (model, _) in models.items():
        out["networks"][lab]["headings"] = int(model.config.headings)
    n, seed = out["n_queries"], out["query_seed"]
    for wname in worlds:
        world = load_world(wname, seed=out["world_seed"])
        database = DATABASE.get(wname, "split")
        split_tiles = np.asarray(world.tile_indices_of_split("test"), np.int64)
        queries: dict[tuple[int, int], Any] = {}
        cells = {}
        for lab, (model, _) in models.items():
            cam = Camera.from_name(name, tuple(model.config.ground_hw))
            if cam.size not in queries:
                queries[cam.size] = sample_pose_queries(
                    world, "test", n, seed, cam, split_tiles, progress=progress
                )
            res, stats = evaluate_pose_retrieval(
                world, model, cam, "test", n, seed, database, queries=queries[cam.size],
                progress=progress,
            )  # fmt: skip
            seen = wname in out["networks"][lab]["train_styles"]
            cells[lab] = {
                "protocol": "same-area" if seen else "cross-area",
                **{k: {**r, **_median_ranks(stats, k)} for k, r in res.items()},
            }
        n_db = len(split_tiles) if database == "split" else int(world.grid.n_tiles)
        out["worlds"][wname] = {"database": database, "n_database": n_db, "cells": cells}
    return out


def _median_ranks(stats: dict, kind: str) -> dict[str, float]:
    """Median 0-based ranks of the true tile and of the true (tile, bin) among the queries of
    ``kind`` (``"all"`` or a key of :data:`wag.nn.evaluate_pose.KINDS`) in
    :func:`wag.nn.evaluate_pose.pose_query_statistics`' arrays."""
    from wag.nn.evaluate_pose import KINDS

    m = np.ones(len(stats["kind"]), bool) if kind == "all" else stats["kind"] == KINDS[kind]
    return {
        "median_rank_tile": float(np.median(stats["rank_tile"][m])),
        "median_rank_pose": float(np.median(stats["rank_pose"][m])),
    }


#: :func:`run`'s settings: :func:`style_retrieval`'s arguments, by default the networks of
#: ``docs/vigor_protocols.md`` (``make table-styles``).
DEFAULT_CONF: dict[str, Any] = {
    "checkpoints": (
        "baseline",
        "trinomial",
        "multi-baseline",
        "multi-trinomial",
        "cross-baseline",
        "cross-trinomial",
    ),
    "worlds": PROTOCOL_WORLDS,
    "n_queries": 500,
    "query_seed": 0,
    "world_seed": 0,
    "progress": True,
    "labels": None,
    "camera": None,
}


def run(conf: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """:func:`style_retrieval` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.vigor_protocols.run")
    return style_retrieval(list(c.pop("checkpoints")), list(c.pop("worlds")), **c)


def style_table_md(result: dict[str, Any]) -> str:
    """The markdown table of a :func:`style_retrieval` result: one row per network and query
    kind, per world R@1 / R@10 (percent) and the median rank of the true tile (0 = first),
    same-area cells in bold; chance figures in the last row. A pose result (it names its
    ``camera``): :func:`pose_table_md`."""
    if "camera" in result:
        return pose_table_md(result)
    worlds = list(result["worlds"])
    nets = list(result["networks"])
    head = "| network (trained on) | queries | " + " | ".join(worlds) + " |"
    lines = [
        head,
        "|" + "---|" * (2 + len(worlds)),
    ]
    for lab in nets:
        styles = ", ".join(result["networks"][lab]["train_styles"]) or "?"
        for kind in ("positive", "semi_positive"):
            cells = []
            for w in worlds:
                c = result["worlds"][w]["cells"][lab]
                r = c[kind]
                txt = (
                    f"{100 * r['recall_1']:.1f} / {100 * r['recall_10']:.1f} / {r['median_rank']:g}"
                )
                cells.append(f"**{txt}**" if c["protocol"] == "same-area" else txt)
            name = f"{lab} ({styles})" if kind == "positive" else ""
            lines.append(f"| {name} | {kind.replace('_', '-')} | " + " | ".join(cells) + " |")
    chance = []
    for w in worlds:
        n = result["worlds"][w]["n_database"]
        chance.append(f"{100 / n:.2f} / {1000 / n:.1f} / {(n - 1) / 2:g}")
    lines.append("| chance | | " + " | ".join(chance) + " |")
    return "\n".join(lines) + "\n"


#: The columns of :func:`pose_table_md`: (header, cell key, scale, format).
POSE_COLUMNS = (
    ("R@1 pose", "r1_pose", 100.0, ".1f"),
    ("R@1 tile", "r1_tile", 100.0, ".1f"),
    ("R@5 tile", "r5_tile", 100.0, ".1f"),
    ("median tile rank", "median_rank_tile", 1.0, "g"),
    ("heading err (deg)", "heading_err_med_deg", 1.0, ".1f"),
    ("own bin", "own_bin_acc", 100.0, ".1f"),
)


def pose_table_md(result: dict[str, Any]) -> str:
    """The markdown table of a pose :func:`style_retrieval` result: one row per network, world
    and query kind with :data:`POSE_COLUMNS` (R@1 over (tile, heading), R@1 / R@5 over tiles and
    the own-bin share in percent; the true tile's median rank, 0 = first; the median heading
    error of the best match in degrees); a chance row per world (a uniformly random match: R@1
    ``1 / (N K)`` and ``1 / N``, R@5 ``5 / N``, rank ``(N - 1) / 2``, heading error 90, own bin
    ``1 / K``; ``K`` of the first network)."""
    lines = [
        "| network (trained on) | world | protocol | queries | "
        + " | ".join(h for h, *_ in POSE_COLUMNS)
        + " |",
        "|" + "---|" * (4 + len(POSE_COLUMNS)),
    ]
    for lab, net in result["networks"].items():
        name = f"{lab} ({', '.join(net['train_styles']) or '?'})"
        for w, d in result["worlds"].items():
            c = d["cells"][lab]
            for kind, first in (("positive", True), ("semi_positive", False)):
                nums = [format(scale * c[kind][key], f) for _, key, scale, f in POSE_COLUMNS]
                where = f"{w} | {c['protocol']}" if first else " | "
                lines.append(
                    f"| {name} | {where} | {kind.replace('_', '-')} | " + " | ".join(nums) + " |"
                )
                name = ""
    k = next(iter(result["networks"].values()))["headings"]
    for w, d in result["worlds"].items():
        n = d["n_database"]
        nums = [f"{100 / (n * k):.3g}", f"{100 / n:.2f}", f"{500 / n:.2f}", f"{(n - 1) / 2:g}"]
        lines.append(f"| chance | {w} | | | " + " | ".join([*nums, "90", f"{100 / k:.1f}"]) + " |")
    return "\n".join(lines) + "\n"
