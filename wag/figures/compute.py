"""Figs. storage and computation: what a tile database costs as the search area grows.

The paper (Section "Computation and Storage") compares WAG's coarse database, one tile per
66 m as in the Chicago test, with CVM-Net's one image per 5 m. The number of tiles for an area
``A`` at spacing ``s`` is ``A / s^2``; the embeddings take ``n_tiles x D x bytes`` and one
filter step computes one similarity per tile, at ``1.9552e-5 s`` each in the paper. For the
Chicago test area (``256 x 256`` tiles of 66 m, about 285 km^2, "nearly 300 km^2") that is
1.28 s per step for WAG and about 3.8 min for CVM-Net; the ratio of the two databases is
``(66 / 5)^2 = 174`` ("about 175 times less satellite imagery").

The model functions are pure and vectorised; the ``fig_*`` functions only draw. This machine's
seconds per similarity are measured by :mod:`wag.studies.compute`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from wag.figures.style import PAPER_STYLE, color_of, new_grid
from wag.system.presets import PAPER_SIMILARITY_S_PER_STEP_CHICAGO, PAPER_SIMILARITY_S_PER_TILE

#: The paper's average time of one similarity calculation (s), from the experiments' paper table.
PAPER_SECONDS_PER_SIMILARITY = PAPER_SIMILARITY_S_PER_TILE
#: WAG's database spacing in the paper's storage/computation figures (m), "1 image per 66 m".
WAG_SPACING_M = 66.0
#: CVM-Net's database spacing (m), "1 image per 5 m" (Hu et al.).
CVM_SPACING_M = 5.0
#: Embedding size of the paper's network (SAFA on VGG16: 8 heads x 512 channels) and of
#: CVM-Net's descriptor: 4096 float32 values. The paper does not print it; this is an assumption.
PAPER_EMBED_DIM = 4096
#: The Chicago test area behind the paper's 1.28 s / 3.8 min: 256 x 256 tiles of 66 m (km^2).
PAPER_CHICAGO_AREA_KM2 = 256 * 256 * WAG_SPACING_M**2 / 1e6
#: The paper's per-step similarity time for that area: WAG (s) and CVM-Net (s).
PAPER_CHICAGO_STEP_S = {"wag": PAPER_SIMILARITY_S_PER_STEP_CHICAGO, "cvm-net": 3.8 * 60.0}
#: A measurement update about every 250 m takes a city agent at least about 10 s (paper).
REAL_TIME_BUDGET_S = 10.0


#: Areas of the x axis (km^2).
AREAS_KM2 = np.geomspace(0.1, 1000.0, 200)


def area_marks() -> dict[str, float]:
    """The two test grids, drawn as vertical lines: ``{label: km^2}``."""
    from wag.geo import CHICAGO, SINGAPORE

    return {
        f"Singapore grid ({SINGAPORE.grid.area_km2:.1f} km$^2$)": SINGAPORE.grid.area_km2,
        f"Chicago grid ({CHICAGO.grid.area_km2:.0f} km$^2$)": CHICAGO.grid.area_km2,
    }


def n_tiles_for_area(area_km2: np.ndarray | float, spacing_m: float) -> np.ndarray:
    """Number of database images covering ``area_km2`` (km^2) at one image per ``spacing_m`` (m).

    Returns float64 of the same shape (not rounded, so the curves are smooth).
    """
    if spacing_m <= 0:
        raise ValueError(f"spacing_m must be positive; got {spacing_m}")
    area = np.asarray(area_km2, dtype=np.float64)
    if np.any(area < 0):
        raise ValueError("area_km2 must be non-negative")
    return area * 1e6 / spacing_m**2


def storage_bytes(
    n_tiles: np.ndarray | float, dim: int = PAPER_EMBED_DIM, bytes_per_value: int = 4
) -> np.ndarray:
    """Bytes taken by ``n_tiles`` embeddings of ``dim`` values of ``bytes_per_value`` bytes."""
    if dim < 1 or bytes_per_value < 1:
        raise ValueError(f"dim and bytes_per_value must be positive; got {dim}, {bytes_per_value}")
    return np.asarray(n_tiles, dtype=np.float64) * dim * bytes_per_value


def similarity_seconds(n_tiles: np.ndarray | float, seconds_per_similarity: float) -> np.ndarray:
    """Seconds to compute one query's similarity to ``n_tiles`` tiles (one filter step)."""
    if seconds_per_similarity <= 0:
        raise ValueError(f"seconds_per_similarity must be positive; got {seconds_per_similarity}")
    return np.asarray(n_tiles, dtype=np.float64) * seconds_per_similarity


