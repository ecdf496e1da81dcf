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

:func:`run` is the study's entry (by default the networks of ``make table-styles``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from wag.config import merge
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
) -> dict[str, Any]:
    """Retrieval of every checkpoint on every world's test region (see the module doc).

    Returns ``{"networks": {label: {"checkpoint", "train_styles"}}, "worlds": {world:
    {"database", "n_database", "cells": {label: {"protocol": "same-area" | "cross-area",
    "positive": {...}, "semi_positive": {...}}}}}}``; each kind's dict is
    :class:`wag.retrieval.RetrievalResult`'s fields plus ``sim_true``, ``sim_max`` and
    ``far_miss_share``.
    """
    from wag.nn.checkpoint import load_checkpoint
    from wag.nn.evaluate import evaluate_networks, miss_breakdown
    from wag.world import load_world

    labels = labels or [Path(str(c)).stem for c in checkpoints]
    models = {lab: load_checkpoint(c) for lab, c in zip(labels, checkpoints, strict=True)}
    out: dict[str, Any] = {
        "networks": {
            lab: {"checkpoint": str(c), "train_styles": train_styles(models[lab][1])}
            for lab, c in zip(labels, checkpoints, strict=True)
        },
        "worlds": {},
        "n_queries": int(n_queries),
        "query_seed": int(query_seed),
        "world_seed": int(world_seed),
    }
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
}


def run(conf: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """:func:`style_retrieval` with ``conf`` merged over :data:`DEFAULT_CONF`."""
    c = merge(DEFAULT_CONF, conf, where="wag.studies.vigor_protocols.run")
    return style_retrieval(list(c.pop("checkpoints")), list(c.pop("worlds")), **c)


def style_table_md(result: dict[str, Any]) -> str:
    """The markdown table of a :func:`style_retrieval` result: one row per network and query
    kind, per world R@1 / R@10 (percent) and the median rank of the true tile (0 = first),
    same-area cells in bold; chance figures in the last row."""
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
