"""One look for every figure: colours per system, a paper-reference style, axes helpers, PNG
writing.

Every ``fig_*`` function in :mod:`wag.figures` takes an optional ``ax`` (or ``axes``); when it
is ``None`` it makes its own figure with :func:`new_axes`. Figures are made with the object
API only (no ``pyplot`` state), so they work headless and in notebooks alike.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from wag.io import atomic_path

#: Colour of each system, used by every figure so a reader learns it once.
SYSTEM_COLORS: dict[str, str] = {
    "wag": "#d62728",  # red, as WAG's particles in the paper's Fig. exp_pf
    "baseline": "#1f77b4",  # blue, as the baseline's particles
    "no-trinomial": "#ff7f0e",  # orange
    "odometry": "#7f7f7f",  # grey: the floor
    "truth": "#111111",
    "cvm-net": "#1f77b4",
    "wag-recover": "#2ca02c",  # green: WAG that finds its way back
    "wag-grid-floor": "#9467bd",  # purple
}

#: Human names of the systems in legends.
SYSTEM_LABELS: dict[str, str] = {
    "wag": "WAG (trinomial + Gaussian)",
    "baseline": "baseline (binomial + exponential)",
    "no-trinomial": "WAG without trinomial training",
    "odometry": "dead reckoning (odometry alone)",
    "cvm-net": "CVM-Net",
    "wag-recover": "WAG with recovery (lost score + sensor resetting)",
    "wag-grid-floor": "WAG, grid filter with a mixing floor",
}

#: Human names of the loss ablation's networks (wag.studies.losses.NETWORKS) in tables and titles.
NETWORK_LABELS: dict[str, str] = {
    "baseline": "binomial (baseline, = VIGOR's loss)",
    "trinomial": "trinomial (WAG)",
    "triplet": "soft-margin triplet (VIGOR)",
    "infonce": "InfoNCE",
}

#: How the paper's reference numbers are drawn: thin dashed grey.
PAPER_STYLE: dict = {"color": "0.35", "linestyle": "--", "linewidth": 1.2}

#: Matplotlib settings applied to every figure of the package.
RC: dict = {
    "figure.dpi": 100,
    "savefig.dpi": 110,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 8.5,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "figure.constrained_layout.use": True,
}


def color_of(system: str, fallback_index: int = 0) -> str:
    """The colour of a system name, or a tab10 colour for unknown names."""
    if system in SYSTEM_COLORS:
        return SYSTEM_COLORS[system]
    return f"C{(fallback_index + 3) % 10}"


def label_of(system: str) -> str:
    """The legend label of a system name (the name itself when unknown)."""
    return SYSTEM_LABELS.get(system, system)


def new_axes(
    ax: Axes | None = None, figsize: tuple[float, float] = (6.4, 4.0)
) -> tuple[Figure, Axes]:
    """Return ``(figure, axes)``: ``ax``'s own figure, or a fresh figure with one axes."""
    if ax is not None:
        return ax.figure, ax
    with plt.rc_context(RC):
        fig = Figure(figsize=figsize, layout="constrained")
        ax = fig.add_subplot()
    _apply_axes_rc(ax)
    return fig, ax


def new_grid(
    nrows: int, ncols: int, figsize: tuple[float, float], **kwargs
) -> tuple[Figure, list[Axes]]:
    """A fresh figure with ``nrows x ncols`` axes, flattened row-major."""
    with plt.rc_context(RC):
        fig = Figure(figsize=figsize, layout="constrained")
        axes = fig.subplots(nrows, ncols, squeeze=False, **kwargs).ravel().tolist()
    for a in axes:
        _apply_axes_rc(a)
    return fig, axes


def _apply_axes_rc(ax: Axes) -> None:
    ax.grid(True, alpha=RC["grid.alpha"])
    ax.title.set_fontsize(RC["axes.titlesize"])
    ax.xaxis.label.set_fontsize(RC["axes.labelsize"])
    ax.yaxis.label.set_fontsize(RC["axes.labelsize"])
    ax.tick_params(labelsize=RC["xtick.labelsize"])


def save_png(fig: Figure, path: str | Path, dpi: int | None = None) -> Path:
    """Write ``fig`` as a PNG atomically (temp file + rename) and return the path."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"save_png writes PNG files; got {path!s}: use a .png name")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi or RC["savefig.dpi"])
    return path
