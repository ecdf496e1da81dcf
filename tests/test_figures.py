"""Figures draw what their data say: curves against closed forms, KS values against scipy, paper
numbers."""

from __future__ import annotations

import math
import time

import numpy as np
import pandas as pd
import pytest
from PIL import Image
from scipy import stats

from wag.figures import compute
from wag.figures.measurement import (
    fig_base_meas_model,
    fig_meas_goodness_of_fit,
    fig_our_meas_model,
)
from wag.figures.style import save_png
from wag.studies.compute import TIMED_DIMS, measure_seconds_per_similarity


def _line(ax, label_part: str):
    hits = [ln for ln in ax.get_lines() if label_part in str(ln.get_label())]
    assert len(hits) == 1, (
        f"expected one line labelled like {label_part!r}; "
        f"got {[ln.get_label() for ln in ax.get_lines()]}"
    )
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
    assert n_cvm / n_wag == pytest.approx(
        174.24
    )  # paper: "approximately 175 less satellite imagery"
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

    sps = measure_seconds_per_similarity(make_scorer, 100, 8, np.random.default_rng(0), repeats=3)
    assert calls == [(8,)] * 4  # one warm-up and three timed calls
    assert 0.02 / 100 <= sps < 0.2 / 100
    with pytest.raises(ValueError, match="shape"):
        measure_seconds_per_similarity(
            lambda t: lambda q: q, 10, 4, np.random.default_rng(0), repeats=1
        )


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
    assert "40 of 400 pairs" in ax.get_legend().get_title().get_text()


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


# -- run figures -----------------------------------------------------------------------------


def test_run_curves_show_the_median_over_seeds_and_the_papers_levels() -> None:
    from wag.figures.runs import fig_err_conv, fig_mse_conv, fig_vig_conv

    rng = np.random.default_rng(3)
    err = {"wag": rng.uniform(0, 1000, (3, 30)), "baseline": rng.uniform(500, 2000, (3, 30))}
    fig = fig_err_conv(err, {"wag": 314.0, "baseline": 1529.0})
    ax = fig.axes[0]
    np.testing.assert_allclose(
        _line(ax, "WAG (trinomial").get_ydata(), np.median(err["wag"], axis=0)
    )
    np.testing.assert_allclose(_line(ax, "1529").get_ydata(), [1529.0, 1529.0])
    assert "(m)" in ax.get_ylabel() and "err_conv" in ax.get_title()
    # logarithmic, as the Rerun view: after convergence the curves are not a line at zero
    assert ax.get_yscale() == "log" and ax.get_ylim()[1] >= 1529.0
    assert fig_vig_conv(err, {"wag": 314.0}).axes[0].get_yscale() == "log"
    band = (
        ax.collections[0].get_paths()[0].vertices
    )  # fill_between: min over seeds below, max above
    assert band[:, 1].min() == pytest.approx(err["wag"].min()) and band[
        :, 1
    ].max() == pytest.approx(err["wag"].max())
    fig = fig_mse_conv({"wag": err["wag"][0]}, 60.0, {"wag": 74, "baseline": None})
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    np.testing.assert_allclose(_line(ax, "60 m").get_ydata(), [60.0, 60.0])
    np.testing.assert_allclose(_line(ax, "step 74").get_xdata(), [74, 74])
    with pytest.raises(ValueError, match="empty"):
        fig_err_conv({})


def test_error_panels_keep_every_papers_level_in_range() -> None:
    from wag.figures.runs import fig_err_paths

    rng = np.random.default_rng(6)
    errors = {e: {"wag": rng.uniform(0, 100, (2, 10))} for e in ("chicago-c1", "chicago-c3")}
    fig = fig_err_paths(errors, {"chicago-c1": {"wag": 314.0}, "chicago-c3": {"wag": 2130.0}})
    for ax in fig.axes:  # shared logarithmic y: the highest level shows, and the lowest error
        assert ax.get_yscale() == "log"
        lo, hi = ax.get_ylim()
        assert 0 < lo <= min(v.min() for by in errors.values() for v in by.values())
        assert hi >= 2130.0
    np.testing.assert_allclose(
        _line(fig.axes[1], "WAG (").get_ydata(), np.median(errors["chicago-c3"]["wag"], axis=0)
    )


