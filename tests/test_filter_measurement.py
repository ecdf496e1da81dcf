"""Measurement models against a direct evaluation of the paper's Eq. 3 and Eq. 4, and fitting."""

import math

import numpy as np
import pytest
from scipy import stats

from wag.filter import (
    ExponentialModel,
    GaussianModel,
    euclidean_from_cosine,
    fit_exponential_beta,
    fit_gaussian_sigma,
    goodness_of_fit,
    pair_z_values,
)
from wag.filter.measurement import gaussian_z


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _case(seed: int = 0, n_tiles: int = 50, n: int = 300, dim: int = 16):
    rng = np.random.default_rng(seed)
    tiles = _unit(rng.standard_normal((n_tiles, dim)))
    query = _unit(rng.standard_normal(dim))
    s = (tiles @ query).astype(np.float32)
    idx = rng.integers(-1, n_tiles, size=n)
    return tiles, query, s, idx


@pytest.mark.parametrize("sigma", [0.1, 0.037])
def test_gaussian_against_eq4(sigma: float) -> None:
    _, _, s, idx = _case()
    ll = GaussianModel(sigma).log_likelihood(s, idx)
    smax = max(float(v) for v in s)
    for k, i in enumerate(idx):
        if i < 0:
            assert ll[k] == -math.inf
        else:
            p = (
                1.0
                / (sigma * math.sqrt(2 * math.pi))
                * math.exp(-0.5 * ((smax - float(s[i])) / sigma) ** 2)
            )
            assert ll[k] == pytest.approx(math.log(p), rel=1e-9, abs=1e-9)
    assert ll.dtype == np.float64 and ll.shape == idx.shape


@pytest.mark.parametrize("beta", [1.0, 7.5])
def test_exponential_against_eq3_with_true_euclidean_distance(beta: float) -> None:
    tiles, query, s, idx = _case(1)
    ll = ExponentialModel(beta).log_likelihood(s, idx)
    for k, i in enumerate(idx):
        if i < 0:
            assert ll[k] == -math.inf
        else:
            d = math.sqrt(sum((float(a) - float(b)) ** 2 for a, b in zip(query, tiles[i])))
            # s is float32: d from it is accurate to ~1e-7 / d
            assert ll[k] == pytest.approx(math.log(beta * math.exp(-beta * d)), abs=1e-5 * beta)


def test_euclidean_from_cosine_clamps_rounding() -> None:
    d = euclidean_from_cosine(np.array([1.0000001, 1.0, 0.0, -1.0]))
    np.testing.assert_allclose(d, [0.0, 0.0, math.sqrt(2), 2.0])


def test_off_map_particles_get_zero_weight_and_bad_input_is_named() -> None:
    s = np.linspace(0, 1, 5, dtype=np.float32)
    for m in (GaussianModel(), ExponentialModel(2.0)):
        ll = m.log_likelihood(s, np.array([-1, -1, 4]))
        assert np.all(np.exp(ll[:2]) == 0) and np.isfinite(ll[2])
        with pytest.raises(ValueError, match="tile_index"):
            m.log_likelihood(s, np.array([5]))
    with pytest.raises(ValueError, match="sigma"):
        GaussianModel(0.0)
    with pytest.raises(ValueError, match="beta"):
        ExponentialModel(-1.0)


def test_fits_recover_known_parameters_and_goodness_of_fit_matches_scipy() -> None:
    rng = np.random.default_rng(5)
    z = np.abs(rng.normal(0, 0.08, 20_000))
    assert fit_gaussian_sigma(z) == pytest.approx(math.sqrt(np.mean(z**2)))
    g = GaussianModel.fit(z)
    assert g.sigma == pytest.approx(0.08, rel=0.02)
    rep = goodness_of_fit(g, z)
    assert rep.n == z.size
    assert rep.loglik_per_sample == pytest.approx(
        np.mean(stats.halfnorm.logpdf(z, scale=g.sigma)), rel=1e-9
    )
    assert rep.ks_statistic == pytest.approx(
        stats.kstest(z, stats.halfnorm(scale=g.sigma).cdf).statistic, abs=1e-12
    )
    d = rng.exponential(0.25, 20_000)
    assert fit_exponential_beta(d) == pytest.approx(1 / np.mean(d))
    e = ExponentialModel.fit(d)
    assert e.beta == pytest.approx(4.0, rel=0.03)
    rep_e = goodness_of_fit(e, d)
    assert rep_e.ks_statistic == pytest.approx(
        stats.kstest(d, stats.expon(scale=1 / e.beta).cdf).statistic, abs=1e-12
    )
    # the wrong family fits worse (the paper's Fig. base_meas_model argument)
    assert goodness_of_fit(ExponentialModel.fit(z), z).ks_statistic > 3 * rep.ks_statistic


