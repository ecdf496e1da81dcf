"""The filter over pose (x, y, heading): its motion model against closed forms and known noise
moments, its heading statistics against closed forms, the 3-D grid oracle against closed forms,
and the particle filter against the grid within its Monte Carlo error (as
tests/test_filter_grid.py does in 2-D); the heading posterior's collapse on a bin measurement;
bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wag.filter import (
    GaussianModel,
    MotionModel,
    PoseGridFilter,
    PoseMotionModel,
    PoseParticleFilter,
    circular_mean_deg,
    heading_bin,
    heading_difference_deg,
    wrap_deg,
)
from wag.geo import TileGrid

K = 8
GRID = TileGrid((0.0, 0.0), 30.0, 8, 8)  # 8 x 8 tiles of 30 m


def closed_form_move(xy, heading_deg, odo):
    """The convention in float64: forward (sin t, cos t), left (-cos t, sin t), then turn."""
    t = np.deg2rad(np.asarray(heading_deg, np.float64))
    f, left, dyaw = odo
    x = xy[:, 0] + f * np.sin(t) - left * np.cos(t)
    y = xy[:, 1] + f * np.cos(t) + left * np.sin(t)
    return np.column_stack([x, y]), np.mod(heading_deg + dyaw, 360.0)


def flat_similarity(grid: TileGrid = GRID, k: int = K) -> np.ndarray:
    return np.full((grid.n_tiles, k), 0.5, dtype=np.float32)


def pf(n=1000, motion=None, seed=0, **kw) -> PoseParticleFilter:
    motion = motion or PoseMotionModel(0.02, 1.0)
    return PoseParticleFilter(
        GRID, GaussianModel(0.1), motion, n, K, rng=np.random.default_rng(seed), **kw
    )


# -- (a) the motion model ------------------------------------------------------------------------


def test_noiseless_predict_is_the_closed_form() -> None:
    rng = np.random.default_rng(1)
    n = 1001  # odd: the noise buffer rounds up
    xy = rng.uniform(0, 200, (n, 2)).astype(np.float32)
    h = rng.uniform(0, 360, n).astype(np.float32)
    odo = np.array([12.5, -3.0, 27.0])
    want_xy, want_h = closed_form_move(xy.astype(np.float64), h.astype(np.float64), odo)
    p, q = xy.copy(), h.copy()
    PoseMotionModel(0.0, 0.0).predict(p, q, odo, rng)
    np.testing.assert_allclose(p, want_xy, atol=2e-4)
    np.testing.assert_allclose(heading_difference_deg(q, want_h), 0.0, atol=1e-4)
    assert q.dtype == np.float32 and q.min() >= 0 and q.max() < 360
    # by hand: facing east, 10 m forward and 2 m left is 10 m east, 2 m north
    p = np.array([[0.0, 0.0]], np.float32)
    q = np.array([90.0], np.float32)
    PoseMotionModel(0.0, 0.0).predict(p, q, np.array([10.0, 2.0, -100.0]), rng)
    np.testing.assert_allclose(p[0], [10.0, 2.0], atol=1e-5)
    assert q[0] == pytest.approx(350.0)


def test_heading_bins_are_the_nearest_centres() -> None:
    # bin k centred at 360 k / K: 0 north; 22.4 still bin 0, 22.6 bin 1; 359 wraps to bin 0
    h = np.array([0.0, 22.4, 22.6, 45.0, 180.0, 337.4, 337.6, 359.0])
    np.testing.assert_array_equal(heading_bin(h, 8), [0, 0, 1, 1, 4, 7, 0, 0])
    f = pf(8)
    f.init_particles(np.full((8, 2), 45.0), h)
    tiles = f.tile_index().copy()
    np.testing.assert_array_equal(f.cell_index(), tiles * K + heading_bin(h, K))


def test_headings_wrap_into_0_360() -> None:
    a = np.array([-1e-6, -0.5, 359.99997, 360.0, 720.25, -725.0, 0.0, 1e5], np.float32)
    w = wrap_deg(a.copy())
    assert np.all((w >= 0) & (w < 360)) and w.dtype == np.float32
    np.testing.assert_allclose(heading_difference_deg(w, a.astype(np.float64)), 0.0, atol=1e-2)
    p = np.zeros((4, 2), np.float32)
    q = np.array([359.5, 0.2, 180.0, 359.99], np.float32)
    PoseMotionModel(0.0, 0.0).predict(p, q, np.array([0.0, 0.0, 1.0]), np.random.default_rng(0))
    np.testing.assert_allclose(q, [0.5, 1.2, 181.0, 0.99], atol=1e-4)
    PoseMotionModel(0.0, 0.0).predict(p, q, np.array([0.0, 0.0, -2.0]), np.random.default_rng(0))
    np.testing.assert_allclose(q, [358.5, 359.2, 179.0, 358.99], atol=1e-4)


def test_noise_moments_are_the_models() -> None:
    # N particles at one pose: the move is the closed form plus N(0, s^2 I) in east/north (the
    # body-frame noise rotated: the same isotropic Gaussian) and N(0, yaw^2) on the heading,
    # independent; s = noise_frac |(f, l)| + min_noise_m
    n, odo = 200_000, np.array([30.0, -10.0, 20.0])
    motion = PoseMotionModel(noise_frac=0.1, yaw_noise_deg=3.0, min_noise_m=0.5)
    s = 0.1 * math.hypot(30.0, -10.0) + 0.5
    assert motion.sigma_m(odo) == pytest.approx(s)
    p = np.tile(np.array([[100.0, 50.0]], np.float32), (n, 1))
    q = np.full(n, 350.0, np.float32)  # the turn wraps
    motion.predict(p, q, odo, np.random.default_rng(2))
    mean_xy, mean_h = closed_form_move(np.array([[100.0, 50.0]]), np.array([350.0]), odo)
    e = np.column_stack([p - mean_xy, heading_difference_deg(q, mean_h)])
    sd = np.array([s, s, 3.0])
    np.testing.assert_array_less(np.abs(e.mean(axis=0)), 4 * sd / math.sqrt(n))
    np.testing.assert_allclose(e.var(axis=0), sd**2, rtol=4 * math.sqrt(2 / n))
    corr = np.corrcoef(e.T)[np.triu_indices(3, 1)]
    np.testing.assert_array_less(np.abs(corr), 4 / math.sqrt(n))
    # in the body frame of the start too: forward and left errors alike, uncorrelated
    t = math.radians(350.0)
    fwd = e[:, 0] * math.sin(t) + e[:, 1] * math.cos(t)
    lft = -e[:, 0] * math.cos(t) + e[:, 1] * math.sin(t)
    np.testing.assert_allclose([fwd.var(), lft.var()], s**2, rtol=4 * math.sqrt(2 / n))


# -- (d) heading statistics ----------------------------------------------------------------------


def test_circular_mean_wraps_around_north() -> None:
    mean, spread, r = circular_mean_deg(np.array([350.0, 10.0]))
    assert heading_difference_deg(mean, 0.0) == pytest.approx(0.0, abs=1e-9) and mean < 360
    assert r == pytest.approx(math.cos(math.radians(10.0)))
    assert spread == pytest.approx(math.degrees(math.sqrt(-2 * math.log(r))))
    mean, _, _ = circular_mean_deg(np.array([350.0, 20.0]), np.array([0.75, 0.25]))
    c = 0.75 * math.cos(math.radians(-10)) + 0.25 * math.cos(math.radians(20))
    s = 0.75 * math.sin(math.radians(-10)) + 0.25 * math.sin(math.radians(20))
    assert mean == pytest.approx(math.degrees(math.atan2(s, c)) % 360)  # 357.5...
    assert circular_mean_deg(np.array([0.0, 180.0]))[1] == math.inf
    # the filter's estimate and metrics: half the particles at 355, half at 5, truth at 359
    f = pf(1000)
    xy = np.tile([[120.0, 120.0]], (1000, 1))
    f.init_particles(xy, np.repeat([355.0, 5.0], 500))
    rec = f.step(None, flat_similarity(), np.array([120.0, 120.0, 359.0]))
    assert abs(heading_difference_deg(rec.estimate_heading_deg, 0.0)) < 1e-3
    want = math.degrees(math.sqrt(-2 * math.log(math.cos(math.radians(5.0)))))
    assert rec.heading_spread_deg == pytest.approx(want, rel=1e-4)
    assert rec.metrics["heading_error_deg"] == pytest.approx(1.0, abs=1e-3)
    assert rec.metrics["heading_spread_deg"] == rec.heading_spread_deg
    assert rec.metrics["error_m"] == pytest.approx(0.0, abs=1e-4)
    assert rec.metrics["mass_within_m"] == pytest.approx(1.0)


# -- (c) the heading posterior collapses on a bin measurement ------------------------------------


def test_uniform_heading_collapses_to_the_measured_bin() -> None:
    # s depends only on the bin: 0.9 at the true bin, 0.5 elsewhere, every tile. With sigma 0.1
    # each other bin is exp(-8) less likely: after one step the posterior is piecewise uniform,
    # P(true bin) = 1 / (1 + 7 exp(-8)), its circular mean the bin centre and its resultant
    # R = 2 sin(w / 2) (P_b / w - P_o / (2 pi - w)), w = 2 pi / K the bin width (radians)
    n, true_bin = 400_000, 3
    s = flat_similarity()
    s[:, true_bin] = 0.9
    f = pf(n, PoseMotionModel(0.02, 0.0), seed=3)
    f.init_uniform()
    rec = f.step(None, s)
    w = np.exp(rec.log_weights)
    bins = heading_bin(rec.headings_deg, K)
    p_b = 1 / (1 + 7 * math.exp(-8))
    assert float(w[bins == true_bin].sum()) == pytest.approx(p_b, abs=4 * math.sqrt(7 * 1e-3 / n))
    centre = 360.0 * true_bin / K
    assert abs(heading_difference_deg(rec.estimate_heading_deg, centre)) < 0.2
    wr = 2 * math.pi / K
    r = 2 * math.sin(wr / 2) * (p_b / wr - (1 - p_b) / (2 * math.pi - wr))
    want = math.degrees(math.sqrt(-2 * math.log(r)))
    assert rec.heading_spread_deg == pytest.approx(want, rel=0.01)  # 13.1 degrees
    # two more steps straight on: every particle left is in the true bin
    for _ in range(2):
        rec = f.step(np.array([10.0, 0.0, 0.0]), s)
    assert np.all(heading_bin(rec.headings_deg, K) == true_bin)


def test_table_and_particle_likelihoods_agree_bit_for_bit() -> None:
    s = np.random.default_rng(4).uniform(0.2, 0.9, (GRID.n_tiles, K)).astype(np.float32)
    logw = []
    for mode in ("table", "particles"):
        f = pf(5000, seed=7, likelihood=mode)
        assert f.likelihood == mode
        f.init_gaussian(np.array([120.0, 110.0]), 80.0)
        f.step(None, s)
        rec = f.step(np.array([10.0, 1.0, 5.0]), s)
        logw.append(rec.log_weights)
    np.testing.assert_array_equal(logw[0], logw[1])
    # each particle's weight is the Gaussian of z at its own (tile, bin): a brute-force loop
    f = pf(300, seed=8, likelihood="table")
    f.init_gaussian(np.array([120.0, 110.0]), 150.0)
    xy, h = f.particles_xy.copy(), f.headings_deg.copy()
    rec = f.step(None, s)
    ll = np.full(300, -np.inf)
    for i in range(300):
        tile = GRID.index_of_xy(xy[i : i + 1].astype(np.float64))[0]
        if tile >= 0:
            z = float(s.max()) - float(s[tile, heading_bin(h[i], K)])
            ll[i] = -0.5 * (z / 0.1) ** 2
    want = np.exp(ll - ll.max())
    np.testing.assert_allclose(np.exp(rec.log_weights), want / want.sum(), rtol=1e-5, atol=1e-12)


# -- the 3-D grid against closed forms ---------------------------------------------------------


def test_grid_predict_is_exact_for_a_known_heading_and_for_the_heading_alone() -> None:
    # one heading cell (its centre, zero yaw noise, turns of whole cells): the position is
    # N(m0 + sum_t R(theta_t) (f_t, l_t), (s0^2 + sum_t s_t^2) I)
    motion = PoseMotionModel(noise_frac=0.2, yaw_noise_deg=0.0, min_noise_m=1.0)
    gf = PoseGridFilter(GRID, GaussianModel(0.1), motion, n_bins=K, n_theta=48, cell_m=3.0)
    m0, s0, h0 = np.array([110.0, 100.0]), 15.0, float(gf.theta_deg[5])
    gf.init_gaussian(m0, s0, heading_deg=h0)
    odo = np.array([[12.0, 2.0, 15.0], [9.0, -1.0, -30.0], [14.0, 0.0, 45.0]])
    mean, var, h = m0.copy(), s0**2, h0
    sims = np.tile(flat_similarity(), (4, 1, 1))
    for rec_t, u in zip(gf.iterate(odo, sims), [None, *odo]):
        if u is not None:
            mean = closed_form_move(mean[None], np.array([h]), u)[0][0]
            h, var = (h + u[2]) % 360, var + motion.sigma_m(u) ** 2
        np.testing.assert_allclose(rec_t.estimate_xy, mean, atol=1e-6)
        assert rec_t.estimate_heading_deg == pytest.approx(h, abs=1e-9)
        assert rec_t.metrics["spread_m"] == pytest.approx(math.sqrt(2 * var), rel=2e-3)
    # a compass prior N(h0, 10^2) turned by fractions of a cell with 3 degrees of noise: the
    # wrapped normal N(h0 + sum dyaw, 10^2 + T 3^2), whose circular spread is its sigma
    motion = PoseMotionModel(noise_frac=0.0, yaw_noise_deg=3.0)
    gf = PoseGridFilter(GRID, GaussianModel(0.1), motion, n_bins=K, n_theta=256, cell_m=30.0)
    gf.init_gaussian(np.array([120.0, 120.0]), 0.0, heading_deg=350.0, heading_sigma_deg=10.0)
    gf.step(None, flat_similarity())
    for _ in range(5):
        rec = gf.step(np.array([0.0, 0.0, 7.3]), flat_similarity())
    assert rec.estimate_heading_deg == pytest.approx((350 + 5 * 7.3) % 360, abs=1e-6)
    assert rec.heading_spread_deg == pytest.approx(math.sqrt(100 + 5 * 9), rel=1e-4)


# -- (b) the particle filter against the grid oracle -------------------------------------------


def _scenario(seed: int = 5, n_steps: int = 10):
    """A route with turns (15 m steps), noisy body-frame odometry, and a synthetic pose-aware
    similarity: a bump in position times a bump in heading about the truth, plus noise."""
    rng = np.random.default_rng(seed)
    turns = np.array([0, 20, 30, -10, -40, 0, 25, 15, -20, 10, -15, 30])[:n_steps]
    xy, th = [np.array([100.0, 110.0])], [30.0]
    for t in range(1, n_steps):
        xy.append(
            xy[-1]
            + 15.0 * np.array([math.sin(math.radians(th[-1])), math.cos(math.radians(th[-1]))])
        )
        th.append((th[-1] + turns[t]) % 360)
    truth = np.column_stack([np.array(xy), th])
    odo = np.column_stack(
        [15 + rng.normal(0, 1, n_steps - 1), rng.normal(0, 0.5, n_steps - 1),
         turns[1:] + rng.normal(0, 2, n_steps - 1)]
    )  # fmt: skip
    centres, bins = GRID.all_centers_xy(), np.arange(K) * 360.0 / K
    sims = np.empty((n_steps, GRID.n_tiles, K), np.float32)
    for t, (x, y, h) in enumerate(truth):
        bump = np.exp(-np.sum((centres - [x, y]) ** 2, axis=1) / (2 * 40.0**2))
        hb = np.exp(-0.5 * (heading_difference_deg(bins, h) / 40.0) ** 2)
        noise = 0.05 * rng.standard_normal((GRID.n_tiles, K))
        sims[t] = 0.3 + 0.4 * bump[:, None] * hb[None, :] + noise
    return truth, odo, sims


MOTION = PoseMotionModel(noise_frac=0.2, yaw_noise_deg=4.0)  # 3 m and 4 degrees a step
METRICS = ("spread_m", "rms_to_truth_m", "mass_within_m", "heading_spread_deg")


def _grid(truth, odo, sims, motion=MOTION, interp="nearest", n_theta=96, cell_m=3.0):
    gf = PoseGridFilter(GRID, GaussianModel(0.1), motion, K, n_theta, cell_m, interp)
    gf.init_gaussian(truth[0, :2] + [10.0, -5.0], 30.0)  # heading unknown: uniform
    return gf.run(odo, sims, truth)


def _particle_runs(truth, odo, sims, interp="nearest", seeds=16, n=10_000):
    runs = []
    for seed in range(seeds):
        f = pf(n, MOTION, seed=100 + seed, heading_interp=interp)
        f.init_gaussian(truth[0, :2] + [10.0, -5.0], 30.0)
        runs.append(f.run(odo, sims, truth))
    return runs


def _agree(runs, g, t, slack=None) -> None:
    """Mean position, circular mean heading and the metrics of the seeds against the grid's:
    within 4 standard errors of their mean over the seeds (plus the grid's own ``slack``)."""
    slack = slack or {}
    n = len(runs)
    est = np.array([r[t].estimate_xy for r in runs])
    se = est.std(axis=0, ddof=1) / math.sqrt(n)
    d = np.abs(est.mean(axis=0) - g[t].estimate_xy)
    assert np.all(d < 4 * se + slack.get("xy", 1e-9)), (t, d, se)
    dh = heading_difference_deg(
        np.array([r[t].estimate_heading_deg for r in runs]), g[t].estimate_heading_deg
    )
    assert abs(dh.mean()) < 4 * dh.std(ddof=1) / math.sqrt(n) + slack.get("h", 1e-9), (t, dh)
    assert np.max(np.abs(dh)) < 3.0 and np.max(np.linalg.norm(est - g[t].estimate_xy, axis=1)) < 3.0
    for key in METRICS:
        v = np.array([r[t].metrics[key] for r in runs])
        se_k = v.std(ddof=1) / math.sqrt(n)
        assert abs(v.mean() - g[t].metrics[key]) <= 4 * se_k + slack.get(key, 1e-9), (t, key)


def test_particle_filter_agrees_with_the_pose_grid_within_its_monte_carlo_error() -> None:
    # the grid at 3 m and 3.75 degree cells is converged: against 1.5 m and 1.875 degrees its
    # means move by 0.02 m and 0.01 degrees (measured), far under the 16 seeds' standard errors
    # of their mean (about 0.07 m and 0.05 degrees at 10,000 particles)
    truth, odo, sims = _scenario()
    g = _grid(truth, odo, sims)
    runs = _particle_runs(truth, odo, sims)
    for t in range(len(truth)):
        _agree(runs, g, t)
    assert g[-1].metrics["heading_error_deg"] < 10 and g[-1].metrics["error_m"] < 10


def test_linear_heading_interpolation_agrees_with_the_grid_too() -> None:
    # the grid evaluates the interpolated similarity at its heading cells' centres: its own error
    # is measured as |grid(96) - grid(192)| and allowed beside the Monte Carlo error
    truth, odo, sims = _scenario(seed=6, n_steps=6)
    g = _grid(truth, odo, sims, interp="linear")
    fine = _grid(truth, odo, sims, interp="linear", n_theta=192)
    runs = _particle_runs(truth, odo, sims, interp="linear", seeds=12)
    for t in range(len(truth)):
        slack = {k: abs(g[t].metrics[k] - fine[t].metrics[k]) + 1e-9 for k in METRICS}
        slack["xy"] = float(np.abs(g[t].estimate_xy - fine[t].estimate_xy).max()) + 1e-9
        slack["h"] = (
            abs(heading_difference_deg(g[t].estimate_heading_deg, fine[t].estimate_heading_deg))
            + 1e-9
        )
        _agree(runs, g, t, slack)


def test_particle_filter_with_wrong_yaw_noise_fails_the_oracle() -> None:
    # the oracle can fail: a grid with twice the yaw noise is told apart by the heading spread
    truth, odo, sims = _scenario()
    g = _grid(truth, odo, sims, motion=PoseMotionModel(noise_frac=0.2, yaw_noise_deg=8.0))
    runs = _particle_runs(truth, odo, sims, seeds=8)
    v = np.array([r[-1].metrics["heading_spread_deg"] for r in runs])
    assert abs(v.mean() - g[-1].metrics["heading_spread_deg"]) > 4 * v.std(ddof=1) / math.sqrt(8)


# -- records and bad inputs ---------------------------------------------------------------------


def test_records_carry_the_headings_and_summaries_the_heading_estimate() -> None:
    truth, odo, sims = _scenario(n_steps=4)
    f = pf(2000, MOTION, seed=1)
    f.init_gaussian(truth[0, :2], 30.0, heading_deg=30.0, heading_sigma_deg=5.0)
    full = f.run(odo, sims, truth, keep="full")
    assert full[0].headings_deg.shape == (2000,) and full[0].headings_deg.dtype == np.float32
    assert full[1].headings_deg is not full[2].headings_deg
    f.init_gaussian(truth[0, :2], 30.0, heading_deg=30.0, heading_sigma_deg=5.0)
    summary = f.run(odo, sims, truth)
    assert summary[-1].headings_deg is None and summary[-1].particles_xy.shape == (0, 2)
    assert summary[-1].estimate_heading_deg is not None
    assert summary[-1].truth_heading_deg == pytest.approx(truth[-1, 2])
    assert "heading_error_deg" in summary[-1].metrics
    # a position known without its heading (NaN): position metrics only
    rec = f.step(odo[0], sims[0], np.r_[truth[1, :2], np.nan])
    assert rec.truth_heading_deg is None and "heading_error_deg" not in rec.metrics
    assert math.isfinite(rec.metrics["error_m"])


def test_bad_inputs_are_named() -> None:
    with pytest.raises(TypeError, match="explicit generator"):
        PoseParticleFilter(GRID, GaussianModel(0.1), n_particles=10, n_bins=K)
    with pytest.raises(TypeError, match="PoseMotionModel"):
        PoseParticleFilter(
            GRID, GaussianModel(0.1), MotionModel(), 10, K, rng=np.random.default_rng()
        )
    with pytest.raises(ValueError, match="n_bins"):
        PoseParticleFilter(GRID, GaussianModel(0.1), None, 10, 0, rng=np.random.default_rng())
    with pytest.raises(ValueError, match="heading_interp"):
        pf(10, heading_interp="cubic")
    with pytest.raises(ValueError, match="yaw_noise_deg"):
        PoseMotionModel(yaw_noise_deg=-1.0)
    with pytest.raises(ValueError, match="multiple of the K = 8"):
        PoseGridFilter(GRID, GaussianModel(0.1), n_bins=K, n_theta=100)
    gf = PoseGridFilter(GRID, GaussianModel(0.1), n_bins=K, n_theta=16, cell_m=10.0)
    with pytest.raises(ValueError, match="no mass on the map"):
        gf.init_gaussian(np.array([-5.0, 10.0]), 0.0)
    with pytest.raises(ValueError, match="off the map"):
        gf.init_at(np.array([-5.0, 10.0]))
    gf.init_at(np.array([15.0, 15.0]), heading_deg=90.0)  # a cell edge: one cell, not two
    assert gf.posterior.max() == 1.0 and gf.posterior.sum() == 1.0
    with pytest.raises(ValueError, match="similarity must have shape"):
        gf.step(None, np.zeros(GRID.n_tiles * K, np.float32))
    with pytest.raises(ValueError, match="fine stage"):
        gf.step(None, flat_similarity(), fine=object())
    f = pf(10)
    with pytest.raises(RuntimeError, match="init"):
        f.step(None, flat_similarity())
    f.init_uniform()
    with pytest.raises(ValueError, match=r"similarity must have shape \(n_tiles, K\) = \(64, 8\)"):
        f.step(None, np.zeros(GRID.n_tiles, np.float32))
    with pytest.raises(ValueError, match="similarity must have shape"):
        f.step(None, np.zeros((GRID.n_tiles, 16), np.float32))
    with pytest.raises(ValueError, match="odometry must be a finite"):
        f.step(np.array([1.0, 2.0]), flat_similarity())
    with pytest.raises(ValueError, match="odometry must be a finite"):
        f.step(np.array([1.0, np.nan, 0.0]), flat_similarity())
    with pytest.raises(ValueError, match=r"odometry must have shape \(T - 1, 3\)"):
        f.run(np.zeros((2, 2)), np.tile(flat_similarity(), (3, 1, 1)))
    with pytest.raises(ValueError, match="truth"):
        f.step(None, flat_similarity(), np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="headings_deg"):
        f.init_particles(np.zeros((10, 2)), np.zeros(9))
    with pytest.raises(ValueError, match="heading_sigma_deg"):
        f.init_uniform(heading_deg=10.0, heading_sigma_deg=-1.0)
