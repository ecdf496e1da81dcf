"""The particle filter: Kalman agreement, convergence on a synthetic field, determinism, the
degenerate-weights path, callbacks, resample-on-ESS and the motion model."""

import math

import numpy as np
import pytest
from scipy import stats

from wag.filter import (
    ExponentialModel,
    GaussianModel,
    MeasurementModel,
    MotionModel,
    ParticleFilter,
)
from wag.filter.metrics import summarize
from wag.filter.motion import standard_normal_f32
from wag.geo import CHICAGO, TileGrid


class FieldModel(MeasurementModel):
    """Test model: the 'similarity' vector IS the per-tile log-likelihood."""

    name = "field"

    def tile_log_likelihood(self, similarities, out=None):
        out = np.empty(similarities.size) if out is None else out
        out[:] = similarities
        return out


def test_linear_gaussian_case_agrees_with_kalman() -> None:
    # fine grid (0.25 m tiles): a per-tile Gaussian log-likelihood of the tile centre is a
    # Gaussian position measurement with quantisation variance W^2/12 = 0.005 m^2 << R = 25 m^2
    grid = TileGrid((0.0, 0.0), 0.25, 480, 480)
    centers = grid.all_centers_xy()
    n, steps, r_var = 40_000, 8, 25.0
    rng = np.random.default_rng(11)
    u = np.array([4.0, 3.0])  # |u| = 5 m, 20 % noise: q = 1 m^2 per axis
    motion = MotionModel(noise_frac=0.2)
    q_var = (0.2 * 5.0) ** 2
    m0, p0 = np.array([40.0, 45.0]), 8.0**2
    truth = m0 + np.array([3.0, -4.0])
    pf = ParticleFilter(grid, FieldModel(), motion, n_particles=n, rng=np.random.default_rng(1))
    pf.init_gaussian(m0, math.sqrt(p0))
    m, p = m0.copy(), p0
    for t in range(steps):
        if t:
            truth = truth + u
            m, p = m + u, p + q_var  # Kalman predict
        z = truth + rng.normal(0, math.sqrt(r_var), 2)
        field = -0.5 * np.sum((centers - z) ** 2, axis=1) / r_var
        rec = pf.step(u if t else None, field)
        k = p / (p + r_var)  # Kalman update, independent axes
        m, p = m + k * (z - m), (1 - k) * p
        w = np.exp(rec.log_weights)
        mean = w @ rec.particles_xy.astype(np.float64)
        var = w @ (rec.particles_xy.astype(np.float64) - mean) ** 2
        # Monte Carlo error of a weighted mean is about sqrt(p / ESS); resampling noise
        # accumulates over the steps, hence the factor 6 and a variance tolerance of 6 SE
        se_mean = math.sqrt(p / rec.ess)
        assert np.all(np.abs(mean - m) < 6 * se_mean + 0.01), (t, mean, m, se_mean)
        assert np.all(np.abs(var - p) < 6 * p * math.sqrt(2 / rec.ess) + 0.01), (t, var, p)
        np.testing.assert_allclose(rec.estimate_xy, mean, atol=1e-3)


