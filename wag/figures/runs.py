"""Figs. path, bam, err_conv, mse_conv, exp_pf, vig_conv and sing_path: the filter runs.

Every function takes plain arrays: the north-up map image with its bounds
``(x_min, y_min, x_max, y_max)`` in east/north metres, paths ``(T, 2)`` in the same frame,
particle clouds ``(N, 2)``, and per-step curves ``(S, T)`` (``S`` seeds). Maps are drawn in
kilometres from the grid's south-west corner. Per-step curves show the median over seeds with
the min-max band, the paper's figures being single runs, on a logarithmic axis of metres (as the
Rerun view's ``metrics/log10`` series): on a linear one, tens of metres after convergence are a
flat line at zero under kilometres before it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

from wag.figures.style import PAPER_STYLE, color_of, label_of, new_axes, new_grid

Bounds = tuple[float, float, float, float]


def _km(xy: np.ndarray, bounds: Bounds) -> np.ndarray:
    xy = np.asarray(xy, dtype=np.float64)
    if xy.shape[-1] != 2:
        raise ValueError(
            f"points must have a last axis of size 2 (east, north metres); got shape {xy.shape}"
        )
    return (xy - np.array(bounds[:2])) / 1000.0


def _show_map(
    ax: Axes, image: np.ndarray | None, bounds: Bounds, window: Bounds | None = None
) -> None:
    """Draw the north-up map over ``bounds`` in km; ``window`` (metres) limits the view."""
    x0, y0, x1, y1 = bounds
    if image is not None:
        img = np.asarray(image)
        if img.ndim != 3 or img.shape[2] not in (3, 4):
            raise ValueError(f"map image must be (H, W, 3) RGB; got shape {img.shape}")
        ax.imshow(
            img,
            extent=(0.0, (x1 - x0) / 1000, 0.0, (y1 - y0) / 1000),
            origin="upper",
            interpolation="bilinear",
            zorder=0,
        )
    wx0, wy0, wx1, wy1 = window or bounds
    ax.set_xlim((wx0 - x0) / 1000, (wx1 - x0) / 1000)
    ax.set_ylim((wy0 - y0) / 1000, (wy1 - y0) / 1000)
    ax.set_aspect("equal")
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.grid(False)


def _show_map_window(
    ax: Axes,
    map_image: np.ndarray | None,
    bounds: Bounds,
    window: Bounds,
    zoom_image: np.ndarray | None,
    zoom_bounds: Bounds | None,
) -> None:
    """A zoomed view of ``window``: the finer ``zoom_image`` over ``zoom_bounds`` (metres) when
    given, else the whole-area map cropped to the window."""
    if zoom_image is None or zoom_bounds is None:
        _show_map(ax, map_image, bounds, window)
        return
    _show_map(ax, None, bounds, window)
    zx0, zy0, zx1, zy1 = zoom_bounds
    ax.imshow(
        zoom_image,
        extent=(
            (zx0 - bounds[0]) / 1000,
            (zx1 - bounds[0]) / 1000,
            (zy0 - bounds[1]) / 1000,
            (zy1 - bounds[1]) / 1000,
        ),
        origin="upper",
        interpolation="bilinear",
        zorder=0,
    )


def _legend(ax: Axes, **kwargs) -> None:
    """A legend whose scatter handles are drawn opaque at a readable size."""
    leg = ax.legend(framealpha=0.9, **kwargs)
    for h in leg.legend_handles:
        if hasattr(h, "set_sizes"):
            h.set_sizes([25.0])
            h.set_alpha(1.0)


def _window(center_xy: np.ndarray, half_m: float, bounds: Bounds) -> Bounds:
    cx, cy = np.asarray(center_xy, dtype=np.float64)
    return (cx - half_m, cy - half_m, cx + half_m, cy + half_m)


def fig_path(
    map_image: np.ndarray | None,
    bounds: Bounds,
    truth_xy: np.ndarray,
    estimate_xy: np.ndarray,
    title: str = "Paper Fig. path: true path and WAG's estimate (Chicago C-1)",
    ax: Axes | None = None,
) -> Figure:
    """True path and the filter's estimate per step on the map (paper Figs. path and sing_path).

    Args:
        map_image: ``(H, W, 3)`` uint8 north-up map of ``bounds``, or ``None``.
        bounds: ``(x_min, y_min, x_max, y_max)`` metres of the map.
        truth_xy, estimate_xy: ``(T, 2)`` east/north metres per step.
    """
    truth, est = _km(truth_xy, bounds), _km(estimate_xy, bounds)
    if truth.shape != est.shape:
        raise ValueError(
            f"truth_xy and estimate_xy must have the same shape; got {truth.shape} and {est.shape}"
        )
    fig, ax = new_axes(ax, (7.0, 6.4))
    _show_map(ax, map_image, bounds)
    ax.plot(truth[:, 0], truth[:, 1], color="white", linewidth=4.0, alpha=0.8, zorder=2)
    ax.plot(
        truth[:, 0],
        truth[:, 1],
        color=color_of("truth"),
        linewidth=1.8,
        label="true path",
        zorder=3,
    )
    ax.plot(est[:, 0], est[:, 1], color=color_of("wag"), linewidth=0.8, alpha=0.7, zorder=4)
    sc = ax.scatter(
        est[:, 0],
        est[:, 1],
        c=np.arange(len(est)),
        cmap="autumn",
        s=14,
        edgecolors="k",
        linewidths=0.3,
        zorder=5,
        label="filter estimate (weighted mean)",
    )
    ax.plot(
        *truth[0], marker="o", color="k", markersize=7, linestyle="none", zorder=6, label="start"
    )
    ax.plot(
        *truth[-1], marker="s", color="k", markersize=7, linestyle="none", zorder=6, label="end"
    )
    cbar = fig.colorbar(sc, ax=ax, shrink=0.7, label="filter step")
    cbar.locator = MaxNLocator(integer=True)
    cbar.update_ticks()
    _legend(ax, loc="lower left")
    ax.set_title(title)
    return fig


def fig_sing_path(
    map_image: np.ndarray | None,
    bounds: Bounds,
    truth_xy: np.ndarray,
    estimate_xy: np.ndarray,
    ax: Axes | None = None,
) -> Figure:
    """Paper Fig. sing_path: the Singapore path and WAG's estimate (:func:`fig_path`)."""
    return fig_path(
        map_image,
        bounds,
        truth_xy,
        estimate_xy,
        title="Paper Fig. sing_path: true path and WAG's estimate (Singapore)",
        ax=ax,
    )


