"""The grid (histogram) filter: its kernel and steps against closed forms and brute force, and as
an oracle for the particle filter (same inputs, several seeds, Monte Carlo error from the seeds).

Also the grid systems of the experiment registry, the uniform prior of both filters, the run
stage's outputs of a grid run and its Rerun posterior image.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import rerun as rr
from scipy import ndimage
from scipy.special import ive

from wag.config import ConfigError
from wag.experiments import RunInputs, make_config, results_text, run_experiment, run_paths
from wag.experiments.loop import CloudKeeper
from wag.experiments.runner import initial_distribution
from wag.filter import GaussianModel, GridFilter, MeasurementModel, MotionModel, ParticleFilter
from wag.filter.grid import cells_per_tile
from wag.filter.lattice import band_matrix, discrete_gaussian
from wag.geo import SINGAPORE, TileGrid
from wag.rerun_log import RerunLogger
from wag.rerun_log.layout import posterior_block, posterior_image, posterior_levels
from wag.system.seeding import scenario_rng
from wag.tiles.similarity import TileEmbeddings
from wag.world import odometry


class FieldModel(MeasurementModel):
    """Test model: the 'similarity' vector IS the per-tile log-likelihood."""

    name = "field"

    def tile_log_likelihood(self, similarities, out=None):
        out = np.empty(similarities.size) if out is None else out
        out[:] = similarities
        return out


def flat(grid: TileGrid) -> np.ndarray:
    """A similarity vector whose likelihood is the same on every tile."""
    return np.zeros(grid.n_tiles, dtype=np.float32)


def moments(rec) -> tuple[np.ndarray, np.ndarray]:
    """Mean ``(2,)`` and per-axis variance ``(2,)`` of a record's weighted points."""
    w = rec.weights if rec.weights is not None else np.exp(rec.log_weights)
    xy = rec.particles_xy.astype(np.float64)
    mean = w @ xy / w.sum()
    return mean, w @ (xy - mean) ** 2 / w.sum()


def grid_moments(gf: GridFilter) -> tuple[np.ndarray, np.ndarray]:
    """Mean and per-axis variance of the grid's posterior from the lattice geometry in float64
    (the records' points are float32: 3e-5 m apart at 500 m)."""
    x_min, _, _, y_max = gf.grid.bounds
    h, (dx, dy) = gf.cell_m, gf.offset_xy
    x = x_min + (np.arange(gf.cols) + 0.5) * h + dx
    y = y_max - (np.arange(gf.rows) + 0.5) * h + dy
    p = gf.posterior / gf.posterior.sum()
    px, py = p.sum(axis=0), p.sum(axis=1)
    mean = np.array([px @ x, py @ y])
    return mean, np.array([px @ (x - mean[0]) ** 2, py @ (y - mean[1]) ** 2])


# -- the kernel and the steps against closed forms --------------------------------------------


@pytest.mark.parametrize("t", [0.0, 1e-4, 0.0044, 0.3, 2.0, 30.0])
def test_discrete_gaussian_is_the_bessel_kernel_with_exact_moments_and_semigroup(t) -> None:
    k = discrete_gaussian(t)
    n = np.arange(len(k)) - len(k) // 2
    assert len(k) % 2 == 1 and k.sum() == pytest.approx(1.0, abs=1e-15)
    expected = ive(np.abs(n), t) if t else (n == 0).astype(float)
    # exp(-t) I_n(t), cut where the tails hold 1e-8, their mass and variance put back
    np.testing.assert_allclose(k, expected, rtol=1e-6, atol=1e-8)
    assert abs(k @ n) < 1e-15 and k @ n**2 == pytest.approx(t, rel=1e-13, abs=1e-15)
    assert np.all(k > 0)
    # T(t) * T(2 t) = T(3 t), the Gaussian's composition law
    both = np.convolve(k, discrete_gaussian(2 * t))
    three = discrete_gaussian(3 * t)
    pad = (len(both) - len(three)) // 2
    np.testing.assert_allclose(both[pad : len(both) - pad], three, atol=3e-8)  # the cut tails


