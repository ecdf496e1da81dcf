"""Fig. scale: the cost of one filter step as the map grows from a city to a country (notebook 05,
beyond the paper; the measurements are :func:`wag.studies.scale.measure_scale`; the approximate
maximum's table is :func:`wag.studies.ivf.ivf_table`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from wag.figures.style import new_grid

#: The goal a step should meet at country scale on one 2-core machine (ms).
GOAL_MS = 100.0
_DTYPE_COLOURS = {"float32": "tab:blue", "bfloat16": "tab:purple", "int8": "tab:green"}


def fig_scale(rows: Sequence[dict[str, Any]]) -> Figure:
    """Left: milliseconds per step against the number of tiles (log-log): the similarity in each
    storage dtype, the filter step with the likelihood over every tile (``table``) and only at
    the particles' tiles, the whole exact step (int8 similarity + the particles' likelihood),
    and the whole step with an approximate ``max(s)`` (:class:`wag.tiles.maxsearch.MaxIndex`,
    when the rows have it). Right: the megabytes each needs (embeddings per dtype; the filter's
    per-tile table; the index).

    ``rows``: :func:`wag.studies.scale.measure_scale`.
    """
    if not rows:
        raise ValueError("fig_scale needs the rows of wag.studies.scale.measure_scale; got none")
    fig, (ax, bx) = new_grid(1, 2, (11.0, 4.4))
    sizes = sorted({int(r["n_tiles"]) for r in rows})
    by = {(int(r["n_tiles"]), r["dtype"]): r for r in rows}
    dtypes = [d for d in _DTYPE_COLOURS if any(r["dtype"] == d for r in rows)]
    first = [by[(n, dtypes[0])] for n in sizes]
    for d in dtypes:
        r = [by[(n, d)] for n in sizes if (n, d) in by]
        x = [q["n_tiles"] for q in r]
        ax.plot(
            x,
            [q["similarity_ms"] for q in r],
            "o-",
            color=_DTYPE_COLOURS[d],
            label=f"similarity, {d}",
        )
        bx.plot(
            x,
            [q["embeddings_mb"] for q in r],
            "o-",
            color=_DTYPE_COLOURS[d],
            label=f"embeddings, {d}",
        )
    for mode, style in (("table", "s--"), ("particles", "s-")):
        ax.plot(
            sizes,
            [q[f"filter_ms_{mode}"] for q in first],
            style,
            color="tab:orange",
            label=f"filter step, likelihood={mode}",
        )
    best = dtypes[-1]
    ax.plot(
        sizes,
        [by[(n, best)]["step_ms_particles"] for n in sizes],
        "D-",
        color="black",
        label=f"whole step ({best} similarity + particles' likelihood)",
    )
    ivf = [by[(n, best)] for n in sizes]
    if all(np.isfinite(q.get("step_ms_occupied_ivf", np.nan)) for q in ivf):
        ax.plot(
            sizes,
            [q["step_ms_occupied_ivf"] for q in ivf],
            "D--",
            color="tab:red",
            label=f"whole step, approximate max(s) (IVF index + {best} at the particles' tiles)",
        )
        bx.plot(
            sizes,
            [q["index_mb"] for q in ivf],
            "D--",
            color="tab:red",
            label="IVF index for max(s)",
        )
    bx.plot(
        sizes,
        [q["table_mb_table"] for q in first],
        "s--",
        color="tab:orange",
        label="filter's per-tile table (likelihood=table)",
    )
    ax.axhline(GOAL_MS, color="grey", linestyle=":", label=f"goal: {GOAL_MS:g} ms a step")
    for a, ylabel in ((ax, "ms per step (median)"), (bx, "MB")):
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("tiles in the map (60 m each)")
        a.set_ylabel(ylabel)
        a.set_xticks(sizes, [f"{n:,}\n{by[(n, dtypes[0])]['area_km2']:,.0f} km$^2$" for n in sizes])
        a.minorticks_off()
        lo, hi = a.get_ylim()
        a.set_ylim(lo, hi * 300)  # head room: the legend sits above the lines
        a.legend(fontsize=7, loc="upper left")
    ax.set_title("one query and one 100,000-particle step")
    bx.set_title("memory")
    fig.suptitle("From a city to a country: the cost of a step as the map grows (D = 128)")
    return fig


def scale_summary(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """The largest map's whole step (int8 similarity + the particles' likelihood) and its two
    parts, in ms: what the README quotes against the 100 ms goal."""
    n = max(int(r["n_tiles"]) for r in rows)
    r = {q["dtype"]: q for q in rows if int(q["n_tiles"]) == n}
    d = "int8" if "int8" in r else next(iter(r))
    return {
        "n_tiles": float(n),
        "similarity_ms": float(r[d]["similarity_ms"]),
        "filter_ms": float(r[d]["filter_ms_particles"]),
        "step_ms": float(r[d]["step_ms_particles"]),
        "step_ms_float32_table": float(
            np.nan if "float32" not in r else r["float32"]["step_ms_table"]
        ),
        "step_ms_ivf": float(r[d].get("step_ms_occupied_ivf", np.nan)),
        "max_ms_ivf": float(r[d].get("max_ms_ivf", np.nan)),
    }