def _cloud(
    ax: Axes,
    particles_xy: np.ndarray,
    bounds: Bounds,
    color: str,
    label: str,
    max_points: int,
    size: float = 1.5,
) -> None:
    p = _km(particles_xy, bounds)
    if (
        len(p) > max_points
    ):  # a fixed, evenly spaced subsample keeps the figure deterministic and light
        p = p[np.linspace(0, len(p) - 1, max_points).astype(np.int64)]
    ax.scatter(
        p[:, 0],
        p[:, 1],
        s=size,
        color=color,
        alpha=0.35,
        linewidths=0,
        label=label,
        zorder=3,
        rasterized=True,
    )


def _marks(ax: Axes, truth: np.ndarray, estimate: np.ndarray, bounds: Bounds) -> None:
    t, e = _km(truth, bounds), _km(estimate, bounds)
    ax.plot(
        *t,
        marker="*",
        color="yellow",
        markeredgecolor="k",
        markersize=15,
        linestyle="none",
        zorder=6,
        label="true location",
    )
    ax.plot(
        *e,
        marker="X",
        color="white",
        markeredgecolor="k",
        markersize=10,
        linestyle="none",
        zorder=6,
        label="filter estimate",
    )


def fig_bam(
    map_image: np.ndarray | None,
    bounds: Bounds,
    initial_xy: np.ndarray,
    initial_estimate_xy: np.ndarray,
    truth_start_xy: np.ndarray,
    final_xy: np.ndarray,
    final_estimate_xy: np.ndarray,
    truth_final_xy: np.ndarray,
    zoom_image: np.ndarray | None = None,
    zoom_bounds: Bounds | None = None,
    zoom_half_m: float = 150.0,
    max_points: int = 20_000,
    n_particles: int | None = None,
    axes: list[Axes] | None = None,
) -> Figure:
    """Paper Fig. bam: (a) the initial particle cloud on the whole map, (b) the final solution,
    zoomed.

    Args:
        map_image, bounds: the whole map (see :func:`fig_path`).
        initial_xy: ``(N, 2)`` particles of the initial distribution.
        initial_estimate_xy, truth_start_xy: ``(2,)`` its mean and the true start.
        final_xy: ``(N, 2)`` particles after the last step.
        final_estimate_xy, truth_final_xy: ``(2,)`` the final estimate and the true end.
        zoom_image, zoom_bounds: a sharper map of the zoom window, if any (else the whole map).
        zoom_half_m: half side of panel (b) (m).
        n_particles: the filter's particle count, when the clouds are subsamples of it (legend).
    """
    if axes is None:
        fig, axes = new_grid(1, 2, (12.0, 5.6))
    fig = axes[0].figure
    ax_a, ax_b = axes
    _show_map(ax_a, map_image, bounds)
    shown = min(len(initial_xy), max_points)
    of = f" of {n_particles:,}" if n_particles and n_particles > shown else ""
    _cloud(
        ax_a,
        initial_xy,
        bounds,
        "#00e5ff",
        f"initial particles ({shown:,}{of} shown)",
        max_points,
        size=2.5,
    )
    _marks(ax_a, truth_start_xy, initial_estimate_xy, bounds)
    d0 = float(np.hypot(*(np.asarray(initial_estimate_xy) - np.asarray(truth_start_xy))))
    ax_a.set_title(
        f"(a) initial distribution: estimate {d0 / 1000:.2f} km from the truth (paper: 1.3 km)"
    )
    _legend(ax_a, loc="lower left")

    window = _window(truth_final_xy, zoom_half_m, bounds)
    _show_map_window(ax_b, map_image, bounds, window, zoom_image, zoom_bounds)
    _cloud(
        ax_b,
        final_xy,
        bounds,
        color_of("wag"),
        f"final particles ({min(len(final_xy), max_points):,}{of} shown, drawn by weight)",
        max_points,
        size=4,
    )
    _marks(ax_b, truth_final_xy, final_estimate_xy, bounds)
    d1 = float(np.hypot(*(np.asarray(final_estimate_xy) - np.asarray(truth_final_xy))))
    if d1 > zoom_half_m:  # the estimate is out of the window: point at it
        u = (np.asarray(final_estimate_xy) - np.asarray(truth_final_xy)) / d1
        t = _km(truth_final_xy, bounds)
        ax_b.annotate(
            f"estimate {d1 / 1000:.1f} km this way",
            xy=t + u * 0.9 * zoom_half_m / 1000,
            xytext=t + u * 0.35 * zoom_half_m / 1000,
            ha="center",
            fontsize=9,
            zorder=7,
            arrowprops={"arrowstyle": "->", "color": "k", "lw": 1.5},
            bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "0.6"},
        )
    ax_b.set_title(f"(b) final solution: {d1:.0f} m from the truth (paper: 21 m)")
    _legend(ax_b, loc="lower left")
    fig.suptitle(
        "Paper Fig. bam: from a 2.97 km Gaussian prior to a tile-sized posterior "
        "(Chicago C-1, WAG)",
        fontsize=11,
    )
    return fig