@pytest.mark.parametrize(("n", "down"), [(7, 0), (7, 2), (7, -3), (7, 9), (40, 5)])
def test_band_matrix_is_the_move_plus_noise_of_a_brute_force_loop(n, down) -> None:
    k = discrete_gaussian(2.0)
    w = len(k) // 2
    want = np.zeros((n, n))
    for i in range(n):  # output row i takes input row i - down - e with weight k[w + e]
        for e in range(-w, w + 1):
            if 0 <= i - down - e < n:
                want[i, i - down - e] += k[w + e]
    np.testing.assert_array_equal(band_matrix(k, n, down).toarray(), want)


def test_uniform_likelihood_posterior_is_prior_convolved_with_motion_noise() -> None:
    # prior N(m0, s0^2), then T odometry steps with the particle filter's noise: the posterior
    # is N(m0 + sum u, s0^2 + sum s_t^2) per axis (the map is ten sigmas wide)
    grid = TileGrid((0.0, 0.0), 60.0, 40, 40)
    m0, s0 = np.array([1011.3, 1190.6]), 60.0
    motion = MotionModel(noise_frac=0.2, min_noise_m=0.5)
    rng = np.random.default_rng(3)
    odo = rng.normal([12.0, -7.0], 20.0, (12, 2))
    mean = m0 + odo.sum(axis=0)
    var = s0**2 + sum(motion.sigma_m(u) ** 2 for u in odo)
    sims = np.tile(flat(grid), (len(odo) + 1, 1))
    gf = GridFilter(grid, GaussianModel(0.1), motion, cell_m=15.0)
    gf.init_gaussian(m0, s0)
    g = gf.run(odo, sims, keep="full")[-1]
    np.testing.assert_allclose(np.exp(g.log_weights), gf.posterior.reshape(-1), rtol=1e-12)
    gm, gv = grid_moments(gf)
    np.testing.assert_allclose(gm, mean, atol=1e-6)
    np.testing.assert_allclose(g.estimate_xy, mean, atol=1e-6)
    np.testing.assert_allclose(gv, var, rtol=1e-9)
    np.testing.assert_allclose(moments(g)[1], var, rtol=1e-5)  # the record's float32 points
    assert g.metrics["spread_m"] == pytest.approx(math.sqrt(2 * var), rel=1e-5)
    # the particle filter on the same inputs: within its Monte Carlo error (iid draws here)
    n = 40_000
    pf = ParticleFilter(grid, GaussianModel(0.1), motion, n, rng=np.random.default_rng(0))
    pf.init_gaussian(m0, s0)
    p = pf.run(odo, sims, keep="full")[-1]
    pm, pv = moments(p)
    assert np.all(np.abs(pm - mean) < 4 * math.sqrt(var / n))
    assert np.all(np.abs(pv - var) < 4 * var * math.sqrt(2 / n))


def test_linear_gaussian_case_agrees_with_kalman() -> None:
    # as test_filter's Kalman case, exactly: 0.25 m tiles, one cell per tile
    grid = TileGrid((0.0, 0.0), 0.25, 480, 480)
    centers = grid.all_centers_xy()
    r_var, u = 25.0, np.array([4.0, 3.0])
    motion, q_var = MotionModel(noise_frac=0.2), (0.2 * 5.0) ** 2
    m0, p0 = np.array([40.0, 45.0]), 8.0**2
    truth, rng = m0 + np.array([3.0, -4.0]), np.random.default_rng(11)
    gf = GridFilter(grid, FieldModel(), motion, cell_m=0.25)
    gf.init_gaussian(m0, math.sqrt(p0))
    m, p = m0.copy(), p0
    for t in range(8):
        if t:
            truth, m, p = truth + u, m + u, p + q_var
        z = truth + rng.normal(0, math.sqrt(r_var), 2)
        gf.step(u if t else None, -0.5 * np.sum((centers - z) ** 2, axis=1) / r_var)
        k = p / (p + r_var)
        m, p = m + k * (z - m), (1 - k) * p
        mean, var = grid_moments(gf)
        # the tiles quantise the measurement by W^2 / 12 = 0.005 m^2 (against R = 25 m^2)
        np.testing.assert_allclose(mean, m, atol=2e-3)
        np.testing.assert_allclose(var, p, rtol=1e-3)