def _synthetic_route(steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    truth = [np.array([5000.0, 6000.0])]
    heading = 0.3
    for _ in range(steps - 1):
        heading += rng.normal(0, 0.3)
        truth.append(truth[-1] + 250.0 * np.array([math.cos(heading), math.sin(heading)]))
    truth = np.array(truth)
    return truth, np.diff(truth, axis=0)


def _peak_field(
    grid: TileGrid, centers: np.ndarray, xy: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Cosine-like similarities peaking at the tile of ``xy`` (width ~ 1 tile) plus noise."""
    d2 = np.sum((centers - xy) ** 2, axis=1)
    s = 0.3 + 0.4 * np.exp(-d2 / (2 * 60.0**2)) + rng.normal(0, 0.03, len(centers))
    return s.astype(np.float32)


def test_converges_to_known_peak_from_the_papers_initialisation() -> None:
    grid = CHICAGO.grid
    centers = grid.all_centers_xy()
    truth, odo = _synthetic_route(40, 3)
    rng = np.random.default_rng(4)
    direction = rng.uniform(0, 2 * math.pi)
    pf = ParticleFilter(
        grid,
        GaussianModel(0.1),
        MotionModel(0.02),
        n_particles=20_000,
        rng=np.random.default_rng(5),
    )
    pf.init_gaussian(
        truth[0] + 1300.0 * np.array([math.cos(direction), math.sin(direction)]), 2970.0
    )
    sims = (_peak_field(grid, centers, x, rng) for x in truth)
    recs = pf.run(odo, sims, truth=truth)
    summary = summarize(recs, tile_m=grid.tile_m)
    assert summary["final_error_m"] < 30.0
    assert summary["convergence_step"] is not None and summary["convergence_step"] < 20
    assert recs[0].metrics["error_m"] > 300.0  # it started far away
    assert summary["n_degenerate"] == 0


def _run(seed: int, keep: str = "summary"):
    grid = TileGrid((0.0, 0.0), 60.0, 40, 40)
    centers = grid.all_centers_xy()
    truth = np.array([[1200.0, 1200.0], [1400.0, 1250.0], [1500.0, 1500.0], [1300.0, 1700.0]])
    field_rng = np.random.default_rng(99)
    sims = np.stack([_peak_field(grid, centers, x, field_rng) for x in truth])
    pf = ParticleFilter(
        grid, GaussianModel(), MotionModel(0.05), n_particles=5000, rng=np.random.default_rng(seed)
    )
    pf.init_gaussian(truth[0], 300.0)
    return pf.run(np.diff(truth, axis=0), sims, truth, keep=keep)


def test_same_seed_gives_an_identical_run() -> None:
    a, b, c = _run(1, "full"), _run(1, "full"), _run(2, "full")
    for ra, rb in zip(a, b):
        np.testing.assert_array_equal(ra.particles_xy, rb.particles_xy)
        np.testing.assert_array_equal(ra.log_weights, rb.log_weights)
        np.testing.assert_array_equal(ra.estimate_xy, rb.estimate_xy)
        assert ra.metrics == rb.metrics
    assert not np.array_equal(a[-1].particles_xy, c[-1].particles_xy)
    s = _run(1, "summary")
    assert s[-1].particles_xy.shape == (0, 2) and s[-1].similarity is None
    assert [r.metrics for r in s] == [r.metrics for r in a]
    assert a[-1].particles_xy.dtype == np.float32 and a[-1].particles_xy.shape == (5000, 2)
    # full records own their arrays: they differ from step to step
    assert not np.array_equal(a[0].particles_xy, a[1].particles_xy)


def test_degenerate_weights_keep_the_run_alive_and_are_recorded() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 10, 10)
    # FieldModel passes the NaN through as a log-likelihood (the built-in models refuse it)
    pf = ParticleFilter(
        grid, FieldModel(), MotionModel(0.0), n_particles=1000, rng=np.random.default_rng(0)
    )
    pf.init_at([-500.0, 300.0])  # every particle off the map
    s = np.full(100, 0.5, dtype=np.float32)
    bad = s.copy()
    bad[grid.index_of_xy(np.array([[100.0, 300.0]]))[0]] = np.nan  # the tile every particle is in
    odo = np.array([[600.0, 0.0], [0.0, 0.0]])
    recs = pf.run(odo, [s, s, bad], keep="full")
    assert [r.degenerate for r in recs] == [True, False, True]
    for r in (recs[0], recs[2]):
        np.testing.assert_allclose(r.log_weights, -math.log(1000))
        assert r.ess == pytest.approx(1000)
    np.testing.assert_allclose(
        recs[0].particles_xy, [[-500.0, 300.0]] * 1000
    )  # predicted particles kept
    np.testing.assert_allclose(recs[2].estimate_xy, [100.0, 300.0], atol=1e-3)
    assert summarize(recs)["n_degenerate"] == 2


class Recorder:
    def __init__(self) -> None:
        self.events: list = []

    def start(self, meta):
        self.events.append(("start", meta["n_particles"]))

    def step(self, record):
        self.events.append(("step", record.step))

    def close(self, error):
        self.events.append(("close", type(error).__name__ if error else None))


def test_callbacks_start_step_close_even_on_error() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 5, 5)
    cb = Recorder()
    pf = ParticleFilter(
        grid, GaussianModel(), n_particles=100, rng=np.random.default_rng(0), callbacks=[cb]
    )
    pf.init_uniform()
    good = np.zeros(25, dtype=np.float32)
    with pytest.raises(ValueError, match="one value per tile"):
        pf.run(np.zeros((3, 2)), [good, good, np.zeros(7, dtype=np.float32), good])
    assert cb.events == [("start", 100), ("step", 0), ("step", 1), ("close", "ValueError")]
    # the iterator form: stopping early closes the callbacks without an error
    cb2 = Recorder()
    pf = ParticleFilter(
        grid, GaussianModel(), n_particles=100, rng=np.random.default_rng(0), callbacks=[cb2]
    )
    pf.init_uniform()
    it = pf.iterate(np.zeros((3, 2)), [good] * 4)
    assert next(it).step == 0 and next(it).step == 1
    it.close()
    assert cb2.events == [("start", 100), ("step", 0), ("step", 1), ("close", None)]


def test_ess_threshold_carries_weights_between_steps() -> None:
    grid = TileGrid((0.0, 0.0), 10.0, 4, 4)
    rng = np.random.default_rng(0)
    f1, f2 = rng.normal(0, 0.3, 16), rng.normal(0, 0.3, 16)
    pf = ParticleFilter(
        grid,
        FieldModel(),
        MotionModel(0.0),
        n_particles=2000,
        ess_threshold=0.01,
        rng=np.random.default_rng(1),
    )
    pf.init_uniform()
    idx = grid.index_of_xy(pf.particles_xy.astype(np.float64))
    r1 = pf.step(None, f1)
    r2 = pf.step(np.zeros(2), f2)
    assert not r1.resampled and not r2.resampled
    ll = f1[idx] + f2[idx]
    np.testing.assert_allclose(r2.log_weights, ll - np.logaddexp.reduce(ll), atol=1e-9)
    pf2 = ParticleFilter(
        grid, FieldModel(), n_particles=2000, ess_threshold=1.0, rng=np.random.default_rng(1)
    )
    pf2.init_uniform()
    assert pf2.step(None, f1).resampled


def test_tile_index_matches_the_grid() -> None:
    grid = CHICAGO.grid
    pf = ParticleFilter(grid, GaussianModel(), n_particles=10_000, rng=np.random.default_rng(0))
    rng = np.random.default_rng(1)
    pts = rng.uniform(-500, 16_000, (10_000, 2)).astype(np.float32)
    pts[:100] = np.round(pts[:100] / 60.0) * 60.0  # on tile edges
    pts[100:110] = [
        [0, 0],
        [15360, 0],
        [0, 15360],
        [15359.99, 15359.99],
        [-0.01, 5],
        [5, -0.01],
        [0, 1],
        [1, 15360],
        [7680, 7680],
        [60, 60],
    ]
    np.testing.assert_array_equal(pf.tile_index(pts), grid.index_of_xy(pts.astype(np.float64)))
    tall = TileGrid((-300.0, 1000.0), 90.0, 7, 3)  # rows != cols, origin off zero
    pf = ParticleFilter(tall, GaussianModel(), n_particles=5000, rng=np.random.default_rng(0))
    pts = rng.uniform((-500, 800), (200, 1900), (5000, 2)).astype(np.float32)
    pts[:200] = np.round(pts[:200] / 90.0) * 90.0 + [
        [-300.0 % 90.0, 1000.0 % 90.0]
    ]  # on tile edges
    got = pf.tile_index(pts)
    np.testing.assert_array_equal(got, tall.index_of_xy(pts.astype(np.float64)))
    assert 0.2 < np.mean(got >= 0) < 0.9 and got.max() == tall.n_tiles - 1


def test_motion_noise_is_proportional_to_odometry_length() -> None:
    rng = np.random.default_rng(0)
    p = np.zeros((100_000, 2), dtype=np.float32)
    MotionModel(noise_frac=0.05).predict(p, np.array([300.0, -400.0]), rng)  # |u| = 500 m -> 25 m
    np.testing.assert_allclose(p.mean(axis=0), [300.0, -400.0], atol=4 * 25 / math.sqrt(1e5))
    np.testing.assert_allclose(p.std(axis=0), [25.0, 25.0], rtol=0.015)
    assert abs(np.corrcoef(p.T)[0, 1]) < 0.015
    z = standard_normal_f32(rng, np.empty(200_000, dtype=np.float32))
    assert stats.kstest(z, "norm").pvalue > 1e-3
    with pytest.raises(ValueError, match="odometry_xy"):
        MotionModel().predict(p, np.array([np.nan, 0.0]), rng)


def test_errors_name_the_bad_input() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 5, 5)
    with pytest.raises(TypeError, match="default_rng"):
        ParticleFilter(grid, GaussianModel())
    pf = ParticleFilter(grid, GaussianModel(), n_particles=10, rng=np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="init_gaussian"):
        pf.step(None, np.zeros(25, dtype=np.float32))
    with pytest.raises(KeyError, match="valid names"):
        ParticleFilter(grid, GaussianModel(), resampler="nope", rng=np.random.default_rng(0))


def test_a_nan_similarity_is_refused_by_the_builtin_models_in_the_filter() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 5, 5)
    pf = ParticleFilter(grid, GaussianModel(), n_particles=100, rng=np.random.default_rng(0))
    pf.init_uniform()
    s = np.full(25, 0.5, dtype=np.float32)
    s[7] = np.nan
    with pytest.raises(ValueError, match=r"similarities hold 1 NaN .*index 7"):
        pf.step(None, s)


@pytest.mark.parametrize("n", [10.7, 10.0, "10", True, 0, -3])
def test_n_particles_must_be_a_whole_number(n) -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 5, 5)
    with pytest.raises(ValueError, match="n_particles must be a whole number >= 1"):
        ParticleFilter(grid, GaussianModel(), n_particles=n, rng=np.random.default_rng(0))


def test_numpy_integer_particle_counts_are_accepted() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 5, 5)
    pf = ParticleFilter(
        grid, GaussianModel(), n_particles=np.int64(7), rng=np.random.default_rng(0)
    )
    assert pf.n == 7 and type(pf.n) is int
    pf.init_uniform()
    assert pf.particles_xy.shape == (7, 2)


def test_constructor_refuses_wrong_types() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 5, 5)
    rng = np.random.default_rng(0)
    with pytest.raises(TypeError, match="grid must be a wag.geo.TileGrid"):
        ParticleFilter(grid.to_dict(), GaussianModel(), rng=rng)
    with pytest.raises(TypeError, match="measurement must be a MeasurementModel"):
        ParticleFilter(grid, "gaussian", rng=rng)
    with pytest.raises(TypeError, match="motion must be a MotionModel"):
        ParticleFilter(grid, GaussianModel(), motion=0.02, rng=rng)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda pf: pf.init_gaussian([np.nan, 0.0], 10.0), "mean_xy must be finite"),
        (lambda pf: pf.init_gaussian([0.0, np.inf], 10.0), "mean_xy must be finite"),
        (lambda pf: pf.init_gaussian([0.0, 1e39], 10.0), "mean_xy must be finite"),
        (lambda pf: pf.init_gaussian([0.0, 0.0, 0.0], 10.0), r"mean_xy must have shape \(2,\)"),
        (lambda pf: pf.init_gaussian([0.0, 0.0], math.inf), "sigma_m must be a finite"),
        (lambda pf: pf.init_gaussian([0.0, 0.0], math.nan), "sigma_m must be a finite"),
        (lambda pf: pf.init_gaussian([0.0, 0.0], -1.0), "sigma_m must be a finite"),
        (lambda pf: pf.init_gaussian([0.0, 0.0], "5"), "sigma_m must be a number"),
        (lambda pf: pf.init_at([np.nan, 0.0]), "xy must be finite"),
        (lambda pf: pf.init_at([[1.0, 2.0]]), r"xy must have shape \(2,\)"),
        (lambda pf: pf.init_at(["a", "b"]), "xy must be numbers"),
        (lambda pf: pf.init_particles(np.full((10, 2), np.nan)), "particles_xy must be finite"),
        (lambda pf: pf.init_particles(np.zeros((9, 2))), r"particles_xy must have shape \(10, 2\)"),
    ],
)
def test_init_refuses_non_finite_input_and_keeps_the_old_particles(call, match) -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 5, 5)
    pf = ParticleFilter(grid, GaussianModel(), n_particles=10, rng=np.random.default_rng(0))
    pf.init_at([30.0, 40.0])
    with pytest.raises(ValueError, match=match):
        call(pf)
    np.testing.assert_array_equal(pf.particles_xy, [[30.0, 40.0]] * 10)  # nothing half-written


def test_init_gaussian_accepts_numpy_scalars_and_matches_the_draw() -> None:
    grid = TileGrid((0.0, 0.0), 60.0, 5, 5)
    pf = ParticleFilter(grid, GaussianModel(), n_particles=50, rng=np.random.default_rng(3))
    pf.init_gaussian(np.array([100.0, 200.0], np.float32), np.float32(7.5))
    expected = np.array([100.0, 200.0]) + 7.5 * np.random.default_rng(3).standard_normal((50, 2))
    np.testing.assert_allclose(pf.particles_xy, expected.astype(np.float32), rtol=1e-6)


@pytest.mark.parametrize("model", [GaussianModel(0.1), ExponentialModel(5.0)])
def test_particle_likelihood_equals_the_table_bit_for_bit(model) -> None:
    """likelihood='particles' (the particles' tiles only, for maps far larger than the cloud)
    gives the very weights, particles and estimates of the per-tile table, particles off the
    grid included; 'auto' picks it when the grid has more than 2 N tiles."""
    grid = TileGrid((0.0, 0.0), 10.0, 64, 64)  # 4,096 tiles
    sims = np.random.default_rng(5).uniform(-0.2, 0.9, (6, grid.n_tiles)).astype(np.float32)
    out = {}
    for mode in ("table", "particles"):
        pf = ParticleFilter(
            grid,
            model,
            MotionModel(0.05),
            n_particles=1_000,
            rng=np.random.default_rng(3),
            likelihood=mode,
        )
        assert pf.likelihood == mode
        pf.init_gaussian(np.array([20.0, 30.0]), 150.0)  # a good share starts off the grid
        out[mode] = [pf.step(np.array([4.0, 3.0]) if t else None, s) for t, s in enumerate(sims)]
    assert (out["table"][0].log_weights == -np.inf).sum() > 100
    for a, b in zip(out["table"], out["particles"], strict=True):
        np.testing.assert_array_equal(a.log_weights, b.log_weights)
        np.testing.assert_array_equal(a.particles_xy, b.particles_xy)
        np.testing.assert_array_equal(a.estimate_xy, b.estimate_xy)
    auto = ParticleFilter(grid, model, n_particles=1_000, rng=np.random.default_rng(0))
    assert auto.likelihood == "particles"
    small = ParticleFilter(grid, model, n_particles=3_000, rng=np.random.default_rng(0))
    assert small.likelihood == "table"


def test_values_log_likelihood_matches_the_closed_forms() -> None:
    s = np.random.default_rng(2).uniform(-1.0, 1.0, 500).astype(np.float32)
    idx = np.arange(0, 500, 7)
    g, e = GaussianModel(0.2), ExponentialModel(3.0)
    z = float(s.max()) - s[idx].astype(np.float64)
    np.testing.assert_allclose(
        g.values_log_likelihood(s[idx], float(s.max())), stats.norm(0, 0.2).logpdf(z), rtol=1e-12
    )
    d = np.sqrt(np.maximum(0.0, 2.0 - 2.0 * s[idx].astype(np.float64)))
    np.testing.assert_allclose(
        e.values_log_likelihood(s[idx], float(s.max())), np.log(3.0) - 3.0 * d, rtol=1e-12
    )
    for m in (g, e):  # and they are the table's numbers at those tiles, bit for bit
        np.testing.assert_array_equal(
            m.values_log_likelihood(s[idx], float(s.max())), m.tile_log_likelihood(s)[idx]
        )


def test_a_model_with_only_a_table_keeps_the_table() -> None:
    grid = TileGrid((0.0, 0.0), 10.0, 64, 64)
    pf = ParticleFilter(grid, FieldModel(), n_particles=100, rng=np.random.default_rng(0))
    assert pf.likelihood == "table"
    with pytest.raises(ValueError, match="values_log_likelihood"):
        ParticleFilter(
            grid,
            FieldModel(),
            n_particles=100,
            rng=np.random.default_rng(0),
            likelihood="particles",
        )
    with pytest.raises(ValueError, match="likelihood must be one of"):
        ParticleFilter(grid, GaussianModel(), rng=np.random.default_rng(0), likelihood="fast")
