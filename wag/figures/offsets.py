"""Fig. offsets and its table: how a network's similarity falls as the aerial crop moves away
from the agent (``wag offsets``; the data are :func:`wag.studies.offsets.offset_profiles`)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from wag.figures.style import new_grid


def fig_offsets(result: dict[str, Any]) -> Figure:
    """One map per network of the mean drop ``s(0) - s(offset)`` over the lattice of crop
    centres (east right, north up; the tile's footprint outlined), and on the right every
    network's median drop against the distance, with the quartiles shaded and ``sigma`` dashed.
    """
    nets = result["networks"]
    if not nets:
        raise ValueError("fig_offsets: the result holds no network")
    offsets = result["offsets"]
    axis = np.unique(offsets[:, 0])
    n = len(axis)
    fig, axes = new_grid(1, len(nets) + 1, (3.6 * len(nets) + 4.6, 3.8))
    vmax = max(float(np.max(r["mean_drop"])) for r in nets.values())
    half_tile = 30.0
    for ax, (name, r) in zip(axes, nets.items(), strict=False):
        img = np.asarray(r["mean_drop"]).reshape(n, n)  # rows from the north, as the lattice
        h = (axis[1] - axis[0]) / 2 if n > 1 else 1.0
        im = ax.imshow(
            img,
            extent=(axis[0] - h, axis[-1] + h, axis[0] - h, axis[-1] + h),
            cmap="viridis",
            vmin=0.0,
            vmax=vmax,
        )
        ax.plot(
            [-half_tile, half_tile, half_tile, -half_tile, -half_tile],
            [-half_tile, -half_tile, half_tile, half_tile, -half_tile],
            color="white",
            lw=1,
        )
        ax.plot(0, 0, "+", color="red", ms=10, mew=2)
        ax.set(
            title=f"{name}: mean s(0) - s(offset)",
            xlabel="crop centre east of the agent (m)",
            ylabel="north (m)",
        )
        fig.colorbar(im, ax=ax, shrink=0.8)
    bx = axes[-1]
    for name, r in nets.items():
        (line,) = bx.plot(r["radius_m"], r["drop_median"], "o-", ms=3, label=name)
        bx.fill_between(
            r["radius_m"], r["drop_q25"], r["drop_q75"], color=line.get_color(), alpha=0.15
        )
    sigma = next(iter(nets.values()))["sigma"]
    bx.axhline(sigma, color="grey", linestyle="--", label=f"sigma = {sigma:g}")
    bx.axvline(half_tile, color="grey", linestyle=":", label="half a tile (30 m)")
    bx.set(
        xlabel="distance of the crop centre from the agent (m)",
        ylabel="s(0) - s(offset), median and quartiles",
        title="the drop against the distance",
    )
    bx.legend(fontsize=7)
    q = len(next(iter(nets.values()))["argmax_m"])
    fig.suptitle(
        f"How sharply the similarity peaks at the agent: {q} street queries, world "
        f"{result['preset']} seed {result['world_seed']}, crops of one tile footprint"
    )
    return fig


def offsets_table(result: dict[str, Any]) -> pd.DataFrame:
    """One row per network of ``result`` (:func:`wag.studies.offsets.offset_profiles`): the
    queries, the median drop at 10, 20, 30 and 60 m (those on the lattice), the distance where
    the drop reaches sigma, and where the best crop lies."""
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
        for name, r in result["networks"].items()
    ]
    return pd.DataFrame(rows)
