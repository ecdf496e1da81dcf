"""Lost and found (wag.filter.recovery): the lost score against a hand-computed two-hypothesis
Bayes update and brute-force evidence sums, the injected particles' distribution against the
likelihoods they are drawn with, a kidnapping recovered with sensor resetting and not without it,
an ordinary run left alone, the per-step motion noise and the grid filter's mixing floor."""

import math

import numpy as np
import pytest

from wag.filter import GaussianModel, MotionModel, ParticleFilter
from wag.filter.grid import GridFilter
from wag.filter.pose import PoseMotionModel, PoseParticleFilter
from wag.filter.recovery import LostDetector, Recovery, top_cells
from wag.filter.tracker import make_filter
from wag.geo import TileGrid
from wag.system.presets import make_config

GRID = TileGrid((0.0, 0.0), 60.0, 40, 40)
SIGMA = 0.1


def _peak(xy: np.ndarray, rng: np.random.Generator, noise: float = 0.03) -> np.ndarray:
    """A ``(1600,)`` float32 similarity peaking at the tile of ``xy``, plus noise."""
    centers = GRID.all_centers_xy()
    d2 = np.sum((centers - xy) ** 2, axis=1)
    s = 0.3 + 0.6 * np.exp(-d2 / (2 * 90.0**2)) + rng.normal(0, noise, len(d2))
    return s.astype(np.float32)


def test_detector_is_the_two_hypothesis_bayes_update():
    """The lost score against the mixture's posterior computed by hand: prior ``p (1 - h) + (1 -
    p) h``,
    then ``prior w_uni / (prior w_uni + (1 - prior) w_avg)``; an injection restarts it."""
    r = Recovery(hazard=0.02, threshold=0.5, max_fraction=0.4)
    det = LostDetector(r)
    evidence = [(0.5, 0.01), (0.6, 0.02), (0.02, 0.01), (1e-9, 0.01), (1e-9, 0.01), (0.4, 0.01)]
    p = 0.0
    for w_avg, w_uni in evidence:
        prior = p * (1 - 0.02) + (1 - p) * 0.02
        p = prior * w_uni / (prior * w_uni + (1 - prior) * w_avg)
        assert det.update(math.log(w_avg), math.log(w_uni)) == pytest.approx(p, rel=1e-12)
        assert det.log_bayes_factor == pytest.approx(math.log(w_avg / w_uni))
    p = det.lost
    det.absorbed(0.25)  # a quarter of the cloud injected: the rest of the score carries on
    assert det.lost == pytest.approx(max(0.0, p - 0.25) / 0.75)
    det.absorbed(1.0)
    assert det.lost == 0.0
    # no particle supports the measurement: the belief loses to any place
    assert det.update(-math.inf, math.log(0.01)) == 1.0
    # sure it is lost, and then the belief explains the image far better than the map: found
    p = det.update(math.log(0.5), math.log(1e-6))
    prior = 1.0 * (1 - 0.02)
    assert p == pytest.approx(prior * 1e-6 / (prior * 1e-6 + (1 - prior) * 0.5), rel=1e-9)
    assert p < 0.01
    # the injected share: 0 up to the threshold, then the score, at most max_fraction
    assert r.fraction(0.5) == 0.0 and r.fraction(0.2) == 0.0
    assert r.fraction(0.55) == pytest.approx(0.4) and Recovery().fraction(0.7) == 0.5
    assert Recovery(max_fraction=1.0).fraction(0.7) == pytest.approx(0.7)


def _evidence(particles: np.ndarray, prior_w: np.ndarray, s: np.ndarray) -> float:
    """``sum_i w_i p(z | x_i)`` particle by particle (the Gaussian density of Eq. 4)."""
    smax, total = float(s.max()), 0.0
    idx = GRID.index_of_xy(np.asarray(particles, dtype=np.float64))
    for i in range(len(particles)):
        if idx[i] >= 0:
            z = (smax - float(s[idx[i]])) / SIGMA
            total += prior_w[i] * math.exp(-0.5 * z * z) / (SIGMA * math.sqrt(2 * math.pi))
    return total