def cost_table(
    areas_km2: np.ndarray,
    seconds_per_similarity: Mapping[str, float],
    dim: int = PAPER_EMBED_DIM,
    bytes_per_value: int = 4,
) -> list[dict]:
    """Rows ``{area_km2, system, spacing_m, n_tiles, storage_gb, <source>_step_s...}`` for a table.

    ``seconds_per_similarity`` maps a source name (``"paper"``, ``"measured"``) to seconds.
    """
    rows = []
    for area in np.asarray(areas_km2, dtype=np.float64):
        for system, spacing in (("wag", WAG_SPACING_M), ("cvm-net", CVM_SPACING_M)):
            n = float(n_tiles_for_area(area, spacing))
            row = {
                "area_km2": float(area),
                "system": system,
                "spacing_m": spacing,
                "n_tiles": round(n),
                "storage_gb": float(storage_bytes(n, dim, bytes_per_value)) / 1e9,
            }
            for source, sps in seconds_per_similarity.items():
                row[f"step_s_{source}"] = float(similarity_seconds(n, sps))
            rows.append(row)
    return rows


def cost_frame(sources: Mapping[str, float]) -> pd.DataFrame:
    """The cost table (:func:`cost_table`) at the two test areas and the paper's Chicago area, as
    a DataFrame; ``sources``: ``{source: seconds per similarity}``
    (:func:`wag.studies.compute.similarity_time_sources`)."""
    from wag.geo import CHICAGO, SINGAPORE

    areas = np.array([SINGAPORE.grid.area_km2, CHICAGO.grid.area_km2, PAPER_CHICAGO_AREA_KM2])
    frame = pd.DataFrame(cost_table(areas, {k: v for k, v in sources.items()}))
    frame.insert(
        0,
        "area",
        frame["area_km2"].map(
            {areas[0]: "Singapore grid", areas[1]: "Chicago grid", areas[2]: "paper's Chicago"}
        ),
    )
    rename = {f"step_s_{k}": f"s/step ({k})" for k in sources}
    return frame.rename(columns=rename | {"area_km2": "km^2", "storage_gb": "storage (GB)"})


def _mark_areas(ax: Axes, marks: Mapping[str, float]) -> None:
    for name, area in marks.items():
        ax.axvline(area, color="0.6", linewidth=0.8, linestyle=":")
        ax.annotate(
            name,
            (area, 0.0),
            xycoords=("data", "axes fraction"),
            rotation=90,
            fontsize=7.5,
            va="bottom",
            ha="right",
            color="0.35",
            xytext=(-2, 4),
            textcoords="offset points",
            bbox={"facecolor": "white", "alpha": 0.75, "edgecolor": "none", "pad": 1.0},
        )


