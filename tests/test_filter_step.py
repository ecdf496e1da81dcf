"""The filter step's shape: seeded runs against numbers recorded from the 88-line step it
replaced, the metrics as a step callback, and what callbacks see (the weighted cloud)."""

import math

import numpy as np
import pytest

from wag.filter import ExponentialModel, GaussianModel, MotionModel, ParticleFilter
from wag.filter.metrics import MetricsCollector, table
from wag.geo import TileGrid

GRID = TileGrid((0.0, 0.0), 60.0, 40, 40)
TRUTH = np.array(
    [
        [1200.0, 1200.0],
        [1380.0, 1260.0],
        [1500.0, 1450.0],
        [1420.0, 1660.0],
        [1250.0, 1720.0],
        [1100.0, 1600.0],
    ]
)


def _similarities() -> np.ndarray:
    """``(6, 1600)`` float32 similarities peaking about each true position, plus noise."""
    centers = GRID.all_centers_xy()
    rng = np.random.default_rng(7)
    out = []
    for x in TRUTH:
        d2 = np.sum((centers - x) ** 2, axis=1)
        s = 0.3 + 0.6 * np.exp(-d2 / (2 * 250.0**2)) + rng.normal(0, 0.05, len(d2))
        out.append(s.astype(np.float32))
    return np.stack(out)


def _filter(kind: str, **kw) -> tuple[ParticleFilter, np.ndarray]:
    odo = np.diff(TRUTH, axis=0)
    if kind == "gaussian":
        pf = ParticleFilter(
            GRID, GaussianModel(0.1), MotionModel(0.05), 5000, rng=np.random.default_rng(3), **kw
        )
    elif kind == "exponential":
        pf = ParticleFilter(
            GRID,
            ExponentialModel(8.0),
            MotionModel(0.05),
            5000,
            resampler="stratified",
            ess_threshold=0.5,
            rng=np.random.default_rng(4),
            **kw,
        )
    else:  # step 2 throws every particle 5 km east, off the map; step 3 brings them back
        odo[1] += [5000.0, 0.0]
        odo[2] -= [5000.0, 0.0]
        pf = ParticleFilter(
            GRID,
            GaussianModel(0.1),
            MotionModel(0.02),
            5000,
            resampler="residual",
            ess_threshold=0.9,
            rng=np.random.default_rng(5),
            **kw,
        )
    pf.init_gaussian(TRUTH[0] + [300.0, -200.0], 400.0)
    return pf, odo