def test_sub_cell_odometry_has_no_drift_and_exact_start_is_exact() -> None:
    grid = TileGrid((100.0, -50.0), 60.0, 20, 20)
    start, u = np.array([431.7, 398.2]), np.array([7.3, -3.1])  # 0.49 and 0.21 cell a step
    gf = GridFilter(grid, GaussianModel(0.1), MotionModel(noise_frac=0.0), cell_m=15.0)
    gf.init_at(start)
    recs = gf.run(np.tile(u, (40, 1)), np.tile(flat(grid), (41, 1)), keep="full")
    for t, rec in enumerate(recs):  # one cell holds everything, exactly where the truth is
        assert rec.ess == pytest.approx(1.0)
        np.testing.assert_allclose(rec.estimate_xy, start + t * u, atol=1e-9)
        np.testing.assert_allclose(rec.extra["map_xy"], start + t * u, atol=1e-9)
    # with noise: the variance grows by exactly s^2 a step whatever the sub-cell shift
    gf = GridFilter(grid, GaussianModel(0.1), MotionModel(noise_frac=0.05), cell_m=15.0)
    gf.init_at(start)
    gf.run(np.tile(u, (40, 1)), np.tile(flat(grid), (41, 1)))
    mean, var = grid_moments(gf)
    np.testing.assert_allclose(mean, start + 40 * u, atol=1e-9)
    np.testing.assert_allclose(var, 40 * (0.05 * np.hypot(*u)) ** 2, rtol=1e-9)


def test_mass_leaving_the_map_is_lost_and_reported() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 8, 8)  # 32 x 32 cells of 15 m
    gf = GridFilter(grid, GaussianModel(0.1), MotionModel(noise_frac=0.1), cell_m=15.0)
    gf.init_uniform()
    u = np.array([3.4 * 15.0, -1.0 * 15.0])  # 3 cells east (0.4 cell stays in the offset), 1 south
    rec = gf.step(u, flat(grid))
    # brute force: the uniform prior padded, shifted, convolved with the sampled Bessel kernel
    t = (0.1 * np.hypot(*u) / 15.0) ** 2
    n = np.arange(-30, 31)
    k = ive(np.abs(n), t)
    big = np.zeros((100, 100))
    big[34 + 1 : 66 + 1, 34 + 3 : 66 + 3] = 1.0 / 32**2  # moved 1 row down, 3 columns right
    big = ndimage.convolve1d(ndimage.convolve1d(big, k, axis=0), k, axis=1, mode="constant")
    kept = big[34:66, 34:66].sum()
    assert rec.metrics["mass_lost"] == pytest.approx(1.0 - kept, rel=1e-8)
    assert rec.metrics["mass_lost"] == pytest.approx(1 - (29 / 32) * (31 / 32), abs=0.01)
    np.testing.assert_allclose(gf.offset_xy, [0.4 * 15.0, 0.0], atol=1e-9)


def test_update_keeps_tile_edges_in_place_whatever_the_lattice_offset() -> None:
    # uniform prior, likelihood on one tile only: the posterior is uniform over that tile, so
    # its mean is the tile's centre, for offsets of either sign on both axes
    grid = TileGrid((0.0, 0.0), 60.0, 10, 10)
    ll = np.full(grid.n_tiles, -np.inf)
    ll[4 * 10 + 6] = 0.0
    centre = grid.center_xy_of_index(46)
    for u in ([4.0, 5.5], [-4.0, 5.5], [4.0, -5.5], [-6.5, -2.0], [0.0, 3.0]):
        gf = GridFilter(grid, FieldModel(), MotionModel(noise_frac=0.0), cell_m=15.0)
        gf.init_uniform()
        rec = gf.step(np.array(u), ll)
        assert not rec.degenerate
        np.testing.assert_allclose(rec.estimate_xy, centre, atol=1e-9)
        # the cell points are an offset lattice: their mass-weighted mean is still the centre
        np.testing.assert_allclose(grid_moments(gf)[0], centre, atol=1e-9)