def fig_storage(
    areas_km2: np.ndarray,
    dim: int = PAPER_EMBED_DIM,
    bytes_per_value: int = 4,
    marks: Mapping[str, float] | None = None,
    axes: list[Axes] | None = None,
) -> Figure:
    """Paper Fig. storage: number of database images and embedding storage against area.

    Args:
        areas_km2: ``(A,)`` increasing areas (km^2) for the x axis.
        dim, bytes_per_value: embedding size (values) and bytes per value.
        marks: ``{name: area_km2}`` drawn as labelled vertical lines (e.g. the test areas).
        axes: two axes to draw into, or ``None`` for a new figure.
    """
    areas = np.asarray(areas_km2, dtype=np.float64)
    if axes is None:
        fig, axes = new_grid(1, 2, (10.0, 4.0))
    fig = axes[0].figure
    ax_n, ax_s = axes
    for system, spacing in (("cvm-net", CVM_SPACING_M), ("wag", WAG_SPACING_M)):
        n = n_tiles_for_area(areas, spacing)
        label = f"{'WAG' if system == 'wag' else 'CVM-Net'}: 1 image per {spacing:g} m"
        ax_n.plot(areas, n, color=color_of(system), label=label)
        ax_s.plot(
            areas, storage_bytes(n, dim, bytes_per_value) / 1e9, color=color_of(system), label=label
        )
    for ax in axes:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("search area (km$^2$)")
        ax.set_xlim(areas[0], areas[-1])
        _mark_areas(ax, marks or {})
        ax.legend(loc="upper left")
    ax_n.set_ylabel("satellite images in the database")
    ax_n.set_title("(a) database size")
    ax_s.set_ylabel(f"embedding storage (GB; {dim} values x {bytes_per_value} B per image)")
    ax_s.set_title("(b) storage of the embeddings")
    ratio = (WAG_SPACING_M / CVM_SPACING_M) ** 2
    fig.suptitle(
        f"Paper Fig. storage: WAG needs {ratio:.0f}x fewer images than CVM-Net (paper: about 175x)",
        fontsize=11,
    )
    return fig


def fig_computation(
    areas_km2: np.ndarray,
    seconds_per_similarity: Mapping[str, float],
    marks: Mapping[str, float] | None = None,
    axes: list[Axes] | None = None,
) -> Figure:
    """Paper Fig. computation: similarity time per filter step against area, one panel per timing
    source.

    Args:
        areas_km2: ``(A,)`` increasing areas (km^2).
        seconds_per_similarity: ``{panel title: seconds per similarity}``, e.g.
            ``{"paper": 1.9552e-5, "measured on this machine (D=128)": 3e-8}``; one panel each,
            with a shared y axis so the panels compare directly. A title containing ``"paper"``
            also gets the paper's two quoted points (1.28 s and 3.8 min for Chicago).
        marks: ``{name: area_km2}`` drawn as labelled vertical lines.
        axes: one axes per source, or ``None`` for a new figure.
    """
    areas = np.asarray(areas_km2, dtype=np.float64)
    if not seconds_per_similarity:
        raise ValueError("seconds_per_similarity is empty: give at least {'paper': 1.9552e-5}")
    k = len(seconds_per_similarity)
    if axes is None:
        fig, axes = new_grid(1, k, (5.0 * k, 4.2), sharey=True)
    fig = axes[0].figure
    for ax, (source, sps) in zip(axes, seconds_per_similarity.items(), strict=True):
        for system, spacing in (("cvm-net", CVM_SPACING_M), ("wag", WAG_SPACING_M)):
            t = similarity_seconds(n_tiles_for_area(areas, spacing), sps)
            name = "WAG" if system == "wag" else "CVM-Net"
            ax.plot(areas, t, color=color_of(system), label=f"{name} ({spacing:g} m sampling)")
        if "paper" in source.lower():
            for system, t in PAPER_CHICAGO_STEP_S.items():
                ax.plot(
                    [PAPER_CHICAGO_AREA_KM2],
                    [t],
                    marker="o",
                    mfc="none",
                    color=color_of(system),
                    linestyle="none",
                    markersize=8,
                )
                text = f"paper: {t:.2f} s" if t < 60 else f"paper: {t / 60:.1f} min"
                ax.annotate(
                    text,
                    (PAPER_CHICAGO_AREA_KM2, t),
                    xytext=(8, -5),
                    textcoords="offset points",
                    ha="left",
                    va="top",
                    fontsize=8,
                    color=color_of(system),
                )
        ax.axhline(
            REAL_TIME_BUDGET_S,
            **PAPER_STYLE,
            label=f"real-time budget (~{REAL_TIME_BUDGET_S:g} s per update)",
        )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(areas[0], areas[-1])
        ax.set_xlabel("search area (km$^2$)")
        ax.set_title(f"{source}: {sps:.3g} s per similarity", fontsize=10)
        _mark_areas(ax, marks or {})
        ax.legend(loc="upper left")
    axes[0].set_ylabel("similarity time per filter step (s)")
    fig.suptitle(
        "Paper Fig. computation: time to score one query against the whole database", fontsize=11
    )
    return fig
