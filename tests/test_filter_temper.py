"""Tempered measurements (BayesFilter.temper_m): a step that moved a share of ``temper_m``
weighs its particles by that power of the likelihood, checked against the weights computed
particle by particle; full-length steps are the paper's filter bit for bit; a standstill
changes no weight."""

import math

import numpy as np
import pytest

from wag.filter import ExponentialModel, GaussianModel, MotionModel, ParticleFilter
from wag.filter.grid import GridFilter
from wag.geo import TileGrid

GRID = TileGrid((0.0, 0.0), 60.0, 20, 20)


def _sim(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (0.5 + 0.3 * rng.standard_normal(GRID.n_tiles)).astype(np.float32)


@pytest.mark.parametrize("model", [GaussianModel(0.1), ExponentialModel(5.0)])
def test_a_short_step_weighs_by_the_power_of_the_likelihood(model):
    pf = ParticleFilter(
        GRID, model, MotionModel(0.0), n_particles=300, rng=np.random.default_rng(1)
    )
    pf.temper_m = 60.0
    pf.init_gaussian(np.array([600.0, 600.0]), 200.0)
    pf.step(None, _sim(0))
    before = pf.particles_xy.copy()
    rec = pf.step(np.array([15.0, 0.0]), _sim(1))  # a quarter of temper_m
    s = _sim(1)
    idx = GRID.index_of_xy(before.astype(np.float64) + np.array([15.0, 0.0]))
    ll = model.tile_log_likelihood(s)
    w = np.array([math.exp(0.25 * ll[k]) if k >= 0 else 0.0 for k in idx])
    np.testing.assert_allclose(np.exp(rec.log_weights), w / w.sum(), rtol=1e-9, atol=1e-15)


def test_full_steps_are_the_papers_filter_and_a_standstill_weighs_nothing():
    def run(temper):
        pf = ParticleFilter(
            GRID, GaussianModel(0.1), MotionModel(0.02), n_particles=500,
            rng=np.random.default_rng(3), ess_threshold=1e-9,
        )  # fmt: skip
        pf.temper_m = temper
        pf.init_gaussian(np.array([600.0, 600.0]), 200.0)
        out = [pf.step(None, _sim(0))]
        for k in range(1, 4):
            out.append(pf.step(np.array([80.0, 0.0]), _sim(k)))  # longer than temper_m
        return pf, out

    plain, a = run(None)
    tempered, b = run(60.0)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.log_weights, y.log_weights)
        np.testing.assert_array_equal(x.particles_xy, y.particles_xy)
    w0 = tempered.log_weights.copy()
    rec = tempered.step(np.array([0.0, 0.0]), _sim(9))  # no motion: no new view
    np.testing.assert_allclose(rec.log_weights, w0, atol=1e-12)


def test_the_grid_filter_tempers_too():
    grid = TileGrid((0.0, 0.0), 60.0, 6, 6)
    s = np.linspace(0.2, 0.9, grid.n_tiles).astype(np.float32)
    a = GridFilter(grid, GaussianModel(0.1), MotionModel(0.0), cell_m=60.0)
    b = GridFilter(grid, GaussianModel(0.1), MotionModel(0.0), cell_m=60.0)
    a.temper_m = 60.0
    for f in (a, b):
        f.init_uniform()
        f.step(None, s)
    b.measurement = GaussianModel(0.1 / math.sqrt(0.5))
    ra = a.step(np.array([30.0, 0.0]), s)  # half of temper_m: sigma / sqrt(0.5)
    rb = b.step(np.array([30.0, 0.0]), s)
    np.testing.assert_allclose(np.exp(ra.log_weights), np.exp(rb.log_weights), atol=1e-12)