def test_fft_convolution_agrees_with_direct() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 12, 10)
    motion = MotionModel(noise_frac=0.3, min_noise_m=40.0)  # a wide kernel: 65+ taps
    out = {}
    for conv in ("direct", "fft"):
        gf = GridFilter(grid, GaussianModel(0.1), motion, cell_m=15.0, conv=conv)
        gf.init_gaussian(np.array([300.0, 350.0]), 80.0)
        gf.step(None, flat(grid))
        gf.step(np.array([37.0, -21.0]), flat(grid))
        out[conv] = gf.posterior.copy()
    assert len(discrete_gaussian((motion.sigma_m(np.array([37.0, -21.0])) / 15) ** 2)) > 41
    np.testing.assert_allclose(out["fft"], out["direct"], atol=1e-15 * out["direct"].max())


def test_degenerate_steps_keep_the_prediction_or_fall_back_to_uniform() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 6, 6)
    gf = GridFilter(grid, FieldModel(), MotionModel(noise_frac=0.0), cell_m=30.0)
    gf.init_at(np.array([100.0, 100.0]))
    rec = gf.step(None, np.full(grid.n_tiles, -np.inf))
    assert rec.degenerate and rec.ess == pytest.approx(1.0)
    np.testing.assert_allclose(rec.estimate_xy, [100.0, 100.0], atol=1e-9)
    rec = gf.step(np.array([-500.0, 0.0]), np.zeros(grid.n_tiles))  # off the west edge
    assert rec.degenerate and rec.metrics["mass_lost"] == pytest.approx(1.0)
    np.testing.assert_allclose(gf.posterior, 1.0 / gf.n)
    # a likelihood far below its maximum where the mass is: redone in logs, not lost
    gf.init_at(np.array([100.0, 100.0]))
    ll = np.zeros(grid.n_tiles)
    ll[grid.index_of_xy(np.array([[100.0, 100.0]]))[0]] = -2000.0
    rec = gf.step(None, ll)
    assert not rec.degenerate
    np.testing.assert_allclose(rec.estimate_xy, [100.0, 100.0], atol=1e-9)


def test_bad_inputs_are_named() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 4, 4)
    with pytest.raises(ValueError, match="cell_m=7"):
        GridFilter(grid, GaussianModel(0.1), cell_m=7.0)
    assert cells_per_tile(60.0, None) == 4 and cells_per_tile(90.0, 22.5) == 4
    gf = GridFilter(grid, GaussianModel(0.1))
    with pytest.raises(RuntimeError, match="init"):
        gf.step(None, flat(grid))
    with pytest.raises(ValueError, match="off the map"):
        gf.init_at(np.array([-5.0, 10.0]))
    with pytest.raises(ValueError, match="no mass on the map"):
        gf.init_gaussian(np.array([1e6, 0.0]), 1.0)
    gf.init_uniform()
    with pytest.raises(ValueError, match="similarity must have shape"):
        gf.step(None, np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match="odometry_xy"):
        gf.step(np.array([np.nan, 0.0]), flat(grid))


# -- the oracle: the particle filter against the grid on the same inputs -----------------------


def _route(grid: TileGrid, n: int, step_m: float, rng: np.random.Generator) -> np.ndarray:
    """``(n, 2)`` a wandering path of ``step_m`` steps kept in the middle 70 % of the grid."""
    x0, y0, x1, y1 = grid.bounds
    lo, hi = np.array([x0, y0]) + 0.15 * (x1 - x0), np.array([x1, y1]) - 0.15 * (y1 - y0)
    p, heading = [lo + [0.15, 0.4] * (hi - lo)], 0.4
    for _ in range(n - 1):
        heading += rng.normal(0.0, 0.4)
        while True:  # turn away from the edges of the box
            q = p[-1] + step_m * np.array([math.cos(heading), math.sin(heading)])
            if np.all((q >= lo) & (q <= hi)):
                break
            heading += 0.5
        p.append(q)
    return np.array(p)


def _scenario(grid, n_steps, frac, width_m, seed):
    """Truth, noisy odometry and a synthetic similarity per step (a bump at the truth plus
    noise), as the run stage would feed both filters."""
    rng = np.random.default_rng(seed)
    truth = _route(grid, n_steps, 50.0, rng)
    d = np.diff(truth, axis=0)
    odo = d + rng.normal(0.0, 1.0, d.shape) * frac * np.linalg.norm(d, axis=1, keepdims=True)
    centers = grid.all_centers_xy()
    sims = np.stack(
        [
            0.3
            + 0.5 * np.exp(-np.sum((centers - t) ** 2, axis=1) / (2 * width_m**2))
            + 0.05 * rng.standard_normal(grid.n_tiles)
            for t in truth
        ]
    ).astype(np.float32)
    return truth, odo, sims