def test_pair_z_values() -> None:
    s = np.array([[0.1, 0.9, 0.5], [0.3, 0.2, 0.1]])
    np.testing.assert_allclose(pair_z_values(s, np.array([2, 0])), [0.4, 0.0])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_non_finite_similarities_are_refused_by_every_entry_point(bad, dtype) -> None:
    s = np.linspace(-0.5, 0.9, 65_536).astype(dtype)
    s[40_000] = bad
    idx = np.array([0, 40_000, -1])
    for f in (
        lambda: GaussianModel().tile_log_likelihood(s),
        lambda: GaussianModel().tile_log_likelihood(s, out=np.empty(s.size)),
        lambda: ExponentialModel(4.0).tile_log_likelihood(s),
        lambda: GaussianModel().log_likelihood(s, idx),
        lambda: ExponentialModel(4.0).log_likelihood(s, idx),
        lambda: gaussian_z(s),
    ):
        with pytest.raises(ValueError, match=r"similarities hold 1 NaN or infinite .*index 40000"):
            f()


def test_pair_z_values_refuses_bad_columns_and_non_finite_values() -> None:
    s = np.array([[0.1, 0.9, 0.5], [0.3, 0.2, 0.1]])
    # -1 used to read the last column silently
    with pytest.raises(ValueError, match=r"pair_index must index the 3 columns .*\[-1, 0\]"):
        pair_z_values(s, np.array([-1, 0]))
    with pytest.raises(ValueError, match=r"pair_index must index the 3 columns .*\[0, 3\]"):
        pair_z_values(s, np.array([0, 3]))
    with pytest.raises(ValueError, match="pair_index must hold integer column indices"):
        pair_z_values(s, np.array([2.0, 0.0]))
    for bad in (np.nan, np.inf, -np.inf):
        t = s.copy()
        t[1, 0] = bad
        with pytest.raises(ValueError, match=r"similarity_matrix values hold 1 NaN .*\(1, 0\)"):
            pair_z_values(t, np.array([2, 0]))
    np.testing.assert_allclose(pair_z_values(s, [2, 0]), [0.4, 0.0])  # a list of ints is fine


def test_no_measurement_is_dead_reckoning():
    """System ``odometry``: every tile equally likely, so the weights stay uniform and the
    estimate is the mean of the predicted cloud (the prior moved by the odometry)."""
    from wag.filter import MotionModel, NoMeasurement, ParticleFilter
    from wag.geo import TileGrid
    from wag.system.fits import make_measurement
    from wag.system.presets import make_config

    s = np.random.default_rng(0).uniform(-1, 1, 400).astype(np.float32)
    np.testing.assert_array_equal(NoMeasurement().tile_log_likelihood(s), np.zeros(400))
    grid = TileGrid((0.0, 0.0), 60.0, 20, 20)
    pf = ParticleFilter(
        grid, NoMeasurement(), MotionModel(0.05), n_particles=3000, rng=np.random.default_rng(1)
    )
    pf.init_gaussian(np.array([600.0, 600.0]), 60.0)
    for u in ([30.0, 0.0], [0.0, -40.0], [25.0, 25.0]):
        rec = pf.step(np.array(u), s)
        inside = grid.index_of_xy(rec.particles_xy) >= 0
        lw = rec.log_weights[inside]
        np.testing.assert_allclose(lw, lw[0])  # uniform over the map
        mean = rec.particles_xy[inside].astype(np.float64).mean(axis=0)
        np.testing.assert_allclose(rec.estimate_xy, mean, atol=1e-2)  # float32 particles
    conf = make_config("singapore", "odometry")
    model, info = make_measurement(conf["system"], progress=False)
    assert isinstance(model, NoMeasurement) and info == {"kind": "none"}
