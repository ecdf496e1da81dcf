"""Resampling schemes: unbiased offspring counts, variance ordering, agreement with a search."""

import numpy as np
import pytest

from wag.filter import RESAMPLERS, resample
from wag.filter.resampling import Workspace, indices_from_counts, stratified, systematic


def _weights(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = rng.gamma(0.5, size=n)
    w[rng.random(n) < 0.2] = 0.0  # some zero weights
    return w / w.sum()


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_unbiased_offspring_counts(name: str) -> None:
    n, draws = 40, 20_000
    w = _weights(n, 1)
    rng = np.random.default_rng(7)
    counts = np.zeros((draws, n))
    for d in range(draws):
        idx = resample(w, rng, name)
        assert idx.shape == (n,) and idx.dtype == np.int64
        counts[d] = np.bincount(idx, minlength=n)
    mean = counts.mean(axis=0)
    # the multinomial variance bounds every scheme's per-particle variance here
    se = np.sqrt(n * w * (1 - w) / draws)
    np.testing.assert_array_less(np.abs(mean - n * w), 5 * se + 1e-12)
    assert np.all(counts[:, w == 0] == 0)  # a zero weight never reproduces


def test_systematic_has_lower_variance_than_multinomial() -> None:
    n, draws = 40, 5_000
    w = _weights(n, 2)
    var = {}
    for name in ("systematic", "multinomial", "stratified", "residual"):
        rng = np.random.default_rng(3)
        c = np.stack([np.bincount(resample(w, rng, name), minlength=n) for _ in range(draws)])
        var[name] = c.var(axis=0).sum()
    assert var["systematic"] < 0.5 * var["multinomial"]
    assert var["stratified"] < var["multinomial"]
    assert var["residual"] < var["multinomial"]


def test_systematic_and_stratified_match_a_binary_search() -> None:
    for seed in range(5):
        w = _weights(1000, 10 + seed)
        cdf = np.cumsum(w)
        u = np.random.default_rng(seed).random()
        ref = np.searchsorted(cdf, (np.arange(1000) + u) / 1000, side="right")
        np.testing.assert_array_equal(
            systematic(w, np.random.default_rng(seed), work=Workspace(1000)), np.minimum(ref, 999)
        )
        uj = np.random.default_rng(seed).random(1000)
        ref = np.searchsorted(cdf, (np.arange(1000) + uj) / 1000, side="right")
        np.testing.assert_array_equal(
            stratified(w, np.random.default_rng(seed)), np.minimum(ref, 999)
        )


def test_indices_from_counts_is_repeat() -> None:
    c = np.array([0, 3, 1, 0, 2, 0])
    np.testing.assert_array_equal(indices_from_counts(c), np.repeat(np.arange(6), c))


def test_single_particle_and_unknown_name() -> None:
    for name in RESAMPLERS:
        np.testing.assert_array_equal(
            resample(np.array([1.0]), np.random.default_rng(0), name), [0]
        )
    with pytest.raises(KeyError, match="valid names"):
        resample(np.array([1.0]), np.random.default_rng(0), "bogus")


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
@pytest.mark.parametrize(
    "weights, why",
    [
        (np.zeros(8), "sum to 0"),
        (np.ones(8), "sum to 8"),  # unnormalised: residual gave 2N indices for a sum of 2
        (np.full(8, 0.25), "sum to 2"),
        (np.array([0.5, 0.5, np.nan, 0, 0, 0, 0, 0]), "NaN or infinite"),
        (np.array([0.5, 0.5, np.inf, 0, 0, 0, 0, 0]), "NaN or infinite"),
        (np.array([1.5, -0.5, 0, 0, 0, 0, 0, 0]), r"negative values \(min -0.5\)"),
        (np.full(8, 1 / 8) * (1 + 1e-7), "sum to 1.0000001"),  # float64: tolerance 1.5e-8
    ],
)
def test_bad_weights_are_refused(name: str, weights: np.ndarray, why: str) -> None:
    with pytest.raises(ValueError, match=f"weights must be finite, >= 0 and sum to 1.*{why}"):
        RESAMPLERS[name](weights, np.random.default_rng(0))


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_rounding_within_the_dtype_tolerance_is_accepted_with_n_offspring(name: str) -> None:
    # float64 off by 1e-9 (< sqrt(eps) = 1.5e-8)
    w = _weights(50, 3) * (1 + 1e-9)
    assert RESAMPLERS[name](w, np.random.default_rng(0)).shape == (50,)
    # float32 weights off by 3e-4 (< sqrt(eps32) = 3.5e-4), the excess all on particle 0: the
    # floor(N w) copies alone would be N + 1, so residual normalises before taking them
    n = 4000
    w32 = np.full(n, 1.0 / n, dtype=np.float32)
    w32[0] = 2.2 / n
    assert abs(float(w32.astype(np.float64).sum()) - 1) == pytest.approx(3e-4, rel=1e-3)
    idx = RESAMPLERS[name](w32, np.random.default_rng(0))
    assert idx.shape == (n,) and idx.min() >= 0 and idx.max() < n
    w64 = w32.astype(np.float64)
    with pytest.raises(ValueError, match="sum to 1.0003"):
        RESAMPLERS[name](w64, np.random.default_rng(0))  # the same values in float64 are refused


def test_resampler_names_match_the_registry() -> None:
    from wag.filter.cells import RESAMPLER_NAMES
    from wag.filter.resampling import RESAMPLERS

    assert tuple(sorted(RESAMPLERS)) == RESAMPLER_NAMES