def _pf_runs(grid, motion, init, odo, sims, truth, n, seeds):
    out = []
    for seed in seeds:
        pf = ParticleFilter(grid, GaussianModel(0.1), motion, n, rng=np.random.default_rng(seed))
        init(pf)
        out.append(pf.run(odo, sims, truth))
    return out


METRICS = ("spread_m", "mass_within_m", "rms_to_truth_m")


def test_particle_filter_agrees_with_the_grid_within_its_monte_carlo_error() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 16, 16)
    truth, odo, sims = _scenario(grid, 25, 0.05, 80.0, seed=5)
    motion, m0, s0 = MotionModel(0.05), truth[0] + [90.0, -60.0], 150.0
    gf = GridFilter(grid, GaussianModel(0.1), motion, cell_m=2.0)  # 480 x 480 cells
    gf.init_gaussian(m0, s0)
    g = gf.run(odo, sims, truth)
    init = lambda f: f.init_gaussian(m0, s0)  # noqa: E731
    runs = _pf_runs(grid, motion, init, odo, sims, truth, 10_000, range(16))
    for t in range(0, 25, 3):
        est = np.array([r[t].estimate_xy for r in runs])
        assert np.max(np.linalg.norm(est - g[t].estimate_xy, axis=1)) < 5.0, t
        se_mean = est.std(axis=0, ddof=1) / 4.0
        assert np.all(np.abs(est.mean(axis=0) - g[t].estimate_xy) < 4 * se_mean + 1e-9), t
        for key in METRICS:
            v = np.array([r[t].metrics[key] for r in runs])
            se = v.std(ddof=1) / math.sqrt(len(v))
            assert abs(v.mean() - g[t].metrics[key]) <= 4 * se + 1e-9, (t, key, v.mean(), se)


def test_particle_filter_with_wrong_noise_fails_the_oracle() -> None:
    # the oracle can fail: a grid run with 1.5 times the odometry noise is told apart
    grid = TileGrid((0.0, 0.0), 60.0, 16, 16)
    truth, odo, sims = _scenario(grid, 25, 0.05, 80.0, seed=5)
    m0, s0 = truth[0] + [90.0, -60.0], 150.0
    gf = GridFilter(grid, GaussianModel(0.1), MotionModel(0.075), cell_m=4.0)
    gf.init_gaussian(m0, s0)
    g = gf.run(odo, sims, truth)[-1]
    runs = _pf_runs(
        grid,
        MotionModel(0.05),
        lambda f: f.init_gaussian(m0, s0),
        odo,
        sims,
        truth,
        10_000,
        range(8),
    )
    v = np.array([r[-1].metrics["spread_m"] for r in runs])
    assert abs(v.mean() - g.metrics["spread_m"]) > 4 * v.std(ddof=1) / math.sqrt(len(v))


def test_singapore_sized_oracle_within_monte_carlo_and_cell_size_error() -> None:
    # Singapore: 16 x 16 tiles of 90 m, 100 steps of 50 m, exact start, 5 % odometry noise.
    # The posterior is narrow (8-17 m), so the grid's own error at cell h is measured as
    # |grid(h) - grid(h / 2)| and allowed beside the particle filter's Monte Carlo error
    grid = SINGAPORE.grid
    truth, odo, sims = _scenario(grid, 100, 0.05, 120.0, seed=7)
    motion = MotionModel(0.05)
    g = {}
    for cell in (6.0, 3.0):
        gf = GridFilter(grid, GaussianModel(0.1), motion, cell_m=cell)
        gf.init_at(truth[0])
        g[cell] = gf.run(odo, sims, truth)
    runs = _pf_runs(grid, motion, lambda f: f.init_at(truth[0]), odo, sims, truth, 10_000, range(8))
    for t in (1, 5, 10, 25, 50, 75, 99):
        ref = g[3.0][t]
        est = np.array([r[t].estimate_xy for r in runs])
        assert np.max(np.linalg.norm(est - ref.estimate_xy, axis=1)) < 1.5, t
        for key in METRICS:
            v = np.array([r[t].metrics[key] for r in runs])
            se = v.std(ddof=1) / math.sqrt(len(v))
            cell_err = abs(g[6.0][t].metrics[key] - ref.metrics[key])
            assert abs(v.mean() - ref.metrics[key]) <= 4 * se + cell_err + 1e-9, (t, key)
    # the default cell (a quarter tile, 22.5 m) is coarser than this posterior: still within
    # a cell of the particle filter, but not within its Monte Carlo error
    gf = GridFilter(grid, GaussianModel(0.1), motion)
    gf.init_at(truth[0])
    coarse = gf.run(odo, sims, truth)
    assert gf.cell_m == 22.5
    for t in (25, 50, 99):
        est = np.array([r[t].estimate_xy for r in runs])
        assert np.max(np.linalg.norm(est - coarse[t].estimate_xy, axis=1)) < 22.5


