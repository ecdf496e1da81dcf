"""Every figure of the Chicago and Singapore notebooks (03, 04) from the studies' views of the
runs (:class:`wag.studies.chicago.ChicagoViews`, :class:`wag.studies.singapore.SingaporeViews`):
``{name: Figure}``, the names being the PNG files' (``fig_<paper label>``).

Figs. path, bam and exp_pf show one seed of the default world (seed 0) on its map; the per-step
curves show the median and range over every run, beside the paper's numbers
(:data:`wag.system.presets.PAPER_CHICAGO`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

from matplotlib.figure import Figure

from wag.figures import runs as fr
from wag.system.presets import PAPER_CHICAGO


def _pick(curves: Mapping[str, Any], systems: Iterable[str]) -> dict[str, Any]:
    """The curves of ``systems`` (those present), in that order."""
    return {k: curves[k] for k in systems if k in curves}


def _paper(experiment: str, metric: str, systems: Iterable[str]) -> dict[str, Any]:
    """The paper's ``metric`` of each of ``systems`` on ``experiment``."""
    return {s: PAPER_CHICAGO[experiment][s][metric] for s in systems}


def _fig_path(views: Any) -> Figure:
    """Fig. path: the true path and WAG's estimate on the map."""
    wag = views.clouds["wag"]
    return fr.fig_path(
        views.image,
        views.bounds,
        wag["truth_xy"],
        wag["estimate_xy"],
        title=f"Paper Fig. path: true path and WAG's estimate (Chicago C-1, seed {views.seed})",
    )


def _fig_bam(views: Any) -> Figure:
    """Fig. bam: WAG's particles before (a draw of the prior) and after, with a zoom."""
    wag = views.clouds["wag"]
    return fr.fig_bam(
        views.image,
        views.bounds,
        wag["initial_xy"],
        wag["initial_mean_xy"],
        wag["truth_xy"][0],
        wag["final_xy"],
        wag["final_estimate_xy"],
        wag["truth_xy"][-1],
        zoom_image=views.zoom_image,
        zoom_bounds=views.zoom_bounds,
        zoom_half_m=views.zoom_half_m,
        n_particles=int(wag["n_particles"]),
    )


def _fig_exp_pf(views: Any) -> Figure:
    """Fig. exp_pf: the final clouds of the baseline and WAG, with a zoom."""
    wag, base = views.clouds["wag"], views.clouds["baseline"]
    return fr.fig_exp_pf(
        views.image,
        views.bounds,
        {"baseline": base["final_xy"], "wag": wag["final_xy"]},
        wag["truth_xy"][-1],
        {"baseline": base["final_estimate_xy"], "wag": wag["final_estimate_xy"]},
        threshold_m=views.tile_m,
        zoom_image=views.zoom_image,
        zoom_bounds=views.zoom_bounds,
    )


def _fig_err_conv(views: Any) -> Figure:
    """Fig. err_conv: the error per step of WAG and the baseline on C-1."""
    return fr.fig_err_conv(
        _pick(views.error_curves["chicago-c1"], ("wag", "baseline")),
        _paper("chicago-c1", "average_error_m", ("wag", "baseline")),
    )


def _fig_mse_conv(views: Any) -> Figure:
    """Fig. mse_conv: the RMS particle distance to the truth per step on C-1."""
    return fr.fig_mse_conv(
        _pick(views.rms_curves, ("wag", "baseline")),
        views.tile_m,
        _paper("chicago-c1", "convergence_step", ("wag", "baseline")),
    )


def _fig_vig_conv(views: Any) -> Figure:
    """Fig. vig_conv: WAG with and without trinomial training on C-1."""
    return fr.fig_vig_conv(
        _pick(views.error_curves["chicago-c1"], ("wag", "no-trinomial")),
        _paper("chicago-c1", "average_error_m", ("wag", "no-trinomial")),
    )


def _fig_err_paths(views: Any) -> Figure:
    """Fig. err_paths: the error per step on every Chicago path."""
    return fr.fig_err_paths(
        dict(views.error_curves),
        {
            e: {s: v.get("average_error_m") for s, v in PAPER_CHICAGO[e].items()}
            for e in views.error_curves
        },
    )


#: The Chicago figures, in the order they are drawn and written.
CHICAGO_FIGURES: dict[str, Callable[[Any], Figure]] = {
    "fig_path": _fig_path,
    "fig_bam": _fig_bam,
    "fig_err_conv": _fig_err_conv,
    "fig_mse_conv": _fig_mse_conv,
    "fig_exp_pf": _fig_exp_pf,
    "fig_vig_conv": _fig_vig_conv,
    "fig_err_paths": _fig_err_paths,
}


def chicago_figures(views: Any) -> dict[str, Figure]:
    """Every Chicago figure of ``views`` (:func:`wag.studies.chicago.chicago_views`):
    ``{name: Figure}`` in :data:`CHICAGO_FIGURES` order."""
    return {name: draw(views) for name, draw in CHICAGO_FIGURES.items()}


def singapore_figures(views: Any) -> dict[str, Figure]:
    """Fig. sing_path of ``views`` (:func:`wag.studies.singapore.singapore_views`)."""
    fig = fr.fig_sing_path(views.image, views.bounds, views.truth_xy, views.estimate_xy)
    return {"fig_sing_path": fig}