def test_map_figures_place_paths_and_clouds_in_km_from_the_grid_corner() -> None:
    from wag.figures.runs import fig_bam, fig_exp_pf, fig_path

    bounds = (1000.0, 2000.0, 7000.0, 8000.0)
    image = np.zeros((60, 60, 3), np.uint8)
    truth = np.array([[1500.0, 2500.0], [4000.0, 5000.0], [6000.0, 7000.0]])
    est = truth + [[900.0, 0.0], [30.0, 40.0], [3.0, 4.0]]
    fig = fig_path(image, bounds, truth, est)
    ax = fig.axes[0]
    np.testing.assert_allclose(
        _line(ax, "true path").get_xydata(), (truth - [1000.0, 2000.0]) / 1000
    )
    assert ax.get_xlim() == (0.0, 6.0) and ax.get_ylim() == (0.0, 6.0)
    rng = np.random.default_rng(4)
    init = rng.normal(truth[0] + [1300.0, 0.0], 100.0, (500, 2))
    final = rng.normal(truth[-1], 5.0, (500, 2))
    fig = fig_bam(
        image, bounds, init, truth[0] + [1300.0, 0.0], truth[0], final, est[-1], truth[-1]
    )
    assert "1.30 km from the truth" in fig.axes[0].get_title()
    assert "5 m from the truth" in fig.axes[1].get_title()  # hypot(3, 4)
    fig = fig_exp_pf(
        image,
        bounds,
        {"baseline": init, "wag": final},
        truth[-1],
        {"baseline": truth[-1] + [1200.0, 500.0], "wag": est[-1]},
    )
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert (
        "baseline estimate: 1,300 m from the truth" in labels
        and "WAG estimate: 5 m from the truth" in labels
    )
    with pytest.raises(ValueError, match="same shape"):
        fig_path(image, bounds, truth, est[:2])


# -- tables ----------------------------------------------------------------------------------


def _agg():
    import pandas as pd

    from wag.experiments.table import aggregate

    rows = [
        ("chicago-c1", "wag", 0, 300.0, 20.0, 70),
        ("chicago-c1", "wag", 1, 320.0, 25.0, None),
        ("chicago-c1", "wag", 2, 340.0, 30.0, 80),
        ("chicago-c1", "baseline", 0, 1500.0, 1200.0, None),
        ("singapore", "wag", 0, 6.5, 4.0, 0),
        ("singapore", "baseline", 0, 12.0, 9.0, 0),
    ]
    df = pd.DataFrame(
        rows,
        columns=[
            "experiment",
            "system",
            "seed",
            "average_error_m",
            "final_error_m",
            "convergence_step",
        ],
    )
    df["converged"] = df["convergence_step"].notna()
    return aggregate(df)


def test_summary_results_table_puts_our_median_and_range_beside_the_paper() -> None:
    import pandas as pd

    from wag.figures.tables import compare_line, sing_acc_frame, summary_results_frame

    agg = _agg()
    t = summary_results_frame(agg).set_index(["metric", "system"])
    assert t.loc[("average error (m)", "WAG"), "chicago-c1 ours"] == "320 [300-340]"
    assert t.loc[("average error (m)", "WAG"), "chicago-c1 paper"] == "314"
    assert t.loc[("final error (m)", "Baseline"), "chicago-c1 paper"] == "1236"
    assert (
        t.loc[("convergence (steps)", "WAG"), "chicago-c1 ours"] == "80 [70-never] (2/3 converged)"
    )
    assert t.loc[("convergence (steps)", "Baseline"), "chicago-c1 paper"] == "-"
    assert t.loc[("average error (m)", "WAG"), "chicago-c2 ours"] == "not run"
    s = sing_acc_frame(agg).set_index("system")
    assert (
        s.loc["WAG", "average error (m), ours"] == "6.5"
        and s.loc["WAG", "average error (m), paper"] == "5.92"
    )
    assert s.loc["CVM-Net (Hu et al.)", "average error (m), paper"] == "16.39"
    rank = "true tile's median rank on the route (0 = first, of 256)"
    assert s.loc["WAG", rank] == "n/a"  # summaries without the diagnostic
    from wag.experiments.table import aggregate

    runs = pd.DataFrame(
        {
            "experiment": ["singapore"] * 3,
            "system": ["wag"] * 3,
            "seed": [0, 1, 2],
            "average_error_m": [6.0, 7.0, 8.0],
            "final_error_m": [5.0, 5.0, 5.0],
            "convergence_step": [0, 0, 0],
            "converged": [True] * 3,
            "route_median_rank": [9.0, 13.0, 11.5],
        }
    )
    assert sing_acc_frame(aggregate(runs)).set_index("system").loc["WAG", rank] == "11.5"
    assert (
        compare_line(agg, "singapore", "baseline", "average_error_m")
        == "Baseline, singapore, average error: 12.0 m over 1 seed(s) (paper: 16.39 m for CVM-Net)"
    )
    assert (
        compare_line(agg, "chicago-c1", "wag", "final_error_m")
        == "WAG, chicago-c1, final error: 25.0 [20.0-30.0] m over 3 seed(s) (paper: 21 m)"
    )