# -- the experiment stage ---------------------------------------------------------------------


def test_grid_systems_and_the_uniform_prior_in_the_registry() -> None:
    c = make_config("singapore", "wag-grid")
    assert (
        c["system"]["filter"] == "grid" and c["system"]["checkpoint"] == "multi-trinomial"
    )  # Singapore's network
    b = make_config("chicago-c1", "baseline-grid")
    assert b["system"]["filter"] == "grid" and b["system"]["measurement"]["kind"] == "exponential"
    assert make_config("chicago-c1", "wag")["system"]["filter"] == "particle"
    assert make_config("chicago-c1", "wag", {"filter": {"cell_m": 7.5}})["filter"]["cell_m"] == 7.5
    with pytest.raises(ConfigError, match="filter.cell_m"):
        make_config("chicago-c1", "wag-grid", {"filter": {"cell_m": 7.0}})
    with pytest.raises(ConfigError, match="system.filter"):
        make_config("chicago-c1", "wag", {"system": {"filter": "kalman"}})
    u = make_config("chicago-c1", "wag", {"init": {"kind": "uniform"}})
    assert initial_distribution(u, np.zeros(2), 0) == {"kind": "uniform"}


def _inputs(conf: dict) -> RunInputs:
    grid = SINGAPORE.grid
    truth, _, _ = _scenario(grid, 12, 0.05, 120.0, seed=2)
    rng = np.random.default_rng(4)
    e = rng.standard_normal((grid.n_tiles, 16)).astype(np.float32)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    q = e[grid.index_of_xy(truth)] + 0.2 * rng.standard_normal((len(truth), 16))
    q = (q / np.linalg.norm(q, axis=1, keepdims=True)).astype(np.float32)
    return RunInputs(grid, truth, TileEmbeddings(e), q, GaussianModel(0.1))


@pytest.mark.parametrize("kind", ["exact", "uniform"])
def test_a_grid_run_writes_the_tables_clouds_and_a_posterior_recording(tmp_path, kind) -> None:
    conf = make_config("singapore", "wag-grid", {"init": {"kind": kind}})
    summary = run_experiment(
        conf, 0, tmp_path, progress=False, prepare=_inputs, fingerprint={"world": "test"}
    )
    paths = run_paths(tmp_path, "singapore", "wag-grid", 0)
    assert summary == paths["summary"]
    steps = pd.read_parquet(paths["table"])
    assert len(steps) == 12 and not steps["resampled"].any()
    # the table's metrics are the grid's own: replay the same filter on the same inputs
    inputs = _inputs(conf)
    odo = odometry(inputs.truth_xy, 0.05, scenario_rng("singapore", 0, "odometry"))
    assert conf["filter"]["cell_m"] == 3.0  # the singapore experiment's cells
    gf = GridFilter(inputs.grid, inputs.measurement, MotionModel(0.05), cell_m=3.0)
    gf.init_at(inputs.truth_xy[0]) if kind == "exact" else gf.init_uniform()
    sims = np.stack([inputs.tiles.similarity(q) for q in inputs.queries])
    recs = gf.run(odo, sims, inputs.truth_xy)
    np.testing.assert_allclose(steps["error_m"], [r.metrics["error_m"] for r in recs])
    np.testing.assert_allclose(steps["ess"], [r.ess for r in recs])
    clouds = np.load(paths["clouds"])
    post = recs[-1]
    # the kept cloud is a weighted draw of cells: its mean is the posterior mean within MC error
    spread = post.metrics["spread_m"]
    draw_mean = clouds["last_xy"].astype(np.float64).mean(axis=0)
    assert np.linalg.norm(draw_mean - post.estimate_xy) < 5 * spread / math.sqrt(20_000) + 1.0
    assert "wag-grid" in results_text(tmp_path)
    # the recording shows the posterior (no particles) at every step
    entities = {c.entity_path.lstrip("/") for c in rr.chunk.RrdReader(paths["rrd"]).stream()}
    assert "world/posterior" in entities and "world/particles" not in entities


