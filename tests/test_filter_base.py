"""The one filter interface (wag.filter.base.BayesFilter): both filters are one, share the step
and the driver loop, and the shared step keeps each filter's record (timings included)."""

import inspect

import numpy as np
import pytest

from wag.filter import BayesFilter, GaussianModel, GridFilter, MotionModel, ParticleFilter
from wag.filter.base import finite_xy, is_lazy
from wag.filter.tracker import Tracker, init_filter
from wag.geo import TileGrid

GRID = TileGrid((0.0, 0.0), 60.0, 12, 12)
SHARED = ("step", "run", "iterate", "_iterate", "_check_step", "_start", "start", "close")


def _filters() -> list[BayesFilter]:
    pf = ParticleFilter(
        GRID, GaussianModel(0.1), MotionModel(0.02), 500, rng=np.random.default_rng(0)
    )
    gf = GridFilter(GRID, GaussianModel(0.1), MotionModel(0.02))
    for f in (pf, gf):
        f.init_gaussian(np.array([360.0, 360.0]), 120.0)
    return [pf, gf]


def _similarities(n: int) -> np.ndarray:
    rng = np.random.default_rng(9)
    return rng.uniform(0.2, 0.9, (n, GRID.n_tiles)).astype(np.float32)


def test_both_filters_are_bayes_filters_with_the_shared_step() -> None:
    for cls in (ParticleFilter, GridFilter):
        assert issubclass(cls, BayesFilter)
        for name in SHARED:  # the base's code, not a copy or a borrowed function
            assert getattr(cls, name) is getattr(BayesFilter, name), (cls.__name__, name)
    assert inspect.signature(ParticleFilter.step) == inspect.signature(GridFilter.step)
    with pytest.raises(TypeError, match="abstract"):
        BayesFilter(GRID, GaussianModel(0.1), None, (), True, True)  # type: ignore[abstract]
    for f in _filters():
        assert isinstance(f, BayesFilter)
        # what the tracker, the experiments' loop and the localiser read
        assert f.grid is GRID and f.t == 0 and isinstance(f.copy_records, bool)
        assert f.likelihood in ("table", "particles") and f.n >= 1
        assert isinstance(Tracker(f, None).filter, BayesFilter)


def test_the_shared_step_keeps_each_filters_record_and_timings() -> None:
    sims, odo = _similarities(3), np.array([[60.0, 0.0], [0.0, 60.0]])
    pf, gf = _filters()
    recs = pf.run(odo, sims, keep="full")
    assert [r.resampled for r in recs] == [True] * 3 and pf.t == 3
    for r in recs:
        assert set(r.timing_s) == {"predict", "weight", "estimate", "metrics"} | {
            "copy",
            "resample",
            "filter",
        }
        assert r.weights is None and r.particles_xy.shape == (500, 2)
    grecs = gf.run(odo, sims, keep="full")
    for r in grecs:  # the grid filter resamples nothing: no copy / resample timings
        assert set(r.timing_s) == {"predict", "weight", "estimate", "metrics", "filter"}
        assert not r.resampled and "mass_lost" in r.metrics and "posterior" in r.extra
        assert np.isclose(float(np.exp(r.log_weights[np.isfinite(r.log_weights)]).sum()), 1.0)
    assert gf.t == 3


def test_stepping_by_hand_equals_the_shared_run() -> None:
    sims, odo = _similarities(4), np.array([[60.0, 0.0], [0.0, 60.0], [-30.0, 10.0]])
    by_run = [r.estimate_xy for f in _filters() for r in f.run(odo, sims)]
    by_hand = []
    for f in _filters():
        f.start()
        for t in range(4):
            by_hand.append(f.step(None if t == 0 else odo[t - 1], sims[t]).estimate_xy)
        f.close()
    np.testing.assert_array_equal(np.array(by_run), np.array(by_hand))


def test_init_filter_and_the_shared_checks() -> None:
    for f in _filters():
        init_filter(f, {"kind": "exact", "xy": [100.0, 100.0]})
        assert f.t == 0
        with pytest.raises(ValueError, match="similarity must have shape"):
            f.step(None, np.zeros(3, np.float32))

    class Lazy:  # a similarity scored on demand needs likelihood="particles"
        n_tiles = GRID.n_tiles
        s_max = 1.0

        def at(self, idx):
            return np.zeros(len(idx), np.float32)

    assert is_lazy(Lazy())
    for f in _filters():
        with pytest.raises(ValueError, match="likelihood='particles'"):
            f.step(None, Lazy())
    with pytest.raises(ValueError, match="must be finite"):
        finite_xy([np.nan, 0.0], "xy", (2,))


def test_table_nbytes_is_the_per_tile_table() -> None:
    pf = ParticleFilter(GRID, GaussianModel(0.1), n_particles=100, rng=np.random.default_rng(0))
    assert pf.likelihood == "table" and pf.table_nbytes == (GRID.n_tiles + 1) * 8
    pf = ParticleFilter(
        GRID,
        GaussianModel(0.1),
        n_particles=10,
        rng=np.random.default_rng(0),
        likelihood="particles",
    )
    assert pf.table_nbytes == 0