def test_markdown_table_and_retrieval_frame() -> None:
    import pandas as pd

    from wag.figures.retrieval import retrieval_frame
    from wag.figures.tables import markdown_table
    from wag.retrieval import RetrievalResult

    md = markdown_table(pd.DataFrame({"a": [1.23456, float("nan")], "b|c": ["x|y", "z"]}))
    assert md.splitlines() == ["| a | b|c |", "| --- | --- |", "| 1.235 | x\\|y |", "|  | z |"]
    r = RetrievalResult(100, 2304, 0.25, 0.5, 0.6, 0.7, 0.8, 3.0)
    f = retrieval_frame(
        {"baseline": {"positive": r, "semi_positive": r}, "trinomial": {"positive": r}}
    )
    assert list(f["R@1 (%)"]) == [25.0, 25.0, 25.0]
    assert list(f["paper R@1 (%)"]) == ["41.1 (VIGOR net)", "3.7 (VIGOR net)", ""]


def test_retrieval_examples_frame_exactly_the_true_tiles() -> None:
    from matplotlib.patches import Rectangle

    from wag.figures.retrieval import fig_retrieval_examples

    rng = np.random.default_rng(5)
    is_true = np.array([[False, True, False], [False, False, False]])
    fig = fig_retrieval_examples(
        rng.integers(0, 255, (2, 8, 32, 3), dtype=np.uint8),
        rng.integers(0, 255, (2, 3, 8, 8, 3), dtype=np.uint8),
        is_true,
        np.array([[0.9, 0.8, 0.7], [0.6, 0.5, 0.4]]),
        ["positive", "semi_positive"],
        "t",
    )
    framed = [k for k, a in enumerate(fig.axes) if any(isinstance(p, Rectangle) for p in a.patches)]
    assert framed == [2]  # row 0, second tile (axes: pano, t1, t2, t3 per row)
    assert fig.axes[0].get_title() == "positive query: own tile at rank 2"
    assert fig.axes[4].get_title() == "semi-positive query: own tile not in the top 3"


# -- data and the command --------------------------------------------------------------------


@pytest.mark.slow
def test_quick_runs_feed_the_figures_through_the_experiment_stage(tmp_path) -> None:
    from wag.studies import runs as data

    s = data.ensure_runs(["singapore"], ["wag"], tmp_path, quick=True, progress=False)
    assert list(s["system"]) == ["wag"] and list(s["seed"]) == [0]
    curves = data.step_curves(s, "singapore", "error_m")
    steps = data.step_table(s["path"][0])
    np.testing.assert_allclose(curves["wag"][0], steps["error_m"])
    assert curves["wag"].shape == (1, data.QUICK_OVERRIDES["max_steps"])
    c = data.clouds(tmp_path, "singapore", "wag", 0)
    np.testing.assert_allclose(c["estimate_xy"], steps[["estimate_x", "estimate_y"]].to_numpy())
    np.testing.assert_allclose(
        c["initial_mean_xy"], c["truth_xy"][0]
    )  # Singapore starts at the truth
    np.testing.assert_allclose(
        c["initial_xy"], np.broadcast_to(c["truth_xy"][0], c["initial_xy"].shape), atol=1e-3
    )
    again = data.ensure_runs(
        ["singapore"], ["wag"], tmp_path, quick=True, progress=False
    )  # skipped, same rows
    assert list(again["path"]) == list(s["path"])


def test_full_mode_keeps_only_runs_made_with_the_presets_own_configuration(tmp_path) -> None:
    from wag.experiments.table import load_summaries
    from wag.studies import runs as data
    from wag.system.presets import make_config

    empty = load_summaries(tmp_path / "none")
    assert data.matching_runs(
        empty, make_config("singapore", "wag")
    ).empty  # no runs yet: no rows, no error
    data.ensure_runs(["singapore"], ["wag"], tmp_path, quick=True, progress=False)
    found = load_summaries(tmp_path)
    assert (
        len(data.matching_runs(found, make_config("singapore", "wag", data.QUICK_OVERRIDES))) == 1
    )
    assert data.matching_runs(
        found, make_config("singapore", "wag")
    ).empty  # quick runs are not full runs