#: Recorded with the step before it was split into _predict/_weight/_estimate/_maybe_resample
#: (commit 5190a00): estimates per step (m), ESS per step, resampled / degenerate flags, the last
#: step's metrics, and two integer checksums of the final cloud's tile occupancy.
RECORDED = {
    "gaussian": {
        "est": [
            [1210.762451171875, 1180.214599609375],
            [1379.801513671875, 1250.8905029296875],
            [1501.9661865234375, 1450.572265625],
            [1419.5430908203125, 1663.990966796875],
            [1239.7857666015625, 1727.33154296875],
            [1095.614501953125, 1604.3970947265625],
        ],
        "ess": [335.1071064365045, 2837.902894969482, 4117.874984098192]
        + [4066.287623056176, 4144.001940081802, 4455.523886158079],
        "resampled": [True] * 6,
        "degenerate": [False] * 6,
        "metrics": {
            "spread_m": 66.28306401246496,
            "error_m": 6.210236320262554,
            "rms_to_truth_m": 66.57335759140223,
            "mass_within_m": 0.584352703484018,
            "max_similarity": 0.932967483997345,
        },
        "counts": (2645928, 28),
    },
    "exponential": {
        "est": [
            [1249.0947265625, 1163.49267578125],
            [1357.3359375, 1260.16943359375],
            [1497.0107421875, 1468.010498046875],
            [1414.1536865234375, 1669.6309814453125],
            [1231.7535400390625, 1722.2054443359375],
            [1090.6512451171875, 1605.015625],
        ],
        "ess": [249.77087059952447, 1371.44581310281, 2221.0782117268604]
        + [1017.6776615166112, 2964.9524748446106, 3013.3282181693758],
        "resampled": [True, True, True, True, False, False],
        "degenerate": [False] * 6,
        "metrics": {
            "spread_m": 43.757130666290124,
            "error_m": 10.609227681576806,
            "rms_to_truth_m": 45.024896498567216,
            "mass_within_m": 0.8418357443776381,
            "max_similarity": 0.932967483997345,
        },
        "counts": (2630684, 30),
    },
    "degenerate": {
        "est": [
            [1220.9727783203125, 1165.8359375],
            [1387.3411865234375, 1244.1773681640625],
            [6505.8857421875, 1434.27587890625],
            [1422.05224609375, 1655.719482421875],
            [1243.701416015625, 1727.290771484375],
            [1095.85205078125, 1602.909912109375],
        ],
        "ess": [346.094310264091, 2759.9633128772857, 5000.0]
        + [1905.842157987898, 3324.412343864513, 4327.175062355691],
        "resampled": [True, True, False, True, True, True],
        "degenerate": [False, False, True, False, False, False],
        "metrics": {
            "spread_m": 83.32485808593394,
            "error_m": 5.066860093353279,
            "rms_to_truth_m": 83.47876404597861,
            "mass_within_m": 0.42519073910578165,
            "max_similarity": 0.932967483997345,
        },
        "counts": (2647143, 35),
    },
}


@pytest.mark.parametrize("kind", sorted(RECORDED))
def test_seeded_runs_reproduce_the_recorded_numbers(kind: str) -> None:
    """On the recording CPU these agree bit for bit. The tolerances only absorb last-bit
    differences of numpy's float32 sin/cos/log and float64 exp between CPUs (the estimate is a
    float32 sum, about 1e-4 m at 1.5 km); any change in the draws or in their order moves the
    estimates by metres and the integer checksums of the final cloud."""
    rec = RECORDED[kind]
    pf, odo = _filter(kind)
    recs = pf.run(odo, _similarities(), truth=TRUTH, keep="full")
    np.testing.assert_allclose([r.estimate_xy for r in recs], rec["est"], rtol=0, atol=1e-3)
    np.testing.assert_allclose([r.ess for r in recs], rec["ess"], rtol=1e-9)
    assert [r.resampled for r in recs] == rec["resampled"]
    assert [r.degenerate for r in recs] == rec["degenerate"]
    assert recs[-1].metrics.keys() == rec["metrics"].keys()
    for k, v in rec["metrics"].items():
        assert recs[-1].metrics[k] == pytest.approx(v, rel=1e-6), k
    counts = np.bincount(pf.tile_index() + 1, minlength=GRID.n_tiles + 1)
    assert (int(counts @ np.arange(len(counts))), int(np.count_nonzero(counts))) == rec["counts"]


class Seen:
    """Callback keeping copies of what it is shown."""

    def __init__(self) -> None:
        self.seen: list[dict] = []

    def start(self, meta):
        pass

    def step(self, record):
        self.seen.append(
            {
                "xy": record.particles_xy.copy(),
                "logw": record.log_weights.copy(),
                "w": None if record.weights is None else record.weights.copy(),
                "metrics": dict(record.metrics),
            }
        )

    def close(self, error):
        pass


