"""Fig. sensitivity: the closed loop against the measurement model's parameter (issue 18, sec. 4).

Input: :func:`wag.studies.sensitivity.sensitivity_table` (one row per swept value, pooled
over unseen worlds and filter seeds). Two columns of panels, the Gaussian model's sigma (Eq. 4,
the wag system) and the exponential model's beta (Eq. 3, the baseline), on log x axes; the top
row is the convergence rate, the bottom row the median average error. The paper's sigma = 0.1 is
drawn in the paper's style, the values fitted on the networks' validation worlds dotted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from wag.figures.measurement import PAPER_SIGMA
from wag.figures.style import PAPER_STYLE, color_of, label_of, new_grid

#: The sweeps, in panel order: kind, its system (colour), its axis label.
PANELS = (
    ("sigma", "wag", r"$\sigma$ of the Gaussian model on $z$ (Eq. 4)"),
    ("beta", "baseline", r"$\beta$ of the exponential model on $d$ (Eq. 3)"),
)
FIT_STYLE: dict = {"color": "#2ca02c", "linestyle": ":", "linewidth": 1.6}
_PLAIN = FuncFormatter(lambda v, _: f"{v:g}")


def _marks(ax: Axes, kind: str, fitted: float | None, labels: bool) -> None:
    """The paper's sigma (sigma panels) and the fitted value, as vertical lines."""
    if kind == "sigma":
        ax.axvline(
            PAPER_SIGMA,
            **PAPER_STYLE,
            label=f"paper: $\\sigma$ = {PAPER_SIGMA:g}" if labels else None,
        )
    if fitted is not None and math.isfinite(fitted):
        sym = "\\sigma" if kind == "sigma" else "\\beta"
        ax.axvline(fitted, **FIT_STYLE, label=f"fitted: ${sym}$ = {fitted:.3g}" if labels else None)


def fig_sensitivity(
    table: pd.DataFrame,
    fitted: Mapping[str, float | None] | None = None,
    title: str | None = None,
    axes: Sequence[Axes] | None = None,
) -> Figure:
    """Convergence rate (%) and median average error (m) against sigma and beta.

    Args:
        table: :func:`wag.studies.sensitivity.sensitivity_table` (columns ``kind``,
            ``value``, ``runs``, ``convergence_rate`` 0..1, ``average_error_m_median`` metres).
            A kind with no rows leaves its panels empty, saying so.
        fitted: ``{kind: fitted value or None}``; default the table's ``fitted`` column.
        title: the figure's title (default: what was pooled).
        axes: four axes, row-major (rate sigma, rate beta, error sigma, error beta).

    Each panel's line is labelled by its system and holds the values in increasing order.
    """
    if axes is None:
        fig, axes = new_grid(2, 2, figsize=(10.0, 6.4))
    else:
        axes = list(axes)
        fig = axes[0].figure
    for col, (kind, system, xlabel) in enumerate(PANELS):
        rows = table[table["kind"] == kind].sort_values("value")
        top, bottom = axes[col], axes[2 + col]
        fit = (fitted or {}).get(kind)
        if fit is None and len(rows) and "fitted" in rows:
            fit = float(rows["fitted"].iloc[0])
        x = rows["value"].to_numpy(dtype=np.float64)
        style = {"color": color_of(system), "marker": "o", "label": label_of(system)}
        top.plot(x, 100.0 * rows["convergence_rate"].to_numpy(dtype=np.float64), **style)
        bottom.plot(x, rows["average_error_m_median"].to_numpy(dtype=np.float64), **style)
        for ax, labels in ((top, True), (bottom, False)):
            ax.set_xscale("log")
            if len(rows):
                ax.set_xticks(x, labels=[f"{v:g}" for v in x])
            ax.xaxis.set_minor_formatter(NullFormatter())
            _marks(ax, kind, fit, labels)
            if not len(rows):
                ax.text(0.5, 0.5, f"no {kind} runs", transform=ax.transAxes, ha="center")
        runs = int(rows["runs"].max()) if len(rows) else 0
        top.set_title(f"{label_of(system)}: {runs} run{'s' * (runs != 1)} per value")
        top.set_ylim(-5, 105)
        top.set_ylabel("converged runs (%)")
        top.legend(loc="best")
        err = rows["average_error_m_median"].to_numpy(dtype=np.float64)
        if len(err) and np.all(err > 0) and err.max() > 10 * err.min():  # log over a decade
            bottom.set_yscale("log")
            bottom.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            bottom.yaxis.set_major_formatter(_PLAIN)
            bottom.yaxis.set_minor_formatter(NullFormatter())
        bottom.set_ylabel("median average error (m)")
        bottom.set_xlabel(xlabel)
    fig.suptitle(title or "Sensitivity to the measurement model's parameter (unseen worlds)")
    return fig