def test_cli_writes_the_compute_figures_and_rejects_unknown_groups(tmp_path, capsys) -> None:
    from wag.cli import main

    assert main(["figures", "-o", str(tmp_path), "--quick", "--only", "compute"]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [
        "fig_computation.png",
        "fig_frontier.png",
        "fig_scale.png",
        "fig_storage.png",
        "runs",  # the approximate-maximum study's quick runs (Singapore, wag and wag-ivf)
        "table_compute.csv",
        "table_compute.md",
        "table_frontier.csv",
        "table_frontier.md",
        "table_ivf.csv",
        "table_ivf.md",
        "table_scale.csv",
        "table_scale.md",
    ]
    ivf = pd.read_csv(tmp_path / "table_ivf.csv")
    assert ivf["system"].tolist() == ["wag", "wag-ivf"] and (ivf["runs"] == 3).all()
    assert ivf.loc[0, "steps_max_short_pct"] == 0 and ivf.loc[0, "largest_gap"] == 0
    assert main(["figures", "-o", str(tmp_path), "--only", "bogus"]) == 2
    assert "unknown group" in capsys.readouterr().err


def test_publish_copies_the_reference_set_as_small_palette_pngs(tmp_path) -> None:
    from wag.cli.figures_groups import publish_reference

    src = tmp_path / "reports"
    fig = compute.fig_storage(np.geomspace(1.0, 300.0, 20))
    save_png(fig, src / "fig_storage.png")
    (src / "table_compute.md").write_text("| a |\n| --- |\n| 1 |\n")
    (src / "fig_not_in_the_set.png").write_bytes((src / "fig_storage.png").read_bytes())
    out = publish_reference(src, tmp_path / "docs", max_px=400)
    assert sorted(p.name for p in out) == ["fig_storage.png", "table_compute.md"]
    img = Image.open(tmp_path / "docs" / "fig_storage.png")
    assert img.mode == "P" and img.width == 400
    assert (tmp_path / "docs" / "table_compute.md").read_text() == "| a |\n| --- |\n| 1 |\n"


def test_cli_group_names_match_the_builders() -> None:
    from wag.cli.figures import GROUP_NAMES
    from wag.cli.figures_groups import GROUPS

    assert tuple(GROUPS) == GROUP_NAMES


def test_the_timed_embedding_sizes_end_with_the_storage_figures_size() -> None:
    """The compute study times the size the storage figures assume (the two modules name it
    apart: the figures import no study)."""
    assert TIMED_DIMS == (128, compute.PAPER_EMBED_DIM)


def test_pf_grid_figure_draws_both_filters_on_the_same_inputs(tmp_path, monkeypatch) -> None:
    """fig_pf_grid: each top panel scatters that step's particle cloud, each bottom panel shows
    the grid posterior's log10 mass relative to its best cell; both filters saw one odometry."""
    from wag.figures.filters import DECADES, fig_pf_grid, filter_comparison_table, pf_grid_table
    from wag.studies.chicago import filter_comparison

    monkeypatch.setenv("WAG_DATA", str(tmp_path))
    res = filter_comparison(quick=True)
    pf, grid = res["steps"]["particles"], res["steps"]["grid"]
    np.testing.assert_array_equal(pf["odometry_x"], grid["odometry_x"])  # the same inputs
    fig = fig_pf_grid(res)
    axes = np.array(fig.axes).reshape(2, -1)
    for col, t in enumerate(res["shown"]):
        cloud = res["clouds"]["particles"][t]
        got = axes[0, col].collections[0].get_offsets()
        drawn = np.isfinite(cloud["log_weights"])  # zero-weight particles are left out
        assert drawn.sum() > 0 and len(got) == drawn.sum()
        np.testing.assert_allclose(np.sort(got[:, 0]), np.sort(cloud["xy"][drawn, 0]))
        post = res["clouds"]["grid"][t]["posterior"]
        shown = axes[1, col].images[0].get_array()
        with np.errstate(divide="ignore"):
            want = np.log10(post / post.max())
        keep = want >= -DECADES
        np.testing.assert_allclose(shown[keep], want[keep])
        assert np.all(np.ma.getmaskarray(shown)[~keep])
    table = filter_comparison_table(res)
    assert list(table.index) == list(res["shown"])
    np.testing.assert_allclose(table[("grid", "error_m")], grid.loc[list(res["shown"]), "error_m"])
    named = pf_grid_table(res)  # Table pf_grid: a step column, then "<filter>: <label>"
    assert list(named["step"]) == list(res["shown"])
    assert list(named.columns[1:3]) == ["particles: error (m)", "particles: RMS to truth (m)"]
    np.testing.assert_array_equal(named["grid: mass within 60 m"], table[("grid", "mass_within_m")])