@pytest.mark.parametrize("uniform", [True, False])
def test_evidence_is_the_brute_force_sum(uniform):
    """``w_avg = sum_i w_(t-1),i p(z | x_i)``, particle by particle in a Python loop, at the
    first step (uniform weights) and the second (the resampled ones, or carried weights)."""
    rng = np.random.default_rng(3)
    rec_ = Recovery()
    pf = ParticleFilter(
        GRID, GaussianModel(SIGMA), MotionModel(0.02), n_particles=400,
        rng=np.random.default_rng(1), ess_threshold=None if uniform else 1e-12, recovery=rec_,
    )  # fmt: skip
    pf.init_gaussian(np.array([1200.0, 1200.0]), 300.0)
    s0, s1 = _peak(np.array([1200.0, 1200.0]), rng), _peak(np.array([1260.0, 1200.0]), rng)
    r0 = pf.step(None, s0)
    w0 = _evidence(r0.particles_xy, np.full(pf.n, 1.0 / pf.n), s0)
    assert pf.detector.log_bayes_factor == pytest.approx(math.log(w0 / _uniform(s0)), rel=1e-9)
    prior = np.full(pf.n, 1.0 / pf.n) if uniform else np.exp(r0.log_weights)
    r1 = pf.step(np.array([60.0, 0.0]), s1)
    w1 = _evidence(r1.particles_xy, prior, s1)
    assert pf.detector.log_bayes_factor == pytest.approx(math.log(w1 / _uniform(s1)), rel=1e-9)
    check = LostDetector(rec_)
    check.update(math.log(w0), math.log(_uniform(s0)))
    assert r1.lost == pytest.approx(check.update(math.log(w1), math.log(_uniform(s1))), rel=1e-9)


def _uniform(s: np.ndarray) -> float:
    """``w_uni = (1 / n) sum_k p(z | tile k)``, tile by tile."""
    smax = float(s.max())
    total = sum(
        math.exp(-0.5 * ((smax - float(v)) / SIGMA) ** 2) / (SIGMA * math.sqrt(2 * math.pi))
        for v in s
    )
    return total / len(s)


def test_injected_particles_follow_the_likelihood_of_the_top_tiles():
    """Sensor resetting draws a tile among the top ones with probability proportional to its
    likelihood, then a point uniform in it: the counts per tile against the multinomial (4
    standard errors), every point inside its tile."""
    s = np.full(GRID.n_tiles, 0.1, dtype=np.float32)
    best = {10: 0.9, 500: 0.85, 1234: 0.8}
    for k, v in best.items():
        s[k] = v
    ll = GaussianModel(SIGMA).tile_log_likelihood(s)
    cells, p = top_cells(ll, 3)
    assert sorted(cells.tolist()) == sorted(best)
    f32 = {k: float(np.float32(v)) for k, v in best.items()}  # the similarity's own values
    lik = {k: math.exp(-0.5 * ((f32[10] - v) / SIGMA) ** 2) for k, v in f32.items()}
    want = {k: lik[k] / sum(lik.values()) for k in best}
    assert {int(c): float(q) for c, q in zip(cells, p)} == pytest.approx(want, rel=1e-9)
    n = 20_000
    pf = ParticleFilter(
        GRID, GaussianModel(SIGMA), n_particles=n, rng=np.random.default_rng(5),
        recovery=Recovery(threshold=0.0, max_fraction=1.0, top_tiles=3),
    )  # fmt: skip
    pf.init_uniform()
    pf._n_inject = n  # as a lost score of 1 asks
    rec = pf._record(s, (np.zeros(2), float(n)), False, 0.0, None, None, {})
    pf._recover(rec)
    idx = GRID.index_of_xy(pf.particles_xy.astype(np.float64))
    for k, q in want.items():
        count = int(np.sum(idx == k))
        assert abs(count - n * q) < 4 * math.sqrt(n * q * (1 - q)), (k, count, n * q)
    assert np.isin(idx, list(best)).all()


def _kidnap_run(recovery: Recovery | None, kidnap: bool, seed: int = 0) -> list:
    """40 steps east along row 19, the truth moved 900 m north at step 15 unless ``kidnap``
    is False; the odometry never reports it."""
    rng = np.random.default_rng(seed)
    truth = np.stack([300.0 + 45.0 * np.arange(40), np.full(40, 1230.0)], 1)
    if kidnap:
        truth[15:, 1] += 900.0
    pf = ParticleFilter(
        GRID, GaussianModel(SIGMA), MotionModel(0.02), n_particles=4000,
        rng=np.random.default_rng(seed + 10), recovery=recovery,
    )  # fmt: skip
    pf.init_gaussian(truth[0] + 200.0, 300.0)
    out = []
    for t in range(40):
        odo = None if t == 0 else np.array([45.0, 0.0])
        out.append(pf.step(odo, _peak(truth[t], rng), truth[t]))
    return out


def test_kidnapping_is_recovered_with_sensor_resetting_and_not_without():
    with_rec = _kidnap_run(Recovery(), kidnap=True)
    without = _kidnap_run(None, kidnap=True)
    err = [r.metrics["error_m"] for r in with_rec]
    assert max(err[8:15]) < 60  # converged before the kidnapping
    assert max(r.lost for r in with_rec[:15]) < 0.05
    assert with_rec[15].lost > Recovery().threshold  # noticed at the jump
    back = next(t for t in range(15, 40) if err[t] < 30)
    assert back - 15 <= 10
    assert max(err[back + 3 :]) < 30  # and stays
    assert sum(r.injected for r in with_rec[15:]) > 0
    assert min(r.metrics["error_m"] for r in without[15:]) > 600  # never finds its way back
    assert all(r.lost is None and r.injected == 0 for r in without)


