"""Fig. frontier: accuracy against storage (notebook 05; issue 16, part 3).

The paper's storage argument (Fig. storage: about 175 times fewer images than sampling every
5 m) trades accuracy for storage: one embedding per 60 m tile keeps the estimate inside its tile.
This figure measures that trade on the Chicago paths and asks whether the coarse-to-fine stage
escapes it. One point per database, its runs' median final error and median error after
convergence against the number of stored embeddings (and their bytes), the similarity time per
step on the second axis:

* ``wag``: the paper's non-overlapping 60 m tiles (65,536 embeddings);
* ``wag-overlap30``, ``wag-overlap15``: overlapping 60 m crops every 30 m and 15 m (4 and 16
  times the embeddings), the VIGOR-style density the paper argues against;
* ``wag-tiles30``: a finer non-overlapping grid of 30 m tiles (4 times);
* ``triplet-overlap30``, ``triplet-overlap15``: the overlapping databases embedded by the
  triplet network, whose similarity peaks at the agent (the strongest dense competitors);
* ``wag-fine``: the 60 m tiles plus the fine stage (:mod:`wag.filter.fine`), which stores
  nothing more but embeds 169 crops of the imagery around the estimate at each step.

The points are :mod:`wag.studies.frontier`'s (``frontier_rows`` from the runs, ``window_study``
in quick mode); this module draws them and makes the table.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

from wag.figures.style import new_grid

#: Marker and colour of each database (the systems of
#: :data:`wag.studies.frontier.FRONTIER_SYSTEMS`).
_MARKERS = {
    "triplet-overlap30": "<",
    "triplet-overlap15": ">",
    "wag": "o",
    "wag-tiles30": "s",
    "wag-overlap30": "^",
    "wag-overlap15": "v",
    "wag-fine": "*",
}
_COLOURS = {
    "triplet-overlap30": "tab:purple",
    "triplet-overlap15": "tab:pink",
    "wag": "tab:blue",
    "wag-tiles30": "tab:brown",
    "wag-overlap30": "tab:orange",
    "wag-overlap15": "tab:red",
    "wag-fine": "tab:green",
}
#: Horizontal nudges (factors on the log axis) that keep databases of one size apart.
_NUDGE = {
    "wag": 0.93,
    "wag-fine": 1.07,
    "wag-tiles30": 0.86,
    "wag-overlap30": 0.95,
    "triplet-overlap30": 1.08,
    "wag-overlap15": 0.95,
    "triplet-overlap15": 1.08,
}


def fig_frontier(rows: pd.DataFrame, title: str | None = None) -> Figure:
    """Top row, one panel per path: the median final error (filled) and the median error after
    convergence (open) of each database against its stored embeddings (log axes; a run that
    never localises puts its database's final error in kilometres; the labels under the axis
    give the megabytes). Bottom row: the similarity time per step of each database (filled),
    and for the fine stage also its own time (open star), medians over the runs' steps."""
    if rows is None or len(rows) == 0:
        raise ValueError("fig_frontier needs frontier_rows; got none (run the systems first)")
    experiments = list(dict.fromkeys(rows["experiment"]))
    fig, axes = new_grid(2, len(experiments), (4.4 * len(experiments), 7.2))
    axes = np.asarray(axes).reshape(2, len(experiments))
    handles = {}
    for k, exp in enumerate(experiments):
        ax, tx = axes[0, k], axes[1, k]
        g = rows[rows["experiment"] == exp]
        for _, r in g.iterrows():
            sysname = r["system"]
            m, c = _MARKERS.get(sysname, "o"), _COLOURS.get(sysname, "black")
            size = 13 if m == "*" else 8
            x = float(r["n_embeddings"]) * _NUDGE.get(sysname, 1.0)
            (h,) = ax.plot(x, r["final_error_m"], m, color=c, ms=size, label=r["database"])
            handles.setdefault(r["database"], h)
            ax.plot(x, r["post_convergence_error_m"], m, mfc="none", color=c, ms=size)
            tx.plot(x, r["similarity_ms"], m, color=c, ms=size)
            if r["fine_ms"] > 0:
                tx.plot(x, r["similarity_ms"] + r["fine_ms"], m, mfc="none", color=c, ms=size)
        sizes = sorted({int(n) for n in g["n_embeddings"]})
        mb = {int(n): float(b) / 1e6 for n, b in zip(g["n_embeddings"], g["bytes"], strict=True)}
        for a in (ax, tx):
            a.set_xscale("log")
            a.set_yscale("log")
            a.set_xticks(sizes, [f"{n:,}\n{mb[n]:.0f} MB" for n in sizes])
            a.xaxis.set_minor_locator(NullLocator())
            a.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            a.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            a.yaxis.set_minor_locator(NullLocator())
            a.set_xlim(sizes[0] / 1.6, sizes[-1] * 1.6)
        ax.set_title(exp, fontsize=10)
        tx.set_xlabel("stored embeddings (float32, D = 128)")
        if k == 0:
            ax.set_ylabel("error (m): final (filled),\nafter convergence (open)")
            tx.set_ylabel("ms per step: similarity (filled),\n+ fine stage (open star)")
    fig.legend(
        list(handles.values()),
        list(handles),
        loc="outside lower center",
        ncol=min(4, len(handles)),
        fontsize=8,
        frameon=False,
    )
    fig.suptitle(title or "Accuracy against storage on the Chicago paths (medians over runs)")
    return fig


def frontier_table(rows: pd.DataFrame) -> pd.DataFrame:
    """The rows as the README and the notebook show them."""
    cols = {
        "experiment": "path",
        "database": "database",
        "n_runs": "runs",
        "n_converged": "converged",
        "n_embeddings": "embeddings",
        "bytes": "bytes",
        "final_error_m": "final (m)",
        "post_convergence_error_m": "after convergence (m)",
        "similarity_ms": "similarity (ms)",
        "fine_ms": "fine stage (ms)",
    }
    t = rows[list(cols)].rename(columns=cols).copy()
    t["MB"] = (t.pop("bytes") / 1e6).round(1)
    return t


def frontier_claim(rows: pd.DataFrame) -> dict[str, Any]:
    """The claim to test, per path: does coarse-to-fine reach the densest database's accuracy
    (median error after convergence) at the coarse database's storage? Returns
    ``{path: {"fine_m", "densest_m", "densest", "coarse_m", "storage_ratio"}}``."""
    out: dict[str, Any] = {}
    for exp, g in rows.groupby("experiment", sort=False):
        by = g.set_index("system")
        if "wag-fine" not in by.index:
            continue
        dense = by.drop(index=[s for s in ("wag", "wag-fine") if s in by.index])
        if dense.empty:
            continue
        densest = dense["n_embeddings"].idxmax()
        out[exp] = {
            "fine_m": float(by.loc["wag-fine", "post_convergence_error_m"]),
            "densest_m": float(by.loc[densest, "post_convergence_error_m"]),
            "densest": str(densest),
            "coarse_m": float(by.loc["wag", "post_convergence_error_m"])
            if "wag" in by.index
            else np.nan,
            "storage_ratio": float(by.loc[densest, "bytes"] / by.loc["wag-fine", "bytes"]),
        }
    return out
