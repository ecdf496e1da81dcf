"""Metrics against hand-computed values on a tiny run."""

import math

import numpy as np
import pytest

from wag.filter import GaussianModel, MotionModel, ParticleFilter
from wag.filter.metrics import (
    convergence_step,
    error_m,
    mass_within_m,
    rms_to_truth_m,
    spread_m,
    summarize,
    table,
)
from wag.geo import TileGrid

P = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0], [100.0, 0.0]], dtype=np.float32)
W = np.array([0.5, 0.25, 0.25, 0.0])
with np.errstate(divide="ignore"):
    LW = np.log(W)  # -inf for the last particle
TRUTH = np.array([3.0, 4.0])


def test_hand_computed_values() -> None:
    # estimate = 0.5*(0,0) + 0.25*(3,4) + 0.25*(6,8) = (2.25, 3)
    assert error_m(np.array([2.25, 3.0]), TRUTH) == pytest.approx(math.hypot(0.75, 1.0))
    # squared distances to truth: 25, 0, 25, (97^2 + 16) with zero weight -> 0.5*25 + 0.25*25
    assert rms_to_truth_m(P, LW, TRUTH) == pytest.approx(math.sqrt(18.75))
    # about the estimate (2.25, 3): 14.0625, 1.5625, 39.0625
    #   -> 0.5*14.0625 + 0.25*(1.5625 + 39.0625)
    assert spread_m(P, LW) == pytest.approx(math.sqrt(17.1875))
    assert spread_m(P, LW, np.array([3.0, 4.0])) == pytest.approx(math.sqrt(18.75))
    assert mass_within_m(P, LW, TRUTH, 5.0) == pytest.approx(1.0)  # inclusive radius
    assert mass_within_m(P, LW, TRUTH, 4.99) == pytest.approx(0.25)
    np.testing.assert_allclose(
        error_m(np.zeros((2, 2)), np.array([[3.0, 4.0], [0.0, 1.0]])), [5.0, 1.0]
    )


def test_convergence_step() -> None:
    assert convergence_step([100, 50, 70, 60, 20, 10], 60.0) == 3
    assert convergence_step([10, 20], 60.0) == 0
    assert convergence_step([10, 20, 61], 60.0) is None
    assert convergence_step([], 60.0) is None
    assert convergence_step([10, np.nan, 10], 60.0) == 2  # NaN never counts as converged


def test_tiny_run_metrics_and_summary() -> None:
    # 3 x 1 tiles of 10 m; similarity favours the middle tile; 4 particles placed by hand
    grid = TileGrid((0.0, 0.0), 10.0, 1, 3)
    pf = ParticleFilter(
        grid,
        GaussianModel(sigma=0.1),
        MotionModel(0.0),
        n_particles=4,
        rng=np.random.default_rng(0),
    )
    pf.init_particles(np.array([[4.0, 5.0], [15.0, 5.0], [16.0, 5.0], [26.0, 5.0]]))
    s = np.array([0.8, 0.9, 0.8], dtype=np.float32)
    recs = pf.run(np.zeros((0, 2)), s[None, :], truth=np.array([[15.0, 5.0]]), keep="full")
    r = recs[0]
    # log-lik: tiles 0 and 2 at z = 0.1 -> relative weight exp(-0.5) vs 1 for tile 1
    a = math.exp(-0.5 * (float(np.float32(0.9)) - float(np.float32(0.8))) ** 2 / 0.01)
    w = np.array([a, 1.0, 1.0, a]) / (2 + 2 * a)
    np.testing.assert_allclose(np.exp(r.log_weights), w, rtol=1e-6)
    est = w @ np.array([[4.0, 5.0], [15.0, 5.0], [16.0, 5.0], [26.0, 5.0]])
    np.testing.assert_allclose(r.estimate_xy, est, rtol=1e-6)
    assert r.ess == pytest.approx(1 / np.sum(w**2))
    d2 = np.array([121.0, 0.0, 1.0, 121.0])  # 10 m is one tile: the ends are outside
    assert r.metrics["rms_to_truth_m"] == pytest.approx(math.sqrt(w @ d2), rel=1e-6)
    assert r.metrics["mass_within_m"] == pytest.approx(w[1] + w[2], rel=1e-6)
    assert r.metrics["error_m"] == pytest.approx(abs(est[0] - 15.0), rel=1e-5)
    assert r.metrics["max_similarity"] == pytest.approx(0.9)
    summary = summarize(recs, tile_m=10.0)
    assert summary["avg_error_m"] == pytest.approx(r.metrics["error_m"])
    assert summary["convergence_step"] == 0 and summary["n_steps"] == 1
    assert summarize(table(recs), tile_m=10.0) == summary  # a per-step table works too
