"""The loss ablation: retrieval table on positive and semi-positive queries, and top-5 pictures.

Paper, Section "Trinomial loss": VIGOR's network (binomial loss) reaches 41.1 % recall@1 on
positive pairs but only 3.7 % on semi-positive ones; the trinomial loss adds a term for
semi-positive pairs so that an off-centre ground image still finds its tile, which is what a
coarse database needs.

The results and the examples' rendered tiles come from :mod:`wag.studies.losses`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from wag.figures.style import NETWORK_LABELS, new_grid

#: The paper's recall@1 of VIGOR's network (no trinomial training), in percent.
PAPER_RECALL_1 = {"positive": 41.1, "semi_positive": 3.7}
KIND_LABELS = {"positive": "positive", "semi_positive": "semi-positive"}


def retrieval_frame(
    results: Mapping[str, Mapping[str, object]],
    paper_network: str = "baseline",
    labels: Mapping[str, str] | None = None,
) -> pd.DataFrame:
    """One row per (network, query kind): recalls and hit rate in percent, the paper's recall@1
    beside.

    Args:
        results: ``{network: {"positive": RetrievalResult, "semi_positive": RetrievalResult}}``
            (:func:`wag.nn.evaluate.evaluate_retrieval`).
        paper_network: the network the paper's 41.1 % / 3.7 % belong to (no trinomial training).
        labels: display names of the networks.
    """
    rows = []
    for net, by_kind in results.items():
        for kind, r in by_kind.items():
            rows.append(
                {
                    "network": (labels or {}).get(net, net),
                    "queries": KIND_LABELS.get(kind, kind),
                    "n": r.n_queries,
                    "database": r.n_database,
                    "R@1 (%)": 100 * r.recall_1,
                    "R@5 (%)": 100 * r.recall_5,
                    "R@10 (%)": 100 * r.recall_10,
                    "R@1% (%)": 100 * r.recall_1pct,
                    "hit rate (%)": 100 * r.hit_rate,
                    "paper R@1 (%)": f"{PAPER_RECALL_1[kind]:g} (VIGOR net)"
                    if net == paper_network and kind in PAPER_RECALL_1
                    else "",
                }
            )
    return pd.DataFrame(rows)


def loss_table(results: Mapping[str, Mapping[str, object]]) -> pd.DataFrame:
    """Table retrieval of the loss ablation (:func:`wag.studies.losses.loss_ablation`'s
    ``"results"``): :func:`retrieval_frame` with the paper's numbers beside the baseline and the
    networks' names (:data:`wag.figures.style.NETWORK_LABELS`)."""
    return retrieval_frame(results, "baseline", NETWORK_LABELS)


def fig_examples(pictures: Mapping[str, Any], title: str) -> Figure:
    """Fig. of a few queries with their top-5 tiles, from one network's rendered examples
    (:func:`wag.studies.losses.example_pictures`)."""
    return fig_retrieval_examples(
        pictures["panos"],
        pictures["tile_images"],
        pictures["is_true"],
        pictures["sims"],
        pictures["kinds"],
        title,
        own_tiles=pictures["own_images"],
        own_offset_frac=pictures["own_offset_frac"],
    )


def fig_retrieval_examples(
    panoramas: np.ndarray,
    top_tiles: np.ndarray,
    is_true: np.ndarray,
    top_sims: np.ndarray,
    kinds: list[str],
    title: str,
    own_tiles: np.ndarray | None = None,
    own_offset_frac: np.ndarray | None = None,
) -> Figure:
    """Query panoramas with their top-5 tiles; the query's own tile is framed in green.

    Args:
        panoramas: ``(Q, H, W, 3)`` uint8 query panoramas (north at the centre column or as
            rendered).
        top_tiles: ``(Q, K, h, w, 3)`` uint8 images of the ``K`` best tiles, best first.
        is_true: ``(Q, K)`` bool, whether each retrieved tile is the one the query stands in.
        top_sims: ``(Q, K)`` cosine similarities.
        kinds: ``Q`` labels (``"positive"`` / ``"semi_positive"``).
        own_tiles: ``(Q, h, w, 3)`` the tile each query stands in, shown in a last column.
        own_offset_frac: ``(Q, 2)`` the query's offset from its tile's centre (east, north) as a
            fraction of the tile side, drawn as a dot on the own tile with the positive box
            (``|dx|, |dy| < 1/4``) dashed.
    """
    q, k = top_tiles.shape[:2]
    if (
        panoramas.shape[0] != q
        or is_true.shape != (q, k)
        or top_sims.shape != (q, k)
        or len(kinds) != q
    ):
        raise ValueError(
            f"inconsistent shapes: panoramas {panoramas.shape}, top_tiles {top_tiles.shape}, "
            f"is_true {is_true.shape}, top_sims {top_sims.shape}, {len(kinds)} kinds"
        )
    extra = 0 if own_tiles is None else 1
    cols = k + 1 + extra
    fig, axes = new_grid(
        q, cols, (2.0 * (cols + 3), 1.9 * q), gridspec_kw={"width_ratios": [4] + [1] * (k + extra)}
    )
    h, w = top_tiles.shape[2:4]
    for r in range(q):
        ax = axes[r * cols]
        ax.imshow(panoramas[r])
        found = np.flatnonzero(is_true[r])
        rank = f"own tile at rank {found[0] + 1}" if len(found) else f"own tile not in the top {k}"
        ax.set_title(f"{KIND_LABELS.get(kinds[r], kinds[r])} query: {rank}", fontsize=8.5)
        for c in range(k):
            a = axes[r * cols + 1 + c]
            a.imshow(top_tiles[r, c])
            a.set_title(f"#{c + 1}  s={top_sims[r, c]:.2f}", fontsize=8)
            if is_true[r, c]:
                a.add_patch(
                    Rectangle((0, 0), w - 1, h - 1, fill=False, edgecolor="#00c000", linewidth=4)
                )
        if own_tiles is not None:
            a = axes[r * cols + cols - 1]
            a.imshow(own_tiles[r])
            a.set_title("own tile", fontsize=8, color="#008000")
            if own_offset_frac is not None:
                fx, fy = own_offset_frac[r]
                a.plot(
                    [(0.5 + fx) * w - 0.5],
                    [(0.5 - fy) * h - 0.5],
                    marker="o",
                    color="#ff2020",
                    markeredgecolor="white",
                    markersize=7,
                )
                a.add_patch(
                    Rectangle(
                        (0.25 * w - 0.5, 0.25 * h - 0.5),
                        0.5 * w,
                        0.5 * h,
                        fill=False,
                        edgecolor="white",
                        linestyle="--",
                        linewidth=1.0,
                    )
                )
            for side in a.spines.values():
                side.set_edgecolor("#00c000")
                side.set_linewidth(2.5)
    for a in axes:
        a.set_xticks([])
        a.set_yticks([])
        a.grid(False)
    fig.suptitle(title, fontsize=11)
    return fig
