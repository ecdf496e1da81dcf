"""Figs. base_meas_model and our_meas_model: the measurement models against validation pairs.

Paper, Section "Particle Filter Measurement Model": the Euclidean embedding distance ``d`` of
positive and semi-positive validation pairs is not exponentially distributed, so the baseline's
``beta exp(-beta d)`` (Eq. 3) misjudges the likelihood; WAG's ``z = max_j s_j - s_k`` follows a
zero-mean Gaussian (Eq. 4) with sigma about 0.1. On ``z >= 0`` that Gaussian is a half-normal,
``2 N(z; 0, sigma)``, which is the density drawn here so the curve and the histogram share one
normalisation. Fits and goodness of fit come from :mod:`wag.filter.measurement`; the validation
pairs from :mod:`wag.studies.measurement` (``measurement_pairs``), which
:func:`measurement_figures` and :func:`measurement_fit_frame` turn into the figures and the table.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from wag.figures.style import NETWORK_LABELS, PAPER_STYLE, new_axes, new_grid
from wag.filter.measurement import (
    ExponentialModel,
    GaussianModel,
    fit_exponential_beta,
    fit_gaussian_sigma,
    goodness_of_fit,
)

PAPER_SIGMA = 0.1
_POS_COLOR, _SEMI_COLOR, _MODEL_COLOR = "#2ca02c", "#1f77b4", "#d62728"


def _check_sample(x: np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(x, dtype=np.float64).reshape(-1)
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be a non-empty sample of finite values; got {v.size} values")
    return v


def _stacked_hist(ax: Axes, pos: np.ndarray, semi: np.ndarray, bins: np.ndarray) -> None:
    """Density histogram of the pooled sample, split into its positive and semi-positive parts."""
    n = pos.size + semi.size
    width = np.diff(bins)
    h_pos, _ = np.histogram(pos, bins)
    h_semi, _ = np.histogram(semi, bins)
    ax.bar(
        bins[:-1],
        h_pos / (n * width),
        width=width,
        align="edge",
        color=_POS_COLOR,
        alpha=0.55,
        label=f"positive pairs (n={pos.size})",
    )
    ax.bar(
        bins[:-1],
        h_semi / (n * width),
        width=width,
        align="edge",
        bottom=h_pos / (n * width),
        color=_SEMI_COLOR,
        alpha=0.55,
        label=f"semi-positive pairs (n={semi.size})",
    )


def fig_base_meas_model(
    d_pos: np.ndarray, d_semi: np.ndarray, beta: float, bins: int = 40, ax: Axes | None = None
) -> Figure:
    """Paper Fig. base_meas_model: distances of validation pairs vs the fitted exponential model.

    Args:
        d_pos, d_semi: ``(n,)`` Euclidean distances between unit ground and tile embeddings
            (``0..2``) of positive and of semi-positive pairs.
        beta: the exponential model's rate (fitted on the pooled sample), 1/distance.
    """
    d_pos, d_semi = _check_sample(d_pos, "d_pos"), _check_sample(d_semi, "d_semi")
    fig, ax = new_axes(ax)
    d = np.concatenate([d_pos, d_semi])
    edges = np.linspace(0.0, min(2.0, float(d.max()) * 1.1), bins + 1)
    _stacked_hist(ax, d_pos, d_semi, edges)
    x = np.linspace(0.0, edges[-1], 400)
    ax.plot(
        x,
        beta * np.exp(-beta * x),
        color=_MODEL_COLOR,
        linewidth=2,
        label=rf"exponential model $\beta e^{{-\beta d}}$, $\hat\beta$={beta:.2f} (Eq. 3)",
    )
    mu, sd = float(d.mean()), float(d.std())
    ax.plot(
        x,
        np.exp(-0.5 * ((x - mu) / sd) ** 2) / (sd * math.sqrt(2 * math.pi)),
        color="0.2",
        linestyle=":",
        linewidth=1.5,
        label=f"Gaussian with the sample's mean {mu:.2f} and sd {sd:.2f}",
    )
    ax.set_xlabel("Euclidean distance between ground and tile embeddings $d$ (unit vectors)")
    ax.set_ylabel("probability density")
    ax.set_xlim(0, edges[-1])
    ax.set_title(
        "Paper Fig. base_meas_model: distance $d$ of matching pairs vs the exponential model",
        fontsize=10,
    )
    ax.legend(loc="best")
    return fig


def fig_our_meas_model(
    z_pos: np.ndarray,
    z_semi: np.ndarray,
    sigma: float,
    sigma_paper: float = PAPER_SIGMA,
    bins: int = 40,
    ax: Axes | None = None,
) -> Figure:
    """Paper Fig. our_meas_model: ``z = max(s) - s_k`` of validation pairs vs the fitted Gaussian.

    Args:
        z_pos, z_semi: ``(n,)`` values ``>= 0`` for positive and semi-positive pairs
            (:func:`wag.filter.measurement.pair_z_values`).
        sigma: the fitted standard deviation; ``sigma_paper`` is drawn dashed for comparison.
    """
    z_pos, z_semi = _check_sample(z_pos, "z_pos"), _check_sample(z_semi, "z_semi")
    fig, ax = new_axes(ax)
    z = np.concatenate([z_pos, z_semi])
    top = max(float(np.quantile(z, 0.995)) * 1.15, 3.5 * min(sigma, sigma_paper))
    edges = np.linspace(0.0, top, bins + 1)
    _stacked_hist(ax, z_pos, z_semi, edges)
    x = np.linspace(0.0, top, 400)

    def half_normal(s: float) -> np.ndarray:
        return 2.0 * np.exp(-0.5 * (x / s) ** 2) / (s * math.sqrt(2 * math.pi))

    ax.plot(
        x,
        half_normal(sigma),
        color=_MODEL_COLOR,
        linewidth=2,
        label=rf"Gaussian model $N(z; 0, \hat\sigma)$ on $z \geq 0$, "
        rf"$\hat\sigma$={sigma:.3f} (Eq. 4)",
    )
    ax.plot(
        x, half_normal(sigma_paper), **PAPER_STYLE, label=rf"paper's $\sigma$ = {sigma_paper:g}"
    )
    n_zero = int(np.sum(z == 0))
    ax.set_xlabel(r"$z = \max_j s_j - s_k$ (cosine similarity units)")
    ax.set_ylabel("probability density")
    ax.set_xlim(0, top)
    ax.set_title(
        r"Paper Fig. our_meas_model: $z$ of matching pairs vs the Gaussian model", fontsize=10
    )
    ax.legend(
        loc="upper right",
        title=f"z = 0 (own tile is the database's best match): {n_zero} of {z.size} pairs",
        title_fontsize=8,
    )
    return fig


def _ecdf_panel(
    ax: Axes, values: np.ndarray, model_cdf, model_label: str, report, xlabel: str
) -> None:
    v = np.sort(values)
    ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color="0.15", label="empirical CDF")
    x = np.linspace(0.0, float(v.max()) * 1.05, 400)
    ax.plot(x, model_cdf(x), color=_MODEL_COLOR, linewidth=2, label=model_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("cumulative probability")
    ax.set_ylim(0, 1.02)
    ax.set_xlim(0, x[-1])
    ax.legend(
        loc="best",
        title=f"KS statistic D = {report.ks_statistic:.3f}\n"
        f"log-likelihood {report.loglik_per_sample:.3f} per pair",
        title_fontsize=8.5,
    )


def fig_meas_goodness_of_fit(
    d: np.ndarray, z: np.ndarray, beta: float, sigma: float, axes: list[Axes] | None = None
) -> Figure:
    """Goodness of fit of both models: empirical vs model CDF, with the Kolmogorov-Smirnov
    statistic.

    Args:
        d: ``(n,)`` Euclidean distances of positive + semi-positive pairs (baseline's measurement).
        z: ``(n,)`` ``max(s) - s_k`` of the same pairs (WAG's measurement).
        beta, sigma: the fitted parameters of the exponential and Gaussian models.

    The KS statistic ``sup |F_emp - F_model|`` (0 = perfect, 1 = worst) compares across the two
    variables; the log-likelihoods are per pair, each in its own variable's units.
    """
    d, z = _check_sample(d, "d"), _check_sample(z, "z")
    if axes is None:
        fig, axes = new_grid(1, 2, (10.5, 4.0))
    fig = axes[0].figure
    rep_d = goodness_of_fit(ExponentialModel(beta=beta), d)
    rep_z = goodness_of_fit(GaussianModel(sigma=sigma), z)
    _ecdf_panel(
        axes[0],
        d,
        lambda x: -np.expm1(-beta * x),
        rf"exponential, $\hat\beta$={beta:.2f}",
        rep_d,
        "embedding distance $d$",
    )
    axes[0].set_title("(a) baseline: exponential model of $d$ (Eq. 3)")
    from scipy.special import erf

    _ecdf_panel(
        axes[1],
        z,
        lambda x: erf(x / (sigma * math.sqrt(2))),
        rf"half-normal, $\hat\sigma$={sigma:.3f}",
        rep_z,
        r"$z = \max_j s_j - s_k$",
    )
    axes[1].set_title("(b) WAG: Gaussian model of $z$ (Eq. 4)")
    fig.suptitle(
        "Goodness of fit on validation pairs (positive + semi-positive): lower KS is better",
        fontsize=11,
    )
    return fig


def measurement_figures(pairs: dict[str, dict]) -> dict:
    """Figs. base_meas_model (baseline network's ``d``), our_meas_model (trinomial network's ``z``)
    and the goodness of fit of both, with the fitted parameters; ``pairs``:
    :func:`wag.studies.measurement.measurement_pairs`."""
    b, t = pairs["baseline"], pairs["trinomial"]
    beta, sigma = fit_exponential_beta(b["dist_true"]), fit_gaussian_sigma(t["z"])
    return {
        "fig_base_meas_model": fig_base_meas_model(
            b["dist_true"][b["kind"] == 1], b["dist_true"][b["kind"] == 2], beta
        ),
        "fig_our_meas_model": fig_our_meas_model(
            t["z"][t["kind"] == 1], t["z"][t["kind"] == 2], sigma
        ),
        "fig_meas_goodness_of_fit": fig_meas_goodness_of_fit(b["dist_true"], t["z"], beta, sigma),
    }


def measurement_fit_frame(pairs: dict[str, dict]) -> pd.DataFrame:
    """Both models fitted on both networks' validation pairs: parameter, KS statistic,
    log-likelihood."""
    rows = []
    for net, p in pairs.items():
        for model in (ExponentialModel.fit(p["dist_true"]), GaussianModel.fit(p["z"])):
            values = p["dist_true"] if isinstance(model, ExponentialModel) else p["z"]
            rep = goodness_of_fit(model, values)
            rows.append(
                {
                    "network": NETWORK_LABELS.get(net, net),
                    "model": "exponential on d (Eq. 3)"
                    if isinstance(model, ExponentialModel)
                    else "Gaussian on z (Eq. 4)",
                    "parameter": (
                        f"beta = {model.beta:.3f}"
                        if isinstance(model, ExponentialModel)
                        else f"sigma = {model.sigma:.4f} (paper 0.1)"
                    ),
                    "pairs": rep.n,
                    "KS statistic": rep.ks_statistic,
                    "log-likelihood per pair": rep.loglik_per_sample,
                }
            )
    return pd.DataFrame(rows)
