"""Gather the data from the project's own runs and write every figure and table (the I/O edge).

One builder per notebook, each ``builder(out_dir, quick, runs_dir) -> list[Path]``, registered
in :data:`GROUPS` in notebook order; :func:`build` runs the chosen ones. Figures are PNG named
``fig_<paper label>.png``; tables are Markdown (``table_<name>.md``) with a CSV next to them.
Full mode reuses the runs already under ``runs_dir`` (the experiment stage skips finished runs)
and makes the missing ones; quick mode makes tiny runs (for tests and smoke checks).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from wag.figures import compute as fc
from wag.figures.style import save_png
from wag.io import write_text

Builder = Callable[[Path, bool, Path], list[Path]]


def _save(fig, out_dir: Path, name: str) -> Path:
    import matplotlib.pyplot as plt

    path = save_png(fig, Path(out_dir) / f"{name}.png")
    plt.close(fig)
    return path


def markdown_table(frame: pd.DataFrame, floatfmt: str = ".4g") -> str:
    """A GitHub Markdown table of ``frame`` (no index); floats formatted with ``floatfmt``."""

    def cell(v) -> str:
        if isinstance(v, float | np.floating):
            return "" if np.isnan(v) else format(float(v), floatfmt)
        return str(v).replace("|", "\\|")

    cols = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(" --- " for _ in cols) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def write_table(frame: pd.DataFrame, out_dir: Path, name: str, note: str = "") -> list[Path]:
    """Write ``table_<name>.md`` (a Markdown table, then ``note``) and ``table_<name>.csv``."""
    md = Path(out_dir) / f"table_{name}.md"
    csv = md.with_suffix(".csv")
    write_text(md, markdown_table(frame) + ("\n" + note.strip() + "\n" if note else ""))
    write_text(csv, frame.to_csv(index=False))
    return [md, csv]


# ---------------------------------------------------------------------------------------------
# Compute and storage (notebook 05)
# ---------------------------------------------------------------------------------------------

#: Areas of the x axis (km^2).
AREAS_KM2 = np.geomspace(0.1, 1000.0, 200)


def area_marks() -> dict[str, float]:
    """The two test grids, drawn as vertical lines: ``{label: km^2}``."""
    from wag.geo import CHICAGO, SINGAPORE

    return {f"Singapore grid ({SINGAPORE.grid.area_km2:.1f} km$^2$)": SINGAPORE.grid.area_km2,
            f"Chicago grid ({CHICAGO.grid.area_km2:.0f} km$^2$)": CHICAGO.grid.area_km2}


def measured_similarity_times(quick: bool, dims: tuple[int, ...] = (128, fc.PAPER_EMBED_DIM),
                              seed: int = 0) -> dict[int, float]:
    """Seconds per similarity on this machine with the filter's :class:`wag.similarity.TileEmbeddings`
    (float32), per embedding size: ``{dim: s}``. The database holds ``2^16 / (dim / 128)`` tiles
    (32 MB; a quarter of that in quick mode) so it fits in memory at any ``dim``."""
    from wag.similarity import TileEmbeddings

    rng = np.random.default_rng(seed)
    out = {}
    for dim in dims:
        n = max(1024, (65536 * 128) // dim // (4 if quick else 1))
        out[dim] = fc.measure_seconds_per_similarity(lambda e: TileEmbeddings(e).similarity, n, dim, rng,
                                                     repeats=5 if quick else 15)
    return out


def build_compute(out_dir: Path, quick: bool, runs_dir: Path) -> list[Path]:
    """Figs. storage and computation, and the cost table at the two test areas and the paper's."""
    measured = measured_similarity_times(quick)
    sources = {"paper": fc.PAPER_SECONDS_PER_SIMILARITY}
    sources.update({f"this machine, D={d}": s for d, s in measured.items()})
    marks = area_marks()
    paths = [_save(fc.fig_storage(AREAS_KM2, marks=marks), out_dir, "fig_storage"),
             _save(fc.fig_computation(AREAS_KM2, sources, marks=marks), out_dir, "fig_computation")]
    paths += write_table(cost_frame(sources), out_dir, "compute",
                         note=("Paper (Section 'Computation and Storage'): 1.28 s per step for WAG and about 3.8 min "
                               "for CVM-Net on the Chicago area (256 x 256 tiles of 66 m, 285 km^2); storage assumes "
                               f"{fc.PAPER_EMBED_DIM} float32 values per image."))
    return paths


def cost_frame(sources: dict[str, float]) -> pd.DataFrame:
    """The cost table (:func:`wag.figures.compute.cost_table`) at the test areas, as a DataFrame."""
    from wag.geo import CHICAGO, SINGAPORE

    areas = np.array([SINGAPORE.grid.area_km2, CHICAGO.grid.area_km2, fc.PAPER_CHICAGO_AREA_KM2])
    frame = pd.DataFrame(fc.cost_table(areas, {k: v for k, v in sources.items()}))
    frame.insert(0, "area", frame["area_km2"].map({areas[0]: "Singapore grid", areas[1]: "Chicago grid",
                                                   areas[2]: "paper's Chicago"}))
    rename = {f"step_s_{k}": f"s/step ({k})" for k in sources}
    return frame.rename(columns=rename | {"area_km2": "km^2", "storage_gb": "storage (GB)"})


#: Builders in notebook order.
GROUPS: dict[str, Builder] = {
    "compute": build_compute,
}


def build(out_dir: str | Path, groups: list[str] | None = None, quick: bool = False,
          runs_dir: str | Path = "runs") -> list[Path]:
    """Run the builders of ``groups`` (default: all, in notebook order); return the written paths."""
    out_dir, runs_dir = Path(out_dir), Path(runs_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    chosen = list(GROUPS) if groups is None else groups
    unknown = [g for g in chosen if g not in GROUPS]
    if unknown:
        raise ValueError(f"unknown figure group(s) {unknown}; valid groups: {list(GROUPS)}")
    paths: list[Path] = []
    for g in chosen:
        paths += GROUPS[g](out_dir, quick, runs_dir)
    return paths