def test_an_ordinary_run_injects_nothing():
    runs = _kidnap_run(Recovery(), kidnap=False)
    plain = _kidnap_run(None, kidnap=False)
    assert sum(r.injected for r in runs) == 0
    assert max(r.lost for r in runs[1:]) < 0.05
    for a, b in zip(runs, plain):  # the same draws: recovery that never injects changes nothing
        np.testing.assert_array_equal(a.estimate_xy, b.estimate_xy)


def test_pose_filter_injects_headings_in_their_bins():
    k_bins, n = 8, 6000
    s = np.full((GRID.n_tiles, k_bins), 0.1, dtype=np.float32)
    s[777, 3] = 0.9  # one cell: tile 777, heading bin 3 (135 degrees)
    pf = PoseParticleFilter(
        GRID, GaussianModel(SIGMA), PoseMotionModel(), n_particles=n, n_bins=k_bins,
        rng=np.random.default_rng(2), recovery=Recovery(threshold=0.0, max_fraction=1.0,
                                                         top_tiles=1),
    )  # fmt: skip
    pf.init_uniform()
    pf._n_inject = n
    rec = pf._record(s, (np.zeros(2), float(n), 0.0, 0.0), False, 0.0, None, None, {})
    pf._recover(rec)
    assert (GRID.index_of_xy(pf.particles_xy.astype(np.float64)) == 777).all()
    h = pf.headings_deg
    assert h.min() >= 135 - 22.5 and h.max() < 135 + 22.5
    assert abs(float(h.mean()) - 135.0) < 4 * (45 / math.sqrt(12)) / math.sqrt(n)


def test_motion_sigma_replaces_the_models_noise_for_one_step():
    """The particles' spread after one prediction is the given sigma (chi-square bounds),
    and the next step is back to the model's."""
    n = 20_000
    pf = ParticleFilter(
        GRID, GaussianModel(SIGMA), MotionModel(0.02), n_particles=n, rng=np.random.default_rng(4)
    )
    pf.init_at(np.array([1200.0, 1200.0]))
    s = np.full(GRID.n_tiles, 0.5, dtype=np.float32)  # flat: the weights stay uniform
    pf.step(None, s)
    rec = pf.step(np.array([100.0, 0.0]), s, motion_sigma_m=7.0)
    d = rec.particles_xy - np.array([1300.0, 1200.0])
    var = float(np.mean(d.astype(np.float64) ** 2))
    assert abs(var - 49.0) < 4 * 49.0 * math.sqrt(2 / (2 * n))
    assert pf.motion.noise_frac == 0.02 and pf.motion.min_noise_m == 0.0
    before = pf.particles_xy.copy()
    rec = pf.step(np.array([100.0, 0.0]), s)  # the model's: 2 m per axis
    d = rec.particles_xy.astype(np.float64) - before - np.array([100.0, 0.0])
    assert abs(float(np.mean(d**2)) - 4.0) < 4 * 4.0 * math.sqrt(2 / (2 * n))
    with pytest.raises(ValueError, match="motion_sigma_m"):
        pf.step(np.array([1.0, 0.0]), s, motion_sigma_m=float("nan"))


def test_grid_floor_mixes_a_uniform_share_after_the_prediction():
    grid = TileGrid((0.0, 0.0), 60.0, 8, 8)
    eps = 1e-3
    plain = GridFilter(grid, GaussianModel(SIGMA), MotionModel(0.02), cell_m=30.0)
    floor = GridFilter(grid, GaussianModel(SIGMA), MotionModel(0.02), cell_m=30.0, floor=eps)
    for f in (plain, floor):
        f.init_at(np.array([240.0, 240.0]))
        f._predict(np.array([30.0, 0.0]))
    p, q = plain.posterior, floor.posterior
    np.testing.assert_allclose(q, (1 - eps) * p + eps * p.sum() / p.size, rtol=1e-12, atol=0)
    assert q.sum() == pytest.approx(p.sum(), rel=1e-12)
    with pytest.raises(ValueError, match="floor"):
        GridFilter(grid, GaussianModel(SIGMA), floor=1.0)


def test_make_filter_reads_the_system_groups():
    conf = make_config("chicago-c1-kidnap", "wag-recover", {"n_particles": 100})
    grid = TileGrid((0.0, 0.0), 60.0, 4, 4)
    pf = make_filter(grid, GaussianModel(SIGMA), conf, np.random.default_rng(0))
    assert isinstance(pf.recovery, Recovery)
    plain = make_filter(
        grid, GaussianModel(SIGMA), make_config("chicago-c1", "wag", {"n_particles": 100}),
        np.random.default_rng(0),
    )  # fmt: skip
    assert plain.recovery is None
    g = make_filter(
        grid, GaussianModel(SIGMA), make_config("chicago-c1-kidnap", "wag-grid-floor"),
        np.random.default_rng(0),
    )  # fmt: skip
    assert isinstance(g, GridFilter) and g.floor > 0
