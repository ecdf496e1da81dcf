"""Figures draw what their data say: curves against closed forms, KS values against scipy, paper numbers."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from PIL import Image
from scipy import stats

from wag.figures import compute
from wag.figures.measurement import fig_base_meas_model, fig_meas_goodness_of_fit, fig_our_meas_model
from wag.figures.style import save_png


def _line(ax, label_part: str):
    hits = [ln for ln in ax.get_lines() if label_part in str(ln.get_label())]
    assert len(hits) == 1, f"expected one line labelled like {label_part!r}; got {[ln.get_label() for ln in ax.get_lines()]}"
    return hits[0]


# -- compute and storage ---------------------------------------------------------------------


def test_cost_model_reproduces_the_papers_chicago_numbers() -> None:
    n_wag = compute.n_tiles_for_area(compute.PAPER_CHICAGO_AREA_KM2, compute.WAG_SPACING_M)
    assert n_wag == pytest.approx(256 * 256)
    t_wag = compute.similarity_seconds(n_wag, compute.PAPER_SECONDS_PER_SIMILARITY)
    assert t_wag == pytest.approx(1.28, abs=0.005)  # paper: "approximately 1.28 seconds"
    n_cvm = compute.n_tiles_for_area(compute.PAPER_CHICAGO_AREA_KM2, compute.CVM_SPACING_M)
    t_cvm = compute.similarity_seconds(n_cvm, compute.PAPER_SECONDS_PER_SIMILARITY)
    assert t_cvm / 60 == pytest.approx(3.8, rel=0.03)  # paper: "approximately 3.8 minutes"
    assert n_cvm / n_wag == pytest.approx(174.24)  # paper: "approximately 175 less satellite imagery"
    assert compute.storage_bytes(256 * 256, 4096, 4) == 256 * 256 * 4096 * 4
    with pytest.raises(ValueError, match="spacing_m"):
        compute.n_tiles_for_area(1.0, 0.0)


def test_cost_table_rows_follow_the_closed_form() -> None:
    rows = compute.cost_table(np.array([2.0]), {"paper": 2e-5}, dim=8, bytes_per_value=2)
    by = {r["system"]: r for r in rows}
    assert by["wag"]["n_tiles"] == round(2e6 / 66**2) and by["cvm-net"]["n_tiles"] == 80_000
    assert by["cvm-net"]["storage_gb"] == pytest.approx(80_000 * 16 / 1e9)
    assert by["cvm-net"]["step_s_paper"] == pytest.approx(80_000 * 2e-5)


def test_storage_and_computation_figures_draw_the_model(tmp_path) -> None:
    areas = np.geomspace(1.0, 300.0, 50)
    fig = compute.fig_storage(areas, dim=16, bytes_per_value=4, marks={"Chicago": 236.0})
    ax_n, ax_s = fig.axes
    np.testing.assert_allclose(_line(ax_n, "5 m").get_ydata(), areas * 1e6 / 25)
    np.testing.assert_allclose(_line(ax_s, "66 m").get_ydata(), areas * 1e6 / 66**2 * 64 / 1e9)
    assert "km$^2$" in ax_n.get_xlabel() and "GB" in ax_s.get_ylabel()
    fig = compute.fig_computation(areas, {"paper": 1.9552e-5, "measured": 1e-8})
    assert len(fig.axes) == 2
    np.testing.assert_allclose(_line(fig.axes[1], "CVM-Net").get_ydata(), areas * 1e6 / 25 * 1e-8)
    assert "1.96e-05" in fig.axes[0].get_title()
    path = save_png(fig, tmp_path / "computation.png")
    assert Image.open(path).format == "PNG"
    with pytest.raises(ValueError, match="PNG"):
        save_png(fig, tmp_path / "computation.pdf")


def test_measured_time_per_similarity_is_the_median_call_over_the_tile_count() -> None:
    calls = []

    def make_scorer(tiles: np.ndarray):
        assert tiles.dtype == np.float32
        np.testing.assert_allclose(np.linalg.norm(tiles, axis=1), 1.0, rtol=1e-5)

        def score(query: np.ndarray) -> np.ndarray:
            calls.append(query.shape)
            time.sleep(0.02)
            return tiles @ query

        return score

    sps = compute.measure_seconds_per_similarity(make_scorer, 100, 8, np.random.default_rng(0), repeats=3)
    assert calls == [(8,)] * 4  # one warm-up and three timed calls
    assert 0.02 / 100 <= sps < 0.2 / 100
    with pytest.raises(ValueError, match="shape"):
        compute.measure_seconds_per_similarity(lambda t: (lambda q: q), 10, 4, np.random.default_rng(0), repeats=1)


# -- measurement models ----------------------------------------------------------------------


def _bars_area(ax) -> float:
    return sum(p.get_width() * p.get_height() for p in ax.patches)


def test_measurement_figures_show_a_normalised_histogram_and_the_fitted_densities() -> None:
    rng = np.random.default_rng(1)
    d_pos, d_semi = rng.normal(0.8, 0.1, 300).clip(0, 2), rng.normal(1.0, 0.1, 200).clip(0, 2)
    fig = fig_base_meas_model(d_pos, d_semi, beta=1.2)
    ax = fig.axes[0]
    assert _bars_area(ax) == pytest.approx(1.0, abs=1e-9)  # every sample falls inside [0, 1.1 max]
    line = _line(ax, "exponential")
    x = line.get_xdata()
    np.testing.assert_allclose(line.get_ydata(), 1.2 * np.exp(-1.2 * x))
    assert "base_meas_model" in ax.get_title()

    z = np.abs(rng.normal(0.0, 0.08, 400))
    z[:40] = 0.0
    fig = fig_our_meas_model(z[:250], z[250:], sigma=0.08)
    ax = fig.axes[0]
    model = _line(ax, "Gaussian model")
    x = model.get_xdata()
    np.testing.assert_allclose(model.get_ydata(), 2 * stats.norm.pdf(x, scale=0.08))
    # the curve is a density on z >= 0: it integrates to ~1 over the plotted range
    assert np.trapezoid(model.get_ydata(), x) == pytest.approx(1.0, abs=1e-3)
    paper = _line(ax, "paper")
    np.testing.assert_allclose(paper.get_ydata(), 2 * stats.norm.pdf(x, scale=0.1))
    assert "40 of 400" in ax.get_legend().get_title().get_text()


def test_goodness_of_fit_figure_reports_the_ks_statistic_scipy_computes() -> None:
    rng = np.random.default_rng(2)
    d = rng.normal(0.9, 0.1, 500).clip(0, 2)
    z = np.abs(rng.normal(0.0, 0.07, 500))
    beta, sigma = 1.0 / d.mean(), math.sqrt(np.mean(z**2))
    fig = fig_meas_goodness_of_fit(d, z, beta, sigma)
    ks_d = stats.kstest(d, stats.expon(scale=1 / beta).cdf).statistic
    ks_z = stats.kstest(z, stats.halfnorm(scale=sigma).cdf).statistic
    assert f"D = {ks_d:.3f}" in fig.axes[0].get_legend().get_title().get_text()
    assert f"D = {ks_z:.3f}" in fig.axes[1].get_legend().get_title().get_text()
    ll_z = np.mean(stats.halfnorm(scale=sigma).logpdf(z))
    assert f"{ll_z:.3f} per pair" in fig.axes[1].get_legend().get_title().get_text()
    with pytest.raises(ValueError, match="d must be"):
        fig_meas_goodness_of_fit(np.array([]), z, beta, sigma)
