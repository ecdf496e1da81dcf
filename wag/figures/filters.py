"""The particle filter's cloud beside the exact grid filter's posterior (notebook 03, README),
and their table; the data are :func:`wag.studies.chicago.filter_comparison`."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

#: Cells (or particles) below this many decades under the best are not drawn.
DECADES = 4
#: The columns of the comparison table, and how Table pf_grid names them.
TABLE_COLUMNS = {
    "error_m": "error (m)",
    "rms_to_truth_m": "RMS to truth (m)",
    "spread_m": "spread (m)",
    "mass_within_m": "mass within 60 m",
}


def fig_pf_grid(result: dict[str, Any]) -> Figure:
    """Top row: the particle cloud coloured by log10 weight relative to the best; bottom row: the
    grid's posterior mass in the same colours, at the same steps, each window 4 grid spreads
    (at least 600 m) around the grid's estimate. Green plus: the truth; red cross: the estimate.

    ``result``: :func:`wag.studies.chicago.filter_comparison`.
    """
    shown, truth = result["shown"], result["truth_xy"]
    x0, y0, x1, y1 = result["bounds"]
    pf, grid = result["steps"]["particles"], result["steps"]["grid"]
    fig = Figure(figsize=(4.3 * len(shown), 8.6), layout="constrained")
    axes = fig.subplots(2, len(shown), squeeze=False)
    for col, t in enumerate(shown):
        cloud = result["clouds"]["particles"][t]
        post = result["clouds"]["grid"][t]["posterior"]
        rel = (cloud["log_weights"] - cloud["log_weights"].max()) / np.log(10)
        order = np.argsort(rel)
        order = order[np.isfinite(rel[order])]  # zero-weight particles are not drawn
        axes[0, col].scatter(
            *cloud["xy"][order].T, c=rel[order], s=2, cmap="plasma", vmin=-DECADES, vmax=0
        )
        with np.errstate(divide="ignore"):
            level = np.ma.masked_less(np.log10(post / post.max()), -DECADES)
        axes[1, col].imshow(
            level,
            extent=(x0, x1, y0, y1),
            cmap="plasma",
            vmin=-DECADES,
            vmax=0,
            interpolation="nearest",
        )
        half = max(600.0, 4 * float(grid["spread_m"][t]))
        cx, cy = float(grid["estimate_x"][t]), float(grid["estimate_y"][t])
        for ax, s, name in ((axes[0, col], pf, "particles"), (axes[1, col], grid, "grid")):
            ax.plot(*truth[t], "+", color="limegreen", ms=14, mew=2)
            ax.plot(s["estimate_x"][t], s["estimate_y"][t], "x", color="red", ms=10, mew=2)
            ax.set(
                xlim=(cx - half, cx + half),
                ylim=(cy - half, cy + half),
                aspect="equal",
                xlabel="east (m)",
                ylabel="north (m)",
                title=f"step {t}, {name}: error {s['error_m'][t]:.0f} m, "
                f"spread {s['spread_m'][t]:.0f} m",
            )
    fig.suptitle(
        "The particle cloud (top) and the exact grid posterior (bottom), same inputs; "
        f"colours: log10 of the weight relative to the best (down to -{DECADES})"
    )
    return fig


def filter_comparison_table(result: dict[str, Any]) -> pd.DataFrame:
    """Both filters' error, RMS distance to the truth, spread and mass within one tile at the
    shown steps, side by side (columns ``(filter, column)``, the steps as the index)."""
    cols = list(TABLE_COLUMNS)
    shown = list(result["shown"])
    return pd.concat(
        {k: result["steps"][k].loc[shown, cols] for k in ("particles", "grid")}, axis=1
    )


def pf_grid_table(result: dict[str, Any]) -> pd.DataFrame:
    """Table pf_grid: :func:`filter_comparison_table` with a ``step`` column and the columns
    named ``"<filter>: <label>"``."""
    table = filter_comparison_table(result)
    table.columns = [f"{f}: {TABLE_COLUMNS[c]}" for f, c in table.columns]
    return table.rename_axis("step").reset_index()