def _curves(ax: Axes, series: Mapping[str, np.ndarray]) -> None:
    for k, (system, values) in enumerate(series.items()):
        v = np.atleast_2d(np.asarray(values, dtype=np.float64))
        steps = np.arange(v.shape[1])
        n = v.shape[0]
        label = label_of(system) + (f" (median of {n} runs, min-max band)" if n > 1 else "")
        ax.plot(steps, np.median(v, axis=0), color=color_of(system, k), linewidth=1.6, label=label)
        if n > 1:
            ax.fill_between(
                steps,
                v.min(axis=0),
                v.max(axis=0),
                color=color_of(system, k),
                alpha=0.18,
                linewidth=0,
            )


def _log_metres(ax: Axes) -> None:
    """A logarithmic y axis of metres, ticks at 1, 2 and 5 of each decade in plain numbers."""
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _paper_levels(ax: Axes, paper: Mapping[str, float | None], what: str, k0: int = 0) -> None:
    """Dashed horizontal lines at the paper's values, kept inside the y range (``axhline`` alone
    does not widen the axes)."""
    top = 0.0
    for k, (system, value) in enumerate(paper.items()):
        if value is None:
            continue
        ax.axhline(
            value,
            color=color_of(system, k0 + k),
            linestyle="--",
            linewidth=1.0,
            alpha=0.9,
            label=f"paper's {what}, {label_of(system).split(' (')[0]}: {value:g} m",
        )
        top = max(top, float(value))
    if top > 0:
        ax.update_datalim([(0.0, top * 1.08)])
        ax.autoscale_view()