def test_rerun_posterior_image_reads_back_as_the_posterior_levels(tmp_path) -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 40, 36)  # 160 x 144 cells; 2 x 2 blocks at max 100 px
    truth, odo, sims = _scenario(grid, 6, 0.05, 80.0, seed=1)
    path = tmp_path / "g.rrd"
    logger = RerunLogger(path, background=False, posterior_max_px=100)
    keeper = CloudKeeper([5], 1000, np.random.default_rng(0))
    gf = GridFilter(grid, GaussianModel(0.1), MotionModel(0.05), callbacks=[logger, keeper])
    gf.init_gaussian(truth[0], 200.0)
    recs = gf.run(odo, sims, truth, meta={"experiment": "e", "system": "s", "seed": 0})
    assert posterior_block((160, 144), 100) == 2
    got = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.entity_path.lstrip("/") != "world/posterior" or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        col = [c for c in rb.schema.names if c.endswith("buffer")][0]
        for step, buf in zip(rb.column("step").to_pylist(), rb.column(col).to_pylist()):
            got[step] = np.asarray(buf, dtype=np.uint8)
    assert sorted(got) == list(range(6))
    last = keeper.clouds[5]["posterior"]
    assert last.shape == (160, 144)
    image = posterior_image(last, 2)
    assert image.shape == (80, 72) and image.sum() == pytest.approx(1.0, rel=1e-6)
    want = posterior_levels(image).reshape(-1)
    assert np.mean(got[5] == want) > 0.999  # float32 kept copy vs the float64 logged one
    assert np.abs(got[5].astype(int) - want).max() <= 1
    assert recs[-1].ess >= 1.0


@pytest.mark.parametrize(("shape", "block"), [((1024, 1024), 2), ((160, 144), 3), ((9, 7), 4)])
def test_posterior_image_sums_blocks_of_cells(shape, block) -> None:
    p = np.random.default_rng(0).random(shape)
    rows, cols = -(-shape[0] // block), -(-shape[1] // block)
    padded = np.zeros((rows * block, cols * block))
    padded[: shape[0], : shape[1]] = p
    want = padded.reshape(rows, block, cols, block).sum(axis=(1, 3))
    np.testing.assert_allclose(posterior_image(p, block), want, rtol=1e-12)
    assert posterior_block(shape, 512) == -(-max(shape) // 512)


def test_the_particle_filter_runs_from_the_uniform_prior_too(tmp_path) -> None:
    conf = make_config("singapore", "wag", {"init": {"kind": "uniform"}, "n_particles": 4000})
    run_experiment(conf, 0, tmp_path, rerun=False, progress=False, prepare=_inputs,
                   fingerprint={"world": "test"})  # fmt: skip
    first = np.load(run_paths(tmp_path, "singapore", "wag", 0)["clouds"])["first_xy"]
    x0, y0, x1, y1 = SINGAPORE.grid.bounds  # uniform over the map: mean and variance per axis
    assert np.all(first.min(axis=0) >= [x0, y0]) and np.all(first.max(axis=0) <= [x1, y1])
    se = (x1 - x0) / math.sqrt(12 * len(first))
    np.testing.assert_allclose(first.mean(axis=0), [(x0 + x1) / 2, (y0 + y1) / 2], atol=4 * se)
    np.testing.assert_allclose(first.var(axis=0), (x1 - x0) ** 2 / 12, rtol=0.05)