@pytest.mark.parametrize("copy_records", [True, False])
def test_callbacks_see_the_weighted_cloud_and_the_metrics(copy_records: bool) -> None:
    pf, odo = _filter("exponential", copy_records=copy_records)
    cb = Seen()
    pf.callbacks.append(cb)
    recs = []
    for t, s in enumerate(_similarities()):
        r = pf.step(None if t == 0 else odo[t - 1], s, TRUTH[t])
        recs.append(
            (r.particles_xy.copy(), r.log_weights.copy(), dict(r.metrics), r.weights is None)
        )
    for (xy, logw, metrics, no_w), seen in zip(recs, cb.seen):
        # the metrics collector ran first: the next callback finds the metrics filled
        assert seen["metrics"] == metrics and "rms_to_truth_m" in metrics
        # callbacks see the weighted particles before resampling, in both record modes
        np.testing.assert_array_equal(seen["xy"], xy)
        w = np.exp(seen["logw"])
        assert math.isclose(w.sum(), 1.0, rel_tol=1e-9)
        np.testing.assert_allclose(seen["w"], w, rtol=1e-9)
        if copy_records:  # returned records own copies and drop the view of the weights
            np.testing.assert_array_equal(logw, seen["logw"])
            assert no_w


def test_metrics_collector_is_the_default_and_agrees_with_the_log_weights() -> None:
    """The collector attached by default, one attached by hand and one fed records without the
    linear weights (so from ``exp(log_weights)``) give the same per-step tables."""
    sims = _similarities()
    pf, odo = _filter("exponential")
    default = table(pf.run(odo, sims, truth=TRUTH))
    pf, odo = _filter("exponential", compute_metrics=False, callbacks=[MetricsCollector(60.0)])
    by_hand = table(pf.run(odo, sims, truth=TRUTH))
    for k in default:
        np.testing.assert_array_equal(default[k], by_hand[k], err_msg=k)
    pf, odo = _filter("exponential", compute_metrics=False)
    none = pf.run(odo, sims, truth=TRUTH, keep="full")
    assert all(r.metrics == {} and r.weights is None for r in none)
    collector = MetricsCollector(60.0)
    for r in none:
        collector.step(r)  # records without weights: the collector uses exp(log_weights)
    from_logw = table(none)
    for k in ("spread_m", "error_m", "rms_to_truth_m", "mass_within_m", "max_similarity"):
        np.testing.assert_allclose(from_logw[k], default[k], rtol=1e-9, err_msg=k)
    # the metrics against an independent float64 computation on the last full record
    r = none[-1]
    w = np.exp(r.log_weights)
    p = r.particles_xy.astype(np.float64)
    d2 = np.sum((p - TRUTH[-1]) ** 2, axis=1)
    assert default["rms_to_truth_m"][-1] == pytest.approx(math.sqrt(w @ d2), rel=1e-6)
    assert default["mass_within_m"][-1] == pytest.approx(w[d2 <= 3600.0].sum(), rel=1e-6)
    assert default["spread_m"][-1] == pytest.approx(
        math.sqrt(w @ np.sum((p - w @ p) ** 2, axis=1)), rel=1e-6
    )
    assert default["max_similarity"][-1] == pytest.approx(float(sims[-1].max()))


def test_record_log_gives_back_the_summary_records():
    """``RecordLog`` (a long drive's flat step log) iterates as the summary records it was
    given, field by field, and its per-step table is theirs."""
    from wag.filter.record import RecordLog, summary_record

    pf, odo = _filter("gaussian")
    recs = pf.run(odo, lambda t: _similarities()[t], TRUTH, keep="summary")
    log = RecordLog(len(recs) + 3)
    for r in recs:
        log.append(r)
    assert len(log) == len(recs)
    for a, b in zip(log, (summary_record(r) for r in recs)):
        for name in ("step", "ess", "degenerate", "resampled", "lost", "injected"):
            assert getattr(a, name) == getattr(b, name)
        np.testing.assert_array_equal(a.estimate_xy, b.estimate_xy)
        np.testing.assert_array_equal(a.truth_xy, b.truth_xy)
        assert a.metrics == b.metrics and a.timing_s == b.timing_s
    got, want = table(log), table(recs)
    assert got.keys() == want.keys()
    for k in want:
        np.testing.assert_array_equal(got[k], want[k])
    with pytest.raises(IndexError):
        log[len(recs)]