def fig_err_conv(
    errors: Mapping[str, np.ndarray],
    paper_average_m: Mapping[str, float | None] | None = None,
    title: str = "Paper Fig. err_conv: estimation error per step (Chicago C-1)",
    ax: Axes | None = None,
) -> Figure:
    """Estimation error (distance from the truth to the weighted-mean estimate) per step.

    Args:
        errors: ``{system: (S, T) or (T,) metres}``.
        paper_average_m: ``{system: the paper's average error}`` drawn as dashed levels.
    """
    if not errors:
        raise ValueError("errors is empty: pass {system: (S, T) per-step errors}")
    fig, ax = new_axes(ax, (8.0, 4.2))
    _curves(ax, errors)
    _paper_levels(ax, paper_average_m or {}, "average error")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("filter step (one measurement about every 250 m)")
    ax.set_ylabel("estimation error (m)")
    _log_metres(ax)
    ax.set_xlim(left=0)
    ax.set_title(title)
    ax.legend(loc="upper right")
    return fig


def fig_vig_conv(
    errors: Mapping[str, np.ndarray],
    paper_average_m: Mapping[str, float | None] | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Paper Fig. vig_conv, the trinomial ablation: WAG vs the same system without trinomial
    training."""
    return fig_err_conv(
        errors,
        paper_average_m,
        title="Paper Fig. vig_conv: error with and without trinomial training (Chicago C-1)",
        ax=ax,
    )


def fig_err_paths(
    errors: Mapping[str, Mapping[str, np.ndarray]],
    paper_average_m: Mapping[str, Mapping[str, float | None]] | None = None,
) -> Figure:
    """Estimation error per step on every path, one panel each (Table summary_results as curves).

    Args:
        errors: ``{experiment: {system: (S, T) metres}}``.
        paper_average_m: ``{experiment: {system: the paper's average error}}`` (dashed levels).
    """
    if not errors:
        raise ValueError("errors is empty: pass {experiment: {system: (S, T) errors}}")
    fig, axes = new_grid(1, len(errors), (5.0 * len(errors), 4.0), sharey=True)
    for ax, (exp, by_system) in zip(axes, errors.items(), strict=True):
        _curves(ax, by_system)
        _paper_levels(ax, (paper_average_m or {}).get(exp, {}), "average")
        ax.set_title(exp)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("filter step")
        ax.set_xlim(left=0)
    _log_metres(axes[0])  # shared by every panel
    axes[0].set_ylabel("estimation error (m)")
    from matplotlib.lines import Line2D

    seen: dict[str, object] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if not lab.startswith("paper's"):
                seen.setdefault(lab.split(" (median")[0], h)
    seen["the paper's average error (dashed, in the system's colour)"] = Line2D(
        [], [], color="0.4", linestyle="--"
    )
    fig.legend(
        list(seen.values()), list(seen.keys()), loc="outside lower center", ncol=2, fontsize=8
    )
    n = max(np.atleast_2d(v).shape[0] for by in errors.values() for v in by.values())
    spread = f"median of {n} runs, band: min-max; " if n > 1 else ""
    fig.suptitle(
        f"Estimation error on the three Chicago paths ({spread}dashed: the paper's average errors)",
        fontsize=11,
    )
    return fig


def fig_kidnap(
    errors: Mapping[str, Mapping[str, np.ndarray]],
    kidnap_step: int,
    tile_m: float = 60.0,
    before: int = 20,
    after: int = 45,
) -> Figure:
    """Estimation error around the kidnapping, one panel per path (the kidnap experiments,
    :mod:`wag.studies.kidnap`): the steps from ``before`` ahead of ``kidnap_step`` to ``after``
    past it, a vertical line at the jump and a horizontal one at one tile (``tile_m``, what
    "back" means).

    Args:
        errors: ``{experiment: {system: (S, T) metres}}``.
    """
    if not errors:
        raise ValueError("errors is empty: pass {experiment: {system: (S, T) errors}}")
    k = int(kidnap_step)
    lo = max(0, k - int(before))
    cut = {
        exp: {s: np.atleast_2d(v)[:, lo : k + int(after) + 1] for s, v in by.items()}
        for exp, by in errors.items()
    }
    fig, axes = new_grid(1, len(cut), (5.0 * len(cut), 4.0), sharey=True)
    for ax, (exp, by_system) in zip(axes, cut.items(), strict=True):
        _curves(ax, by_system)
        ax.axvline(k - lo, color="0.2", linestyle=":", linewidth=1.2)
        ax.axhline(tile_m, color="0.5", linestyle="--", linewidth=0.9)
        ax.set_title(exp)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{int(v) - (k - lo):+d}"))
        ax.set_xlabel(f"steps from the kidnapping (step {k})")
    _log_metres(axes[0])
    axes[0].set_ylabel("estimation error (m)")
    seen: dict[str, object] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab.split(" (median")[0], h)
    fig.legend(
        list(seen.values()), list(seen.keys()), loc="outside lower center", ncol=2, fontsize=8
    )
    n = max(np.atleast_2d(v).shape[0] for by in errors.values() for v in by.values())
    fig.suptitle(
        f"A kidnapping at step {k}: the error before and after (median of {n} runs, band: "
        f"min-max; dashed: one tile, {tile_m:g} m)",
        fontsize=11,
    )
    return fig


def fig_mse_conv(
    rms: Mapping[str, np.ndarray],
    threshold_m: float = 60.0,
    paper_convergence_step: Mapping[str, float | None] | None = None,
    title: str = "Paper Fig. mse_conv: particle convergence (Chicago C-1)",
    ax: Axes | None = None,
) -> Figure:
    """Root-mean-square particle distance to the truth per step, with the one-tile convergence line.

    Args:
        rms: ``{system: (S, T) or (T,) metres}``.
        threshold_m: the convergence level (the tile size, 60 m in Chicago).
        paper_convergence_step: ``{system: step}`` the paper reports (vertical dashed lines).
    """
    if not rms:
        raise ValueError("rms is empty: pass {system: (S, T) RMS distances}")
    fig, ax = new_axes(ax, (8.0, 4.2))
    _curves(ax, rms)
    ax.axhline(threshold_m, **PAPER_STYLE, label=f"converged: below one tile ({threshold_m:g} m)")
    for k, (system, step) in enumerate((paper_convergence_step or {}).items()):
        if step is not None:
            ax.axvline(
                step,
                color=color_of(system, k),
                linestyle=":",
                linewidth=1.2,
                label=f"paper: {label_of(system).split(' (')[0]} converges at step {step:g}",
            )
    _log_metres(ax)
    ax.set_xlabel("filter step")
    ax.set_ylabel("RMS particle distance to the truth (m)")
    ax.set_xlim(left=0)
    ax.set_title(title)
    ax.legend(loc="upper right")
    return fig


def _short(system: str) -> str:
    """``"WAG"``, ``"baseline"``: the legend label without its parenthesis."""
    return label_of(system).split(" (")[0]


def _far_corner(point_km: np.ndarray, bounds: Bounds, size: float) -> list[float]:
    """Inset rectangle ``[x0, y0, w, h]`` (axes fraction) in the upper-left, upper-right or
    lower-right corner farthest from ``point_km`` (the lower left holds the legend)."""
    w, h = (bounds[2] - bounds[0]) / 1000, (bounds[3] - bounds[1]) / 1000
    f = np.array([point_km[0] / w, point_km[1] / h])
    corners = {
        (0.02, 0.98 - size): (0.02 + size / 2, 0.98 - size / 2),
        (0.98 - size, 0.98 - size): (0.98 - size / 2, 0.98 - size / 2),
        (0.98 - size, 0.02 + 0.06): (0.98 - size / 2, 0.08 + size / 2),
    }
    best = max(corners, key=lambda c: float(np.hypot(*(np.array(corners[c]) - f))))
    return [best[0], best[1], size, size]


def fig_exp_pf(
    map_image: np.ndarray | None,
    bounds: Bounds,
    final_clouds: Mapping[str, np.ndarray],
    truth_xy: np.ndarray,
    estimates: Mapping[str, np.ndarray] | None = None,
    threshold_m: float = 60.0,
    inset_half_m: float = 120.0,
    zoom_image: np.ndarray | None = None,
    zoom_bounds: Bounds | None = None,
    max_points: int = 20_000,
    ax: Axes | None = None,
) -> Figure:
    """Paper Fig. exp_pf: final particle dispersion of each system on the map, WAG's cloud in an
    inset.

    Args:
        final_clouds: ``{system: (N, 2) particles after the last step}`` (e.g. baseline, wag).
        truth_xy: ``(2,)`` the true final location.
        estimates: ``{system: (2,) final estimate}`` (default: each cloud's mean); drawn as a
            cross with its distance to the truth, since a converged cloud is a dot at city scale.
        threshold_m: radius of the one-tile circle drawn around the truth in the inset.
        zoom_image, zoom_bounds: a sharper map around the truth for the inset, if any.
    """
    fig, ax = new_axes(ax, (7.4, 6.6))
    _show_map(ax, map_image, bounds)
    t = _km(truth_xy, bounds)
    for k, (system, cloud) in enumerate(final_clouds.items()):
        _cloud(
            ax,
            cloud,
            bounds,
            color_of(system, k),
            f"{_short(system)}: final particles",
            max_points,
            size=2.5,
        )
    for k, (system, cloud) in enumerate(final_clouds.items()):
        est = np.asarray(
            (estimates or {}).get(system, np.mean(np.asarray(cloud, dtype=np.float64), axis=0))
        )
        d = float(np.hypot(*(est - np.asarray(truth_xy, dtype=np.float64))))
        ax.plot(
            *_km(est, bounds),
            marker="X",
            color=color_of(system, k),
            markeredgecolor="k",
            markersize=11,
            linestyle="none",
            zorder=7,
            label=f"{_short(system)} estimate: {d:,.0f} m from the truth",
        )
    ax.plot(
        *t,
        marker="*",
        color="yellow",
        markeredgecolor="k",
        markersize=15,
        linestyle="none",
        zorder=6,
        label="true location",
    )
    _legend(ax, loc="lower left")
    ins = ax.inset_axes(_far_corner(t, bounds, 0.38), zorder=10)
    window = _window(truth_xy, inset_half_m, bounds)
    _show_map_window(ins, map_image, bounds, window, zoom_image, zoom_bounds)
    for k, (system, cloud) in enumerate(final_clouds.items()):
        _cloud(ins, cloud, bounds, color_of(system, k), system, max_points, size=5)
    ins.plot(
        *t,
        marker="*",
        color="yellow",
        markeredgecolor="k",
        markersize=12,
        linestyle="none",
        zorder=6,
    )
    circle_t = np.linspace(0, 2 * np.pi, 100)
    ins.plot(
        t[0] + threshold_m / 1000 * np.cos(circle_t),
        t[1] + threshold_m / 1000 * np.sin(circle_t),
        color="k",
        linestyle="--",
        linewidth=1.0,
        zorder=5,
    )
    ins.set_ylabel("")
    ins.set_xticks([])
    ins.set_yticks([])
    ins.set_xlabel(
        f"inset: {2 * inset_half_m:g} m around the truth, {threshold_m:g} m circle",
        fontsize=7,
        color="k",
        backgroundcolor="white",
    )
    ax.indicate_inset_zoom(ins, edgecolor="k", alpha=0.8)
    ax.set_title("Paper Fig. exp_pf: final particle dispersion (Chicago C-1)")
    return fig
